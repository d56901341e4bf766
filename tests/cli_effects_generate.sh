#!/usr/bin/env bash
# CLI test: generate --effect (docs/effects.md) on a small cube.
#
#   bash tests/cli_effects_generate.sh EDBENCH [TESTDATA]
#
# For each effect, a dataset generated with it must declare exactly what a
# plain generate with the same seed declares (problem.json, mesh.ele, the
# forces and springs of every sample; mesh.node too, except for sag, whose
# mesh is the sagged capture) while its markers differ, and
# truth/generator.json must record the effect with its parameters. The frame
# markers must be the plain markers moved by the recorded rigid motion.
# Generation is deterministic. Bad effect names and values end with one
# line on stderr, a non-zero status, and nothing written.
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

W=$(mktemp -d "${TMPDIR:-/tmp}/edbench-cli-fx.XXXXXX") || exit 1
trap 'rm -rf "$W"' EXIT
cd "$W" || exit 1

PASS=0
FAIL=0
ok() {
    PASS=$((PASS + 1))
    echo "ok   $*"
}
bad() {
    FAIL=$((FAIL + 1))
    echo "FAIL $*"
}
check() { # check DESCRIPTION COMMAND...
    local d=$1
    shift
    if "$@"; then ok "$d"; else bad "$d"; fi
}

gen() { # gen DIR ARGS...
    local d=$1
    shift
    "$ED" generate cube -q --res 4 --seed 5 --cache "$W/cache" -o "$d" "$@" 2>"$W/$d.err"
}

# The declared part of a sample file (forces and springs), and its markers.
declared() { sed '/^markers/,$d' "$1"; }
markers() { sed -n '/^markers/,$p' "$1"; }

if ! gen plain; then
    bad "plain generate: $(cat "$W/plain.err")"
    echo "$PASS passed, $FAIL failed"
    exit 1
fi

