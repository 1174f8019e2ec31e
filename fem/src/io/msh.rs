//! Gmsh MSH 4.1 (ASCII). Physical groups become regions: physical groups of the mesh
//! dimension are cell regions, those one dimension lower are boundary regions, and
//! `$PhysicalNames` gives their names.
//!
//! Writing: one entity per region, all nodes in one block, one element block per region.
//! Reading: quadratic cells (triangle6, quad9, tetra10, hexahedron27); boundary elements
//! (linear or quadratic) are matched to cell facets by their vertices. Node order is
//! converted between Gmsh's and VTK's (they differ for tetra10 and hexahedron27).

use crate::element::CellShape;
use crate::mesh::{Mesh, Region};
use crate::Error;
use std::collections::{BTreeMap, HashMap};
use std::fmt::Write as _;
use std::path::Path;

/// `vtk[k] = gmsh[GMSH_TO_VTK[k]]`
fn gmsh_to_vtk(shape: CellShape) -> Option<&'static [usize]> {
    match shape {
        CellShape::Tet => Some(&[0, 1, 2, 3, 4, 5, 6, 7, 9, 8]),
        CellShape::Hex => Some(&[
            0, 1, 2, 3, 4, 5, 6, 7, 8, 11, 13, 9, 16, 18, 19, 17, 10, 12, 14, 15, 22, 23, 21, 24,
            20, 25, 26,
        ]),
        _ => None,
    }
}

/// `gmsh[k] = vtk[VTK_TO_GMSH[k]]`
fn vtk_to_gmsh(shape: CellShape) -> Option<&'static [usize]> {
    match shape {
        CellShape::Tet => Some(&[0, 1, 2, 3, 4, 5, 6, 7, 9, 8]),
        CellShape::Hex => Some(&[
            0, 1, 2, 3, 4, 5, 6, 7, 8, 11, 16, 9, 17, 10, 18, 19, 12, 15, 13, 14, 24, 22, 20, 21,
            23, 25, 26,
        ]),
        _ => None,
    }
}

/// Element types: (shape, vertices, nodes, quadratic)
fn gmsh_element(t: u32) -> Option<(CellShape, usize, bool)> {
    Some(match t {
        1 => (CellShape::Line, 2, false),
        8 => (CellShape::Line, 3, true),
        2 => (CellShape::Tri, 3, false),
        9 => (CellShape::Tri, 6, true),
        3 => (CellShape::Quad, 4, false),
        10 => (CellShape::Quad, 9, true),
        4 => (CellShape::Tet, 4, false),
        11 => (CellShape::Tet, 10, true),
        5 => (CellShape::Hex, 8, false),
        12 => (CellShape::Hex, 27, true),
        _ => return None,
    })
}

