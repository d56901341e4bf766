#!/usr/bin/env bash
# CLI test: malformed input must fail cleanly.
#
#   bash tests/cli_bad_input.sh EDBENCH TESTDATA
#
# A small cube dataset is generated, then corrupted copies of it are fed to
# `info`, `simulate` and `gradcheck`. Every failure must
#   - exit with status 1 or 2 (never a signal: status < 128),
#   - print exactly one line on stderr and nothing on stdout,
#   - name the file, with "file:LINE:" where a line is meaningful,
#   - write nothing (the dataset and the working folder stay as they were).
# Also: bad k files given with --k; unknown options (every subcommand),
# missing or malformed option values, an unknown command; generate's
# refusals (unknown problem, existing non-empty folder) and --force; a
# generate killed with SIGKILL; malformed OFF / INR sources for the teddy
# and skull generators (through --cache, which is where the generators look
# for bear.off and skull_2.9.inr first) and a missing CGAL archive.
# The last line is "N passed, M failed"; exit 0 when nothing failed.
set -u

if [ $# -lt 1 ]; then
    echo "usage: $0 EDBENCH [TESTDATA]" >&2
    exit 2
fi
case "$1" in
/*) ED=$1 ;;
*) ED=$(cd "$(dirname "$1")" && pwd)/$(basename "$1") ;;
esac
if [ ! -x "$ED" ]; then
    echo "edbench binary not found: $ED"
    echo "0 passed, 0 failed"
    exit 77
fi
if ! command -v python3 >/dev/null 2>&1; then
    echo "python3 is required"
    echo "0 passed, 0 failed"
    exit 77
fi
unset EDBENCH_CACHE EDBENCH_CGAL_DATA
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-2} OPENBLAS_NUM_THREADS=${OPENBLAS_NUM_THREADS:-1}

W=$(mktemp -d "${TMPDIR:-/tmp}/edbench-cli-bad.XXXXXX") || exit 1
trap 'rm -rf "$W"' EXIT
CACHE=$W/cache
mkdir -p "$CACHE"

PASS=0
FAIL=0
T0=$(date +%s.%N)
ok() {
    PASS=$((PASS + 1))
    echo "ok   $*"
}
bad() {
    FAIL=$((FAIL + 1))
    echo "FAIL $*"
}

# Content snapshot of a folder tree (names and checksums).
snap() {
    (cd "$1" && find . | LC_ALL=C sort && find . -type f -exec md5sum {} + | LC_ALL=C sort)
}

NCWD=0
# expect_fail NAME STATUSES REGEX REGEX2 -- CMD ARGS...
# Runs CMD (at most 60 s) in a fresh empty working folder and checks the
# failure rules. STATUSES: allowed exit statuses, e.g. "1 2". REGEX and
# REGEX2 (grep -E; "" for none) must both match the stderr line.
expect_fail() {
    local name=$1 statuses=$2 re=$3 re2=$4
    shift 5
    NCWD=$((NCWD + 1))
    local cwd=$W/cwd.$NCWD
    mkdir -p "$cwd"
    local rc
    (cd "$cwd" && exec timeout 60 "$@" >"$W/out" 2>"$W/err")
    rc=$?
    local nl why=""
    nl=$(awk 'END { print NR }' "$W/err")
    if [ "$rc" -ge 128 ]; then
        why="$why; killed by a signal (status $rc)"
    elif [ "$rc" = 124 ]; then
        why="$why; did not finish in 60 s"
    else
        local okst=0 s
        for s in $statuses; do
            [ "$rc" = "$s" ] && okst=1
        done
        [ $okst = 1 ] || why="$why; status $rc, expected one of: $statuses"
    fi
    [ "$nl" = 1 ] || why="$why; $nl lines on stderr, expected 1"
    if [ -n "$re" ] && ! grep -Eq -- "$re" "$W/err"; then
        why="$why; stderr does not match /$re/"
    fi
    if [ -n "$re2" ] && ! grep -Eq -- "$re2" "$W/err"; then
        why="$why; stderr does not match /$re2/"
    fi
    [ -s "$W/out" ] && why="$why; wrote $(wc -c <"$W/out") bytes to stdout"
    if [ -n "$(ls -A "$cwd")" ]; then
        why="$why; wrote into the working folder: $(cd "$cwd" && find . -mindepth 1 | head -5 | tr '\n' ' ')"
    fi
    if [ -z "$why" ]; then
        ok "$name"
    else
        bad "$name${why}"
        sed 's/^/       stderr: /' "$W/err" | head -15
    fi
}

# ---- the base dataset ---------------------------------------------------
D=$W/D
if ! "$ED" generate cube --res 3 -o "$D" --cache "$CACHE" -q >"$W/out" 2>"$W/err"; then
    bad "generate cube --res 3"
    cat "$W/err"
    echo "$PASS passed, $FAIL failed"
    exit 1
fi
ok "generate cube --res 3 (base dataset)"
NV=$(awk 'NR == 1 { print $1 }' "$D/mesh.node")

# check_dataset NAME DIR REGEX [REGEX2]: info and simulate must fail by the
# rules, and DIR must be unchanged. With FULL=1 in the environment,
# `simulate --json` and `gradcheck` are tried too (every edbench start costs
# a few tenths of a second, so not for every case).
check_dataset() {
    local name=$1 dir=$2 re=$3 re2=${4:-}
    local before after
    if [ ! -d "$dir" ]; then
        bad "$name: the corrupted dataset was not built"
        return
    fi
    before=$(snap "$dir")
    expect_fail "$name: info" "1 2" "$re" "$re2" -- "$ED" info "$dir"
    expect_fail "$name: simulate" "1 2" "$re" "$re2" -- "$ED" simulate "$dir"
    if [ "${FULL:-0}" = 1 ]; then
        expect_fail "$name: simulate --json" "1 2" "$re" "$re2" -- "$ED" simulate "$dir" --json
        expect_fail "$name: gradcheck" "1 2" "$re" "$re2" -- "$ED" gradcheck "$dir"
    fi
    after=$(snap "$dir")
    if [ "$before" = "$after" ]; then
        ok "$name: dataset unchanged"
    else
        bad "$name: the dataset folder changed"
    fi
}

# All corrupted copies are made by one python run (a python start costs as
# much as an edbench start): each case copies D to bad/NAME and edits one
# file, given as a list of lines L (without newlines).
python3 - "$D" "$W/bad" <<'EOF' || bad "could not build the corrupted datasets"
import json, os, shutil, sys
D, BAD = sys.argv[1], sys.argv[2]
os.makedirs(BAD, exist_ok=True)
NV = int(open(os.path.join(D, 'mesh.node')).readline().split()[0])

def edit(name, fname, fn):
    d = os.path.join(BAD, name)
    shutil.copytree(D, d)
    p = os.path.join(d, fname)
    L = open(p).read().split('\n')
    if L and L[-1] == '':
        L.pop()
    fn(L)
    open(p, 'w').write('\n'.join(L) + '\n')

def field(L, i, k, v):
    f = L[i].split()
    f[k] = v
    L[i] = ' '.join(f)

def first(L, word):
    return [i for i, l in enumerate(L) if l.split()[:1] == [word]][0]

def js(fn):
    def g(L):
        d = json.loads('\n'.join(L))
        fn(d)
        L[:] = json.dumps(d, indent=2).split('\n')
    return g

# mesh.node: point i (1-based, as edbench writes it) is on line i + 1;
# mesh.ele: tet i on line i + 1.
edit('node_truncated', 'mesh.node', lambda L: L.__delitem__(slice(30, None)))
edit('node_garbage', 'mesh.node', lambda L: field(L, 10, 2, 'abc'))
edit('node_garbage_suffix', 'mesh.node', lambda L: field(L, 10, 1, L[10].split()[1] + 'x'))
edit('node_nan', 'mesh.node', lambda L: field(L, 10, 1, 'nan'))
edit('node_inf', 'mesh.node', lambda L: field(L, 12, 3, '-inf'))
edit('node_header', 'mesh.node', lambda L: field(L, 0, 1, '2'))
edit('node_far', 'mesh.node', lambda L: field(L, NV, 1, '1e200'))
def unused(L):
    field(L, 0, 0, str(NV + 1))
    L.append('%d 5 5 5' % (NV + 1))
edit('node_unused', 'mesh.node', unused)
edit('ele_range', 'mesh.ele', lambda L: field(L, 4, 4, str(NV + 1)))
edit('ele_zero', 'mesh.ele', lambda L: field(L, 6, 2, '0'))
edit('ele_columns', 'mesh.ele', lambda L: L.__setitem__(4, ' '.join(L[4].split()[:4])))
edit('ele_truncated', 'mesh.ele', lambda L: L.__delitem__(slice(100, None)))
def invert(L):
    f = L[4].split()
    f[1], f[2] = f[2], f[1]
    L[4] = ' '.join(f)
edit('ele_inverted', 'mesh.ele', invert)

# Degenerate: the 4th vertex of tet 1 moved onto the plane of its other three
# (this may invert neighbours too).
def flatten(L):
    ele = open(os.path.join(D, 'mesh.ele')).read().split('\n')
    tv = [int(s) for s in ele[1].split()[1:5]]
    P = {}
    for i in tv:
        f = L[i].split()
        assert int(f[0]) == i
        P[i] = [float(s) for s in f[1:4]]
    a, b, c, d = (P[i] for i in tv)
    u = [b[k] - a[k] for k in range(3)]
    w = [c[k] - a[k] for k in range(3)]
    n = [u[1] * w[2] - u[2] * w[1], u[2] * w[0] - u[0] * w[2], u[0] * w[1] - u[1] * w[0]]
    s = sum((d[k] - a[k]) * n[k] for k in range(3)) / sum(x * x for x in n)
    q = [d[k] - s * n[k] for k in range(3)]
    L[tv[3]] = '%d %.17g %.17g %.17g' % (tv[3], q[0], q[1], q[2])
edit('node_degenerate', 'mesh.node', flatten)

# samples
edit('sample_truncated', 'samples/001.txt', lambda L: L.__delitem__(slice(-5, None)))
edit('sample_nan', 'samples/001.txt', lambda L: field(L, -1, 2, 'nan'))
edit('sample_range', 'samples/001.txt', lambda L: field(L, -1, 0, str(NV + 1)))
edit('sample_force_range', 'samples/000.txt', lambda L: field(L, first(L, 'forces') + 1, 0, '-3'))
edit('sample_trailing', 'samples/002.txt', lambda L: L.append('1 2 3 4'))
edit('sample_spring_count', 'samples/000.txt',
     lambda L: field(L, first(L, 'springs'), 1, str(int(L[first(L, 'springs')].split()[1]) + 1)))
edit('sample_force_count', 'samples/000.txt',
     lambda L: field(L, first(L, 'forces'), 1, str(int(L[first(L, 'forces')].split()[1]) + 1)))
edit('sample_negative_spring', 'samples/000.txt', lambda L: field(L, first(L, 'springs') + 1, 4, '-1'))
edit('sample_missing', 'problem.json', js(lambda d: d.__setitem__('samples', 5)))

# problem.json
edit('json_garbage', 'problem.json',
     lambda L: L.__setitem__(slice(None), ['{', '  "model": "neo-hookean",', '  garbage here', '}']))
edit('json_no_k_range', 'problem.json', js(lambda d: d.__delitem__('k_range')))
edit('json_bad_k_range', 'problem.json', js(lambda d: d.__setitem__('k_range', [5, 1])))
edit('json_bad_model', 'problem.json', js(lambda d: d.__setitem__('model', 'hooke')))
edit('json_array', 'problem.json', lambda L: L.__setitem__(slice(None), ['[1, 2, 3]']))

edit('json_negative_tau', 'problem.json', js(lambda d: d['regularization'].__setitem__('tau2', -1000)))
edit('json_negative_density', 'problem.json', js(lambda d: d.__setitem__('density', -1)))
edit('json_k_initial_outside', 'problem.json',
     js(lambda d: d.__setitem__('k_initial', 10 * d['k_range'][1])))
edit('sample_extra_field', 'samples/000.txt', lambda L: L.__setitem__(first(L, 'forces') + 1,
                                                                     L[first(L, 'forces') + 1] + ' 7'))
# a folder where a sample file should be
d = os.path.join(BAD, 'sample_is_folder')
shutil.copytree(D, d)
os.remove(os.path.join(d, 'samples', '001.txt'))
os.mkdir(os.path.join(d, 'samples', '001.txt'))
os.mkdir(os.path.join(BAD, 'k_folder'))
# tet 1 once more, as tet nt + 1: its inner faces are shared by three tets
def duplicate_tet(L):
    nt = int(L[0].split()[0])
    field(L, 0, 0, str(nt + 1))
    L.append('%d %s' % (nt + 1, ' '.join(L[1].split()[1:5])))
edit('ele_face_shared_by_3', 'mesh.ele', duplicate_tet)

# k files for --k (a comment line, then one value a line)
K = open(os.path.join(D, 'truth', 'k.txt')).read().split('\n')
open(os.path.join(BAD, 'k_short.txt'), 'w').write('\n'.join(K[:21]) + '\n')
for name, v in (('k_nan', 'nan'), ('k_negative', '-2'), ('k_zero', '0'), ('k_two', '1 2')):
    K2 = list(K)
    K2[30] = v
    open(os.path.join(BAD, name + '.txt'), 'w').write('\n'.join(K2))
EOF
B=$W/bad

FULL=1 check_dataset "truncated mesh.node" "$B/node_truncated" 'mesh\.node:[0-9]+:'
check_dataset "garbage token in mesh.node" "$B/node_garbage" 'mesh\.node:11:'
check_dataset "number with trailing garbage in mesh.node" "$B/node_garbage_suffix" 'mesh\.node:11:'
check_dataset "NaN coordinate in mesh.node" "$B/node_nan" 'mesh\.node:11:'
check_dataset "infinite coordinate in mesh.node" "$B/node_inf" 'mesh\.node:13:'
check_dataset "2D header in mesh.node" "$B/node_header" 'mesh\.node:1:'
# one vertex far away: named, and no healthy tet is called degenerate
check_dataset "a misplaced vertex in mesh.node" "$B/node_far" "mesh\\.node:$((NV + 1)): vertex $NV makes tet"
# A vertex that no tet uses: its rows of the Hessian are empty, so no
# solve can work; the loader should say so (the vertex is on line NV + 2).
check_dataset "mesh.node vertex used by no tet" "$B/node_unused" "mesh\\.node:$((NV + 2)):"
check_dataset "mesh.ele vertex index out of range" "$B/ele_range" 'mesh\.ele:5:'
check_dataset "mesh.ele vertex index 0 in a 1-based mesh" "$B/ele_zero" 'mesh\.ele:7:'
check_dataset "mesh.ele with too few columns" "$B/ele_columns" 'mesh\.ele:5:'
check_dataset "truncated mesh.ele" "$B/ele_truncated" 'mesh\.ele:[0-9]+:'
check_dataset "one inverted tet" "$B/ele_inverted" 'mesh\.ele:5:' 'invert'
check_dataset "degenerate (flat) tet" "$B/node_degenerate" 'mesh\.(ele|node):[0-9]+:' 'degenerate|inverted'

NL=$(awk 'END { print NR }' "$D/samples/001.txt")
check_dataset "sample with fewer markers than its header" "$B/sample_truncated" 'samples/001\.txt:[0-9]+:'
FULL=1 check_dataset "sample with a NaN marker" "$B/sample_nan" "samples/001\\.txt:$NL:"
check_dataset "sample marker vertex out of range" "$B/sample_range" "samples/001\\.txt:$NL:"
check_dataset "sample force vertex negative" "$B/sample_force_range" 'samples/000\.txt:3:'
check_dataset "sample with text after the markers" "$B/sample_trailing" "samples/002\\.txt:$((NL + 1)):"
check_dataset "sample spring count larger than its lines" "$B/sample_spring_count" 'samples/000\.txt:[0-9]+:'
check_dataset "sample force count larger than its lines" "$B/sample_force_count" 'samples/000\.txt:[0-9]+:' "'forces' section ends after"
check_dataset "sample with a negative spring stiffness" "$B/sample_negative_spring" 'samples/000\.txt:[0-9]+:'
check_dataset "problem.json declares more samples than exist" "$B/sample_missing" 'samples/003\.txt'

FULL=1 check_dataset "garbage problem.json" "$B/json_garbage" 'problem\.json:[0-9]+:'
check_dataset "problem.json without k_range" "$B/json_no_k_range" 'problem\.json:[0-9]+:' 'k_range'
check_dataset "problem.json with k_min > k_max" "$B/json_bad_k_range" 'problem\.json:[0-9]+:' 'k_range'
check_dataset "problem.json with an unknown model" "$B/json_bad_model" 'problem\.json:[0-9]+:' 'model'
check_dataset "problem.json that is not an object" "$B/json_array" 'problem\.json:[0-9]+:'
check_dataset "problem.json with a negative tau2" "$B/json_negative_tau" 'problem\.json:[0-9]+:' "'tau2' must be >= 0"
check_dataset "problem.json with a negative density" "$B/json_negative_density" 'problem\.json:[0-9]+:' "'density' must be >= 0"
check_dataset "problem.json with k_initial outside k_range" "$B/json_k_initial_outside" 'problem\.json:[0-9]+:' 'k_range'
check_dataset "sample force line with a fourth number" "$B/sample_extra_field" 'samples/000\.txt:3:' "unexpected text '7'$"
check_dataset "a folder in place of a sample file" "$B/sample_is_folder" 'samples/001\.txt: is a folder, not a file'
check_dataset "mesh.ele face shared by three tets" "$B/ele_face_shared_by_3" 'mesh\.ele:[0-9]+:' 'shared by 3 tets'

expect_fail "info on a missing folder" "1 2" 'nonexistent' '' -- "$ED" info "$W/nonexistent"

# k files given with --k
expect_fail "simulate --k with too few values" "1 2" 'k_short\.txt:[0-9]+:' '' -- "$ED" simulate "$D" --k "$B/k_short.txt"
expect_fail "gradcheck --k with too few values" "1 2" 'k_short\.txt:[0-9]+:' '' -- "$ED" gradcheck "$D" --k "$B/k_short.txt"
expect_fail "simulate --k with a NaN" "1 2" 'k_nan\.txt:31:' '' -- "$ED" simulate "$D" --k "$B/k_nan.txt"
expect_fail "simulate --k with a negative value" "1 2" 'k_negative\.txt:31:' 'positive' -- "$ED" simulate "$D" --k "$B/k_negative.txt"
expect_fail "simulate --k with a zero" "1 2" 'k_zero\.txt:31:' 'positive' -- "$ED" simulate "$D" --k "$B/k_zero.txt"
expect_fail "simulate --k naming a folder" "1 2" 'k_folder: is a folder, not a file' '' -- "$ED" simulate "$D" --k "$B/k_folder"
expect_fail "simulate --k with two numbers on a line" "1 2" 'k_two\.txt:31:' "unexpected text '2'$" -- "$ED" simulate "$D" --k "$B/k_two.txt"
expect_fail "simulate --k missing file" "1 2" 'no_such_k\.txt' '' -- "$ED" simulate "$D" --k "$W/no_such_k.txt"

# ---- options and commands -----------------------------------------------
for c in generate info simulate gradcheck fit plot; do
    if [ $c = generate ]; then
        expect_fail "$c: unknown option" "2" "'?--no-such-option'?" '' -- \
            "$ED" generate cube -o "$W/opt_out" --cache "$CACHE" --no-such-option
        [ -e "$W/opt_out" ] && bad "generate with an unknown option created its output"
    else
        expect_fail "$c: unknown option" "2" "'?--no-such-option'?" '' -- "$ED" $c "$D" --no-such-option
    fi
done
expect_fail "simulate: option without its value" "2" '--k' '' -- "$ED" simulate "$D" --k
expect_fail "simulate: non-numeric --tol" "2" '--tol' '' -- "$ED" simulate "$D" --tol abc
expect_fail "generate: non-numeric --res" "2" '--res' '' -- "$ED" generate cube --res 3x -o "$W/opt_out" --cache "$CACHE"
expect_fail "generate: more --markers than surface vertices" "1 2" 'only [0-9]+ surface vertices' '' -- "$ED" generate cube --res 3 --markers 100000 -o "$W/opt_out" --cache "$CACHE"
expect_fail "generate: out-of-range --samples" "2" '--samples' '' -- "$ED" generate cube --samples 0 -o "$W/opt_out" --cache "$CACHE"
expect_fail "info: stray argument" "2" 'extra_arg' '' -- "$ED" info "$D" extra_arg
expect_fail "unknown command" "2" 'frobnicate' '' -- "$ED" frobnicate

# ---- generate's refusals -------------------------------------------------
# Unknown problem, run with the default cache (not given): nothing at all
# may appear in the working folder, and no output or temporary folder.
expect_fail "generate: unknown problem" "1 2" 'nosuchproblem' '' -- "$ED" generate nosuchproblem -o "$W/np_out"
if ls -d "$W"/np_out* >/dev/null 2>&1; then
    bad "generate with an unknown problem left $(ls -d "$W"/np_out*)"
else
    ok "generate with an unknown problem left no output"
fi

NE=$W/nonempty
mkdir -p "$NE"
echo "keep me" >"$NE/keep.txt"
before=$(snap "$NE")
expect_fail "generate into a non-empty folder without --force" "1 2" 'nonempty' '' -- \
    "$ED" generate cube --res 3 -o "$NE"
if [ "$before" = "$(snap "$NE")" ]; then
    ok "the non-empty folder is untouched"
else
    bad "the non-empty folder was changed"
fi
if ls -d "$NE".* >/dev/null 2>&1; then
    bad "generate left $(ls -d "$NE".*)"
else
    ok "no temporary folder left beside the non-empty folder"
fi
if "$ED" generate cube --res 3 -o "$NE" --cache "$CACHE" --force -q 2>"$W/err" &&
    [ ! -e "$NE/keep.txt" ] && [ -f "$NE/problem.json" ]; then
    ok "generate --force replaces a non-empty folder"
else
    bad "generate --force did not replace the folder ($(cat "$W/err"))"
fi
mkdir -p "$W/empty_dir"
if "$ED" generate cube --res 3 -o "$W/empty_dir" --cache "$CACHE" -q 2>"$W/err" &&
    [ -f "$W/empty_dir/problem.json" ]; then
    ok "generate into an existing empty folder"
else
    bad "generate into an existing empty folder failed ($(cat "$W/err"))"
fi

# ---- a killed generate -----------------------------------------------------
KD=$W/killrun
mkdir -p "$KD"
(cd "$KD" && exec "$ED" generate cube --res 12 -o OUT --cache "$CACHE" -q) &
KPID=$!
sleep 0.3
if kill -9 "$KPID" 2>/dev/null; then
    killed=1
else
    killed=0
fi
wait "$KPID" 2>/dev/null
if [ ! -e "$KD/OUT" ]; then
    ok "killed generate (SIGKILL after 0.3 s) left no OUT folder"
else
    complete=1
    for f in problem.json mesh.node mesh.ele samples/000.txt samples/001.txt samples/002.txt \
        truth/k.txt truth/generator.json; do
        [ -s "$KD/OUT/$f" ] || complete=0
    done
    if [ $complete = 1 ] && "$ED" info "$KD/OUT" >/dev/null 2>&1; then
        ok "generate finished before the kill (killed=$killed) and OUT is complete"
    else
        bad "killed generate left a half-written OUT folder: $(cd "$KD/OUT" && find . | tr '\n' ' ')"
    fi
fi
others=$(cd "$KD" && ls -A | grep -v -E "^OUT(\.tmp\.$KPID)?$")
if [ -z "$others" ]; then
    ok "killed generate left nothing but OUT / OUT.tmp.$KPID"
else
    bad "killed generate left: $others"
fi

# ---- malformed mesh sources (OFF, INR) through the generators' cache -------
# The teddy generator reads CACHE/bear.off and the skull generator
# CACHE/skull_2.9.inr when they exist, before the CGAL archive.
off_case() {
    local name=$1 re=$2 body=$3
    local c=$W/offcache.$name
    mkdir -p "$c"
    printf '%b' "$body" >"$c/bear.off"
    expect_fail "OFF: $name" "1 2" "$re" '' -- "$ED" generate teddy --tets 1000 -o "$W/off_out" --cache "$c"
    [ -e "$W/off_out" ] && bad "OFF: $name: created the output folder"
}
off_case "garbage coordinate" 'bear\.off:6:' 'OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 zz\n3 0 1 2\n3 0 1 3\n3 0 2 3\n3 1 2 3\n'
off_case "NaN coordinate" 'bear\.off:3:' 'OFF\n4 4 0\n0 nan 0\n1 0 0\n0 1 0\n0 0 1\n3 0 1 2\n3 0 1 3\n3 0 2 3\n3 1 2 3\n'
off_case "face index out of range" 'bear\.off:8:' 'OFF\n4 4 0\n0 0 0\n1 0 0\n0 1 0\n0 0 1\n3 0 1 2\n3 0 1 9\n3 0 2 3\n3 1 2 3\n'
off_case "truncated" 'bear\.off:[0-9]+:' 'OFF\n4 4 0\n0 0 0\n1 0 0\n'
off_case "not OFF" 'bear\.off:1:' 'PLY\n4 4 0\n'

inr_case() {
    local name=$1 re=$2 code=$3
    local c=$W/inrcache.$name
    mkdir -p "$c"
    python3 -c "$code" "$c/skull_2.9.inr"
    expect_fail "INR: $name" "1 2" "$re" '' -- "$ED" generate skull --tets 1000 -o "$W/inr_out" --cache "$c"
    [ -e "$W/inr_out" ] && bad "INR: $name: created the output folder"
}
INR_HDR='def hdr(extra=""):
    h = "#INRIMAGE-4#{\nXDIM=4\nYDIM=4\nZDIM=4\nVDIM=1\nTYPE=float\nPIXSIZE=32 bits\nCPU=decm\nVX=1\nVY=1\nVZ=1\n" + extra
    return (h + "\n" * (252 - len(h)) + "##}\n").encode()
import sys
out = open(sys.argv[1], "wb")'
inr_case "truncated header" 'skull_2\.9\.inr:[0-9]+:' 'import sys; open(sys.argv[1], "wb").write(b"#INRIMAGE-4#{\nXDIM=64\nYDIM=64\n")'
inr_case "bad XDIM" 'skull_2\.9\.inr:2:' "$INR_HDR
out.write(hdr().replace(b'XDIM=4\n', b'XDIM=q\n') + bytes(256))"
inr_case "truncated voxels" 'skull_2\.9\.inr' "$INR_HDR
out.write(hdr() + bytes(100))"
inr_case "unknown type" 'skull_2\.9\.inr:[0-9]+:' "$INR_HDR
out.write(hdr().replace(b'TYPE=float', b'TYPE=complex') + bytes(256))"

mkdir -p "$W/nocache"
expect_fail "missing CGAL archive" "1 2" 'no_such_archive' '' -- \
    env EDBENCH_CGAL_DATA="$W/no_such_archive.tar.gz" "$ED" generate teddy --tets 1000 -o "$W/arch_out" --cache "$W/nocache"

T1=$(date +%s.%N)
echo "time: $(python3 -c "print('%.1f' % ($T1 - $T0))") s"
echo "$PASS passed, $FAIL failed"
[ "$FAIL" = 0 ]
