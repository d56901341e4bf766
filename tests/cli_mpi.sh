#!/usr/bin/env bash
# Samples across MPI ranks: the 2-rank and 1-rank fits of a small teddy
# (4 samples) agree to 1e-10 relative in every column of iterations.csv but
# the timing ones, and a rank that fails stops the whole run with one
# message from rank 0 instead of hanging.
set -u
ED="$1"
pass=0
fail=0
ok() { if "$@"; then pass=$((pass + 1)); else fail=$((fail + 1)); echo "FAILED: $*" >&2; fi; }
if ! command -v mpirun >/dev/null; then
    echo "skipped: mpirun not installed"
    exit 77
fi
if ! "$ED" --help >/dev/null 2>&1; then
    echo "edbench not runnable"
    exit 1
fi
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1
MPIRUN=(mpirun --oversubscribe -np 2)

"$ED" generate teddy --tets 3000 --samples 4 --seed 2 -o "$T/d" -q || { echo "generate failed"; exit 1; }

compare() { # compare A.csv B.csv: every non-timing column to 1e-10 relative
    python3 - "$1" "$2" <<'PY'
import csv, sys
a = list(csv.DictReader(open(sys.argv[1])))
b = list(csv.DictReader(open(sys.argv[2])))
if len(a) != len(b) or len(a) < 3:
    print("row counts differ or too few: %d vs %d" % (len(a), len(b)))
    sys.exit(1)
worst = 0.0
for ra, rb in zip(a, b):
    for key in ra:
        if key in ("time_s", "forward_s", "adjoint_s"):
            continue
        x, y = ra[key], rb[key]
        if key == "event":
            if x != y:
                print("event differs at iter %s: %r vs %r" % (ra["iter"], x, y))
                sys.exit(1)
            continue
        if (x == "") != (y == ""):
            print("%s filled in one run only at iter %s" % (key, ra["iter"]))
            sys.exit(1)
        if x == "":
            continue
        x, y = float(x), float(y)
        d = abs(x - y) / max(abs(x), abs(y), 1e-300)
        worst = max(worst, d)
print("worst relative difference %.3e over %d rows" % (worst, len(a)))
sys.exit(0 if worst <= 1e-10 else 1)
PY
}

for m in type1-exact type2-inexact; do
    extra=()
    [ "$m" = type2-inexact ] && extra=(--A 64 --B 64 --P 4)
    "$ED" fit "$T/d" --method $m --iters 8 "${extra[@]}" -o "$T/$m-1" -q
    ok test $? -eq 0
    "${MPIRUN[@]}" "$ED" fit "$T/d" --method $m --iters 8 "${extra[@]}" -o "$T/$m-2" -q
    ok test $? -eq 0
    ok compare "$T/$m-1/iterations.csv" "$T/$m-2/iterations.csv"
    ok python3 -c "import json,sys; m=json.load(open('$T/$m-2/meta.json')); s=m['extra']; sys.exit(0 if s['ranks']==2 and s['samples_of_rank']==[[0,2],[1,3]] else 1)"
done
# L-BFGS too
"$ED" fit "$T/d" --method type1-exact --lbfgs --iters 6 -o "$T/l1" -q
"${MPIRUN[@]}" "$ED" fit "$T/d" --method type1-exact --lbfgs --iters 6 -o "$T/l2" -q
ok compare "$T/l1/iterations.csv" "$T/l2/iterations.csv"

# a failing rank: one marker of sample 1 (rank 1's) at 1e300, so that its
# misfit overflows; the run must end, with one message naming the sample
cp -r "$T/d" "$T/bad"
python3 - "$T/bad/samples/001.txt" <<'PY'
import sys
p = sys.argv[1]
lines = open(p).read().split("\n")
i = next(n for n, l in enumerate(lines) if l.startswith("markers")) + 1
w = lines[i].split()
lines[i] = "%s 1e300 %s %s" % (w[0], w[2], w[3])
open(p, "w").write("\n".join(lines))
PY
timeout 120 "${MPIRUN[@]}" "$ED" fit "$T/bad" --method type1-exact --iters 3 -o "$T/badrun" -q 2>"$T/err"
rc=$?
ok test $rc -ne 0 -a $rc -ne 124
ok test "$(grep -c '^edbench' "$T/err")" -eq 1
ok grep -q "sample 1" "$T/err"
cat "$T/err" | grep '^edbench' >&2

echo "$pass passed, $fail failed"
[ $fail -eq 0 ]
