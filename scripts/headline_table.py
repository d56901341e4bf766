#!/usr/bin/env python3
"""The headline table of scripts/device_headline.sh: for each run folder of
OUTDIR, iterations, median seconds per iteration, final exact objective and
the time to reach a common target (default: the worst final exact objective
of the teddy runs, so that every run reaches it; or --target C).

    python3 scripts/headline_table.py OUTDIR [--target C]
"""
import csv
import json
import os
import sys

RUNS = ["gpu-double", "gpu-float", "cpu-type1-exact-lbfgs", "cpu-type2-inexact"]


def load(run):
    rows = list(csv.DictReader(open(os.path.join(run, "iterations.csv"))))
    summ = json.load(open(os.path.join(run, "summary.json")))
    meta = json.load(open(os.path.join(run, "meta.json")))
    return rows, summ, meta


def first_time(rows, target):
    for r in rows:
        if r["obj_exact"] and float(r["obj_exact"]) <= target * (1 + 1e-9):
            return float(r["time_s"]), int(r["iter"])
    return None, None


def main():
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    out = sys.argv[1]
    target = None
    if "--target" in sys.argv:
        target = float(sys.argv[sys.argv.index("--target") + 1])
    runs = {n: load(os.path.join(out, n)) for n in RUNS if os.path.exists(os.path.join(out, n, "summary.json"))}
    if not runs:
        sys.exit("headline_table: no finished runs under %s" % out)
    if target is None:
        target = max(s["obj_exact_final"] for _, s, _ in runs.values())
    print("Target exact objective: %.6e; time to target = first time_s with obj_exact <= target." % target)
    print()
    print("| run | fit arguments | iterations | s/iter (median) | final exact objective | time to target (s) | iterations to target |")
    print("|---|---|---:|---:|---:|---:|---:|")
    for n, (rows, summ, meta) in runs.items():
        dt = sorted(float(b["time_s"]) - float(a["time_s"]) for a, b in zip(rows[1:], rows[2:]))
        med = dt[len(dt) // 2] if dt else float("nan")
        t, it = first_time(rows, target)
        cmd, args = meta["command"][3:], []
        skip = False
        for a in cmd:  # the options, without the output folder and housekeeping
            if skip or a in ("--force", "-q"):
                skip = False
                continue
            if a == "-o":
                skip = True
                continue
            args.append(a)
        args = " ".join(args)
        print("| %s | `%s` | %d | %.4f | %.6e | %s | %s |" % (
            n, args, summ["iterations"], med, summ["obj_exact_final"],
            "%.1f" % t if t is not None else "not reached", it if it is not None else "-"))


if __name__ == "__main__":
    main()
