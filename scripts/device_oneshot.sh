#!/usr/bin/env bash
# Everything of the GPU issue's acceptance in one call on the GPU machine
# (through the bundle, scripts/device_bundle.sh; the skull dataset carried
# as .carry/skull-data.tar.xz), most important first:
#   1. the small-teddy CPU/GPU agreement (tests/emu_fit_gpu.sh on the CUDA
#      build; type2-inexact unless $ONESHOT_METHODS);
#   2. the headline, scripts/device_headline.sh: GPU against the same
#      machine's CPU (type1-exact --lbfgs) on the small teddy, time to a
#      common target;
#   3. the skull (168 samples), type2-inexact in $ONESHOT_SKULL_PREC (float)
#      at A = B = 256 for a few iterations, with what is left of
#      $ONESHOT_BUDGET seconds (585): s/iter comes from its iterations.csv,
#      written row by row, so the rows survive the limit (the exact CPU
#      solves at the start and the end dominate its wall time).
#   bash scripts/device_oneshot.sh OUTDIR
set -u
cd "$(dirname "$0")/.."
OUT=${1:?usage: device_oneshot.sh OUTDIR}
mkdir -p "$OUT"
E="bash scripts/device_run.sh edbench"
W=/tmp/edbench-oneshot
mkdir -p $W
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
lscpu | grep -E 'Model name|^CPU\(s\)'
T0=$SECONDS
EMU_FIT_DATA="teddy --tets 8000 --samples 4" EMU_FIT_METHODS=${ONESHOT_METHODS:-type2-inexact} timeout 200 \
    bash tests/emu_fit_gpu.sh "$E" "$E" "$OUT/accept" >"$OUT/accept.log" 2>&1
echo "agreement: exit $?, at $((SECONDS - T0)) s" | tee -a "$OUT/accept.log"
tail -n 12 "$OUT/accept.log"
HEADLINE_CUBE=0 HEADLINE_CPU_TYPE2=${ONESHOT_CPU_TYPE2:-0} HEADLINE_CPU_TIME=${ONESHOT_CPU_TIME:-70} HEADLINE_GPU_TIME=${ONESHOT_GPU_TIME:-25} \
    bash scripts/device_headline.sh "$OUT/head"
python3 scripts/headline_table.py "$OUT/head" | tee "$OUT/head/table.md"
echo "headline done at $((SECONDS - T0)) s"
if [ -f .carry/skull-data.tar.xz ]; then
    tar -C $W -xJf .carry/skull-data.tar.xz
    P=${ONESHOT_SKULL_PREC:-float}
    left=$((${ONESHOT_BUDGET:-585} - (SECONDS - T0)))
    echo "skull dataset unpacked at $((SECONDS - T0)) s; $left s left for the skull"
    timeout "$left" $E fit $W/skull-data --method type2-inexact --device gpu \
        --precision "$P" --A 256 --B 256 --iters "${ONESHOT_SKULL_ITERS:-6}" --P 1000 --gamma 1 \
        -o "$OUT/skull-$P" --force >"$OUT/skull-$P.log" 2>&1
    echo "skull $P: exit $?, at $((SECONDS - T0)) s"
    tail -n 5 "$OUT/skull-$P.log"
    cut -d, -f1-4,8,9,11,13,14 "$OUT/skull-$P/iterations.csv" 2>/dev/null
fi
