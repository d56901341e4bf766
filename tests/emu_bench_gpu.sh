#!/usr/bin/env bash
# edbench bench-gpu on the host emulation of the CUDA kernels: every memory
# layout (Morton or mesh numbering, atomic or gather scatter, graphs or
# plain launches, samples batched, the decision fused or not, programmatic
# dependent launches or not) gives the first layout's misfit and gradient up to the
# order of floating-point sums (double 1e-10, float 1e-3 relative), one
# whole CSV row per variant; the default numbering (auto) is the mesh's
# for the structured cube and Morton's for a randomly renumbered copy of
# it, which gives the same first trial; bad options fail with exit 2, a bad
# EDBENCH_GPU_ORDER makes fit --device gpu fail with a message naming it.
#   tests/emu_bench_gpu.sh EDBENCH_EMU
set -u
ED=$1
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
pass=0
fail=0
ok() { if "$@"; then pass=$((pass + 1)); else fail=$((fail + 1)); echo "FAILED: $*" >&2; fi; }
# res 5: 750 tets, so the last block of 128 tets is partial
"$ED" generate cube --res 5 -o "$T/c" -q || exit 1
"$ED" bench-gpu "$T/c" -o "$T/b.csv" --A 40 --B 40 --outer 2 -q >"$T/out" 2>&1
ok test $? -eq 0
python3 - "$T/b.csv" <<'PY'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1])))
layouts = {"morton-atomic", "morton-gather", "mesh-atomic", "mesh-gather", "morton-atomic-plain", "morton-atomic-batch", "morton-gather-batch",
           "morton-atomic-fused", "morton-atomic-batch-fused", "morton-atomic-pdl", "mesh-atomic-pdl",
           "morton-atomic-batch-pdl", "mesh-atomic-batch-pdl", "mesh-atomic-fused-pdl", "mesh-atomic-batch-fused-pdl",
           "auto-atomic-pdl"}
assert len(rows) == 2 * len(layouts), "%d rows" % len(rows)
for r in rows:
    tol = 1e-10 if r["precision"] == "double" else 1e-3
    assert r["layout"] in layouts, r["layout"]
    assert float(r["misfit"]) > 0
    dm, dg = float(r["misfit_rel_diff"]), float(r["grad_rel_diff"])
    assert dm <= tol and dg <= tol, (r["precision"], r["layout"], dm, dg)
    print("%s %-27s misfit %.3e gradient %.3e" % (r["precision"], r["layout"], dm, dg))
PY
ok test $? -eq 0
# the default numbering (auto) keeps the cube's structured one, and takes
# Morton's for a copy whose vertices are numbered at random
python3 "$(dirname "$0")/dataset_rewrite.py" "$T/c" "$T/r" relabel 1
ok test $? -eq 0
"$ED" fit "$T/c" --method type2-inexact --device gpu --iters 1 -v -o "$T/fc" >"$T/log" 2>&1
ok grep -q "GPU: vertex numbering of the mesh" "$T/log"
"$ED" fit "$T/r" --method type2-inexact --device gpu --iters 1 -v -o "$T/fr" >"$T/log" 2>&1
ok grep -q "GPU: vertex numbering Morton" "$T/log"
grep -h "vertex numbering" "$T/log"
# the relabelled copy is the same problem: the same first trial to 1e-6 (the
# numbering changes the order of floating-point sums, which the unconverged
# trial carries further; the CPU's fits of the two copies part as much,
# 5.03429950e-4 against 5.03429885e-4)
python3 - "$T/fc" "$T/fr" <<'PY'
import csv, sys
a, b = (float(list(csv.DictReader(open(p + "/iterations.csv")))[1]["obj_inexact"]) for p in sys.argv[1:])
print("relabelled copy: first trial %.9e vs %.9e" % (a, b))
sys.exit(0 if abs(a - b) <= 1e-6 * abs(a) else 1)
PY
ok test $? -eq 0
"$ED" bench-gpu "$T/c" -o "$T/x.csv" --layouts morton-atomic,bogus >"$T/err" 2>&1
ok test $? -eq 2
ok grep -q "unknown layout 'bogus'" "$T/err"
"$ED" bench-gpu "$T/c" -o "$T/x.csv" --precision half >"$T/err" 2>&1
ok test $? -eq 2
EDBENCH_GPU_ORDER=hilbert "$ED" fit "$T/c" --method type2-inexact --device gpu --iters 1 \
    -o "$T/f" -q >"$T/err" 2>&1
ok test $? -ne 0
ok grep -q "EDBENCH_GPU_ORDER: unknown value 'hilbert'" "$T/err"
EDBENCH_GPU_FUSED=2 "$ED" fit "$T/c" --method type2-inexact --device gpu --iters 1 \
    -o "$T/f" -q >"$T/err" 2>&1
ok test $? -ne 0
ok grep -q "EDBENCH_GPU_FUSED: unknown value '2'" "$T/err"
EDBENCH_GPU_PDL=yes "$ED" fit "$T/c" --method type2-inexact --device gpu --iters 1 \
    -o "$T/f" -q >"$T/err" 2>&1
ok test $? -ne 0
ok grep -q "EDBENCH_GPU_PDL: unknown value 'yes'" "$T/err"
for gb in 0 x12 2000; do
    EDBENCH_GPU_GRAPH_BLOCK=$gb "$ED" fit "$T/c" --method type2-inexact --device gpu --iters 1 \
        -o "$T/f" -q >"$T/err" 2>&1
    ok test $? -ne 0
    ok grep -q "EDBENCH_GPU_GRAPH_BLOCK: '$gb' is not a count of 1 to 1024" "$T/err"
    ok test ! -e "$T/f"
done
echo "$pass passed, $fail failed"
test $fail -eq 0
