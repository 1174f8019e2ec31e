#!/usr/bin/env python3
"""Error against run time of the two-way ALE channel (runs/fsi-channel-2d.toml) under
mesh refinement: the fluid's cells [10k, 2k] and the wall's [10k, k] for k = 1, 2, 4, 8
(conforming), the same 10 steps of 0.05. No exact solution exists: the error of the
wall's largest displacement at t_end and of the peak wall force is taken against the
finest run (k = 8), so the finest row has none.

    python3 runs/studies/refine_ale.py [--out runs/results/refine-ale] [--levels 1,2,4,8]

Writes refine-ale.csv (DOFs of fluid, solid and grid, coupling iterations, wall time
and each process's solve time, exchange time, the two quantities and their errors) and
refine-ale.svg (error against wall time, log-log). Standard library only; needs
target/release (cargo build --release).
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
from added_mass import ROOT, COUPLER, svg  # noqa: E402


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.path.join(ROOT, "runs", "results", "refine-ale"))
    ap.add_argument("--levels", default="1,2,4,8")
    a = ap.parse_args()
    if not os.path.exists(COUPLER):
        sys.exit(f"{COUPLER} not built: cargo build --release")
    os.makedirs(a.out, exist_ok=True)
    work = tempfile.mkdtemp(prefix="refine-ale-")
    rows = []
    for k in [int(v) for v in a.levels.split(",")]:
        out = os.path.join(work, f"k{k}")
        sets = [f"fluid.mesh.cells=[{10 * k}, {2 * k}]", f"solid.mesh.cells=[{10 * k}, {k}]"]
        cmd = [COUPLER, "run", "runs/fsi-channel-2d.toml", "--out", out]
        for s in sets:
            cmd += ["--set", s]
        p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
        if p.returncode != 0:
            sys.exit(f"k = {k}: {p.stderr.strip().splitlines()[-1]}")
        with open(os.path.join(out, "summary.json")) as f:
            s = json.load(f)
        i, pr = s["interface"], s["processes"]
        force = i["peak_wall_force"]
        rows.append({
            "k": k,
            "fluid_dofs": pr["fluid"]["summary"]["dofs"],
            "solid_dofs": pr["solid"]["summary"]["dofs"],
            "grid_nodes": pr["grid"]["summary"]["nodes"],
            "interface_nodes": i["nodes"],
            "coupling_iterations": i["coupling_iterations"],
            "iterations_mean": i["iterations_mean"],
            "wall_s": round(s["wall_s"], 3),
            "fluid_s": round(i["solve_s"]["fluid"], 3),
            "solid_s": round(i["solve_s"]["solid"], 3),
            "grid_s": round(i["solve_s"]["grid"], 3),
            "exchange_s": round(s["exchange_s"], 4),
            "max_displacement": pr["solid"]["summary"]["max_displacement"],
            "peak_wall_force_y": force[1],
        })
        print(rows[-1], flush=True)
    ref = rows[-1]
    for r in rows[:-1]:
        r["displacement_error"] = abs(r["max_displacement"] - ref["max_displacement"]) / abs(ref["max_displacement"])
        r["force_error"] = abs(r["peak_wall_force_y"] - ref["peak_wall_force_y"]) / abs(ref["peak_wall_force_y"])
    keys = [k for k in rows[-1].keys()] + ["displacement_error", "force_error"]
    with open(os.path.join(a.out, "refine-ale.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow(r)
    pts_d = [(r["wall_s"], r["displacement_error"]) for r in rows[:-1] if r["displacement_error"] > 0]
    pts_f = [(r["wall_s"], r["force_error"]) for r in rows[:-1] if r["force_error"] > 0]
    loglog(os.path.join(a.out, "refine-ale.svg"), "two-way channel: error against run time",
           [("max wall displacement", pts_d), ("peak wall force", pts_f)])
    print(f"wrote {a.out}/refine-ale.csv (runs in {work})")


def loglog(path, title, series, ylabel="relative error against the finest mesh"):
    """Error (log) against wall time (log)."""
    w, h, m = 640, 420, 70
    xs = [x for _, p in series for x, _ in p]
    ys = [y for _, p in series for _, y in p]
    if not xs:
        return
    lx0, lx1 = math.log10(min(xs)) - 0.1, math.log10(max(xs)) + 0.1
    ly0, ly1 = math.floor(math.log10(min(ys))), math.ceil(math.log10(max(ys)))
    if ly1 == ly0:
        ly1 += 1
    px = lambda x: m + (math.log10(x) - lx0) / (lx1 - lx0) * (w - 2 * m)
    py = lambda y: h - m - (math.log10(y) - ly0) / (ly1 - ly0) * (h - 2 * m)
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12">',
           f'<rect width="{w}" height="{h}" fill="white"/>',
           f'<text x="{w/2}" y="20" text-anchor="middle" font-size="14">{title}</text>',
           f'<line x1="{m}" y1="{h-m}" x2="{w-m}" y2="{h-m}" stroke="black"/>',
           f'<line x1="{m}" y1="{m}" x2="{m}" y2="{h-m}" stroke="black"/>',
           f'<text x="{w/2}" y="{h-20}" text-anchor="middle">wall time [s]</text>',
           f'<text x="15" y="{h/2}" text-anchor="middle" transform="rotate(-90 15 {h/2})">{ylabel}</text>']
    for e in range(int(ly0), int(ly1) + 1):
        out.append(f'<text x="{m-5}" y="{py(10**e)+4:.1f}" text-anchor="end">1e{e}</text>')
    for x in xs:
        out.append(f'<text x="{px(x):.1f}" y="{h-m+15}" text-anchor="middle">{x:.2g}</text>')
    for i, (name, pts) in enumerate(series):
        c = ["#1f77b4", "#d62728"][i % 2]
        d = " ".join(f"{px(x):.1f},{py(y):.1f}" for x, y in sorted(pts))
        out.append(f'<polyline points="{d}" fill="none" stroke="{c}" stroke-width="2"/>')
        out.append(f'<text x="{w-m-150}" y="{m+15*i}" fill="{c}">{name}</text>')
    out.append("</svg>")
    with open(path, "w") as f:
        f.write("\n".join(out))


if __name__ == "__main__":
    main()
