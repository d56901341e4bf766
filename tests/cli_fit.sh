#!/usr/bin/env bash
# edbench fit on small cubes: every method runs, lowers the exact objective
# and writes the run folder; L-BFGS and gradient descent reach the same k on
# an exact, well-regularized problem; a starved inexact run (A = B = 2) is
# caught by the watchdog without NaN; bad options are refused.
set -u
ED="$1"
pass=0
fail=0
ok() { if "$@"; then pass=$((pass + 1)); else fail=$((fail + 1)); echo "FAILED: $*" >&2; fi; }
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
"$ED" generate cube --res 4 -o "$T/c4" -q || { echo "generate failed"; exit 1; }

check_run() { # check_run RUN MIN_RATIO: files, columns, no NaN, objective lowered by MIN_RATIO
    python3 - "$1" "$2" <<'PY'
import csv, json, math, os, sys
run, ratio = sys.argv[1], float(sys.argv[2])
cols = "iter,time_s,obj_inexact,obj_exact,grad_norm,step,step_up,A,B,eta,backtracks,k_rel_err,forward_s,adjoint_s,event".split(",")
for f in ("meta.json", "summary.json", "k.txt", "k.vtk", "iterations.csv"):
    if not os.path.getsize(os.path.join(run, f)):
        sys.exit("%s empty" % f)
text = open(os.path.join(run, "iterations.csv")).read()
rows = list(csv.DictReader(open(os.path.join(run, "iterations.csv"))))
for r in rows:
    for c, v in r.items():
        if c != "event" and v != "" and not math.isfinite(float(v)):
            sys.exit("non-finite %s at iteration %s" % (c, r["iter"]))
header = text.split("\n")[0].split(",")
if header[:len(cols)] != cols:
    sys.exit("columns: %s" % header)
if rows[0]["obj_exact"] == "" or rows[-1]["obj_exact"] == "":
    sys.exit("obj_exact missing at iteration 0 or at the end")
for r in rows:
    if "watchdog" in r["event"] and r["obj_exact"] == "":
        sys.exit("watchdog row without obj_exact")
s = json.load(open(os.path.join(run, "summary.json")))
if not s["obj_exact_final"] * ratio <= s["obj_exact_initial"]:
    sys.exit("objective %g -> %g: less than %gx" % (s["obj_exact_initial"], s["obj_exact_final"], ratio))
if not s["k_rel_err_final"] < s["k_rel_err_initial"]:
    sys.exit("k_rel_err did not fall")
nt = int(open(os.path.join(run, "k.vtk")).read().split("CELLS")[1].split()[0])
k = [l for l in open(os.path.join(run, "k.txt")) if not l.startswith("#")]
if len(k) != nt:
    sys.exit("k.txt has %d values for %d tets" % (len(k), nt))
print("%s: %d rows, objective %.3e -> %.3e, k_rel_err %.4f -> %.4f" % (os.path.basename(run), len(rows),
      s["obj_exact_initial"], s["obj_exact_final"], s["k_rel_err_initial"], s["k_rel_err_final"]))
PY
}

for m in type1-exact type1-inexact type2-exact type2-inexact type3-exact type3-inexact; do
    "$ED" fit "$T/c4" --method $m --iters 30 --P 5 -o "$T/$m" -q
    ok test $? -eq 0
    ok check_run "$T/$m" 20
done
# --precond gn-diag: gradient descent along M^-1 g (solvers/gn_precond.h).
# M^-1 g is a descent direction, so exact gradient descent, whose Armijo test
# is on the exact objective, lowers it at every row; diag(J^T J) is exact
# from unit vectors when the probe budget covers a sample's 294 marker
# coordinates, estimated from probes when it does not; meta.json and the
# run's label name the preconditioner.
"$ED" fit "$T/c4" --method type1-exact --precond gn-diag --precond-probes 294 --iters 30 \
    -o "$T/gn1" 2>"$T/gn1.log"
ok test $? -eq 0
ok check_run "$T/gn1" 20
ok grep -q "precond: Gauss-Newton diagonal (exact, one solve per marker coordinate)" "$T/gn1.log"
ok python3 - "$T/gn1" <<'PY'
import csv, json, sys
rows = list(csv.DictReader(open(sys.argv[1] + "/iterations.csv")))
c = [float(r["obj_exact"]) for r in rows]
bad = [i for i in range(1, len(c)) if not c[i] < c[i - 1]]
o = json.load(open(sys.argv[1] + "/meta.json"))["options"]
sys.exit(bool(bad) or o["precond"] != "gn-diag" or o["precond_probes"] != 294)
PY
for m in type1-inexact type2-inexact type3-inexact; do
    "$ED" fit "$T/c4" --method $m --precond gn-diag --precond-probes 293 --iters 30 --P 5 \
        -o "$T/gn-$m" 2>"$T/gn-$m.log"
    ok test $? -eq 0
    ok check_run "$T/gn-$m" 20
    ok grep -q "precond: Gauss-Newton diagonal (293 Rademacher probes per sample)" "$T/gn-$m.log"
done
# with --lbfgs: L-BFGS in the variables k / (scale w), w = diag(M)^-1/2
for m in type1-exact type2-inexact; do
    "$ED" fit "$T/c4" --method $m --lbfgs --precond gn-diag --iters 30 --P 5 \
        -o "$T/gn-$m-lbfgs" 2>"$T/gn-$m-lbfgs.log"
    ok test $? -eq 0
    ok check_run "$T/gn-$m-lbfgs" 20
    ok grep -q "precond: Gauss-Newton diagonal" "$T/gn-$m-lbfgs.log"
done
# --precond-refresh N: every N iterations L-BFGS computes diag(M) again at its
# k and restarts in the new variables. For an exact method (states to
# Newton's tolerance) with no restart before it, that is what a fit started
# from that k does: 10 iterations with a refresh at 5 end at the k of 5
# iterations continued by 5 from their k.txt, while 10 without the refresh
# end elsewhere; the second diagonal is not the first.
GNX="--method type1-exact --lbfgs --precond gn-diag --precond-probes 294"
"$ED" fit "$T/c4" $GNX --precond-refresh 5 --iters 10 -o "$T/gnr" 2>"$T/gnr.log"
ok test $? -eq 0
"$ED" fit "$T/c4" $GNX --iters 5 -o "$T/gnr-a" -q &&
    "$ED" fit "$T/c4" $GNX --iters 5 --k "$T/gnr-a/k.txt" -o "$T/gnr-b" -q &&
    "$ED" fit "$T/c4" $GNX --iters 10 -o "$T/gnr-none" -q
