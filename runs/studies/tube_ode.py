#!/usr/bin/env python3
"""The steady compliant tube (runs/fsi-tube-steady.toml) against the lubrication ODE,
under refinement of the cross-section: error against run time.

    .venv/bin/python runs/studies/tube_ode.py [--out runs/results/tube-ode]

For each mesh (lumen core cells n x n, wall cells 2n around the quarter, 16 along) it
runs `coupler run` (target/release), reads the converged interface displacement from
the log (the official `mcap` reader), and compares the wall's radial displacement u_r(z)
with the ODE dp/dz = -8 mu Q / (pi r(p)^4), p(16) = 0, with r(p) the exact plane-strain
inflation law of the incompressible neo-Hookean tube (the same law as
solid::reference::Tube; here by Gauss quadrature of p = G int (lam^2 - lam^-2)/r dr).
The error is the largest |u_r - u_r,ODE| over 1 <= z <= 15, relative to the ODE's inlet
displacement (the test's measure). Writes tube-ode.csv and tube-ode.svg.
"""
import argparse
import csv
import json
import math
import os
import struct
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from added_mass import ROOT, COUPLER  # noqa: E402
from refine_ale import loglog  # noqa: E402

G, RI, H, MU, L = 1000.0, 1.0, 0.2, 1.0, 16.0


def pressure(ri):
    ro = math.sqrt((RI + H) ** 2 - RI ** 2 + ri ** 2)
    n, s = 200, 0.0
    g = 1 / math.sqrt(3)
    for k in range(n):
        a, b = ri + (ro - ri) * k / n, ri + (ro - ri) * (k + 1) / n
        for x in ((a + b) / 2 - (b - a) / 2 * g, (a + b) / 2 + (b - a) / 2 * g):
            lam2 = x * x / (x * x - ri * ri + RI * RI)
            s += (b - a) / 2 * (lam2 - 1 / lam2) / x
    return G * s


def radius(p):
    lo, hi = 0.5, 2.0
    for _ in range(80):
        m = (lo + hi) / 2
        lo, hi = (m, hi) if pressure(m) < p else (lo, m)
    return (lo + hi) / 2


def solid_interface(log):
    """The solid's exchange-node coordinates (its Ready) and its last interface
    displacement, x y z per node, from a coupled run's log (the official mcap reader)."""
    from mcap.reader import make_reader
    coords = disp = None
    with open(log, "rb") as f:
        for _, ch, m in make_reader(f).iter_messages():
            words = (len(m.data) - 56) // 8
            if ch.topic == "/solid/up/ready":
                text = (struct.unpack_from("<Q", m.data, 48)[0] + 7) // 8
                coords = struct.unpack_from(f"<{words - text}d", m.data, 56 + 8 * text)
            elif ch.topic == "/solid/up/displacement":
                disp = struct.unpack_from(f"<{words}d", m.data, 56)
    return coords, disp


def interface(log):
    coords, disp = solid_interface(log)
    rings = {}
    for i in range(len(coords) // 3):
        x, y, z = coords[3 * i:3 * i + 3]
        ux, uy = disp[3 * i], disp[3 * i + 1]
        rings.setdefault(round(z, 9), []).append((x * ux + y * uy) / math.hypot(x, y))
    return [(z, sum(v) / len(v)) for z, v in sorted(rings.items())]


def deviation(rings):
    r_in = 1 + rings[0][1]
    q = math.pi * (r_in ** 2 - r_in ** 4 / 2)
    n = 400
    h = -L / n
    f = lambda p: -8 * MU * q / (math.pi * radius(p) ** 4)
    ps, p = [0.0], 0.0
    for _ in range(n):
        k1 = f(p); k2 = f(p + h / 2 * k1); k3 = f(p + h / 2 * k2); k4 = f(p + h * k3)
        p += h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        ps.append(p)
    p_at = lambda z: ps[round((L - z) / -h)]
    scale = radius(p_at(0.0)) - 1
    worst = max(abs(u - (radius(p_at(z)) - 1)) for z, u in rings if 1 <= z <= L - 1)
    return worst / scale, p_at(0.0)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.path.join(ROOT, "runs", "results", "tube-ode"))
    ap.add_argument("--levels", default="2,3,4")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    work = tempfile.mkdtemp(prefix="tube-ode-")
    rows = []
    for n in [int(v) for v in a.levels.split(",")]:
        out = os.path.join(work, f"n{n}")
        cmd = [COUPLER, "run", "runs/fsi-tube-steady.toml", "--out", out,
               "--set", f"fluid.mesh.cells=[{n}, {n}, 16]", "--set", f"solid.mesh.cells=[2, {2 * n}, 16]"]
        p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
        if p.returncode != 0:
            sys.exit(f"n = {n}: {p.stderr.strip().splitlines()[-1]}")
        with open(os.path.join(out, "summary.json")) as f:
            s = json.load(f)
        err, p_in = deviation(interface(os.path.join(out, "exchange.mcap")))
        i, pr = s["interface"], s["processes"]
        rows.append({
            "core_cells": n, "fluid_dofs": pr["fluid"]["summary"]["dofs"],
            "solid_dofs": pr["solid"]["summary"]["dofs"], "interface_nodes": i["nodes"],
            "coupling_iterations": i["coupling_iterations"], "wall_s": round(s["wall_s"], 2),
            "fluid_s": round(i["solve_s"]["fluid"], 2), "solid_s": round(i["solve_s"]["solid"], 2),
            "grid_s": round(i["solve_s"]["grid"], 3), "ode_inlet_pressure": round(p_in, 4),
            "deviation": err,
        })
        print(rows[-1], flush=True)
    with open(os.path.join(a.out, "tube-ode.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    loglog(os.path.join(a.out, "tube-ode.svg"), "steady compliant tube: deviation from the ODE",
           [("max |u_r - u_r,ODE| / u_r,ODE(0)", [(r["wall_s"], r["deviation"]) for r in rows])])
    print(f"wrote {a.out}/tube-ode.csv (runs in {work})")


if __name__ == "__main__":
    main()
