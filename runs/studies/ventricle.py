#!/usr/bin/env python3
"""The two-valve cavity of paper section 5.3 (Figure 23), rigid valves immersed by the
fictitious domain: run runs/fd-ventricle-2d.toml (two cycles) and plot its second cycle.

    .venv/bin/python runs/studies/ventricle.py [--out runs/results/fd-ventricle]
        [--run DIR] [--set KEY=VALUE ...] [--scene runs/fd-ventricle-flexible-2d.toml]

With --run DIR an existing run directory is analysed instead of running the scene again.
With the flexible leaflets (--scene runs/fd-ventricle-flexible-2d.toml: the solid
processes [solid] and [solid_in]) a leaflet's opening angle is that of its chord, root
to tip, against its closed position, from the polylines the coupler's log recorded.
Writes to --out: angles.svg (the valves' opening angles against time), flows.svg (the
flow through each valve: the outflow channel's end for the outflow valve, positive
forward; the inflow channel's end for the inflow valve, positive forward, i.e. into the
cavity) with the regurgitated volumes, iterations.svg (Newton iterations and the
multiplier-solve time per step), velocity-K.png (|v| at six instants of the second
cycle, the paper's Figure 23, the valves drawn), ventricle.md (the table of figures)
and summary.json (the coupler's). Flow through a valve equals the flow at its channel's
end: the channels are rigid and the fluid incompressible (the discontinuous pressure
keeps every cell's mass), the immersed leaflet has no volume.
"""
import argparse
import csv
import json
import math
import os
import shutil
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from added_mass import ROOT, COUPLER  # noqa: E402

SCENE = os.path.join(ROOT, "runs", "fd-ventricle-2d.toml")
PERIOD = 2.0 * math.pi / 0.2638937829015426


def rows(path):
    with open(path) as f:
        return [{k: float(v) for k, v in r.items()} for r in csv.DictReader(f)]


def eta0(sets, scene=SCENE):
    """The scene's viscosity eta0, or the one a --set gives."""
    import tomllib

    for s in sets:
        key, _, value = s.partition("=")
        if key.strip() == "fluid.viscosity.eta0":
            return float(value)
    with open(scene, "rb") as f:
        return tomllib.load(f)["fluid"]["viscosity"]["eta0"]


