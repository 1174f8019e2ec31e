#!/usr/bin/env python3
"""Vortex shedding behind a cylinder (runs/cylinder-shedding-2d.toml: Schäfer-Turek 2D-2,
Re 100) side by side with DOLFINx on the same 4 090 quad9 cells: DOLFINx 0.5 (Q2-Q1
Taylor-Hood, BDF2 with semi-implicit convection, MUMPS, one process, one thread; through
runs/studies/shedding_dolfinx.py, run by the system interpreter) and `fluid run` (Q2P1, BDF2,
the scene's Newton policy, and the semi-implicit option `fluid.convection = "extrapolated"`),
all from rest to t = T (default 10) with dt = 0.01, one run after the other on this machine;
DOLFINx first and last (this machine's speed drifts by up to 40 % over minutes).

For each run: the wall time, the wall time per simulated second over the developed shedding
(t in (T - 2, T], each step's wall time summed: ours from history.csv, DOLFINx's around its
assembly, factorisation and solve), C_D,max, C_L,max, C_L,min and the Strouhal number over the
same window (C = 2 F / (rho U^2 D), U = 1, D = 0.1; St = D / (U period), the period from the
lift's upward zero crossings), against the published ranges (C_D,max 3.22-3.24, C_L,max
0.99-1.01, St 0.295-0.305, for the periodic state).

    .venv/bin/python runs/studies/shedding_peers.py [--out runs/results/shedding] [--t-end 10]

Writes shedding-dolfinx.md and .json to the out folder. Without DOLFINx (`import dolfinx`
fails in the system Python) it says so and stops.
"""
import argparse
import csv
import io
import json
import os
import subprocess
import sys
import tempfile

import meshio
import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from added_mass import ROOT  # noqa: E402
from beltrami_peers import system_python  # noqa: E402
from fluid_runs import fluid_run  # noqa: E402

SCENE = os.path.join(ROOT, "runs", "cylinder-shedding-2d.toml")
MESH = os.path.join(ROOT, "runs", "meshes", "cylinder-shedding.msh")
PEER = os.path.join(ROOT, "runs", "studies", "shedding_dolfinx.py")
SCALE = 2.0 / (1.0 * 1.0**2 * 0.1)  # C = 2 F / (rho U^2 D)
DT = 0.01


def coefficients(t, cd, cl, wall, t0):
    """The window t > t0: C_D,max, C_L,max/min, the Strouhal number, wall per simulated s."""
    late = t > t0 + 1e-9
    up = [t[i] - cl[i] * (t[i + 1] - t[i]) / (cl[i + 1] - cl[i])
          for i in range(len(t) - 1) if late[i] and cl[i] < 0 <= cl[i + 1]]
    st = 0.1 / ((up[-1] - up[0]) / (len(up) - 1)) if len(up) >= 2 else float("nan")
    return {"cd_max": float(cd[late].max()), "cl_max": float(cl[late].max()),
            "cl_min": float(cl[late].min()), "strouhal": st, "periods": max(len(up) - 1, 0),
            "wall_per_simulated_s": float(wall[late].sum() / (t[late][-1] - t0))}


def dolfinx(npz, t_end, work, tag, reuse=False):
    """One DOLFINx run from rest (or, with `reuse`, the one already in the work folder)."""
    out = os.path.join(work, f"dolfinx-{tag}.csv")
    done = os.path.join(work, f"dolfinx-{tag}.json")
    if reuse and os.path.exists(done):
        return dolfinx_result(json.load(open(done)), out)
    py = system_python()
    if subprocess.run([py, "-c", "import dolfinx"], capture_output=True).returncode != 0:
        raise SystemExit(f"DOLFINx is not importable by {py}: apt-get install python3-dolfinx "
                         "python3-dolfinx-real libopenblas0-serial")
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    p = subprocess.run([py, PEER, npz, "--dt", str(DT), "--t-end", str(t_end), "--out", out],
                       capture_output=True, text=True, env=env, cwd=work)
    if p.returncode != 0:
        raise SystemExit(f"{PEER} failed:\n{p.stderr[-4000:]}")
    summary = json.loads(p.stdout.strip().splitlines()[-1])
    json.dump(summary, open(done, "w"))
    return dolfinx_result(summary, out)


def dolfinx_result(summary, out):
    rows = list(csv.DictReader(open(out)))
    t = np.array([float(r["t"]) for r in rows])
    col = {k: np.array([float(r[k]) for r in rows])
           for k in ("cd", "cl", "cd_surface", "cl_surface", "wall_s")}
    return summary, t, col


