#!/usr/bin/env python3
"""Cost growth (issue 13, item 3): wall time per step, time per factorization and peak
memory against DOFs for the fluid (Beltrami, section 4.1.1, Q2P1 hexahedra and P2+P1
tetrahedra) and the solid (the thick-walled tube of section 5.1.1, Q2P1 hexahedra, the pressure
ramped linearly to P/G = 0.4 in two steps), from
small meshes up to the largest this machine's memory allows, with the fitted exponents.

    python3 runs/studies/cost_growth.py [--out runs/results/cost-growth] [--max-gb 20]
                                        [--max-run-s 900] [--quick]

Each point is one `fluid run` / `solid run` (FSI_BIN, default target/release) of a few
steps. Its peak resident memory is the child's own (`wait4`), not the machine's. The next
mesh of a case is run only if the power law fitted to the case's last two points says it
stays under `--max-gb` and `--max-run-s`; the case's table says where it stopped and why.

Time per step is the run's wall time over its steps (setup included) (the fluid factors the LDLᵀ of its
symmetric part once and reuses it; the solid factors every Newton iteration). The
exponents are least-squares slopes of log(cost) against log(DOFs) over the points with at
least `--fit-from` DOFs, where the fixed costs no longer dominate.

Writes cost-growth.csv, cost-growth.md (tables and exponents) and cost-growth.svg
(matplotlib from the project's .venv, if present).
"""
import argparse
import csv
import json
import math
import os
import subprocess
import sys
import time

from added_mass import BIN, ROOT

CASES = {
    # name: (program, scene, steps, sets(size), sizes)
    "fluid-hex": ("fluid", "runs/beltrami.toml", 3,
                  lambda n: ["fluid.mesh.shape=\"hex\"", f"fluid.mesh.cells={n}"],
                  [4, 6, 8, 10, 13, 16, 20, 24, 28, 32]),
    "fluid-tet": ("fluid", "runs/beltrami.toml", 3,
                  lambda n: ["fluid.mesh.shape=\"tet\"", f"fluid.mesh.cells={n}"],
                  [3, 4, 6, 8, 10, 12, 14, 16, 18, 20]),
    "solid-hex": ("solid", "runs/solid-tube.toml", 2,
                  lambda n: ["solid.mesh.shape=\"hex\"", "solid.load_curve=\"linear\"",
                             f"solid.mesh.cells=[{n},{n},{max(1, n // 4)}]"],
                  [4, 8, 12, 16, 20, 24, 28, 32, 40]),
    # the same fluid runs with the iterative symmetric corrections (fem::saddle: flexible
    # GMRES, block preconditioner, no factorization of the system), up to ~10^6 DOFs
    "fluid-hex-iterative": ("fluid", "runs/beltrami.toml", 3,
                            lambda n: ["fluid.mesh.shape=\"hex\"", f"fluid.mesh.cells={n}",
                                       "fluid.newton.linear=\"iterative\""],
                            [4, 6, 8, 10, 13, 16, 20, 24, 28, 32]),
    "fluid-tet-iterative": ("fluid", "runs/beltrami.toml", 3,
                            lambda n: ["fluid.mesh.shape=\"tet\"", f"fluid.mesh.cells={n}",
                                       "fluid.newton.linear=\"iterative\""],
                            [3, 4, 6, 8, 10, 12, 14, 16, 18, 21]),
}
QUICK_SIZES = {"fluid-hex": [3, 4, 6], "fluid-tet": [2, 3, 4], "solid-hex": [4, 6, 8],
               "fluid-hex-iterative": [3, 4, 6], "fluid-tet-iterative": [2, 3, 4]}


