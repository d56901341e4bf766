#!/usr/bin/env bash
# The discrepancy loop on a small noisy teddy: an injected frame
# misregistration is named, refitted to the noise level and estimated within
# 20% (scripts/effects_score.py); on clean data diagnose finds no
# significant effect for 5 of 5 seeds; the output files have their keys;
# bad input is refused with one line. (make check-effects runs all six
# effects.)
set -u
ED="$1"
HERE=$(cd "$(dirname "$0")/.." && pwd)
pass=0
fail=0
ok() { if "$@"; then pass=$((pass + 1)); else fail=$((fail + 1)); echo "FAILED: $*" >&2; fi; }
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
DATA="teddy --tets 1000 --samples 3"
FIT="--method type1-exact --lbfgs --iters 400"
LOOP="--confirm 2"

"$ED" generate $DATA --noise 1e-4 --effect frame -o "$T/fr" -q || exit 1
"$ED" loop "$T/fr" $FIT $LOOP -o "$T/lf" -q >"$T/lf.log" 2>&1
rc=$?
[ $rc -eq 0 ] || cat "$T/lf.log"
ok test $rc -eq 0
ok python3 "$HERE/scripts/effects_score.py" "$T/lf" "$T/fr"
ok python3 - "$T/lf" <<'PY'
import json, os, sys
d = sys.argv[1]
L = json.load(open(d + "/loop.json"))
assert set(L) >= {"stages", "chosen", "noise"}, L.keys()
for s in L["stages"]:
    assert set(s) >= {"effect", "theta", "rms_fit", "rms_heldout", "k_rel_err"}, s.keys()
assert L["stages"][0]["effect"] is None and L["stages"][1]["effect"] == "frame"
assert len(L["stages"][1]["theta"]) == 6
# the last stage's diagnosis found nothing more, and the files are there
assert L["stages"][-1]["decision"] == "no significant effect", L["stages"][-1]
for f in ("report.md", "loop.json", "stage0/diagnose.json", "stage0/residual.vtk",
          "stage1/model.json", "stage0/diagnose.gp", "stage0/diagnose.dat"):
    assert os.path.getsize(os.path.join(d, f)) > 0, f
D = json.load(open(d + "/stage0/diagnose.json"))
assert D["chosen"] == "frame" and D["candidates"][0]["effect"] == "frame"
assert "| stage | effect added |" in open(d + "/report.md").read()
PY

# clean data: no significant effect, 5 of 5 seeds
for seed in 1 2 3 4 5; do
    "$ED" generate $DATA --noise 1e-4 --seed $seed -o "$T/c$seed" -q || exit 1
    "$ED" fit "$T/c$seed" $FIT --heldout 0.2 -o "$T/r$seed" -q
    d=$("$ED" diagnose "$T/r$seed" -q | sed -n 's/^decision: //p')
    echo "clean seed $seed: $d"
    ok test "$d" = "no significant effect"
done
"$ED" diagnose "$T/r1" --json -q >"$T/d.json"
ok python3 -c "import json,sys; d=json.load(open(sys.argv[1])); assert d['decision']=='no significant effect' and len(d['candidates'])==6" "$T/d.json"

# bad input: one line, non-zero, nothing half-written
expect_fail() { # expect_fail CODE ARGS...
    local code=$1
    shift
    "$ED" "$@" >"$T/out" 2>"$T/err"
    local rc=$?
    [ $rc -eq "$code" ] && [ "$(wc -l <"$T/err")" -eq 1 ]
}
ok expect_fail 1 diagnose "$T/nonexistent"
ok expect_fail 2 loop "$T/c1" -o "$T/lx"
ok expect_fail 2 loop "$T/c1" --method type1-exact -o "$T/lf"
ok expect_fail 2 fit "$T/c1" --method type1-exact --with-effect wind -o "$T/x1"
ok expect_fail 2 fit "$T/c1" --method type1-exact --with-effect gravity=1,2 -o "$T/x2"
ok expect_fail 2 fit "$T/c1" --method type1-exact --heldout 0.95 -o "$T/x3"
ok test ! -e "$T/x1" -a ! -e "$T/x2" -a ! -e "$T/x3" -a ! -e "$T/lx"
# --force over the loop folder lf with a dataset whose stage 0 fails (a
# huge force): lf is kept as it was
python3 "$(dirname "$0")/huge_force_copy.py" "$T/c1" "$T/huge"
before=$(cd "$T/lf" && find . -type f -exec md5sum {} + | sort)
"$ED" loop "$T/huge" --method type1-exact --iters 2 -o "$T/lf" --force -q >"$T/out" 2>"$T/err"
ok test $? -ne 0
ok test "$(cd "$T/lf" && find . -type f -exec md5sum {} + | sort)" = "$before"
ok test -z "$(ls -d "$T"/lf.old.* 2>/dev/null)"
echo "$pass passed, $fail failed"
[ $fail -eq 0 ]
