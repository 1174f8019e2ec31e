#!/usr/bin/env python3
"""A rigid cylinder translating through fluid at rest, immersed (fictitious domain, the
valve process with motion = "prescribed"), against the body-fitted steady flow in the
cylinder's frame (Galilean invariance: in the frame moving with the cylinder the walls
and the channel's ends move at -U and the flow is steady once the start has decayed).

    .venv/bin/python runs/studies/fd_moving_cylinder.py [--out runs/results/fd-moving-cylinder]
        [--levels 1,2]

The channel 2.2 x 0.41 closed on all sides (fluid at rest at the walls and ends), the
cylinder of diameter D = 0.1 starting at (0.7, 0.205) and moving at U = 0.2 along x for
t = 0..4 (to x = 1.5), eta = 0.1, rho = 1: Re = U D / nu = 0.2, the start decays like
exp(-pi^2 nu t / H^2) (rate 5.9): the force is steady from t ~ 1 on, as long as the
cylinder is far from the ends (their influence decays like exp(-pi d / H)). Immersed:
runs/fd-moving-cylinder-2d.toml with uniform quadrilaterals [55 l, 10 l] (h = 0.04 / l), a
circle of 6 l straight segments, 40 steps of 0.1, the force -sum L_j lambda_j of the valve process; compared over
t = 1.5..2.5 (the cylinder's centre at x = 1.0..1.2). Body-fitted: runs/moving-cylinder-frame-2d.toml on quadratic triangles
from cylinder_mesh.py (size 0.04 / l, 0.01 / l on the cylinder, centre (1.1, 0.205)),
all outer boundaries at (-U, 0), steady; the force from the fluid's boundary integral.
Writes fd-moving-cylinder.csv, .md (the table) and force.svg to --out.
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
U, ETA = 0.2, 0.1

IMMERSED = os.path.join(ROOT, "runs", "fd-moving-cylinder-2d.toml")
BODY_FITTED = os.path.join(ROOT, "runs", "moving-cylinder-frame-2d.toml")


def rows(path):
    with open(path) as f:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]


def immersed(level, out):
    d = os.path.join(out, f"immersed-{level}")
    os.makedirs(d, exist_ok=True)
    run = os.path.join(d, "run")
    subprocess.run([os.path.join(BIN, "coupler"), "run", IMMERSED, "--out", run,
                    "--set", f"fluid.mesh.cells=[{55 * level}, {10 * level}]",
                    "--set", f"valve.shape.segments={6 * level}"],
                   cwd=ROOT, check=True, capture_output=True)
    s = json.load(open(os.path.join(run, "summary.json")))
    h = rows(os.path.join(run, "valve", "history.csv"))
    window = [r for r in h if 1.5 - 1e-9 <= r["t"] <= 2.5 + 1e-9]
    fx = [r["force_x"] for r in window]
    return {"method": "immersed", "level": level, "h": 0.04 / level, "segments": 6 * level,
            "dofs": s["processes"]["fluid"]["summary"]["dofs"], "wall_s": s["wall_s"],
            "newton": sum(s["interface"]["newton_iterations"]),
            "fx": sum(fx) / len(fx), "fx_spread": max(fx) - min(fx),
            "fy": sum(r["force_y"] for r in window) / len(window),
            "history": [(r["t"], r["force_x"]) for r in h]}


def body_fitted(level, out):
    d = os.path.join(out, f"body-fitted-{level}")
    os.makedirs(d, exist_ok=True)
    mesh = os.path.join(d, "cylinder.msh")
    subprocess.run([PYTHON, os.path.join(ROOT, "runs", "studies", "cylinder_mesh.py"), mesh,
                    str(0.04 / level), str(0.01 / level), "1.1", "0.205"], check=True)
    run = os.path.join(d, "run")
    subprocess.run([os.path.join(BIN, "fluid"), "run", BODY_FITTED, "--out", run,
                    "--set", f'fluid.mesh.file="{mesh}"'], check=True, capture_output=True)
    s = json.load(open(os.path.join(run, "summary.json")))
    b = rows(os.path.join(run, "boundaries.csv"))[-1]
    # the force on the cylinder moving at +U through fluid at rest: the frame's flow
    # past it at -U drags it along -x, the same force
    return {"method": "body-fitted", "level": level, "h": 0.04 / level, "segments": "",
            "dofs": s["dofs"], "wall_s": s["wall_s"], "newton": s["newton_iterations"],
            "fx": b["cylinder.fx"], "fx_spread": 0.0, "fy": b["cylinder.fy"], "history": []}


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=os.path.join(ROOT, "runs", "results", "fd-moving-cylinder"))
    ap.add_argument("--levels", default="1,2")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    work = tempfile.mkdtemp(prefix="fd-moving-cylinder-")
    levels = [int(x) for x in a.levels.split(",")]
    out = []
    for l in levels:
        for f in (body_fitted, immersed):
            r = f(l, work)
            out.append(r)
            print(f"{r['method']:12s} level {l}: {r['dofs']} DOFs, {r['wall_s']:.2f} s, F_x {r['fx']:.6e} "
                  f"(spread {r['fx_spread']:.1e}), F_y {r['fy']:.2e}", flush=True)
    finest = [r for r in out if r["method"] == "body-fitted"][-1]
    for r in out:
        r["fx_vs_body_fitted"] = abs(r["fx"] - finest["fx"]) / abs(finest["fx"])
    keys = ["method", "level", "h", "segments", "dofs", "newton", "wall_s", "fx", "fx_spread", "fy",
            "fx_vs_body_fitted"]
    with open(os.path.join(a.out, "fd-moving-cylinder.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys, extrasaction="ignore")
        w.writeheader()
        w.writerows(out)
    lines = ["| method | h | segments | DOFs | Newton | wall [s] | F_x | spread over t = 1.5..2.5 | F_y | F_x against the finest body-fitted |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for r in out:
        lines.append(f"| {r['method']} | {r['h']:.4g} | {r['segments']} | {r['dofs']} | {r['newton']} | "
                     f"{r['wall_s']:.2f} | {r['fx']:.6e} | {r['fx_spread']:.1e} | {r['fy']:.1e} | "
                     f"{r['fx_vs_body_fitted']:.2e} |")
    lines.append(f"\nU = {U}, eta = {ETA}, rho = 1, D = 0.1 (Re 0.2); the immersed force averaged over "
                 "t = 1.5..2.5; wall time of the whole run (the build in the BIN directory).")
    with open(os.path.join(a.out, "fd-moving-cylinder.md"), "w") as f:
        f.write("\n".join(lines) + "\n")
    print("\n".join(lines))
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.2))
    for r in out:
        if r["history"]:
            ax.plot([t for t, _ in r["history"]], [f for _, f in r["history"]],
                    label=f"immersed, h = {r['h']:.3g}")
        else:
            ax.axhline(r["fx"], ls="--", lw=0.8, color="k" if r is finest else "grey",
                       label=f"body-fitted, h = {r['h']:.3g}")
    ax.set_xlabel("t")
    ax.set_ylabel("F_x on the cylinder")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(a.out, "force.svg"))


if __name__ == "__main__":
    main()