def run_point(case, n, out, reuse=False):
    """One run; returns its row (DOFs, times, peak memory) or raises SystemExit. With
    `reuse`, the row of a run already in `out` is read back."""
    program, scene, steps, sets, _ = CASES[case]
    d = os.path.join(out, "runs", f"{case}-{n}")
    row = os.path.join(d, "point.json")
    if reuse and os.path.exists(row):
        return json.load(open(row))
    dt = 0.001 if program == "fluid" else 0.1
    args = [os.path.join(BIN, program), "run", os.path.join(ROOT, scene), "--out", d,
            "--set", f"scene.steps={steps}", "--set", f"scene.t_end={steps * dt!r}"]
    for s in sets(n):
        args += ["--set", s]
    start = time.monotonic()
    p = subprocess.Popen(args, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    _, status, usage = os.wait4(p.pid, 0)
    wall = time.monotonic() - start
    err = p.stderr.read()
    p.returncode = os.waitstatus_to_exitcode(status)
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(args)} exited {p.returncode}\n{err[-3000:]}")
    s = json.load(open(os.path.join(d, "summary.json")))
    facts = max(1, s.get("factorizations", 1))
    r = {
        "case": case, "size": n, "dofs": s["dofs"], "cells": s["cells"], "steps": s["steps"],
        "newton": s["newton_iterations"], "factorizations": s.get("factorizations", ""),
        "wall_s": s["wall_s"], "process_s": round(wall, 3),
        "per_step_s": s["wall_s"] / s["steps"],
        "assembly_s": s["assembly_s"], "factor_s": s["factor_s"],
        "per_factorization_s": s["factor_s"] / facts, "solve_s": s["solve_s"],
        "per_solve_s": s["solve_s"] / max(1, s["newton_iterations"]),
        # the factorizations and triangular solves the run made, per step
        "floor_per_step_s": (s["factor_s"] + s["solve_s"]) / s["steps"],
        "peak_gb": usage.ru_maxrss / 1024 ** 2,
        # Krylov iterations (the iterative cases' outer FGMRES iterations)
        "gmres": s.get("gmres_iterations", 0),
    }
    json.dump(r, open(row, "w"))
    return r


def slope(points):
    """Least-squares slope and intercept of log y against log x."""
    xs = [math.log(x) for x, _ in points]
    ys = [math.log(y) for _, y in points]
    mx, my = sum(xs) / len(xs), sum(ys) / len(ys)
    sxx = sum((x - mx) ** 2 for x in xs)
    b = sum((x - mx) * (y - my) for x, y in zip(xs, ys)) / sxx
    return b, my - b * mx


def predict(rows, key, dofs):
    """The power law through the last two rows, at `dofs`."""
    (a, b) = rows[-2:]
    e = math.log(b[key] / a[key]) / math.log(b["dofs"] / a["dofs"])
    return b[key] * (dofs / b["dofs"]) ** max(e, 1.0)


def fits(case, rows, next_size, max_gb, max_s):
    """Whether the next size is predicted to fit; (ok, reason)."""
    if len(rows) < 2:
        return True, ""
    (a, b) = rows[-2:]
    grow = math.log(b["dofs"] / a["dofs"]) / math.log(b["size"] / a["size"])
    dofs = b["dofs"] * (next_size / b["size"]) ** grow
    gb = predict(rows, "peak_gb", dofs)
    secs = predict(rows, "process_s", dofs)
    if gb > max_gb:
        return False, f"size {next_size} (~{dofs:.0f} DOFs) predicted {gb:.1f} GB > {max_gb} GB"
    if secs > max_s:
        return False, f"size {next_size} (~{dofs:.0f} DOFs) predicted {secs:.0f} s > {max_s} s"
    return True, ""


