#!/usr/bin/env python3
"""Cost per simulated second of a 3D pulsatile flow at raised Reynolds number for the Newton
and linear-solver policies, against a finer time step: Womersley flow in a straight pipe
(runs/womersley-pipe.toml: a quarter pipe of radius 0.5 and length 2, alpha = 4, the analytic
Womersley profile at the inlet, BDF2) with the inflow scaled so that the peak cross-sectional
mean velocity gives Re = U D / nu (default 500; the scene's is 9.7), on a finer O-grid (Q2P1
hexahedra, default cells 3,3,12).

1. Spin-up: one period from rest (dt = 0.01, the scene's default policy); its last frame is the
   initial state of every variant (fluid.initial; the inflow's period is 1, so the variants
   run t in [0, S] from the state at t = 1).
2. Each variant runs S (default 0.5: the systolic peak at t = 0.15 and the deceleration to
   the flow's reversal). The time error of a variant is the largest nodal difference of its
   final velocity from the reference's (dt = 0.0025, the implicit step), relative to the
   reference's largest speed, and the difference of the pressure drop between inlet and
   outlet at the end relative to the reference's largest drop. The speed-up is against the
   faster of the two runs of the first policy (run first and last: this machine's speed
   drifts by up to 40 % over minutes).

Prints and writes runs/results/womersley-re/womersley-re.md (and .json).

    .venv/bin/python runs/studies/womersley_re.py [--out runs/results/womersley-re] [--re 500]
        [--cells 3,3,12] [--seconds 0.5]
"""
import argparse
import json
import os
import sys
import tempfile

import meshio
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from added_mass import ROOT  # noqa: E402
from fluid_runs import fluid_run  # noqa: E402

SCENE = os.path.join(ROOT, "runs", "womersley-pipe.toml")
A, NU, CURVE_PEAK = 0.5, 0.09817477042468103, 3.0

# (label, dt, extra --set keys)
BEFORE = ['fluid.newton.pivoting="partial"']
JACOBIAN = ['fluid.newton.matrix="jacobian"', 'fluid.newton.reuse_ratio=0.4']
SCENE_POLICY = JACOBIAN + ["fluid.newton.rtol=1e-4", "fluid.newton.utol=1e-4"]
POLICIES = [
    ("before: partial-pivoting LU, the fluid's Newton defaults", 0.01, BEFORE),
    ("restricted-pivoting LU, the fluid's Newton defaults", 0.01, []),
    ("restricted-pivoting LU, Jacobian, refactored below 2.5x, tolerances 1e-8", 0.01, JACOBIAN),
    ("the cylinder scene's Newton policy (the same, tolerances 1e-4)", 0.01, SCENE_POLICY),
    ("the cylinder scene's Newton policy (the same, tolerances 1e-4)", 0.005, SCENE_POLICY),
    ("the cylinder scene's Newton policy (the same, tolerances 1e-4)", 0.02, SCENE_POLICY),
    ("the same, extrapolated convection", 0.01, SCENE_POLICY + ['fluid.convection="extrapolated"']),
    ("GMRES on the lagged LU, the fluid's Newton defaults", 0.01, ['fluid.newton.matrix="jacobian"',
                                                                 'fluid.newton.linear="gmres"']),
    ("before: partial-pivoting LU, the fluid's Newton defaults", 0.01, BEFORE),
]


def run(out, t_end, dt, sets, base, initial=None, reuse=False):
    """One fluid run (or, with `reuse`, the one already in `out`)."""
    steps = int(round(t_end / dt))
    extra = [f'fluid.initial="{initial}"'] if initial else []
    summary, rows = fluid_run(SCENE, out, t_end, steps, base + extra + list(sets), reuse)
    drop = np.array([float(r["inlet.pressure"]) - float(r["outlet.pressure"]) for r in rows])
    frame = os.path.join(out, f"fluid-{steps:05d}.vtu")
    return summary, drop, frame


