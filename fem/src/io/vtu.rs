//! VTK XML unstructured grids (`.vtu`, ASCII, quadratic cell types) and ParaView `.pvd`
//! time series.
//!
//! Mesh files carry the volume cells and the tagged boundary facets with a cell-data
//! array `region` (the region tag); the region names are kept in an XML comment that our
//! reader uses and other readers ignore. Result files carry point data on the mesh
//! (geometry) nodes and cell data per cell. Non-finite values are refused, never written.

use crate::element::CellShape;
use crate::mesh::{Mesh, Region};
use crate::Error;
use std::fmt::Write as _;
use std::path::Path;

/// A named data array: `ncomp` values per point or cell.
pub struct Field<'a> {
    pub name: &'a str,
    pub ncomp: usize,
    pub values: &'a [f64],
}

fn check_finite(f: &Field, what: &str) -> Result<(), Error> {
    if let Some(k) = f.values.iter().position(|v| !v.is_finite()) {
        return Err(Error::new(format!(
            "{what} field '{}' has a non-finite value {} at entry {k}: refusing to write it",
            f.name, f.values[k]
        )));
    }
    Ok(())
}

fn data_array(s: &mut String, f: &Field) {
    // scalars without NumberOfComponents, so that readers give them one dimension
    let comps = if f.ncomp == 1 {
        String::new()
    } else {
        format!(" NumberOfComponents=\"{}\"", f.ncomp)
    };
    let _ = writeln!(
        s,
        "<DataArray type=\"Float64\" Name=\"{}\"{comps} format=\"ascii\">",
        f.name
    );
    for chunk in f.values.chunks(f.ncomp.max(1)) {
        for v in chunk {
            let _ = write!(s, "{v} ");
        }
        s.push('\n');
    }
    s.push_str("</DataArray>\n");
}

/// Serialise cells `(vtk type, nodes)` with point and cell data.
fn grid(
    nodes: &[[f64; 3]],
    cells: &[(u8, Vec<usize>)],
    point_data: &[Field],
    cell_data: &[Field],
    comment: &str,
) -> Result<String, Error> {
    for f in point_data {
        check_finite(f, "point")?;
        if f.values.len() != nodes.len() * f.ncomp {
            return Err(Error::new(format!(
                "point field '{}' has {} values for {} points x {} components",
                f.name,
                f.values.len(),
                nodes.len(),
                f.ncomp
            )));
        }
    }
    for f in cell_data {
        check_finite(f, "cell")?;
        if f.values.len() != cells.len() * f.ncomp {
            return Err(Error::new(format!(
                "cell field '{}' has {} values for {} cells x {} components",
                f.name,
                f.values.len(),
                cells.len(),
                f.ncomp
            )));
        }
    }
    let mut s = String::new();
    s.push_str("<?xml version=\"1.0\"?>\n");
    if !comment.is_empty() {
        let _ = writeln!(s, "<!-- {comment} -->");
    }
    s.push_str("<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\">\n<UnstructuredGrid>\n");
    let _ = writeln!(
        s,
        "<Piece NumberOfPoints=\"{}\" NumberOfCells=\"{}\">",
        nodes.len(),
        cells.len()
    );
    s.push_str("<PointData>\n");
    for f in point_data {
        data_array(&mut s, f);
    }
    s.push_str("</PointData>\n<CellData>\n");
    for f in cell_data {
        data_array(&mut s, f);
    }
    s.push_str("</CellData>\n<Points>\n<DataArray type=\"Float64\" NumberOfComponents=\"3\" format=\"ascii\">\n");
    for p in nodes {
        let _ = writeln!(s, "{} {} {}", p[0], p[1], p[2]);
    }
    s.push_str("</DataArray>\n</Points>\n<Cells>\n<DataArray type=\"Int64\" Name=\"connectivity\" format=\"ascii\">\n");
    for (_, c) in cells {
        for n in c {
            let _ = write!(s, "{n} ");
        }
        s.push('\n');
    }
    s.push_str("</DataArray>\n<DataArray type=\"Int64\" Name=\"offsets\" format=\"ascii\">\n");
    let mut off = 0;
    for (_, c) in cells {
        off += c.len();
        let _ = write!(s, "{off} ");
    }
    s.push_str("\n</DataArray>\n<DataArray type=\"UInt8\" Name=\"types\" format=\"ascii\">\n");
    for (t, _) in cells {
        let _ = write!(s, "{t} ");
    }
    s.push_str("\n</DataArray>\n</Cells>\n</Piece>\n</UnstructuredGrid>\n</VTKFile>\n");
    Ok(s)
}

