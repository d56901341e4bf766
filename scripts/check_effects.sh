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
# Env: EFFECTS_DATA (default "teddy --tets 1000 --samples 3"), EFFECTS_NOISE
# (1e-4), EFFECTS_ITERS (400), EFFECTS (the case labels to run, default
# all), EFFECTS_CLEAN_SEEDS ("1 2 3 4 5").
set -u
ED=$1
OUT=${2:-results/effects}
read -r -a DATA <<<"${EFFECTS_DATA:-teddy --tets 1000 --samples 3}"
NOISE=${EFFECTS_NOISE:-1e-4}
IT=${EFFECTS_ITERS:-400}
HERE=$(cd "$(dirname "$0")" && pwd)
# label | generate arguments | loop arguments. Compliance needs springs
# that are not a thousand times stiffer than the cells they hold, and the
# Mooney-Rivlin term strains beyond the small-strain range where it equals
# neo-Hookean (docs/effects.md, Identifiability).
CASES=(
    "gravity|--effect gravity|"
    "frame|--effect frame|"
    "compliance|--effect compliance --spring-scale 0.01|"
    "patch|--effect patch --load-scale 2.5|"
    "mooney|--effect mooney --load-scale 2.5|"
    "sag|--effect sag|"
    "gravity+frame|--effect gravity --effect frame|--max-effects 3"
    "layers|--effect layers|"
)
mkdir -p "$OUT"
T="$OUT/table.md"
{
    echo "Dataset: \`generate ${DATA[*]} --noise $NOISE\` with the case's arguments; \`loop --method type1-exact --lbfgs --iters $IT\`."
    echo
    echo "| injected | chosen | stage-0 diagnosis | held-out RMS / noise before | after | theta estimated | theta injected | theta rel. error | checks |"
    echo "|---|---|---|---|---|---|---|---|---|"
} >"$T.tmp"
fails=0
for case in "${CASES[@]}"; do
    IFS='|' read -r label gargs largs <<<"$case"
    if [ -n "${EFFECTS:-}" ] && ! [[ " $EFFECTS " == *" $label "* ]]; then
        continue
    fi
    d=$OUT/data-$label
    # shellcheck disable=SC2086
    "$ED" generate "${DATA[@]}" --noise "$NOISE" $gargs -o "$d" --force -q || exit 1
    t0=$(date +%s)
    # shellcheck disable=SC2086
    "$ED" loop "$d" --method type1-exact --lbfgs --iters "$IT" $largs -o "$OUT/loop-$label" --force -q \
        >"$OUT/loop-$label.log" 2>&1 || { echo "check-effects: loop $label failed" >&2; fails=$((fails + 1)); continue; }
    python3 "$HERE/effects_score.py" "$OUT/loop-$label" "$d" --md >>"$T.tmp" || fails=$((fails + 1))
    python3 "$HERE/effects_score.py" "$OUT/loop-$label" "$d"
    echo "check-effects: $label: $(($(date +%s) - t0)) s"
done
echo >>"$T.tmp"
clean=0
for seed in ${EFFECTS_CLEAN_SEEDS-1 2 3 4 5}; do
    "$ED" generate "${DATA[@]}" --noise "$NOISE" --seed "$seed" -o "$OUT/clean-$seed" --force -q || exit 1
    "$ED" fit "$OUT/clean-$seed" --method type1-exact --lbfgs --iters "$IT" --heldout 0.2 \
        -o "$OUT/clean-$seed-run" --force -q || exit 1
    d=$("$ED" diagnose "$OUT/clean-$seed-run" -q | sed -n 's/^decision: //p')
    echo "check-effects: clean seed $seed: $d"
    [ "$d" = "no significant effect" ] && clean=$((clean + 1))
done
echo "Clean data (noise only): \"no significant effect\" in $clean of $(echo ${EFFECTS_CLEAN_SEEDS-1 2 3 4 5} | wc -w) seeds." >>"$T.tmp"
mv "$T.tmp" "$T"
cat "$T"
nseeds=$(echo ${EFFECTS_CLEAN_SEEDS-1 2 3 4 5} | wc -w)
[ $fails -eq 0 ] && [ $clean -eq "$nseeds" ]
