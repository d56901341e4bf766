#!/usr/bin/env bash
# One call on the GPU machine (through the bundle, scripts/device_bundle.sh),
# for the GPU issue's table. Steps, in the order of $LAYOUT_STEPS (default
# "test teddy agree exact moved skull fits ncu"; a call cut short by its time limit
# still returns what the steps before wrote):
#   test   test_gpu (the CUDA solvers against the CPU on the small cube);
#   NAME   edbench bench-gpu per memory layout on problem NAME (teddy, cube,
#          skull; datasets carried as .carry/NAME-data.tar.xz, the teddy
#          (full size, 20 samples) and the cube (162K tets, 3 samples)
#          generated here otherwise), options
#          $LAYOUT_ARGS (default "--outer 3"), for the skull
#          $LAYOUT_SKULL_ARGS (2 outer iterations, 4 layouts); NAME@BIN
#          the same with the bundle's program BIN (BUNDLE_EXTRA_BINS of
#          scripts/device_bundle.sh), into NAME-layouts-BIN.csv, options
#          $LAYOUT_BIN_ARGS (default those of NAME);
#   agree  the small-teddy CPU/GPU agreement (tests/emu_fit_gpu.sh,
#          type2-inexact with gradient descent and with --lbfgs);
#   exact  the same for type2-exact and type3-exact (solves to the
#          Chebyshev tolerance on the device) on the small cube;
#   moved  float on the GPU against double on the CPU on a copy of the
#          small cube moved 1000 m from the origin (tests/emu_gpu_translated.sh);
#   fits   on the teddy, type2-inexact fits at A = B = 256 for
#          $LAYOUT_FIT_TIME seconds (default 30) each, in the fastest layout
#          of the teddy's table, for s/iter and time to a k error:
#          $LAYOUT_FIT_RUNS (default "float:gd float:lbfgs"; PRECISION:gd|lbfgs);
#   ncu    while the call is younger than $LAYOUT_NCU_UNTIL s (420): Nsight
#          Compute on the float tet, gather and vertex kernels of dataset
#          $LAYOUT_NCU_DATA (default teddy), per layout of $LAYOUT_NCU_LAYOUTS
#          (default the batched ones).
#   bash scripts/device_layouts.sh OUTDIR
set -u
cd "$(dirname "$0")/.."
OUT=${1:?usage: device_layouts.sh OUTDIR}
E="bash scripts/device_run.sh edbench"
W=/tmp/edbench-layouts
mkdir -p "$OUT" $W
T0=$SECONDS
nvidia-smi --query-gpu=name,memory.total --format=csv,noheader
lscpu | grep -E 'Model name|^CPU\(s\)'

step_test() {
    EDBENCH_GPU_BENCH_RES=0 timeout 120 bash scripts/device_run.sh test_gpu >"$OUT/test_gpu.log" 2>&1
    echo "test_gpu: exit $?, $(tail -n 1 "$OUT/test_gpu.log"), at $((SECONDS - T0)) s"
}

step_agree() {
    OMP_NUM_THREADS=8 EMU_FIT_DATA="teddy --tets 8000 --samples 4" \
        EMU_FIT_METHODS="type2-inexact type2-inexact+lbfgs" \
        timeout 240 bash tests/emu_fit_gpu.sh "$E" "$E" "$OUT/accept" >"$OUT/accept.log" 2>&1
    echo "agreement: exit $?, at $((SECONDS - T0)) s"
    tail -n 8 "$OUT/accept.log"
}

step_exact() {
    OMP_NUM_THREADS=8 EMU_FIT_METHODS="type2-exact type3-exact" \
        timeout 150 bash tests/emu_fit_gpu.sh "$E" "$E" "$OUT/exact" >"$OUT/exact.log" 2>&1
    echo "exact agreement: exit $?, at $((SECONDS - T0)) s"
    tail -n 6 "$OUT/exact.log"
}

step_moved() {
    OMP_NUM_THREADS=8 timeout 120 bash tests/emu_gpu_translated.sh "$E" "$E" >"$OUT/moved.log" 2>&1
    echo "moved-copy agreement: exit $?, at $((SECONDS - T0)) s"
    tail -n 3 "$OUT/moved.log"
}

