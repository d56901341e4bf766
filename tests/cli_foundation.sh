#!/usr/bin/env bash
# CLI test of the foundation: generate, info, simulate and gradcheck agree.
#
#   bash tests/cli_foundation.sh EDBENCH TESTDATA
#
# On a small cube (generate cube --res 6) and a small teddy (generate teddy
# --tets 8000 --samples 2; skipped when the CGAL mesh archive is missing):
#   - info --json has exactly the keys vertices, tets, samples, markers,
#     parameter, model, with the right counts (cube res 6: 1296 tets,
#     343 vertices, 218 markers = the surface vertices);
#   - simulate --k truth/k.txt reproduces the noise-free markers
#     (marker_rel_mismatch <= 1e-8) with every rel_residual <= 1e-10;
#   - gradcheck reports an order in [1.9, 2.1] and dd_rel_error <= 1e-5;
#   - the same --seed twice gives byte-identical folders (also for a
#     one-sample cube made three times, where the assembly loops run on all
#     threads); a different seed gives different sample files (teddy; for
#     the cube, whose loads are deterministic by construction, with a random
#     marker subset);
#   - --noise 0.001 moves the markers by an RMS within 20% of 0.001 and
#     leaves everything else of the samples as it was.
# The teddy's tet mesh is cached under TESTDATA/cache (built by Gmsh once).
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
unset EDBENCH_CACHE
export OMP_NUM_THREADS=${OMP_NUM_THREADS:-2} OPENBLAS_NUM_THREADS=${OPENBLAS_NUM_THREADS:-1}

