"""One `fluid run` of a scene for the study scripts: the scene's t_end and steps set, the
`--set` keys given, its summary and boundaries.csv rows read back."""
import csv
import json
import os
import subprocess

from added_mass import BIN

FLUID = os.path.join(BIN, "fluid")


def fluid_run(scene, out, t_end, steps, sets=(), reuse=False):
    """Run `scene` into `out` (or, with `reuse`, take the run already there) and return
    (summary.json, the rows of boundaries.csv)."""
    args = [FLUID, "run", scene, "--out", out,
            "--set", f"scene.t_end={t_end!r}", "--set", f"scene.steps={steps}"]
    for s in sets:
        args += ["--set", s]
    if not (reuse and os.path.exists(os.path.join(out, "summary.json"))):
        p = subprocess.run(args, capture_output=True, text=True)
        if p.returncode != 0:
            raise SystemExit(f"{' '.join(args)}\n{p.stderr[-4000:]}")
    summary = json.load(open(os.path.join(out, "summary.json")))
    with open(os.path.join(out, "boundaries.csv")) as f:
        return summary, list(csv.DictReader(f))
