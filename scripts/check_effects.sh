#!/usr/bin/env bash
# The discrepancy loop's acceptance matrix (make check-effects): for each
# case, a small teddy with noise and the case's effects injected, a loop,
# and a score (scripts/effects_score.py): the loop names the injected
# effects, the held-out RMS after the refit is <= 1.5 x noise and theta is
# within 20%; for an effect outside the library (layers) it claims nothing
# and calls the residual unexplained. Then clean data (noise only) for 5
# seeds: diagnose says "no significant effect". Writes
# results/effects/table.md.
#   bash scripts/check_effects.sh EDBENCH [OUTDIR]
# Env: EFFECTS_DATA (default "teddy --tets 1000 --samples 3"; the mooney
# case has its own), EFFECTS_NOISE
# (1e-4), EFFECTS_ITERS (800), EFFECTS (the case labels to run, default
# all), EFFECTS_CLEAN_SEEDS ("1 2 3 4 5"), EFFECTS_JOBS (cases run at once,
# default 1).
set -u
ED=$1
OUT=${2:-results/effects}
read -r -a DATA <<<"${EFFECTS_DATA:-teddy --tets 1000 --samples 3}"
NOISE=${EFFECTS_NOISE:-1e-4}
IT=${EFFECTS_ITERS:-800}
HERE=$(cd "$(dirname "$0")" && pwd)
# label | generate arguments | loop arguments | dataset (EFFECTS_DATA when
# empty). Compliance needs springs that are not a thousand times stiffer
# than the cells they hold. The Mooney-Rivlin term is told from k only by a
# load ramp that strains every tet along one axis: the cube, at res 6 so that
# the held-out markers are predicted by their neighbours (docs/effects.md,
# Identifiability). Two effects at once are 9 parameters fitted jointly with
# k from a stage-1 frame that has taken up part of the gravity: that refit
# gets twice the iterations (docs/effects.md, The loop).
CASES=(
    "gravity|--effect gravity|"
    "frame|--effect frame|"
    "compliance|--effect compliance --spring-scale 0.01|"
    "patch|--effect patch --load-scale 2.5|"
    "mooney|--effect mooney --load-levels 0.5,1||cube --res 6"
    "sag|--effect sag|"
    "gravity+frame|--effect gravity --effect frame|--max-effects 3 --iters $((2 * IT))"
    "layers|--effect layers|"
)
# the cases to run (all, or those named in $EFFECTS), split into fields once
labels=() gen_args=() loop_args=() case_data=()
for case in "${CASES[@]}"; do
    IFS='|' read -r label gargs largs cdata <<<"$case"
    if [ -n "${EFFECTS:-}" ] && ! [[ " $EFFECTS " == *" $label "* ]]; then
        continue
    fi
    labels+=("$label") gen_args+=("$gargs") loop_args+=("$largs") case_data+=("$cdata")
done
mkdir -p "$OUT"
T="$OUT/table.md"
{
    echo "Dataset: \`generate ${DATA[*]} --noise $NOISE\` with the case's arguments; \`loop --method type1-exact --lbfgs --iters $IT\`."
    for i in "${!labels[@]}"; do
        [ -n "${case_data[i]}" ] && echo "The ${labels[i]} case: \`generate ${case_data[i]} --noise $NOISE ${gen_args[i]}\`."
        [ -n "${loop_args[i]}" ] && echo "The ${labels[i]} case: \`loop ... ${loop_args[i]}\`."
    done
    echo
    echo "| injected | chosen | stage-0 diagnosis | held-out RMS / noise before | after | theta estimated | theta injected | theta rel. error | checks |"
    echo "|---|---|---|---|---|---|---|---|---|"
} >"$T.tmp"
# each case: generate and loop (EFFECTS_JOBS cases at a time, one thread
# each when more than one), then the scores in the table's order
export OPENBLAS_NUM_THREADS=${OPENBLAS_NUM_THREADS:-1} # small fits: BLAS threads only spin
JOBS=${EFFECTS_JOBS:-1}
[ "$JOBS" -gt 1 ] && export OMP_NUM_THREADS=1
run_case() { # label gargs largs [dataset]
    local d=$OUT/data-$1 t0 data=("${DATA[@]}")
    t0=$(date +%s)
    rm -rf "$OUT/loop-$1"
    [ -n "${4:-}" ] && read -r -a data <<<"$4"
    # shellcheck disable=SC2086
    "$ED" generate "${data[@]}" --noise "$NOISE" $2 -o "$d" --force -q || return 1
    # shellcheck disable=SC2086
    "$ED" loop "$d" --method type1-exact --lbfgs --iters "$IT" $3 -o "$OUT/loop-$1" --force -q \
        >"$OUT/loop-$1.log" 2>&1 || return 1
    echo "check-effects: $1: $(($(date +%s) - t0)) s"
}
for i in "${!labels[@]}"; do
    while [ "$(jobs -rp | wc -l)" -ge "$JOBS" ]; do wait -n; done
    { run_case "${labels[i]}" "${gen_args[i]}" "${loop_args[i]}" "${case_data[i]}" ||
        echo "check-effects: ${labels[i]} failed" >&2; } &
done
wait
fails=0
for label in "${labels[@]}"; do
    if [ ! -f "$OUT/loop-$label/loop.json" ]; then
        fails=$((fails + 1))
        continue
    fi
    python3 "$HERE/effects_score.py" "$OUT/loop-$label" "$OUT/data-$label" --md >>"$T.tmp" || fails=$((fails + 1))
    python3 "$HERE/effects_score.py" "$OUT/loop-$label" "$OUT/data-$label"
done
echo >>"$T.tmp"
clean_seed() {
    rm -f "$OUT/clean-$1.decision"
    "$ED" generate "${DATA[@]}" --noise "$NOISE" --seed "$1" -o "$OUT/clean-$1" --force -q || return 1
    "$ED" fit "$OUT/clean-$1" --method type1-exact --lbfgs --iters "$IT" --heldout 0.2 \
        -o "$OUT/clean-$1-run" --force -q || return 1
    "$ED" diagnose "$OUT/clean-$1-run" -q | sed -n 's/^decision: //p' >"$OUT/clean-$1.decision"
}
for seed in ${EFFECTS_CLEAN_SEEDS-1 2 3 4 5}; do
    while [ "$(jobs -rp | wc -l)" -ge "$JOBS" ]; do wait -n; done
    clean_seed "$seed" &
done
wait
clean=0
for seed in ${EFFECTS_CLEAN_SEEDS-1 2 3 4 5}; do
    d=$(cat "$OUT/clean-$seed.decision" 2>/dev/null)
    echo "check-effects: clean seed $seed: ${d:-(failed)}"
    [ "$d" = "no significant effect" ] && clean=$((clean + 1))
done
echo "Clean data (noise only): \"no significant effect\" in $clean of $(echo ${EFFECTS_CLEAN_SEEDS-1 2 3 4 5} | wc -w) seeds." >>"$T.tmp"
mv "$T.tmp" "$T"
cat "$T"
nseeds=$(echo ${EFFECTS_CLEAN_SEEDS-1 2 3 4 5} | wc -w)
[ $fails -eq 0 ] && [ $clean -eq "$nseeds" ]