W=$(mktemp -d "${TMPDIR:-/tmp}/edbench-cli-foundation.XXXXXX") || exit 1
trap 'rm -rf "$W"' EXIT
if [ $# -ge 2 ] && [ -n "$2" ] && mkdir -p "$2/cache" 2>/dev/null; then
    CACHE=$(cd "$2/cache" && pwd)
else
    CACHE=$W/cache
    mkdir -p "$CACHE"
fi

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
elapsed() {
    python3 -c "import sys; print('%.1f' % (float(sys.argv[2]) - float(sys.argv[1])))" "$1" "$(date +%s.%N)"
}

# The checks, in python: each prints "ok MESSAGE" / "FAIL MESSAGE" lines,
# which report() counts.
cat >"$W/check.py" <<'EOF'
import filecmp, json, math, os, sys

def out(good, msg):
    print(('ok ' if good else 'FAIL ') + msg)

def load(path):
    with open(path) as f:
        return json.load(f)

def header_count(path):
    with open(path) as f:
        for line in f:
            s = line.split('#')[0].split()
            if s:
                return int(s[0])

def read_sample(path):
    """sections: name -> list of (vertex, [values])"""
    sec, cur = {}, None
    with open(path) as f:
        for line in f:
            s = line.split('#')[0].split()
            if not s:
                continue
            if s[0] in ('forces', 'springs', 'markers'):
                cur = sec.setdefault(s[0], [])
                continue
            cur.append((int(s[0]), [float(x) for x in s[1:]]))
    return sec

def cmd_info(tag, info_json, d, want):
    try:
        info = load(info_json)
    except Exception as e:
        out(False, '%s: info --json is not JSON: %s' % (tag, e))
        return
    keys = {'vertices', 'tets', 'samples', 'markers', 'parameter', 'model'}
    out(set(info) == keys, '%s: info --json keys %s' % (tag, sorted(info)))
    for k, v in want.items():
        if k == 'tets_about':
            got = info.get('tets', -1)
            out(abs(got - v) <= 0.15 * v, '%s: info tets %s within 15%% of %s' % (tag, got, v))
        else:
            out(info.get(k) == v, '%s: info %s = %r (want %r)' % (tag, k, info.get(k), v))
    nv = header_count(os.path.join(d, 'mesh.node'))
    nt = header_count(os.path.join(d, 'mesh.ele'))
    out(info.get('vertices') == nv, '%s: info vertices %s = mesh.node count %s' % (tag, info.get('vertices'), nv))
    out(info.get('tets') == nt, '%s: info tets %s = mesh.ele count %s' % (tag, info.get('tets'), nt))
    gen = load(os.path.join(d, 'truth', 'generator.json'))
    sv = gen.get('info', {}).get('surface_vertices')
    out(info.get('markers') == sv,
        '%s: info markers %s = surface vertices %s (generator.json)' % (tag, info.get('markers'), sv))
    prob = load(os.path.join(d, 'problem.json'))
    out(info.get('samples') == prob.get('samples'),
        '%s: info samples %s = problem.json samples %s' % (tag, info.get('samples'), prob.get('samples')))

def cmd_simulate(tag, sim_json, nsamples):
    try:
        sim = load(sim_json)
    except Exception as e:
        out(False, '%s: simulate --json is not JSON: %s' % (tag, e))
        return
    S = sim.get('samples', [])
    out(len(S) == nsamples, '%s: simulate reports %d samples (want %d)' % (tag, len(S), nsamples))
    for s in S:
        j, rr, mm = s.get('sample'), s.get('rel_residual', math.inf), s.get('marker_rel_mismatch', math.inf)
        out(rr <= 1e-10, '%s: sample %s rel_residual %.3g <= 1e-10' % (tag, j, rr))
        out(mm <= 1e-8, '%s: sample %s marker_rel_mismatch %.3g <= 1e-8' % (tag, j, mm))
    out(math.isfinite(sim.get('objective', math.nan)), '%s: simulate objective is finite' % tag)

def cmd_gradcheck(tag, gc_json):
    try:
        g = load(gc_json)
    except Exception as e:
        out(False, '%s: gradcheck --json is not JSON: %s' % (tag, e))
        return
    order, err = g.get('order'), g.get('dd_rel_error')
    out(isinstance(order, (int, float)) and 1.9 <= order <= 2.1,
        '%s: gradcheck order %s in [1.9, 2.1] (over %s steps)' % (tag, order, g.get('order_points')))
    out(isinstance(err, (int, float)) and err <= 1e-5, '%s: gradcheck dd_rel_error %s <= 1e-5' % (tag, err))

def tree(d):
    files = []
    for root, _, names in os.walk(d):
        for n in names:
            files.append(os.path.relpath(os.path.join(root, n), d))
    return sorted(files)

def cmd_same(tag, a, b):
    fa, fb = tree(a), tree(b)
    out(fa == fb, '%s: same file list (%d files)' % (tag, len(fa)))
    common = [f for f in fa if f in fb]
    gen = os.path.join('truth', 'generator.json')
    diff = [f for f in common if f != gen and not filecmp.cmp(os.path.join(a, f), os.path.join(b, f), shallow=False)]
    out(not diff, '%s: dataset files byte-identical%s' % (tag, (' (differ: %s)' % ', '.join(diff[:5])) if diff else ''))
    if gen in common:
        same = filecmp.cmp(os.path.join(a, gen), os.path.join(b, gen), shallow=False)
        msg = '%s: truth/generator.json byte-identical' % tag
        if not same:
            ja, jb = load(os.path.join(a, gen)), load(os.path.join(b, gen))
            ia, ib = ja.get('info', {}), jb.get('info', {})
            keys = sorted(k for k in set(ja) | set(jb) if k != 'info' and ja.get(k) != jb.get(k))
            keys += sorted('info.' + k for k in set(ia) | set(ib) if ia.get(k) != ib.get(k))
            msg += ' (differ: %s)' % ', '.join(keys)
        out(same, msg)

def cmd_differ(tag, a, b):
    sa = sorted(os.listdir(os.path.join(a, 'samples')))
    sb = sorted(os.listdir(os.path.join(b, 'samples')))
    common = [f for f in sa if f in sb]
    diff = [f for f in common if not filecmp.cmp(os.path.join(a, 'samples', f), os.path.join(b, 'samples', f), shallow=False)]
    out(common and len(diff) == len(common),
        '%s: every common sample file differs (%d of %d)' % (tag, len(diff), len(common)))

def cmd_noise(tag, clean, noisy, sigma):
    sigma = float(sigma)
    names = sorted(os.listdir(os.path.join(clean, 'samples')))
    ss, n, same_rest = 0.0, 0, True
    for f in names:
        a = read_sample(os.path.join(clean, 'samples', f))
        b = read_sample(os.path.join(noisy, 'samples', f))
        if a.get('forces') != b.get('forces') or a.get('springs') != b.get('springs'):
            same_rest = False
        ma, mb = a.get('markers', []), b.get('markers', [])
        if [v for v, _ in ma] != [v for v, _ in mb]:
            same_rest = False
            continue
        for (_, pa), (_, pb) in zip(ma, mb):
            for x, y in zip(pa, pb):
                ss += (x - y) ** 2
                n += 1
    rms = math.sqrt(ss / n) if n else math.nan
    out(same_rest, '%s: noise leaves forces, springs and marker vertices unchanged' % tag)
    out(abs(rms - sigma) <= 0.2 * sigma, '%s: marker noise RMS %.4g within 20%% of %g (%d values)' % (tag, rms, sigma, n))
    p = load(os.path.join(noisy, 'problem.json'))
    out(p.get('noise') == sigma, '%s: problem.json noise = %s' % (tag, p.get('noise')))

cmd = sys.argv[1]
args = sys.argv[2:]
if cmd == 'info':
    tag, info_json, d = args[:3]
    want = {}
    for kv in args[3:]:
        k, v = kv.split('=', 1)
        want[k] = int(v) if v.lstrip('-').isdigit() else v
    cmd_info(tag, info_json, d, want)
elif cmd == 'simulate':
    cmd_simulate(args[0], args[1], int(args[2]))
elif cmd == 'gradcheck':
    cmd_gradcheck(args[0], args[1])
elif cmd == 'same':
    cmd_same(*args)
elif cmd == 'differ':
    cmd_differ(*args)
elif cmd == 'noise':
    cmd_noise(*args)
EOF

# report: counts the ok/FAIL lines of check.py.
report() {
    local line
    while IFS= read -r line; do
        case "$line" in
        "ok "*) ok "${line#ok }" ;;
        "FAIL "*) bad "${line#FAIL }" ;;
        *) [ -n "$line" ] && bad "check.py: $line" ;;
        esac
    done
}
check() {
    report < <(python3 "$W/check.py" "$@" 2>&1)
}

