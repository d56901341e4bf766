#!/usr/bin/env bash
# Packs what the GPU machine needs, since it has none of the Debian
# libraries: a CUDA build without Gmsh, every shared library it loads (with
# the dynamic loader and libc, so the host's glibc does not matter), and the
# mesh cache (teddy mesh, skull image) so that nothing is meshed there.
#   scripts/device_bundle.sh [TEDDY_TETS...]   -> .carry/bundle.tar.xz
#   (teddy meshes of 49000 and 8000 tets by default)
#   (BUNDLE_EXTRA_BINS: below)
# On the GPU machine:  scripts/device_run.sh edbench ARGS...
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/deps.sh
B=build-device
cmake -S . -B $B -DCMAKE_BUILD_TYPE=Release -DEDBENCH_CUDA=ON -DEDBENCH_GMSH=OFF >/dev/null
cmake --build $B -j "$(nproc)" --target edbench test_gpu
# the meshes, generated here with a Gmsh build ($HOST_EDBENCH, default build/edbench)
HOST=${HOST_EDBENCH:-build/edbench}
[ -x "$HOST" ] || make -s build >/dev/null
CACHE=build/cache
mkdir -p "$CACHE"
# the small teddy (8000) is the one that device_layouts.sh's agree step fits
sizes=("$@")
[ ${#sizes[@]} -gt 0 ] || sizes=(49000 8000)
for t in "${sizes[@]}"; do
    "$HOST" generate teddy --tets "$t" --samples 1 --cache "$CACHE" -o "$(mktemp -d)/t" --force -q
done
"$HOST" generate skull --tets 8000 --samples 1 --cache "$CACHE" -o "$(mktemp -d)/s" --force -q
S=.carry/bundle
rm -rf $S && mkdir -p $S/lib $S/bin $S/cache
cp $B/edbench $B/test_gpu $S/bin/
# BUNDLE_EXTRA_BINS="NAME=PATH ...": more builds to compare on the device
# (e.g. edbench-minb8=build-device-minb8/edbench, -DED_TET_GRAD_MIN_BLOCKS_FLOAT=8)
for x in ${BUNDLE_EXTRA_BINS:-}; do cp "${x#*=}" "$S/bin/${x%%=*}"; done
for exe in $S/bin/*; do
    ldd "$exe" | awk '/=>/ {print $3} /ld-linux/ {print $1}' | grep '^/' ; done | sort -u |
    while read -r lib; do cp -L "$lib" $S/lib/; done
# libcuda.so.1 (the driver, from the GPU machine) may want these
for l in libdl.so.2 librt.so.1 libpthread.so.0; do
    [ -e "/lib/x86_64-linux-gnu/$l" ] && cp -L "/lib/x86_64-linux-gnu/$l" $S/lib/
done
cp "$CACHE"/teddy-* "$CACHE"/*.inr $S/cache/ 2>/dev/null || true
cp "$CACHE"/*.off $S/cache/ 2>/dev/null || true
tar -C .carry -cJf .carry/bundle.tar.xz bundle
rm -rf $S
du -h .carry/bundle.tar.xz
