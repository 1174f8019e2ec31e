"""Body-fitted meshes of the closed channel 2.2 x 0.41 of runs/fd-moving-cylinder-2d.toml
with a thin rigid plate (zero thickness) across the flow: upright, length 0.1, centred at
(CX, CY); gmsh MSH 4.1, quadratic triangles; the plate is a crack (both ends open), both
sides in the region "plate"; regions inlet, outlet, ymin, ymax.

    .venv/bin/python runs/studies/translating_plate_mesh.py OUT.msh SIZE PLATE_SIZE [CX CY]

SIZE is the element size away from the plate, PLATE_SIZE on it.
"""
import sys

from gmsh_tools import plate_in_channel

LENGTH = 0.1

if __name__ == "__main__":
    a = sys.argv[1:]
    cx, cy = (float(a[3]), float(a[4])) if len(a) > 4 else (1.1, 0.205)
    ends = [(cx, cy - LENGTH / 2), (cx, cy + LENGTH / 2)]
    plate_in_channel(a[0], "translating-plate", 2.2, 0.41, ends, ends, float(a[1]), float(a[2]),
                     0.02, 0.3)
