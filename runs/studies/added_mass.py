#!/usr/bin/env python3
"""The added-mass study of strong (implicit) ALE coupling: coupling iterations per step
against the density ratio rho_s/rho_f for each acceleration, in 2D (runs/fsi-channel-2d.toml
at dt = 0.005) and 3D (runs/fsi-tube-ale.toml at dt = 0.05).

    python3 runs/studies/added_mass.py [--out runs/results/added-mass] [--quick]

Runs `coupler run` (target/release, build it first: cargo build --release) for every
case, writes added-mass.csv (case, density ratio, acceleration, mean and max iterations
per step, wall time per process, or the failure) and one SVG plot per case of the mean
iterations per step against the density ratio (log axes; a diverged run is left out and
named in the CSV). Only the Python standard library is used.
"""
import argparse
import csv
import json
import math
import os
import subprocess
import sys
import tempfile
import time

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
# the binaries: target/release, or the directory FSI_BIN names (a copy, so that a study
# can run on while the tree is rebuilt)
BIN = os.environ.get("FSI_BIN", os.path.join(ROOT, "target", "release"))
COUPLER = os.path.join(BIN, "coupler")

ACCELERATIONS = [
    ("constant 1.0", '{ type = "constant", omega = 1.0 }'),
    ("constant 0.5", '{ type = "constant", omega = 0.5 }'),
    ("aitken", '{ type = "aitken", initial_relaxation = 0.1 }'),
    ("iqn_ils", '{ type = "iqn_ils", initial_relaxation = 0.1 }'),
]

CASES = {
    "channel-2d": (
        "runs/fsi-channel-2d.toml",
        ["scene.t_end=0.05", "scene.steps=10", "solid.material.g=200.0"],
    ),
    "tube-3d": ("runs/fsi-tube-ale.toml", ["scene.steps=10"]),
}


def run(scene, sets, out):
    cmd = [COUPLER, "run", scene, "--out", out]
    for s in sets:
        cmd += ["--set", s]
    start = time.time()
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    wall = time.time() - start
    if p.returncode != 0:
        last = [l for l in p.stderr.splitlines() if l.startswith("coupler:")]
        return None, wall, (last[-1] if last else p.stderr.strip().splitlines()[-1])[:300]
    with open(os.path.join(out, "summary.json")) as f:
        return json.load(f), wall, ""


