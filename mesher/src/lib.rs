//! Mesh generators for the geometries of the paper.
//!
//! Every generator builds a structured quadratic lattice on the parameter cube `[0,1]^d`,
//! cuts it into cells (quadrilaterals/hexahedra, or 2 triangles / 6 tetrahedra per cell as
//! in section 4.1.1), and maps *all* lattice nodes, midside nodes included, through a
//! smooth map: curved boundaries (the tube) are represented isoparametrically, not
//! faceted.
//!
//! * [`box_mesh`]: rectangle/box, faces `xmin xmax ymin ymax zmin zmax`;
//! * [`skewed_box`]: the box with its vertical edges leaning by α (Figure 11);
//! * [`beam`]: the slender beam 10×1×1 of section 4.2.2, faces `fixed` (x=0) and `loaded`
//!   (x=L) and `ymin ymax zmin zmax`;
//! * [`quarter_tube`]: the quarter thick-walled tube (Figure 17), faces `inner outer ysym
//!   (y=0) xsym (x=0) zmin zmax`, radial wall layers as cell regions;
//! * [`block`]: the beam's block with a channel's face names `inlet outlet ymin ymax
//!   zmin zmax` (generator `channel`; `origin` moves any generated mesh);
//! * [`wavy_box`]: a box with curved interior cells (for convergence tests on curved cells);
//! * [`lumen`]: the lumen of a quarter tube as an O-grid (a core square and two curved
//!   blocks to the wall; hexahedra, or 6 tetrahedra each), faces `wall xsym ysym inlet outlet` — its wall nodes
//!   coincide with the `inner` nodes of [`quarter_tube`] with the same circumferential
//!   cell count (`2 n_core`), for conforming fluid–solid interfaces;
//! * [`merge`]: glue structured blocks along coinciding faces;
//! * [`grid`]: the grid deformation of the ALE method (eq. 42–43): linear elasticity of
//!   the mesh displacement with Jacobian-based stiffening, factored once, and the moved
//!   mesh's quality;
//! * [`serve`]: the grid-deformation process of an ALE run (`mesher serve`);
//! * [`spec`]: the `mesh = { ... }` table of a scene, one meaning in every process, and
//!   the mesh it builds.
//!
//! The fluid and solid processes link this library to build a scene's generated mesh in
//! process (no mesh file step between writing a scene and running it); `mesher` the
//! binary writes the same meshes to files.

pub mod grid;
pub mod serve;
pub mod spec;

use fem::element::CellShape;
use fem::mesh::{BoundaryFacet, Mesh, Region};
use fem::Error;