ok test $? -eq 0
ok test "$(grep -c "precond: Gauss-Newton diagonal" "$T/gnr.log")" -eq 2
ok test "$(grep -o "diag(J^T J) in .*" "$T/gnr.log" | sort -u | wc -l)" -eq 2
"$ED" compare "$T/gnr-b" "$T/gnr" "$T/gnr-none" --json >"$T/gnr.json"
ok test $? -eq 0
ok python3 - "$T/gnr" "$T/gnr-b" "$T/gnr.json" <<'PY'
import csv, json, sys
def rows(run): return list(csv.DictReader(open(run + "/iterations.csv")))
r, b, cmp = sys.argv[1:]
ev = [x["iter"] for x in rows(r) if "precond-refresh" in x["event"]]
obj = max(abs(float(x["obj_exact"]) / float(y["obj_exact"]) - 1) for x, y in zip(rows(r)[6:], rows(b)[1:]))
d_refresh, d_none = (x["dist"] for x in json.load(open(cmp))["runs"])
print("refresh at", ev, "| k vs the continued run", d_refresh, "objectives", obj,
      "| k without the refresh", d_none)
sys.exit(not (ev == ["5"] and json.load(open(r + "/summary.json"))["precond_refreshes"] == 1
              and json.load(open(r + "/meta.json"))["options"]["precond_refresh"] == 5
              and d_refresh < 1e-7 and obj < 1e-8 and d_none > 1e-4))
PY
"$ED" compare "$T/gn1" "$T/gn-type2-inexact" "$T/gn-type2-inexact-lbfgs" >"$T/gn.cmp"
ok grep -q "type2-inexact+gn-diag " "$T/gn.cmp"
ok grep -q "type2-inexact+lbfgs+gn-diag " "$T/gn.cmp"
for m in type1-exact type1-inexact type2-inexact; do
    "$ED" fit "$T/c4" --method $m --lbfgs --iters 30 --P 5 -o "$T/$m-lbfgs" -q
    ok test $? -eq 0
    ok check_run "$T/$m-lbfgs" 20
done
meta_option() { # meta_option RUN NAME: meta.json's options.NAME, as JSON (true, 10, 0.1)
    python3 -c 'import json,sys; print(json.dumps(json.load(open(sys.argv[1] + "/meta.json"))["options"][sys.argv[2]]))' "$1" "$2"
}
same_iterates() { # same_iterates RUN RUN...: every non-timing column of iterations.csv equal
    # (and not the columns named in $SAME_SKIP)
    python3 - "$@" <<'PY'
import csv, os, sys
skip = ("time_s", "forward_s", "adjoint_s") + tuple(os.environ.get("SAME_SKIP", "").split())
def rows(d):
    return [{c: v for c, v in r.items() if c not in skip}
            for r in csv.DictReader(open(d + "/iterations.csv"))]
first = rows(sys.argv[1])
for d in sys.argv[2:]:
    if rows(d) != first:
        sys.exit("iterates of %s differ from %s" % (d, sys.argv[1]))
PY
}
# the lazy L-BFGS gradient skips the adjoint only where libLBFGS's line search
# rejects the trial and never reads the gradient: with it off, the same
# iterates (every column but the timings) and the same k, the same number of
# evaluations, and no gradient skipped; with it on, some are skipped
for m in type1-exact type2-inexact; do
    "$ED" fit "$T/c4" --method $m --lbfgs --lbfgs-lazy-gradient off --iters 30 --P 5 \
        -o "$T/$m-lbfgs-eager" -q
    ok test $? -eq 0
    ok same_iterates "$T/$m-lbfgs" "$T/$m-lbfgs-eager"
    ok cmp -s "$T/$m-lbfgs/k.txt" "$T/$m-lbfgs-eager/k.txt"
    ok test "$(meta_option "$T/$m-lbfgs" lbfgs_lazy_gradient)" = true
    ok test "$(meta_option "$T/$m-lbfgs-eager" lbfgs_lazy_gradient)" = false
    ok python3 - "$T/$m-lbfgs" "$T/$m-lbfgs-eager" <<'PY'
import json, sys
lazy, eager = sys.argv[1], sys.argv[2]
sl, se = (json.load(open(d + "/summary.json")) for d in (lazy, eager))
if sl["lbfgs_evaluations"] != se["lbfgs_evaluations"]:
    sys.exit("evaluations %d against %d" % (sl["lbfgs_evaluations"], se["lbfgs_evaluations"]))
if se["lbfgs_gradients_skipped"] != 0 or not sl["lbfgs_gradients_skipped"] > 0:
    sys.exit("skipped %d (lazy), %d (eager)" % (sl["lbfgs_gradients_skipped"], se["lbfgs_gradients_skipped"]))
print("%s: %d evaluations, %d gradients skipped, same iterates" % (lazy.split("/")[-1],
      sl["lbfgs_evaluations"], sl["lbfgs_gradients_skipped"]))
PY
done

# the stale-objective check: on a starved run (A = B = 16) some line searches
# end after a step of 0 fails too. The check predicts that no later trial of
# the search would pass; here each such search is one that would have failed
# anyway without the check (same iterates and events, restarts included), so
# the check only saved the evaluations in between. With the lazy gradient
# off as well, the same iterates again.
for v in on off; do
    "$ED" fit "$T/c4" --method type2-inexact --lbfgs --A 16 --B 16 --lbfgs-stale-check $v \
        --iters 30 --P 5 -o "$T/stale-$v" -q
    ok test $? -eq 0
done
"$ED" fit "$T/c4" --method type2-inexact --lbfgs --A 16 --B 16 --lbfgs-lazy-gradient off \
    --iters 30 --P 5 -o "$T/stale-eager" -q
ok test $? -eq 0
ok same_iterates "$T/stale-on" "$T/stale-off" "$T/stale-eager"
ok test "$(meta_option "$T/stale-on" lbfgs_stale_check)" = true
ok test "$(meta_option "$T/stale-off" lbfgs_stale_check)" = false
ok python3 - "$T/stale-on" "$T/stale-off" <<'PY'
import json, sys
on, off = sys.argv[1], sys.argv[2]
s_on, s_off = (json.load(open(d + "/summary.json")) for d in (on, off))
n = s_on["lbfgs_stale_searches"]
if not n > 0 or s_off["lbfgs_stale_searches"] != 0 or s_off["lbfgs_stale_checks"] != 0:
    sys.exit("stale searches %d (on), %d (off)" % (n, s_off["lbfgs_stale_searches"]))
if not s_on["lbfgs_stale_checks"] >= n:
    sys.exit("%d checks for %d stale searches" % (s_on["lbfgs_stale_checks"], n))
if not s_on["lbfgs_evaluations"] < s_off["lbfgs_evaluations"]:
    sys.exit("evaluations %d (on) against %d (off)" % (s_on["lbfgs_evaluations"], s_off["lbfgs_evaluations"]))
print("stale check: %d of %d checks ended their search, %d evaluations against %d, same iterates"
      % (n, s_on["lbfgs_stale_checks"], s_on["lbfgs_evaluations"], s_off["lbfgs_evaluations"]))
