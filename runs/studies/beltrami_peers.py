#!/usr/bin/env python3
"""Beltrami flow (paper section 4.1.1, 100 backward-Euler steps) side by side with DOLFINx:
the peer script ../shared/peers/beltrami/beltrami_dolfinx.py (Taylor-Hood P2-P1 / Q2-Q1,
semi-implicit, MUMPS, one process, one thread; Debian's python3-dolfinx with
libopenblas0-serial, run by the system interpreter) and `fluid study runs/beltrami.toml`
(P2+P1 tetrahedra, Q2P1 hexahedra, Newton), one run after the other on this machine.

For each DOLFINx point the table gives our cheapest run at least as accurate (eps_v, the
largest relative nodal velocity error, eq. 68-69, the same definition in both) and the
ratio of the wall times; `error_vs_time.svg` puts both on one error-against-run-time plot,
and `study-error_vs_time-SHAPE.svg` is `fluid study`'s own plot with the peer's points
(`--peers`).

    .venv/bin/python runs/studies/beltrami_peers.py [--out runs/results/beltrami-peers]
        [--peer-n 6 8] [--tet-cells 6 7 8 9 10 11] [--hex-cells 6 7 8 9 10]
        [--shapes tet hex] [--set KEY=VALUE ...]

Without DOLFINx (`import dolfinx` fails in the system Python) it says so and stops.
"""
import argparse
import csv
import io
import json
import os
import shutil
import subprocess
import sys
import tempfile

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from added_mass import ROOT, BIN  # noqa: E402

FLUID = os.path.join(BIN, "fluid")
SCENE = os.path.join(ROOT, "runs", "beltrami.toml")
PEER = os.path.normpath(os.path.join(ROOT, "..", "shared", "peers", "beltrami", "beltrami_dolfinx.py"))


def system_python():
    for p in ("/usr/bin/python3", shutil.which("python3", path="/usr/bin:/bin")):
        if p and os.path.exists(p):
            return p
    raise SystemExit("no system python3 found (/usr/bin/python3)")


def dolfinx(cell, ns):
    py = system_python()
    if subprocess.run([py, "-c", "import dolfinx"], capture_output=True).returncode != 0:
        raise SystemExit(f"DOLFINx is not importable by {py}: apt-get install python3-dolfinx "
                         "python3-dolfinx-real libopenblas0-serial")
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    p = subprocess.run([py, PEER, "--cell", cell, "--scheme", "semi", "--N", *map(str, ns)],
                       capture_output=True, text=True, env=env, cwd=os.path.dirname(PEER))
    if p.returncode != 0:
        raise SystemExit(f"{PEER} failed:\n{p.stderr}")
    rows = list(csv.DictReader(io.StringIO(p.stdout)))
    return [{"N": int(r["N"]), "dofs": int(r["dofs"]), "wall_s": float(r["wall_s"]),
             "eps_v": float(r["eps_v"]), "eps_p": float(r["eps_p"]), "package": r["package"],
             "element": r["element"]} for r in rows]


