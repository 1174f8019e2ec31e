#!/usr/bin/env python3
"""The 2D compliant-channel cases under refinement: error against run time.

    .venv/bin/python runs/studies/channel_2d.py [--out runs/results/channel-2d]
        [--steady 16,32,64,128] [--pulse 60,120,240] [--pulse-dt 0.1]

* steady (runs/fsi-channel-steady-2d.toml): fluid cells [n, n/8] (at least 2 across), the
  wall layer [n, 2]; the error is the test's, the largest |u_y - u_y,ODE| over
  2 <= x <= 14 relative to the ODE's inlet displacement, with the lubrication ODE
  dp/dx = -3 mu q / h(p)^3 and the layer's exact uniaxial-strain law h(p).
* pulse (runs/fsi-channel-pulse-2d.toml): fluid cells [n, 4] along the 30-long channel,
  wall [n, 1], time step --pulse-dt (and half of it at the finest level; up to 200
  coupling iterations a step: the coarsest mesh needs more than the scene's 60); the error is
  the front speed's (half the inlet peak, fitted over x = 7.5, 15, 22.5) relative to
  linear inviscid theory with the channel's dispersion tanh(kh)/(kh) and the wall's
  mass (a Fourier series of the inlet pulse, each frequency at its k(omega)).

Runs `coupler run` (target/release, or FSI_BIN), reads the converged interface from the
log (the official `mcap` reader) or the probes, writes channel-2d.csv and one SVG per
case (error against wall time). numpy and mcap from the workspace .venv.
"""
import argparse
import csv
import json
import math
import os
import subprocess
import sys
import tempfile

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from added_mass import ROOT, COUPLER  # noqa: E402
from refine_ale import loglog  # noqa: E402
from tube_ode import solid_interface  # noqa: E402

MU_S, LAMBDA_S, MU, L_STEADY = 40.0, 80.0, 1.0, 16.0


def half_width(p):
    """h(p) = 1 + (1 - s): (mu/s)(s^2 - 1) + lambda ln(s)/s = -p (thickness 1)."""
    lo, hi = 1e-3, 10.0
    for _ in range(200):
        m = (lo + hi) / 2
        f = MU_S / m * (m * m - 1) + LAMBDA_S * math.log(m) / m + p
        lo, hi = (lo, m) if f > 0 else (m, hi)
    return 1 + (1 - (lo + hi) / 2)


