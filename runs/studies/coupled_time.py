#!/usr/bin/env python3
"""Where a coupled run's time goes (issue 13, item 5): per process the time it had a
request in hand (busy) and sat idle, the coupler's own time (launch, mapping, logging),
the exchange's share and the overlap of the processes, from `coupler run`'s summary.json;
for the one-way tube with the processes overlapped (`coupling.overlap`, the default) and
one at a time, and for the two-way ALE scenes.

    python3 runs/studies/coupled_time.py [--out runs/results/coupled-time] [--repeat 2]

Binaries: FSI_BIN (default target/release). Each case runs `--repeat` times, alternating
the overlapped and the one-at-a-time one-way runs so that the machine's drift falls on
both. Writes coupled-time.md and coupled-time.csv.
"""
import argparse
import csv
import json
import os
import subprocess

from added_mass import BIN, ROOT

COUPLER = os.path.join(BIN, "coupler")

TUBE_FINE = ["fluid.mesh.cells=[4, 4, 8]", "solid.mesh.cells=[2, 8, 8]"]
CASES = [
    # name, scene, sets
    ("one-way tube, overlapped", "runs/fsi-tube.toml", []),
    ("one-way tube, in turn", "runs/fsi-tube.toml", ["coupling.overlap=false"]),
    ("one-way tube 4x4x8, overlapped", "runs/fsi-tube.toml", TUBE_FINE),
    ("one-way tube 4x4x8, in turn", "runs/fsi-tube.toml", TUBE_FINE + ["coupling.overlap=false"]),
    ("one-way tube 4x4x8, overlapped, 1 thread each", "runs/fsi-tube.toml",
     TUBE_FINE + ["scene.threads=1"]),
    ("ALE tube (implicit)", "runs/fsi-tube-ale.toml", []),
    ("ALE channel 2D (implicit)", "runs/fsi-channel-2d.toml", []),
]


def run(scene, sets, out):
    args = [COUPLER, "run", os.path.join(ROOT, scene), "--out", out]
    for s in sets:
        args += ["--set", s]
    p = subprocess.run(args, capture_output=True, text=True)
    if p.returncode != 0:
        raise SystemExit(f"{' '.join(args)}\n{p.stderr[-3000:]}")
    return json.load(open(os.path.join(out, "summary.json")))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", default=os.path.join(ROOT, "runs", "results", "coupled-time"))
    ap.add_argument("--repeat", type=int, default=2)
    a = ap.parse_args()
    os.makedirs(a.out, exist_ok=True)
    rows = []
    for r in range(a.repeat):
        for name, scene, sets in CASES:
            s = run(scene, sets, os.path.join(a.out, "runs", f"{len(rows)}"))
            procs = s["processes"]
            row = {"case": name, "repeat": r + 1, "wall_s": s["wall_s"],
                   "coupler_s": s["coupler_s"], "overlap_s": s["overlap_s"],
                   "exchange_s": s["exchange_s"], "exchange_share": s["exchange_share"],
                   "iterations": s.get("coupling_iterations", 0)}
            for p in ("fluid", "solid", "grid"):
                if p in procs:
                    row[f"{p}_busy_s"] = procs[p]["busy_s"]
                    row[f"{p}_idle_s"] = procs[p]["idle_s"]
                    row[f"{p}_dofs"] = procs[p]["summary"].get("dofs", "")
            rows.append(row)
            print(json.dumps(row), flush=True)
    keys = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with open(os.path.join(a.out, "coupled-time.csv"), "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=keys)
        w.writeheader()
        w.writerows(rows)
    g = lambda r, k: f"{r[k]:.2f}" if isinstance(r.get(k), float) else "–"  # noqa: E731
    md = ["# Where a coupled run's time goes", "",
          f"`python3 runs/studies/coupled_time.py` (binaries: {BIN}), each case {a.repeat}×. "
          "busy: a request in the process's hands; idle: the wall time less busy; coupler: "
          "the wall time less every wait (launch, mapping, logging); overlap: busy time beyond "
          "the waits (processes working at once).", "",
          "| case | run | wall [s] | fluid busy / idle [s] | solid busy / idle [s] | grid busy / idle [s] "
          "| coupler [s] | overlap [s] | exchange | coupling iterations |",
          "|---|---|---|---|---|---|---|---|---|---|"]
    for r in rows:
        md.append(f"| {r['case']} | {r['repeat']} | {r['wall_s']:.2f} | "
                  f"{g(r, 'fluid_busy_s')} / {g(r, 'fluid_idle_s')} | "
                  f"{g(r, 'solid_busy_s')} / {g(r, 'solid_idle_s')} | "
                  f"{g(r, 'grid_busy_s')} / {g(r, 'grid_idle_s')} | {r['coupler_s']:.2f} | "
                  f"{r['overlap_s']:.2f} | {100 * r['exchange_share']:.2f} % | {r['iterations']} |")
    open(os.path.join(a.out, "coupled-time.md"), "w").write("\n".join(md) + "\n")
    print("\n".join(md))


if __name__ == "__main__":
    main()
