#!/usr/bin/env python3
"""The rigid cylinder fixed in a channel, immersed (fictitious domain) against body-fitted,
under refinement: drag and lift against the published values of the Schäfer-Turek
benchmark 2D-1 (Re 20, steady; C_D = 5.57953523384, C_L = 0.010618948146) and against the
finest body-fitted run, with DOFs and wall time.

    .venv/bin/python runs/studies/fd_cylinder.py [--out runs/results/fd-cylinder]
        [--levels 1,2,4] [--quadrature segment,cell]

* immersed (runs/fd-cylinder-2d.toml): uniform quadrilaterals [110 l, 20 l] (h = 0.02 / l)
  that ignore the cylinder, the cylinder a circle of 12 l straight segments (segment
  length 1.3 h), its force -sum L_j lambda_j from the valve process; with each
  --quadrature (coupling.quadrature: "segment", 3 Gauss points per segment, or "cell",
  3 per piece of a segment in one fluid cell);
* body-fitted (runs/cylinder-body-fitted-2d.toml): quadratic triangles from
  runs/studies/cylinder_mesh.py (size 0.04 / l, 0.01 / l
  on the cylinder, the nodes on the circle), the force on the cylinder from the fluid's
  boundary integral (fluid.history).

C = 2 F / (rho U^2 D) with U = 0.2, D = 0.1. Runs target/release (or FSI_BIN); writes
fd-cylinder.csv, fd-cylinder.md (the table) and drag.svg (error against wall time) to
--out; the runs themselves go to a temporary directory.
"""
import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from added_mass import ROOT, BIN  # noqa: E402
from refine_ale import loglog  # noqa: E402

CD, CL = 5.57953523384, 0.010618948146
SCALE = 2.0 / (1.0 * 0.2**2 * 0.1)
PYTHON = os.path.join(ROOT, ".venv", "bin", "python")

BODY_FITTED = os.path.join(ROOT, "runs", "cylinder-body-fitted-2d.toml")


def last_row(path):
    with open(path) as f:
        rows = list(csv.DictReader(f))
    return {k: float(v) for k, v in rows[-1].items()}


def immersed(level, out, quadrature):
    d = os.path.join(out, f"immersed-{quadrature}-{level}")
    sets = [f"fluid.mesh.cells=[{110 * level}, {20 * level}]",
            f"valve.shape.segments={12 * level}", "fluid.output={ vtu = false }",
            f'coupling.quadrature="{quadrature}"']
    cmd = [os.path.join(BIN, "coupler"), "run", "runs/fd-cylinder-2d.toml", "--out", d]
    for s in sets:
        cmd += ["--set", s]
    subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True)
    s = json.load(open(os.path.join(d, "summary.json")))
    fl = s["processes"]["fluid"]["summary"]
    v = last_row(os.path.join(d, "valve", "history.csv"))
    return {"method": f"immersed, per {quadrature}", "level": level, "h": 0.02 / level, "segments": 12 * level,
            "dofs": fl["dofs"], "wall_s": s["wall_s"], "newton": sum(s["interface"]["newton_iterations"]),
            "multiplier_s": s["interface"]["multiplier_solve_s"],
            "cd": SCALE * v["force_x"], "cl": SCALE * v["force_y"]}


def body_fitted(level, out):
    d = os.path.join(out, f"body-fitted-{level}")
    os.makedirs(d, exist_ok=True)
    mesh = os.path.join(d, "cylinder.msh")
    subprocess.run([PYTHON, os.path.join(ROOT, "runs", "studies", "cylinder_mesh.py"), mesh,
                    str(0.04 / level), str(0.01 / level)], check=True)
    run = os.path.join(d, "run")
    subprocess.run([os.path.join(BIN, "fluid"), "run", BODY_FITTED, "--out", run,
                    "--set", f'fluid.mesh.file="{mesh}"'], check=True, capture_output=True)
    s = json.load(open(os.path.join(run, "summary.json")))
    b = last_row(os.path.join(run, "boundaries.csv"))
    return {"method": "body-fitted", "level": level, "h": 0.04 / level, "segments": "",
            "dofs": s["dofs"], "wall_s": s["wall_s"], "newton": s["newton_iterations"],
            "multiplier_s": "", "cd": SCALE * b["cylinder.fx"], "cl": SCALE * b["cylinder.fy"]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=os.path.join(ROOT, "runs", "results", "fd-cylinder"))
    ap.add_argument("--levels", default="1,2,4")
    ap.add_argument("--quadrature", default="segment,cell",
                    help="the immersed runs' coupling.quadrature, comma-separated")
    a = ap.parse_args()
    quadratures = a.quadrature.split(",")
    os.makedirs(a.out, exist_ok=True)
    work = tempfile.mkdtemp(prefix="fd-cylinder-")
    levels = [int(x) for x in a.levels.split(",")]
    rows = []
    for l in levels:
        for r in [body_fitted(l, work)] + [immersed(l, work, q) for q in quadratures]:
            rows.append(r)
            print(f"{r['method']:12s} level {l}: {r['dofs']} DOFs, {r['wall_s']:.2f} s, C_D {r['cd']:.6f}, C_L {r['cl']:.6f}", flush=True)
    finest = [r for r in rows if r["method"] == "body-fitted"][-1]
    for r in rows:
        r["cd_error"] = abs(r["cd"] - CD) / CD
        r["cl_error"] = abs(r["cl"] - CL) / CL
        r["cd_vs_body_fitted"] = abs(r["cd"] - finest["cd"]) / finest["cd"]
        r["cl_vs_body_fitted"] = abs(r["cl"] - finest["cl"]) / abs(finest["cl"])
    keys = ["method", "level", "h", "segments", "dofs", "newton", "wall_s", "multiplier_s", "cd", "cl",
            "cd_error", "cl_error", "cd_vs_body_fitted", "cl_vs_body_fitted"]
    with open(os.path.join(a.out, "fd-cylinder.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    lines = ["| method | h | segments | DOFs | Newton | wall [s] | C_D | C_L | C_D error | C_L error |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {r['method']} | {r['h']:.4g} | {r['segments']} | {r['dofs']} | {r['newton']} | {r['wall_s']:.2f} | "
                     f"{r['cd']:.5f} | {r['cl']:.5f} | {r['cd_error']:.2e} | {r['cl_error']:.2e} |")
    lines.append(f"\nPublished (Schäfer and Turek 1996, benchmark 2D-1): C_D = {CD}, C_L = {CL}. "
                 "Errors relative to these; wall time of the whole run (release build).")
    with open(os.path.join(a.out, "fd-cylinder.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))
    series = [(m, [(r["wall_s"], max(r["cd_error"], 1e-12)) for r in rows if r["method"] == m])
              for m in ["body-fitted"] + [f"immersed, per {q}" for q in quadratures]]
    loglog(os.path.join(a.out, "drag.svg"), "cylinder drag: error against wall time", series,
           ylabel="relative C_D error against the published value")


if __name__ == "__main__":
    main()