def diagnostics(log):
    """Per step: (coupling iterations, multiplier-solve seconds) from the MCAP log."""
    from mcap.reader import make_reader

    per = {}
    with open(log, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(
            topics=["/coupler/diagnostics"]
        ):
            d = json.loads(message.data)
            it, s = per.get(d["step"], (0, 0.0))
            per[d["step"]] = (it + 1, s + d["multiplier_solve_s"])
    return [per[k] for k in sorted(per)]


def leaflets(log, valves):
    """Per flexible leaflet: rows {t, angle_deg, polyline} of each step's start, from the
    Geometry (x y z per vertex) the leaflet's solid process sent in the step's first
    iteration; the angle is the chord's, root (the end nearest the hinge) to tip,
    against the closed position, positive opening."""
    import struct
    from mcap.reader import make_reader

    topics = [f"/{name}/up/geometry" for name in valves]
    out = {name: {} for name in valves}
    with open(log, "rb") as f:
        for _, channel, message in make_reader(f).iter_messages(topics=topics):
            b = message.data
            # the wire's header (56 bytes: step at 16, payload words at 40, text bytes
            # at 48), then the text in whole words, then the numbers
            step, = struct.unpack_from("<Q", b, 16)
            words, text = struct.unpack_from("<QQ", b, 40)
            n = words - (text + 7) // 8
            xyz = struct.unpack_from(f"<{n}d", b, 56 + 8 * ((text + 7) // 8))
            name = channel.topic.split("/")[1]
            out[name].setdefault(step, [xyz[i:i + 2] for i in range(0, n, 3)])
    rows_ = {}
    for name, (hinge, sign) in valves.items():
        rs = []
        for step, pts in sorted(out[name].items()):
            if math.dist(pts[0], hinge) > math.dist(pts[-1], hinge):
                pts = pts[::-1]
            vx, vy = pts[-1][0] - pts[0][0], pts[-1][1] - pts[0][1]
            angle = math.degrees(math.atan2(sign * vy, sign * vx))
            rs.append({"step": step, "angle_deg": angle, "polyline": pts})
        rows_[name] = rs
    return rows_


def trapezoid(t, f):
    return sum(0.5 * (f[i] + f[i + 1]) * (t[i + 1] - t[i]) for i in range(len(t) - 1))


def pictures(run, out, valves, polylines=None):
    """|v| at the fluid's frames of the second cycle, the valves as lines (flexible
    leaflets: their polylines, `polylines[name]` rows with a "t")."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import matplotlib.tri as mtri
    import meshio
    import numpy as np
    import xml.etree.ElementTree as ET

    pvd = os.path.join(run, "fluid", "fluid.pvd")
    frames = [
        (float(d.get("timestep")), os.path.join(run, "fluid", d.get("file")))
        for d in ET.parse(pvd).getroot().iter("DataSet")
    ]
    frames = [f for f in frames if f[0] >= PERIOD - 1e-9][:6]
    angle = polylines or {name: rows(os.path.join(run, name, "history.csv")) for name in valves}
    written = []
    fig, axes = plt.subplots(1, len(frames), figsize=(2.6 * len(frames), 3.6))
    for ax, (t, path) in zip(np.atleast_1d(axes), frames):
        m = meshio.read(path)
        tri = m.cells_dict.get("triangle6", m.cells_dict.get("triangle"))[:, :3]
        v = m.point_data["velocity"]
        speed = np.sqrt(v[:, 0] ** 2 + v[:, 1] ** 2)
        tr = mtri.Triangulation(m.points[:, 0], m.points[:, 1], tri)
        im = ax.tripcolor(tr, speed, shading="gouraud", cmap="viridis", vmin=0.0, vmax=2.0)
        for name, (hinge, sign) in valves.items():
            r = min(angle[name], key=lambda r: abs(r["t"] - t))
            if "polyline" in r:
                ax.plot([p[0] for p in r["polyline"]], [p[1] for p in r["polyline"]], "w-", lw=2)
                continue
            a = math.radians(r["angle_deg"]) + (0.0 if sign > 0 else math.pi)
            ax.plot([hinge[0], hinge[0] + math.cos(a)], [hinge[1], hinge[1] + math.sin(a)],
                    "w-", lw=2)
        ax.set_aspect("equal")
        ax.set_axis_off()
        ax.set_title(f"t/T = {t / PERIOD - 1:.2f}", fontsize=9)
    fig.tight_layout()
    fig.colorbar(im, ax=list(np.atleast_1d(axes)), shrink=0.7, label="|v| (peak channel speed 1)")
    name = os.path.join(out, "velocity.png")
    fig.savefig(name, dpi=110)
    written.append(name)
    return written


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--out", default=os.path.join(ROOT, "runs", "results", "fd-ventricle"))
    ap.add_argument("--run", help="analyse this run directory instead of running")
    ap.add_argument("--set", action="append", default=[], help="scene override KEY=VALUE")
    ap.add_argument("--reynolds", type=float,
                    help="the run's Reynolds number for the table (default: 1/eta0 of the "
                    "scene and of a --set fluid.viscosity.eta0; rho = 1, peak speed 1, H = 1)")
    ap.add_argument("--scene", default=SCENE,
                    help="the scene run (default runs/fd-ventricle-2d.toml, rigid valves; "
                    "runs/fd-ventricle-flexible-2d.toml: flexible leaflets)")
    a = ap.parse_args()
    reynolds = a.reynolds or 1.0 / eta0(a.set, a.scene)
    os.makedirs(a.out, exist_ok=True)
    run = a.run
    if run is None:
        run = tempfile.mkdtemp(prefix="fd-ventricle-")
        cmd = [COUPLER, "run", a.scene, "--out", run]
        for s in a.set:
            cmd += ["--set", s]
        print(" ".join(cmd), flush=True)
        subprocess.run(cmd, cwd=ROOT, check=True)
    # a run stopped by an error has no summary: what it wrote is still analysed
    summary = None
    if os.path.exists(os.path.join(run, "summary.json")):
        summary = json.load(open(os.path.join(run, "summary.json")))
        shutil.copy(os.path.join(run, "summary.json"), os.path.join(a.out, "summary.json"))
    b = rows(os.path.join(run, "fluid", "boundaries.csv"))
    t = [r["t"] for r in b]
    # forward flow through each valve: out of the outflow channel, into the inflow one
    q_out = [r["outflow.flow"] for r in b]
    q_in = [-r["inflow.flow"] for r in b]
    q_bottom = [-r["bottom.flow"] for r in b]
    second = [i for i, x in enumerate(t) if x >= PERIOD - 1e-9]
    t2 = [t[i] for i in second]
    vol = {}
    for name, q in [("outflow", q_out), ("inflow", q_in)]:
        q2 = [q[i] for i in second]
        vol[name] = (
            trapezoid(t2, [max(x, 0.0) for x in q2]),
            trapezoid(t2, [-min(x, 0.0) for x in q2]),
        )
    flexible = os.path.isdir(os.path.join(run, "solid"))
    names = ("solid", "solid_in") if flexible else ("valve", "valve_in")
    valves = {names[0]: ([-1.2, 0.6], 1), names[1]: ([1.2, 0.6], -1)}
    if flexible:
        hist = leaflets(os.path.join(run, "exchange.mcap"), valves)
        dt = t[1] - t[0]
        for rs in hist.values():
            for r in rs:
                r["t"] = r["step"] * dt
    else:
        hist = {name: rows(os.path.join(run, name, "history.csv")) for name in valves}
    diag = diagnostics(os.path.join(run, "exchange.mcap"))
    fluid_summary = os.path.join(run, "fluid", "summary.json")
    fluid = json.load(open(fluid_summary)) if os.path.exists(fluid_summary) else {}

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.2))
    for name, label in zip(names, ["outflow valve", "inflow valve"]):
        h = [r for r in hist[name] if r["t"] >= PERIOD - 1e-9]
        ax.plot([r["t"] / PERIOD - 1 for r in h], [r["angle_deg"] for r in h], label=label)
    ax.set_xlabel("t / T (second cycle)")
    ax.set_ylabel("opening angle [deg]")
    ax.legend()
    fig.tight_layout()
    fig.savefig(os.path.join(a.out, "angles.svg"))

    fig, ax = plt.subplots(figsize=(6, 3.2))
    tt = [x / PERIOD - 1 for x in t2]
    ax.plot(tt, [q_out[i] for i in second], label="through the outflow valve")
    ax.plot(tt, [q_in[i] for i in second], label="through the inflow valve")
    ax.plot(tt, [q_bottom[i] for i in second], "k:", label="plug inflow at the bottom")
    ax.axhline(0.0, color="grey", lw=0.5)
    ax.set_xlabel("t / T (second cycle)")
    ax.set_ylabel("flow (forward > 0)")
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(os.path.join(a.out, "flows.svg"))

    steps = [r for r in rows(os.path.join(run, "fluid", "history.csv"))]
    # the coupler's iterations per step: its Newton updates and the converged test
    it = [n - 1 for n, _ in diag][: len(steps)]
    fig, ax = plt.subplots(figsize=(6, 3.2))
    ts = [r["t"] / PERIOD for r in steps][: len(it)]
    ax.plot(ts, it, label="Newton iterations")
    ax.set_xlabel("t / T")
    ax.set_ylabel("Newton iterations per step")
    ax2 = ax.twinx()
    ax2.plot(ts, [1e3 * s for _, s in diag][: len(ts)], "r", lw=0.8, label="multiplier solve")
    ax2.set_ylabel("multiplier solve per step [ms]", color="r")
    fig.tight_layout()
    fig.savefig(os.path.join(a.out, "iterations.svg"))

    pictures(run, a.out, valves, hist if flexible else None)

    s2 = [i for i, r in enumerate(steps) if r["t"] >= PERIOD - 1e-9]
    its2 = [it[i] for i in s2]
    ms2 = [1e3 * diag[i][1] for i in s2]
    wall = summary.get("wall_s") if summary else None
    solve_s = summary["interface"]["solve_s"] if summary else "(run stopped)"
    multipliers = summary["interface"]["multipliers"] if summary else 40
    ang = {n: [r["angle_deg"] for r in hist[n] if r["t"] >= PERIOD - 1e-9] for n in valves}
    kind = "flexible leaflets (chord angles)" if flexible else "rigid valves"
    lines = [
        f"# The two-valve cavity (paper section 5.3), {kind}, fictitious domain",
        "",
        f"`coupler run {os.path.relpath(a.scene, ROOT)}` (Re {reynolds:.0f}); fluid {fluid.get('dofs')} DOFs, "
        f"{len(steps)} steps of {t[1] - t[0]:.4f} (T = {PERIOD:.4f}), "
        f"multipliers {multipliers}.",
        "",
        "| second cycle | outflow valve | inflow valve |",
        "|---|---|---|",
        f"| forward volume | {vol['outflow'][0]:.4f} | {vol['inflow'][0]:.4f} |",
        f"| regurgitated volume | {vol['outflow'][1]:.4f} | {vol['inflow'][1]:.4f} |",
        f"| regurgitated / forward | {vol['outflow'][1] / max(vol['outflow'][0], 1e-300):.3%} "
        f"| {vol['inflow'][1] / max(vol['inflow'][0], 1e-300):.3%} |",
        f"| angle min / max [deg] | {min(ang[names[0]]):.2f} / {max(ang[names[0]]):.2f} "
        f"| {min(ang[names[1]]):.2f} / {max(ang[names[1]]):.2f} |",
        "",
        f"Newton iterations per step (second cycle): mean {sum(its2) / len(its2):.2f}, "
        f"max {max(its2)}; multiplier solve per step: mean {sum(ms2) / len(ms2):.3f} ms, "
        f"max {max(ms2):.3f} ms; run wall time {wall} s; process times "
        f"{json.dumps(solve_s)}.",
        "",
        "Plug volume in per cycle half: "
        f"{trapezoid(t2, [max(x, 0.0) for x in [q_bottom[i] for i in second]]):.4f}.",
    ]
    open(os.path.join(a.out, "ventricle.md"), "w").write("\n".join(lines) + "\n")
    print("\n".join(lines))


if __name__ == "__main__":
    main()
