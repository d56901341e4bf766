#!/usr/bin/env bash
# GPU benchmark (make bench-gpu, or on the GPU machine through the bundle):
# type2-inexact at A = B = 256 with --device gpu on the teddy (full, 20
# samples), the cube (162K tets, 3 samples) and the skull (130K tets;
# BENCH_SKULL_SAMPLES, default 168), reporting seconds per outer iteration
# and its forward / adjoint parts from iterations.csv. BENCH_GPU_PROBLEMS
# picks a subset ("teddy cube"), BENCH_GPU_ITERS the iterations (40),
# BENCH_SKULL_ITERS the skull's (default BENCH_GPU_ITERS),
# BENCH_GPU_PRECISIONS the precisions ("double float"), BENCH_GPU_FIT_ARGS
# extra fit options (e.g. "--P 1000" to leave out the watchdog's exact CPU
# solves, which dominate the skull's wall time). A dataset already in
# OUTDIR/NAME-data is reused. Before the fits, `edbench bench-gpu` times
# the inner solvers alone per memory layout (OUTDIR/NAME-layouts.csv;
# BENCH_GPU_LAYOUT_ARGS, default "--outer 3", BENCH_GPU_LAYOUTS=0 skips
# it), and each fit then runs in the fastest layout of its precision
# (the EDBENCH_GPU_* environment of its row, scripts/gpu_fastest_layout.py;
# without the table, the default layout). The watchdog may raise A and B (a long-range
# backtrack doubles them), so the table gives s/iter both over all plain
# iterations and over those still at A = B = 256.
#   bash scripts/bench_gpu.sh EDBENCH [OUTDIR]
# EDBENCH may be "scripts/device_run.sh edbench" on the GPU machine.
set -euo pipefail
ED=($1)
OUT=${2:-results/bench-gpu}
ITERS=${BENCH_GPU_ITERS:-40}
mkdir -p "$OUT"
run() { # run NAME ITERS GENERATE-ARGS...
    local name=$1 iters=$2
    shift 2
    local t0=$(date +%s.%N)
    [ -f "$OUT/$name-data/problem.json" ] || "${ED[@]}" generate "$@" -o "$OUT/$name-data" --force -q
    local t1=$(date +%s.%N)
    echo "bench-gpu: $name generated in $(python3 -c "print('%.1f' % ($t1 - $t0))") s"
    local lay="$OUT/$name-layouts.csv" precs=${BENCH_GPU_PRECISIONS:-double float}
    if [ "${BENCH_GPU_LAYOUTS:-1}" = 1 ]; then
        local both=both
        [ "$precs" = double ] && both=double
        [ "$precs" = float ] && both=float
        # shellcheck disable=SC2086
        "${ED[@]}" bench-gpu "$OUT/$name-data" -o "$lay" --precision $both ${BENCH_GPU_LAYOUT_ARGS:---outer 3} ||
            echo "bench-gpu: $name layouts failed"
    fi
    for prec in $precs; do
        t0=$(date +%s.%N)
        local envs
        envs=$(python3 "$(dirname "$0")/gpu_fastest_layout.py" "$lay" "$prec")
        echo "bench-gpu: $name $prec fit layout: ${envs:-default}"
        # shellcheck disable=SC2086
        env $envs "${ED[@]}" fit "$OUT/$name-data" --method type2-inexact --device gpu --precision $prec \
            --A 256 --B 256 --iters "$iters" ${BENCH_GPU_FIT_ARGS:-} -o "$OUT/$name-$prec" --force -q ||
            echo "bench-gpu: $name $prec failed"
        t1=$(date +%s.%N)
        echo "bench-gpu: $name $prec: $(python3 -c "print('%.1f' % ($t1 - $t0))") s"
    done
}
for p in ${BENCH_GPU_PROBLEMS:-teddy cube skull}; do
    case $p in
    teddy) run teddy "$ITERS" teddy ;;
    cube) run cube "$ITERS" cube ;;
    skull) run skull "${BENCH_SKULL_ITERS:-$ITERS}" skull --samples "${BENCH_SKULL_SAMPLES:-168}" ;;
    *) echo "bench-gpu: unknown problem '$p'" >&2 && exit 2 ;;
    esac
done
python3 - "$OUT" <<'PY' | tee "$OUT/table.md"
import csv, json, os, sys
out = sys.argv[1]
print("| problem | precision | tets | samples | iterations | s/iter (median) | forward s/iter | adjoint s/iter | A = B at the end | s/iter at A = B = 256 | forward / adjoint s at 256 | final obj_exact | k_rel_err |")
print("|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
for name in ("teddy", "cube", "skull"):
    for prec in ("double", "float"):
        run = os.path.join(out, "%s-%s" % (name, prec))
        if not os.path.exists(os.path.join(out, name + "-data")):
            continue
        if not os.path.exists(run + "/summary.json"):
            print("| %s | %s | | | | failed | | | | | | | |" % (name, prec))
            continue
        rows = list(csv.DictReader(open(run + "/iterations.csv")))
        info = json.load(open(run + "/summary.json"))
        meta = json.load(open(run + "/meta.json"))
        dt = sorted(float(b["time_s"]) - float(a["time_s"]) for a, b in zip(rows[1:], rows[2:])
                    if not b["event"])
        fw = sorted(float(r["forward_s"]) for r in rows[2:] if not r["event"])
        ad = sorted(float(r["adjoint_s"]) for r in rows[2:] if not r["event"])
        med = lambda v: v[len(v) // 2] if v else float("nan")
        # plain iterations still at A = B = 256 (before any long-range backtrack)
        at256 = [(a, b) for a, b in zip(rows[1:], rows[2:]) if not b["event"] and b["A"] == "256" and b["B"] == "256"]
        dt256 = sorted(float(b["time_s"]) - float(a["time_s"]) for a, b in at256 if b["backtracks"] == "0")
        fa256 = sorted((float(b["forward_s"]), float(b["adjoint_s"])) for a, b in at256 if b["backtracks"] == "0")
        ds = json.load(open(os.path.join(out, name + "-data/problem.json")))
        nt = sum(1 for l in open(os.path.join(out, name + "-data/mesh.ele")) if l.strip() and not l.startswith("#")) - 1
        fa = med(fa256) if fa256 else (float("nan"), float("nan"))
        print("| %s | %s | %d | %d | %d | %.4f | %.4f | %.4f | %s | %.4f (%d) | %.4f / %.4f | %.4e | %.4f |" % (
              name, prec, nt, ds["samples"], info["iterations"], med(dt), med(fw), med(ad), rows[-1]["A"],
              med(dt256), len(dt256), fa[0], fa[1], info["obj_exact_final"] or float("nan"),
              info["k_rel_err_final"] or float("nan")))
first = True
for name in ("teddy", "cube", "skull"):
    path = os.path.join(out, name + "-layouts.csv")
    if not os.path.exists(path):
        continue
    if first:
        print()
        print("Inner solvers alone (edbench bench-gpu, at k0), per memory layout:")
        print()
        print("| problem | precision | layout | forward s | adjoint s | outer s | forward GB/s | adjoint GB/s | peak GB/s | misfit diff | gradient diff |")
        print("|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|")
        first = False
    for r in csv.DictReader(open(path)):
        print("| %s | %s | %s | %s | %s | %s | %s | %s | %s | %s | %s |" % (
            name, r["precision"], r["layout"], r["forward_s"], r["adjoint_s"], r["outer_s"],
            r["forward_gbs"], r["adjoint_gbs"], r["peak_gbs"], r["misfit_rel_diff"], r["grad_rel_diff"]))
PY
