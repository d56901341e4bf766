#!/usr/bin/env bash
# The `make bench` main job (CPU): a reduced teddy, four descent methods and
# SQP (sqp-ipopt, which fits this size in memory: about 1 GiB) with
# the same wall-clock budget each, a convergence plot and a table.
#
#   bash scripts/bench_cpu.sh PATH/TO/edbench
#
# Environment:
#   BENCH_BUDGET  seconds per method (default 150)
#   BENCH_OUT     output folder (default results/bench-cpu; a relative path is taken
#                 from the repository root, where the script runs)
#
# Writes, under BENCH_OUT:
#   data/                       the dataset (generate teddy --tets 8000 --samples 4 --seed 1),
#                               reused when it is already there and complete
#   <method>/                   one run folder per method (meta.json, iterations.csv, ...)
#   <method>.log                the fit's progress output
#   convergence.png, .pdf       objective against time and iteration (edbench plot)
#   table.md, table.csv         iterations, time to target, final k_rel_err, final objective,
#                               final k's distance from type1-exact --lbfgs's (compare.json)
#
# The target is 1.1 x the final exact objective of type1-exact --lbfgs; a
# method's time to target is the first time_s in its iterations.csv at which
# obj_exact <= target. Inexact methods evaluate the exact objective only at
# watchdog checks (every P iterations), so their time to target is measured
# at that granularity.
set -euo pipefail

BENCH_NAME=bench
# shellcheck source=scripts/bench_common.sh
source "$(dirname "${BASH_SOURCE[0]}")/bench_common.sh" "$@"

BUDGET=${BENCH_BUDGET:-150}
OUT=${BENCH_OUT:-results/bench-cpu}
DATA=$OUT/data
CACHE=$(dirname "$EDBENCH")/cache # meshes are cached under the build folder
GEN_ARGS=(teddy --tets 8000 --samples 4 --seed 1)
START=$(date +%s)

# ---- 1. results/ -----------------------------------------------------------
mkdir -p "$OUT" || die "cannot create $OUT"
python3 -c "import sys; b=float(sys.argv[1]); assert b > 0" "$BUDGET" 2>/dev/null ||
    die "BENCH_BUDGET must be a positive number of seconds, got '$BUDGET'"
step "edbench: $EDBENCH ($("$EDBENCH" --version 2>/dev/null || echo unknown version))"
step "output: $OUT, budget ${BUDGET} s per method"

