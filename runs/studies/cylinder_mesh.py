"""Body-fitted meshes of the Schäfer-Turek cylinder benchmark (channel 2.2 x 0.41, cylinder
of diameter 0.1 at (0.2, 0.2)) as Gmsh MSH 4.1, quadratic triangles (triangle6: the nodes on
the cylinder lie on the circle) or, with --quad, quadratic quadrilaterals (quad9, recombined),
regions inlet, outlet, ymin, ymax (walls), cylinder.

    .venv/bin/python runs/studies/cylinder_mesh.py OUT.msh SIZE [CYLINDER_SIZE [CX CY]] [--quad]

SIZE is the element size away from the cylinder, CYLINDER_SIZE on it (default SIZE / 4);
CX CY the cylinder's centre (default 0.2 0.2).
"""
import sys

import gmsh
from gmsh_tools import refine_towards, write_msh41


def mesh(path, size, near, centre=(0.2, 0.2), quad=False):
    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add("cylinder")
    occ = gmsh.model.occ
    rect = occ.addRectangle(0.0, 0.0, 0.0, 2.2, 0.41)
    disk = occ.addDisk(centre[0], centre[1], 0.0, 0.05, 0.05)
    out, _ = occ.cut([(2, rect)], [(2, disk)])
    occ.synchronize()
    surface = out[0][1]
    groups = {"inlet": [], "outlet": [], "ymin": [], "ymax": [], "cylinder": []}
    for dim, tag in gmsh.model.getBoundary(out, oriented=False):
        x, y, _ = gmsh.model.occ.getCenterOfMass(dim, tag)
        if abs(x) < 1e-6:
            groups["inlet"].append(tag)
        elif abs(x - 2.2) < 1e-6:
            groups["outlet"].append(tag)
        elif abs(y) < 1e-6:
            groups["ymin"].append(tag)
        elif abs(y - 0.41) < 1e-6:
            groups["ymax"].append(tag)
        else:
            groups["cylinder"].append(tag)
    for name, tags in groups.items():
        assert tags, name
        gmsh.model.setPhysicalName(1, gmsh.model.addPhysicalGroup(1, tags), name)
    gmsh.model.setPhysicalName(2, gmsh.model.addPhysicalGroup(2, [surface]), "fluid")
    # finer towards the cylinder
    refine_towards(groups["cylinder"], near, size, 0.02, 0.3)
    if quad:
        # quadrilaterals: frontal-Delaunay for quads, recombined (Blossom), all quad9
        gmsh.option.setNumber("Mesh.Algorithm", 8)
        gmsh.option.setNumber("Mesh.RecombinationAlgorithm", 1)
        gmsh.option.setNumber("Mesh.RecombineAll", 1)
        gmsh.option.setNumber("Mesh.SecondOrderIncomplete", 0)
    gmsh.model.mesh.generate(2)
    gmsh.model.mesh.setOrder(2)
    write_msh41(path)


if __name__ == "__main__":
    quad = "--quad" in sys.argv
    args = [a for a in sys.argv if a != "--quad"]
    size = float(args[2])
    near = float(args[3]) if len(args) > 3 else size / 4
    centre = (float(args[4]), float(args[5])) if len(args) > 5 else (0.2, 0.2)
    mesh(args[1], size, near, centre, quad)
