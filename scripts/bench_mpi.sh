#!/usr/bin/env bash
# Samples across MPI ranks: seconds per outer iteration of one fit of the
# skull at 1, 2, 4, 8 ranks and the parallel efficiency t1 / (R tR).
#   bash scripts/bench_mpi.sh EDBENCH [OUTDIR]
# Environment: BENCH_MPI_RANKS ("1 2 4 8"), BENCH_MPI_TETS (skull target,
# default 130000), BENCH_MPI_SAMPLES (168), BENCH_MPI_METHOD (type1-inexact),
# BENCH_MPI_ITERS (10), BENCH_MPI_ARGS (extra fit options, e.g. --device gpu).
set -euo pipefail
ED=$1
OUT=${2:-results/bench-mpi}
RANKS=${BENCH_MPI_RANKS:-1 2 4 8}
METHOD=${BENCH_MPI_METHOD:-type1-inexact}
ITERS=${BENCH_MPI_ITERS:-10}
mkdir -p "$OUT"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1
D="$OUT/skull-data"
[ -f "$D/problem.json" ] || "$ED" generate skull --tets "${BENCH_MPI_TETS:-130000}" \
    --samples "${BENCH_MPI_SAMPLES:-168}" -o "$D" --force -q
for r in $RANKS; do
    # one OpenMP thread per rank when the ranks fill the cores
    th=$(($(nproc) / r))
    [ $th -ge 1 ] || th=1
    echo "bench-mpi: $r rank(s), $th thread(s) each"
    mpirun --oversubscribe -np "$r" "$ED" fit "$D" --method "$METHOD" --iters "$ITERS" --threads $th \
        ${BENCH_MPI_ARGS:-} -o "$OUT/r$r" --force -q
done
python3 - "$OUT" $RANKS <<'PY' | tee "$OUT/table.md"
import csv, sys
out, ranks = sys.argv[1], [int(r) for r in sys.argv[2:]]
def per_iter(r):
    rows = list(csv.DictReader(open("%s/r%d/iterations.csv" % (out, r))))
    t = [float(x["time_s"]) for x in rows]
    return (t[-1] - t[1]) / (len(t) - 2)
t1 = per_iter(ranks[0]) * ranks[0]
print("| ranks | s/iter | speed-up | parallel efficiency |")
print("|---:|---:|---:|---:|")
for r in ranks:
    s = per_iter(r)
    print("| %d | %.3f | %.2f | %.0f%% |" % (r, s, t1 / s, 100 * t1 / (r * s)))
PY
