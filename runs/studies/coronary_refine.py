#!/usr/bin/env python3
"""Section 5.2 under refinement: runs/studies/coronary.py at three meshes of the bend
(lumen core/outer/axial cells [1, 1, 8], [2, 1, 12] (the scene's), [2, 2, 16]; the wall
on the same interface nodes), rigid and compliant, and the difference of each level's
peak-systole quantities from the finest's against wall time.

    .venv/bin/python runs/studies/coronary_refine.py [--out runs/results/coronary]

Quantities (coronary.csv of each level): the mean and peak wall shear stress (rigid and
compliant), the rigid-compliant WSS difference, the wall's largest radial motion at
mid-bend (outer side, top); the DOFs of fluid and solid, the coupling iterations, the
wall time of each run and the compliant run's time per process (fluid, solid, grid) and
exchange share. Writes refinement.csv and refinement.svg.
"""
import argparse
import csv
import os
import subprocess
import sys

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from coronary import write_rows  # noqa: E402
from refine_ale import loglog  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
LEVELS = [("coarse", [1, 1, 8], [2, 2, 8]), ("base", [2, 1, 12], [2, 4, 12]), ("fine", [2, 2, 16], [2, 4, 16])]
KEYS = ["wss_mean", "wss_max", "wss_rel_difference", "wall_radial_outer_um_max", "wall_radial_top_um_max"]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.path.join(ROOT, "runs", "results", "coronary"))
    ap.add_argument("--runs", default="/tmp/coronary-refine")
    a = ap.parse_args()
    results = {}
    for name, fluid, solid in LEVELS:
        out = os.path.join(a.runs, f"{name}-out")
        runs = "/tmp/coronary-runs" if name == "base" else os.path.join(a.runs, name)
        cmd = [sys.executable, os.path.join(ROOT, "runs", "studies", "coronary.py"), "--runs", runs, "--out", out,
               "--set", f"fluid.mesh.cells={fluid}", "--set", f"solid.mesh.cells={solid}"]
        p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
        if p.returncode != 0:
            sys.exit(f"{name}: {p.stderr.strip()[-500:]}")
        with open(os.path.join(out, "coronary.csv")) as f:
            rows = {r["run"]: r for r in csv.DictReader(f)}
        results[name] = rows
        print(name, {k: rows["compliant"].get(k) for k in ["fluid_dofs", "wall_s"] + KEYS}, flush=True)
    fine = results["fine"]
    table = []
    for name, fluid, solid in LEVELS:
        rows = results[name]
        row = {"level": name, "fluid_cells": str(fluid), "solid_cells": str(solid),
               "fluid_dofs": rows["compliant"]["fluid_dofs"],
               "rigid_wall_s": rows["rigid"]["wall_s"], "compliant_wall_s": rows["compliant"]["wall_s"],
               "iterations_mean": rows["compliant"].get("iterations_mean"),
               "solid_dofs": rows["compliant"].get("solid_dofs"),
               "compliant_fluid_s": rows["compliant"].get("fluid_s"),
               "compliant_solid_s": rows["compliant"].get("solid_s"),
               "compliant_grid_s": rows["compliant"].get("grid_s"),
               "compliant_exchange_share": rows["compliant"].get("exchange_share")}
        for run in ("rigid", "compliant"):
            for k in KEYS:
                v = rows[run].get(k)
                if v in (None, ""):
                    continue
                row[f"{run}_{k}"] = v
                f = float(fine[run][k])
                if name != "fine":
                    row[f"{run}_{k}_rel_to_fine"] = f"{abs(float(v) - f) / abs(f):.3e}"
        table.append(row)
    write_rows(os.path.join(a.out, "refinement.csv"), table)
    series = []
    for run, k in (("compliant", "wss_mean"), ("rigid", "wss_mean"), ("compliant", "wall_radial_outer_um_max")):
        pts = [(float(r[f"{run}_wall_s"]), float(r[f"{run}_{k}_rel_to_fine"]))
               for r in table if f"{run}_{k}_rel_to_fine" in r]
        series.append((f"{run} {k}", pts))
    loglog(os.path.join(a.out, "refinement.svg"), "coronary bend: difference from the finest mesh",
           series, ylabel="relative difference from the finest mesh")
    print(f"wrote {a.out}/refinement.csv")


if __name__ == "__main__":
    main()