fn region_comment(mesh: &Mesh) -> String {
    let mut c = String::from("fsi-regions");
    for r in &mesh.cell_regions {
        let _ = write!(c, " cell:{}:{}", r.tag, r.name.replace([' ', '-'], "_"));
    }
    for r in &mesh.boundary_regions {
        let _ = write!(c, " boundary:{}:{}", r.tag, r.name.replace([' ', '-'], "_"));
    }
    c
}

/// Write a mesh: cells and tagged boundary facets, cell data `region`.
pub fn write_mesh(path: &Path, mesh: &Mesh) -> Result<(), Error> {
    mesh.validate()?;
    let mut cells: Vec<(u8, Vec<usize>)> = (0..mesh.num_cells())
        .map(|c| (mesh.shape.vtk_type(), mesh.cell_nodes(c).to_vec()))
        .collect();
    let mut region: Vec<f64> = mesh.cell_tags.iter().map(|&t| t as f64).collect();
    for f in &mesh.boundary {
        cells.push((mesh.shape.facet_shape().vtk_type(), mesh.facet_node_ids(f)));
        region.push(f.tag as f64);
    }
    let text = grid(
        &mesh.nodes,
        &cells,
        &[],
        &[Field {
            name: "region",
            ncomp: 1,
            values: &region,
        }],
        &region_comment(mesh),
    )?;
    super::write_atomic(path, text.as_bytes())
}

/// Write a result: the mesh cells with point data on the mesh nodes and cell data per cell.
pub fn write_fields(
    path: &Path,
    mesh: &Mesh,
    point_data: &[Field],
    cell_data: &[Field],
) -> Result<(), Error> {
    let cells: Vec<(u8, Vec<usize>)> = (0..mesh.num_cells())
        .map(|c| (mesh.shape.vtk_type(), mesh.cell_nodes(c).to_vec()))
        .collect();
    let text = grid(&mesh.nodes, &cells, point_data, cell_data, "")?;
    super::write_atomic(path, text.as_bytes())
}

/// Write a ParaView collection of `(time, file)` entries (file names relative to the pvd).
pub fn write_pvd(path: &Path, entries: &[(f64, String)]) -> Result<(), Error> {
    let mut s = String::from(
        "<?xml version=\"1.0\"?>\n<VTKFile type=\"Collection\" version=\"0.1\">\n<Collection>\n",
    );
    for (t, f) in entries {
        if !t.is_finite() {
            return Err(Error::new(format!("pvd entry '{f}' has a non-finite time")));
        }
        let _ = writeln!(
            s,
            "<DataSet timestep=\"{t}\" group=\"\" part=\"0\" file=\"{f}\"/>"
        );
    }
    s.push_str("</Collection>\n</VTKFile>\n");
    super::write_atomic(path, s.as_bytes())
}

fn vtk_shape(t: u8) -> Option<CellShape> {
    [
        CellShape::Line,
        CellShape::Tri,
        CellShape::Quad,
        CellShape::Tet,
        CellShape::Hex,
    ]
    .into_iter()
    .find(|s| s.vtk_type() == t)
}

/// Text between the opening tag that contains `key` and the next `</DataArray>`.
fn array_text<'a>(text: &'a str, key: &str) -> Option<&'a str> {
    let start = text.find(key)?;
    let open_end = start + text[start..].find('>')? + 1;
    let close = open_end + text[open_end..].find("</DataArray>")?;
    Some(&text[open_end..close])
}

/// The point-data arrays of an ASCII `.vtu` (as [`write_fields`] writes them), by name:
/// `ncomp` values per point, point-major.
pub fn read_point_data(path: &Path) -> Result<std::collections::HashMap<String, Vec<f64>>, Error> {
    read_arrays(path, "PointData")
}

