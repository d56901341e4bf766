#!/usr/bin/env bash
# Float on the GPU does not depend on where the mesh lies. The same dataset
# is moved by D along each axis (mesh, spring anchors, markers; nothing
# physical changes); on the moved copy, fit --device gpu --precision float
# (type2-inexact, with and without --lbfgs) must agree with the CPU's double
# run as on the original: objective within 1e-2 relative over the first 10
# iterations (L-BFGS: the final exact objective), final k_rel_err within 1%.
# The device stores displacements from the rest shape. When it stored
# positions in float, a position 1000 m from the origin was rounded by up to
# 3e-5 m, 1.2e-4 of the cube's edge of 0.25 m, and on this copy the float
# run's final exact objective under L-BFGS was 53 % off the double one (k
# 1.6 %), against 3.5e-4 (k 3.0e-4) with displacements (host emulation).
#   tests/emu_gpu_translated.sh CPU-EDBENCH GPU-EDBENCH [D (default 1000)]
set -u
read -r -a CPU <<<"$1"
read -r -a GPU <<<"$2"
D=${3:-1000}
pass=0
fail=0
ok() { if "$@"; then pass=$((pass + 1)); else fail=$((fail + 1)); echo "FAILED: $*" >&2; fi; }
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
"${CPU[@]}" generate cube --res 4 -o "$T/c" -q || exit 1
python3 "$(dirname "$0")/dataset_rewrite.py" "$T/c" "$T/m" move "$D"
ok test $? -eq 0
# the moved copy is the same problem: the CPU's initial objective is unchanged
"${CPU[@]}" fit "$T/c" --method type2-inexact --iters 1 -o "$T/c0" -q
"${CPU[@]}" fit "$T/m" --method type2-inexact --iters 1 -o "$T/m0" -q
python3 - "$T/c0" "$T/m0" <<'PY'
import csv, sys
a, b = (float(list(csv.DictReader(open(p + "/iterations.csv")))[0]["obj_exact"]) for p in sys.argv[1:])
print("moved copy: C(k0) %.9e vs %.9e" % (a, b))
sys.exit(0 if abs(a - b) <= 1e-6 * abs(a) else 1)
PY
ok test $? -eq 0
for spec in plain lbfgs; do
    args=(--method type2-inexact --iters 20 --P 5 --threads 2)
    check=rows
    if [ $spec = lbfgs ]; then
        args+=(--lbfgs)
        check=final
    fi
    "${CPU[@]}" fit "$T/m" "${args[@]}" -o "$T/$spec-cpu" -q
    ok test $? -eq 0
    "${GPU[@]}" fit "$T/m" "${args[@]}" --device gpu --precision float -o "$T/$spec-gpuf" -q
    ok test $? -eq 0
    python3 - "$T/$spec-cpu" "$T/$spec-gpuf" $check <<'PY'
import csv, sys
a = list(csv.DictReader(open(sys.argv[1] + "/iterations.csv")))
b = list(csv.DictReader(open(sys.argv[2] + "/iterations.csv")))
rel = lambda x, y: abs(x - y) / max(abs(x), abs(y))
if sys.argv[3] == "final":
    worst, what = rel(float(a[-1]["obj_exact"]), float(b[-1]["obj_exact"])), "final exact objective"
else:
    worst = max(rel(float(ra["obj_inexact"]), float(rb["obj_inexact"])) for ra, rb in list(zip(a, b))[:11])
    what = "objective over 10 iterations: worst"
ka, kb = float(a[-1]["k_rel_err"]), float(b[-1]["k_rel_err"])
kd = abs(ka - kb) / ka
print("moved copy, float GPU vs double CPU: %s relative difference %.2e; final k_rel_err %.6f vs %.6f (%.2e)"
      % (what, worst, ka, kb, kd))
sys.exit(0 if worst <= 1e-2 and kd <= 0.01 and len(a) == len(b) else 1)
PY
    ok test $? -eq 0
done
echo "$pass passed, $fail failed"
[ $fail -eq 0 ]
