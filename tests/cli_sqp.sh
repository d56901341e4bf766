#!/usr/bin/env bash
# CLI test of the SQP method (Ipopt on the full-space problem): on a res-3
# cube, `edbench fit --method sqp-ipopt` with the exact Hessian and with
# --ipopt-hessian limited-memory; summary.json's stop_reason, the standard
# iterations.csv columns, Ipopt's record in meta.json, --ipopt-opt passed
# through, and one-line errors for a bad --ipopt-opt / --ipopt-hessian.
#
#   bash tests/cli_sqp.sh /path/to/edbench /path/to/build/testdata
#
# Prints "N passed, M failed"; exit 0 only if all pass, 77 (skip) if this
# edbench has no sqp-ipopt method.
set -u

EDBENCH=${1:?usage: cli_sqp.sh EDBENCH TESTDATA}
TESTDATA=${2:?usage: cli_sqp.sh EDBENCH TESTDATA}
if ! "$EDBENCH" fit --help 2>/dev/null | grep -q "sqp-ipopt"; then
    echo "skip: this edbench has no sqp-ipopt method (see 'edbench fit --help')"
    exit 77
fi
W=$TESTDATA/cli_sqp
rm -rf "$W"
mkdir -p "$W" || {
    echo "cannot create $W"
    echo "0 passed, 1 failed"
    exit 1
}

pass=0
fail=0
ok() {
    pass=$((pass + 1))
    echo "ok - $1"
}
bad() {
    fail=$((fail + 1))
    echo "FAIL - $1"
}
check() { # check DESCRIPTION COMMAND...
    local d=$1
    shift
    if "$@"; then ok "$d"; else bad "$d"; fi
}
finish() {
    echo "$pass passed, $fail failed"
    [ "$fail" -eq 0 ]
    exit $?
}
# summary.json / meta.json fields through python3's json (always there with
# the build); prints the value or nothing
jget() { # jget FILE KEY.PATH
    python3 -c '
import json, sys
v = json.load(open(sys.argv[1]))
for k in sys.argv[2].split("."):
    v = v[k] if isinstance(v, dict) and k in v else None
print("" if v is None else v)' "$1" "$2" 2>/dev/null
}
header_ok() { # the standard columns, in order
    [ "$(head -n 1 "$1")" = "iter,time_s,obj_inexact,obj_exact,grad_norm,step,step_up,A,B,eta,backtracks,k_rel_err,forward_s,adjoint_s,event,tau3,grad_err" ]
}
rows_ok() { # every row has 17 fields and iter counts 0, 1, 2, ...
    awk -F, 'NR > 1 { if (NF != 17 || $1 != NR - 2) bad = 1; n++ } END { exit (bad || n < 2) }' "$1"
}
last_exact() { # the last row has obj_exact and "end" in its event
    tail -n 1 "$1" | awk -F, '{ exit !($4 != "" && $15 ~ /end/) }'
}
one_line_error() { # one-line message, nonzero status
    local log=$1
    [ "$(wc -l <"$log" | tr -d ' ')" -le 2 ] && grep -q "$2" "$log"
}

if ! "$EDBENCH" generate cube --res 3 -o "$W/cube" >"$W/generate.log" 2>&1; then
    bad "generate cube --res 3"
    tail -n 5 "$W/generate.log"
    finish
fi
ok "generate cube --res 3"

# ---- exact Hessian -----------------------------------------------------------
R=$W/exact
if "$EDBENCH" fit "$W/cube" --method sqp-ipopt --iters 200 --P 5 -o "$R" >"$W/exact.log" 2>&1; then
    ok "fit --method sqp-ipopt"
    check "exact: stop_reason Solve_Succeeded" [ "$(jget "$R/summary.json" stop_reason)" = "Solve_Succeeded" ]
    check "exact: iterations.csv standard header" header_ok "$R/iterations.csv"
    check "exact: one row per Ipopt iteration, 17 fields" rows_ok "$R/iterations.csv"
    check "exact: last row has the exact objective" last_exact "$R/iterations.csv"
    check "exact: rows carry Ipopt's constraint violation" grep -q "inf_pr=" "$R/iterations.csv"
    c0=$(jget "$R/summary.json" obj_exact_initial)
    c1=$(jget "$R/summary.json" obj_exact_final)
    check "exact: objective decreased ($c0 -> $c1)" python3 -c "import sys; sys.exit(not (float('$c1') < float('$c0')))"
    check "exact: meta.json composition update=sqp" [ "$(jget "$R/meta.json" composition.update)" = "sqp" ]
    check "exact: meta.json records the Ipopt version" [ -n "$(jget "$R/meta.json" extra.ipopt.version)" ]
    check "exact: meta.json records hessian_approximation=exact" [ "$(jget "$R/meta.json" extra.ipopt.settings.hessian_approximation)" = "exact" ]
    check "exact: meta.json records edbench's mu_init" [ "$(jget "$R/meta.json" extra.ipopt.settings.mu_init)" = "1e-09" ]
    check "exact: the log prints the memory estimate" grep -q "estimated memory .* GiB" "$W/exact.log"
    check "exact: the log prints the peak memory" grep -q "peak memory of the process .* GiB" "$W/exact.log"
    check "exact: k.txt and k.vtk" [ -s "$R/k.txt" ] && [ -s "$R/k.vtk" ]
