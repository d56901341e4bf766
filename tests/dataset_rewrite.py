#!/usr/bin/env python3
"""Writes a copy of an edbench dataset that is the same problem in other
coordinates or another vertex numbering (for the tests):
    dataset_rewrite.py SRC DST move D       every position moved by D along
                                            each axis (mesh, spring anchors,
                                            markers; forces are unchanged)
    dataset_rewrite.py SRC DST relabel SEED vertices numbered at random
                                            (mesh, tets, forces, springs,
                                            markers follow)"""
import os
import random
import shutil
import sys

src, dst, mode, arg = sys.argv[1], sys.argv[2], sys.argv[3], sys.argv[4]
if mode not in ("move", "relabel"):
    sys.exit("dataset_rewrite.py: unknown mode '%s' (move or relabel)" % mode)
shutil.copytree(src, dst)


def write(path, lines):
    open(path, "w").write("\n".join(lines) + "\n")


def data(f):
    return bool(f) and not f[0].startswith("#")


nodes = open(os.path.join(src, "mesh.node")).read().splitlines()
nv = int(nodes[0].split()[0])
if mode == "move":
    d = float(arg)

    def vertex(v):
        return v

    def position(f):  # fields 1-3 of a node, spring or marker line
        return f[:1] + ["%.17g" % (float(c) + d) for c in f[1:4]] + f[4:]

    write(os.path.join(dst, "mesh.node"),
          [nodes[0]] + [" ".join(position(ln.split())) if data(ln.split()) else ln
                        for ln in nodes[1:]])
else:
    perm = list(range(1, nv + 1))
    random.Random(int(arg)).shuffle(perm)
    new = {old: perm[old - 1] for old in range(1, nv + 1)}

    def vertex(v):
        return str(new[int(v)])

    def position(f):
        return f

    rows = sorted((new[int(f[0])], f[1:]) for f in (ln.split() for ln in nodes[1:1 + nv]))
    write(os.path.join(dst, "mesh.node"), [nodes[0]] + [" ".join([str(i)] + r) for i, r in rows])
    ele = open(os.path.join(src, "mesh.ele")).read().splitlines()
    write(os.path.join(dst, "mesh.ele"),
          [ele[0]] + [" ".join([f[0]] + [vertex(v) for v in f[1:5]] + f[5:]) if f else ln
                      for ln, f in ((ln, ln.split()) for ln in ele[1:])])
for name in os.listdir(os.path.join(src, "samples")):
    section, out = None, []
    for ln in open(os.path.join(src, "samples", name)).read().splitlines():
        f = ln.split()
        if f and f[0] in ("forces", "springs", "markers"):
            section = f[0]
        elif data(f):
            f = [vertex(f[0])] + f[1:]
            if section in ("springs", "markers"):
                f = position(f)  # vertex, anchor / marker position[, stiffness]
            ln = " ".join(f)
        out.append(ln)
    write(os.path.join(dst, "samples", name), out)
