#!/usr/bin/env bash
# On the GPU machine, through the bundle (scripts/device_bundle.sh 49000 8000):
# the GPU unit test with its kernel bandwidth benchmark (cube, 162K tets),
# then fit --device gpu against the CPU on the small teddy (8K tets,
# 4 samples), double and float. Logs and iteration tables go to OUTDIR.
#   bash scripts/device_check.sh OUTDIR
set -u
cd "$(dirname "$0")/.."
OUT=${1:?usage: device_check.sh OUTDIR}
mkdir -p "$OUT"
D="bash scripts/device_run.sh"
nvidia-smi --query-gpu=name,memory.total,driver_version,clocks.max.memory --format=csv
lscpu | grep -E 'Model name|^CPU\(s\)'
EDBENCH_GPU_BENCH_RES=${BENCH_RES:-30} timeout 150 $D test_gpu
echo "test_gpu: exit $?"
EMU_FIT_DATA="teddy --tets 8000 --samples 4" timeout 240 \
    bash tests/emu_fit_gpu.sh "$D edbench" "$D edbench" "$OUT/accept"
echo "small-teddy CPU/GPU agreement: exit $?"
