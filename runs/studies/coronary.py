#!/usr/bin/env python3
"""Section 5.2: Carreau-Yasuda blood in the curved coronary tube (runs/coronary-bend.toml),
rigid against compliant (Figures 21-22).

    .venv/bin/python runs/studies/coronary.py [--out runs/results/coronary] [--runs DIR]

(needs numpy, meshio and matplotlib in the .venv: `.venv/bin/pip install matplotlib`;
the tests' .venv of .ci/run has the first two)

Runs the rigid wall (`fluid run`, the fluid section alone) and the compliant wall
(`coupler run`: fluid, solid and grid, two-way ALE) for two cardiac cycles (T = 0.75 s,
64 steps per cycle), or reads them from --runs DIR (DIR/rigid, DIR/compliant). Draws
from the fluid's VTU of the second cycle's peak systole (step 80, t = 0.9375 s) and
end-diastole (step 128, t = 1.5 s):

  - sections.png: axial velocity (colour) and secondary velocity (arrows) in four
    cross-sections at 0, 30, 60 and 90 degrees of the bend (the node planes nearest to
    them), the half model mirrored to the full section, viewed from downstream (the flow
    towards the viewer) with the inner side of the bend to the right; rows: rigid and compliant at peak systole and
    at end-diastole; the dashed circle is the diastolic (reference) wall;
  - wss.png: the magnitude of the wall shear stress along the outer and the inner line
    of the bend (y = 0) at peak systole, rigid and compliant (from the consistent wall
    forces: the tangential nodal force over the node's share of the wall area, in the
    fluid's VTU as `wall_shear_stress`);
  - wss-difference.vtu: the wall shear stress at peak systole of both runs on the rigid
    mesh, their difference (vector and magnitude) and the relative difference of the
    magnitudes (ParaView: colour the wall by it);
  - tawss.png: the time-averaged wall shear stress and the oscillatory shear index over
    the second cycle along the same lines (fluid.history.wss_average, wss-average.vtu);
  - curves.png: inflow, outflow, outlet pressure and the wall's radial displacement at
    mid-bend (outer, inner, top: the distance of the wall node from the 45-degree
    centreline point, less its reference) over the two cycles (fluid/boundaries.csv,
    probes.csv);
  - coronary.csv: per run DOFs, steps, wall time per process, coupling iterations, and
    at peak systole the largest axial and secondary velocity in each section, the mean
    and peak wall shear stress, the rigid-compliant WSS difference (relative, over the
    wall nodes), the wall's radial motion at mid-bend over the second cycle, the mass
    balance max |dV/dt + inflow + outflow| / max |inflow| (backward-Euler dV/dt; round-off
    with the conservative ALE continuity) and the closure on the end configuration
    max |inflow + outflow + wall flow| / max |inflow| (round-off with
    fluid.ale_continuity = "current", and on the rigid wall).
"""
import argparse
import csv
import json
import math
import os
import subprocess
import sys
import time

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.tri as mtri  # noqa: E402
import meshio  # noqa: E402
import numpy as np  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BIN = os.environ.get("FSI_BIN", os.path.join(ROOT, "target", "release"))
SCENE = "runs/coronary-bend.toml"
# the scene's geometry (arc_coordinate assumes the 90-degree bend)
A, RB, INLET, ANGLE = 1.5e-3, 15e-3, 5e-3, 90.0
SYSTOLE, DIASTOLE = 80, 128
SETS = []


def run(kind, out):
    if os.path.exists(os.path.join(out, "summary.json")):
        return json.load(open(os.path.join(out, "summary.json")))
    cmd = ([os.path.join(BIN, "fluid"), "run", SCENE, "--out", out] if kind == "rigid"
           else [os.path.join(BIN, "coupler"), "run", SCENE, "--out", out]) + SETS
    start = time.time()
    p = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    if p.returncode != 0:
        sys.exit(f"{kind}: {p.stderr.strip().splitlines()[-1]}")
    print(f"{kind}: {time.time() - start:.1f} s", flush=True)
    return json.load(open(os.path.join(out, "summary.json")))


def fluid_dir(kind, out):
    return out if kind == "rigid" else os.path.join(out, "fluid")


def frame(kind, out, step):
    return meshio.read(os.path.join(fluid_dir(kind, out), f"fluid-{step:05d}.vtu"))


def arc_coordinate(x):
    """Centreline coordinate s and bend angle phi (degrees) of reference points."""
    theta = math.radians(ANGLE)
    phi = np.arctan2(x[:, 2] - INLET, RB - x[:, 0])
    s = np.where(x[:, 2] <= INLET, x[:, 2], INLET + RB * np.clip(phi, 0, theta))
    past = x[:, 0] > RB * (1 - math.cos(theta)) + 1e-12
    s = np.where(past, INLET + RB * theta + (x[:, 0] - RB), s)
    return s