PY
# exact methods have no stale objective: the check is off for them
ok test "$(meta_option "$T/type1-exact-lbfgs" lbfgs_stale_check)" = false

# --precond-refresh-stall N: at a restart after a failed line search (libLBFGS's
# -998, no decrease within the cap, or -994, no descent direction), diag(M)
# again at the accepted point if the last one is N or more iterations old,
# and not where the run backtracks instead. On starved runs (A = B = 16 and
# 4) with failed searches: every refresh sits just before such a restart,
# every such restart without one comes less than N iterations after the
# last diagonal, the counts agree, and with N above the budget the iterates
# are those of N = 0. With P = 1000 the watchdog checks only after failed
# searches, and some of them backtrack where a refresh would be due.
GNS="--method type2-inexact --lbfgs --precond gn-diag --iters 40"
for n in 0 3 1000; do
    "$ED" fit "$T/c4" $GNS --A 16 --B 16 --P 5 --precond-refresh-stall $n -o "$T/gns$n" \
        2>"$T/gns$n.log"
    ok test $? -eq 0
done
"$ED" fit "$T/c4" $GNS --A 4 --B 4 --P 1000 --precond-refresh-stall 1 -o "$T/gnsw" 2>"$T/gnsw.log"
ok test $? -eq 0
ok same_iterates "$T/gns0" "$T/gns1000"
ok test "$(meta_option "$T/gns3" precond_refresh_stall)" = 3
stall_refreshes() { # stall_refreshes RUN N: where the refreshes fall (above)
    python3 - "$1" "$2" <<'PY'
import csv, json, re, sys
run, n = sys.argv[1], int(sys.argv[2])
last, refreshes, unrefreshed, backtracks, statuses = 0, [], 0, 0, set()
restart = ("lbfgs-restart(-998)", "lbfgs-restart(-994)")
for r in csv.DictReader(open(run + "/iterations.csv")):
    it, toks = int(r["iter"]), r["event"].split(";")
    for i, a in enumerate(toks):
        nxt = toks[i + 1] if i + 1 < len(toks) else ""
        prev = toks[i - 1] if i else ""
        if a == "precond-refresh(stall)":
            if nxt not in restart or it - last < n:
                sys.exit("refresh at iteration %d (then %r), the last diagonal at %d" % (it, nxt, last))
            refreshes.append(it)
            statuses.add(nxt)
            last = it
        elif a in restart and prev != "precond-refresh(stall)":
            if it - last >= n:
                sys.exit("no refresh at the restart of iteration %d (last diagonal %d)" % (it, last))
            unrefreshed += 1
        elif "backtrack" in a:
            backtracks += 1
diags = re.findall(r"precond: Gauss-Newton diagonal .*diag\(J\^T J\) in (.*)",
                   open(run + ".log").read())
s = json.load(open(run + "/summary.json"))
print("%s: stall refreshes at %s %s | restarts without one %d | backtracks %d | diagonals %d (%d distinct)"
      % (run.split("/")[-1], refreshes, sorted(statuses), unrefreshed, backtracks, len(diags),
         len(set(diags))))
ok = (len(refreshes) >= 2 and s["precond_refreshes"] == len(refreshes)
      and len(diags) == 1 + len(refreshes) and len(set(diags)) >= 2)
# what each run is there for: N = 3 skips some restarts; A = B = 4 backtracks
# where N = 1 would refresh, and refreshes at both statuses
ok = ok and (unrefreshed >= 1 if n > 1 else backtracks >= 1 and len(statuses) == 2)
sys.exit(not ok)
PY
}
ok stall_refreshes "$T/gns3" 3
ok stall_refreshes "$T/gnsw" 1
ok test "$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["precond_refreshes"])' \
    "$T/gns0/summary.json")" = 0

