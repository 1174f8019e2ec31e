"""The two-valve cavity of paper section 5.3 (Figure 23), a simplified left ventricle:
a cavity of width 2.4 H (height 2.6 H, the flow imposed at its bottom) below two channels
of width H (the outflow channel on the left, the inflow channel on the right, 3 H long)
separated by a septum whose tip is a half circle of radius 0.2 H (the bifurcation).
The valves' closed positions, across each channel at y = 0.6 H from the outer wall to
the septum, are lines of the mesh, divided into VALVE_SEGMENTS edges, so that a closed
valve lies on element faces (section 5.3: the discontinuous pressure carries the jump).
Gmsh MSH 4.1, quadratic triangles (triangle6); regions bottom, outflow (left channel's
end), inflow (right channel's end), wall (the rest).

    .venv/bin/python runs/studies/ventricle_mesh.py OUT.msh [SIZE] [VALVE_SEGMENTS]

SIZE: the element size (default 0.1 H), VALVE_SEGMENTS: edges along each closed valve
(default 10).
"""
import sys

import gmsh
from gmsh_tools import write_msh41

H = 1.0
CAVITY = (2.4 * H, 2.6 * H)
CHANNEL = 3.0 * H
VALVE_Y = 0.6 * H


def mesh(path, size, segments):
    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add("ventricle")
    occ = gmsh.model.occ
    w, h = CAVITY
    half = w / 2
    cavity = occ.addRectangle(-half, -h + 0.2 * H, 0, w, h)
    left = occ.addRectangle(-half, 0.2 * H, 0, H, CHANNEL)
    right = occ.addRectangle(0.2 * H, 0.2 * H, 0, H, CHANNEL)
    fluid, _ = occ.fuse([(2, cavity)], [(2, left), (2, right)])
    tip = occ.addDisk(0, 0.2 * H, 0, 0.2 * H, 0.2 * H)
    fluid, _ = occ.cut(fluid, [(2, tip)])
    # the closed valves: lines of the mesh
    a = occ.addLine(occ.addPoint(-half, VALVE_Y, 0), occ.addPoint(-0.2 * H, VALVE_Y, 0))
    b = occ.addLine(occ.addPoint(0.2 * H, VALVE_Y, 0), occ.addPoint(half, VALVE_Y, 0))
    out, _ = occ.fragment(fluid, [(1, a), (1, b)])
    occ.synchronize()
    surfaces = [t for d, t in gmsh.model.getEntities(2)]
    groups = {"bottom": [], "outflow": [], "inflow": [], "wall": []}
    valves = []
    for dim, tag in gmsh.model.getEntities(1):
        x, y, _ = occ.getCenterOfMass(dim, tag)
        up, down = gmsh.model.getAdjacencies(dim, tag)
        if len(up) == 2:
            # an interior line: a closed valve's position
            valves.append(tag)
        elif abs(y - (-h + 0.2 * H)) < 1e-9:
            groups["bottom"].append(tag)
        elif abs(y - (0.2 * H + CHANNEL)) < 1e-9:
            groups["outflow" if x < 0 else "inflow"].append(tag)
        else:
            groups["wall"].append(tag)
    assert len(valves) == 2, valves
    for name, tags in groups.items():
        assert tags, name
        gmsh.model.setPhysicalName(1, gmsh.model.addPhysicalGroup(1, tags), name)
    gmsh.model.setPhysicalName(2, gmsh.model.addPhysicalGroup(2, surfaces), "fluid")
    for v in valves:
        gmsh.model.mesh.setTransfiniteCurve(v, segments + 1)
    gmsh.option.setNumber("Mesh.MeshSizeMax", size)
    gmsh.option.setNumber("Mesh.MeshSizeMin", size / 4)
    gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 12)
    gmsh.model.mesh.generate(2)
    gmsh.model.mesh.setOrder(2)
    write_msh41(path)


if __name__ == "__main__":
    size = float(sys.argv[2]) if len(sys.argv) > 2 else 0.1
    segments = int(sys.argv[3]) if len(sys.argv) > 3 else 10
    mesh(sys.argv[1], size, segments)
