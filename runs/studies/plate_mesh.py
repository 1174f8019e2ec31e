"""Body-fitted meshes of a channel 3 x 1 with a thin rigid plate (zero thickness) hinged on
its lower wall at (1, 0), length 0.5, at `ANGLE_DEG` from the +x axis: gmsh MSH 4.1,
quadratic triangles; the plate is a crack (its nodes doubled by gmsh's Crack plugin, the
tip shared), both sides in the region "plate"; regions inlet, outlet, ymin, ymax.

    .venv/bin/python runs/studies/plate_mesh.py OUT.msh ANGLE_DEG SIZE [PLATE_SIZE]

SIZE is the element size away from the plate, PLATE_SIZE on it (default SIZE / 2).
"""
import math
import sys

import gmsh
from gmsh_tools import refine_towards, write_msh41


def mesh(path, angle_deg, size, near):
    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add("plate")
    occ = gmsh.model.occ
    rect = occ.addRectangle(0.0, 0.0, 0.0, 3.0, 1.0)
    a = math.radians(angle_deg)
    tip = (1.0 + 0.5 * math.cos(a), 0.5 * math.sin(a))
    line = occ.addLine(occ.addPoint(1.0, 0.0, 0.0), occ.addPoint(tip[0], tip[1], 0.0))
    occ.fragment([(2, rect)], [(1, line)])
    occ.synchronize()
    groups = {"inlet": [], "outlet": [], "ymin": [], "ymax": [], "plate": []}
    for _, t in gmsh.model.getEntities(1):
        x, y, _ = occ.getCenterOfMass(1, t)
        if abs(x) < 1e-9:
            groups["inlet"].append(t)
        elif abs(x - 3.0) < 1e-9:
            groups["outlet"].append(t)
        elif abs(y) < 1e-9:
            groups["ymin"].append(t)
        elif abs(y - 1.0) < 1e-9:
            groups["ymax"].append(t)
        else:
            groups["plate"].append(t)
    tags = {}
    for name, ts in groups.items():
        assert ts, name
        tags[name] = gmsh.model.addPhysicalGroup(1, ts)
        gmsh.model.setPhysicalName(1, tags[name], name)
    surfaces = [t for _, t in gmsh.model.getEntities(2)]
    gmsh.model.setPhysicalName(2, gmsh.model.addPhysicalGroup(2, surfaces), "fluid")
    tip_point = [t for _, t in gmsh.model.getEntities(0)
                 if math.dist(gmsh.model.getValue(0, t, [])[:2], tip) < 1e-9]
    open_end = gmsh.model.addPhysicalGroup(0, tip_point)
    refine_towards(groups["plate"], near, size, 0.05, 0.5)
    gmsh.model.mesh.generate(2)
    gmsh.model.mesh.setOrder(2)
    gmsh.plugin.setNumber("Crack", "Dimension", 1)
    gmsh.plugin.setNumber("Crack", "PhysicalGroup", tags["plate"])
    gmsh.plugin.setNumber("Crack", "OpenBoundaryPhysicalGroup", open_end)
    gmsh.plugin.run("Crack")
    gmsh.model.removePhysicalGroups([(0, open_end)])
    write_msh41(path)


if __name__ == "__main__":
    size = float(sys.argv[3])
    near = float(sys.argv[4]) if len(sys.argv) > 4 else size / 2
    mesh(sys.argv[1], float(sys.argv[2]), size, near)
