#!/usr/bin/env bash
# fit --device gpu against the CPU, with the CUDA source run on the host
# (edbench_emu): type2-inexact, type3-inexact, type2-inexact with --lbfgs
# (two device checkpoints: L-BFGS's last accepted point and the watchdog's)
# and the exact type2-exact and type3-exact (inner solves to the Chebyshev
# tolerance on the device) agree with the CPU run in
# the objective to 1e-6 relative over the first 10 iterations (double), and
# the final k_rel_err agrees within 1% (double and float). The exact methods
# run in double only (float is refused with a message, and leaves no run),
# and their objective check is 1e-5: near convergence, their inner solves'
# residual test and energy safeguard are decided by rounding, and the GPU
# sums in another order than the CPU (cube res 4, type2-exact: 2.2e-6 over
# rows 0-10 in the host emulation, 1.4e-6 on an H100).
# On a machine with a GPU the same script runs the CUDA build; CPU and GPU
# may be commands ("bash scripts/device_run.sh edbench"), and
# EMU_FIT_DATA sets the dataset (default "cube --res 4"), EMU_FIT_METHODS
# the methods (default "type2-inexact type3-inexact type2-inexact+lbfgs
# type2-exact type3-exact type2-inexact+xcheb"; NAME+lbfgs adds --lbfgs,
# NAME+xcheb --exact-solver chebyshev).
#   tests/emu_fit_gpu.sh CPU-EDBENCH GPU-EDBENCH [LOGDIR]
set -u
read -r -a CPU <<<"$1"
read -r -a GPU <<<"$2"
LOG=${3:-}
read -r -a DATA <<<"${EMU_FIT_DATA:-cube --res 4}"
pass=0
fail=0
ok() { if "$@"; then pass=$((pass + 1)); else fail=$((fail + 1)); echo "FAILED: $*" >&2; fi; }
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
"${CPU[@]}" generate "${DATA[@]}" -o "$T/c" -q || exit 1
# cmp_runs CPU_RUN GPU_RUN OBJ_TOL KERR_TOL [final]
# The objective check is over the first 10 iterations (rows 0-10), or with
# "final" on the last row's exact objective: under L-BFGS in float, the line
# search accepts other trial points than in double (the objective rows then
# differ by about 1%) while the run ends at the same objective.
cmp_runs() {
    python3 - "$@" <<'PY'
import csv, sys
a = list(csv.DictReader(open(sys.argv[1] + "/iterations.csv")))
b = list(csv.DictReader(open(sys.argv[2] + "/iterations.csv")))
otol, ktol = float(sys.argv[3]), float(sys.argv[4])
final = len(sys.argv) > 5 and sys.argv[5] == "final"
rel = lambda x, y: abs(x - y) / max(abs(x), abs(y))
if final:
    worst = rel(float(a[-1]["obj_exact"]), float(b[-1]["obj_exact"]))
    what = "final exact objective"
else:
    worst = max(rel(float(ra["obj_inexact"]), float(rb["obj_inexact"])) for ra, rb in list(zip(a, b))[:11])
    what = "objective over 10 iterations: worst"
ka, kb = float(a[-1]["k_rel_err"]), float(b[-1]["k_rel_err"])
kd = abs(ka - kb) / ka
print("%s relative difference %.2e; final k_rel_err %.6f vs %.6f (%.2e)" % (what, worst, ka, kb, kd))
sys.exit(0 if worst <= otol and kd <= ktol and len(a) == len(b) else 1)
PY
}
for spec in ${EMU_FIT_METHODS:-type2-inexact type3-inexact type2-inexact+lbfgs type2-exact type3-exact type2-inexact+xcheb}; do
    method=${spec%%+*}
    m=${spec//+/-} # run name
    # the same thread count for both (a fit does not depend on it, but
    # L-BFGS turns any last-bit difference into 1e-6 within two iterations,
    # so the test does not rely on that)
    args=(--method "$method" --iters 20 --P 5 --threads 2)
    fmode=""
    otol=1e-6
    case $spec in *+lbfgs*)
        args+=(--lbfgs)
        fmode=final
        ;;
    esac
    # +xcheb: the exact evaluations by Chebyshev to --cheb-tol, on the GPU
    # in a double context; x(0) is then a tolerance solve, so 1e-5 as for
    # the exact methods
    case $spec in *+xcheb*)
        args+=(--exact-solver chebyshev)
        otol=1e-5
        ;;
    esac
    [ "${method%-exact}" != "$method" ] && otol=1e-5
    "${CPU[@]}" fit "$T/c" "${args[@]}" -o "$T/$m-cpu" -q
    ok test $? -eq 0
    "${GPU[@]}" fit "$T/c" "${args[@]}" --device gpu -o "$T/$m-gpu" -q
    ok test $? -eq 0
    ok cmp_runs "$T/$m-cpu" "$T/$m-gpu" $otol 0.01
    if [ "${method%-exact}" != "$method" ]; then
        "${GPU[@]}" fit "$T/c" "${args[@]}" --device gpu --precision float -o "$T/no-$m" \
            2>"$T/err"
        ok test $? -ne 0
        ok grep -q "needs --precision double" "$T/err"
        ok test ! -e "$T/no-$m"
        continue
    fi
    "${GPU[@]}" fit "$T/c" "${args[@]}" --device gpu --precision float -o "$T/$m-gpuf" -q
    ok test $? -eq 0
    ok cmp_runs "$T/$m-cpu" "$T/$m-gpuf" 1e-2 0.01 $fmode
done
# what --device gpu refuses
"${GPU[@]}" fit "$T/c" --method type1-exact --device gpu -o "$T/no" 2>"$T/err"
ok test $? -ne 0
if [ -n "$LOG" ]; then
    mkdir -p "$LOG"
    for r in "$T"/type*; do cp "$r/iterations.csv" "$LOG/$(basename "$r").csv"; done
fi
echo "$pass passed, $fail failed"
[ $fail -eq 0 ]
