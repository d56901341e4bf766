#!/usr/bin/env bash
# The GPU issue's acceptance runs in one call on the GPU machine (through
# the bundle, scripts/device_bundle.sh; the skull dataset carried as
# .carry/skull-data.tar.xz):
#   1. the skull (168 samples), type2-inexact in $ONESHOT_SKULL_PREC (float)
#      at A = B = 256 for $ONESHOT_SKULL_ITERS (6) iterations, s/iter from
#      its iterations.csv, in the background from the start;
#   2. meanwhile the small-teddy CPU/GPU agreement (tests/emu_fit_gpu.sh on
#      the CUDA build; type2-inexact unless $ONESHOT_METHODS);
#   3. then, alone on the machine, the headline (scripts/device_headline.sh):
#      GPU against the same machine's CPU (type1-exact --lbfgs) on the small
#      teddy, time to a common target.
# ONESHOT_AGREE=0 and ONESHOT_HEADLINE=0 skip steps 2 and 3 (the skull alone,
# its exact solves then on all cores).
#   bash scripts/device_oneshot.sh OUTDIR
set -u
cd "$(dirname "$0")/.."
OUT=${1:?usage: device_oneshot.sh OUTDIR}
mkdir -p "$OUT"
E=${ONESHOT_EDBENCH:-bash scripts/device_run.sh edbench}
TAR=${ONESHOT_SKULL_TAR:-.carry/skull-data.tar.xz}
W=/tmp/edbench-oneshot
mkdir -p $W
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
lscpu | grep -E 'Model name|^CPU\(s\)'
T0=$SECONDS
P=${ONESHOT_SKULL_PREC:-float}
N=${ONESHOT_SKULL_ITERS:-6}
SK=""
if [ -f "$TAR" ]; then
    # The skull's first exact CPU solves (168 samples) take minutes: they run
    # on 11 of the 16 cores while the agreement runs (numbers, not times). Its
    # GPU iterations come after them; once the row of iteration N is written
    # the fit is stopped (its final exact solve would only cost time), so
    # that the timed headline has the machine to itself.
    tar -C $W -xJf "$TAR"
    echo "skull dataset unpacked at $((SECONDS - T0)) s"
    th=11
    [ "${ONESHOT_AGREE:-1}" = 1 ] || th=$(nproc)
    OMP_NUM_THREADS=$th setsid $E fit $W/skull-data --method type2-inexact --device gpu \
        --precision "$P" --A 256 --B 256 --iters "$N" --P 1000 --gamma 1 \
        -o "$OUT/skull-$P" --force >"$OUT/skull-$P.log" 2>&1 &
    SK=$!
fi
if [ "${ONESHOT_AGREE:-1}" = 1 ]; then
    OMP_NUM_THREADS=4 EMU_FIT_DATA=${ONESHOT_DATA:-teddy --tets 8000 --samples 4} EMU_FIT_METHODS=${ONESHOT_METHODS:-type2-inexact} \
        timeout 200 bash tests/emu_fit_gpu.sh "$E" "$E" "$OUT/accept" >"$OUT/accept.log" 2>&1
    echo "agreement: exit $?, at $((SECONDS - T0)) s" | tee -a "$OUT/accept.log"
    tail -n 6 "$OUT/accept.log"
fi
if [ -n "$SK" ]; then
    csv="$OUT/skull-$P/iterations.csv"
    while kill -0 $SK 2>/dev/null && [ $((SECONDS - T0)) -lt "${ONESHOT_SKULL_LIMIT:-330}" ]; do
        [ -f "$csv" ] && [ "$(wc -l <"$csv")" -ge $((N + 2)) ] && break
        sleep 1
    done
    kill -- -$SK 2>/dev/null
    wait $SK 2>/dev/null
    echo "skull $P stopped at $((SECONDS - T0)) s"
    tail -n 4 "$OUT/skull-$P.log"
    cut -d, -f1-4,8,9,11,13,14 "$csv" 2>/dev/null
fi
[ "${ONESHOT_HEADLINE:-1}" = 1 ] || {
    echo "done at $((SECONDS - T0)) s"
    exit 0
}
HEADLINE_CUBE=0 HEADLINE_CPU_TYPE2=${ONESHOT_CPU_TYPE2:-0} HEADLINE_CPU_TIME=${ONESHOT_CPU_TIME:-60} \
    HEADLINE_GPU_TIME=${ONESHOT_GPU_TIME:-20} bash scripts/device_headline.sh "$OUT/head"
python3 scripts/headline_table.py "$OUT/head" | tee "$OUT/head/table.md"
echo "done at $((SECONDS - T0)) s"