def velocity(frame):
    return meshio.read(frame).point_data["velocity"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=os.path.join(ROOT, "runs", "results", "womersley-re"))
    ap.add_argument("--work", help="where the runs go (default: a temporary folder)")
    ap.add_argument("--re", type=float, default=500.0)
    ap.add_argument("--cells", default="3,3,12")
    ap.add_argument("--seconds", type=float, default=0.5, help="simulated time per variant")
    a = ap.parse_args()
    work = a.work or tempfile.mkdtemp(prefix="womersley-re-")
    os.makedirs(a.out, exist_ok=True)
    # the flow scale: peak mean velocity U = scale * CURVE_PEAK / (pi a^2), Re = U 2a / nu
    scale = a.re * NU / (2 * A) * np.pi * A**2 / CURVE_PEAK
    base = [f"fluid.boundary[0].value.womersley={scale!r}", f"fluid.mesh.cells=[{a.cells}]"]
    spin = os.path.join(work, "spin-up")
    if not os.path.exists(os.path.join(spin, "summary.json")):
        print(f"spin-up, one period at Re {a.re:g} ...", flush=True)
        run(spin, 1.0, 0.01, [], base)
    initial = os.path.join(spin, "fluid-00100.vtu")

    ref_dir = os.path.join(work, f"reference-{a.seconds:g}")
    print("reference, dt = 0.0025 ...", flush=True)
    rs, rdrop, rframe = run(ref_dir, a.seconds, 0.0025, [], base, initial,
                            reuse=os.path.exists(os.path.join(ref_dir, "summary.json")))
    uref = velocity(rframe)
    speed = np.abs(uref).max()

    rows = []
    for k, (label, dt, sets) in enumerate(POLICIES):
        d = os.path.join(work, f"run-{k}")
        print(f"{label}, dt = {dt} ...", flush=True)
        s, drop, frame = run(d, a.seconds, dt, sets, base, initial)
        err = np.abs(velocity(frame) - uref).max() / speed
        rows.append({
            "policy": label, "dt": dt, "dofs": s["dofs"], "steps": s["steps"],
            "wall_s": s["wall_s"], "wall_per_step_s": s["wall_s"] / s["steps"],
            "wall_per_simulated_s": s["wall_s"] / a.seconds,
            "newton": s["newton_iterations"], "gmres": s["gmres_iterations"],
            "factorizations": s["factorizations"], "assembly_s": s["assembly_s"],
            "factor_s": s["factor_s"], "solve_s": s["solve_s"],
            "velocity_error": err,
            "pressure_drop_error": abs(drop[-1] - rdrop[-1]) / np.abs(rdrop).max(),
        })
        print(json.dumps(rows[-1]), flush=True)

    first = [r for r in rows if r["policy"] == POLICIES[0][0]]
    base_rate = min(r["wall_per_simulated_s"] for r in first)
    lines = ["# Womersley flow at raised Reynolds number: cost per simulated second", "",
             f"`runs/womersley-pipe.toml` (quarter pipe, alpha = 4, BDF2) with the inflow scaled to "
             f"Re = {a.re:g} on the peak mean velocity and the diameter, O-grid cells {a.cells} "
             f"(Q2P1 hexahedra, {rows[0]['dofs']} DOFs); {a.seconds:g} simulated second from the "
             "state after one period from rest; time error against dt = 0.0025 (implicit, "
             f"{rs['wall_s']:.1f} s): the largest nodal velocity difference at the end relative to "
             "the largest speed, and the end's pressure drop relative to the largest. The fluid's "
             "Newton defaults: corrections on the LDLᵀ of the symmetric part, refactored when the "
             "residual contracts by less than 10x, converged at 1e-8; the cylinder scene's: on the "
             "Jacobian's LU, refactored below 2.5x, converged at 1e-4 (`rtol`, `utol`). Produced by `runs/studies/womersley_re.py`.", "",
             "| policy | dt | wall per step [s] | wall per simulated s [s] | speed-up | Newton | GMRES "
             "| factorizations | assembly [s] | factor [s] | solves [s] | velocity error "
             "| pressure-drop error |",
             "|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        lines.append(
            f"| {r['policy']} | {r['dt']} | {r['wall_per_step_s']:.3f} | "
            f"{r['wall_per_simulated_s']:.1f} | {base_rate / r['wall_per_simulated_s']:.2f} | "
            f"{r['newton']} | {r['gmres']} | {r['factorizations']} | {r['assembly_s']:.1f} | "
            f"{r['factor_s']:.1f} | {r['solve_s']:.1f} | {r['velocity_error']:.2e} | "
            f"{r['pressure_drop_error']:.2e} |")
    json.dump({"re": a.re, "cells": a.cells, "seconds": a.seconds,
               "reference": {"dt": 0.0025, "wall_s": rs["wall_s"]}, "runs": rows},
              open(os.path.join(a.out, "womersley-re.json"), "w"), indent=1)
    open(os.path.join(a.out, "womersley-re.md"), "w").write("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