fn bbox(points: impl Iterator<Item = [f64; 3]>) -> String {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in points {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    format!(
        "{} {} {} {} {} {}",
        lo[0], lo[1], lo[2], hi[0], hi[1], hi[2]
    )
}

/// Write `mesh` as MSH 4.1 ASCII.
pub fn write(path: &Path, mesh: &Mesh) -> Result<(), Error> {
    let text = to_string(mesh)?;
    super::write_atomic(path, text.as_bytes())
}

pub fn to_string(mesh: &Mesh) -> Result<String, Error> {
    mesh.validate()?;
    let dim = mesh.dim();
    let shape = mesh.shape;
    let fshape = shape.facet_shape();
    for r in mesh.cell_regions.iter().chain(&mesh.boundary_regions) {
        if r.tag == 0 {
            return Err(Error::new(format!(
                "region '{}' has tag 0; MSH entity and physical tags must be positive",
                r.name
            )));
        }
    }
    let mut s = String::new();
    s.push_str("$MeshFormat\n4.1 0 8\n$EndMeshFormat\n");
    let nphys = mesh.cell_regions.len() + mesh.boundary_regions.len();
    let _ = writeln!(s, "$PhysicalNames\n{nphys}");
    for r in &mesh.boundary_regions {
        let _ = writeln!(s, "{} {} \"{}\"", dim - 1, r.tag, r.name);
    }
    for r in &mesh.cell_regions {
        let _ = writeln!(s, "{} {} \"{}\"", dim, r.tag, r.name);
    }
    s.push_str("$EndPhysicalNames\n$Entities\n");
    let nb = mesh.boundary_regions.len();
    let nc = mesh.cell_regions.len();
    let counts = if dim == 2 {
        [0, nb, nc, 0]
    } else {
        [0, 0, nb, nc]
    };
    let _ = writeln!(s, "{} {} {} {}", counts[0], counts[1], counts[2], counts[3]);
    let facet_nodes = |tag: u32| {
        mesh.boundary
            .iter()
            .filter(move |f| f.tag == tag)
            .flat_map(|f| mesh.facet_node_ids(f))
            .map(|n| mesh.nodes[n])
    };
    for r in &mesh.boundary_regions {
        let _ = writeln!(s, "{} {} 1 {} 0", r.tag, bbox(facet_nodes(r.tag)), r.tag);
    }
    for r in &mesh.cell_regions {
        let pts = (0..mesh.num_cells())
            .filter(|&c| mesh.cell_tags[c] == r.tag)
            .flat_map(|c| mesh.cell_nodes(c).to_vec())
            .map(|n| mesh.nodes[n]);
        let _ = writeln!(s, "{} {} 1 {} 0", r.tag, bbox(pts), r.tag);
    }
    s.push_str("$EndEntities\n$Nodes\n");
    let nn = mesh.nodes.len();
    let entity = mesh.cell_regions.first().map_or(1, |r| r.tag);
    let _ = writeln!(s, "1 {nn} 1 {nn}\n{dim} {entity} 0 {nn}");
    for i in 0..nn {
        let _ = writeln!(s, "{}", i + 1);
    }
    for p in &mesh.nodes {
        let _ = writeln!(s, "{} {} {}", p[0], p[1], p[2]);
    }
    s.push_str("$EndNodes\n$Elements\n");
    // element blocks are runs of equal tags, so that the cell and facet order is kept
    let runs = |tags: &[u32]| -> Vec<(u32, std::ops::Range<usize>)> {
        let mut out: Vec<(u32, std::ops::Range<usize>)> = Vec::new();
        for (i, &t) in tags.iter().enumerate() {
            match out.last_mut() {
                Some((lt, r)) if *lt == t => r.end = i + 1,
                _ => out.push((t, i..i + 1)),
            }
        }
        out
    };
    let facet_tags: Vec<u32> = mesh.boundary.iter().map(|f| f.tag).collect();
    let facet_runs = runs(&facet_tags);
    let cell_runs = runs(&mesh.cell_tags);
    let nel = mesh.num_cells() + mesh.boundary.len();
    let _ = writeln!(s, "{} {nel} 1 {nel}", facet_runs.len() + cell_runs.len());
    let mut id = 1;
    let mut element = |s: &mut String, nodes: &[usize], perm: Option<&[usize]>| {
        let _ = write!(s, "{id}");
        id += 1;
        for k in 0..nodes.len() {
            let v = perm.map_or(nodes[k], |p| nodes[p[k]]);
            let _ = write!(s, " {}", v + 1);
        }
        s.push('\n');
    };
    for (tag, r) in facet_runs {
        let _ = writeln!(s, "{} {tag} {} {}", dim - 1, fshape.gmsh_type(), r.len());
        for f in &mesh.boundary[r] {
            element(&mut s, &mesh.facet_node_ids(f), vtk_to_gmsh(fshape));
        }
    }
    for (tag, r) in cell_runs {
        let _ = writeln!(s, "{dim} {tag} {} {}", shape.gmsh_type(), r.len());
        for c in r {
            element(&mut s, mesh.cell_nodes(c), vtk_to_gmsh(shape));
        }
    }
    s.push_str("$EndElements\n");
    let untagged = (0..mesh.num_cells())
        .filter(|&c| !mesh.cell_regions.iter().any(|r| r.tag == mesh.cell_tags[c]))
        .count();
    if untagged > 0 {
        return Err(Error::new(format!(
            "{untagged} cells have a tag without a named cell region"
        )));
    }
    Ok(s)
}

/// An element as read: (dimension, shape, quadratic, physical tag, node tags).
type Element = (usize, CellShape, bool, Option<u32>, Vec<u64>);

struct Lines<'a> {
    it: std::iter::Enumerate<std::str::Lines<'a>>,
    path: &'a str,
    line: usize,
}

impl<'a> Lines<'a> {
    fn next(&mut self) -> Result<&'a str, Error> {
        match self.it.next() {
            Some((i, l)) => {
                self.line = i + 1;
                Ok(l.trim())
            }
            None => Err(Error::new(format!(
                "{}: unexpected end of file after line {}",
                self.path, self.line
            ))),
        }
    }

    fn err(&self, msg: impl std::fmt::Display) -> Error {
        Error::new(format!("{}:{}: {msg}", self.path, self.line))
    }

    fn numbers<T: std::str::FromStr>(&mut self, min: usize) -> Result<Vec<T>, Error> {
        let l = self.next()?;
        let v: Result<Vec<T>, _> = l.split_whitespace().map(|t| t.parse::<T>()).collect();
        match v {
            Ok(v) if v.len() >= min => Ok(v),
            Ok(v) => Err(self.err(format!(
                "expected at least {min} numbers, found {}",
                v.len()
            ))),
            Err(_) => Err(self.err(format!("expected numbers, found '{l}'"))),
        }
    }
}

