#!/usr/bin/env python3
"""Scores a discrepancy loop against the effect injected into its dataset.

    effects_score.py LOOP_DIR DATASET_DIR [--md]

Checks the issue's acceptance: the loop names the injected effect first,
the held-out RMS after the refit is at most 1.5x the noise, and the
estimated theta is within 20% of the injected one (relative norm; the
frame's rotation and shift apart). Prints one line (or a Markdown table
row with --md) and exits 1 when a criterion fails.
"""
import json
import math
import sys


def rel(est, true):
    den = math.sqrt(sum(b * b for b in true))
    return math.sqrt(sum((a - b) ** 2 for a, b in zip(est, true))) / den if den > 0 else float("inf")


def main():
    loop, data = sys.argv[1], sys.argv[2]
    md = "--md" in sys.argv
    L = json.load(open(loop + "/loop.json"))
    fx = json.load(open(data + "/truth/generator.json"))["effects"]
    name = fx[0]["name"] if fx else None
    true = fx[0]["theta"] if fx else []
    stages, noise = L["stages"], L["noise"]
    first = L["chosen"][0] if L["chosen"] else None
    est = None
    after = stages[-1]
    for s in stages:
        if s["effect"] == name:
            est, after = s["theta"], s
    if name == "frame" and est:
        err = max(rel(est[:3], true[:3]), rel(est[3:], true[3:]))
    else:
        err = rel(est, true) if est else float("inf")
    before = stages[0]
    ok_name = first == name
    ok_rms = after["rms_heldout"] <= 1.5 * noise
    ok_theta = err <= 0.2
    fmt = lambda v: "%.4g" % v
    if md:
        print("| %s | %s | %s | %s | %s | %s | %.3f | %s | %s | %s |" % (
            name, ", ".join(L["chosen"]) or "none", fmt(before["rms_heldout"] / noise),
            fmt(after["rms_heldout"] / noise), "[" + ", ".join(fmt(v) for v in est) + "]" if est else "-",
            "[" + ", ".join(fmt(v) for v in true) + "]", err, "yes" if ok_name else "NO",
            "yes" if ok_rms else "NO", "yes" if ok_theta else "NO"))
    else:
        print("%s: chosen %s; held-out RMS %.3g -> %.3g x noise; theta error %.3f; %s" % (
            name, L["chosen"], before["rms_heldout"] / noise, after["rms_heldout"] / noise, err,
            "ok" if ok_name and ok_rms and ok_theta else "FAILED"))
    sys.exit(0 if ok_name and ok_rms and ok_theta else 1)


main()
