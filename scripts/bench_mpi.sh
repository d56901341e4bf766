#!/usr/bin/env bash
# Samples across MPI ranks: seconds per outer iteration of one fit of the
# skull at 1, 2, 4, 8 ranks and the parallel efficiency t1 / (R tR).
#   bash scripts/bench_mpi.sh EDBENCH [OUTDIR]
# Environment: BENCH_MPI_RANKS ("1 2 4 8"), BENCH_MPI_TETS (skull target,
# default 130000), BENCH_MPI_SAMPLES (168), BENCH_MPI_METHOD (type1-inexact),
# BENCH_MPI_ITERS (10), BENCH_MPI_THREADS (OpenMP threads per rank, default
# 1, so that R ranks use R cores and the efficiency is that of the ranks),
# BENCH_MPI_ARGS (extra fit options, e.g. --device gpu).
set -euo pipefail
ED=$1
OUT=${2:-results/bench-mpi}
RANKS=${BENCH_MPI_RANKS:-1 2 4 8}
METHOD=${BENCH_MPI_METHOD:-type1-inexact}
ITERS=${BENCH_MPI_ITERS:-10}
mkdir -p "$OUT"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
D="$OUT/skull-data"
GEN="skull --tets ${BENCH_MPI_TETS:-130000} --samples ${BENCH_MPI_SAMPLES:-168}"
# the dataset is reused when it was made with the same arguments
if ! [ -f "$D/problem.json" ] || [ "$(cat "$OUT/skull-data.args" 2>/dev/null)" != "$GEN" ]; then
    rm -f "$OUT/skull-data.args"
    # shellcheck disable=SC2086
    "$ED" generate $GEN -o "$D" --force -q
    echo "$GEN" >"$OUT/skull-data.args"
fi
th=${BENCH_MPI_THREADS:-1}
for r in $RANKS; do
    echo "bench-mpi: $r rank(s), $th thread(s) each"
    mpirun --oversubscribe -np "$r" "$ED" fit "$D" --method "$METHOD" --iters "$ITERS" --threads $th \
        ${BENCH_MPI_ARGS:-} -o "$OUT/r$r" --force -q
done
python3 - "$OUT" "$th" $RANKS <<'PY' | tee "$OUT/table.md"
import csv, sys
out, th, ranks = sys.argv[1], int(sys.argv[2]), [int(r) for r in sys.argv[3:]]
def per_iter(r):
    rows = list(csv.DictReader(open("%s/r%d/iterations.csv" % (out, r))))
    t = [float(x["time_s"]) for x in rows]
    return (t[-1] - t[1]) / (len(t) - 2)
t1 = per_iter(ranks[0]) * ranks[0]
print("| ranks | threads per rank | s/iter | speed-up | parallel efficiency |")
print("|---:|---:|---:|---:|---:|")
for r in ranks:
    s = per_iter(r)
    print("| %d | %d | %.3f | %.2f | %.0f%% |" % (r, th, s, t1 / s, 100 * t1 / (r * s)))
PY
