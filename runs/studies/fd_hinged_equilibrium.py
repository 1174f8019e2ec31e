#!/usr/bin/env python3
"""The hinged rigid leaflet with a torsional spring in steady channel flow
(runs/fd-hinged-valve-2d.toml: k = 0.2, Re 100): its equilibrium opening angle immersed
(fictitious domain, run until the leaflet is at rest) against the body-fitted equilibrium
— the angle where the fluid's moment about the hinge on the plate fixed in a
body-fitted mesh (runs/studies/plate_mesh.py: the plate a crack of the mesh, steady)
balances the spring, k (theta - theta_rest) = M(theta), found by secant iteration.

    .venv/bin/python runs/studies/fd_hinged_equilibrium.py [--out runs/results/fd-hinged-equilibrium]
        [--levels 1,2] [--quadrature segment,cell]

Immersed: quadrilaterals [24 l, 8 l] (h = 0.125 / l), 6 l segments, 200 steps to t = 10,
with each --quadrature (coupling.quadrature: "segment", 3 Gauss points per segment, or
"cell", 3 per piece of a segment in one fluid cell).
Body-fitted: quadratic triangles of size 0.1 / l, 0.025 / l along the plate. Runs
target/release (or FSI_BIN); writes fd-hinged-equilibrium.csv and .md to --out.
"""
import argparse
import csv
import json
import math
import os
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from added_mass import ROOT, BIN  # noqa: E402

PYTHON = os.path.join(ROOT, ".venv", "bin", "python")
SCENE = os.path.join(ROOT, "runs", "fd-hinged-valve-2d.toml")
K = 0.2
HINGE = (1.0, 0.0)

BODY_FITTED = """[scene]
name = "hinged-plate-body-fitted"
dim = 2

[fluid]
density = 1.0
viscosity = {{ eta0 = 0.01 }}
time_scheme = "steady"
mesh = {{ file = "{mesh}" }}
output = {{ vtu = false }}

[fluid.history]
boundaries = ["plate"]

[[fluid.boundary]]
regions = ["inlet"]
type = "velocity"
value = {{ parabolic = 1.0, direction = [1.0, 0.0, 0.0], centre = [0.0, 0.5, 0.0], radius = 0.5 }}

[[fluid.boundary]]
regions = ["outlet"]
type = "traction"
value = {{ pressure = 0.0 }}

[[fluid.boundary]]
regions = ["ymin", "ymax", "plate"]
type = "velocity"
value = "zero"
"""


def rows(path):
    with open(path) as f:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]


def immersed(level, work, quadrature):
    d = os.path.join(work, f"immersed-{quadrature}-{level}")
    cmd = [os.path.join(BIN, "coupler"), "run", SCENE, "--out", d,
           "--set", "scene.t_end=10.0", "--set", "scene.steps=200",
           "--set", f"fluid.mesh.cells=[{24 * level}, {8 * level}]",
           "--set", f"valve.shape.segments={6 * level}", "--set", "fluid.output={ vtu = false }",
           "--set", "valve.output.interval=0", "--set", f'coupling.quadrature="{quadrature}"']
    subprocess.run(cmd, cwd=ROOT, check=True, capture_output=True)
    s = json.load(open(os.path.join(d, "summary.json")))
    last = rows(os.path.join(d, "valve", "history.csv"))[-1]
    return {"level": level, "dofs": s["processes"]["fluid"]["summary"]["dofs"],
            "wall_s": s["wall_s"], "theta_deg": last["angle_deg"],
            "omega": last["angular_velocity"], "moment": last["moment"]}


