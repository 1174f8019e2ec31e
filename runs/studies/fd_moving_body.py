#!/usr/bin/env python3
"""A rigid body translating through fluid at rest, immersed (fictitious domain, the valve
process with motion = "prescribed"), against the body-fitted ALE run (its mesh carried
with it, fluid.mesh_motion) and, for the cylinder, the body-fitted steady flow in its
frame (Galilean invariance: in the frame moving with the body the walls and the
channel's ends move at -U and the flow is steady once the start has decayed).

    .venv/bin/python runs/studies/fd_moving_body.py [--body cylinder|plate]
        [--out runs/results/fd-moving-BODY] [--levels 1,2,3] [--quadrature segment,cell]

The channel 2.2 x 0.41 closed on all sides (fluid at rest at the walls and ends); the
body starting at x = 0.7 on the channel's axis and moving at U = 0.2 along x for t =
0..4 (to x = 1.5), eta = 0.1, rho = 1: Re = U D / nu = 0.2, the start decays like
exp(-pi^2 nu t / H^2) (rate 5.9): the force is steady from t ~ 1 on, as long as the
body is far from the ends (their influence decays like exp(-pi d / H)). The bodies:
the cylinder of diameter D = 0.1 (runs/fd-moving-cylinder-2d.toml, a circle of 6 l
straight segments) and the plate of length D = 0.1 across the flow
(runs/fd-moving-plate-2d.toml, 2 l segments). Immersed: uniform quadrilaterals
[55 l, 10 l] (h = 0.04 / l), 40 steps of 0.1, the force -sum L_j lambda_j of the valve
process (with each --quadrature, coupling.quadrature: "segment", 3 Gauss points per
segment, or "cell", 3 per piece of a segment in one fluid cell); compared over t = 1.5..2.5 (the body's centre at x = 1.0..1.2). Body-fitted:
quadratic triangles from gmsh, size 0.04 / l, on the body 0.01 / l (cylinder_mesh.py,
nodes on the circle) or 0.005 / l (translating_plate_mesh.py, the plate a crack), centre
(1.1, 0.205); the force from the fluid's boundary integral. ALE
(runs/moving-BODY-ale-2d.toml): the mesh carried with the body from rest, the fixed
frame's conditions (walls and ends at rest, the body at U), 20 steps of 0.1, its force at
t = 2. Frame (cylinder, runs/moving-cylinder-frame-2d.toml): all outer boundaries at
(-U, 0), steady. Writes fd-moving-BODY.csv, .md (the table) and force.svg to --out.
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

PYTHON = os.path.join(ROOT, ".venv", "bin", "python")
STUDIES = os.path.join(ROOT, "runs", "studies")
U, ETA = 0.2, 0.1


def scene(name):
    return os.path.join(ROOT, "runs", name)


def rows(path):
    with open(path) as f:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]


def cylinder_sets(level):
    return ["--set", f"valve.shape.segments={6 * level}"], 6 * level


def plate_sets(level):
    n = 2 * level
    points = ", ".join(f"[0.7, {0.155 + 0.1 * k / n:.12g}]" for k in range(n + 1))
    return ["--set", f'valve.shape={{ type = "polyline", points = [{points}] }}'], n


BODIES = {
    "cylinder": {"immersed": scene("fd-moving-cylinder-2d.toml"), "sets": cylinder_sets,
                 "ale": scene("moving-cylinder-ale-2d.toml"),
                 "frame": scene("moving-cylinder-frame-2d.toml"),
                 "mesh": lambda path, level: [PYTHON, os.path.join(STUDIES, "cylinder_mesh.py"), path,
                                              str(0.04 / level), str(0.01 / level), "1.1", "0.205"]},
    "plate": {"immersed": scene("fd-moving-plate-2d.toml"), "sets": plate_sets,
              "ale": scene("moving-plate-ale-2d.toml"), "frame": None,
              "mesh": lambda path, level: [PYTHON, os.path.join(STUDIES, "translating_plate_mesh.py"), path,
                                           str(0.04 / level), str(0.005 / level)]},
}


def immersed(body, level, out, quadrature):
    b = BODIES[body]
    run = os.path.join(out, f"immersed-{quadrature}-{level}")
    sets, segments = b["sets"](level)
    sets = sets + ["--set", f'coupling.quadrature="{quadrature}"']
    subprocess.run([os.path.join(BIN, "coupler"), "run", b["immersed"], "--out", run,
                    "--set", f"fluid.mesh.cells=[{55 * level}, {10 * level}]"] + sets,
                   cwd=ROOT, check=True, capture_output=True)
    s = json.load(open(os.path.join(run, "summary.json")))
    h = rows(os.path.join(run, "valve", "history.csv"))
    window = [r for r in h if 1.5 - 1e-9 <= r["t"] <= 2.5 + 1e-9]
    fx = [r["force_x"] for r in window]
    return {"method": f"immersed, per {quadrature}", "level": level, "h": 0.04 / level,
            "segments": segments,
            "dofs": s["processes"]["fluid"]["summary"]["dofs"], "wall_s": s["wall_s"],
            "newton": sum(s["interface"]["newton_iterations"]),
            "fx": sum(fx) / len(fx), "fx_spread": max(fx) - min(fx),
            "fy": sum(r["force_y"] for r in window) / len(window),
            "history": [(r["t"], r["force_x"]) for r in h]}


def body_fitted(body, level, out, method):
    """The frame's steady run or the ALE run on the level's body-fitted mesh."""
    b = BODIES[body]
    mesh = os.path.join(out, f"body-fitted-{level}.msh")
    if not os.path.exists(mesh):
        subprocess.run(b["mesh"](mesh, level), check=True, cwd=STUDIES)
    run = os.path.join(out, f"{method}-{level}")
    path = b["frame"] if method == "frame" else b["ale"]
    subprocess.run([os.path.join(BIN, "fluid"), "run", path, "--out", run,
                    "--set", f'fluid.mesh.file="{mesh}"'], check=True, capture_output=True)
    s = json.load(open(os.path.join(run, "summary.json")))
    h = rows(os.path.join(run, "boundaries.csv"))
    region = body
    # the frame's flow past the body at -U drags it along -x: the force on the body
    # moving at +U through fluid at rest
    return {"method": "body-fitted, its frame" if method == "frame" else "body-fitted ALE",
            "level": level, "h": 0.04 / level, "segments": "",
            "dofs": s["dofs"], "wall_s": s["wall_s"], "newton": s["newton_iterations"],
            "fx": h[-1][f"{region}.fx"], "fx_spread": 0.0, "fy": h[-1][f"{region}.fy"],
            "history": [(r["t"], r[f"{region}.fx"]) for r in h] if method == "ale" else []}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--body", choices=sorted(BODIES), default="cylinder")
    ap.add_argument("--out")
    ap.add_argument("--levels", default="1,2,3")
    ap.add_argument("--quadrature", default="segment,cell",
                    help="the immersed runs' coupling.quadrature, comma-separated")
    a = ap.parse_args()
    out_dir = a.out or os.path.join(ROOT, "runs", "results", f"fd-moving-{a.body}")
    os.makedirs(out_dir, exist_ok=True)
    work = tempfile.mkdtemp(prefix=f"fd-moving-{a.body}-")
    levels = [int(x) for x in a.levels.split(",")]
    out = []
    for level in levels:
        methods = (["frame"] if BODIES[a.body]["frame"] else []) + ["ale"]
        runs = [body_fitted(a.body, level, work, m) for m in methods]
        runs += [immersed(a.body, level, work, q) for q in a.quadrature.split(",")]
        for r in runs:
            out.append(r)
            print(f"{r['method']:22s} level {level}: {r['dofs']} DOFs, {r['wall_s']:.2f} s, F_x {r['fx']:.8e} "
                  f"(spread {r['fx_spread']:.1e}), F_y {r['fy']:.2e}", flush=True)
    finest = [r for r in out if r["method"] == "body-fitted ALE"][-1]
    for r in out:
        r["fx_vs_ale"] = abs(r["fx"] - finest["fx"]) / abs(finest["fx"])
    keys = ["method", "level", "h", "segments", "dofs", "newton", "wall_s", "fx", "fx_spread", "fy",
            "fx_vs_ale"]
    name = f"fd-moving-{a.body}"
    with open(os.path.join(out_dir, f"{name}.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        w.writerows(out)
    lines = ["| method | h | segments | DOFs | Newton | wall [s] | F_x | spread over t = 1.5..2.5 | F_y | F_x against the finest ALE |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in out:
        lines.append(f"| {r['method']} | {r['h']:.4g} | {r['segments']} | {r['dofs']} | {r['newton']} | "
                     f"{r['wall_s']:.2f} | {r['fx']:.8e} | {r['fx_spread']:.1e} | {r['fy']:.1e} | "
                     f"{r['fx_vs_ale']:.2e} |")
    lines.append(f"\nThe {a.body}, U = {U}, eta = {ETA}, rho = 1, D = 0.1 (Re 0.2); the immersed force averaged "
                 "over t = 1.5..2.5, the ALE run's at t = 2; wall time of the whole run (the build in the BIN "
                 "directory). h is the size away from the body.")
    for r in out:
        frame = [q for q in out if q["method"] == "body-fitted, its frame" and q["level"] == r["level"]]
        if r["method"] == "body-fitted ALE" and frame:
            lines.append(f"ALE against the frame's steady force on the same mesh (level {r['level']}): "
                         f"{abs(r['fx'] - frame[0]['fx']) / abs(frame[0]['fx']):.1e} relative.")
    with open(os.path.join(out_dir, f"{name}.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.2))
    for r in out:
        if r["history"]:
            ax.plot([t for t, _ in r["history"]], [f for _, f in r["history"]],
                    ls=":" if r["method"] == "body-fitted ALE" else "-",
                    label=f"{r['method']}, h = {r['h']:.3g}")
        else:
            ax.axhline(r["fx"], ls="--", lw=0.8, color="grey", label=f"{r['method']}, h = {r['h']:.3g}")
    ax.set_xlabel("t")
    ax.set_ylabel(f"F_x on the {a.body}")
    ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(out_dir, "force.svg"))


if __name__ == "__main__":
    main()
