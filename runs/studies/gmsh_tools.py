"""What the gmsh mesh scripts share: a size field refined towards curves, and writing
the mesh as ASCII MSH 4.1 (what the fluid reads)."""
import gmsh


def refine_towards(curves, near, size, dist_min, dist_max):
    """Element size `near` within `dist_min` of `curves`, growing to `size` at
    `dist_max`, and nothing else setting the size."""
    field = gmsh.model.mesh.field
    d = field.add("Distance")
    field.setNumbers(d, "CurvesList", curves)
    th = field.add("Threshold")
    field.setNumber(th, "InField", d)
    field.setNumber(th, "SizeMin", near)
    field.setNumber(th, "SizeMax", size)
    field.setNumber(th, "DistMin", dist_min)
    field.setNumber(th, "DistMax", dist_max)
    field.setAsBackgroundMesh(th)
    gmsh.option.setNumber("Mesh.MeshSizeExtendFromBoundary", 0)
    gmsh.option.setNumber("Mesh.MeshSizeFromPoints", 0)
    gmsh.option.setNumber("Mesh.MeshSizeFromCurvature", 0)


def write_msh41(path):
    """Write the model's mesh to `path` as ASCII MSH 4.1 and close gmsh."""
    gmsh.option.setNumber("Mesh.MshFileVersion", 4.1)
    gmsh.option.setNumber("Mesh.Binary", 0)
    gmsh.write(path)
    gmsh.finalize()