for fx in gravity frame compliance patch mooney sag; do
    if ! gen "$fx" --effect "$fx"; then
        bad "$fx: generate failed: $(cat "$W/$fx.err")"
        continue
    fi
    check "$fx: problem.json as declared" cmp -s plain/problem.json "$fx/problem.json"
    check "$fx: mesh.ele as declared" cmp -s plain/mesh.ele "$fx/mesh.ele"
    if [ "$fx" = sag ]; then
        check "sag: mesh.node is the sagged capture" bash -c '! cmp -s plain/mesh.node sag/mesh.node'
    else
        check "$fx: mesh.node as declared" cmp -s plain/mesh.node "$fx/mesh.node"
    fi
    same_decl=1
    diff_mark=1
    for s in plain/samples/*.txt; do
        b=$(basename "$s")
        cmp -s <(declared "$s") <(declared "$fx/samples/$b") || same_decl=0
        cmp -s <(markers "$s") <(markers "$fx/samples/$b") && diff_mark=0
    done
    check "$fx: forces and springs as declared" [ $same_decl = 1 ]
    if [ "$fx" = sag ]; then
        # the truth is the generated body: sag shows in the declared mesh only
        same_mark=1
        for s in plain/samples/*.txt; do
            cmp -s <(markers "$s") <(markers "sag/samples/$(basename "$s")") || same_mark=0
        done
        check "sag: markers as plain (the truth is the generated body)" [ $same_mark = 1 ]
    else
        check "$fx: every sample's markers differ from the plain ones" [ $diff_mark = 1 ]
    fi
    check "$fx: truth/k.txt as plain" cmp -s plain/truth/k.txt "$fx/truth/k.txt"
    if python3 - "$fx" <<'EOF'; then ok "$fx: generator.json records the effect"; else bad "$fx: generator.json"; fi
import json, math, sys
fx = sys.argv[1]
g = json.load(open(fx + "/truth/generator.json"))
e = g["effects"]
assert len(e) == 1 and e[0]["name"] == fx and e[0]["default"] is True, e
np = {"gravity": 3, "frame": 6}.get(fx, 1)
assert len(e[0]["theta"]) == np and len(e[0]["param_names"]) == np, e
th, v = e[0]["theta"], e[0]["value"]
if fx == "gravity":
    assert abs(math.sqrt(sum(t * t for t in th)) - v) < 1e-12 * v and v > 0
elif fx == "frame":
    assert abs(math.sqrt(sum(t * t for t in th[:3])) * 180 / math.pi - 0.5) < 1e-12
    assert abs(math.sqrt(sum(t * t for t in th[3:])) - 0.005 * math.sqrt(3)) < 1e-12
else:
    assert th[0] == v and v > 0
    if fx == "compliance":
        assert v == 3
    if fx == "mooney":
        assert v == 0.5
    if fx == "sag":
        assert e[0]["direction"] == [0, 0, -1] and e[0]["max_displacement"] > 0
assert g["truth_rel_residual_max"] <= 1e-11
EOF
done

# The frame markers are the plain markers moved by y = c + R(w)(x - c) + t.
if python3 <<'EOF'; then ok "frame: markers are the recorded rigid motion of the plain ones"; else bad "frame: rigid motion"; fi
import glob, json, math, os
e = json.load(open("frame/truth/generator.json"))["effects"][0]
w, t, c = e["theta"][:3], e["theta"][3:], e["centroid"]
a = math.sqrt(sum(x * x for x in w))
k = [x / a for x in w]
K = [[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]]
K2 = [[sum(K[i][l] * K[l][j] for l in range(3)) for j in range(3)] for i in range(3)]
R = [[(i == j) + math.sin(a) * K[i][j] + (1 - math.cos(a)) * K2[i][j] for j in range(3)] for i in range(3)]
# the centroid of the unit cube
assert max(abs(ci - 0.5) for ci in c) < 1e-14, c
def marks(p):
    lines = open(p).read().split("\n")
    i = [n for n, l in enumerate(lines) if l.startswith("markers")][0]
    return [[float(x) for x in l.split()[1:]] for l in lines[i + 1:] if l.strip()]
worst = 0
for p in sorted(glob.glob("plain/samples/*.txt")):
    xs, ys = marks(p), marks("frame/samples/" + os.path.basename(p))
    assert len(xs) == len(ys) > 0
    for x, y in zip(xs, ys):
        r = [x[i] - c[i] for i in range(3)]
        z = [c[i] + sum(R[i][j] * r[j] for j in range(3)) + t[i] for i in range(3)]
        worst = max(worst, max(abs(z[i] - y[i]) for i in range(3)))
assert worst < 1e-12, worst
EOF

# Neutral values change nothing (frame=0 still shifts by 0.5% of the
# diagonal, so it is left out).
gen neutral --effect compliance=1 --effect gravity=0 --effect mooney=0 --effect patch=0 --effect sag=0
check "neutral values (no frame) leave the samples bit-identical" bash -c '
    for s in plain/samples/*.txt; do cmp -s "$s" "neutral/samples/$(basename "$s")" || exit 1; done'
check "neutral values (no frame) leave the mesh bit-identical" cmp -s plain/mesh.node neutral/mesh.node

# Two effects at once, with values; deterministic.
gen two --effect gravity=0.2 --effect frame=1 --noise 0.001
gen two_again --effect gravity=0.2 --effect frame=1 --noise 0.001
check "two effects: deterministic" bash -c 'diff -r two two_again >/dev/null'
check "two effects: recorded in order" python3 -c '
import json, math
e = json.load(open("two/truth/generator.json"))["effects"]
assert [x["name"] for x in e] == ["gravity", "frame"] and e[0]["default"] is False
assert abs(e[0]["value"] - 0.2) < 1e-15 and abs(e[1]["value"] - 1) < 1e-12
g = json.load(open("gravity/truth/generator.json"))["effects"][0]
# the gravity direction comes from the seed and the effect alone
d0 = [t / e[0]["value"] for t in e[0]["theta"]]
d1 = [t / g["value"] for t in g["theta"]]
assert max(abs(a - b) for a, b in zip(d0, d1)) < 1e-14
'
check "two effects: problem.json declares the noise" python3 -c '
import json; assert json.load(open("two/problem.json"))["noise"] == 0.001'
gen seed6 --effect gravity --seed 6
check "another seed, another gravity direction" python3 -c '
import json
a = json.load(open("gravity/truth/generator.json"))["effects"][0]["theta"]
b = json.load(open("seed6/truth/generator.json"))["effects"][0]["theta"]
assert a != b'
check "the sagged dataset loads and simulates" bash -c "'$ED' simulate sag -q >/dev/null 2>&1"

# layers (outside the library): the declared files as plain, truth/k.txt
# as plain (the stripes are not part of k), other markers, and the effect
# recorded under outside_effects only.
gen layers --effect layers=0.3
check "layers: problem.json and mesh as declared" bash -c \
    'cmp -s plain/problem.json layers/problem.json && cmp -s plain/mesh.node layers/mesh.node'
check "layers: truth/k.txt as plain" cmp -s plain/truth/k.txt layers/truth/k.txt
check "layers: markers differ, forces and springs as declared" bash -c '
    for s in plain/samples/*.txt; do b=$(basename "$s")
        cmp -s <(sed "/^markers/,\$d" "$s") <(sed "/^markers/,\$d" "layers/samples/$b") || exit 1
        cmp -s <(sed -n "/^markers/,\$p" "$s") <(sed -n "/^markers/,\$p" "layers/samples/$b") && exit 1
    done; exit 0'
check "layers: recorded outside the library" python3 -c '
import json, math
g = json.load(open("layers/truth/generator.json"))
assert g["effects"] == [] and len(g["outside_effects"]) == 1
o = g["outside_effects"][0]
assert o["name"] == "layers" and o["in_library"] is False and o["value"] == 0.3
assert abs(math.sqrt(sum(d * d for d in o["direction"])) - 1) < 1e-14 and o["wavelength"] > 0'

# --load-scale and --spring-scale change the declared forces and springs
# by exactly that factor (and so the markers); truth/ records them.
gen scaled --load-scale 2 --spring-scale 0.5
check "scales: every force doubled and every spring stiffness halved" python3 -c '
import glob, os
def read(p):
    f, k, sec = [], [], None
    for l in open(p):
        w = l.split()
        if not w or w[0].startswith("#"):
            continue
        if w[0] in ("forces", "springs", "markers"):
            sec = w[0]
            continue
        if sec == "forces":
            f.append([float(x) for x in w[1:4]])
        elif sec == "springs":
            k.append(float(w[-1]))
    return f, k
n = 0
for p in sorted(glob.glob("plain/samples/*.txt")):
    f0, k0 = read(p)
    f1, k1 = read("scaled/samples/" + os.path.basename(p))
    assert len(f0) == len(f1) > 0 and len(k0) == len(k1) > 0
    assert all(b == 2 * a for u, v in zip(f0, f1) for a, b in zip(u, v))
    assert all(b == 0.5 * a for a, b in zip(k0, k1))
    n += 1
assert n == 3
import json
g = json.load(open("scaled/truth/generator.json"))
assert g["load_scale"] == 2 and g["spring_scale"] == 0.5'

# --load-levels repeats every sample at each factor: sample j*2+l is plain
# sample j with its forces times the l-th level, and the same springs and
# marker vertices; the level-1 copies have plain's markers exactly.
gen ramp --load-levels 0.5,1
check "load levels: 3 samples become 6, forces scaled per level, level 1 = plain" python3 -c '
import json, os
def read(p):
    sec, out = None, {"forces": [], "springs": [], "markers": []}
    for l in open(p):
        w = l.split()
        if not w or w[0].startswith("#"):
            continue
        if w[0] in out:
            sec = w[0]
            continue
        out[sec].append([float(x) for x in w])
    return out
assert sorted(os.listdir("ramp/samples")) == ["%03d.txt" % i for i in range(6)]
for j in range(3):
    p = read("plain/samples/%03d.txt" % j)
    for l, lev in enumerate((0.5, 1.0)):
        r = read("ramp/samples/%03d.txt" % (2 * j + l))
        assert len(r["forces"]) == len(p["forces"]) > 0
        for a, b in zip(p["forces"], r["forces"]):
            assert a[0] == b[0] and all(y == lev * x for x, y in zip(a[1:], b[1:]))
        assert r["springs"] == p["springs"]
        assert [m[0] for m in r["markers"]] == [m[0] for m in p["markers"]]
        if lev == 1.0:
            assert r["markers"] == p["markers"]
        else:
            assert r["markers"] != p["markers"]
assert json.load(open("ramp/truth/generator.json"))["load_levels"] == [0.5, 1]
assert json.load(open("plain/truth/generator.json"))["load_levels"] == [1]'

# Help lists the effects.
check "--help lists the effects" bash -c "'$ED' generate --help | grep -q 'compliance' && '$ED' generate --help | grep -q -- '--effect'"

# Bad input: one line, exit status 1 or 2, nothing written.
: >"$W/out.txt"
: >"$W/err.txt"
for arg in wind compliance=0 compliance=-2 mooney=1 mooney=-0.1 patch=-1 gravity=abc gravity=1x \
    gravity=-1 sag=-1 frame=200 'gravity=' gravity=nan gravity=inf layers=1 layers=-0.5 layers=x; do
    rm -rf badout
    before=$(ls -A "$W" | sort | tr '\n' ' ')
    "$ED" generate cube --res 4 -o badout --effect "$arg" >"$W/out.txt" 2>"$W/err.txt"
    rc=$?
    after=$(ls -A "$W" | sort | tr '\n' ' ')
    lines=$(wc -l <"$W/err.txt")
    if [ $rc -ne 0 ] && [ $rc -lt 128 ] && [ "$lines" -eq 1 ] && [ ! -s "$W/out.txt" ] &&
        [ ! -e badout ] && [ "$before" = "$after" ] && grep -q 'effect' "$W/err.txt"; then
        ok "--effect $arg refused: $(cat "$W/err.txt")"
    else
        bad "--effect $arg: status $rc, $lines lines: $(head -c 300 "$W/err.txt")"
    fi
done
"$ED" generate cube --res 4 -o badout --effect gravity --effect gravity >/dev/null 2>"$W/err.txt"
rc=$?
check "a repeated effect is refused" [ $rc -ne 0 -a ! -e badout -a "$(wc -l <"$W/err.txt")" -eq 1 ]
for arg in "--load-scale 0" "--spring-scale -1" "--load-scale abc" "--load-levels 1,0" \
    "--load-levels 1,,2" "--load-levels 1,2x" "--load-levels 1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1,1"; do
    # shellcheck disable=SC2086
    "$ED" generate cube --res 4 -o badout $arg >/dev/null 2>"$W/err.txt"
    rc=$?
    check "$arg refused in one line, nothing written" [ $rc -ne 0 -a ! -e badout -a "$(wc -l <"$W/err.txt")" -eq 1 ]
done

echo "$PASS passed, $FAIL failed"
[ $FAIL -eq 0 ]