def ours(shape, cells, work, sets=(), peer=()):
    """`fluid study` of `shape` at `cells`, with the peer's rows on its plots (--peers)."""
    out = os.path.join(work, f"study-{shape}")
    args = [FLUID, "study", SCENE, "--shapes", shape, "--cells", ",".join(map(str, cells)),
            "--out", out]
    for s in sets:
        args += ["--set", s]
    help_text = subprocess.run([FLUID, "study", "--help"], capture_output=True, text=True).stdout
    if peer and "--peers" in help_text:
        path = os.path.join(work, f"dolfinx-{shape}.csv")
        with open(path, "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=["package", "element", "cell", "N", "dofs",
                                              "wall_s", "eps_v", "eps_p"])
            w.writeheader()
            for p in peer:
                w.writerow({"cell": shape, **{k: p[k] for k in w.fieldnames if k in p}})
        args += ["--peers", path]
    p = subprocess.run(args, capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(args)}\n{p.stderr}")
    with open(os.path.join(out, "study.csv")) as f:
        return [{"cells": int(r["cells"]), "dofs": int(r["dofs"]), "wall_s": float(r["wall_s"]),
                 "eps_v": float(r["eps_v"]), "eps_p": float(r["eps_p"]),
                 "factor_s": float(r["factor_s"]), "solve_s": float(r["solve_s"]),
                 "assembly_s": float(r["assembly_s"]), "factorizations": int(r["factorizations"]),
                 "newton": int(r["newton_iterations"])} for r in csv.DictReader(f)]


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=os.path.join(ROOT, "runs", "results", "beltrami-peers"))
    ap.add_argument("--work", help="where our runs go (default: a temporary folder)")
    ap.add_argument("--peer-n", type=int, nargs="+", default=[6, 8])
    ap.add_argument("--tet-cells", type=int, nargs="+", default=[6, 7, 8, 9, 10, 11])
    ap.add_argument("--hex-cells", type=int, nargs="+", default=[6, 7, 8, 9, 10])
    ap.add_argument("--shapes", nargs="+", default=["tet", "hex"])
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="a scene key for our runs (repeatable), e.g. fluid.newton.rtol=1e-3")
    a = ap.parse_args()
    work = a.work or tempfile.mkdtemp(prefix="beltrami-peers-")
    os.makedirs(work, exist_ok=True)
    os.makedirs(a.out, exist_ok=True)
    result = {}
    lines = ["# Beltrami flow against DOLFINx, side by side", "",
             "100 backward-Euler steps to t = 0.1 (paper section 4.1.1); DOLFINx 0.5 "
             "(Taylor-Hood, semi-implicit, MUMPS, one process, one thread) through "
             "`../shared/peers/beltrami/beltrami_dolfinx.py`; ours `fluid study runs/beltrami.toml` "
             "(Newton); one run after the other on this machine. Produced by "
             "`runs/studies/beltrami_peers.py`"
             + (f" with {', '.join(a.set)}" if a.set else "") + ".", "",
             "| cells | DOLFINx N | DOLFINx DOFs | DOLFINx eps_v | DOLFINx wall [s] | our cells "
             "| our DOFs | our eps_v | our wall [s] | faster by |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    for shape, cells in (("tet", a.tet_cells), ("hex", a.hex_cells)):
        if shape not in a.shapes:
            continue
        print(f"DOLFINx {shape} N = {a.peer_n} ...", flush=True)
        peer = dolfinx(shape, a.peer_n)
        print(json.dumps(peer), flush=True)
        print(f"fluid study {shape} cells {cells} ...", flush=True)
        mine = ours(shape, cells, work, a.set, peer)
        # `fluid study`'s own plot, the peer's points on it
        shutil.copy(os.path.join(work, f"study-{shape}", "error_vs_time.svg"),
                    os.path.join(a.out, f"study-error_vs_time-{shape}.svg"))
        print(json.dumps(mine), flush=True)
        result[shape] = {"dolfinx": peer, "ours": mine}
        for p in peer:
            ok = [m for m in mine if m["eps_v"] <= p["eps_v"]]
            if not ok:
                lines.append(f"| {shape} | {p['N']} | {p['dofs']} | {p['eps_v']:.3e} | "
                             f"{p['wall_s']:.2f} | none as accurate | | | | |")
                continue
            m = min(ok, key=lambda m: m["wall_s"])
            lines.append(f"| {shape} | {p['N']} | {p['dofs']} | {p['eps_v']:.3e} | "
                         f"{p['wall_s']:.2f} | {m['cells']} | {m['dofs']} | {m['eps_v']:.3e} | "
                         f"{m['wall_s']:.2f} | {p['wall_s'] / m['wall_s']:.2f} |")
    lines += ["", "Our runs (time split):", "",
              "| shape | cells | DOFs | eps_v | wall [s] | assembly [s] | factor [s] | solves [s] "
              "| factorizations | Newton |", "|---|---|---|---|---|---|---|---|---|---|"]
    for shape in result:
        for m in result[shape]["ours"]:
            lines.append(f"| {shape} | {m['cells']} | {m['dofs']} | {m['eps_v']:.3e} | "
                         f"{m['wall_s']:.2f} | {m['assembly_s']:.2f} | {m['factor_s']:.2f} | "
                         f"{m['solve_s']:.2f} | {m['factorizations']} | {m['newton']} |")
    json.dump(result, open(os.path.join(a.out, "beltrami-peers.json"), "w"), indent=1)
    open(os.path.join(a.out, "beltrami-peers.md"), "w").write("\n".join(lines) + "\n")
    print("\n".join(lines))
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, ax = plt.subplots(figsize=(6, 4))
        for shape, mark in (("tet", "o"), ("hex", "s")):
            if shape not in result:
                continue
            r = result[shape]
            ax.loglog([m["wall_s"] for m in r["ours"]], [m["eps_v"] for m in r["ours"]],
                      mark + "-", label=f"ours, {'P2+P1 tet' if shape == 'tet' else 'Q2P1 hex'}")
            ax.loglog([p["wall_s"] for p in r["dolfinx"]], [p["eps_v"] for p in r["dolfinx"]],
                      mark + "--", label=f"DOLFINx, {'P2-P1 tet' if shape == 'tet' else 'Q2-Q1 hex'}")
        ax.set_xlabel("wall time [s]")
        ax.set_ylabel("eps_v")
        ax.set_title("Beltrami flow: error against run time")
        ax.legend(fontsize=8)
        ax.grid(True, which="both", alpha=0.3)
        fig.tight_layout()
        fig.savefig(os.path.join(a.out, "error_vs_time.svg"))
    except ImportError:
        pass


if __name__ == "__main__":
    main()