def plate_moment(angle_deg, level, work):
    """The fluid's moment about the hinge on the plate at `angle_deg` of rotation from
    upright (the scene's leaflet points along +y)."""
    d = os.path.join(work, f"body-fitted-{level}-{angle_deg:.8f}")
    os.makedirs(d, exist_ok=True)
    mesh = os.path.join(d, "plate.msh")
    subprocess.run([PYTHON, os.path.join(ROOT, "runs", "studies", "plate_mesh.py"), mesh,
                    str(90.0 + angle_deg), str(0.1 / level), str(0.025 / level)], check=True)
    scene = os.path.join(d, "plate.toml")
    with open(scene, "w") as f:
        f.write(BODY_FITTED.format(mesh=mesh))
    run = os.path.join(d, "run")
    subprocess.run([os.path.join(BIN, "fluid"), "run", scene, "--out", run], check=True,
                   capture_output=True)
    s = json.load(open(os.path.join(run, "summary.json")))
    b = rows(os.path.join(run, "boundaries.csv"))[-1]
    m = b["plate.mz"] - (HINGE[0] * b["plate.fy"] - HINGE[1] * b["plate.fx"])
    return m, s["dofs"], s["wall_s"]


def body_fitted(level, start_deg, work):
    """Secant iteration on f(theta) = M(theta) - k theta (theta_rest = 0)."""
    f = lambda deg: plate_moment(deg, level, work)
    a, b = start_deg, start_deg + 1.0
    (ma, dofs, wall), (mb, _, w2) = f(a), f(b)
    fa, fb = ma - K * math.radians(a), mb - K * math.radians(b)
    walls = [wall, w2]
    for _ in range(8):
        c = b - fb * (b - a) / (fb - fa)
        mc, _, w = f(c)
        walls.append(w)
        fc = mc - K * math.radians(c)
        a, fa, b, fb = b, fb, c, fc
        if abs(fc) < 1e-9:
            break
    return {"level": level, "dofs": dofs, "theta_deg": b, "moment": mb if abs(fb) > abs(fc) else mc,
            "residual": fc, "wall_s": sum(walls) / len(walls), "solves": len(walls)}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=os.path.join(ROOT, "runs", "results", "fd-hinged-equilibrium"))
    ap.add_argument("--levels", default="1,2")
    ap.add_argument("--quadrature", default="segment,cell",
                    help="the immersed runs' coupling.quadrature, comma-separated")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    work = tempfile.mkdtemp(prefix="fd-hinged-")
    levels = [int(x) for x in a.levels.split(",")]
    out = []
    for l, q in [(l, q) for q in a.quadrature.split(",") for l in levels]:
        r = immersed(l, work, q)
        r["method"] = f"immersed, per {q}"
        out.append(r)
        print(f"{r['method']} level {l}: {r['dofs']} DOFs, {r['wall_s']:.1f} s, angle {r['theta_deg']:.4f} deg, "
              f"omega {r['omega']:.1e}, moment {r['moment']:.6f}", flush=True)
    for l in levels:
        r = body_fitted(l, out[0]["theta_deg"], work)
        r["method"] = "body-fitted"
        out.append(r)
        print(f"body-fitted level {l}: {r['dofs']} DOFs, angle {r['theta_deg']:.4f} deg "
              f"({r['solves']} steady solves, {r['wall_s']:.2f} s each), moment {r['moment']:.6f}",
              flush=True)
    finest = [r for r in out if r["method"] == "body-fitted"][-1]
    for r in out:
        r["vs_body_fitted_deg"] = r["theta_deg"] - finest["theta_deg"]
    keys = ["method", "level", "dofs", "wall_s", "theta_deg", "moment", "vs_body_fitted_deg"]
    with open(os.path.join(a.out, "fd-hinged-equilibrium.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        w.writerows(out)
    lines = ["| method | level | DOFs | wall [s] | angle [deg] | fluid moment | against the finest body-fitted [deg] |",
             "|---|---|---|---|---|---|---|"]
    for r in out:
        lines.append(f"| {r['method']} | {r['level']} | {r['dofs']} | {r['wall_s']:.2f} | {r['theta_deg']:.4f} | "
                     f"{r['moment']:.6f} | {r['vs_body_fitted_deg']:+.4f} |")
    lines.append("\nk = 0.2, the leaflet 0.5 long hinged at (1, 0), Re 100 (parabolic inflow of peak 1, "
                 "eta = 0.01). Immersed: the angle after 200 steps to t = 10 (at rest); body-fitted: "
                 "the angle where the steady moment balances the spring (wall time per steady solve).")
    with open(os.path.join(a.out, "fd-hinged-equilibrium.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
