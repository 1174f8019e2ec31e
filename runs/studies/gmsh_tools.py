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


def plate_in_channel(path, name, width, height, ends, open_ends, size, near, dist_min, dist_max):
    """A channel `width` x `height` (lower left corner at the origin) with a thin plate
    (zero thickness) from `ends[0]` to `ends[1]`, quadratic triangles refined towards
    it, written to `path`: the plate a crack (its nodes doubled by gmsh's Crack plugin,
    the points `open_ends` — of `ends` — left shared: a plate's free ends), both sides in
    the region "plate"; regions inlet (x = 0), outlet (x = width), ymin, ymax."""
    gmsh.initialize()
    gmsh.option.setNumber("General.Terminal", 0)
    gmsh.model.add(name)
    occ = gmsh.model.occ
    rect = occ.addRectangle(0.0, 0.0, 0.0, width, height)
    line = occ.addLine(*(occ.addPoint(x, y, 0.0) for x, y in ends))
    occ.fragment([(2, rect)], [(1, line)])
    occ.synchronize()
    groups = {"inlet": [], "outlet": [], "ymin": [], "ymax": [], "plate": []}
    for _, t in gmsh.model.getEntities(1):
        x, y, _ = occ.getCenterOfMass(1, t)
        if abs(x) < 1e-9:
            groups["inlet"].append(t)
        elif abs(x - width) < 1e-9:
            groups["outlet"].append(t)
        elif abs(y) < 1e-9:
            groups["ymin"].append(t)
        elif abs(y - height) < 1e-9:
            groups["ymax"].append(t)
        else:
            groups["plate"].append(t)
    tags = {}
    for group, ts in groups.items():
        assert ts, group
        tags[group] = gmsh.model.addPhysicalGroup(1, ts)
        gmsh.model.setPhysicalName(1, tags[group], group)
    surfaces = [t for _, t in gmsh.model.getEntities(2)]
    gmsh.model.setPhysicalName(2, gmsh.model.addPhysicalGroup(2, surfaces), "fluid")
    points = [t for _, t in gmsh.model.getEntities(0)
              if any(abs(gmsh.model.getValue(0, t, [])[0] - x) < 1e-9
                     and abs(gmsh.model.getValue(0, t, [])[1] - y) < 1e-9 for x, y in open_ends)]
    assert len(points) == len(open_ends), points
    open_group = gmsh.model.addPhysicalGroup(0, points)
    refine_towards(groups["plate"], near, size, dist_min, dist_max)
    gmsh.model.mesh.generate(2)
    gmsh.model.mesh.setOrder(2)
    gmsh.plugin.setNumber("Crack", "Dimension", 1)
    gmsh.plugin.setNumber("Crack", "PhysicalGroup", tags["plate"])
    gmsh.plugin.setNumber("Crack", "OpenBoundaryPhysicalGroup", open_group)
    gmsh.plugin.run("Crack")
    gmsh.model.removePhysicalGroups([(0, open_group)])
    write_msh41(path)
