#!/usr/bin/env python3
"""The Krylov multiplier solve against the dense one as the interface grows: a fixed
plate of N straight segments along a channel (runs/fd-closed-valve-2d.toml with the
valve replaced: y = 0.55, from x = 0.01 to 3.99 on 8 quadrilaterals across, or from
0.5 to 3.5 where the mesh has fewer than 1000 cells along), two steps of 0.05 from
rest, once with coupling.multiplier_solve = "dense" (up to the fluid's dense limit of
4000 multiplier unknowns) and once "krylov". Prints and writes the table of
multipliers, fluid DOFs, Newton and GMRES iterations, the fluid's factorization and
solve time, the multiplier-solve time (Krylov: with the processes' answers to its
requests), the wall time and the largest difference of the converged outflow between
the two.

    .venv/bin/python runs/studies/fd_krylov.py [--out runs/results/fd-krylov] [--segments 60 240 1999 2001]
"""
import argparse
import csv
import json
import os
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from added_mass import ROOT, COUPLER  # noqa: E402

SCENE = os.path.join(ROOT, "runs", "fd-closed-valve-2d.toml")


def run(n, solve, out):
    along = min(1000, 4 * n // 3)
    x0, x1 = (0.01, 3.99) if along == 1000 else (0.5, 3.5)
    pts = ", ".join(f"[{x0 + (x1 - x0) * i / n!r}, 0.55]" for i in range(n + 1))
    d = os.path.join(out, f"run-{solve}-{n}")
    args = [COUPLER, "run", SCENE, "--out", d,
            "--set", f'coupling.multiplier_solve="{solve}"',
            "--set", f"fluid.mesh.cells=[{along}, {10 if along < 1000 else 8}]",
            "--set", f'valve.shape={{ type = "polyline", points = [{pts}] }}',
            "--set", "scene.steps=2", "--set", "scene.t_end=0.1",
            "--set", "valve.output.interval=0", "--set", "fluid.output.interval=0"]
    p = subprocess.run(args, capture_output=True, text=True)
    if p.returncode != 0:
        return {"error": p.stderr.strip().splitlines()[-1]}
    s = json.load(open(os.path.join(d, "summary.json")))
    with open(os.path.join(d, "fluid", "boundaries.csv")) as f:
        flow = [float(r["outlet.flow"]) for r in csv.DictReader(f)]
    i, f = s["interface"], s["processes"]["fluid"]["summary"]
    return {
        "multipliers": i["multipliers"], "dofs": f["dofs"],
        "newton": i["newton_iterations"], "gmres": i["krylov_iterations"],
        "factor_s": f["factor_s"], "solve_s": f["solve_s"],
        "multiplier_s": i["multiplier_solve_s"], "wall_s": s["wall_s"],
        "exchange_s": s["exchange_s"], "flow": flow,
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=os.path.join(ROOT, "runs", "results", "fd-krylov"))
    ap.add_argument("--segments", type=int, nargs="+", default=[60, 240, 1999, 2001])
    ap.add_argument("--work", help="where the runs go (default: a temporary folder)")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    work = a.work or tempfile.mkdtemp(prefix="fd-krylov-")
    rows = []
    for n in a.segments:
        res = {s: run(n, s, work) for s in ("dense", "krylov")}
        rows.append((n, res))
        print(n, json.dumps(res), flush=True)
    lines = [
        "# The Krylov multiplier solve against the dense one (a fixed plate along a channel, 2 steps)",
        "",
        "`.venv/bin/python runs/studies/fd_krylov.py` (dev or release binaries as `FSI_BIN` names; this table: dev build, the other core busy).",
        "",
        "| segments | multipliers | fluid DOFs | solve | Newton | GMRES per step | factor [s] | fluid solves [s] | multiplier solve [s] | wall [s] | exchange [s] | outflow vs dense |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for n, res in rows:
        d = res["dense"]
        for solve, r in res.items():
            if "error" in r:
                lines.append(f"| {n} | {2 * n} | | {solve} | refused: {r['error'][:160]} | | | | | | | |")
                continue
            diff = ""
            if solve == "krylov" and "error" not in d:
                diff = f"{max(abs(x - y) / abs(y) for x, y in zip(r['flow'], d['flow'])):.1e}"
            lines.append(
                f"| {n} | {r['multipliers']} | {r['dofs']} | {solve} | {sum(r['newton'])} | "
                f"{', '.join(map(str, r['gmres'])) if solve == 'krylov' else ''} | {r['factor_s']:.2f} | "
                f"{r['solve_s']:.2f} | {r['multiplier_s']:.2f} | {r['wall_s']:.2f} | {r['exchange_s']:.2f} | {diff} |")
    text = "\n".join(lines) + "\n"
    open(os.path.join(a.out, "fd-krylov.md"), "w").write(text)
    json.dump({str(n): r for n, r in rows}, open(os.path.join(a.out, "fd-krylov.json"), "w"), indent=1)
    print(text)


if __name__ == "__main__":
    main()
