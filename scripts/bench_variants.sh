#!/usr/bin/env bash
# `make bench-variants`: the descent variants side by side on a reduced teddy,
# each fit with the same wall-clock budget and one thread.
#
#   bash scripts/bench_variants.sh PATH/TO/edbench
#
# Groups (every run is a `fit --method ... --threads 1 --time-limit BUDGET`):
#   pairs  exact vs inexact twins: type1, type2, type3 (gradient descent)
#   lbfgs  the same six methods with --lbfgs
#   precond  the same six methods with --precond gn-diag (gradient descent
#          along the Gauss-Newton diagonal's M^-1 g)
#   precond-lbfgs  the six with --lbfgs --precond gn-diag
#   eta    type2-inexact with --eta 0, 0.9, 1 and opt
#   dual   type2-inexact with --dual-step off, on (ratio 1.5) and --dual-ratio 3
#   gamma  type2-inexact with --gamma auto and 0 (the strict Armijo condition)
#   refresh  type2-inexact with --ls-refresh on and off
#   regrow  type2-inexact with --cap-regrow on and off
# type2-inexact with its defaults (eta opt, dual step on with ratio 1.5, gamma
# auto, objective refresh and cap regrow on) is run once and appears in every group.
#
# Environment:
#   BENCH_VARIANTS_TIME  seconds per fit (default 60)
#   BENCH_VARIANTS_GROUPS  the groups to run, e.g. "pairs lbfgs" (default: all);
#                        only the runs that these groups show are fitted
#   BENCH_VARIANTS_JOBS  fits at a time (default 1). With 2, the twins of a
#                        pair run side by side, so both see the same load.
#   BENCH_VARIANTS_FIT   0: fit nothing, only redo the plots and the table from
#                        the run folders already there (default 1)
#   BENCH_VARIANTS_OUT   output folder (default results/bench-variants; a relative
#                        path is taken from the repository root, where the script runs)
#
# Writes, under BENCH_VARIANTS_OUT:
#   data/                 the dataset (generate teddy --tets 8000 --samples 4 --seed 1),
#                         reused when it is already there and was made with these arguments
#   <run>/                one run folder per fit (iterations.csv, summary.json, ...)
#   <run>.log             the fit's progress output
#   groups/<group>/       links to the group's run folders, named as in the plots
#   <group>.png           objective against time and iteration (edbench plot)
#   table.md, table.csv   one row per run (see the notes at the end of table.md)
set -euo pipefail

BENCH_NAME=bench-variants
# shellcheck source=scripts/bench_common.sh
source "$(dirname "${BASH_SOURCE[0]}")/bench_common.sh" "$@"

BUDGET=${BENCH_VARIANTS_TIME:-60}
OUT=${BENCH_VARIANTS_OUT:-results/bench-variants}
DATA=$OUT/data
CACHE=$(dirname "$EDBENCH")/cache # meshes are cached under the build folder
GEN_ARGS=(teddy --tets 8000 --samples 4 --seed 1)
START=$(date +%s)

python3 -c "import sys; b=float(sys.argv[1]); assert b > 0" "$BUDGET" 2>/dev/null ||
    die "BENCH_VARIANTS_TIME must be a positive number of seconds, got '$BUDGET'"
mkdir -p "$OUT" || die "cannot create $OUT"
step "edbench: $EDBENCH ($("$EDBENCH" --version 2>/dev/null || echo unknown version))"
step "output: $OUT, ${BUDGET} s per fit, 1 thread"

