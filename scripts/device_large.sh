#!/usr/bin/env bash
# One call on the GPU machine (through the bundle, scripts/device_bundle.sh):
# the GPU benchmark (scripts/bench_gpu.sh) on the problems in
# $BENCH_GPU_PROBLEMS, reusing datasets made on the CPU machine and carried
# as .carry/NAME-data.tar.xz (generating the skull's 168 samples costs
# minutes of the call otherwise). Run folders and the table go to
# OUTDIR/bench as they are written (the datasets stay outside, linked), so
# a call cut short still returns the rows written so far.
#   bash scripts/device_large.sh OUTDIR
set -u
cd "$(dirname "$0")/.."
OUT=${1:?usage: device_large.sh OUTDIR}
W=/tmp/edbench-large
mkdir -p "$OUT/bench" $W
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
lscpu | grep -E 'Model name|^CPU\(s\)'
for p in ${BENCH_GPU_PROBLEMS:-teddy cube skull}; do
    f=.carry/$p-data.tar.xz
    [ -f "$f" ] && [ ! -f $W/$p-data/problem.json ] && tar -C $W -xJf "$f"
    [ -f $W/$p-data/problem.json ] && ln -sfn $W/$p-data "$OUT/bench/$p-data"
done
bash scripts/bench_gpu.sh "bash scripts/device_run.sh edbench" "$OUT/bench" 2>&1 | tee "$OUT/bench.log"
# a dataset generated here: move it out of OUTDIR
for d in "$OUT"/bench/*-data; do
    [ -d "$d" ] && [ ! -L "$d" ] && mv "$d" $W/ && ln -sfn "$W/$(basename "$d")" "$d"
done
exit 0
