#!/usr/bin/env python3
"""Prints the EDBENCH_GPU_* environment of the fastest layout (least outer_s)
of one precision in an `edbench bench-gpu` CSV; nothing if the file or the
precision is missing.
    python3 scripts/gpu_fastest_layout.py FILE.csv double|float"""
import csv
import os
import sys

path, prec = sys.argv[1], sys.argv[2]
if os.path.exists(path):
    rows = [r for r in csv.DictReader(open(path)) if r["precision"] == prec]
    if rows:
        print(min(rows, key=lambda r: float(r["outer_s"]))["environment"])