# ---- the dataset -------------------------------------------------------------
STAMP="$OUT/data.args"
WANT="generate ${GEN_ARGS[*]}"
if [ -d "$DATA" ] && [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$WANT" ] &&
    [ -f "$DATA/truth/generator.json" ] &&
    "$EDBENCH" info "$DATA" --json >"$OUT/data.info.json" 2>/dev/null; then
    step "dataset: reusing $DATA"
else
    step "dataset: $WANT -o $DATA"
    rm -f "$STAMP"
    "$EDBENCH" generate "${GEN_ARGS[@]}" --cache "$CACHE" --force -o "$DATA" >"$OUT/generate.log" 2>&1 || {
        tail -n 5 "$OUT/generate.log" >&2
        die "generating the teddy failed (full output: $OUT/generate.log)"
    }
    echo "$WANT" >"$STAMP"
    "$EDBENCH" info "$DATA" --json >"$OUT/data.info.json" || die "$DATA: generated, but info cannot load it"
fi
step "dataset: $("$EDBENCH" info "$DATA")"

# ---- the fits ----------------------------------------------------------------
# run folder | fit arguments
# (twins next to each other: with BENCH_VARIANTS_JOBS=2 they run together)
RUNS=(
    "type1-exact|--method type1-exact"
    "type1-inexact|--method type1-inexact"
    "type2-exact|--method type2-exact"
    "type2-inexact|--method type2-inexact"
    "type3-exact|--method type3-exact"
    "type3-inexact|--method type3-inexact"
    "type1-exact-lbfgs|--method type1-exact --lbfgs"
    "type1-inexact-lbfgs|--method type1-inexact --lbfgs"
    "type2-exact-lbfgs|--method type2-exact --lbfgs"
    "type2-inexact-lbfgs|--method type2-inexact --lbfgs"
    "type3-exact-lbfgs|--method type3-exact --lbfgs"
    "type3-inexact-lbfgs|--method type3-inexact --lbfgs"
    "type1-exact-gn|--method type1-exact --precond gn-diag"
    "type1-inexact-gn|--method type1-inexact --precond gn-diag"
    "type2-exact-gn|--method type2-exact --precond gn-diag"
    "type2-inexact-gn|--method type2-inexact --precond gn-diag"
    "type3-exact-gn|--method type3-exact --precond gn-diag"
    "type3-inexact-gn|--method type3-inexact --precond gn-diag"
    "type1-exact-lbfgs-gn|--method type1-exact --lbfgs --precond gn-diag"
    "type1-inexact-lbfgs-gn|--method type1-inexact --lbfgs --precond gn-diag"
    "type2-exact-lbfgs-gn|--method type2-exact --lbfgs --precond gn-diag"
    "type2-inexact-lbfgs-gn|--method type2-inexact --lbfgs --precond gn-diag"
    "type3-exact-lbfgs-gn|--method type3-exact --lbfgs --precond gn-diag"
    "type3-inexact-lbfgs-gn|--method type3-inexact --lbfgs --precond gn-diag"
    "type2-inexact-eta0|--method type2-inexact --eta 0"
    "type2-inexact-eta0.9|--method type2-inexact --eta 0.9"
    "type2-inexact-eta1|--method type2-inexact --eta 1"
    "type2-inexact-dual-off|--method type2-inexact --dual-step off"
    "type2-inexact-dual-ratio3|--method type2-inexact --dual-ratio 3"
    "type2-inexact-gamma0|--method type2-inexact --gamma 0"
    "type2-inexact-refresh-off|--method type2-inexact --ls-refresh off"
    "type2-inexact-regrow-off|--method type2-inexact --cap-regrow off"
)
# group | label=run folder ...
GROUPS_=(
    "pairs|type1-exact=type1-exact type1-inexact=type1-inexact type2-exact=type2-exact type2-inexact=type2-inexact type3-exact=type3-exact type3-inexact=type3-inexact"
    "lbfgs|type1-exact=type1-exact-lbfgs type1-inexact=type1-inexact-lbfgs type2-exact=type2-exact-lbfgs type2-inexact=type2-inexact-lbfgs type3-exact=type3-exact-lbfgs type3-inexact=type3-inexact-lbfgs"
    "precond|type1-exact=type1-exact-gn type1-inexact=type1-inexact-gn type2-exact=type2-exact-gn type2-inexact=type2-inexact-gn type3-exact=type3-exact-gn type3-inexact=type3-inexact-gn"
    "precond-lbfgs|type1-exact=type1-exact-lbfgs-gn type1-inexact=type1-inexact-lbfgs-gn type2-exact=type2-exact-lbfgs-gn type2-inexact=type2-inexact-lbfgs-gn type3-exact=type3-exact-lbfgs-gn type3-inexact=type3-inexact-lbfgs-gn"
    "eta|eta-0=type2-inexact-eta0 eta-0.9=type2-inexact-eta0.9 eta-1=type2-inexact-eta1 eta-opt=type2-inexact"
    "dual|dual-off=type2-inexact-dual-off dual-on-ratio1.5=type2-inexact dual-on-ratio3=type2-inexact-dual-ratio3"
    "gamma|gamma-auto=type2-inexact gamma-0=type2-inexact-gamma0"
    "refresh|refresh-on=type2-inexact refresh-off=type2-inexact-refresh-off"
    "regrow|regrow-on=type2-inexact regrow-off=type2-inexact-regrow-off"
)
# the selected groups, and the runs that they show (in the order of RUNS)
JOBS=${BENCH_VARIANTS_JOBS:-1}
[[ $JOBS =~ ^[1-9][0-9]*$ ]] || die "BENCH_VARIANTS_JOBS must be a positive integer, got '$JOBS'"
if [ -n "${BENCH_VARIANTS_GROUPS:-}" ]; then
    sel=()
    for want in $BENCH_VARIANTS_GROUPS; do
        found=0
        for g in "${GROUPS_[@]}"; do
            if [ "${g%%|*}" = "$want" ]; then
                sel+=("$g")
                found=1
            fi
        done
        [ $found = 1 ] || die "BENCH_VARIANTS_GROUPS: unknown group '$want' (pairs, lbfgs, precond, precond-lbfgs, eta, dual, gamma, refresh, regrow)"
    done
    GROUPS_=("${sel[@]}")
fi
shown=" "
for g in "${GROUPS_[@]}"; do
    for lr in ${g#*|}; do shown+="${lr#*=} "; done
done
sel=()
for r in "${RUNS[@]}"; do
    [[ $shown == *" ${r%%|*} "* ]] && sel+=("$r")
done
RUNS=("${sel[@]}")
RUNS_TO_FIT=("${RUNS[@]}")

# one fit; its exit status tells the loop below whether it wrote a summary
run_fit() {
    local i=$1 name=$2 t0
    shift 2
    t0=$(date +%s)
    step "fit $i/${#RUNS[@]}: $* -> $OUT/$name"
    if ! "$EDBENCH" fit "$DATA" "$@" --threads 1 --time-limit "$BUDGET" --force \
        -o "$OUT/$name" >"$OUT/$name.log" 2>&1; then
        tail -n 5 "$OUT/$name.log" >&2
        echo "$BENCH_NAME: error: fit $* failed (full output: $OUT/$name.log)" >&2
        return 1
    fi
    if [ ! -f "$OUT/$name/summary.json" ]; then
        echo "$BENCH_NAME: error: $OUT/$name: the fit wrote no summary.json" >&2
        return 1
    fi
    step "fit $i/${#RUNS[@]}: $(tail -n 1 "$OUT/$name.log") [$(($(date +%s) - t0)) s wall]"
}
i=0
failed=0
running=0
[ "${BENCH_VARIANTS_FIT:-1}" = 1 ] || {
    step "BENCH_VARIANTS_FIT=0: no fits, the table of the runs in $OUT"
    RUNS_TO_FIT=()
}
for r in "${RUNS_TO_FIT[@]}"; do
    i=$((i + 1))
    read -r -a args <<<"${r#*|}"
    if [ "$JOBS" = 1 ]; then
        run_fit $i "${r%%|*}" "${args[@]}" || die "stopped after a failed fit"
        continue
    fi
    run_fit $i "${r%%|*}" "${args[@]}" &
    running=$((running + 1))
    if [ $running -ge "$JOBS" ]; then
        wait -n || failed=$((failed + 1))
        running=$((running - 1))
    fi
done
while [ $running -gt 0 ]; do
    wait -n || failed=$((failed + 1))
    running=$((running - 1))
done
[ $failed = 0 ] || die "$failed fit(s) failed (messages above)"

# ---- the plots ---------------------------------------------------------------
# Each group's runs are linked under groups/<group>/ with their plot labels as
# names (runs of one method get the folder name in the legend).
PLOT_ERR=""
rm -rf "$OUT/groups"
for g in "${GROUPS_[@]}"; do
    group=${g%%|*}
    mkdir -p "$OUT/groups/$group"
    dirs=()
    for lr in ${g#*|}; do
        ln -s "../../${lr#*=}" "$OUT/groups/$group/${lr%%=*}"
        dirs+=("$OUT/groups/$group/${lr%%=*}")
    done
    rm -rf "$OUT/$group.png" "$OUT/$group.gp" "$OUT/$group.data"
    step "plot: $OUT/$group.png"
    if ! "$EDBENCH" plot "${dirs[@]}" --title "bench-variants: $group (reduced teddy, ${BUDGET} s per fit, 1 thread)" \
        -o "$OUT/$group.png"; then
        PLOT_ERR="plotting $OUT/$group.png failed (see the message above)"
        echo "bench-variants: error: $PLOT_ERR" >&2
    fi
done

# ---- the table ---------------------------------------------------------------
step "table: $OUT/table.md, $OUT/table.csv"
CPU=$(sed -n 's/^model name[[:space:]]*:[[:space:]]*//p' /proc/cpuinfo 2>/dev/null | head -n 1)
[ -n "$CPU" ] || CPU=$(uname -m)
MEM=$(awk '/^MemTotal/ {printf "%.0f GiB", $2 / 1048576}' /proc/meminfo 2>/dev/null || echo "?")
python3 - "$OUT" "$BUDGET" "$CPU, $(nproc) cores (nproc), $MEM" "$(date -u +"%Y-%m-%d %H:%M:%S UTC")" \
    "$("$EDBENCH" --version 2>/dev/null || echo "edbench unknown")" "$JOBS" "${RUNS[@]}" -- "${GROUPS_[@]}" <<'EOF'
import csv, json, math, os, re, sys

out, budget, machine, date, version, jobs = sys.argv[1:7]
rest = sys.argv[7:]
sep = rest.index("--")
runs = [r.split("|", 1) for r in rest[:sep]]
groups = [g.split("|", 1) for g in rest[sep + 1:]]

def fail(msg):
    sys.stderr.write("bench-variants: error: %s\n" % msg)
    sys.exit(1)

def num(s):
    try:
        v = float((s or "").strip())
    except ValueError:
        return None
    return v if math.isfinite(v) else None

def fnum(v, f):
    return f % v if isinstance(v, (int, float)) and math.isfinite(v) else "n/a"

data = {}
for name, args in runs:
    d = os.path.join(out, name)
    try:
        s = json.load(open(os.path.join(d, "summary.json")))
        with open(os.path.join(d, "iterations.csv"), newline="") as f:
            rows = list(csv.DictReader(f))
    except (OSError, ValueError) as e:
        fail("%s: %s" % (d, e))
    exact = [(num(r.get("time_s")), num(r.get("obj_exact"))) for r in rows]
    exact = [(t, c) for t, c in exact if t is not None and c is not None]
    ev = {"pass": 0, "lrb": 0, "restart": 0}
    other = {}
    for r in rows:
        for e in re.split(r"[;+ ]+", (r.get("event") or "").strip()):
            if not e or e in ("start", "end") or e.startswith("tau3"):
                continue
            if e.startswith("watchdog-pass"):
                ev["pass"] += 1
            elif e.startswith("long-range-backtrack") or e.startswith("watchdog-backtrack"):
                ev["lrb"] += 1
            elif e.startswith("lbfgs-restart"):
                ev["restart"] += 1
            else:
                e = e.split("(")[0]
                other[e] = other.get(e, 0) + 1
    ev["other"] = ", ".join("%s %d" % kv for kv in sorted(other.items())) or "-"
    data[name] = dict(args=args, s=s, exact=exact, ev=ev)

finals = [v["s"].get("obj_exact_final") for v in data.values()]
finals = [c for c in finals if isinstance(c, (int, float)) and math.isfinite(c)]
if not finals:
    fail("no run has a final exact objective, so there is no target")
best_final = min(finals)
target = 2 * best_final

table = []
for name, args in runs:
    v = data[name]
    s = v["s"]
    c0, cf = s.get("obj_exact_initial"), s.get("obj_exact_final")
    best = min((c for _, c in v["exact"]), default=None)
    ttt = next((t for t, c in v["exact"] if c <= target), None)
    red = c0 / cf if isinstance(c0, (int, float)) and isinstance(cf, (int, float)) and cf > 0 else None
    table.append(dict(
        run=name, args=args.replace("--method ", ""), iterations=s.get("iterations"),
        final=fnum(cf, "%.4e"), best=fnum(best, "%.4e"),
        k_err=fnum(s.get("k_rel_err_final"), "%.4f"),
        ttt=fnum(ttt, "%.1f") if ttt is not None else "not reached",
        red=fnum(red, "%.2f"), red100="yes" if red is not None and red >= 100 else "no",
        passes=v["ev"]["pass"], lrb=v["ev"]["lrb"], restarts=v["ev"]["restart"],
        other=v["ev"]["other"], time_s=fnum(s.get("time_s"), "%.1f"),
        stop=s.get("stop_reason", "")))

cols = ["run", "args", "iterations", "final", "best", "k_err", "ttt", "red", "red100", "passes",
        "lrb", "restarts", "other", "time_s", "stop"]
heads = ["run", "fit arguments", "iterations", "final obj_exact", "best obj_exact",
         "final k_rel_err", "time to target (s)", "reduction C(0)/C(final)", ">= 100x",
         "watchdog passes", "watchdog rejections (long-range backtracks)", "L-BFGS restarts",
         "other events",
         "time (s)", "stop reason"]
with open(os.path.join(out, "table.csv.tmp"), "w", newline="") as f:
    w = csv.writer(f)
    w.writerow(heads)
    for t in table:
        w.writerow([t[c] for c in cols])
os.replace(os.path.join(out, "table.csv.tmp"), os.path.join(out, "table.csv"))

try:
    info = json.load(open(os.path.join(out, "data.info.json")))
    ds = "%d tets, %d vertices, %d samples, %d markers per sample, parameter %s, %s" % (
        info["tets"], info["vertices"], info["samples"], info["markers"], info["parameter"],
        info["model"])
except (OSError, ValueError, KeyError):
    ds = "?"
md = ["# Descent variants: reduced teddy, %s s per fit" % budget, "",
      "- machine: %s" % machine, "- date: %s" % date, "- build: %s" % version,
      "- dataset: `generate teddy --tets 8000 --samples 4 --seed 1` (%s)" % ds,
      "- every fit: `--threads 1 --time-limit %s`, %s" % (
          budget, "one fit at a time" if jobs == "1" else "%s fits at a time (twins side by side)" % jobs),
      "- target: 2 x the best final exact objective over all runs = %.4e" % target, ""]

def emit(rows):
    md.append("| " + " | ".join(heads[:-2]) + " |")
    md.append("|" + "|".join(["---", "---"] + ["---:"] * (len(heads) - 4)) + "|")
    for t in rows:
        md.append("| " + " | ".join(str(t[c]) for c in cols[:-2]) + " |")
    md.append("")

by_run = {t["run"]: t for t in table}
for gname, members in groups:
    md.append("## %s" % gname)
    md.append("")
    md.append("![%s](%s.png)" % (gname, gname))
    md.append("")
    rows = []
    for lr in members.split():
        label, run = lr.split("=", 1)
        t = dict(by_run[run])
        t["run"] = label if label == run else "%s (%s)" % (label, run)
        rows.append(t)
    emit(rows)

# The paper's central claim, pair by pair (section 6, Fig. 5): does the
# inexact twin reach its exact twin's final exact objective (within 10%)
# sooner than the exact twin does? Also type3-inexact against type1-exact
# (Fig. 5d). Per group that holds both members of a pair.
claims = []
for gname, members in groups:
    lab = dict(lr.split("=", 1) for lr in members.split())
    for ex, inx in (("type1-exact", "type1-inexact"), ("type2-exact", "type2-inexact"),
                    ("type3-exact", "type3-inexact"), ("type1-exact", "type3-inexact")):
        if ex not in lab or inx not in lab:
            continue
        a, b = data[lab[ex]], data[lab[inx]]
        cf = a["s"].get("obj_exact_final")
        if not isinstance(cf, (int, float)) or not math.isfinite(cf):
            continue
        bound = 1.1 * cf
        t_ex = next((t for t, c in a["exact"] if c <= bound), None)
        t_in = next((t for t, c in b["exact"] if c <= bound), None)
        per = lambda v: (v["s"].get("time_s") or 0) / max(1, v["s"].get("iterations") or 1)
        claims.append([gname, "%s vs %s" % (inx, ex), "%.4e" % cf, fnum(t_ex, "%.1f"),
                       fnum(t_in, "%.1f") if t_in is not None else "not reached",
                       "yes" if t_in is not None and t_ex is not None and t_in < t_ex else "no",
                       "%d / %d" % (b["s"].get("iterations") or 0, a["s"].get("iterations") or 0),
                       "%.2f / %.2f" % (per(b), per(a))])
if claims:
    md.append("## Inexact against exact (the central claim)")
    md.append("")
    md.append("| group | pair | exact twin's final obj_exact | its time to 1.1x that (s) | "
              "inexact's time to 1.1x that (s) | inexact sooner | iterations (inexact / exact) | "
              "s per iteration (inexact / exact) |")
    md.append("|---|---|---:|---:|---:|---|---:|---:|")
    for c in claims:
        md.append("| " + " | ".join(c) + " |")
    md.append("")
    md.append("An inexact run's obj_exact exists at its watchdog checks only (every P iterations), "
              "so its time is an upper bound at that resolution.")
    md.append("")

md.append("## Notes")
md.append("")
md.append("- final / best obj_exact: the run's last and smallest exact objective. Inexact methods "
          "compute it only at watchdog checks (every P = 32 iterations), at iteration 0 and at the "
          "end, so their best and their time to target are resolved only at those rows.")
md.append("- time to target: the first `time_s` in iterations.csv with `obj_exact` <= target.")
md.append("- reduction: obj_exact_initial / obj_exact_final from summary.json; the descent-variants "
          "acceptance asks for >= 100x on this teddy.")
md.append("- events: counts of the `event` column of iterations.csv (start, end and tau3 "
          "changes left out; restored-checkpoint: the fit returned the last verified point).")
md.append("- type2-inexact with its defaults (eta opt, dual step on with ratio 1.5, gamma auto, "
          "--ls-refresh on, --cap-regrow on) is "
          "one run, shown in every group.")
md.append("")
md.append("Stop reasons: " + "; ".join("%s: %s (%s s)" % (t["run"], t["stop"], t["time_s"])
                                      for t in table) + ".")
text = "\n".join(md) + "\n"
with open(os.path.join(out, "table.md.tmp"), "w") as f:
    f.write(text)
os.replace(os.path.join(out, "table.md.tmp"), os.path.join(out, "table.md"))
sys.stdout.write(text)
EOF

[ -z "$PLOT_ERR" ] || die "$PLOT_ERR"
step "done in $(($(date +%s) - START)) s: $OUT/table.md"