def against(path, rows):
    """Markdown tables: each '-iterative' case's rows beside the direct case's rows of
    the same DOFs read from `path`."""
    direct = {}
    with open(path) as f:
        for r in csv.DictReader(f):
            direct[(r["case"], int(r["dofs"]))] = r
    md = [f"## Iterative against direct (direct rows from `{os.path.relpath(path, ROOT)}`)", ""]
    for case in sorted({r["case"] for r in rows if r["case"].endswith("-iterative")}):
        base = case[: -len("-iterative")]
        md += [f"### {case} against {base}", "",
               "| DOFs | wall per step, direct [s] | iterative [s] | direct / iterative"
               " | peak memory, direct [GB] | iterative [GB] | Newton, direct / iterative"
               " | GMRES per correction |",
               "|---|---|---|---|---|---|---|---|"]
        for r in (r for r in rows if r["case"] == case):
            d = direct.get((base, r["dofs"]))
            per = r.get("gmres", 0) / max(1, r["newton"])
            if d is None:
                md.append(f"| {r['dofs']} | — | {r['per_step_s']:.3f} | — | — | "
                          f"{r['peak_gb']:.2f} | — / {r['newton']} | {per:.1f} |")
                continue
            ws, gb = float(d["per_step_s"]), float(d["peak_gb"])
            md.append(f"| {r['dofs']} | {ws:.3f} | {r['per_step_s']:.3f} | "
                      f"{ws / r['per_step_s']:.2f} | {gb:.2f} | {r['peak_gb']:.2f} | "
                      f"{d['newton']} / {r['newton']} | {per:.1f} |")
        md.append("")
    return md


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=os.path.join(ROOT, "runs", "results", "cost-growth"))
    ap.add_argument("--cases", nargs="*", default=list(CASES))
    ap.add_argument("--max-gb", type=float, default=20.0)
    ap.add_argument("--max-run-s", type=float, default=900.0)
    ap.add_argument("--fit-from", type=float, default=2e4)
    ap.add_argument("--quick", action="store_true", help="three small meshes per case")
    ap.add_argument("--reuse", action="store_true", help="read back the runs already in --out")
    ap.add_argument("--against", help="a cost-growth.csv of the direct runs: side-by-side "
                    "tables of each '-iterative' case against its direct case at equal DOFs")
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    rows, stops = [], {}
    for case in a.cases:
        sizes = QUICK_SIZES[case] if a.quick else CASES[case][4]
        mine = []
        for n in sizes:
            ok, why = fits(case, mine, n, a.max_gb, a.max_run_s)
            if not ok:
                stops[case] = why
                break
            try:
                r = run_point(case, n, a.out, a.reuse)
            except SystemExit as e:
                # a run that fails (refused by its memory check, or worse) ends the case
                lines = [x for x in str(e).splitlines()[1:] if x.strip()]
                stops[case] = f"size {n} failed: " + " / ".join(lines[:3])
                print(f"{case} {n}: failed\n{e}", file=sys.stderr, flush=True)
                break
            mine.append(r)
            print(f"{case} {n}: {r['dofs']} DOFs, {r['per_step_s']:.3f} s/step, "
                  f"{r['per_factorization_s']:.3f} s/factorization, {r['peak_gb']:.2f} GB",
                  file=sys.stderr, flush=True)
        else:
            stops[case] = "the largest size listed"
        rows += mine
    keys = list(rows[0])
    with open(os.path.join(a.out, "cost-growth.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    fitted = {}
    md = ["# Cost growth against DOFs", "",
          f"`python3 runs/studies/cost_growth.py` (binaries: {BIN}); steps per run: "
          + ", ".join(f"{c} {CASES[c][2]}" for c in a.cases) + ".", ""]
    for case in a.cases:
        mine = [r for r in rows if r["case"] == case]
        md += [f"## {case}", "",
               "| size | DOFs | Newton | factorizations | wall per step [s] | per factorization [s]"
               " | per solve [s] | factor + solves per step [s] | wall / that | assembly [s]"
               " | peak memory [GB] |",
               "|---|---|---|---|---|---|---|---|---|---|---|"]
        for r in mine:
            md.append(f"| {r['size']} | {r['dofs']} | {r['newton']} | {r['factorizations']} | "
                      f"{r['per_step_s']:.3f} | {r['per_factorization_s']:.3f} | "
                      f"{r['per_solve_s']:.4f} | {r['floor_per_step_s']:.3f} | "
                      f"{r['per_step_s'] / r['floor_per_step_s']:.2f} | {r['assembly_s']:.3f} | "
                      f"{r['peak_gb']:.3f} |")
        big = [r for r in mine if r["dofs"] >= a.fit_from]
        md.append("")
        if len(big) >= 2:
            f = {k: slope([(r["dofs"], r[k]) for r in big])
                 for k in ("per_step_s", "per_factorization_s", "peak_gb")}
            fitted[case] = (f, big)
            md.append(f"Fitted exponents over {len(big)} points with at least {a.fit_from:.0f} "
                      f"DOFs: wall per step ∝ DOFs^{f['per_step_s'][0]:.2f}, one factorization "
                      f"∝ DOFs^{f['per_factorization_s'][0]:.2f}, peak memory ∝ "
                      f"DOFs^{f['peak_gb'][0]:.2f}.")
        md += ["", f"Stopped: {stops[case]}.", ""]
    if a.against:
        md += against(a.against, rows)
    open(os.path.join(a.out, "cost-growth.md"), "w").write("\n".join(md))
    print("\n".join(md))
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
        fig, axes = plt.subplots(1, 2, figsize=(10, 4))
        for case in a.cases:
            mine = [r for r in rows if r["case"] == case]
            for ax, key in zip(axes, ("per_step_s", "peak_gb")):
                line, = ax.loglog([r["dofs"] for r in mine], [r[key] for r in mine], "o-",
                                  label=case)
                if case in fitted:
                    (e, c), big = fitted[case][0][key], fitted[case][1]
                    xs = [big[0]["dofs"], big[-1]["dofs"]]
                    ax.loglog(xs, [math.exp(c) * x ** e for x in xs], "--",
                              color=line.get_color(), label=f"{case}: DOFs^{e:.2f}")
        axes[0].set_ylabel("wall time per step [s]")
        axes[1].set_ylabel("peak resident memory [GB]")
        for ax in axes:
            ax.set_xlabel("DOFs")
            ax.grid(True, which="both", alpha=0.3)
            ax.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(os.path.join(a.out, "cost-growth.svg"))
    except ImportError:
        pass


if __name__ == "__main__":
    main()
