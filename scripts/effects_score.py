#!/usr/bin/env python3
"""Scores a discrepancy loop against the effects injected into its dataset.

    effects_score.py LOOP_DIR DATASET_DIR [--md]

The issue's acceptance, read from DATASET_DIR/truth/generator.json:
- library effects injected: the loop names them (one effect: it is the
  first one chosen; several: each is among the chosen), the held-out RMS of
  the final stage is at most 1.5x the noise, and each estimated theta (the
  final model's, LOOP_DIR/stageN/model.json) is within 20% of the injected
  one (relative norm; the frame's rotation and shift apart);
- an effect outside the library only (layers): the loop adds nothing and
  the diagnosis of the declared model is "structured residual not
  explained by any candidate";
- nothing injected: the loop adds nothing.
Prints one line (or a Markdown table row with --md) and exits 1 when a
criterion fails.
"""
import json
import math
import os
import sys

UNEXPLAINED = "structured residual not explained by any candidate"


def rel(est, true):
    den = math.sqrt(sum(b * b for b in true))
    return math.sqrt(sum((a - b) ** 2 for a, b in zip(est, true))) / den if den > 0 else float("inf")


def theta_err(name, est, true):
    if est is None:
        return float("inf")
    if name == "frame":
        return max(rel(est[:3], true[:3]), rel(est[3:], true[3:]))
    return rel(est, true)


def fmt_vec(v):
    return "[" + ", ".join("%.4g" % x for x in v) + "]"


def main():
    loop, data = sys.argv[1], sys.argv[2]
    md = "--md" in sys.argv
    L = json.load(open(os.path.join(loop, "loop.json")))
    gen = json.load(open(os.path.join(data, "truth", "generator.json")))
    injected = gen["effects"]
    outside = [e["name"] for e in gen.get("outside_effects", [])]
    stages, noise, chosen = L["stages"], L["noise"], L["chosen"]
    final = json.load(open(os.path.join(loop, "stage%d" % (len(stages) - 1), "model.json")))
    fitted = {e["name"]: e["theta"] for e in final["effects"]}
    before, after = stages[0], stages[-1]
    names = [e["name"] for e in injected]
    label = " + ".join(names + [n + " (outside the library)" for n in outside]) or "none (clean)"
    checks = []
    errs = []
    if names:
        if len(names) == 1:
            checks.append(("named", bool(chosen) and chosen[0] == names[0]))
        else:
            checks.append(("named", all(n in chosen for n in names)))
        checks.append(("RMS <= 1.5 noise", after["rms_heldout"] <= 1.5 * noise))
        for e in injected:
            errs.append(theta_err(e["name"], fitted.get(e["name"]), e["theta"]))
        checks.append(("theta within 20%", all(x <= 0.2 for x in errs)))
    elif outside:
        checks.append(("nothing claimed", not chosen))
        checks.append(("reported unexplained", before["decision"].startswith(UNEXPLAINED)))
    else:
        checks.append(("nothing claimed", not chosen))
    ok = all(c[1] for c in checks)
    est = "; ".join("%s %s" % (n, fmt_vec(fitted[n])) for n in fitted) or "-"
    true = "; ".join("%s %s" % (e["name"], fmt_vec(e["theta"])) for e in injected) or "-"
    err = ", ".join("%.3f" % x for x in errs) or "-"
    verdict = ", ".join("%s %s" % (c[0], "yes" if c[1] else "NO") for c in checks)
    if md:
        print("| %s | %s | %s | %.4g | %.4g | %s | %s | %s | %s |" % (
            label, ", ".join(chosen) or "none", before["decision"], before["rms_heldout"] / noise,
            after["rms_heldout"] / noise, est, true, err, verdict))
    else:
        print("%s: chosen %s; stage-0 diagnosis: %s; held-out RMS %.3g -> %.3g x noise; "
              "theta error %s; %s" % (label, chosen or "none", before["decision"],
                                      before["rms_heldout"] / noise, after["rms_heldout"] / noise,
                                      err, "ok" if ok else "FAILED (" + verdict + ")"))
    sys.exit(0 if ok else 1)


main()
