#!/usr/bin/env python3
"""Cost per simulated second of vortex shedding behind a cylinder (runs/cylinder-shedding-2d.toml:
Schäfer-Turek 2D-2, Re 100, Q2P1 quadrilaterals, BDF2) for the Newton and linear-solver
policies, against a finer time step.

1. Spin-up: from rest to t = T0 (default 6) with dt = 0.01, the shedding developed; its last
   frame is the initial state of every variant below (fluid.initial).
2. Each variant runs half a simulated second (default) from that state: the policies at
   dt = 0.01 (and the chosen ones at 0.02 and 0.005), the reference at dt = 0.0025 with the
   implicit step. The time error of a variant is the largest nodal difference of its final
   velocity from the reference's (relative to the reference's largest speed) and the
   difference of its final lift and drag coefficients, C = 2 F / (rho U^2 D), U = 1, D = 0.1.
   The speed-up is against the faster of the two runs of the first policy (run first and
   last: this machine's speed drifts by up to 40 % over minutes).
3. The full run from rest to t = 10 with the default policy gives the benchmark's C_D,max,
   C_L,max and Strouhal number (published: 3.22-3.24, 0.99-1.01, 0.295-0.305).

Prints and writes runs/results/shedding/shedding.md (and .json, error_vs_time.svg).

    .venv/bin/python runs/studies/shedding.py [--out runs/results/shedding] [--seconds 1] [--skip-full]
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

SCENE = os.path.join(ROOT, "runs", "cylinder-shedding-2d.toml")
SCALE = 2.0 / (1.0 * 1.0**2 * 0.1)  # C = 2 F / (rho U^2 D)

# (label, dt, extra --set keys)
BEFORE = ['fluid.newton.pivoting="partial"', 'fluid.newton.matrix="symmetric"',
          'fluid.newton.reuse_ratio=0.1']
# the fluid's default Newton tolerances (the reference's too)
TIGHT = ["fluid.newton.rtol=1e-8", "fluid.newton.utol=1e-8"]
POLICIES = [
    ("before: partial-pivoting LU, refactored below 10x contraction, tolerances 1e-8", 0.01,
     BEFORE + TIGHT),
    ("restricted-pivoting LU, refactored below 2.5x contraction, tolerances 1e-8", 0.01, TIGHT),
    ("the same, tolerances 1e-3", 0.01, ["fluid.newton.rtol=1e-3", "fluid.newton.utol=1e-3"]),
    ("the same, tolerances 1e-4 (the scene's)", 0.01, []),
    ("the same, tolerances 1e-4 (the scene's)", 0.005, []),
    ("the same, tolerances 1e-4 (the scene's)", 0.02, []),
    ("the same, extrapolated convection", 0.01, ['fluid.convection="extrapolated"']),
    # the machine's speed drifts by up to 40 % over minutes: the first policy again, last
    ("before: partial-pivoting LU, refactored below 10x contraction, tolerances 1e-8", 0.01,
     BEFORE + TIGHT),
]


def run(out, t_end, dt, sets, initial=None, reuse=False):
    """One fluid run (or, with `reuse`, the one already in `out`)."""
    steps = int(round(t_end / dt))
    extra = [f'fluid.initial="{initial}"'] if initial else []
    summary, rows = fluid_run(SCENE, out, t_end, steps, extra + list(sets), reuse)
    t = np.array([float(r["t"]) for r in rows])
    # the force of the fluid on the cylinder (the region's reaction is the wall's on the fluid)
    fx = np.array([float(r["cylinder.fx"]) for r in rows])
    fy = np.array([float(r["cylinder.fy"]) for r in rows])
    frame = os.path.join(out, f"fluid-{steps:05d}.vtu")
    return summary, t, fx, fy, frame


def velocity(frame):
    return meshio.read(frame).point_data["velocity"][:, :2]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=os.path.join(ROOT, "runs", "results", "shedding"))
    ap.add_argument("--work", help="where the runs go (default: a temporary folder)")
    ap.add_argument("--spin-up", type=float, default=6.0, help="T0 (default 6)")
    ap.add_argument("--seconds", type=float, default=0.5, help="simulated time per variant")
    ap.add_argument("--skip-full", action="store_true", help="no run from rest to t = 10")
    a = ap.parse_args()
    work = a.work or tempfile.mkdtemp(prefix="shedding-")
    os.makedirs(a.out, exist_ok=True)
    spin = os.path.join(work, "spin-up")
    if not os.path.exists(os.path.join(spin, "summary.json")):
        print(f"spin-up to t = {a.spin_up} ...", flush=True)
        run(spin, a.spin_up, 0.01, TIGHT)
    initial = os.path.join(spin, f"fluid-{int(round(a.spin_up / 0.01)):05d}.vtu")

    ref_dir = os.path.join(work, f"reference-{a.seconds:g}")
    print("reference, dt = 0.0025 ...", flush=True)
    rs, rt, rfx, rfy, rframe = run(ref_dir, a.seconds, 0.0025, TIGHT, initial,
                                   reuse=os.path.exists(os.path.join(ref_dir, "summary.json")))
    uref = velocity(rframe)
    speed = np.abs(uref).max()

    rows = []
    for k, (label, dt, sets) in enumerate(POLICIES):
        d = os.path.join(work, f"run-{k}")
        print(f"{label}, dt = {dt} ...", flush=True)
        s, t, fx, fy, frame = run(d, a.seconds, dt, sets, initial)
        err = np.abs(velocity(frame) - uref).max() / speed
        rows.append({
            "policy": label, "dt": dt, "dofs": s["dofs"], "steps": s["steps"],
            "wall_s": s["wall_s"], "wall_per_simulated_s": s["wall_s"] / a.seconds,
            "newton": s["newton_iterations"], "gmres": s["gmres_iterations"],
            "factorizations": s["factorizations"], "assembly_s": s["assembly_s"],
            "factor_s": s["factor_s"], "solve_s": s["solve_s"],
            "velocity_error": err,
            "lift_error": abs(fy[-1] - rfy[-1]) * SCALE,
            "drag_error": abs(fx[-1] - rfx[-1]) * SCALE,
        })
        print(json.dumps(rows[-1]), flush=True)

    full = None
    if not a.skip_full:
        print("from rest to t = 10 ...", flush=True)
        s, t, fx, fy, _ = run(os.path.join(work, "full"), 10.0, 0.01, [])
        cd, cl = fx * SCALE, fy * SCALE
        late = t > 6.0
        # the Strouhal number from the lift's period: upward zero crossings after t = 6
        up = [t[i] - cl[i] * (t[i + 1] - t[i]) / (cl[i + 1] - cl[i])
              for i in range(len(t) - 1) if late[i] and cl[i] < 0 <= cl[i + 1]]
        period = (up[-1] - up[0]) / (len(up) - 1)
        full = {"cd_max": float(cd[late].max()), "cl_max": float(cl[late].max()),
                "strouhal": 0.1 / (1.0 * period), "wall_s": s["wall_s"], "steps": s["steps"],
                "newton": s["newton_iterations"], "factorizations": s["factorizations"],
                "dofs": s["dofs"]}
        print(json.dumps(full), flush=True)

    json.dump({"reference": {"dt": 0.0025, "wall_s": rs["wall_s"]}, "runs": rows,
               "full": full, "seconds": a.seconds, "spin_up": a.spin_up},
              open(os.path.join(a.out, "shedding.json"), "w"), indent=1)
    base = min(r["wall_per_simulated_s"] for r in rows if r["policy"] == rows[0]["policy"]
               and r["dt"] == rows[0]["dt"])
    lines = [
        "# Vortex shedding behind a cylinder: cost per simulated second",
        "",
        f"`runs/cylinder-shedding-2d.toml` (Schäfer-Turek 2D-2, Re 100, Q2P1 quadrilaterals, "
        f"{rows[0]['dofs']} DOFs, BDF2), {a.seconds:g} simulated second from the state at "
        f"t = {a.spin_up:g} (spun up from rest with dt = 0.01); time error against dt = 0.0025 "
        f"(implicit, {rs['wall_s']:.1f} s): the largest nodal velocity difference at the end "
        "relative to the largest speed, and the end's lift and drag coefficients. "
        "Produced by `runs/studies/shedding.py`.",
        "",
        "| policy | dt | wall per simulated s [s] | speed-up | Newton | GMRES | factorizations "
        "| assembly [s] | factor [s] | solves [s] | velocity error | C_L error | C_D error |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {r['policy']} | {r['dt']:g} | {r['wall_per_simulated_s']:.1f} | "
            f"{base / r['wall_per_simulated_s']:.2f} | {r['newton']} | {r['gmres']} | "
            f"{r['factorizations']} | {r['assembly_s']:.1f} | {r['factor_s']:.1f} | "
            f"{r['solve_s']:.1f} | {r['velocity_error']:.2e} | {r['lift_error']:.2e} | "
            f"{r['drag_error']:.2e} |")
    if full:
        lines += ["", f"From rest to t = 10 (dt = 0.01, the default policy, {full['wall_s']:.0f} s, "
                  f"{full['newton']} Newton iterations, {full['factorizations']} factorizations): "
                  f"C_D,max {full['cd_max']:.4f}, C_L,max {full['cl_max']:.4f}, Strouhal "
                  f"{full['strouhal']:.4f} (published 3.22-3.24, 0.99-1.01, 0.295-0.305)."]
    open(os.path.join(a.out, "shedding.md"), "w").write("\n".join(lines) + "\n")
    print("\n".join(lines))
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(6, 4))
        for label in dict.fromkeys(r["policy"] for r in rows):
            pts = sorted((r["wall_per_simulated_s"], r["velocity_error"]) for r in rows
                         if r["policy"] == label)
            ax.loglog(*zip(*pts), "o-", label=label)
        ax.set_xlabel("wall time per simulated second [s]")
        ax.set_ylabel("velocity error (relative, against dt = 0.0025)")
        ax.legend(fontsize=7)
        ax.grid(True, which="both", alpha=0.3)
        fig.tight_layout()
        fig.savefig(os.path.join(a.out, "error_vs_time.svg"))
    except ImportError:
        pass


if __name__ == "__main__":
    main()