/// Read an MSH 4.1 ASCII file.
pub fn read(path: &Path) -> Result<Mesh, Error> {
    let text = super::read_text(path)?;
    from_str(&text, &path.display().to_string())
}

pub fn from_str(text: &str, name: &str) -> Result<Mesh, Error> {
    let mut lines = Lines {
        it: text.lines().enumerate(),
        path: name,
        line: 0,
    };
    let mut phys_names: HashMap<(usize, u32), String> = HashMap::new();
    let mut entity_phys: HashMap<(usize, i64), u32> = HashMap::new();
    let mut node_index: HashMap<u64, usize> = HashMap::new();
    let mut nodes: Vec<[f64; 3]> = Vec::new();
    // (dim, shape, physical tag, node ids)
    let mut elements: Vec<Element> = Vec::new();
    let mut saw_format = false;
    while let Some((i, l)) = lines.it.next() {
        lines.line = i + 1;
        let l = l.trim();
        match l {
            "$MeshFormat" => {
                let v: Vec<String> = lines
                    .next()?
                    .split_whitespace()
                    .map(str::to_string)
                    .collect();
                if v.len() < 2 || !v[0].starts_with('4') {
                    return Err(lines.err(format!(
                        "MSH version {} is not supported (allowed: 4.1; in Gmsh save with Mesh.MshFileVersion = 4.1)",
                        v.first().map_or("?", |s| s.as_str())
                    )));
                }
                if v[1] != "0" {
                    return Err(lines.err(
                        "binary MSH is not supported (allowed: ASCII; in Gmsh set Mesh.Binary = 0)",
                    ));
                }
                saw_format = true;
            }
            "$PhysicalNames" => {
                let n: Vec<usize> = lines.numbers(1)?;
                for _ in 0..n[0] {
                    let l = lines.next()?;
                    let mut it = l.splitn(3, char::is_whitespace);
                    let d = it.next().and_then(|t| t.parse::<usize>().ok());
                    let t = it.next().and_then(|t| t.parse::<u32>().ok());
                    let nm = it.next().map(|s| s.trim().trim_matches('"').to_string());
                    match (d, t, nm) {
                        (Some(d), Some(t), Some(nm)) => {
                            phys_names.insert((d, t), nm);
                        }
                        _ => return Err(lines.err(format!("bad physical name line '{l}'"))),
                    }
                }
            }
            "$Entities" => {
                let c: Vec<usize> = lines.numbers(4)?;
                for (d, &count) in c.iter().enumerate().take(4) {
                    for _ in 0..count {
                        let v: Vec<f64> = lines.numbers(1)?;
                        let tag = v[0] as i64;
                        let at = if d == 0 { 4 } else { 7 };
                        let np = *v.get(at).ok_or_else(|| lines.err("short entity line"))? as usize;
                        if np > 0 {
                            let p = *v
                                .get(at + 1)
                                .ok_or_else(|| lines.err("short entity line"))?;
                            entity_phys.insert((d, tag), p.abs() as u32);
                        }
                    }
                }
            }
            "$Nodes" => {
                let h: Vec<u64> = lines.numbers(4)?;
                let blocks = h[0];
                // counts from the file reserve no more than its lines can hold (a
                // damaged count is an error when the lines run out, not an allocation)
                let lines_left = text.len() / 2;
                nodes.reserve((h[1] as usize).min(lines_left));
                for _ in 0..blocks {
                    let b: Vec<i64> = lines.numbers(4)?;
                    // parametric coordinates, if any, follow x y z on the same line and are ignored
                    let count = b[3] as usize;
                    let mut tags = Vec::with_capacity(count.min(lines_left));
                    for _ in 0..count {
                        let t: Vec<u64> = lines.numbers(1)?;
                        tags.push(t[0]);
                    }
                    for t in tags {
                        let x: Vec<f64> = lines.numbers(3)?;
                        node_index.insert(t, nodes.len());
                        nodes.push([x[0], x[1], x[2]]);
                    }
                }
            }
            "$Elements" => {
                let h: Vec<u64> = lines.numbers(4)?;
                for _ in 0..h[0] {
                    let b: Vec<i64> = lines.numbers(4)?;
                    let (edim, etag, etype, count) = (b[0] as usize, b[1], b[2] as u32, b[3]);
                    let info = gmsh_element(etype);
                    let phys = entity_phys.get(&(edim, etag)).copied();
                    for _ in 0..count {
                        let v: Vec<u64> = lines.numbers(2)?;
                        if let Some((shape, nn, quad)) = info {
                            if v.len() != nn + 1 {
                                return Err(lines.err(format!(
                                    "element {} of type {etype} has {} nodes, expected {nn}",
                                    v[0],
                                    v.len() - 1
                                )));
                            }
                            elements.push((edim, shape, quad, phys, v[1..].to_vec()));
                        }
                    }
                }
            }
            _ => {}
        }
    }
    if !saw_format {
        return Err(Error::new(format!(
            "{name}: no $MeshFormat section: not a Gmsh MSH file"
        )));
    }
    let dim = elements.iter().map(|e| e.0).max().ok_or_else(|| {
        Error::new(format!("{name}: no elements of a supported type (line3, triangle6, quad9, tetra10, hexahedron27)"))
    })?;
    let cell_shapes: std::collections::BTreeSet<_> = elements
        .iter()
        .filter(|e| e.0 == dim)
        .map(|e| (e.1, e.2))
        .collect();
    if cell_shapes.len() != 1 {
        return Err(Error::new(format!(
            "{name}: the {dim}D elements mix shapes {:?}; one quadratic cell shape is allowed",
            cell_shapes
        )));
    }
    let (shape, quadratic) = *cell_shapes.iter().next().expect("one shape");
    if shape.dim() < 2 {
        return Err(Error::new(format!(
            "{name}: the highest-dimensional elements are {}s; allowed 2D cells (triangles, quadrilaterals) or 3D cells (tetrahedra, hexahedra)",
            shape.name()
        )));
    }
    if !quadratic {
        return Err(Error::new(format!(
            "{name}: the {} cells are linear; the elements need quadratic geometry (in Gmsh mesh with -order 2, or Mesh.ElementOrder = 2)",
            shape.name()
        )));
    }
    let node = |t: u64| -> Result<usize, Error> {
        node_index
            .get(&t)
            .copied()
            .ok_or_else(|| Error::new(format!("{name}: element refers to undefined node {t}")))
    };
    let mut cells = Vec::new();
    let mut cell_tags = Vec::new();
    let perm = gmsh_to_vtk(shape);
    let mut facets = Vec::new();
    for (edim, eshape, _, phys, ids) in &elements {
        if *edim == dim {
            let g: Vec<usize> = ids.iter().map(|&t| node(t)).collect::<Result<_, _>>()?;
            for k in 0..g.len() {
                cells.push(perm.map_or(g[k], |p| g[p[k]]));
            }
            cell_tags.push(phys.unwrap_or(0));
        } else if *edim + 1 == dim && *eshape == shape.facet_shape() {
            if let Some(tag) = phys {
                let nv = eshape.num_vertices();
                let verts: Vec<usize> = ids[..nv]
                    .iter()
                    .map(|&t| node(t))
                    .collect::<Result<_, _>>()?;
                facets.push((verts, *tag));
            }
        }
    }
    let mut cell_regions: BTreeMap<u32, String> = BTreeMap::new();
    for &t in &cell_tags {
        cell_regions.entry(t).or_insert_with(|| {
            phys_names.get(&(dim, t)).cloned().unwrap_or_else(|| {
                if t == 0 {
                    "default".into()
                } else {
                    format!("region{t}")
                }
            })
        });
    }
    let mut boundary_regions: BTreeMap<u32, String> = BTreeMap::new();
    for (_, t) in &facets {
        boundary_regions.entry(*t).or_insert_with(|| {
            phys_names
                .get(&(dim - 1, *t))
                .cloned()
                .unwrap_or_else(|| format!("boundary{t}"))
        });
    }
    let mut mesh = Mesh {
        shape,
        nodes,
        cells,
        cell_tags,
        cell_regions: cell_regions
            .into_iter()
            .map(|(tag, name)| Region { tag, name })
            .collect(),
        boundary: Vec::new(),
        boundary_regions: boundary_regions
            .into_iter()
            .map(|(tag, name)| Region { tag, name })
            .collect(),
    };
    mesh.attach_boundary(&facets).map_err(|e| e.context(name))?;
    mesh.validate().map_err(|e| e.context(name))?;
    Ok(mesh)
}