# The watchdog's gradient check: at each watchdog check also the exact
# gradient (eqs. 4-7), and the inexact gradient's relative error in
# grad_err. It changes no iterate (L-BFGS with a fixed line-search cap;
# with the default cap an accurate check lengthens the searches, tested
# below): off gives the same rows but grad_err, the same k, and an empty
# grad_err. On, grad_err is filled at exactly the
# rows of a watchdog check, also those of a check that L-BFGS's restart runs
# at once after a failed line search (sooner than P). And it measures the
# inexact gradient: with
# A = B = 8 the Chebyshev solves leave errors above 5% at every check;
# with A = B = 2000 they have converged and the error is below 1e-6, also
# under tau3 continuation (the exact gradient carries the current tau3, not
# the dataset's: without that correction it is off by the tau3 change).
for mu in type2-inexact:gd type2-inexact:lbfgs type1-inexact:gd type3-inexact:gd; do
    m=${mu%:*} u=${mu#*:} cap=()
    [ "$u" = lbfgs ] && cap=(--lbfgs-linesearch 10)
    for v in on off; do
        "$ED" fit "$T/c4" --method $m --update $u --A 16 --B 16 --P 3 --iters 25 \
            --grad-check $v "${cap[@]}" -o "$T/gc-$m-$u-$v" -q
        ok test $? -eq 0
    done
    SAME_SKIP=grad_err ok same_iterates "$T/gc-$m-$u-on" "$T/gc-$m-$u-off"
    ok cmp -s "$T/gc-$m-$u-on/k.txt" "$T/gc-$m-$u-off/k.txt"
    ok test "$(meta_option "$T/gc-$m-$u-on" grad_check)" = true
    ok test "$(meta_option "$T/gc-$m-$u-off" grad_check)" = false
    ok python3 - "$T/gc-$m-$u-on" "$T/gc-$m-$u-off" "$u" <<'PY'
import csv, sys
on, off = (list(csv.DictReader(open(d + "/iterations.csv"))) for d in sys.argv[1:3])
checks = [r for r in on if "watchdog" in r["event"]]
filled = [r for r in on if r["grad_err"] != ""]
if not checks or filled != checks:
    sys.exit("grad_err at iterations %s, watchdog checks at %s"
             % ([r["iter"] for r in filled], [r["iter"] for r in checks]))
if any(r["grad_err"] != "" for r in off):
    sys.exit("grad_err filled with --grad-check off")
its = [int(r["iter"]) for r in checks]
early = [b for a, b in zip(its, its[1:]) if b - a < 3]
if sys.argv[3] == "lbfgs" and not early:
    sys.exit("no check sooner than P after a failed line search: %s" % its)
print("%s: grad_err at the %d watchdog checks (%d sooner than P), from %.3g to %.3g; same iterates off"
      % (sys.argv[1].split("/")[-1], len(checks), len(early), min(float(r["grad_err"]) for r in checks),
         max(float(r["grad_err"]) for r in checks)))
PY
done
grad_errs() { # grad_errs RUN LO HI [TAU3S]: every row has LO < grad_err < HI (and >= TAU3S tau3 values)
    python3 - "$@" <<'PY'
import csv, sys
run, lo, hi = sys.argv[1], float(sys.argv[2]), float(sys.argv[3])
rows = list(csv.DictReader(open(run + "/iterations.csv")))[1:]
if any(r["grad_err"] == "" for r in rows):
    sys.exit("%s: rows without grad_err at iterations %s" % (run, [r["iter"] for r in rows if r["grad_err"] == ""]))
e = [float(r["grad_err"]) for r in rows]
if not (e and all(lo < x < hi for x in e)):
    sys.exit("%s: grad_err %s not within (%g, %g)" % (run, e, lo, hi))
tau = {r["tau3"] for r in rows}
if len(sys.argv) > 4 and len(tau) < int(sys.argv[4]):
    sys.exit("%s: only tau3 %s" % (run, tau))
print("%s: grad_err %.3g to %.3g over %d rows, %d tau3 values" % (run.split("/")[-1], min(e), max(e), len(e), len(tau)))
PY
}
"$ED" fit "$T/c4" --method type2-inexact --A 8 --B 8 --P 1 --iters 6 -o "$T/gc-a8" -q
ok grad_errs "$T/gc-a8" 0.05 1e9
"$ED" fit "$T/c4" --method type2-inexact --A 2000 --B 2000 --P 1 --iters 6 -o "$T/gc-a2000" -q
ok grad_errs "$T/gc-a2000" -1 1e-6
"$ED" fit "$T/c4" --method type2-inexact --A 2000 --B 2000 --P 1 --iters 6 --tau3-start 1000 \
    --tau3-every 2 -o "$T/gc-tau3" -q
ok grad_errs "$T/gc-tau3" -1 1e-6 3
ok test "$(meta_option "$T/type1-exact" grad_check)" = false
"$ED" fit "$T/c4" --method type2-inexact --exact-solver chebyshev --P 1 --iters 3 -o "$T/gc-cheb" -q
ok test $? -eq 0
ok test "$(meta_option "$T/gc-cheb" grad_check)" = false
ok test "$(awk -F, 'NR > 1 && $17 != ""' "$T/gc-cheb/iterations.csv" | wc -l)" -eq 0
ok test "$(awk -F, 'NR > 1 && $4 != ""' "$T/gc-cheb/iterations.csv" | wc -l)" -gt 1

# the line-search cap by method (10 inexact Chebyshev, 40 otherwise) and by option
ok test "$(meta_option "$T/type2-inexact-lbfgs" lbfgs_linesearch)" = 10
ok test "$(meta_option "$T/type1-exact-lbfgs" lbfgs_linesearch)" = 40
ok test "$(meta_option "$T/type1-inexact-lbfgs" lbfgs_linesearch)" = 40
"$ED" fit "$T/c4" --method type2-inexact --lbfgs --lbfgs-linesearch 3 --iters 30 --P 5 \
    -o "$T/ls3" -q
ok test $? -eq 0
ok check_run "$T/ls3" 20
ok test "$(meta_option "$T/ls3" lbfgs_linesearch)" = 3
ok test "$(meta_option "$T/ls3" lbfgs_linesearch_accurate)" = 3

# The adaptive cap of inexact Chebyshev forwards: 10 evaluations per line
# search until a gradient check measures grad_err <= 0.1, then 40. With
# --lbfgs-max-dk 1e-4 a search from a step of 0.1 max|k| needs 10 halvings
# (11 evaluations). At A = B = 2000 (grad_err ~1e-15, checked every
# iteration) the searches after the first check run up to 40 evaluations
# and L-BFGS goes on without a restart; with the check off no search runs
# past 10 (at most 9 backtracks in a row), and L-BFGS restarts again and
# again. And where every check measures more than 0.1 (A = B = 16, the
# gradient-check runs above: 0.16 to 1.0), the default cap gives the same
# rows and the same evaluations as a fixed cap of 10.
ok test "$(meta_option "$T/type2-inexact-lbfgs" lbfgs_linesearch_accurate)" = 40
ok test "$(meta_option "$T/type1-exact-lbfgs" lbfgs_linesearch_accurate)" = 40
for v in on off; do
    "$ED" fit "$T/c4" --method type2-inexact --lbfgs --A 2000 --B 2000 --P 1 --iters 8 \
        --lbfgs-max-dk 1e-4 --grad-check $v -o "$T/lsa-$v" -q
    ok test $? -eq 0
done
ok test "$(meta_option "$T/lsa-off" lbfgs_linesearch_accurate)" = 10
ok python3 - "$T/lsa-on" "$T/lsa-off" <<'PY'
import csv, sys
on, off = (list(csv.DictReader(open(r + "/iterations.csv"))) for r in sys.argv[1:3])
def long_rows(rows):
    return [int(r["iter"]) for r in rows if int(r["backtracks"]) >= 10]
def restarts(rows):
    return sum(r["event"].count("lbfgs-restart") for r in rows)
if not long_rows(on) or min(long_rows(on)) < 2:
    sys.exit("on: searches over 10 evaluations at %s (want some, after the first check)" % long_rows(on))
if long_rows(off):
    sys.exit("off: searches over 10 evaluations at %s" % long_rows(off))
if restarts(on) > 1 or restarts(off) < 5:
    sys.exit("restarts: %d on, %d off" % (restarts(on), restarts(off)))
print("adaptive cap: %d searches over 10 evaluations, %d restart(s); off: %d restarts"
      % (len(long_rows(on)), restarts(on), restarts(off)))
PY
"$ED" fit "$T/c4" --method type2-inexact --lbfgs --A 16 --B 16 --P 3 --iters 25 \
    -o "$T/lsa-inaccurate" -q
ok test $? -eq 0
ok same_iterates "$T/lsa-inaccurate" "$T/gc-type2-inexact-lbfgs-on"
ok python3 - "$T/lsa-inaccurate" "$T/gc-type2-inexact-lbfgs-on" <<'PY'
import csv, json, sys
a, b = sys.argv[1:3]
e = [float(r["grad_err"]) for r in csv.DictReader(open(a + "/iterations.csv")) if r["grad_err"]]
if not e or min(e) <= 0.1:
    sys.exit("lsa-inaccurate: grad_err %s, not all above 0.1" % e)
ev = [json.load(open(r + "/summary.json"))["lbfgs_evaluations"] for r in (a, b)]
if ev[0] != ev[1]:
    sys.exit("lbfgs_evaluations %d (default cap) against %d (cap 10)" % tuple(ev))
print("inaccurate checks (%.2g to %.2g): default cap = cap 10, %d evaluations" % (min(e), max(e), ev[0]))
PY

# the L-BFGS trial step cap: 0.1 max|k| by default under an inexact Chebyshev
# forward, none otherwise; with --lbfgs-max-dk 0.01 one iteration changes no
# k by more than 0.01 max|k0|, and without the cap the same iteration does
ok test "$(meta_option "$T/type2-inexact-lbfgs" lbfgs_max_dk)" = 0.1
ok test "$(meta_option "$T/type1-exact-lbfgs" lbfgs_max_dk)" = 0.0
for cap in 0.01 0; do
    "$ED" fit "$T/c4" --method type2-inexact --lbfgs --lbfgs-max-dk $cap --iters 1 -o "$T/dk$cap" -q
    ok test $? -eq 0
done
ok test "$(meta_option "$T/dk0.01" lbfgs_max_dk)" = 0.01
dk() { # largest |k - k0| / max|k0| of run $1
    python3 - "$T/c4/problem.json" "$1/k.txt" <<'PY'
import json, sys
k0 = json.load(open(sys.argv[1]))["k_initial"]
k = [float(l) for l in open(sys.argv[2]) if not l.startswith("#")]
print(max(abs(x - k0) for x in k) / abs(k0))
PY
}
ok python3 -c "import sys; d=float(sys.argv[1]); sys.exit(0 if 0 < d <= 0.01 * (1 + 1e-12) else 1)" "$(dk "$T/dk0.01")"
ok python3 -c "import sys; sys.exit(0 if float(sys.argv[1]) > 0.01 else 1)" "$(dk "$T/dk0")"

# A = B = 2: the watchdog backtracks and grows A and B; no NaN is written
"$ED" fit "$T/c4" --method type2-inexact --A 2 --B 2 --P 4 --iters 40 -o "$T/starved" -q
ok test $? -eq 0
ok check_run "$T/starved" 2
ok python3 -c "
import csv,sys
r=list(csv.DictReader(open('$T/starved/iterations.csv')))
sys.exit(0 if any('backtrack' in x['event'] for x in r) and max(int(x['A']) for x in r) > 2 else 1)"

# NaN recovery, through the test hook EDBENCH_FAULT_NAN_TRIALS (the listed
# trial forwards report NaN, solvers/fault_inject.h). A NaN at the first
# evaluation of an lbfgs() call gives libLBFGS a zero gradient, and it
# returns LBFGS_ALREADY_MINIMIZED: the run stopped at iteration 0 as
# "converged". Now the inexact run backtracks with doubled A and B and goes
# on (1.97e-3 -> 3.29e-5 in 30 iterations, as without the fault); the exact
# run restarts at the same point (the same objective as without the fault)
# and stops with a reason that names the failure when two restarts in a row
# fail; a failed line search before one failed start is not two.
"$ED" fit "$T/c4" --method type2-inexact --lbfgs --gamma 1 --iters 30 -o "$T/nan-lb" -q
ok test $? -eq 0
EDBENCH_FAULT_NAN_TRIALS=1 "$ED" fit "$T/c4" --method type2-inexact --lbfgs --gamma 1 --iters 30 \
    -o "$T/nan-lbi" -q 2>"$T/err"
ok test $? -eq 0
ok grep -q "EDBENCH_FAULT_NAN_TRIALS is set" "$T/err"
ok check_run "$T/nan-lbi" 30
"$ED" fit "$T/c4" --method type1-exact --lbfgs --iters 30 -o "$T/nan-le" -q
EDBENCH_FAULT_NAN_TRIALS=1 "$ED" fit "$T/c4" --method type1-exact --lbfgs --iters 30 \
    -o "$T/nan-lei" -q 2>/dev/null
ok test $? -eq 0
EDBENCH_FAULT_NAN_TRIALS=1,2 "$ED" fit "$T/c4" --method type1-exact --lbfgs --iters 30 \
    -o "$T/nan-le2" -q 2>/dev/null
ok test $? -eq 0
# trials 2-41: the first line search fails (40 evaluations), then the
# restart's first evaluation; the next restart succeeds
EDBENCH_FAULT_NAN_TRIALS=$(seq -s, 2 42) "$ED" fit "$T/c4" --method type1-exact --lbfgs --iters 30 \
    -o "$T/nan-le3" -q 2>/dev/null
ok test $? -eq 0
# every start fails: A and B double to their caps (7 backtracks from 256),
# the stop reason names the NaN, and the row keeps all its tags
EDBENCH_FAULT_NAN_TRIALS=$(seq -s, 1 9) "$ED" fit "$T/c4" --method type2-inexact --lbfgs --gamma 1 \
    --iters 30 -o "$T/nan-lbc" -q 2>/dev/null
ok test $? -eq 0
ok python3 - "$T" <<'PY'
import csv, json, math, sys
T = sys.argv[1]
s = {d: json.load(open("%s/%s/summary.json" % (T, d))) for d in ("nan-lb", "nan-lbi", "nan-le", "nan-lei", "nan-le2", "nan-le3", "nan-lbc")}
rows = list(csv.DictReader(open(T + "/nan-lbi/iterations.csv")))
bad = []
if s["nan-lbi"]["iterations"] != 30 or "budget" not in s["nan-lbi"]["stop_reason"]:
    bad.append("inexact: %d iterations, %s" % (s["nan-lbi"]["iterations"], s["nan-lbi"]["stop_reason"]))
if s["nan-lbi"]["nan_events"] != 1 or s["nan-lbi"]["watchdog_backtracks"] != 1:
    bad.append("inexact: nan_events %d, backtracks %d" % (s["nan-lbi"]["nan_events"], s["nan-lbi"]["watchdog_backtracks"]))
if "long-range-backtrack(nan)" not in rows[0]["event"] or s["nan-lbi"]["A_final"] != 2 * s["nan-lb"]["A_final"]:
    bad.append("inexact: row 0 event %r, A %d" % (rows[0]["event"], s["nan-lbi"]["A_final"]))
if s["nan-lbi"]["obj_exact_final"] > 1.1 * s["nan-lb"]["obj_exact_final"]:
    bad.append("inexact: %g against %g without the fault" % (s["nan-lbi"]["obj_exact_final"], s["nan-lb"]["obj_exact_final"]))
ex = list(csv.DictReader(open(T + "/nan-lei/iterations.csv")))
if "lbfgs-restart(nan)" not in ex[0]["event"]:
    bad.append("exact: row 0 event %r" % ex[0]["event"])
e, ei = s["nan-le"]["obj_exact_final"], s["nan-lei"]["obj_exact_final"]
if s["nan-lei"]["iterations"] != 30 or abs(ei - e) > 1e-9 * e or s["nan-lei"]["nan_events"] != 1:
    bad.append("exact: %d iterations, %g against %g" % (s["nan-lei"]["iterations"], ei, e))
if s["nan-le2"]["iterations"] != 0 or "not finite, twice" not in s["nan-le2"]["stop_reason"]:
    bad.append("exact, twice: %d iterations, %s" % (s["nan-le2"]["iterations"], s["nan-le2"]["stop_reason"]))
if s["nan-le3"]["iterations"] != 30 or abs(s["nan-le3"]["obj_exact_final"] - e) > 1e-9 * e:
    bad.append("exact, line search then start: %d iterations, %s" % (s["nan-le3"]["iterations"], s["nan-le3"]["stop_reason"]))
c = s["nan-lbc"]
rc = list(csv.DictReader(open(T + "/nan-lbc/iterations.csv")))
ev = rc[0]["event"]
if any(v and k != "event" and not math.isfinite(float(v)) for r in rc for k, v in r.items()):
    bad.append("inexact, every start: a non-finite value in iterations.csv")
if "not finite" not in c["stop_reason"] or c["A_final"] != 16384 or ev.count("long-range-backtrack(nan)") != 7 or not ev.endswith("end"):
    bad.append("inexact, every start: %s, A %d, event %r" % (c["stop_reason"], c["A_final"], ev))
print("NaN at the first L-BFGS evaluation: inexact %.3e (%.3e without), exact %.6e (%.6e), twice: %s"
      % (s["nan-lbi"]["obj_exact_final"], s["nan-lb"]["obj_exact_final"], ei, e, s["nan-le2"]["stop_reason"]))
sys.exit("; ".join(bad) if bad else 0)
PY
# Gradient descent: NaNs in a line search halve its step; the run goes on
EDBENCH_FAULT_NAN_TRIALS=3,4,5 "$ED" fit "$T/c4" --method type2-inexact --gamma 1 --iters 40 \
    -o "$T/nan-gd" -q 2>/dev/null
ok test $? -eq 0
ok check_run "$T/nan-gd" 30
ok python3 -c "
import csv,json,sys
s=json.load(open('$T/nan-gd/summary.json'))
r=list(csv.DictReader(open('$T/nan-gd/iterations.csv')))
sys.exit(0 if s['nan_events']==3 and int(r[3]['backtracks'])>=3 else 1)"

# The redo after a long-range backtrack starts with a forward at the
# checkpoint's k with the doubled A, so that its objective and first
# direction are not those of the checkpoint's unconverged state. From
# A = B = 4 (P = 2) the watchdog grows A a few times and then passes again;
# taken from the saved state, the redo's direction rose the exact objective
# at every check while A doubled to its cap (16384): 6.3x lower after 80
# iterations, 38 backtracks in a row. With the forward: 60x, A = 32.
"$ED" fit "$T/c4" --method type2-inexact --A 4 --B 4 --P 2 --iters 80 -o "$T/redo" -q
ok test $? -eq 0
ok check_run "$T/redo" 30
ok python3 - "$T/redo" <<'PY'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1] + "/iterations.csv")))
checks = [r["event"] for r in rows if "watchdog" in r["event"]]
run = longest = 0
for e in checks:
    run = run + 1 if "backtrack" in e else 0
    longest = max(longest, run)