# gen TAG ARGS...: generate into $W/TAG; 0 on success.
gen() {
    local tag=$1
    shift
    local t
    t=$(date +%s.%N)
    if timeout 180 "$ED" generate "$@" -o "$W/$tag" --cache "$CACHE" -q >"$W/$tag.gen.out" 2>"$W/$tag.gen.err"; then
        ok "generate $* ($(elapsed "$t") s)"
        return 0
    fi
    return 1
}
# run_json TAG FILE CMD ARGS...: runs edbench CMD ARGS --json into FILE,
# within TIMEOUT seconds (environment, default 120).
run_json() {
    local tag=$1 file=$2
    shift 2
    local t rc
    t=$(date +%s.%N)
    timeout "${TIMEOUT:-120}" "$ED" "$@" --json >"$file" 2>"$W/err"
    rc=$?
    if [ $rc = 0 ]; then
        echo "     ($tag: edbench $1 took $(elapsed "$t") s)"
        return 0
    fi
    if [ $rc = 124 ]; then
        bad "$tag: edbench $* --json did not finish in ${TIMEOUT:-120} s"
    else
        bad "$tag: edbench $* --json failed (status $rc): $(head -3 "$W/err")"
    fi
    return 1
}

# ---- cube, res 6 ----------------------------------------------------------
if gen cube1 cube --res 6 --seed 1; then
    C=$W/cube1
    run_json cube "$W/cube.info" info "$C" &&
        check info cube "$W/cube.info" "$C" tets=1296 vertices=343 markers=218 samples=3 \
            parameter=bulk model=neo-hookean
    run_json cube "$W/cube.sim" simulate "$C" --k "$C/truth/k.txt" &&
        check simulate cube "$W/cube.sim" 3
    run_json cube "$W/cube.gc" gradcheck "$C" && check gradcheck cube "$W/cube.gc"
    gen cube1b cube --res 6 --seed 1 && check same "cube, same seed" "$C" "$W/cube1b"
    gen cube_noise cube --res 6 --seed 1 --noise 0.001 &&
        check noise "cube --noise 0.001" "$C" "$W/cube_noise" 0.001
    # One sample: the sample loop is serial and the assembly loops run on
    # all threads, so the result must not depend on how they interleave.
    if gen cube_s1a cube --res 8 --samples 1 --seed 1 && gen cube_s1b cube --res 8 --samples 1 --seed 1 &&
        gen cube_s1c cube --res 8 --samples 1 --seed 1; then
        check same "cube --res 8 --samples 1, runs 1 and 2" "$W/cube_s1a" "$W/cube_s1b"
        check same "cube --res 8 --samples 1, runs 1 and 3" "$W/cube_s1a" "$W/cube_s1c"
    fi
    # The cube's loads do not depend on the seed; a random marker subset does.
    if gen cube_m1 cube --res 6 --seed 1 --markers 50 && gen cube_m2 cube --res 6 --seed 2 --markers 50; then
        check differ "cube --markers 50, seeds 1 and 2" "$W/cube_m1" "$W/cube_m2"
    fi