/// Names of the parameter faces `s_0 = 0, s_0 = 1, s_1 = 0, ...`.
pub type FaceNames = [&'static str; 6];

pub const BOX_FACES: FaceNames = ["xmin", "xmax", "ymin", "ymax", "zmin", "zmax"];

/// Structured mesh of `shape` with `counts` cells per parameter direction, mapped by
/// `map` from `[0,1]^d`. `layer(s)` gives the cell-region index of a cell from the
/// parameter coordinates of its centre; `layers` names them.
pub fn structured(
    shape: CellShape,
    counts: [usize; 3],
    map: &dyn Fn([f64; 3]) -> [f64; 3],
    faces: &FaceNames,
    layer: &dyn Fn([f64; 3]) -> usize,
    layers: &[String],
) -> Result<Mesh, Error> {
    let dim = shape.dim();
    if dim < 2 {
        return Err(Error::new("structured meshes are 2D or 3D"));
    }
    for (k, &n) in counts.iter().enumerate().take(dim) {
        if n == 0 {
            return Err(Error::new(format!(
                "cell count in direction {k} is 0; at least 1 is needed"
            )));
        }
    }
    // the size before anything is allocated (fem::size): a count of 1000 per edge in
    // 3D is 10⁹ cells
    let per_block = match shape {
        CellShape::Tet => 6.0,
        CellShape::Tri => 2.0,
        _ => 1.0,
    };
    let cells = counts.iter().take(dim).map(|&c| c as f64).product::<f64>() * per_block;
    let nodes = counts
        .iter()
        .take(dim)
        .map(|&c| (2 * c + 1) as f64)
        .product::<f64>();
    fem::size::check(
        "mesher",
        &fem::size::mesh(cells, nodes, shape.num_nodes()),
        None,
    )?;
    let n = [
        2 * counts[0] + 1,
        2 * counts[1] + 1,
        if dim == 3 { 2 * counts[2] + 1 } else { 1 },
    ];
    let id = |i: [usize; 3]| i[0] + n[0] * (i[1] + n[1] * i[2]);
    let param = |i: [usize; 3]| {
        let mut s = [0.0; 3];
        for k in 0..dim {
            s[k] = i[k] as f64 / (n[k] - 1) as f64;
        }
        s
    };
    // cells as lattice offsets of their nodes, relative to the cell's base corner
    let templates: Vec<Vec<[usize; 3]>> = match shape {
        CellShape::Quad | CellShape::Hex => vec![shape
            .reference_nodes()
            .iter()
            .map(|x| [0, 1, 2].map(|k| if k < dim { (x[k] + 1.0) as usize } else { 0 }))
            .collect()],
        CellShape::Tri => vec![
            simplex(shape, &[[0, 0, 0], [2, 0, 0], [2, 2, 0]]),
            simplex(shape, &[[0, 0, 0], [2, 2, 0], [0, 2, 0]]),
        ],
        CellShape::Tet => {
            let mut t = Vec::new();
            for p in [
                [0, 1, 2],
                [0, 2, 1],
                [1, 0, 2],
                [1, 2, 0],
                [2, 0, 1],
                [2, 1, 0],
            ] {
                let mut v = [[0usize; 3]; 4];
                for m in 0..3 {
                    v[m + 1] = v[m];
                    v[m + 1][p[m]] += 2;
                }
                t.push(simplex(shape, &v));
            }
            t
        }
        CellShape::Line => unreachable!(),
    };
    let mut nodes_used = vec![usize::MAX; n[0] * n[1] * n[2]];
    let mut nodes = Vec::new();
    let mut cells = Vec::new();
    let mut cell_tags = Vec::new();
    let mut boundary = Vec::new();
    let nz = if dim == 3 { counts[2] } else { 1 };
    for c2 in 0..nz {
        for c1 in 0..counts[1] {
            for c0 in 0..counts[0] {
                let base = [2 * c0, 2 * c1, if dim == 3 { 2 * c2 } else { 0 }];
                let centre = param([base[0] + 1, base[1] + 1, base[2] + usize::from(dim == 3)]);
                let tag = layer(centre) as u32 + 1;
                for t in &templates {
                    let lat: Vec<[usize; 3]> = t
                        .iter()
                        .map(|o| [base[0] + o[0], base[1] + o[1], base[2] + o[2]])
                        .collect();
                    let mut ids: Vec<usize> = Vec::with_capacity(lat.len());
                    for l in &lat {
                        let g = id(*l);
                        if nodes_used[g] == usize::MAX {
                            nodes_used[g] = nodes.len();
                            nodes.push(map(param(*l)));
                        }
                        ids.push(nodes_used[g]);
                    }
                    let cell = cells.len() / shape.num_nodes();
                    for (f, fv) in shape.facet_vertices().iter().enumerate() {
                        for k in 0..dim {
                            for (side, extreme) in [(0, 0), (1, n[k] - 1)] {
                                if fv.iter().all(|&v| lat[v][k] == extreme) {
                                    boundary.push(BoundaryFacet {
                                        cell,
                                        facet: f,
                                        tag: (2 * k + side + 1) as u32,
                                    });
                                }
                            }
                        }
                    }
                    cells.extend(ids);
                    cell_tags.push(tag);
                }
            }
        }
    }
    let mut mesh = Mesh {
        shape,
        nodes,
        cells,
        cell_tags,
        cell_regions: layers
            .iter()
            .enumerate()
            .map(|(i, name)| Region {
                tag: i as u32 + 1,
                name: name.clone(),
            })
            .collect(),
        boundary,
        boundary_regions: (0..2 * dim)
            .map(|k| Region {
                tag: k as u32 + 1,
                name: faces[k].to_string(),
            })
            .collect(),
    };
    if shape.is_simplex() {
        orient_simplices(&mut mesh);
    }
    mesh.validate()?;
    Ok(mesh)
}

/// Quadratic simplex from vertex lattice offsets (even), edge nodes at midpoints.
fn simplex(shape: CellShape, v: &[[usize; 3]]) -> Vec<[usize; 3]> {
    let mut out = v.to_vec();
    for e in shape.edges() {
        let (a, b) = (v[e[0]], v[e[1]]);
        out.push([0, 1, 2].map(|k| (a[k] + b[k]) / 2));
    }
    out
}

/// Make every simplex positively oriented (the map may mirror some of the Kuhn
/// tetrahedra): swap vertices 1 and 2 together with their edge nodes.
fn orient_simplices(mesh: &mut Mesh) {
    let nn = mesh.shape.num_nodes();
    let swap: &[(usize, usize)] = match mesh.shape {
        CellShape::Tri => &[(1, 2), (3, 5)],
        CellShape::Tet => &[(1, 2), (4, 6), (8, 9)],
        _ => return,
    };
    for c in 0..mesh.num_cells() {
        let cn = &mesh.cells[c * nn..(c + 1) * nn];
        let p = |i: usize| mesh.nodes[cn[i]];
        let d = |i: usize| [0, 1, 2].map(|k| p(i)[k] - p(0)[k]);
        let vol = if mesh.shape == CellShape::Tri {
            d(1)[0] * d(2)[1] - d(1)[1] * d(2)[0]
        } else {
            let (a, b, e) = (d(1), d(2), d(3));
            a[0] * (b[1] * e[2] - b[2] * e[1]) - a[1] * (b[0] * e[2] - b[2] * e[0])
                + a[2] * (b[0] * e[1] - b[1] * e[0])
        };
        if vol < 0.0 {
            for &(i, j) in swap {
                mesh.cells.swap(c * nn + i, c * nn + j);
            }
            // facet indices of the boundary change with the vertex swap
            for f in mesh.boundary.iter_mut().filter(|f| f.cell == c) {
                f.facet = swapped_facet(mesh.shape, f.facet);
            }
        }
    }
}

/// Local facet index after swapping vertices 1 and 2.
fn swapped_facet(shape: CellShape, f: usize) -> usize {
    let fv = shape.facet_vertices()[f];
    let mut key: Vec<usize> = fv
        .iter()
        .map(|&v| match v {
            1 => 2,
            2 => 1,
            v => v,
        })
        .collect();
    key.sort_unstable();
    shape
        .facet_vertices()
        .iter()
        .position(|g| {
            let mut k = g.to_vec();
            k.sort_unstable();
            k == key
        })
        .expect("facet exists after the swap")
}

/// The shape fits the dimension: quad or tri in 2D, hex or tet in 3D.
pub fn check_shape_dim(shape: CellShape, dim: usize) -> Result<(), Error> {
    let ok = match dim {
        2 => matches!(shape, CellShape::Tri | CellShape::Quad),
        3 => matches!(shape, CellShape::Tet | CellShape::Hex),
        _ => false,
    };
    if ok {
        Ok(())
    } else {
        Err(Error::new(format!(
            "--shape {} does not fit --dim {dim} (allowed: quad, tri with --dim 2; hex, tet with --dim 3)",
            shape.name()
        )))
    }
}

fn counts3(counts: &[usize], dim: usize) -> Result<[usize; 3], Error> {
    match counts.len() {
        1 => Ok([counts[0], counts[0], if dim == 3 { counts[0] } else { 1 }]),
        n if n == dim => Ok([counts[0], counts[1], if dim == 3 { counts[2] } else { 1 }]),
        n => Err(Error::new(format!(
            "{n} cell counts given for dimension {dim} (allowed: 1 or {dim})"
        ))),
    }
}

/// A box's corners: finite, and `lo < hi` in each of the `dim` directions (otherwise
/// every cell would be inverted or flat).
fn check_extent(lo: [f64; 3], hi: [f64; 3], dim: usize) -> Result<(), Error> {
    for k in 0..dim {
        if !(lo[k].is_finite() && hi[k].is_finite() && hi[k] > lo[k]) {
            return Err(Error::new(format!(
                "box extent [{}, {}] in direction {k}: allowed finite min < max",
                lo[k], hi[k]
            )));
        }
    }
    Ok(())
}

fn one_layer() -> Vec<String> {
    vec!["domain".to_string()]
}

/// Box `[lo,hi]^d` with `counts` cells per direction (1 value, or one per direction).
pub fn box_mesh(
    shape: CellShape,
    counts: &[usize],
    lo: [f64; 3],
    hi: [f64; 3],
) -> Result<Mesh, Error> {
    let dim = shape.dim();
    check_shape_dim(shape, dim)?;
    check_extent(lo, hi, dim)?;
    let c = counts3(counts, dim)?;
    let map = move |s: [f64; 3]| {
        [0, 1, 2].map(|k| {
            if k < dim {
                lo[k] + s[k] * (hi[k] - lo[k])
            } else {
                0.0
            }
        })
    };
    structured(shape, c, &map, &BOX_FACES, &|_| 0, &one_layer())
}

/// Box whose vertical edges (along y in 2D, z in 3D) lean by `angle_deg` towards +x:
/// `x ← x + tan(α) (z − z_lo)`. The domain becomes a parallelepiped; faces keep the box
/// names.
pub fn skewed_box(
    shape: CellShape,
    counts: &[usize],
    lo: [f64; 3],
    hi: [f64; 3],
    angle_deg: f64,
) -> Result<Mesh, Error> {
    if !(angle_deg.abs() < 89.0) {
        return Err(Error::new(format!(
            "angle {angle_deg} degrees is out of range (allowed: -89 < angle < 89)"
        )));
    }
    let dim = shape.dim();
    check_shape_dim(shape, dim)?;
    check_extent(lo, hi, dim)?;
    let c = counts3(counts, dim)?;
    let t = angle_deg.to_radians().tan();
    let up = dim - 1;
    let map = move |s: [f64; 3]| {
        let mut x = [0, 1, 2].map(|k| {
            if k < dim {
                lo[k] + s[k] * (hi[k] - lo[k])
            } else {
                0.0
            }
        });
        x[0] += t * (x[up] - lo[up]);
        x
    };
    structured(shape, c, &map, &BOX_FACES, &|_| 0, &one_layer())
}

/// Unit box with curved interior cells: `x_k ← x_k + ε Π_j sin(π s_j) sin(2π s_(k+1))` bends every interior cell
/// while the boundary stays the straight box `[0,1]^d`.
pub fn wavy_box(shape: CellShape, n: usize, eps: f64) -> Result<Mesh, Error> {
    let dim = shape.dim();
    check_shape_dim(shape, dim)?;
    let c = counts3(&[n], dim)?;
    let map = move |s: [f64; 3]| {
        let bump: f64 = (0..dim)
            .map(|k| (std::f64::consts::PI * s[k]).sin())
            .product();
        let mut x = [0.0; 3];
        for k in 0..dim {
            let shift = (2.0 * std::f64::consts::PI * s[(k + 1) % dim]).sin();
            x[k] = s[k] + eps * bump * shift;
        }
        x
    };
    structured(shape, c, &map, &BOX_FACES, &|_| 0, &one_layer())
}

/// Beam `[0,L] x [0,H] (x [0,W])` with `n_len` cells along and `n_cross` across.
pub fn beam(shape: CellShape, n_len: usize, n_cross: usize, size: [f64; 3]) -> Result<Mesh, Error> {
    beam_cells(shape, [n_len, n_cross, n_cross], size)
}

/// Beam `[0,L] x [0,H] (x [0,W])` with `cells = [along, across the height, across the
/// width]` (the last unused in 2D).
pub fn beam_cells(shape: CellShape, cells: [usize; 3], size: [f64; 3]) -> Result<Mesh, Error> {
    block(shape, cells, size, BEAM_FACES)
}

/// The beam's faces.
pub const BEAM_FACES: FaceNames = ["fixed", "loaded", "ymin", "ymax", "zmin", "zmax"];
/// A channel's faces (the same block as the beam, for flow along x).
pub const CHANNEL_FACES: FaceNames = ["inlet", "outlet", "ymin", "ymax", "zmin", "zmax"];

/// The block `[0,L] x [0,H] (x [0,W])` with `cells = [along x, y, z]` and face names
/// `faces` (`x = 0, x = L, y = 0, ...`).
pub fn block(
    shape: CellShape,
    cells: [usize; 3],
    size: [f64; 3],
    faces: FaceNames,
) -> Result<Mesh, Error> {
    let dim = shape.dim();
    check_shape_dim(shape, dim)?;
    let map = move |s: [f64; 3]| [0, 1, 2].map(|k| if k < dim { s[k] * size[k] } else { 0.0 });
    structured(
        shape,
        [cells[0], cells[1], if dim == 3 { cells[2] } else { 1 }],
        &map,
        &faces,
        &|_| 0,
        &one_layer(),
    )
}

/// A radial wall layer of the tube.
#[derive(Clone, Debug)]
pub struct Layer {
    pub name: String,
    pub thickness: f64,
}

/// Quarter of a thick-walled tube, `r ∈ [r_i, r_o]`, `θ ∈ [0, π/2]`, `z ∈ [0, L]` (3D).
/// `cells = [radial, circumferential, axial]`; radial cells are shared among `layers`
/// in proportion to their thickness (at least one each), and each layer is a cell region.
pub fn quarter_tube(
    shape: CellShape,
    inner_radius: f64,
    length: f64,
    cells: [usize; 3],
    layers: &[Layer],
) -> Result<Mesh, Error> {
    let dim = shape.dim();
    check_shape_dim(shape, dim)?;
    if !(inner_radius > 0.0) {
        return Err(Error::new(format!(
            "inner radius {inner_radius} must be positive"
        )));
    }
    if layers.is_empty() || layers.iter().any(|l| !(l.thickness > 0.0)) {
        return Err(Error::new("every wall layer needs a positive thickness"));
    }
    if cells[0] < layers.len() {
        return Err(Error::new(format!(
            "{} radial cells for {} layers: each layer needs at least one",
            cells[0],
            layers.len()
        )));
    }
    let total: f64 = layers.iter().map(|l| l.thickness).sum();
    // radial cells per layer, proportional to thickness, at least one
    let mut per: Vec<usize> = layers
        .iter()
        .map(|l| ((l.thickness / total * cells[0] as f64).round() as usize).max(1))
        .collect();
    while per.iter().sum::<usize>() > cells[0] {
        let k = (0..per.len()).max_by_key(|&k| per[k]).expect("layers");
        per[k] -= 1;
    }
    while per.iter().sum::<usize>() < cells[0] {
        let k = (0..per.len())
            .max_by(|&a, &b| {
                (layers[a].thickness / per[a] as f64)
                    .total_cmp(&(layers[b].thickness / per[b] as f64))
            })
            .expect("layers");
        per[k] += 1;
    }
    // radii of the radial cell boundaries
    let mut radii = vec![inner_radius];
    let mut layer_of_cell = Vec::new();
    for (l, layer) in layers.iter().enumerate() {
        let r0 = *radii.last().expect("radii");
        for k in 1..=per[l] {
            radii.push(r0 + layer.thickness * k as f64 / per[l] as f64);
            layer_of_cell.push(l);
        }
    }
    let nr = cells[0];
    let radius = move |s: f64| {
        let t = s * nr as f64;
        let i = (t.floor() as usize).min(nr - 1);
        radii[i] + (t - i as f64) * (radii[i + 1] - radii[i])
    };
    let map = move |s: [f64; 3]| {
        let r = radius(s[0]);
        let th = s[1] * std::f64::consts::FRAC_PI_2;
        [
            r * th.cos(),
            r * th.sin(),
            if dim == 3 { s[2] * length } else { 0.0 },
        ]
    };
    let layer = move |s: [f64; 3]| layer_of_cell[((s[0] * nr as f64) as usize).min(nr - 1)];
    let names: Vec<String> = layers.iter().map(|l| l.name.clone()).collect();
    let faces: FaceNames = ["inner", "outer", "ysym", "xsym", "zmin", "zmax"];
    structured(shape, cells, &map, &faces, &layer, &names)
}

/// Glue meshes of one shape whose shared faces have coinciding nodes (within `tol`):
/// nodes are merged, cell and boundary regions are united by name, and boundary facets
/// named `interface…` (the glued faces) are dropped.
pub fn merge(blocks: &[Mesh], tol: f64) -> Result<Mesh, Error> {
    use std::collections::HashMap;
    let shape = blocks
        .first()
        .ok_or_else(|| Error::new("no blocks to merge"))?
        .shape;
    let key = |p: [f64; 3]| p.map(|v| (v / tol).round() as i64);
    let mut index: HashMap<[i64; 3], usize> = HashMap::new();
    let mut nodes = Vec::new();
    let mut cells = Vec::new();
    let mut cell_tags = Vec::new();
    let mut cell_regions: Vec<Region> = Vec::new();
    let mut boundary_regions: Vec<Region> = Vec::new();
    let mut facets: Vec<(Vec<usize>, u32)> = Vec::new();
    let tag_of = |regions: &mut Vec<Region>, name: &str| -> u32 {
        match regions.iter().find(|r| r.name == name) {
            Some(r) => r.tag,
            None => {
                let tag = regions.len() as u32 + 1;
                regions.push(Region {
                    tag,
                    name: name.to_string(),
                });
                tag
            }
        }
    };
    for b in blocks {
        if b.shape != shape {
            return Err(Error::new(
                "blocks of different cell shapes cannot be merged",
            ));
        }
        let map: Vec<usize> = b
            .nodes
            .iter()
            .map(|&p| {
                *index.entry(key(p)).or_insert_with(|| {
                    nodes.push(p);
                    nodes.len() - 1
                })
            })
            .collect();
        cells.extend(b.cells.iter().map(|&n| map[n]));
        for &t in &b.cell_tags {
            let name = &b
                .cell_regions
                .iter()
                .find(|r| r.tag == t)
                .expect("region")
                .name;
            cell_tags.push(tag_of(&mut cell_regions, name));
        }
        for f in &b.boundary {
            let name = &b
                .boundary_regions
                .iter()
                .find(|r| r.tag == f.tag)
                .expect("boundary region")
                .name;
            if name.starts_with("interface") {
                continue;
            }
            let verts: Vec<usize> = shape.facet_vertices()[f.facet]
                .iter()
                .map(|&i| map[b.cell_nodes(f.cell)[i]])
                .collect();
            facets.push((verts, tag_of(&mut boundary_regions, name)));
        }
    }
    let mut mesh = Mesh {
        shape,
        nodes,
        cells,
        cell_tags,
        cell_regions,
        boundary: Vec::new(),
        boundary_regions,
    };
    mesh.attach_boundary(&facets)?;
    mesh.validate()?;
    Ok(mesh)
}

/// The lumen `r ≤ R`, `0 ≤ θ ≤ π/2`, `0 ≤ z ≤ L` of a quarter tube as an O-grid of
/// hexahedra (or of 6 tetrahedra each, conforming across the blocks): a core square `[0, R/2]²` with `n_core × n_core` cells and two curved blocks
/// from its outer edges to the wall with `n_outer` radial cells; `n_axial` along z. The
/// wall has `2 n_core` cells around, equally spaced in θ. Faces `wall`, `xsym` (x = 0),
/// `ysym` (y = 0), `inlet` (z = 0), `outlet` (z = L).
pub fn lumen(shape: CellShape, radius: f64, length: f64, cells: [usize; 3]) -> Result<Mesh, Error> {
    if !matches!(shape, CellShape::Hex | CellShape::Tet) {
        return Err(Error::new(format!(
            "the O-grid lumen is three-dimensional: hex or tet (got {})",
            shape.name()
        )));
    }
    if !(radius > 0.0 && length > 0.0) {
        return Err(Error::new(format!(
            "lumen radius {radius} and length {length} must be positive"
        )));
    }
    let [nc, no, nz] = cells;
    let a = 0.5 * radius;
    let q = std::f64::consts::FRAC_PI_4;
    let names = one_layer();
    let core = move |s: [f64; 3]| [a * s[0], a * s[1], length * s[2]];
    let right = move |s: [f64; 3]| {
        let (c, sn) = (q * s[1]).sin_cos();
        let (x0, y0) = (a, a * s[1]);
        [
            (1.0 - s[0]) * x0 + s[0] * radius * sn,
            (1.0 - s[0]) * y0 + s[0] * radius * c,
            length * s[2],
        ]
    };
    // u = s[0] along x from the plane x = 0 to the π/4 line, v = s[1] from the core to
    // the wall: its faces run the same way as the core's and the right block's where
    // they meet, so the tetrahedra's face diagonals conform there
    let top = move |s: [f64; 3]| {
        let (u, v) = (s[0], s[1]);
        let (sn, c) = (q * (2.0 - u)).sin_cos();
        let (x0, y0) = (a * u, a);
        [
            (1.0 - v) * x0 + v * radius * c,
            (1.0 - v) * y0 + v * radius * sn,
            length * s[2],
        ]
    };
    let blocks = [
        structured(
            shape,
            [nc, nc, nz],
            &core,
            &[
                "xsym",
                "interface-a",
                "ysym",
                "interface-b",
                "inlet",
                "outlet",
            ],
            &|_| 0,
            &names,
        )?,
        structured(
            shape,
            [no, nc, nz],
            &right,
            &[
                "interface-a",
                "wall",
                "ysym",
                "interface-c",
                "inlet",
                "outlet",
            ],
            &|_| 0,
            &names,
        )?,
        structured(
            shape,
            [nc, no, nz],
            &top,
            &[
                "xsym",
                "interface-c",
                "interface-b",
                "wall",
                "inlet",
                "outlet",
            ],
            &|_| 0,
            &names,
        )?,
    ];
    merge(&blocks, 1e-9 * radius.max(length))
}

/// The half `y ≥ 0` of a tube or lumen from its quarter `x, y ≥ 0` (faces `xsym` at
/// x = 0 and `ysym` at y = 0): the quarter and its copy turned by 90° about z (a rotation
/// keeps the cells' orientation), glued along x = 0. The half's symmetry plane y = 0 is
/// `ysym`. Hexahedra only (the tetrahedral O-grid's face diagonals on x = 0 and y = 0
/// do not match).
pub fn half_about_y(quarter: &Mesh) -> Result<Mesh, Error> {
    if quarter.shape != CellShape::Hex {
        return Err(Error::new(format!(
            "a half tube or lumen is made of hexahedra (got {})",
            quarter.shape.name()
        )));
    }
    let rename = |m: &mut Mesh, from: &str, to: &str| {
        if let Some(r) = m.boundary_regions.iter_mut().find(|r| r.name == from) {
            r.name = to.to_string();
        }
    };
    let mut first = quarter.clone();
    rename(&mut first, "xsym", "interface-half");
    let mut turned = quarter.clone();
    for x in turned.nodes.iter_mut() {
        *x = [-x[1], x[0], x[2]];
    }
    rename(&mut turned, "ysym", "interface-half");
    rename(&mut turned, "xsym", "ysym");
    let size = quarter
        .nodes
        .iter()
        .flat_map(|x| x.iter().map(|v| v.abs()))
        .fold(0.0, f64::max);
    merge(&[first, turned], 1e-9 * size)
}

/// A curved centreline for a tube or lumen generated along z: a straight inflow of
/// length `inlet`, an arc of `radius` through `angle` degrees bending towards +x in the
/// plane y = 0, and a straight outflow of length `outlet`.
#[derive(Clone, Copy, Debug, PartialEq, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Bend {
    pub radius: f64,
    /// degrees
    pub angle: f64,
    #[serde(default)]
    pub inlet: f64,
    #[serde(default)]
    pub outlet: f64,
}