def frame_at(phi):
    c = np.array([RB * (1 - math.cos(phi)), 0.0, INLET + RB * math.sin(phi)])
    t = np.array([math.sin(phi), 0.0, math.cos(phi)])
    n = np.array([math.cos(phi), 0.0, -math.sin(phi)])
    return c, t, n


def sections(reference):
    """Node indices of the node planes nearest to 0, 30, 60, 90 degrees, and their angles."""
    s = arc_coordinate(reference)
    planes = np.unique(np.round(s, 9))
    out = []
    for deg in (0.0, 30.0, 60.0, 90.0):
        target = INLET + RB * math.radians(deg)
        sk = planes[np.argmin(abs(planes - target))]
        idx = np.where(abs(s - sk) < 1e-9)[0]
        out.append((idx, math.degrees((sk - INLET) / RB)))
    return out


def section_fields(mesh, idx, phi_deg):
    c, t, n = frame_at(math.radians(phi_deg))
    x = mesh.points[idx] - c
    v = mesh.point_data["velocity"][idx]
    xl, yl = x @ n, x[:, 1]
    axial, sx, sy = v @ t, v @ n, v[:, 1]
    # mirror the half y >= 0 to the full section
    keep = yl > 1e-12
    return (np.concatenate([xl, xl[keep]]), np.concatenate([yl, -yl[keep]]),
            np.concatenate([axial, axial[keep]]), np.concatenate([sx, sx[keep]]),
            np.concatenate([sy, -sy[keep]]))


