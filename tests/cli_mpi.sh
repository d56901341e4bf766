#!/usr/bin/env bash
# Samples across MPI ranks: the 2-rank and 1-rank fits of a small teddy
# (4 samples) agree to 1e-10 relative in every column of iterations.csv but
# the timing ones (an inexact objective: to its noise floor, see compare),
# and a rank that fails stops the whole run with one message from rank 0
# instead of hanging.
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

# compare A.csv B.csv [F1.csv F2.csv]: every non-timing column of A and B
# agrees to 1e-10 relative; given F1 and F2, obj_inexact may differ by up
# to 10 times its largest difference between them, where that is larger,
# but never by more than 1e-8 (a broken floor run cannot void the check).
# F1 and F2 are two 1-rank runs whose k0 differ by one ulp in every other
# tet: the noise floor of the inexact objective, which amplifies such a
# change to ~1e-10 (its 64 Chebyshev steps are far from converged). A
# second rank changes only the order of the sums over samples, the last
# bits of k. The other columns get no such allowance (eta, a clamped and
# thresholded choice, can even flip under the ulp change).
compare() {
    python3 - "$@" <<'PY'
import csv, sys
rd = lambda f: list(csv.DictReader(open(f)))
def diffs(a, b, what):
    """worst relative difference per column; None if the runs differ in kind"""
    if len(a) != len(b) or len(a) < 3:
        print("%s: row counts differ or too few: %d vs %d" % (what, len(a), len(b)))
        return None
    worst = {}
    for ra, rb in zip(a, b):
        for key in ra:
            if key in ("time_s", "forward_s", "adjoint_s"):
                continue
            x, y = ra[key], rb[key]
            if key == "event":
                if x != y:
                    print("%s: event differs at iter %s: %r vs %r" % (what, ra["iter"], x, y))
                    return None
                continue
            if (x == "") != (y == ""):
                print("%s: %s filled in one run only at iter %s" % (what, key, ra["iter"]))
                return None
            if x == "":
                continue
            x, y = float(x), float(y)
            d = abs(x - y) / max(abs(x), abs(y), 1e-300)
            worst[key] = max(worst.get(key, 0.0), d)
    return worst
one = rd(sys.argv[1])
d = diffs(one, rd(sys.argv[2]), "1 rank against 2")
floor = diffs(rd(sys.argv[3]), rd(sys.argv[4]), "noise-floor pair") if len(sys.argv) > 4 else {}
if d is None or floor is None:
    sys.exit(1)
lim = {k: min(1e-8, max(1e-10, 10 * floor.get(k, 0.0))) if k == "obj_inexact" else 1e-10
       for k in d}
bad = [k for k in d if d[k] > lim[k]]
print("worst relative difference %.3e (%s) over %d rows; obj_inexact %.3e, its limit %.1e"
      % (max(d.values()), max(d, key=d.get), len(one), d.get("obj_inexact", 0.0),
         lim.get("obj_inexact", 1e-10)))
for k in bad:
    print("%s: %.3e over its limit" % (k, d[k]))
sys.exit(1 if bad else 0)
PY
}

# k0 moved up by one ulp in every other tet
python3 - "$T/d" "$T/k0_ulp.txt" <<'PY' || { echo "cannot write the ulp-moved k0"; exit 1; }
import json, math, sys
d, out = sys.argv[1], sys.argv[2]
k = json.load(open(d + "/problem.json"))["k_initial"]
if not isinstance(k, (int, float)):
    sys.exit("k_initial is not a number: %r" % (k,))
nt = int(open(d + "/mesh.ele").readline().split()[0])
with open(out, "w") as f:
    for t in range(nt):
        f.write(repr(math.nextafter(k, math.inf) if t % 2 else k) + "\n")
PY

for m in type1-exact type2-inexact; do
    extra=()
    [ "$m" = type2-inexact ] && extra=(--A 64 --B 64 --P 4)
    "$ED" fit "$T/d" --method $m --iters 8 "${extra[@]}" -o "$T/$m-1" -q
    ok test $? -eq 0
    "${MPIRUN[@]}" "$ED" fit "$T/d" --method $m --iters 8 "${extra[@]}" -o "$T/$m-2" -q
    ok test $? -eq 0
    floor=()
    if [ "$m" = type2-inexact ]; then
        "$ED" fit "$T/d" --method $m --iters 8 "${extra[@]}" --k "$T/k0_ulp.txt" -o "$T/$m-u" -q
        ok test $? -eq 0
        floor=("$T/$m-1/iterations.csv" "$T/$m-u/iterations.csv")
    fi
    ok compare "$T/$m-1/iterations.csv" "$T/$m-2/iterations.csv" "${floor[@]}"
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