def svg(path, title, series, xlabel, ylabel):
    """A log-log line plot: series = [(name, [(x, y)])]."""
    w, h, m = 640, 420, 60
    xs = [x for _, pts in series for x, _ in pts]
    ys = [y for _, pts in series for _, y in pts]
    if not xs:
        return
    lx0, lx1 = math.log10(min(xs)), math.log10(max(xs))
    ly0, ly1 = 0.0, math.log10(max(ys) * 1.5)
    if lx1 == lx0:
        lx1 = lx0 + 1
    px = lambda x: m + (math.log10(x) - lx0) / (lx1 - lx0) * (w - 2 * m)
    py = lambda y: h - m - (math.log10(y) - ly0) / (ly1 - ly0) * (h - 2 * m)
    colours = ["#d62728", "#ff7f0e", "#1f77b4", "#2ca02c", "#9467bd"]
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12">',
           f'<rect width="{w}" height="{h}" fill="white"/>',
           f'<text x="{w/2}" y="20" text-anchor="middle" font-size="14">{title}</text>',
           f'<line x1="{m}" y1="{h-m}" x2="{w-m}" y2="{h-m}" stroke="black"/>',
           f'<line x1="{m}" y1="{m}" x2="{m}" y2="{h-m}" stroke="black"/>',
           f'<text x="{w/2}" y="{h-15}" text-anchor="middle">{xlabel}</text>',
           f'<text x="15" y="{h/2}" text-anchor="middle" transform="rotate(-90 15 {h/2})">{ylabel}</text>']
    for x in sorted(set(xs)):
        out.append(f'<text x="{px(x):.1f}" y="{h-m+15}" text-anchor="middle">{x:g}</text>')
    for y in [1, 2, 5, 10, 20, 50, 100, 200]:
        if math.log10(y) <= ly1:
            out.append(f'<text x="{m-5}" y="{py(y)+4:.1f}" text-anchor="end">{y}</text>')
            out.append(f'<line x1="{m}" y1="{py(y):.1f}" x2="{w-m}" y2="{py(y):.1f}" stroke="#ddd"/>')
    for i, (name, pts) in enumerate(series):
        c = colours[i % len(colours)]
        pts = sorted(pts)
        if len(pts) > 1:
            d = " ".join(f"{px(x):.1f},{py(y):.1f}" for x, y in pts)
            out.append(f'<polyline points="{d}" fill="none" stroke="{c}" stroke-width="2"/>')
        for x, y in pts:
            out.append(f'<circle cx="{px(x):.1f}" cy="{py(y):.1f}" r="3" fill="{c}"/>')
        out.append(f'<text x="{w-m-120}" y="{m+15*i}" fill="{c}">{name}</text>')
    out.append("</svg>")
    with open(path, "w") as f:
        f.write("\n".join(out))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.path.join(ROOT, "runs", "results", "added-mass"))
    ap.add_argument("--quick", action="store_true", help="the 2D case only")
    ap.add_argument("--ratios", default="10,3,1,0.3,0.1")
    ap.add_argument("--case", choices=sorted(CASES), help="one case only")
    a = ap.parse_args()
    if not os.path.exists(COUPLER):
        sys.exit(f"{COUPLER} not built: cargo build --release")
    os.makedirs(a.out, exist_ok=True)
    ratios = [float(r) for r in a.ratios.split(",")]
    rows = []
    work = tempfile.mkdtemp(prefix="added-mass-")
    for case, (scene, base) in CASES.items():
        if (a.quick and case != "channel-2d") or (a.case and case != a.case):
            continue
        series = []
        for name, acc in ACCELERATIONS:
            pts = []
            for r in ratios:
                out = os.path.join(work, f"{case}-{name.replace(' ', '-')}-{r:g}")
                sets = base + [f"solid.density={r}", f"coupling.acceleration={acc}"]
                s, wall, err = run(scene, sets, out)
                row = {"case": case, "density_ratio": r, "acceleration": name, "wall_s": f"{wall:.2f}"}
                if s is None:
                    row["failure"] = err
                else:
                    i = s["interface"]
                    row.update(
                        iterations_mean=i["iterations_mean"],
                        iterations_max=i["iterations_max"],
                        coupling_iterations=i["coupling_iterations"],
                        fluid_s=f'{i["solve_s"]["fluid"]:.2f}',
                        solid_s=f'{i["solve_s"]["solid"]:.2f}',
                        grid_s=f'{i["solve_s"]["grid"]:.2f}',
                        exchange_s=f'{s["exchange_s"]:.3f}',
                    )
                    pts.append((r, i["iterations_mean"]))
                rows.append(row)
                print(case, name, r, row.get("iterations_mean", row.get("failure")), flush=True)
            series.append((name, pts))
        svg(os.path.join(a.out, f"{case}.svg"), f"added mass: {case}", series,
            "rho_s / rho_f", "coupling iterations per step (mean)")
    keys = ["case", "density_ratio", "acceleration", "iterations_mean", "iterations_max",
            "coupling_iterations", "wall_s", "fluid_s", "solid_s", "grid_s", "exchange_s", "failure"]
    name = "added-mass.csv" if not a.case else f"added-mass-{a.case}.csv"
    with open(os.path.join(a.out, name), "w", newline="") as f:
        wr = csv.DictWriter(f, fieldnames=keys)
        wr.writeheader()
        for r in rows:
            wr.writerow(r)
    print(f"wrote {a.out}/{name} (runs in {work})")


if __name__ == "__main__":
    main()