A = max(int(r["A"]) for r in rows)
if longest > 3 or A > 256:
    sys.exit("redo: %d watchdog backtracks in a row, A up to %d" % (longest, A))
print("redo: at most %d backtracks in a row, A up to %d, %d checks" % (longest, A, len(checks)))
PY

# objective refresh (fit_gd.c): at A = B = 8 some line searches find the
# inexact objective at k itself too low, and take a forward at that same k
# instead. The run stopped at the first refresh ends at the same k as the
# run stopped one row before (k.txt identical, both end rows carrying the
# exact objective there), and its inexact objective is closer to the exact
# one. Off: the same rows up to there, then that line search halves on.
rfit() { "$ED" fit "$T/c4" --method type2-inexact --A 8 --B 8 --threads 1 -q "$@"; }
rfit --iters 40 -o "$T/rf"
ok test $? -eq 0
ok check_run "$T/rf" 20
r=$(python3 -c "
import csv, sys
rows = list(csv.DictReader(open('$T/rf/iterations.csv')))
print(next((int(x['iter']) for x in rows if x['event'] == 'objective-refresh'
            and rows[int(x['iter']) - 1]['event'] in ('', 'watchdog-pass')), 0))")
ok test "$r" -ge 2
rfit --iters $((r - 1)) -o "$T/rf_before"
ok test $? -eq 0
rfit --iters "$r" -o "$T/rf_after"
ok test $? -eq 0
ok cmp -s "$T/rf_before/k.txt" "$T/rf_after/k.txt"
rfit --iters 40 --ls-refresh off -o "$T/rfoff"
ok test $? -eq 0
ok check_run "$T/rfoff" 2
ok python3 - "$T" "$r" <<'PY'
import csv, json, sys
t, r = sys.argv[1], int(sys.argv[2])
rd = lambda d: list(csv.DictReader(open(t + "/" + d + "/iterations.csv")))
full, before, after, off = rd("rf"), rd("rf_before"), rd("rf_after"), rd("rfoff")
b, a = before[-1], after[-1]
eb, ea = float(b["obj_exact"]), float(a["obj_exact"])
ib, ia = float(b["obj_inexact"]), float(a["obj_inexact"])
print("refresh at row %d: exact %.12e / %.12e, inexact error %.2e -> %.2e; off: %s backtracks there"
      % (r, eb, ea, abs(ib - eb) / eb, abs(ia - ea) / ea, off[r]["backtracks"]))
js = lambda d, f: json.load(open(t + "/" + d + "/" + f))
refresh_rows = sum("objective-refresh" in x["event"] for x in full)
same = lambda x, y, n: all(p["obj_inexact"] == q["obj_inexact"] for p, q in zip(x[:n], y[:n]))
ok = (len(before) == r and len(after) == r + 1 and int(a["iter"]) == r
      and same(full, after, r + 1) and same(full, before, r) and same(full, off, r)
      and a["event"] == "objective-refresh;end" and "restored" not in b["event"]
      and abs(ea - eb) <= 1e-9 * eb and abs(ia - ea) < abs(ib - eb)
      and js("rf", "summary.json")["ls_refreshes"] == refresh_rows
      and js("rf", "meta.json")["options"]["ls_refresh"] is True
      and js("rfoff", "meta.json")["options"]["ls_refresh"] is False
      and "refresh" not in "".join(x["event"] for x in off) and int(off[r]["backtracks"]) >= 3)
sys.exit(0 if ok else 1)
PY
# step-cap regrow (fit_gd.c, default on): each long-range backtrack caps
# the step at its redo's step. Off, no later step exceeds the cap of the
# latest backtrack; on, each watchdog pass doubles it, so the runs agree up
# to the first pass after the first backtrack, and j passes after a
# backtrack the step may reach, never pass, its cap times 2^j.
"$ED" fit "$T/c4" --method type2-inexact --A 2 --B 2 --P 4 --iters 48 --threads 1 -q -o "$T/cgon"
ok test $? -eq 0
"$ED" fit "$T/c4" --method type2-inexact --A 2 --B 2 --P 4 --iters 48 --threads 1 -q \
    --cap-regrow off -o "$T/cgoff"
ok test $? -eq 0
ok python3 - "$T" <<'PY'
import csv, json, sys
t = sys.argv[1]
rd = lambda d: list(csv.DictReader(open(t + "/" + d + "/iterations.csv")))
on, off = rd("cgon"), rd("cgoff")
tol = 1 + 1e-5  # steps are written to 7 digits


def capped(rows, regrow):
    """(every step after a backtrack within that backtrack's step times
    2^(passes since) with the regrow, times 1 without; some step above it;
    the passes after backtracks)"""
    cap, passes, within, grew, npass = None, 0, True, False, 0
    for x in rows:
        s = float(x["step"])
        if "backtrack" in x["event"]:
            cap, passes = s, 0
        elif cap is not None:
            within &= s <= cap * (2 ** passes if regrow else 1) * tol
            grew |= s > cap * tol
        if cap is not None and "watchdog-pass" in x["event"]:
            passes += 1
            npass += 1
    return within, grew, npass


first_bt = next(i for i, x in enumerate(off) if "backtrack" in x["event"])
first_pass = next(i for i in range(first_bt, len(off)) if "watchdog-pass" in off[i]["event"])
same = all(p["obj_inexact"] == q["obj_inexact"] for p, q in zip(on[:first_pass + 1], off))
on_within, on_grew, on_passes = capped(on, True)
off_within, off_grew, _ = capped(off, False)
meta = lambda d: json.load(open(t + "/" + d + "/meta.json"))["options"]["cap_regrow"]
print("cap regrow: first backtrack at row %d, runs agree to row %d; on: %d passes after it, "
      "largest step %.4g; off: largest step after it %.4g"
      % (first_bt, first_pass, on_passes, max(float(x["step"]) for x in on[first_bt:]),
         max(float(x["step"]) for x in off[first_bt:])))
sys.exit(0 if same and on_within and on_grew and on_passes >= 2 and off_within
         and not off_grew and meta("cgon") is True and meta("cgoff") is False else 1)
PY
# where it cannot apply (L-BFGS, exact methods), meta.json says it is off
"$ED" fit "$T/c4" --method type2-exact --iters 1 -o "$T/rfx" -q
for r in rfx type2-inexact-lbfgs; do
    ok python3 -c "import json,sys; o=json.load(open('$T/$r/meta.json'))['options']; sys.exit(o['ls_refresh'] is not False or o['cap_regrow'] is not False)"
done

# gradient descent and L-BFGS reach the same k on an exact, regularized problem
"$ED" generate cube --res 3 -o "$T/c3" -q
python3 - "$T/c3/problem.json" <<'PY'
import json, sys
d = json.load(open(sys.argv[1])); d["regularization"]["tau3"] = 1e-2
json.dump(d, open(sys.argv[1], "w"), indent=1)
PY
"$ED" fit "$T/c3" --method type1-exact --iters 3000 -o "$T/c3gd" -q
"$ED" fit "$T/c3" --method type1-exact --lbfgs --iters 300 -o "$T/c3lb" -q
ok python3 -c "
import math,sys
rd=lambda p: [float(l) for l in open(p) if not l.startswith('#')]
a,b=rd('$T/c3gd/k.txt'),rd('$T/c3lb/k.txt')
d=math.sqrt(sum((x-y)**2 for x,y in zip(a,b)))/math.sqrt(sum(y*y for y in b))
print('GD vs L-BFGS k: relative difference %.2e' % d)
sys.exit(0 if d < 1e-4 else 1)"
# compare (the paper's Fig. 4 check): its distance and objective ratio are
# those of the two runs' files; a run with another number of tets is
# refused, with nothing on stdout
"$ED" compare "$T/c3lb" "$T/c3gd" "$T/c3lb" --json >"$T/cmp.json"
ok python3 - "$T" <<'PY'
import json, math, sys
t = sys.argv[1]
rd = lambda p: [float(l) for l in open(p) if not l.startswith('#')]
a, b = rd(t + '/c3gd/k.txt'), rd(t + '/c3lb/k.txt')
d = math.sqrt(sum((x - y) ** 2 for x, y in zip(a, b))) / math.sqrt(sum(y * y for y in b))
c = json.load(open(t + '/cmp.json'))
s = [json.load(open(t + r + '/summary.json')) for r in ('/c3gd', '/c3lb')]
gd, same = c['runs']
ok = (abs(gd['dist'] - d) <= 1e-9 * max(d, 1e-12) and same['dist'] == 0 and same['within_tol']
      and gd['within_tol'] == (d <= 0.1) and gd['method'] == 'type1-exact'
      and same['method'] == 'type1-exact+lbfgs'
      and abs(gd['obj_ratio'] - s[0]['obj_exact_final'] / s[1]['obj_exact_final']) <= 1e-9 * gd['obj_ratio'])
print('compare: dist %.3e (files %.3e), objective ratio %.6f' % (gd['dist'], d, gd['obj_ratio']))
sys.exit(0 if ok else 1)
PY
mkdir "$T/short" && cp "$T/c3gd/summary.json" "$T/short/" && head -n 4 "$T/c3gd/k.txt" >"$T/short/k.txt"
"$ED" compare "$T/c3lb" "$T/short" >"$T/cmp.out" 2>"$T/err"
ok test $? -eq 1
ok test ! -s "$T/cmp.out"
ok test "$(wc -l <"$T/err")" -eq 1
ok grep -q "expected one per tet" "$T/err"

# --target stops at the first watchdog check that meets it, also at the
# check that an inexact L-BFGS run makes after a restart (--A 16 --B 16
# makes it restart on the cube): a run with --target set just above a
# middle check's exact objective ends at the row where the run without it
# first met that value (the iterates before are the same)
target_stop() { # target_stop NAME AT_RESTART(0|1) FIT-ARGS...
    local name=$1 at_restart=$2
    shift 2
    "$ED" fit "$T/c4" "$@" --iters 40 --P 5 --threads 1 -o "$T/$name-a" -q || return 1
    local tgt
    tgt=$(python3 - "$T/$name-a" <<'PY'
import csv, sys
rows = list(csv.DictReader(open(sys.argv[1] + "/iterations.csv")))
ch = [float(r["obj_exact"]) for r in rows[1:-1] if r["obj_exact"]]
print("%.17g" % (ch[len(ch) // 2] * (1 + 1e-9)))
PY
) || return 1
    "$ED" fit "$T/c4" "$@" --iters 40 --P 5 --threads 1 --target "$tgt" -o "$T/$name-b" -q || return 1
    python3 - "$T/$name-a" "$T/$name-b" "$tgt" "$at_restart" <<'PY'
import csv, json, sys
a = list(csv.DictReader(open(sys.argv[1] + "/iterations.csv")))
b = list(csv.DictReader(open(sys.argv[2] + "/iterations.csv")))
t, at_restart = float(sys.argv[3]), sys.argv[4] == "1"
row = next(r for r in a[1:] if r["obj_exact"] and float(r["obj_exact"]) <= t)
first = row["iter"]
stop = json.load(open(sys.argv[2] + "/summary.json"))["stop_reason"]
print("target %.6e: met at iteration %s (%s), the run with --target ended at %s (%s)"
      % (t, first, row["event"], b[-1]["iter"], stop))
# AT_RESTART: the check that meets it is the one after an L-BFGS restart
sys.exit(0 if b[-1]["iter"] == first and stop.startswith("target") and
         (not at_restart or "lbfgs-restart" in row["event"]) else 1)
PY
}
ok target_stop tlb 1 --method type2-inexact --lbfgs --A 16 --B 16
ok target_stop tgd 0 --method type2-inexact

# refusals: one line, status 2
refuse() {
    "$ED" fit "$T/c4" "$@" -o "$T/refused" 2>"$T/err"
    local rc=$?
    [ $rc -eq 2 ] && [ "$(wc -l <"$T/err")" -eq 1 ] && [ ! -e "$T/refused" ]
}
ok refuse --method type9-exact
ok refuse --method type1-exact --iters 0
ok refuse --method type1-exact --frobnicate
ok refuse --method type1-exact --eta 2
ok refuse --method type1-exact --dual-step maybe
ok refuse --method type2-inexact --ls-refresh maybe
ok refuse --method type2-inexact --cap-regrow 2
ok refuse --method type2-inexact --lbfgs --lbfgs-lazy-gradient maybe
ok refuse --method type2-inexact --lbfgs --lbfgs-stale-check 1
ok refuse --method type1-exact --forward magic
ok refuse --method type2-inexact --lbfgs --lbfgs-max-dk -0.1
ok refuse --method type1-exact --time-limit 0
ok refuse --method type1-exact --precond jacobi
ok refuse --method sqp-ipopt --precond gn-diag
ok refuse --method type1-exact --precond-probes 10
ok refuse --method type1-exact --precond gn-diag --precond-probes 0
ok refuse --method type1-exact --precond gn-diag --precond-refresh 5
ok refuse --method type1-exact --lbfgs --precond-refresh 5
ok refuse --method type1-exact --lbfgs --precond gn-diag --precond-refresh -1
ok refuse --method type1-exact --precond gn-diag --precond-refresh-stall 5
ok refuse --method type1-exact --lbfgs --precond-refresh-stall 5
ok refuse --method type1-exact --lbfgs --precond gn-diag --precond-refresh-stall -1
ok refuse --method type1-exact --with-effect mooney=2
ok refuse --method type1-exact --iters 2 -o --iters
ok test ! -e ./--iters
# -o naming a file: refused (status 1), the file kept, the message says why
: >"$T/afile"
"$ED" fit "$T/c4" --method type1-exact --iters 2 -o "$T/afile" 2>"$T/err"
ok test $? -eq 1
ok grep -q "is not a folder" "$T/err"
ok test -f "$T/afile"
# --force over a finished run whose replacement fails before its first
# row (a huge force: x(0) fails) keeps the old run, file for file
python3 "$(dirname "$0")/huge_force_copy.py" "$T/c4" "$T/c4huge"
"$ED" fit "$T/c4" --method type1-exact --iters 2 -o "$T/keep" -q
before=$(cd "$T/keep" && md5sum ./*)
"$ED" fit "$T/c4huge" --method type1-exact --iters 2 -o "$T/keep" --force -q 2>"$T/err"
ok test $? -eq 1
ok test "$(cd "$T/keep" && md5sum ./*)" = "$before"
ok test -z "$(ls -d "$T"/keep.old.* 2>/dev/null)"
# a replacement that writes rows does replace it
"$ED" fit "$T/c4" --method type1-exact --iters 1 -o "$T/keep" --force -q
ok test "$(awk 'END { print NR }' "$T/keep/iterations.csv")" -eq 3
ok test -z "$(ls -d "$T"/keep.old.* 2>/dev/null)"
# "keep/" names the same folder (the old run is not moved inside itself)
"$ED" fit "$T/c4" --method type1-exact --iters 1 -o "$T/keep/" --force -q
ok test $? -eq 0
ok test -z "$(ls -d "$T"/keep.old.* "$T"/keep/.old.* 2>/dev/null)"
# the thread count changes no number of a fit: every non-timing column of
# iterations.csv is the same at 1 and 2 threads (sums over tets are added
# per vertex in tet order), for L-BFGS (which would amplify a last-bit
# difference) and for an exact Chebyshev method
for spec in "type2-inexact --lbfgs" "type2-exact"; do
    read -r -a a <<<"$spec"
    for th in 1 2; do
        "$ED" fit "$T/c4" --method "${a[@]}" --iters 12 --P 4 --threads $th -o "$T/th$th" --force -q
    done
    ok python3 - "$T/th1" "$T/th2" <<'PY'
import csv, sys
a, b = (list(csv.DictReader(open(d + "/iterations.csv"))) for d in sys.argv[1:3])
skip = {"time_s", "forward_s", "adjoint_s"}
bad = [(r["iter"], c) for r, q in zip(a, b) for c in r if c not in skip and r[c] != q[c]]
print("threads 1 vs 2: %d rows, %d differing values %s" % (len(a), len(bad), bad[:3]))
sys.exit(0 if len(a) == len(b) == 13 and not bad else 1)
PY
done
# --exact-solver chebyshev: the exact evaluations by Chebyshev to --cheb-tol
# agree with Newton's (row 0, the same k0; and the final row) to the
# tolerance's accuracy; a fit without a Chebyshev forward refuses it
"$ED" fit "$T/c4" --method type2-inexact --iters 10 --P 5 -o "$T/xn" --force -q
"$ED" fit "$T/c4" --method type2-inexact --iters 10 --P 5 --exact-solver chebyshev -o "$T/xc" --force -q
ok test $? -eq 0
ok python3 - "$T/xn" "$T/xc" <<'PY'
import csv, json, sys
a, b = (list(csv.DictReader(open(d + "/iterations.csv"))) for d in sys.argv[1:3])
r0 = abs(float(a[0]["obj_exact"]) - float(b[0]["obj_exact"])) / float(a[0]["obj_exact"])
m = json.load(open(sys.argv[2] + "/meta.json"))
print("exact objective at k0, Chebyshev against Newton: %.2e" % r0)
sys.exit(0 if r0 <= 1e-4 and m["options"]["exact_solver"] == "chebyshev" else 1)
PY
"$ED" fit "$T/c4" --method type1-exact --exact-solver chebyshev -o "$T/xno" 2>"$T/err"
ok test $? -ne 0
ok grep -q "needs a Chebyshev forward" "$T/err"
ok test ! -e "$T/xno"
"$ED" fit "$T/c4" --method type2-inexact --exact-solver lu -o "$T/xno" 2>"$T/err"
ok test $? -ne 0
ok grep -q "newton or chebyshev" "$T/err"
echo "$pass passed, $fail failed"
[ $fail -eq 0 ]