impl Bend {
    /// The centreline's length.
    pub fn length(&self) -> f64 {
        self.inlet + self.radius * self.angle.to_radians() + self.outlet
    }

    /// The point of the bent tube for a point `[x, y, s]` of the straight one (s the
    /// arc length along the centreline): the centreline point at s plus x times the
    /// in-plane normal and y times e_y. Node by node, so the quadratic cells follow the
    /// torus.
    pub fn map(&self, p: [f64; 3]) -> [f64; 3] {
        let [x, y, s] = p;
        let theta = self.angle.to_radians();
        let arc = self.radius * theta;
        let frame = |phi: f64| {
            let (sn, c) = phi.sin_cos();
            // centreline point, tangent, in-plane normal
            (
                [self.radius * (1.0 - c), 0.0, self.inlet + self.radius * sn],
                [sn, 0.0, c],
                [c, 0.0, -sn],
            )
        };
        let (centre, along) = if s <= self.inlet {
            ([0.0, 0.0, s], 0.0)
        } else if s <= self.inlet + arc {
            let (c, _, _) = frame((s - self.inlet) / self.radius);
            (c, (s - self.inlet) / self.radius)
        } else {
            let (c, t, _) = frame(theta);
            let d = s - self.inlet - arc;
            ([c[0] + d * t[0], c[1] + d * t[1], c[2] + d * t[2]], theta)
        };
        let (_, _, n) = frame(along);
        [centre[0] + x * n[0], centre[1] + y, centre[2] + x * n[2]]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tetrahedra_counts_match_section_4_1_1() {
        for (n, cells) in [(2, 48), (10, 6000)] {
            let m = box_mesh(CellShape::Tet, &[n], [-1.0; 3], [1.0; 3]).unwrap();
            assert_eq!(m.num_cells(), cells);
        }
        let m = box_mesh(CellShape::Hex, &[2], [-1.0; 3], [1.0; 3]).unwrap();
        assert_eq!(m.num_cells(), 8);
        assert_eq!(m.nodes.len(), 125);
    }

    #[test]
    fn boundary_facets_cover_the_exterior_exactly() {
        for shape in [
            CellShape::Tri,
            CellShape::Quad,
            CellShape::Tet,
            CellShape::Hex,
        ] {
            let dim = shape.dim();
            let m = box_mesh(shape, &[3], [0.0; 3], [1.0; 3]).unwrap();
            let mut ext = m.exterior_facets();
            let mut tagged: Vec<_> = m.boundary.iter().map(|f| (f.cell, f.facet)).collect();
            ext.sort_unstable();
            tagged.sort_unstable();
            assert_eq!(ext, tagged, "{shape:?}");
            let per_face = if shape.is_simplex() { 2 } else { 1 } * 3usize.pow(dim as u32 - 1);
            let per_face = if dim == 2 { 3 } else { per_face };
            for r in &m.boundary_regions {
                assert_eq!(
                    m.facets_of(&r.name).unwrap().len(),
                    per_face,
                    "{shape:?} {}",
                    r.name
                );
            }
        }
    }

    #[test]
    fn tube_layers_follow_thickness() {
        let layers = [
            Layer {
                name: "media".into(),
                thickness: 0.26,
            },
            Layer {
                name: "adventitia".into(),
                thickness: 0.13,
            },
        ];
        let m = quarter_tube(CellShape::Hex, 0.71, 1.0, [6, 4, 1], &layers).unwrap();
        let media = m.cell_tag("media").unwrap();
        let n_media = m.cell_tags.iter().filter(|&&t| t == media).count();
        assert_eq!(n_media, 4 * 4);
        // all nodes between the radii
        for p in &m.nodes {
            let r = (p[0] * p[0] + p[1] * p[1]).sqrt();
            assert!(r > 0.71 - 1e-12 && r < 0.71 + 0.39 + 1e-12);
        }
    }

    /// The volume of an isoparametric mesh (degree-5 quadrature).
    fn volume(m: &Mesh) -> f64 {
        let dm = fem::DofMap::new(m);
        let q = fem::quadrature::Quadrature::for_shape(m.shape, 5);
        let mut cv = fem::fe::CellValues::new(&dm.geometry, &dm.element, &q);
        let mut vol = 0.0;
        for c in 0..m.num_cells() {
            cv.reinit(m, c).unwrap();
            vol += cv.jxw.iter().sum::<f64>();
        }
        vol
    }

    /// The half lumen along a bent centreline (through the spec, as scenes give it): its
    /// volume converges to the half disc times the centreline length (Pappus: the half
    /// disc's centroid lies on the bend's plane of curvature), every exterior facet is
    /// named, the symmetry plane is y = 0, the outlet is the plane normal to the bend's
    /// end tangent, and the lumen's wall nodes are the half tube's inner nodes.
    #[test]
    fn a_half_bent_lumen_has_the_pappus_volume_and_conforms_with_the_bent_tube() {
        use std::f64::consts::PI;
        // the spec as a scene's `mesh = { ... }` table gives it (here in JSON)
        let spec = |json: &str| -> crate::spec::MeshSpec {
            serde_json::from_str(json).unwrap_or_else(|e| panic!("{json}: {e}"))
        };
        let bend = r#""bend": { "radius": 4.0, "angle": 90.0, "inlet": 1.0, "outlet": 2.0 }"#;
        let (a, arc) = (1.0, 4.0 * PI / 2.0);
        let mut last = f64::INFINITY;
        for n in [1, 2] {
            let lumen_spec = spec(&format!(
                r#"{{ "generator": "lumen", "shape": "hex", "cells": [{n}, {n}, {}], "inner_radius": {a}, "half": true, {bend} }}"#,
                6 * n
            ));
            lumen_spec.validate("fluid.mesh", 3).unwrap();
            let m = lumen_spec
                .build("fluid.mesh", std::path::Path::new("."), 3, "fluid", None)
                .unwrap();
            let vol = volume(&m);
            let exact = PI * a * a / 2.0 * (1.0 + arc + 2.0);
            let err = (vol - exact).abs() / exact;
            println!(
                "half bent lumen n = {n}: volume {vol:.8} (Pappus {exact:.8}), error {err:.2e}"
            );
            assert!(err < 2e-3 && err < last / 8.0, "n {n}: {err:e}");
            last = err;
            assert_eq!(m.exterior_facets().len(), m.boundary.len());
            for (region, test) in [
                ("ysym", (|x: [f64; 3]| x[1].abs()) as fn([f64; 3]) -> f64),
                // the outlet: the plane x = radius + outlet length
                ("outlet", |x: [f64; 3]| (x[0] - 6.0).abs()),
                ("inlet", |x: [f64; 3]| x[2].abs()),
            ] {
                let worst = m
                    .facets_node_ids(&m.facets_of(region).unwrap())
                    .iter()
                    .map(|&i| test(m.nodes[i]))
                    .fold(0.0, f64::max);
                assert!(worst < 1e-12, "{region}: {worst:e}");
            }
            let tube_spec = spec(&format!(
                r#"{{ "generator": "tube", "shape": "hex", "cells": [1, {}, {}], "inner_radius": {a}, "thickness": 0.1, "half": true, {bend} }}"#,
                2 * n,
                6 * n
            ));
            tube_spec.validate("solid.mesh", 3).unwrap();
            let t = tube_spec
                .build("solid.mesh", std::path::Path::new("."), 3, "wall", None)
                .unwrap();
            let key = |p: [f64; 3]| p.map(|v| (v * 1e9).round() as i64);
            let nodes = |m: &Mesh, r: &str| {
                let mut v: Vec<_> = m
                    .facets_node_ids(&m.facets_of(r).unwrap())
                    .into_iter()
                    .map(|i| key(m.nodes[i]))
                    .collect();
                v.sort_unstable();
                v.dedup();
                v
            };
            assert_eq!(nodes(&m, "wall"), nodes(&t, "inner"), "n {n}");
        }
        // bad bends are named
        let e = spec(r#"{ "generator": "lumen", "shape": "hex", "cells": [1, 1, 4], "length": 2.0, "bend": { "radius": 4.0, "angle": 90.0 } }"#)
            .validate("fluid.mesh", 3)
            .unwrap_err();
        assert!(e.contains("length or bend"), "{e}");
        let e = spec(r#"{ "generator": "tube", "shape": "hex", "cells": [1, 2, 4], "bend": { "radius": 1.5, "angle": 90.0 }, "thickness": 0.6 }"#)
            .build("solid.mesh", std::path::Path::new("."), 3, "wall", None)
            .unwrap_err()
            .0;
        assert!(
            e.contains("solid.mesh.bend.radius = 1.5") && e.contains("outer radius 1.6"),
            "{e}"
        );
        let e =
            spec(r#"{ "generator": "lumen", "shape": "tet", "cells": [1, 1, 4], "half": true }"#)
                .validate("fluid.mesh", 3)
                .unwrap_err();
        assert!(e.contains("hexahedra only"), "{e}");
    }

    /// The O-grid lumen: volume and face areas of the quarter cylinder (isoparametric
    /// quadratic arcs: error O(h⁴)), every exterior facet named, the wall nodes on the
    /// circle and at the angles of the quarter tube's inner nodes.
    #[test]
    fn lumen_o_grid_has_the_quarter_cylinder_volume_and_conforms_with_the_tube() {
        use std::f64::consts::PI;
        let (r, l) = (1.5, 2.0);
        for shape in [CellShape::Hex, CellShape::Tet] {
            let per = if shape == CellShape::Tet { 6 } else { 1 };
            let mut last = f64::INFINITY;
            for n in [2, 4] {
                let m = lumen(shape, r, l, [n, n, 1]).unwrap();
                m.validate().unwrap();
                assert_eq!(m.num_cells(), 3 * n * n * per);
                let vol = volume(&m);
                let err = (vol - PI * r * r * l / 4.0).abs() / (PI * r * r * l / 4.0);
                assert!(
                    err < 1e-3 && err < last / 8.0,
                    "n {n}: volume error {err:e}"
                );
                last = err;
                assert_eq!(
                    m.exterior_facets().len(),
                    m.boundary.len(),
                    "every exterior facet named"
                );
                let wall = m.facets_of("wall").unwrap();
                assert_eq!(
                    wall.len(),
                    2 * n * if shape == CellShape::Tet { 2 } else { 1 }
                );
                let tube = quarter_tube(
                    shape,
                    r,
                    l,
                    [1, 2 * n, 1],
                    &[Layer {
                        name: "w".into(),
                        thickness: 0.3,
                    }],
                )
                .unwrap();
                let key = |p: [f64; 3]| {
                    [
                        (p[0] * 1e9).round() as i64,
                        (p[1] * 1e9).round() as i64,
                        (p[2] * 1e9).round() as i64,
                    ]
                };
                let mut a: Vec<_> = wall
                    .iter()
                    .flat_map(|f| m.facet_node_ids(f))
                    .map(|i| key(m.nodes[i]))
                    .collect();
                let mut b: Vec<_> = tube
                    .facets_of("inner")
                    .unwrap()
                    .iter()
                    .flat_map(|f| tube.facet_node_ids(f))
                    .map(|i| key(tube.nodes[i]))
                    .collect();
                a.sort();
                a.dedup();
                b.sort();
                b.dedup();
                assert_eq!(
                    a, b,
                    "{shape:?}: the lumen's wall nodes are the tube's inner nodes"
                );
            }
        }
        assert!(lumen(CellShape::Quad, 1.0, 1.0, [2, 2, 1]).is_err());
    }
}
