#!/usr/bin/env python3
"""Sizes of one fluid frame in each VTU encoding (`output.format` = ascii, binary, appended;
`output.precision` = double, single) on the cylinder-shedding mesh (4 090 quad9 cells) and
on Beltrami's box at 8 cells per edge (hexahedra, tetrahedra), one step each, against the
text form; each frame read back by VTK's own reader (the one ParaView uses:
`pip install vtk`, given by --vtk-python) when it is there, its arrays and coordinates
compared with the text frame's.

    .venv/bin/python runs/studies/vtu_sizes.py [--out runs/results/vtu-sizes] [--vtk-python PY]
"""
import argparse
import json
import os
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from added_mass import ROOT, BIN  # noqa: E402

FLUID = os.path.join(BIN, "fluid")
CASES = [
    ("cylinder shedding, 4 090 quad9", "cylinder-shedding-2d.toml", []),
    ("Beltrami, 8^3 hexahedra", "beltrami.toml", ["fluid.mesh.cells=8"]),
    ("Beltrami, 8^3 x 6 tetrahedra", "beltrami.toml", ["fluid.mesh.cells=8", 'fluid.mesh.shape="tet"']),
]
ENCODINGS = [("ascii", "double"), ("binary", "double"), ("binary", "single"),
             ("appended", "double"), ("appended", "single")]

VTK_CHECK = r'''
import sys, json, vtk, numpy as np
from vtk.util.numpy_support import vtk_to_numpy
def read(p):
    r = vtk.vtkXMLUnstructuredGridReader(); r.SetFileName(p); r.Update()
    g = r.GetOutput()
    data = lambda d: {d.GetArrayName(i): vtk_to_numpy(d.GetArray(i)).astype(float) for i in range(d.GetNumberOfArrays())}
    return g.GetNumberOfPoints(), g.GetNumberOfCells(), vtk_to_numpy(g.GetPoints().GetData()).astype(float), data(g.GetPointData()), data(g.GetCellData())
ref = read(sys.argv[1])
out = []
for p in sys.argv[2:]:
    n, c, pts, pd, cd = read(p)
    assert (n, c) == ref[:2], (p, n, c)
    pairs = [(v, ref[3][k]) for k, v in pd.items()] + [(v, ref[4][k]) for k, v in cd.items()] + [(pts, ref[2])]
    out.append(max(np.abs(a - b).max() / (np.abs(b).max() or 1.0) for a, b in pairs))
print(json.dumps(out))
'''


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=os.path.join(ROOT, "runs", "results", "vtu-sizes"))
    ap.add_argument("--vtk-python", help="a Python with the vtk package (pip install vtk)")
    a = ap.parse_args()
    work = tempfile.mkdtemp(prefix="vtu-sizes-")
    os.makedirs(a.out, exist_ok=True)
    rows = []
    for label, scene, sets in CASES:
        files = []
        for fmt, precision in ENCODINGS:
            out = os.path.join(work, f"{len(rows)}-{fmt}-{precision}")
            args = [FLUID, "run", os.path.join(ROOT, "runs", scene), "--out", out,
                    "--set", "scene.steps=1", "--set", "scene.t_end=0.001",
                    "--set", f'fluid.output.format="{fmt}"',
                    "--set", f'fluid.output.precision="{precision}"']
            for s in sets:
                args += ["--set", s]
            p = subprocess.run(args, capture_output=True, text=True)
            if p.returncode != 0:
                raise SystemExit(f"{' '.join(args)}\n{p.stderr[-2000:]}")
            files.append(os.path.join(out, "fluid-00001.vtu"))
        sizes = [os.path.getsize(f) for f in files]
        vtk_diff = None
        if a.vtk_python:
            p = subprocess.run([a.vtk_python, "-c", VTK_CHECK, files[0], *files[1:]],
                               capture_output=True, text=True)
            if p.returncode != 0:
                raise SystemExit(f"VTK could not read the frames:\n{p.stderr[-2000:]}")
            vtk_diff = json.loads(p.stdout)
        rows.append({"frame": label, "sizes": sizes, "vtk_difference": vtk_diff})
        print(json.dumps(rows[-1]), flush=True)
    head = " | ".join(f"{f}, {p}" for f, p in ENCODINGS)
    lines = ["# One fluid frame in each VTU encoding", "",
             "Bytes and the factor against the text (ascii, double); one step of `fluid run`. "
             "With --vtk-python, each binary frame read by VTK's vtkXMLUnstructuredGridReader "
             "(ParaView's reader): the largest difference of its arrays and coordinates from "
             "the text frame's, relative to each array's largest value. Produced by "
             "`runs/studies/vtu_sizes.py`.", "",
             f"| frame | {head} |", "|---|" + "---|" * len(ENCODINGS)]
    for r in rows:
        s = r["sizes"]
        cells = [f"{s[0]}"] + [f"{v} ({s[0] / v:.2f}x)" for v in s[1:]]
        lines.append(f"| {r['frame']} | " + " | ".join(cells) + " |")
    if all(r["vtk_difference"] is not None for r in rows):
        lines += ["", "Read by VTK (largest relative difference from the text frame, for "
                  + ", ".join(f"{f} {p}" for f, p in ENCODINGS[1:]) + "):", ""]
        for r in rows:
            lines.append(f"- {r['frame']}: " + ", ".join(f"{d:.2e}" for d in r["vtk_difference"]))
    json.dump(rows, open(os.path.join(a.out, "vtu-sizes.json"), "w"), indent=1)
    open(os.path.join(a.out, "vtu-sizes.md"), "w").write("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
