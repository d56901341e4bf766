#!/usr/bin/env bash
# CLI test of `edbench plot`: two short fits on a tiny cube, plotted to PNG
# and SVG (and PDF where gnuplot has pdfcairo); the script and data files
# beside the figure; one-line errors for a malformed iterations.csv, an
# unknown extension and an unknown option.
#
#   bash tests/cli_plot.sh /path/to/edbench /path/to/build/testdata
#
# Prints "N passed, M failed"; exit 0 only if all pass, 77 (skip) if gnuplot
# is not installed.
set -u

EDBENCH=${1:?usage: cli_plot.sh EDBENCH TESTDATA}
TESTDATA=${2:?usage: cli_plot.sh EDBENCH TESTDATA}
if ! command -v gnuplot >/dev/null 2>&1; then
    echo "skip: gnuplot is not installed (edbench plot needs it; apt-get install gnuplot-nox)"
    exit 77
fi
W=$TESTDATA/cli_plot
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
# shellcheck disable=SC2317
nonempty() { [ -s "$1" ]; }
lines() { wc -l <"$1" | tr -d ' '; }

# ---- runs ------------------------------------------------------------------
if ! "$EDBENCH" generate cube --res 3 -o "$W/cube" >"$W/generate.log" 2>&1; then
    bad "generate cube --res 3"
    tail -n 5 "$W/generate.log"
    finish
fi
ok "generate cube --res 3"
if "$EDBENCH" fit "$W/cube" --method type1-exact --iters 5 -o "$W/r1" >"$W/r1.log" 2>&1 &&
    "$EDBENCH" fit "$W/cube" --method type2-inexact --iters 10 --P 4 -o "$W/r2" >"$W/r2.log" 2>&1; then
    ok "two short fits"
else
    bad "two short fits"
    tail -n 5 "$W/r1.log" "$W/r2.log"
    finish
fi

# ---- PNG -------------------------------------------------------------------
mkdir -p "$W/out"
"$EDBENCH" plot "$W/r1" "$W/r2" -o "$W/out/conv.png" --title "cli test" >"$W/png.log" 2>&1
rc=$?
check "plot to png exits 0" [ $rc -eq 0 ]
[ $rc -eq 0 ] || cat "$W/png.log"
check "png exists and is non-empty" nonempty "$W/out/conv.png"
magic=$(head -c 8 "$W/out/conv.png" 2>/dev/null | od -An -tx1 | tr -d ' \n')
check "png has the PNG signature" [ "$magic" = "89504e470d0a1a0a" ]
check "gnuplot script conv.gp written" nonempty "$W/out/conv.gp"
check "data folder conv.data written" [ -d "$W/out/conv.data" ]
check "script names the data" grep -q "conv.data/" "$W/out/conv.gp"
check "no temporary files left" [ -z "$(find "$W/out" -name '*.tmp.*' -print -quit)" ]