step_problem() {
    local p=$1 f=.carry/$1-data.tar.xz args bin=${2:-edbench} tag=${2:+-$2}
    if [ ! -f "$W/$p-data/problem.json" ]; then
        if [ -f "$f" ]; then
            tar -C $W -xJf "$f"
        elif [ "$p" = teddy ]; then
            $E generate teddy --samples 20 -o $W/teddy-data --force -q
        elif [ "$p" = cube ]; then
            $E generate cube --samples 3 -o $W/cube-data --force -q
        fi
    fi
    echo "$p dataset ready at $((SECONDS - T0)) s"
    args=${LAYOUT_ARGS:---outer 3}
    [ -n "$tag" ] && args=${LAYOUT_BIN_ARGS:-$args}
    [ "$p" = skull ] && args=${LAYOUT_SKULL_ARGS:---outer 2 --layouts morton-atomic,morton-gather,morton-atomic-batch,morton-gather-batch}
    # shellcheck disable=SC2086
    bash scripts/device_run.sh "$bin" bench-gpu "$W/$p-data" -o "$OUT/$p-layouts$tag.csv" $args 2>&1 |
        tee "$OUT/$p-layouts$tag.log"
    echo "$p layouts done at $((SECONDS - T0)) s"
}

step_fits() {
    [ -f "$OUT/teddy-layouts.csv" ] || {
        echo "fits: no teddy table (run the teddy step first)"
        return
    }
    local run prec name envs upd
    for run in ${LAYOUT_FIT_RUNS:-float:gd float:lbfgs}; do
        prec=${run%%:*}
        upd=()
        [ "${run#*:}" = lbfgs ] && upd=(--lbfgs)
        envs=$(python3 scripts/gpu_fastest_layout.py "$OUT/teddy-layouts.csv" "$prec")
        echo "teddy $run fit in: ${envs:-the default layout}"
        name=teddy-fit-$prec-${run#*:}
        # shellcheck disable=SC2086
        env $envs $E fit $W/teddy-data --method type2-inexact "${upd[@]}" --device gpu \
            --precision "$prec" --A 256 --B 256 --iters 100000 --time-limit "${LAYOUT_FIT_TIME:-30}" \
            -o "$OUT/$name" --force -q >"$OUT/$name.log" 2>&1
        echo "teddy $run fit: exit $?, at $((SECONDS - T0)) s"
        cut -d, -f1-4,8,9,12-15 "$OUT/$name/iterations.csv" | sed -n '1,4p;$p'
    done
}

step_ncu() {
    local lay d=${LAYOUT_NCU_DATA:-teddy}
    command -v ncu >/dev/null && [ -f $W/$d-data/problem.json ] || {
        echo "ncu: no ncu or no $d dataset"
        return
    }
    for lay in ${LAYOUT_NCU_LAYOUTS:-morton-atomic-batch morton-gather-batch}; do
        [ $((SECONDS - T0)) -gt "${LAYOUT_NCU_UNTIL:-420}" ] && break
        timeout 90 ncu --target-processes all -k 'regex:k_tet|k_gather|k_vec|k_decide' \
            --launch-skip 400 --launch-count 8 --section SpeedOfLight --section Occupancy \
            --section MemoryWorkloadAnalysis --section LaunchStats --section WarpStateStats \
            $E bench-gpu $W/$d-data -o "$W/ncu-$lay.csv" --outer 1 --precision float \
            --layouts "$lay" >"$OUT/ncu-$d-$lay.txt" 2>&1
        echo "ncu $d $lay: exit $?, at $((SECONDS - T0)) s"
    done
}

for s in ${LAYOUT_STEPS:-test teddy agree exact moved skull fits ncu}; do
    case $s in
    test | agree | exact | moved | fits | ncu) "step_$s" ;;
    teddy | cube | skull) step_problem "$s" ;;
    teddy@* | cube@* | skull@*) step_problem "${s%@*}" "${s#*@}" ;;
    *) echo "device_layouts.sh: unknown step '$s'" >&2 ;;
    esac
done
echo "done at $((SECONDS - T0)) s"
