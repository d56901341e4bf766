#!/usr/bin/env bash
# The discrepancy loop's acceptance matrix (make check-effects): for each
# effect, a small teddy with noise and that effect injected; loop names it,
# the held-out RMS after the refit is <= 1.5 x noise, and theta is within
# 20%. Then clean data (noise only) for 5 seeds: diagnose says "no
# significant effect". Writes results/effects/table.md.
#   bash scripts/check_effects.sh EDBENCH [OUTDIR]
# Env: EFFECTS_DATA (default "teddy --tets 1000 --samples 3"), EFFECTS_NOISE
# (1e-4), EFFECTS_ITERS (400), EFFECTS (the list; NAME or NAME=VALUE),
# EFFECTS_CLEAN_SEEDS ("1 2 3 4 5").
set -u
ED=$1
OUT=${2:-results/effects}
read -r -a DATA <<<"${EFFECTS_DATA:-teddy --tets 1000 --samples 3}"
NOISE=${EFFECTS_NOISE:-1e-4}
IT=${EFFECTS_ITERS:-400}
HERE=$(cd "$(dirname "$0")" && pwd)
mkdir -p "$OUT"
T="$OUT/table.md"
{
    echo "Dataset: \`generate ${DATA[*]} --noise $NOISE --effect NAME\`; \`loop --method type1-exact --lbfgs --iters $IT\`."
    echo
    echo "| injected | chosen | held-out RMS / noise before | after | theta estimated | theta injected | theta rel. error | named | RMS <= 1.5 noise | theta within 20% |"
    echo "|---|---|---|---|---|---|---|---|---|---|"
} >"$T.tmp"
fails=0
for fx in ${EFFECTS:-gravity frame compliance patch mooney sag}; do
    "$ED" generate "${DATA[@]}" --noise "$NOISE" --effect "$fx" -o "$OUT/data-${fx%%=*}" --force -q || exit 1
    t0=$(date +%s)
    "$ED" loop "$OUT/data-${fx%%=*}" --method type1-exact --lbfgs --iters "$IT" -o "$OUT/loop-${fx%%=*}" --force -q \
        >"$OUT/loop-${fx%%=*}.log" 2>&1 || { echo "check-effects: loop $fx failed" >&2; fails=$((fails + 1)); continue; }
    python3 "$HERE/effects_score.py" "$OUT/loop-${fx%%=*}" "$OUT/data-${fx%%=*}" --md >>"$T.tmp" || fails=$((fails + 1))
    python3 "$HERE/effects_score.py" "$OUT/loop-${fx%%=*}" "$OUT/data-${fx%%=*}"
    echo "check-effects: $fx: $(($(date +%s) - t0)) s"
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
