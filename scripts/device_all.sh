#!/usr/bin/env bash
# One call on the GPU machine: the GPU check (scripts/device_check.sh), then
# the GPU benchmark on the problems in $BENCH_GPU_PROBLEMS (default
# "teddy cube skull"); logs and run tables (without the datasets) are packed
# into OUTDIR/runs.tgz.
#   bash scripts/device_all.sh OUTDIR
set -uo pipefail
cd "$(dirname "$0")/.."
OUT=${1:?usage: device_all.sh OUTDIR}
W=/tmp/edbench-device
mkdir -p "$OUT" $W
export PYTHONUNBUFFERED=1
if [ "${SKIP_CHECK:-0}" != 1 ]; then
    timeout "${CHECK_TIMEOUT:-330}" bash scripts/device_check.sh $W/chk 2>&1 | tee "$OUT/check.log"
fi
timeout "${BENCH_TIMEOUT:-240}" bash scripts/bench_gpu.sh "bash scripts/device_run.sh edbench" \
    $W/bench 2>&1 | tee "$OUT/bench.log"
tar -C $W -czf "$OUT/runs.tgz" --exclude='*-data' .