else
    bad "fit --method sqp-ipopt"
    tail -n 5 "$W/exact.log"
fi

# ---- limited-memory Hessian --------------------------------------------------
R=$W/lm
if "$EDBENCH" fit "$W/cube" --method sqp-ipopt --ipopt-hessian limited-memory --iters 40 -o "$R" >"$W/lm.log" 2>&1; then
    ok "fit --method sqp-ipopt --ipopt-hessian limited-memory"
    sr=$(jget "$R/summary.json" stop_reason)
    case "$sr" in
    Solve_Succeeded | Solved_To_Acceptable_Level | Maximum_Iterations_Exceeded) ok "limited-memory: stop_reason $sr" ;;
    *) bad "limited-memory: stop_reason '$sr'" ;;
    esac
    check "limited-memory: iterations.csv standard header" header_ok "$R/iterations.csv"
    check "limited-memory: rows well formed" rows_ok "$R/iterations.csv"
    check "limited-memory: meta.json hessian_approximation" [ "$(jget "$R/meta.json" extra.ipopt.settings.hessian_approximation)" = "limited-memory" ]
else
    bad "fit --method sqp-ipopt --ipopt-hessian limited-memory"
    tail -n 5 "$W/lm.log"
fi

# ---- --ipopt-opt -------------------------------------------------------------
R=$W/opt
if "$EDBENCH" fit "$W/cube" --method sqp-ipopt --iters 3 --ipopt-opt mu_strategy=adaptive --ipopt-opt max_iter=2 -o "$R" >"$W/opt.log" 2>&1; then
    ok "--ipopt-opt mu_strategy=adaptive --ipopt-opt max_iter=2"
    check "--ipopt-opt max_iter=2 overrides the budget: Maximum_Iterations_Exceeded" [ "$(jget "$R/summary.json" stop_reason)" = "Maximum_Iterations_Exceeded" ]
    check "--ipopt-opt: 2 iterations" [ "$(jget "$R/summary.json" iterations)" = "2" ]
    check "--ipopt-opt recorded in meta.json" grep -q "mu_strategy=adaptive" "$R/meta.json"
else
    bad "--ipopt-opt mu_strategy=adaptive"
    tail -n 5 "$W/opt.log"
fi

# ---- errors --------------------------------------------------------------------
# refused while the options are read: status 2, one line on stderr with
# Ipopt's reason, nothing on stdout, no run folder
ipopt_refused() { # ipopt_refused OPT REGEX
    "$EDBENCH" fit "$W/cube" --method sqp-ipopt --iters 3 --ipopt-opt "$1" -o "$W/e1" >"$W/e1.out" 2>"$W/e1.err"
    local rc=$?
    [ $rc -eq 2 ] && [ "$(wc -l <"$W/e1.err")" -eq 1 ] && grep -Eq -- "$2" "$W/e1.err" &&
        [ ! -s "$W/e1.out" ] && [ ! -e "$W/e1" ]
}
check "unknown Ipopt option refused with its name" ipopt_refused no_such_option=1 "no_such_option.*not a valid option"
check "bad Ipopt string value refused" ipopt_refused mu_strategy=bogus '"bogus" is not a valid setting'
check "out-of-range Ipopt number refused" ipopt_refused tol=-1 '"-1" is not a valid setting for Option: tol'
if "$EDBENCH" fit "$W/cube" --method sqp-ipopt --ipopt-opt tol -o "$W/e2" >"$W/e2.log" 2>&1; then
    bad "--ipopt-opt without '=' refused"
else
    check "--ipopt-opt without '=' refused in one line" one_line_error "$W/e2.log" "NAME=VALUE"
fi
if "$EDBENCH" fit "$W/cube" --method sqp-ipopt --ipopt-hessian bfgs -o "$W/e3" >"$W/e3.log" 2>&1; then
    bad "--ipopt-hessian bfgs refused"
else
    check "--ipopt-hessian bfgs refused in one line" one_line_error "$W/e3.log" "limited-memory"
fi
if "$EDBENCH" fit "$W/cube" --method type1-exact --ipopt-hessian exact -o "$W/e4" >"$W/e4.log" 2>&1; then
    bad "--ipopt-hessian with a non-SQP method refused"
else
    check "--ipopt-hessian with a non-SQP method refused in one line" one_line_error "$W/e4.log" "sqp"
fi

finish