/// The cell-data arrays of an ASCII `.vtu`, by name (`ncomp` values per cell).
pub fn read_cell_data(path: &Path) -> Result<std::collections::HashMap<String, Vec<f64>>, Error> {
    read_arrays(path, "CellData")
}

fn read_arrays(
    path: &Path,
    section: &str,
) -> Result<std::collections::HashMap<String, Vec<f64>>, Error> {
    let name = path.display().to_string();
    let text = super::read_text(path)?;
    let err = |m: &str| Error::new(format!("{name}: {m}"));
    let start = text
        .find(&format!("<{section}"))
        .ok_or_else(|| err(&format!("no <{section}>")))?;
    let end = start
        + text[start..]
            .find(&format!("</{section}>"))
            .ok_or_else(|| err(&format!("no </{section}>")))?;
    let mut rest = &text[start..end];
    let mut out = std::collections::HashMap::new();
    while let Some(k) = rest.find("<DataArray") {
        rest = &rest[k..];
        let tag_end = rest
            .find('>')
            .ok_or_else(|| err("an unclosed DataArray tag"))?;
        let tag = &rest[..tag_end];
        let field = tag
            .split("Name=\"")
            .nth(1)
            .and_then(|v| v.split('"').next())
            .ok_or_else(|| err("a DataArray without a Name"))?
            .to_string();
        let body = array_text(rest, "<DataArray").ok_or_else(|| err("an unclosed DataArray"))?;
        let values = body
            .split_whitespace()
            .map(|v| {
                v.parse::<f64>()
                    .map_err(|_| err(&format!("bad number '{v}' in {field}")))
            })
            .collect::<Result<Vec<f64>, Error>>()?;
        out.insert(field, values);
        rest = &rest[tag_end..];
    }
    Ok(out)
}