def ours(t_end, work, tag, sets, reuse=False):
    """One `fluid run` from rest (or, with `reuse`, the one already in the work folder)."""
    out = os.path.join(work, f"ours-{tag}")
    summary, rows = fluid_run(SCENE, out, t_end, int(round(t_end / DT)), sets, reuse)
    with open(os.path.join(out, "history.csv")) as f:
        hist = list(csv.DictReader(f))
    t = np.array([float(r["t"]) for r in rows])
    # the force of the fluid on the cylinder (the region's reaction is the wall's on the fluid)
    cd = np.array([float(r["cylinder.fx"]) for r in rows]) * SCALE
    cl = np.array([float(r["cylinder.fy"]) for r in rows]) * SCALE
    wall = np.array([float(r["wall_s"]) for r in hist])
    return summary, t, cd, cl, wall


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=os.path.join(ROOT, "runs", "results", "shedding"))
    ap.add_argument("--work", help="where the runs go (default: a temporary folder)")
    ap.add_argument("--t-end", type=float, default=10.0)
    ap.add_argument("--reuse", action="store_true",
                    help="take the runs already in --work, run only those missing")
    a = ap.parse_args()
    work = a.work or tempfile.mkdtemp(prefix="shedding-peers-")
    os.makedirs(a.out, exist_ok=True)
    m = meshio.read(MESH)
    npz = os.path.join(work, "cylinder-shedding.npz")
    np.savez(npz, points=m.points, cells=m.get_cells_type("quad9"))
    t0 = a.t_end - 2.0

    runs = []
    plan = [("DOLFINx, Q2-Q1, semi-implicit (first)", "dolfinx", None),
            ("ours, Q2P1, implicit (the scene's Newton policy)", "ours", []),
            ("ours, Q2P1, semi-implicit (convection = \"extrapolated\")", "ours",
             ['fluid.convection="extrapolated"']),
            ("DOLFINx, Q2-Q1, semi-implicit (last)", "dolfinx", None)]
    for k, (label, who, sets) in enumerate(plan):
        print(f"{label}: from rest to t = {a.t_end} ...", flush=True)
        if who == "dolfinx":
            s, t, col = dolfinx(npz, a.t_end, work, str(k), a.reuse)
            cd, cl, wall = col["cd"], col["cl"], col["wall_s"]
            row = {"run": label, "dofs": s["dofs"], "wall_s": s["setup_s"] + s["loop_s"],
                   "newton": s["steps"], "factorizations": s["steps"],
                   "surface": coefficients(t, col["cd_surface"], col["cl_surface"], wall, t0)}
        else:
            s, t, cd, cl, wall = ours(a.t_end, work, str(k), sets, a.reuse)
            row = {"run": label, "dofs": s["dofs"], "wall_s": s["wall_s"],
                   "newton": s["newton_iterations"], "factorizations": s["factorizations"],
                   "assembly_s": s["assembly_s"], "factor_s": s["factor_s"],
                   "solve_s": s["solve_s"]}
        row.update(coefficients(t, cd, cl, wall, t0))
        runs.append(row)
        print(json.dumps(row), flush=True)

    peer = min(r["wall_per_simulated_s"] for r in runs if r["run"].startswith("DOLFINx"))
    lines = ["# Vortex shedding: side by side with DOLFINx", "",
             f"Schäfer-Turek 2D-2 (Re 100) on the 4 090 quad9 cells of "
             f"`runs/meshes/cylinder-shedding.msh`, from rest to t = {a.t_end:g} with dt = {DT}, "
             "BDF2, one run after the other on this machine (DOLFINx first and last). DOLFINx 0.5: "
             "Q2-Q1 Taylor-Hood, convection semi-implicit ((2u^n - u^(n-1)) . grad) u^(n+1), "
             "MUMPS LU every step, one process and thread "
             "(`runs/studies/shedding_dolfinx.py`); ours: Q2P1 (`fluid run "
             "runs/cylinder-shedding-2d.toml`). The window is the developed shedding, "
             f"t in ({t0:g}, {a.t_end:g}]: wall time per simulated second summed over its steps, "
             "and the coefficients in it (published for the periodic state: C_D,max 3.22-3.24, "
             "C_L,max 0.99-1.01, St 0.295-0.305). `per s / DOLFINx` is the wall time per "
             "simulated second over the faster DOLFINx run's. Produced by "
             "`runs/studies/shedding_peers.py`.", "",
             "| run | DOFs | wall [s] | wall per simulated s, window [s] | per s / DOLFINx "
             "| solves or Newton iterations | factorizations | C_D,max | C_L,max | C_L,min | St |",
             "|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in runs:
        lines.append(f"| {r['run']} | {r['dofs']} | {r['wall_s']:.1f} | "
                     f"{r['wall_per_simulated_s']:.1f} | {r['wall_per_simulated_s'] / peer:.2f} | "
                     f"{r['newton']} | {r['factorizations']} | {r['cd_max']:.4f} | "
                     f"{r['cl_max']:.4f} | {r['cl_min']:.4f} | {r['strouhal']:.4f} |")
    lines += ["", "DOLFINx's forces above are the reaction (its step's residual tested with e_i on "
              "the cylinder's velocity nodes, as ours are); the surface integral of its computed "
              "stress gives:", ""]
    for r in runs:
        if "surface" in r:
            c = r["surface"]
            lines.append(f"- {r['run']}: C_D,max {c['cd_max']:.4f}, C_L,max {c['cl_max']:.4f}, "
                         f"C_L,min {c['cl_min']:.4f}, St {c['strouhal']:.4f}")
    json.dump({"t_end": a.t_end, "dt": DT, "window": [t0, a.t_end], "runs": runs},
              open(os.path.join(a.out, "shedding-dolfinx.json"), "w"), indent=1)
    open(os.path.join(a.out, "shedding-dolfinx.md"), "w").write("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