def wall(log):
    """The solid's exchange nodes (x) and their converged y-displacement."""
    coords, disp = solid_interface(log)
    return sorted((coords[3 * i], disp[3 * i + 1]) for i in range(len(coords) // 3))


def steady_deviation(nodes):
    h_in = 1 + nodes[0][1]
    q = h_in - h_in ** 3 / 3
    n = 800
    dx = -L_STEADY / n
    f = lambda p: -3 * MU * q / half_width(p) ** 3
    ps, p = [0.0], 0.0
    for _ in range(n):
        k1 = f(p); k2 = f(p + dx / 2 * k1); k3 = f(p + dx / 2 * k2); k4 = f(p + dx * k3)
        p += dx / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        ps.append(p)
    p_at = lambda x: ps[min(round((L_STEADY - x) / -dx), n)]
    scale = half_width(p_at(0.0)) - 1
    worst = max(abs(u - (half_width(p_at(x)) - 1)) for x, u in nodes if 2 <= x <= L_STEADY - 2)
    return worst / scale


def dispersive_speed(xs, level, amplitude=0.05, period=3.0, h=1.0, rho=1.0, k_wall=20.0, m_wall=0.2):
    """The front speed of linear inviscid theory (see the module doc)."""
    n, dt = 2 ** 14, 0.01
    t = np.arange(n) * dt
    p0 = np.where(t < period, amplitude * np.sin(np.pi * t / period), 0.0)
    spec = np.fft.rfft(p0)
    w = 2 * np.pi * np.fft.rfftfreq(n, dt)
    c0 = math.sqrt(k_wall * h / rho)
    ks = np.zeros_like(w)
    keep = m_wall * w ** 2 < 0.8 * k_wall
    for i in np.nonzero(keep)[0][1:]:
        k, e = w[i] / c0, k_wall - m_wall * w[i] ** 2
        for _ in range(50):
            th = math.tanh(k * h)
            k -= (k * th * e / rho - w[i] ** 2) / ((th + k * h / math.cosh(k * h) ** 2) * e / rho)
        ks[i] = k
    fronts = []
    for x in xs:
        px = np.fft.irfft(np.where(keep, spec * np.exp(-1j * ks * x), 0.0), n)
        j = int(np.argmax(px >= level))
        fronts.append(t[j - 1] + (level - px[j - 1]) / (px[j] - px[j - 1]) * dt)
    return float(np.polyfit(fronts, xs, 1)[0])


def pulse_front(probes):
    with open(probes) as f:
        rows = list(csv.DictReader(f))
    t = [float(r["t"]) for r in rows]
    p = [[float(r[f"{i}.p"]) for r in rows] for i in range(5)]
    level = 0.5 * max(p[0])
    fronts = []
    for i in (1, 2, 3):
        k = next(k for k in range(1, len(t)) if p[i][k] >= level > p[i][k - 1])
        fronts.append(t[k - 1] + (level - p[i][k - 1]) / (p[i][k] - p[i][k - 1]) * (t[k] - t[k - 1]))
    c = float(np.polyfit(fronts, [7.5, 15.0, 22.5], 1)[0])
    incident = sum(max(p[i]) for i in (1, 2, 3)) / 3
    return c, level, max(p[4]) / incident


def run(scene, sets, out):
    cmd = [COUPLER, "run", scene, "--out", out]
    for s in sets:
        cmd += ["--set", s]
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"{scene} {sets}: {p.stderr.strip().splitlines()[-1]}")
    with open(os.path.join(out, "summary.json")) as f:
        return json.load(f)


def common(s):
    i, pr = s["interface"], s["processes"]
    return {
        "fluid_dofs": pr["fluid"]["summary"]["dofs"], "solid_dofs": pr["solid"]["summary"]["dofs"],
        "iterations_mean": round(i["iterations_mean"], 2), "wall_s": round(s["wall_s"], 2),
        "fluid_s": round(i["solve_s"]["fluid"], 2), "solid_s": round(i["solve_s"]["solid"], 2),
        "grid_s": round(i["solve_s"]["grid"], 3), "exchange_share": round(s["exchange_share"], 4),
    }


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.path.join(ROOT, "runs", "results", "channel-2d"))
    ap.add_argument("--steady", default="16,32,64,128")
    ap.add_argument("--pulse", default="60,120,240")
    ap.add_argument("--pulse-dt", type=float, default=0.1)
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    work = tempfile.mkdtemp(prefix="channel-2d-")
    rows = []
    for n in [int(v) for v in a.steady.split(",") if v]:
        across = max(2, n // 8)
        out = os.path.join(work, f"steady-{n}")
        s = run("runs/fsi-channel-steady-2d.toml",
                [f"fluid.mesh.cells=[{n}, {across}]", f"solid.mesh.cells=[{n}, 2]"], out)
        rows.append({"case": "steady", "cells_along": n, "cells_across": across, "dt": "",
                     **common(s), "error": f"{steady_deviation(wall(os.path.join(out, 'exchange.mcap'))):.4e}",
                     "reference": "lubrication ODE, uniaxial-strain wall"})
        print(rows[-1], flush=True)
    levels = [int(v) for v in a.pulse.split(",") if v]
    for n, dt in [(n, a.pulse_dt) for n in levels] + ([(levels[-1], a.pulse_dt / 2)] if levels else []):
        out = os.path.join(work, f"pulse-{n}-{dt}")
        steps = round(9.0 / dt)
        s = run("runs/fsi-channel-pulse-2d.toml",
                [f"fluid.mesh.cells=[{n}, 4]", f"solid.mesh.cells=[{n}, 1]", f"scene.steps={steps}",
                 "coupling.max_iterations=200"], out)
        c, level, doubling = pulse_front(os.path.join(out, "fluid", "probes.csv"))
        theory = dispersive_speed([7.5, 15.0, 22.5], level)
        rows.append({"case": "pulse", "cells_along": n, "cells_across": 4, "dt": dt, **common(s),
                     "error": f"{abs(c / theory - 1):.4e}",
                     "reference": f"linear dispersive theory c = {theory:.4f}; c = {c:.4f}, closed-end {doubling:.3f}x"})
        print(rows[-1], flush=True)
    with open(os.path.join(a.out, "channel-2d.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    for case, title, ylabel in (
            ("steady", "steady 2D channel: deviation from the lubrication ODE",
             "max |u - u_ODE| / u_ODE(0), 2 <= x <= 14"),
            ("pulse", "2D pressure pulse: front speed against linear theory",
             "|c / c_theory - 1|")):
        pts = [(r["wall_s"], float(r["error"])) for r in rows if r["case"] == case]
        if pts:
            loglog(os.path.join(a.out, f"{case}.svg"), title, [(case, pts)], ylabel=ylabel)
    print(f"wrote {a.out}/channel-2d.csv (runs in {work})")


if __name__ == "__main__":
    main()