# every CSV row is a data row, for each run
for pair in "r1:type1-exact" "r2:type2-inexact"; do
    run=${pair%%:*}
    label=${pair#*:}
    dat=$W/out/conv.data/$label.dat
    if [ -s "$dat" ]; then
        ncsv=$(($(grep -cv '^[[:space:]]*$' "$W/$run/iterations.csv") - 1))
        ndat=$(grep -v '^#' "$dat" | grep -cv '^[[:space:]]*$')
        check "$label.dat has one row per CSV row ($ndat vs $ncsv)" [ "$ndat" -eq "$ncsv" -a "$ncsv" -gt 0 ]
        ncol=$(grep -v '^#' "$dat" | awk 'NF != 7 { bad = 1 } END { print bad ? "bad" : "ok" }')
        check "$label.dat: 7 whitespace-separated columns on every row" [ "$ncol" = ok ]
    else
        bad "data file $label.dat exists"
    fi
done
# shellcheck disable=SC2016
check "the inexact run's data mark only rows with an exact objective" \
    awk '!/^#/ && $6 == 1 && $5 == "NaN" { exit 1 }' "$W/out/conv.data/type2-inexact.dat"

# ---- SVG (and PDF) -----------------------------------------------------------
"$EDBENCH" plot "$W/r1" "$W/r2" -o "$W/out/conv.svg" --x iter --log off >"$W/svg.log" 2>&1
rc=$?
check "plot to svg exits 0" [ $rc -eq 0 ]
[ $rc -eq 0 ] || cat "$W/svg.log"
check "svg exists and is non-empty" nonempty "$W/out/conv.svg"
check "svg contains <svg" grep -q "<svg" "$W/out/conv.svg"
if gnuplot -e "set terminal" 2>&1 | grep -qw pdfcairo; then
    "$EDBENCH" plot "$W/r1" "$W/r2" -o "$W/out/conv.pdf" >"$W/pdf.log" 2>&1
    check "plot to pdf exits 0" [ $? -eq 0 ]
    check "pdf starts with %PDF" [ "$(head -c 4 "$W/out/conv.pdf" 2>/dev/null)" = "%PDF" ]
fi

# ---- errors: one line each ---------------------------------------------------
cp -r "$W/r2" "$W/broken"
# line 4 of the CSV: the third data row gets a non-number
awk -F, 'NR == 4 { $3 = "oops" } { print }' OFS=, "$W/r2/iterations.csv" >"$W/broken/iterations.csv"
"$EDBENCH" plot "$W/broken" -o "$W/out/broken.png" >"$W/broken.out" 2>"$W/broken.err"
rc=$?
check "malformed iterations.csv: exit 1 (got $rc)" [ $rc -eq 1 ]
check "malformed iterations.csv: one line of error" [ "$(lines "$W/broken.err")" -eq 1 ]
check "malformed iterations.csv: names the file and line" grep -q "broken/iterations.csv:4:" "$W/broken.err"
check "malformed iterations.csv: no figure" [ ! -e "$W/out/broken.png" ]
cat "$W/broken.err"

printf 'iter,time_s,obj_inexact\n0,0.1,1.0\n1,0.2\n' >"$W/broken/iterations.csv"
"$EDBENCH" plot "$W/broken" -o "$W/out/broken.png" >/dev/null 2>"$W/broken2.err"
rc=$?
check "short row: exit 1 (got $rc)" [ $rc -eq 1 ]
check "short row: one line naming line 3" \
    [ "$(lines "$W/broken2.err")" -eq 1 -a -n "$(grep 'iterations.csv:3:' "$W/broken2.err")" ]
cat "$W/broken2.err"

"$EDBENCH" plot "$W/r1" -o "$W/out/conv.jpg" >/dev/null 2>"$W/ext.err"
rc=$?
check "unknown extension: exit 2 or 1 (got $rc)" [ $rc -eq 2 -o $rc -eq 1 ]
check "unknown extension: one line" [ "$(lines "$W/ext.err")" -eq 1 ]
cat "$W/ext.err"

"$EDBENCH" plot "$W/r1" -o "$W/out/conv.png" --no-such-option >/dev/null 2>"$W/opt.err"
rc=$?
check "unknown option: exit 2 or 1 (got $rc)" [ $rc -eq 2 -o $rc -eq 1 ]
check "unknown option: one line" [ "$(lines "$W/opt.err")" -eq 1 ]
cat "$W/opt.err"

# gnuplot missing: exit 1, one line, but the script and data are left
EDBENCH_GNUPLOT='' "$EDBENCH" plot "$W/r1" -o "$W/out/nognuplot.png" >/dev/null 2>"$W/nogp.err"
rc=$?
check "no gnuplot: exit 1, one line" [ $rc -eq 1 -a "$(lines "$W/nogp.err")" -eq 1 ]
check "no gnuplot: script and data still written" \
    [ -s "$W/out/nognuplot.gp" -a -s "$W/out/nognuplot.data/type1-exact.dat" ]

finish
