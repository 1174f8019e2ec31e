"""Body-fitted meshes of a channel 3 x 1 with a thin rigid plate (zero thickness) hinged on
its lower wall at (1, 0), length 0.5, at `ANGLE_DEG` from the +x axis: gmsh MSH 4.1,
quadratic triangles; the plate is a crack (its nodes doubled by gmsh's Crack plugin, the
tip shared), both sides in the region "plate"; regions inlet, outlet, ymin, ymax.

    .venv/bin/python runs/studies/plate_mesh.py OUT.msh ANGLE_DEG SIZE [PLATE_SIZE]

SIZE is the element size away from the plate, PLATE_SIZE on it (default SIZE / 2).
"""
import math
import sys

from gmsh_tools import plate_in_channel


def mesh(path, angle_deg, size, near):
    a = math.radians(angle_deg)
    tip = (1.0 + 0.5 * math.cos(a), 0.5 * math.sin(a))
    plate_in_channel(path, "plate", 3.0, 1.0, [(1.0, 0.0), tip], [tip], size, near, 0.05, 0.5)


if __name__ == "__main__":
    size = float(sys.argv[3])
    near = float(sys.argv[4]) if len(sys.argv) > 4 else size / 2
    mesh(sys.argv[1], float(sys.argv[2]), size, near)
