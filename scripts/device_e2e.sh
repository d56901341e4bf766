#!/usr/bin/env bash
# Teddy end to end on the GPU machine (through the bundle,
# scripts/device_bundle.sh): --device gpu fits of the full teddy (20
# samples; .carry/teddy-data.tar.xz if carried) with a wall-clock budget
# of $E2E_TIME s (default 20) that counts everything from the start (set-up, x(0), gamma's
# pre-computation, the watchdog), the exact evaluations by Chebyshev on
# the device (--exact-solver chebyshev). Runs $E2E_RUNS (default
# "float:gd float:lbfgs"; PRECISION:gd|lbfgs[:METHOD[:CHEB_TOL]], METHOD
# default type2-inexact, CHEB_TOL the --cheb-tol of the exact solves).
# $E2E_EXACT (default chebyshev) is the --exact-solver: newton does the
# exact evaluations on the host's cores. $E2E_BATCH (default 0, the
# fit's default layout, not batched: faster than the batched one in the float
# and double teddy tables of bench-gpu on an H100) sets EDBENCH_GPU_BATCH. $E2E_AB
# (default 256) is the starting A = B. $E2E_ARGS adds fit options to every
# run (e.g. "--precond gn-diag --precond-probes 32"); $E2E_TAG names them.
# $E2E_LOG (default -q) is the fit's verbosity (-v, -vv: into NAME.log).
#   bash scripts/device_e2e.sh OUTDIR
set -u
cd "$(dirname "$0")/.."
OUT=${1:?usage: device_e2e.sh OUTDIR}
E="bash scripts/device_run.sh edbench"
W=/tmp/edbench-layouts
mkdir -p "$OUT" $W
T0=$SECONDS
if [ ! -f $W/teddy-data/problem.json ]; then
    if [ -f .carry/teddy-data.tar.xz ]; then
        tar -C $W -xJf .carry/teddy-data.tar.xz
    else
        $E generate teddy --samples 20 -o $W/teddy-data --force -q
    fi
fi
echo "teddy ready at $((SECONDS - T0)) s"
for run in ${E2E_RUNS:-float:gd float:lbfgs}; do
    IFS=: read -r prec upd_name method tol <<<"$run"
    method=${method:-type2-inexact}
    upd=()
    [ "$upd_name" = lbfgs ] && upd=(--lbfgs)
    extra=()
    [ -n "$tol" ] && extra=(--cheb-tol "$tol")
    ab=${E2E_AB:-256}
    name=e2e-$method-$prec-$upd_name-ab$ab${tol:+-tol$tol}${E2E_EXACT:+-$E2E_EXACT}${E2E_TAG:+-$E2E_TAG}
    EDBENCH_GPU_BATCH=${E2E_BATCH:-0} $E fit $W/teddy-data --method "$method" "${upd[@]}" \
        --device gpu --precision "$prec" --A $ab --B $ab --exact-solver "${E2E_EXACT:-chebyshev}" "${extra[@]}" \
        ${E2E_ARGS:-} --iters 100000 --time-limit "${E2E_TIME:-20}" -o "$OUT/$name" --force "${E2E_LOG:--q}" >"$OUT/$name.log" 2>&1
    echo "$name: exit $?, at $((SECONDS - T0)) s"
    cut -d, -f1-4,8,9,12-15 "$OUT/$name/iterations.csv" | sed -n '1,3p;$p'
    grep -c watchdog "$OUT/$name/iterations.csv"
done
