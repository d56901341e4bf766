#!/usr/bin/env bash
# One call on the GPU machine (through the bundle, scripts/device_bundle.sh):
# the headline comparison on one machine, the small teddy (8K tets, 4
# samples): type2-inexact on the GPU (double and float) against
# type1-exact --lbfgs and type2-inexact (unless HEADLINE_CPU_TYPE2=0) on the
# same machine's CPU cores,
# each with a wall-clock budget; then the cube (162K tets) in float for the
# GPU table. Run folders go to OUTDIR; time to a target is computed
# afterwards from their iterations.csv (scripts/headline_table.py).
#   bash scripts/device_headline.sh OUTDIR
set -u
cd "$(dirname "$0")/.."
OUT=${1:?usage: device_headline.sh OUTDIR}
mkdir -p "$OUT"
E=${HEADLINE_EDBENCH:-bash scripts/device_run.sh edbench}
GPU_T=${HEADLINE_GPU_TIME:-40}
CPU_T=${HEADLINE_CPU_TIME:-120}
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
lscpu | grep -E 'Model name|^CPU\(s\)'
D=/tmp/edbench-headline
mkdir -p $D
$E generate teddy --tets 8000 --samples 4 -o $D/teddy -q --force || exit 1
fit() { # fit NAME ARGS...
    local n=$1
    shift
    local t0=$SECONDS
    $E fit $D/teddy "$@" --iters 100000 -o "$OUT/$n" --force -q >"$OUT/$n.log" 2>&1
    echo "$n: exit $?, $((SECONDS - t0)) s: $(tail -n 1 "$OUT/$n.log")"
}
fit gpu-double --method type2-inexact --device gpu --time-limit "$GPU_T"
fit gpu-float --method type2-inexact --device gpu --precision float --time-limit "$GPU_T"
fit cpu-type1-exact-lbfgs --method type1-exact --lbfgs --time-limit "$CPU_T"
[ "${HEADLINE_CPU_TYPE2:-1}" = 1 ] && fit cpu-type2-inexact --method type2-inexact --time-limit "$GPU_T"
if [ "${HEADLINE_CUBE:-1}" = 1 ]; then
    t0=$SECONDS
    $E generate cube -o $D/cube -q --force &&
        $E fit $D/cube --method type2-inexact --device gpu --precision float --A 256 --B 256 \
            --iters 40 -o "$OUT/cube-float" --force -q >"$OUT/cube-float.log" 2>&1
    echo "cube-float: exit $?, $((SECONDS - t0)) s"
fi
