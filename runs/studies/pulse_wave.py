#!/usr/bin/env python3
"""A pressure pulse along the elastic tube (runs/fsi-tube-pulse.toml): wave speed from
arrival times against Moens-Korteweg with the thick-wall correction, the reflection at
the closed end, and the volume balance on the moving mesh; error against run time under
refinement along the tube.

    python3 runs/studies/pulse_wave.py [--levels 5,10,20,20:0.025] [--length 10]
                 [--dt 0.05] [--t-end 3.5] [--runs DIR] [--out runs/results/pulse-wave]
    python3 runs/studies/pulse_wave.py --analyse DIR     # a finished run's output

Level n[:dt]: the scene's tube shortened to --length (default 10, the test's; the
scene's is 30) on lumen cells [2, 2, n] (wall [2, 4, n]), time step dt (default --dt),
probes on the axis at 0, L/4, L/2, 3L/4, L. From DIR/fluid/probes.csv and DIR/fluid/boundaries.csv:

  - c_front: least-squares slope of z against the time the front passes half the
    inlet's peak at the inner probes; c_foot: a tenth of it; c_peak: the time of the
    incident peak (parabolic interpolation of the samples around the maximum);
  - the theory: c0^2 = G (b^2 - a^2) / (rho b^2) (the massless, inviscid, long-wave
    limit for the incompressible tube in plane strain; c0 = 5.528);
  - reflection: the peak at the closed end over the incident peak at 3L/4 (2 for a rigid
    closed end), and the speed of the reflected wave (its peak times against the
    distance travelled 2 L - z);
  - mass: max over steps of |flow(inlet) + flow(wall) + flow(outlet)| (the discrete
    incompressibility on the moving mesh, relative to the largest inflow) and of
    |dV/dt - flow(wall)| with dV/dt the BDF2 derivative of the domain's volume (the
    geometric conservation on the coupled moving mesh, relative to the largest wall
    flow).

Writes pulse-wave.csv, pulse-wave.svg (the probe pressures against time, finest
level) and pulse-wave-error.svg (|c / c0 - 1| against wall time).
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

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from added_mass import ROOT, COUPLER  # noqa: E402
from refine_ale import loglog  # noqa: E402

G, A, H, RHO, T0 = 100.0, 1.0, 0.2, 1.0, 1.0
L = 30.0
B = A + H
C0 = math.sqrt(G * (B * B - A * A) / (RHO * B * B))
C_THIN = math.sqrt(3 * G * H / (2 * RHO * A))


def table(path):
    with open(path) as f:
        rows = list(csv.reader(f))
    head = rows[0]
    cols = {h: [float(r[i]) for r in rows[1:]] for i, h in enumerate(head)}
    return cols


def peaks(t, p, floor):
    """Local maxima above `floor`: (time, value) by a parabola through 3 samples."""
    out = []
    for i in range(1, len(p) - 1):
        if p[i] >= p[i - 1] and p[i] > p[i + 1] and p[i] > floor:
            a, b, c = p[i - 1], p[i], p[i + 1]
            d = a - 2 * b + c
            s = 0.5 * (a - c) / d if d != 0 else 0.0
            dt = t[i + 1] - t[i]
            out.append((t[i] + s * dt, b - 0.25 * (a - c) * s))
    return out


def front(t, p, level):
    for i in range(1, len(p)):
        if p[i] >= level > p[i - 1]:
            return t[i - 1] + (level - p[i - 1]) / (p[i] - p[i - 1]) * (t[i] - t[i - 1])
    return float("nan")


def slope(xs, ys):
    n = len(xs)
    mx, my = sum(xs) / n, sum(ys) / n
    return sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sum((x - mx) ** 2 for x in xs)


def analyse(out):
    pr = table(os.path.join(out, "fluid", "probes.csv"))
    bd = table(os.path.join(out, "fluid", "boundaries.csv"))
    t = pr["t"]
    n = len([k for k in pr if k.endswith(".p")])
    zs = [pr[f"{i}.z"][0] for i in range(n)]
    length = zs[-1]
    p = [pr[f"{i}.p"] for i in range(n)]
    amp = max(p[0])
    first, second = [], []
    for i in range(n):
        pk = peaks(t, p[i], 0.3 * amp)
        first.append(pk[0] if pk else (float("nan"), float("nan")))
        second.append(pk[1] if len(pk) > 1 else (float("nan"), float("nan")))
    inner = list(range(1, n - 1))
    c_peak = slope([first[i][0] for i in inner], [zs[i] for i in inner])
    fronts = [front(t, p[i], 0.5 * amp) for i in inner]
    c_front = slope(fronts, [zs[i] for i in inner])
    feet = [front(t, p[i], 0.1 * amp) for i in inner]
    c_foot = slope(feet, [zs[i] for i in inner])
    back = [i for i in inner if not math.isnan(second[i][0])]
    c_back = slope([second[i][0] for i in back], [2 * length - zs[i] for i in back]) if len(back) > 1 else float("nan")
    # incompressibility and volume on the moving mesh
    flow_in, flow_wall, flow_out = bd["inlet.flow"], bd["wall.flow"], bd["outlet.flow"]
    closure = max(abs(a + b + c) for a, b, c in zip(flow_in, flow_wall, flow_out))
    vol, tb = bd["volume"], bd["t"]
    dt = tb[1] - tb[0]
    # the volume gained (BDF2's rate; the rows start at step 1) against the inflow
    gain = max(abs((3 * vol[k] - 4 * vol[k - 1] + vol[k - 2]) / (2 * dt) + flow_in[k] + flow_out[k])
               for k in range(2, len(vol)))
    scale_in = max(abs(v) for v in flow_in)
    return {
        "c0": C0, "c_peak": c_peak, "c_front": c_front, "c_foot": c_foot, "c_reflected": c_back,
        "c_peak_error": c_peak / C0 - 1, "c_front_error": c_front / C0 - 1,
        "c_foot_error": c_foot / C0 - 1,
        "incident_peak": first[n - 2][1], "closed_end_peak": first[n - 1][1],
        "reflection": first[n - 1][1] / first[n - 2][1],
        "mass_closure": closure / scale_in, "mass_balance": gain / scale_in,
        "series": (t, zs, p),
    }


def lines(path, title, t, series, ylabel):
    w, h, m = 720, 420, 60
    ys = [y for _, v in series for y in v]
    y0, y1 = min(ys), max(ys)
    px = lambda x: m + (x - t[0]) / (t[-1] - t[0]) * (w - 2 * m)
    py = lambda y: h - m - (y - y0) / (y1 - y0) * (h - 2 * m)
    out = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{w}" height="{h}" font-family="sans-serif" font-size="12">',
           f'<rect width="{w}" height="{h}" fill="white"/>',
           f'<text x="{w/2}" y="20" text-anchor="middle" font-size="14">{title}</text>',
           f'<line x1="{m}" y1="{h-m}" x2="{w-m}" y2="{h-m}" stroke="black"/>',
           f'<line x1="{m}" y1="{m}" x2="{m}" y2="{h-m}" stroke="black"/>',
           f'<text x="{w/2}" y="{h-20}" text-anchor="middle">t</text>',
           f'<text x="15" y="{h/2}" text-anchor="middle" transform="rotate(-90 15 {h/2})">{ylabel}</text>']
    for k in range(0, int(t[-1]) + 1, 2):
        out.append(f'<text x="{px(k):.1f}" y="{h-m+15}" text-anchor="middle">{k}</text>')
    for v in (y0, 0.0, y1):
        out.append(f'<text x="{m-5}" y="{py(v)+4:.1f}" text-anchor="end">{v:.2f}</text>')
    colours = ["#000000", "#1f77b4", "#ff7f0e", "#2ca02c", "#d62728", "#9467bd", "#8c564b"]
    for i, (name, v) in enumerate(series):
        d = " ".join(f"{px(x):.1f},{py(y):.1f}" for x, y in zip(t, v))
        c = colours[i % len(colours)]
        out.append(f'<polyline points="{d}" fill="none" stroke="{c}" stroke-width="1.5"/>')
        out.append(f'<text x="{w-m-60}" y="{m+14*i}" fill="{c}">{name}</text>')
    out.append("</svg>")
    with open(path, "w") as f:
        f.write("\n".join(out))


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.path.join(ROOT, "runs", "results", "pulse-wave"))
    ap.add_argument("--levels", default="5,10,20,20:0.025",
                    help="cells along the tube, each optionally with its own time step (n:dt)")
    ap.add_argument("--runs", help="the runs' directory (runs found there are not repeated)")
    ap.add_argument("--length", type=float, default=10.0, help="tube length (the scene's is 30)")
    ap.add_argument("--dt", type=float, default=0.05)
    ap.add_argument("--t-end", type=float, default=3.5)
    ap.add_argument("--analyse", help="analyse a finished run's output directory")
    a = ap.parse_args()
    if a.analyse:
        r = analyse(a.analyse)
        r.pop("series")
        print(json.dumps(r, indent=1))
        return
    os.makedirs(a.out, exist_ok=True)
    work = a.runs or tempfile.mkdtemp(prefix="pulse-wave-")
    rows, finest = [], None
    length = a.length
    probes = ", ".join(f"[0.0, 0.0, {length * k / 4}]" for k in range(5))
    for level in a.levels.split(","):
        n, dt = (int(level.split(":")[0]), float(level.split(":")[1]) if ":" in level else a.dt)
        out = os.path.join(work, f"L{length:g}-t{a.t_end:g}-n{n}-dt{dt:g}")
        steps = round(a.t_end / dt)
        cmd = [COUPLER, "run", "runs/fsi-tube-pulse.toml", "--out", out,
               "--set", f"fluid.mesh.cells=[2, 2, {n}]", "--set", f"solid.mesh.cells=[2, 4, {n}]",
               "--set", f"fluid.mesh.length={length}", "--set", f"solid.mesh.length={length}",
               "--set", f"scene.t_end={a.t_end}", "--set", f"scene.steps={steps}",
               "--set", f"fluid.history.probes=[{probes}]"]
        start = time.time()
        if not os.path.exists(os.path.join(out, "summary.json")):
            p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
            if p.returncode != 0:
                sys.exit(f"n = {n}: {p.stderr.strip().splitlines()[-1]}")
        with open(os.path.join(out, "summary.json")) as f:
            s = json.load(f)
        r = analyse(out)
        finest = r.pop("series")
        i, pr = s["interface"], s["processes"]
        rows.append({
            "length": length, "cells_along": n, "dt": dt, "steps": steps,
            "fluid_dofs": pr["fluid"]["summary"]["dofs"], "solid_dofs": pr["solid"]["summary"]["dofs"],
            "iterations_mean": round(i["iterations_mean"], 2), "iterations_max": i["iterations_max"],
            "wall_s": round(s["wall_s"], 1), "fluid_s": round(i["solve_s"]["fluid"], 1),
            "solid_s": round(i["solve_s"]["solid"], 1), "grid_s": round(i["solve_s"]["grid"], 1),
            **{key: (float(f"{v:.5g}") if isinstance(v, float) else v) for key, v in r.items()},
        })
        print(rows[-1], flush=True)
    with open(os.path.join(a.out, "pulse-wave.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    t, zs, p = finest
    lines(os.path.join(a.out, "pulse-wave.svg"),
          f"pressure on the axis (c0 = {C0:.3f}; closed end at z = {length:g})", t,
          [(f"z = {z:g}", v) for z, v in zip(zs, p)], "p")
    loglog(os.path.join(a.out, "pulse-wave-error.svg"), "pulse wave speed against Moens-Korteweg (thick wall)",
           [("|c_peak / c0 - 1|", [(r["wall_s"], abs(r["c_peak_error"])) for r in rows]),
            ("|c_front / c0 - 1|", [(r["wall_s"], abs(r["c_front_error"])) for r in rows])],
           ylabel="relative deviation from c0")
    print(f"wrote {a.out}/pulse-wave.csv (runs in {work})")


if __name__ == "__main__":
    main()
