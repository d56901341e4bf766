#!/usr/bin/env bash
# SQP against the descent methods on a small teddy: sqp-ipopt with the exact
# Lagrangian Hessian and with --ipopt-hessian limited-memory, type1-exact
# --lbfgs and type2-inexact, each with the same wall-clock budget, under
# /usr/bin/time -v for the peak memory.
#
#   bash scripts/bench_sqp.sh PATH/TO/edbench
#
# Environment:
#   BENCH_SQP_BUDGET   seconds per method (default 900)
#   BENCH_SQP_TARGET   exact objective to reach (default: the worst final exact
#                      objective of the four runs)
#   BENCH_SQP_TETS     teddy size (default 8000), BENCH_SQP_SAMPLES (default 2)
#   BENCH_SQP_OUT      output folder (default results/bench-sqp, from the
#                      repository root)
#   BENCH_SQP_TABLE_ONLY=1  rebuild the table from the runs already there
#
# Writes, under BENCH_SQP_OUT: data/ (the dataset), <method>/ (run folders),
# <method>.log (progress), <method>.time (/usr/bin/time -v), table.md and
# table.csv. Two targets: the worst final exact objective of the four (or
# BENCH_SQP_TARGET), and "near-best", 1.01 x the best final. A method's time
# to a target is the first time_s of its iterations.csv at which obj_exact
# <= target (the SQP runs use --P 1, an
# exact forward solve at every Ipopt iteration, kept out of time_s; the
# descent methods have obj_exact wherever they evaluate it exactly).
set -euo pipefail

BENCH_NAME=bench-sqp
# shellcheck source=scripts/bench_common.sh
source "$(dirname "${BASH_SOURCE[0]}")/bench_common.sh" "$@"
[ -x /usr/bin/time ] || die "/usr/bin/time is missing (Debian package 'time': bash scripts/deps.sh)"
"$EDBENCH" fit --help 2>/dev/null | grep -q sqp-ipopt || die "this edbench has no sqp-ipopt method"

BUDGET=${BENCH_SQP_BUDGET:-900}
TARGET=${BENCH_SQP_TARGET:-}
TETS=${BENCH_SQP_TETS:-8000}
SAMPLES=${BENCH_SQP_SAMPLES:-2}
OUT=${BENCH_SQP_OUT:-results/bench-sqp}
DATA=$OUT/data
python3 -c "import sys; assert float(sys.argv[1]) > 0" "$BUDGET" 2>/dev/null ||
    die "BENCH_SQP_BUDGET must be a positive number of seconds, got '$BUDGET'"
[ -z "$TARGET" ] || python3 -c "import sys; assert float(sys.argv[1]) > 0" "$TARGET" 2>/dev/null ||
    die "BENCH_SQP_TARGET must be a positive number, got '$TARGET'"
mkdir -p "$OUT" || die "cannot create $OUT"

GEN_ARGS=(teddy --tets "$TETS" --samples "$SAMPLES")
WANT="generate ${GEN_ARGS[*]}"
if [ -f "$OUT/data.args" ] && [ "$(cat "$OUT/data.args")" = "$WANT" ] &&
    "$EDBENCH" info "$DATA" >/dev/null 2>&1; then
    step "dataset: reusing $DATA"
else
    step "dataset: $WANT"
    rm -f "$OUT/data.args"
    "$EDBENCH" generate "${GEN_ARGS[@]}" --force -o "$DATA" >"$OUT/generate.log" 2>&1 || {
        tail -n 5 "$OUT/generate.log" >&2
        die "generate failed (see $OUT/generate.log)"
    }
    echo "$WANT" >"$OUT/data.args"
fi
"$EDBENCH" info "$DATA" | head -n 1

# name | fit arguments
RUNS=(
    "sqp-exact|--method sqp-ipopt --P 1"
    "sqp-limited-memory|--method sqp-ipopt --ipopt-hessian limited-memory --P 1"
    "type1-exact-lbfgs|--method type1-exact --lbfgs"
    "type2-inexact|--method type2-inexact"
)
for r in "${RUNS[@]}"; do
    [ "${BENCH_SQP_TABLE_ONLY:-0}" = 1 ] && break
    name=${r%%|*}
    read -r -a args <<<"${r#*|}"
    step "$name: fit ${args[*]} --time-limit $BUDGET"
    rc=0
    /usr/bin/time -v -o "$OUT/$name.time" "$EDBENCH" fit "$DATA" "${args[@]}" --iters 100000 \
        --time-limit "$BUDGET" --force -o "$OUT/$name" >"$OUT/$name.log" 2>&1 || rc=$?
    [ $rc -eq 0 ] || {
        tail -n 5 "$OUT/$name.log" >&2
        die "$name failed with status $rc (see $OUT/$name.log)"
    }
    tail -n 1 "$OUT/$name.log"