def draw_sections(path, frames, secs):
    fig, axes = plt.subplots(len(frames), 4, figsize=(12, 3.1 * len(frames)))
    vmax = max(abs(section_fields(m, i, d)[2]).max() for _, m in frames for i, d in secs)
    for row, (label, mesh) in enumerate(frames):
        for col, (idx, deg) in enumerate(secs):
            ax = axes[row][col]
            xl, yl, ax_v, sx, sy = section_fields(mesh, idx, deg)
            # viewed from downstream (t = n x e_y towards the viewer): the inner side of the
            # bend (+n) to the right
            tri = mtri.Triangulation(xl * 1e3, yl * 1e3)
            cs = ax.tricontourf(tri, ax_v, levels=np.linspace(min(0, ax_v.min()), vmax, 15), cmap="viridis")
            step = max(1, len(xl) // 120)
            ax.quiver(xl[::step] * 1e3, yl[::step] * 1e3, sx[::step], sy[::step], color="white", scale=None)
            th = np.linspace(0, 2 * np.pi, 100)
            ax.plot(A * 1e3 * np.cos(th), A * 1e3 * np.sin(th), "w--", lw=0.8)
            ax.set_aspect("equal")
            ax.set_xticks([]), ax.set_yticks([])
            secondary = np.hypot(sx, sy).max()
            ax.set_title(f"{label}\n{deg:.0f} deg: max |v_sec| {secondary * 100:.1f} cm/s", fontsize=8)
    fig.colorbar(cs, ax=axes, shrink=0.6, label="axial velocity [m/s]")
    fig.savefig(path, dpi=110)
    plt.close(fig)


def wall_lines(mesh, reference, field="wall_shear_stress"):
    """A wall field (the WSS's magnitude by default) along the outer (x < centreline) and
    inner line of y = 0 on the wall."""
    wss = mesh.point_data.get(field)
    if wss is None:
        return None
    mag = np.linalg.norm(wss, axis=1) if wss.ndim > 1 else wss
    s = arc_coordinate(reference)
    on_wall = mag > 0
    lines = {}
    for side, sign in (("outer", -1.0), ("inner", 1.0)):
        pts = []
        for i in np.where(on_wall & (abs(reference[:, 1]) < 1e-12))[0]:
            phi = min(max((s[i] - INLET) / RB, 0.0), math.radians(ANGLE))
            c, _, n = frame_at(phi)
            if sign * ((reference[i] - c) @ n) > 0.5 * A:
                pts.append((s[i], mag[i]))
        lines[side] = sorted(pts)
    return lines, mag[on_wall]


def write_rows(path, rows):
    """A CSV of dicts whose keys differ: the union of the keys, in order of appearance."""
    keys = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with open(path, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=os.path.join(ROOT, "runs", "results", "coronary"))
    ap.add_argument("--runs", default="/tmp/coronary-runs",
                    help="the runs' directory: runs found there (a summary.json) are reused as they are, --set or not")
    ap.add_argument("--frames", help="the steps drawn as peak systole and end-diastole (default 80,128)")
    ap.add_argument("--set", action="append", default=[], help="scene overrides for both runs")
    a = ap.parse_args()
    global SYSTOLE, DIASTOLE, SETS
    if a.frames:
        SYSTOLE, DIASTOLE = (int(v) for v in a.frames.split(","))
    SETS = [x for kv in a.set for x in ("--set", kv)]
    os.makedirs(a.out, exist_ok=True)
    summaries = {k: run(k, os.path.join(a.runs, k)) for k in ("rigid", "compliant")}
    dirs = {k: os.path.join(a.runs, k) for k in summaries}
    reference = frame("rigid", dirs["rigid"], SYSTOLE).points
    secs = sections(reference)
    frames = [(f"{k} t = {t}", frame(k, dirs[k], step))
              for step, t in ((SYSTOLE, "0.94 s (peak systole)"), (DIASTOLE, "1.5 s (end-diastole)"))
              for k in ("rigid", "compliant")]
    draw_sections(os.path.join(a.out, "sections.png"), frames, secs)
    rows = []
    wss = {}
    for k in ("rigid", "compliant"):
        m = frame(k, dirs[k], SYSTOLE)
        s = summaries[k]
        w = wall_lines(m, reference)
        wss[k] = w
        fl = s if k == "rigid" else s["processes"]["fluid"]["summary"]
        row = {"run": k, "fluid_dofs": fl["dofs"], "steps": fl["steps"],
               "wall_s": round(s["wall_s"], 1)}
        if k == "compliant":
            i = s["interface"]
            row["solid_dofs"] = s["processes"]["solid"]["summary"]["dofs"]
            row.update({"iterations_mean": round(i["iterations_mean"], 2), "iterations_max": i["iterations_max"],
                        "fluid_s": round(i["solve_s"]["fluid"], 1), "solid_s": round(i["solve_s"]["solid"], 1),
                        "grid_s": round(i["solve_s"]["grid"], 1), "exchange_share": round(s["exchange_share"], 4),
                        "min_scaled_jacobian": round(i["min_scaled_jacobian"], 3)})
        for idx, deg in secs:
            _, _, axial, sx, sy = section_fields(m, idx, deg)
            row[f"max_axial_{deg:.0f}deg"] = round(float(axial.max()), 4)
            row[f"max_secondary_{deg:.0f}deg"] = round(float(np.hypot(sx, sy).max()), 4)
        b = np.genfromtxt(os.path.join(fluid_dir(k, dirs[k]), "boundaries.csv"), delimiter=",", names=True)
        flows = b["inletflow"] + b["outletflow"] + b["wallflow"]
        row["mass_closure"] = float(f"{abs(flows).max() / abs(b['inletflow']).max():.3e}")
        dt = b["t"][1] - b["t"][0]
        gain = np.diff(b["volume"]) / dt + b["inletflow"][1:] + b["outletflow"][1:]
        row["mass_balance"] = float(f"{abs(gain).max() / abs(b['inletflow']).max():.3e}")
        if w:
            row["wss_mean"] = round(float(w[1].mean()), 3)
            row["wss_max"] = round(float(w[1].max()), 3)
        rows.append(row)
    if wss["rigid"] and wss["compliant"]:
        # the rigid-compliant difference at the same nodes (the same mesh, moved)
        r = np.linalg.norm(frame("rigid", dirs["rigid"], SYSTOLE).point_data["wall_shear_stress"], axis=1)
        c = np.linalg.norm(frame("compliant", dirs["compliant"], SYSTOLE).point_data["wall_shear_stress"], axis=1)
        on = r > 0
        rows[1]["wss_rel_difference"] = round(float(np.linalg.norm(c[on] - r[on]) / np.linalg.norm(r[on])), 4)
        # the difference on the wall as a field (ParaView: colour the wall by it)
        mr, mc = frame("rigid", dirs["rigid"], SYSTOLE), frame("compliant", dirs["compliant"], SYSTOLE)
        vr, vc = mr.point_data["wall_shear_stress"], mc.point_data["wall_shear_stress"]
        meshio.write(
            os.path.join(a.out, "wss-difference.vtu"),
            meshio.Mesh(mr.points, mr.cells, point_data={
                "wss_rigid": vr, "wss_compliant": vc,
                "wss_compliant_minus_rigid": vc - vr,
                "wss_magnitude_difference": c - r,
                "wss_magnitude_relative_difference": np.where(on, (c - r) / np.where(on, r, 1.0), 0.0),
            }),
            binary=True,
            compression="zlib",
        )
        fig, ax = plt.subplots(figsize=(7, 4))
        for k, style in (("rigid", "-"), ("compliant", "--")):
            for side, colour in (("outer", "C0"), ("inner", "C3")):
                pts = wss[k][0][side]
                ax.plot([p[0] * 1e3 for p in pts], [p[1] for p in pts], style, color=colour, label=f"{k}, {side}")
        ax.set_xlabel("centreline coordinate s [mm] (bend from 5 to 28.6)")
        ax.set_ylabel("|WSS| [Pa] at peak systole")
        ax.legend()
        fig.tight_layout()
        fig.savefig(os.path.join(a.out, "wss.png"), dpi=110)
        plt.close(fig)
    # the second cycle's time average: TAWSS and OSI (fluid.history.wss_average)
    avg = {k: os.path.join(fluid_dir(k, dirs[k]), "wss-average.vtu") for k in dirs}
    if all(os.path.exists(p) for p in avg.values()):
        m = {k: meshio.read(p) for k, p in avg.items()}
        for i, k in enumerate(("rigid", "compliant")):
            s = summaries[k] if k == "rigid" else summaries[k]["processes"]["fluid"]["summary"]
            w = s.get("wss_average", {})
            for key in ("tawss_mean", "tawss_max", "osi_mean", "osi_max"):
                if key in w:
                    rows[i][key] = round(w[key], 4)
        r, c = m["rigid"].point_data["tawss"], m["compliant"].point_data["tawss"]
        on = r > 0
        rows[1]["tawss_rel_difference"] = round(float(np.linalg.norm(c[on] - r[on]) / np.linalg.norm(r[on])), 4)
        fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
        for k, style in (("rigid", "-"), ("compliant", "--")):
            for ax, field, label in ((axes[0], "tawss", "TAWSS [Pa]"), (axes[1], "osi", "OSI")):
                lines, _ = wall_lines(m[k], reference, field)
                for side, colour in (("outer", "C0"), ("inner", "C3")):
                    pts = lines[side]
                    ax.plot([p[0] * 1e3 for p in pts], [p[1] for p in pts], style, color=colour,
                            label=f"{k}, {side}")
                ax.set_ylabel(label)
        axes[0].set_title("second cycle (0.75-1.5 s)")
        axes[1].set_xlabel("centreline coordinate s [mm] (bend from 5 to 28.6)")
        axes[0].legend(fontsize=8)
        fig.tight_layout()
        fig.savefig(os.path.join(a.out, "tawss.png"), dpi=110)
        plt.close(fig)
    # curves over the cycles
    fig, axes = plt.subplots(3, 1, figsize=(7, 8), sharex=True)
    for k, style in (("rigid", "-"), ("compliant", "--")):
        b = np.genfromtxt(os.path.join(fluid_dir(k, dirs[k]), "boundaries.csv"), delimiter=",", names=True)
        axes[0].plot(b["t"], -2e6 * 60 * b["inletflow"], style, color="C0", label=f"inflow {k}")
        axes[0].plot(b["t"], 2e6 * 60 * b["outletflow"], style, color="C1", label=f"outflow {k}")
        axes[1].plot(b["t"], b["outletpressure"] / 1e3, style, color="C2", label=f"outlet {k}")
        axes[1].plot(b["t"], b["inletpressure"] / 1e3, style, color="C3", label=f"inlet {k}")
        if k == "compliant":
            # the probes' reference positions: the rigid run's (its mesh does not move)
            p0 = np.genfromtxt(os.path.join(dirs["rigid"], "probes.csv"), delimiter=",", names=True)
            p = np.genfromtxt(os.path.join(fluid_dir(k, dirs[k]), "probes.csv"), delimiter=",", names=True)
            c = frame_at(math.radians(45.0))[0]
            for i, name in enumerate(("outer", "inner", "top")):
                x = np.stack([p[f"{i}x"], p[f"{i}y"], p[f"{i}z"]], axis=1)
                x0 = np.array([p0[f"{i}x"][0], p0[f"{i}y"][0], p0[f"{i}z"][0]])
                r = np.linalg.norm(x - c, axis=1) - np.linalg.norm(x0 - c)
                axes[2].plot(p["t"], r * 1e6, label=name)
                rows[1][f"wall_radial_{name}_um_max"] = round(float(r[len(r) // 2:].max() * 1e6), 1)
                rows[1][f"wall_radial_{name}_um_min"] = round(float(r[len(r) // 2:].min() * 1e6), 1)
    axes[0].set_ylabel("flow [ml/min]")
    axes[1].set_ylabel("mean pressure [kPa]")
    axes[2].set_ylabel("radial wall displacement at mid-bend [um]")
    axes[2].set_xlabel("t [s]")
    for ax in axes:
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(os.path.join(a.out, "curves.png"), dpi=110)
    plt.close(fig)
    write_rows(os.path.join(a.out, "coronary.csv"), rows)
    for r in rows:
        print(r)
    print(f"wrote {a.out}")


if __name__ == "__main__":
    main()
