#!/usr/bin/env bash
# Runs a bundled program (scripts/device_bundle.sh) on the GPU machine:
#   scripts/device_run.sh edbench|test_gpu ARGS...
set -euo pipefail
cd "$(dirname "$0")/.."
R=/tmp/edbench-bundle
if [ ! -x $R/bundle/bin/edbench ]; then
    mkdir -p $R && tar -C $R -xJf .carry/bundle.tar.xz
fi
L=$R/bundle/lib
NV=""
for d in /usr/local/nvidia/lib64 /usr/lib/x86_64-linux-gnu /usr/lib64 /usr/local/cuda/lib64; do
    [ -e "$d/libcuda.so.1" ] && NV="$NV:$d"
done
prog=$1
shift
export OMP_WAIT_POLICY=PASSIVE EDBENCH_CACHE=${EDBENCH_CACHE:-$R/bundle/cache}
exec "$L"/ld-linux-x86-64.so.2 --library-path "$L$NV" "$R/bundle/bin/$prog" "$@"