done

python3 - "$OUT" "$TARGET" "$BUDGET" "$WANT" "${RUNS[@]}" <<'EOF'
import csv, json, os, platform, sys

out, target, budget, want = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4]
names = [r.split("|")[0] for r in sys.argv[5:]]
args = {r.split("|")[0]: r.split("|")[1] for r in sys.argv[5:]}
rows = {}
for n in names:
    with open(os.path.join(out, n, "iterations.csv")) as f:
        rows[n] = [r for r in csv.DictReader(f)]
    summ = json.load(open(os.path.join(out, n, "summary.json")))
    rss = None
    for line in open(os.path.join(out, n + ".time")):
        if "Maximum resident set size" in line:
            rss = int(line.split(":")[1]) / 1024.0
    rows[n] = (rows[n], summ, rss)

finals = {n: rows[n][1]["obj_exact_final"] for n in names}
target = float(target) if target else max(finals.values())
src = "given" if sys.argv[2] else "worst final of the four"
close = 1.01 * min(finals.values())

def reach(rs, c):
    for r in rs:
        if r["obj_exact"] and float(r["obj_exact"]) <= c * (1 + 1e-9):
            return float(r["time_s"]), int(r["iter"])
    return None, None

cpu = "unknown"
try:
    for line in open("/proc/cpuinfo"):
        if line.startswith("model name"):
            cpu = line.split(":", 1)[1].strip()
            break
except OSError:
    pass
mem = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**30
lines = [
    "# SQP against descent on the small teddy",
    "",
    f"Dataset: `edbench {want}`. Budget {budget} s per method. "
    f"Machine: {cpu}, {os.cpu_count()} cores, {mem:.0f} GiB.",
    f"Target exact objective: {target:.6e} ({src}); "
    f"near-best: {close:.6e} (1.01 x the best final).",
    "",
    "| method | fit arguments | time to target (s) | iterations to target | "
    "time to near-best (s) | iterations to near-best | iterations | "
    "time (s) | final exact objective | stop | peak RSS (MiB) |",
    "|---|---|---|---|---|---|---|---|---|---|---|",
]
csvrows = []
for n in names:
    rs, summ, rss = rows[n]
    t, it = reach(rs, target)
    t2, it2 = reach(rs, close)
    ts = f"{t:.1f}" if t is not None else "not reached"
    its = str(it) if it is not None else "-"
    ts2 = f"{t2:.1f}" if t2 is not None else "not reached"
    its2 = str(it2) if it2 is not None else "-"
    rsss = f"{rss:.0f}" if rss is not None else "?"
    lines.append(
        f"| {n} | `{args[n]}` | {ts} | {its} | {ts2} | {its2} | {summ['iterations']} | "
        f"{summ['time_s']:.1f} | {summ['obj_exact_final']:.6e} | {summ['stop_reason']} | "
        f"{rsss} |")
    csvrows.append([n, t if t is not None else "", it if it is not None else "",
                    t2 if t2 is not None else "", it2 if it2 is not None else "",
                    summ["iterations"], summ["time_s"], summ["obj_exact_final"],
                    summ["stop_reason"], rss if rss is not None else ""])
lines += ["", "Time excludes the exact objective evaluations made only for scoring; "
          "peak RSS is /usr/bin/time's maximum resident set size of the whole fit."]
open(os.path.join(out, "table.md"), "w").write("\n".join(lines) + "\n")
with open(os.path.join(out, "table.csv"), "w", newline="") as f:
    w = csv.writer(f)
    w.writerow(["method", "time_to_target_s", "iters_to_target", "time_to_near_best_s",
                "iters_to_near_best", "iterations", "time_s",
                "obj_exact_final", "stop_reason", "peak_rss_mib"])
    w.writerows(csvrows)
print("\n".join(lines))
EOF
step "wrote $OUT/table.md"
