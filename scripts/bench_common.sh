# Shared start of the bench scripts (sourced):
#   BENCH_NAME=bench-x; source scripts/bench_common.sh "$@"
# defines die and step, checks the one argument (PATH/TO/edbench) and makes
# EDBENCH absolute, checks python3, and moves to the repository root (ROOT).
die() {
    echo "$BENCH_NAME: error: $*" >&2
    exit 1
}
step() { echo "$BENCH_NAME: [$(date +%H:%M:%S)] $*"; }

[ $# -eq 1 ] || die "usage: bash ${0#"$(pwd)/"} PATH/TO/edbench"
EDBENCH=$1
[ -x "$EDBENCH" ] || die "$EDBENCH: not an executable (build first: make build)"
case $EDBENCH in
/*) ;;
*) EDBENCH=$(cd "$(dirname "$EDBENCH")" && pwd)/$(basename "$EDBENCH") ;;
esac
command -v python3 >/dev/null || die "python3 is needed to read the run files"
ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$ROOT"