else
    bad "generate cube --res 6: $(head -3 "$W/cube1.gen.err")"
fi

# ---- teddy, about 8000 tets, 2 samples ---------------------------------------
if gen teddy1 teddy --tets 8000 --samples 2 --seed 1; then
    T=$W/teddy1
    run_json teddy "$W/teddy.info" info "$T" &&
        check info teddy "$W/teddy.info" "$T" tets_about=8000 samples=2 parameter=shear model=neo-hookean
    run_json teddy "$W/teddy.sim" simulate "$T" --k "$T/truth/k.txt" &&
        check simulate teddy "$W/teddy.sim" 2
    gen teddy1b teddy --tets 8000 --samples 2 --seed 1 && check same "teddy, same seed" "$T" "$W/teddy1b"
    gen teddy_noise teddy --tets 8000 --samples 2 --seed 1 --noise 0.001 &&
        check noise "teddy --noise 0.001" "$T" "$W/teddy_noise" 0.001
    # (about 15 s of CPU; the limit keeps a stalled Newton from eating the CI budget)
    TIMEOUT=75 run_json teddy "$W/teddy.gc" gradcheck "$T" && check gradcheck teddy "$W/teddy.gc"
    # A second seed: other contacts. Two samples, not one: with one sample
    # the sample loop is no parallel region, and CHOLMOD's own OpenMP
    # regions inside each factorization then make the solves many times
    # slower.
    if gen teddy2 teddy --tets 8000 --samples 2 --seed 2; then
        check differ "teddy, seeds 1 and 2" "$T" "$W/teddy2"
    else
        bad "generate teddy --seed 2: $(head -3 "$W/teddy2.gen.err")"
    fi
elif grep -q "mesh archive not found" "$W/teddy1.gen.err"; then
    echo "skip teddy: $(cat "$W/teddy1.gen.err")"
else
    bad "generate teddy --tets 8000 --samples 2: $(head -3 "$W/teddy1.gen.err")"
fi

echo "time: $(elapsed "$T0") s"
echo "$PASS passed, $FAIL failed"
[ "$FAIL" = 0 ]
