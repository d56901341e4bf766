"""Copies dataset SRC to DST with the first force of sample 0 set to 1e300,
so that the first forward solve (x(0)) of a fit fails at once.

    python3 tests/huge_force_copy.py SRC DST
"""
import shutil
import sys

shutil.copytree(sys.argv[1], sys.argv[2])
p = sys.argv[2] + '/samples/000.txt'
L = open(p).read().split('\n')
i = [j for j, l in enumerate(L) if l.split()[:1] == ['forces']][0] + 1
f = L[i].split()
f[1] = '1e300'
L[i] = ' '.join(f)
open(p, 'w').write('\n'.join(L))