/// Read an ASCII `.vtu` mesh as written by [`write_mesh`] (or by meshio with
/// `binary=False`): the highest-dimensional quadratic cells become the mesh, facets with a
/// `region` value become boundary facets.
pub fn read(path: &Path) -> Result<Mesh, Error> {
    let name = path.display().to_string();
    let text = super::read_text(path)?;
    let err = |m: &str| Error::new(format!("{name}: {m}"));
    if !text.contains("<VTKFile") {
        return Err(err("not a VTK XML file (no <VTKFile> element; allowed: an ASCII .vtu as ParaView or meshio write it)"));
    }
    if text.contains("format=\"binary\"") || text.contains("format=\"appended\"") {
        return Err(err("binary or appended VTU data is not supported (allowed: format=\"ascii\"; with meshio use binary=False)"));
    }
    let nums = |key: &str| -> Result<Vec<f64>, Error> {
        let t = array_text(&text, key).ok_or_else(|| err(&format!("no DataArray {key}")))?;
        t.split_whitespace()
            .map(|v| {
                v.parse::<f64>()
                    .map_err(|_| err(&format!("bad number '{v}' in {key}")))
            })
            .collect()
    };
    let pts_start = text.find("<Points>").ok_or_else(|| err("no <Points>"))?;
    let pts =
        array_text(&text[pts_start..], "<DataArray").ok_or_else(|| err("no point coordinates"))?;
    let xyz: Vec<f64> = pts
        .split_whitespace()
        .map(|v| {
            v.parse::<f64>()
                .map_err(|_| err(&format!("bad coordinate '{v}'")))
        })
        .collect::<Result<_, _>>()?;
    if !xyz.len().is_multiple_of(3) || xyz.iter().any(|v| !v.is_finite()) {
        return Err(err(&format!(
            "{} point coordinates: allowed finite x y z triples",
            xyz.len()
        )));
    }
    let nodes: Vec<[f64; 3]> = xyz.chunks(3).map(|c| [c[0], c[1], c[2]]).collect();
    // every count and index is checked before it is used: a damaged file is an error
    let index = |key: &str, v: f64, below: usize| -> Result<usize, Error> {
        if v >= 0.0 && v.fract() == 0.0 && v < below as f64 {
            Ok(v as usize)
        } else {
            Err(err(&format!(
                "{key} value {v}: allowed whole numbers below {below}"
            )))
        }
    };
    let conn = nums("Name=\"connectivity\"")?
        .into_iter()
        .map(|v| index("connectivity", v, nodes.len()))
        .collect::<Result<Vec<usize>, Error>>()?;
    let offs = nums("Name=\"offsets\"")?
        .into_iter()
        .map(|v| index("offsets", v, conn.len() + 1))
        .collect::<Result<Vec<usize>, Error>>()?;
    let types = nums("Name=\"types\"")?;
    let region = nums("Name=\"region\"").ok();
    if types.len() != offs.len() || region.as_ref().is_some_and(|r| r.len() != offs.len()) {
        return Err(err(&format!(
            "{} offsets, {} types and {} region values: one of each per cell",
            offs.len(),
            types.len(),
            region.as_ref().map_or(offs.len(), |r| r.len())
        )));
    }
    if offs.windows(2).any(|w| w[1] < w[0]) {
        return Err(err("offsets decrease: allowed a non-decreasing list"));
    }
    let shapes: Vec<Option<CellShape>> = types.iter().map(|&t| vtk_shape(t as u8)).collect();
    let dim = shapes
        .iter()
        .flatten()
        .map(|s| s.dim())
        .max()
        .ok_or_else(|| err("no quadratic cells (allowed VTK types 21, 22, 24, 28, 29)"))?;
    let mut shape = None;
    let mut cells = Vec::new();
    let mut cell_tags = Vec::new();
    let mut facets = Vec::new();
    let mut start = 0usize;
    for (i, &end) in offs.iter().enumerate() {
        let ids: Vec<usize> = conn[start..end].to_vec();
        start = end;
        let tag = match region.as_ref() {
            Some(r) => index("region", r[i], u32::MAX as usize)? as u32,
            None => 1,
        };
        if let Some(s) = shapes[i].filter(|s| s.dim() + 1 >= dim) {
            let bad = match s.dim() == dim {
                true => ids.len() != s.num_nodes(),
                false => ids.len() < s.num_vertices(),
            };
            if bad {
                return Err(err(&format!(
                    "cell {i}: {} nodes for a {s:?} (allowed {})",
                    ids.len(),
                    s.num_nodes()
                )));
            }
        }
        match shapes[i] {
            Some(s) if s.dim() == dim => {
                if shape.is_some_and(|p| p != s) {
                    return Err(err("mixed cell shapes; one shape is allowed"));
                }
                shape = Some(s);
                cells.extend(ids);
                cell_tags.push(tag);
            }
            Some(s) if s.dim() + 1 == dim => {
                facets.push((ids[..s.num_vertices()].to_vec(), tag));
            }
            _ => {}
        }
    }
    let shape = shape.ok_or_else(|| err("no cells"))?;
    let mut cell_regions = Vec::new();
    let mut boundary_regions = Vec::new();
    if let Some(c) = text.find("fsi-regions") {
        let line = &text[c..text[c..].find("-->").map_or(text.len(), |e| c + e)];
        for item in line.split_whitespace().skip(1) {
            let parts: Vec<&str> = item.splitn(3, ':').collect();
            if let [kind, tag, nm] = parts[..] {
                let r = Region {
                    tag: tag
                        .parse()
                        .map_err(|_| err("bad region tag in fsi-regions"))?,
                    name: nm.to_string(),
                };
                if kind == "cell" {
                    cell_regions.push(r);
                } else {
                    boundary_regions.push(r);
                }
            }
        }
    }
    for &t in &cell_tags {
        if !cell_regions.iter().any(|r: &Region| r.tag == t) {
            cell_regions.push(Region {
                tag: t,
                name: format!("region{t}"),
            });
        }
    }
    for (_, t) in &facets {
        if !boundary_regions.iter().any(|r: &Region| r.tag == *t) {
            boundary_regions.push(Region {
                tag: *t,
                name: format!("boundary{t}"),
            });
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
    mesh.attach_boundary(&facets)
        .map_err(|e| e.context(&name))?;
    mesh.validate().map_err(|e| e.context(&name))?;
    Ok(mesh)
}