# ---- 2. the dataset ----------------------------------------------------------
# generate writes the folder atomically, so an existing one is whole; it is
# reused only if it was made with these arguments (data.args) and loads.
STAMP="$OUT/data.args"
WANT="generate ${GEN_ARGS[*]}"
reuse=0
if [ -d "$DATA" ] && [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$WANT" ] &&
    [ -f "$DATA/truth/generator.json" ] &&
    "$EDBENCH" info "$DATA" --json >"$OUT/data.info.json" 2>/dev/null &&
    python3 -c 'import json,sys; d=json.load(open(sys.argv[1])); sys.exit(0 if d["samples"]==4 else 1)' \
        "$OUT/data.info.json"; then
    reuse=1
fi
if [ $reuse = 1 ]; then
    step "dataset: reusing $DATA"
else
    step "dataset: $WANT -o $DATA"
    rm -f "$STAMP"
    t0=$(date +%s)
    "$EDBENCH" generate "${GEN_ARGS[@]}" --cache "$CACHE" --force -o "$DATA" >"$OUT/generate.log" 2>&1 || {
        tail -n 5 "$OUT/generate.log" >&2
        die "generating the teddy failed (full output: $OUT/generate.log)"
    }
    echo "$WANT" >"$STAMP"
    "$EDBENCH" info "$DATA" --json >"$OUT/data.info.json" || die "$DATA: generated, but info cannot load it"
    step "dataset: done in $(($(date +%s) - t0)) s"
fi
step "dataset: $("$EDBENCH" info "$DATA")"

# ---- 3. the four methods -----------------------------------------------------
# One line about a finished run, from its summary.json.
summarize() {
    python3 - "$1" <<'PY'
import json, sys
s = json.load(open(sys.argv[1]))
def g(k, f):
    v = s.get(k)
    return f % v if isinstance(v, (int, float)) else "n/a"
print("%s: %s iterations in %s s (%s); exact objective %s -> %s, k_rel_err %s -> %s" % (
    s.get("method"), s.get("iterations"), g("time_s", "%.1f"), s.get("stop_reason"),
    g("obj_exact_initial", "%.4e"), g("obj_exact_final", "%.4e"),
    g("k_rel_err_initial", "%.4f"), g("k_rel_err_final", "%.4f")))
PY
}
# name | fit arguments
METHODS=(
    "type1-exact-lbfgs|--method type1-exact --lbfgs"
    "type1-inexact|--method type1-inexact"
    "type2-inexact|--method type2-inexact"
    "type3-inexact|--method type3-inexact"
    "sqp-ipopt|--method sqp-ipopt"
)
i=0
for m in "${METHODS[@]}"; do
    i=$((i + 1))
    name=${m%%|*}
    read -r -a args <<<"${m#*|}"
    step "fit $i/${#METHODS[@]}: ${args[*]} --time-limit $BUDGET -> $OUT/$name"
    t0=$(date +%s)
    if ! "$EDBENCH" fit "$DATA" "${args[@]}" --time-limit "$BUDGET" --force -o "$OUT/$name" \
        >"$OUT/$name.log" 2>&1; then
        tail -n 5 "$OUT/$name.log" >&2
        die "fit ${args[*]} failed (full output: $OUT/$name.log)"
    fi
    [ -f "$OUT/$name/summary.json" ] || die "$OUT/$name: the fit wrote no summary.json"
    step "fit $i/${#METHODS[@]}: $(summarize "$OUT/$name/summary.json") [$(($(date +%s) - t0)) s wall]"
done

# ---- 4. the plot -------------------------------------------------------------
RUNS=()
for m in "${METHODS[@]}"; do RUNS+=("$OUT/${m%%|*}"); done
TITLE="reduced teddy ($(python3 -c 'import json,sys; d=json.load(open(sys.argv[1])); print("%d tets, %d samples" % (d["tets"], d["samples"]))' "$OUT/data.info.json")), ${BUDGET} s per method"
# A failed plot is reported at the end: the table is still written first.
PLOT_ERR=""
rm -rf "$OUT/convergence.png" "$OUT/convergence.pdf" "$OUT/convergence.gp" "$OUT/convergence.data"
for ext in png pdf; do
    step "plot: $OUT/convergence.$ext"
    if ! "$EDBENCH" plot "${RUNS[@]}" --title "$TITLE" -o "$OUT/convergence.$ext"; then
        PLOT_ERR="plotting $OUT/convergence.$ext failed (see the message above; script and data: $OUT/convergence.gp, $OUT/convergence.data/)"
        echo "bench: error: $PLOT_ERR" >&2
        break
    fi
done

# ---- 5. the table ------------------------------------------------------------
# each final k's distance from type1-exact --lbfgs's (the paper's Fig. 4)
"$EDBENCH" compare "${RUNS[@]}" --json >"$OUT/compare.json.tmp" ||
    die "edbench compare of the runs failed"
mv "$OUT/compare.json.tmp" "$OUT/compare.json"
step "table: $OUT/table.md, $OUT/table.csv"
CPU=$(sed -n 's/^model name[[:space:]]*:[[:space:]]*//p' /proc/cpuinfo 2>/dev/null | head -n 1)
[ -n "$CPU" ] || CPU=$(uname -m)
NPROC=$(nproc)
DATE=$(date -u +"%Y-%m-%d %H:%M:%S UTC")
VERSION=$("$EDBENCH" --version 2>/dev/null || echo "edbench unknown")
python3 - "$OUT" "$BUDGET" "$CPU" "$NPROC" "$DATE" "$VERSION" "${METHODS[@]}" <<'EOF'
import csv, json, math, os, sys

out, budget, cpu, nproc, date, version = sys.argv[1:7]
methods = [m.split("|", 1) for m in sys.argv[7:]]

def fail(msg):
    sys.stderr.write("bench: error: %s\n" % msg)
    sys.exit(1)

def num(s):
    s = (s or "").strip()
    if not s:
        return None
    try:
        v = float(s)
    except ValueError:
        return None
    return v if math.isfinite(v) else None

def load_rows(path):
    try:
        with open(path, newline="") as f:
            r = csv.DictReader(f)
            for col in ("time_s", "obj_exact"):
                if col not in (r.fieldnames or []):
                    fail("%s: no '%s' column" % (path, col))
            return list(r)
    except OSError as e:
        fail("%s: %s" % (path, e))

runs = []
for name, args in methods:
    d = os.path.join(out, name)
    try:
        s = json.load(open(os.path.join(d, "summary.json")))
    except (OSError, ValueError) as e:
        fail("%s/summary.json: %s" % (d, e))
    runs.append((name, args, s, load_rows(os.path.join(d, "iterations.csv"))))

try:
    dist = {os.path.basename(r["run"]): r["dist"] for r in json.load(open(os.path.join(out, "compare.json")))["runs"]}
except (OSError, ValueError, KeyError) as e:
    fail("%s/compare.json: %s" % (out, e))
dist[runs[0][0]] = 0.0

base = runs[0][2].get("obj_exact_final")
if not isinstance(base, (int, float)) or not math.isfinite(base):
    fail("%s: no final exact objective, so there is no target" % runs[0][0])
target = 1.1 * base

def fmt(v, f):
    return f % v if isinstance(v, (int, float)) and math.isfinite(v) else "n/a"

table = []
for name, args, s, rows in runs:
    ttt = None
    for r in rows:
        t, c = num(r.get("time_s")), num(r.get("obj_exact"))
        if t is not None and c is not None and c <= target:
            ttt = t
            break
    table.append({
        "method": args.replace("--method ", ""),
        "iterations": s.get("iterations"),
        "time_to_target": fmt(ttt, "%.2f") if ttt is not None else "not reached",
        "k_rel_err_final": fmt(s.get("k_rel_err_final"), "%.4f"),
        "obj_exact_final": fmt(s.get("obj_exact_final"), "%.6e"),
        "k_dist": fmt(dist.get(name), "%.4f"),
        "time_s": fmt(s.get("time_s"), "%.1f"),
        "stop_reason": s.get("stop_reason", ""),
    })

with open(os.path.join(out, "table.csv.tmp"), "w", newline="") as f:
    w = csv.writer(f)
    w.writerow(["method", "iterations", "time_to_target_s", "k_rel_err_final", "obj_exact_final",
                "k_dist_to_first"])
    for t in table:
        w.writerow([t["method"], t["iterations"], t["time_to_target"], t["k_rel_err_final"],
                    t["obj_exact_final"], t["k_dist"]])
os.replace(os.path.join(out, "table.csv.tmp"), os.path.join(out, "table.csv"))

try:
    info = json.load(open(os.path.join(out, "data.info.json")))
    ds = "%d tets, %d vertices, %d samples, %d markers per sample, parameter %s, %s" % (
        info["tets"], info["vertices"], info["samples"], info["markers"], info["parameter"],
        info["model"])
except (OSError, ValueError, KeyError):
    ds = "?"
md = []
md.append("# CPU benchmark: reduced teddy")
md.append("")
md.append("- machine: %s, %s cores (nproc)" % (cpu, nproc))
md.append("- date: %s" % date)
md.append("- build: %s" % version)
md.append("- dataset: `generate teddy --tets 8000 --samples 4 --seed 1` (%s)" % ds)
md.append("- budget: %s s wall-clock per method (`--time-limit`)" % budget)
md.append("- target: 1.1 x the final exact objective of type1-exact --lbfgs = %.6e" % target)
md.append("")
hdr = ["method", "iterations", "time to target (s)", "final k_rel_err", "final exact objective",
       "k distance from the first"]
md.append("| " + " | ".join(hdr) + " |")
md.append("|" + "|".join(["---"] + ["---:"] * (len(hdr) - 1)) + "|")
for t in table:
    md.append("| %s | %s | %s | %s | %s | %s |" % (t["method"], t["iterations"], t["time_to_target"],
                                                  t["k_rel_err_final"], t["obj_exact_final"],
                                                  t["k_dist"]))
md.append("")
md.append("Time to target: the first `time_s` in the run's iterations.csv with `obj_exact` <= target.")
md.append("Inexact methods compute the exact objective only at watchdog checks (every P iterations),")
md.append("so their time to target is resolved only to that granularity.")
md.append("k distance: ||k - k_first|| / ||k_first|| of the final k against the first method's")
md.append("(`edbench compare`, the paper's Fig. 4: converged methods reach nearly the same k).")
md.append("")
md.append("Stop reasons: " + "; ".join("%s: %s (%s s)" % (t["method"], t["stop_reason"], t["time_s"])
                                      for t in table) + ".")
md.append("")
md.append("![convergence](convergence.png)")
text = "\n".join(md) + "\n"
with open(os.path.join(out, "table.md.tmp"), "w") as f:
    f.write(text)
os.replace(os.path.join(out, "table.md.tmp"), os.path.join(out, "table.md"))
sys.stdout.write(text)
EOF

[ -z "$PLOT_ERR" ] || die "$PLOT_ERR"
step "done in $(($(date +%s) - START)) s: $OUT/table.md, $OUT/convergence.png"
