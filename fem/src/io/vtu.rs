//! VTK XML unstructured grids (`.vtu`, quadratic cell types) and ParaView `.pvd` time
//! series.
//!
//! Mesh files carry the volume cells and the tagged boundary facets with a cell-data
//! array `region` (the region tag); the region names are kept in an XML comment that our
//! reader uses and other readers ignore. Result files carry point data on the mesh
//! (geometry) nodes and cell data per cell. Non-finite values are refused, never written.
//!
//! Arrays are written as text (`format="ascii"`) or, the result files' default
//! ([`VtuFormat::Binary`]), as VTK's inline binary: little-endian values in blocks of
//! [`BLOCK`] bytes, each zlib-compressed, a `UInt64` header `[blocks, block size, last
//! block's size, compressed sizes…]`, header and blocks each base64-encoded
//! (`compressor="vtkZLibDataCompressor"`), as ParaView writes and meshio reads; or
//! ([`VtuFormat::Appended`]) the same header and blocks unencoded, one after the other in
//! a raw `<AppendedData encoding="raw">` section after the grid, each array naming its
//! `offset` there (a quarter smaller: no base64). The readers read all three, and
//! uncompressed binary arrays.

use crate::element::CellShape;
use crate::mesh::{Mesh, Region};
use crate::Error;
use std::fmt::Write as _;
use std::path::Path;

/// How the arrays of a result file are encoded (`output.format` in a scene).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum VtuFormat {
    /// zlib-compressed base64 blocks (about 6 times smaller than the text)
    #[default]
    Binary,
    /// decimal text, every digit of each value
    Ascii,
    /// the zlib blocks raw in an appended section (a quarter smaller than `Binary`)
    Appended,
}

/// The precision of the field values and coordinates in a result file
/// (`output.precision`): the connectivity is always exact.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Precision {
    /// Float64: the discrete solution exactly (for initial conditions and analysis)
    #[default]
    Double,
    /// Float32 values and coordinates: relative rounding 6e-8, half the size again (for
    /// viewing long runs; not an initial condition, whose mesh must match to 1e-9)
    Single,
}

/// How a result file is encoded.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Encoding {
    pub format: VtuFormat,
    pub precision: Precision,
}

/// The zlib level of binary arrays.
const COMPRESSION: u32 = 9;

/// The uncompressed size of a compressed block of a binary array.
pub const BLOCK: usize = 1 << 15;

/// A named data array: `ncomp` values per point or cell.
#[derive(Clone, Copy)]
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

/// The values of one array, in the VTK type they are written as.
enum Raw<'a> {
    Float64(&'a [f64]),
    Float32(Vec<f32>),
    Int32(Vec<i32>),
    Int64(Vec<i64>),
    UInt8(Vec<u8>),
}

impl Raw<'_> {
    fn type_name(&self) -> &'static str {
        match self {
            Raw::Float64(_) => "Float64",
            Raw::Float32(_) => "Float32",
            Raw::Int32(_) => "Int32",
            Raw::Int64(_) => "Int64",
            Raw::UInt8(_) => "UInt8",
        }
    }

    fn len(&self) -> usize {
        match self {
            Raw::Float64(v) => v.len(),
            Raw::Float32(v) => v.len(),
            Raw::Int32(v) => v.len(),
            Raw::Int64(v) => v.len(),
            Raw::UInt8(v) => v.len(),
        }
    }

    fn text(&self, k: usize, s: &mut String) {
        let _ = match self {
            Raw::Float64(v) => write!(s, "{} ", v[k]),
            Raw::Float32(v) => write!(s, "{} ", v[k]),
            Raw::Int32(v) => write!(s, "{} ", v[k]),
            Raw::Int64(v) => write!(s, "{} ", v[k]),
            Raw::UInt8(v) => write!(s, "{} ", v[k]),
        };
    }

    fn bytes(&self) -> Vec<u8> {
        match self {
            Raw::Float64(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            Raw::Float32(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            Raw::Int32(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            Raw::Int64(v) => v.iter().flat_map(|x| x.to_le_bytes()).collect(),
            Raw::UInt8(v) => v.clone(),
        }
    }
}

/// One `<DataArray>` with its attributes (`name`: empty for none; `ncomp` values per
/// tuple, written without `NumberOfComponents` when 1 so that readers give scalars one
/// dimension).
fn data_array(
    s: &mut String,
    appended: &mut Vec<u8>,
    name: &str,
    ncomp: usize,
    raw: &Raw,
    format: VtuFormat,
) {
    let comps = if ncomp == 1 {
        String::new()
    } else {
        format!(" NumberOfComponents=\"{ncomp}\"")
    };
    let name = if name.is_empty() {
        String::new()
    } else {
        format!(" Name=\"{name}\"")
    };
    let (ty, f) = (raw.type_name(), format_name(format));
    let offset = match format {
        VtuFormat::Appended => format!(" offset=\"{}\"", appended.len()),
        _ => String::new(),
    };
    let _ = writeln!(
        s,
        "<DataArray type=\"{ty}\"{name}{comps} format=\"{f}\"{offset}>"
    );
    match format {
        VtuFormat::Ascii => {
            for k in 0..raw.len() {
                raw.text(k, s);
                if (k + 1) % ncomp.max(1) == 0 {
                    s.push('\n');
                }
            }
        }
        VtuFormat::Binary => {
            let (header, data) = compressed(&raw.bytes());
            s.push_str(&super::base64::encode(&header));
            s.push_str(&super::base64::encode(&data));
            s.push('\n');
        }
        VtuFormat::Appended => {
            let (header, data) = compressed(&raw.bytes());
            appended.extend_from_slice(&header);
            appended.extend_from_slice(&data);
        }
    }
    s.push_str("</DataArray>\n");
}

/// A field's values as written: Float64 as they are, or rounded to Float32.
fn raw<'a>(f: &Field<'a>, single: bool) -> Raw<'a> {
    if single {
        Raw::Float32(f.values.iter().map(|&v| v as f32).collect())
    } else {
        Raw::Float64(f.values)
    }
}

fn format_name(format: VtuFormat) -> &'static str {
    match format {
        VtuFormat::Ascii => "ascii",
        VtuFormat::Binary => "binary",
        VtuFormat::Appended => "appended",
    }
}

/// VTK's zlib-compressed binary of `bytes`: the `UInt64` header `[blocks, BLOCK, size of
/// the last block if partial else 0, compressed sizes…]` and the compressed blocks.
fn compressed(bytes: &[u8]) -> (Vec<u8>, Vec<u8>) {
    use std::io::Write as _;
    let mut header: Vec<u64> = vec![0, BLOCK as u64, (bytes.len() % BLOCK) as u64];
    let mut data = Vec::new();
    for block in bytes.chunks(BLOCK) {
        let mut z =
            flate2::write::ZlibEncoder::new(Vec::new(), flate2::Compression::new(COMPRESSION));
        z.write_all(block).expect("writing to memory");
        let c = z.finish().expect("writing to memory");
        header.push(c.len() as u64);
        data.extend_from_slice(&c);
    }
    header[0] = (header.len() - 3) as u64;
    (header.iter().flat_map(|x| x.to_le_bytes()).collect(), data)
}

/// Serialise cells `(vtk type, nodes)` with point and cell data.
fn grid(
    nodes: &[[f64; 3]],
    cells: &[(u8, Vec<usize>)],
    point_data: &[Field],
    cell_data: &[Field],
    comment: &str,
    encoding: Encoding,
) -> Result<Vec<u8>, Error> {
    let format = encoding.format;
    let single = encoding.precision == Precision::Single;
    let xyz: Vec<f64> = nodes.iter().flatten().copied().collect();
    let points = Field {
        name: "point coordinates",
        ncomp: 3,
        values: &xyz,
    };
    let all = point_data.iter().chain(cell_data).chain([&points]);
    for f in all.filter(|_| single) {
        if let Some(k) = f.values.iter().position(|v| v.abs() > f64::from(f32::MAX)) {
            return Err(Error::new(format!(
                "field '{}' has {} at entry {k}, beyond single precision: use output.precision = \"double\"",
                f.name, f.values[k]
            )));
        }
    }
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
    let compressor = match format {
        VtuFormat::Binary | VtuFormat::Appended => " compressor=\"vtkZLibDataCompressor\"",
        VtuFormat::Ascii => "",
    };
    let mut appended = Vec::new();
    let _ = writeln!(
        s,
        "<VTKFile type=\"UnstructuredGrid\" version=\"1.0\" byte_order=\"LittleEndian\" header_type=\"UInt64\"{compressor}>\n<UnstructuredGrid>"
    );
    let _ = writeln!(
        s,
        "<Piece NumberOfPoints=\"{}\" NumberOfCells=\"{}\">",
        nodes.len(),
        cells.len()
    );
    s.push_str("<PointData>\n");
    let a = &mut appended;
    for f in point_data {
        data_array(&mut s, a, f.name, f.ncomp, &raw(f, single), format);
    }
    s.push_str("</PointData>\n<CellData>\n");
    for f in cell_data {
        data_array(&mut s, a, f.name, f.ncomp, &raw(f, single), format);
    }
    s.push_str("</CellData>\n<Points>\n");
    data_array(&mut s, a, "", 3, &raw(&points, single), format);
    s.push_str("</Points>\n<Cells>\n");
    let connectivity: Vec<i64> = cells
        .iter()
        .flat_map(|(_, c)| c.iter().map(|&n| n as i64))
        .collect();
    let offsets: Vec<i64> = cells
        .iter()
        .scan(0i64, |off, (_, c)| {
            *off += c.len() as i64;
            Some(*off)
        })
        .collect();
    let types: Vec<u8> = cells.iter().map(|(t, _)| *t).collect();
    // Int32 where the numbers fit (half the bytes), else Int64
    let index = |v: Vec<i64>| match v.iter().all(|&x| x <= i64::from(i32::MAX)) {
        true => Raw::Int32(v.into_iter().map(|x| x as i32).collect()),
        false => Raw::Int64(v),
    };
    data_array(&mut s, a, "connectivity", 1, &index(connectivity), format);
    data_array(&mut s, a, "offsets", 1, &index(offsets), format);
    data_array(&mut s, a, "types", 1, &Raw::UInt8(types), format);
    s.push_str("</Cells>\n</Piece>\n</UnstructuredGrid>\n");
    let mut out = s.into_bytes();
    if format == VtuFormat::Appended {
        out.extend_from_slice(b"<AppendedData encoding=\"raw\">\n_");
        out.extend_from_slice(&appended);
        out.extend_from_slice(b"\n</AppendedData>\n");
    }
    out.extend_from_slice(b"</VTKFile>\n");
    Ok(out)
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
        Encoding {
            format: VtuFormat::Ascii,
            precision: Precision::Double,
        },
    )?;
    super::write_atomic(path, &text)
}

/// Write a result: the mesh cells with point data on the mesh nodes and cell data per
/// cell, encoded as `encoding` says.
pub fn write_fields(
    path: &Path,
    mesh: &Mesh,
    point_data: &[Field],
    cell_data: &[Field],
    encoding: Encoding,
) -> Result<(), Error> {
    let cells: Vec<(u8, Vec<usize>)> = (0..mesh.num_cells())
        .map(|c| (mesh.shape.vtk_type(), mesh.cell_nodes(c).to_vec()))
        .collect();
    let text = grid(&mesh.nodes, &cells, point_data, cell_data, "", encoding)?;
    super::write_atomic(path, &text)
}

/// Write a VTU of the cells given as (VTK cell type, node indices) over `nodes`, with
/// `point_data` and `cell_data`.
pub fn write_cells(
    path: &Path,
    nodes: &[[f64; 3]],
    cells: &[(u8, Vec<usize>)],
    point_data: &[Field],
    cell_data: &[Field],
    encoding: Encoding,
) -> Result<(), Error> {
    let text = grid(nodes, cells, point_data, cell_data, "", encoding)?;
    super::write_atomic(path, &text)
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

/// The opening tag that contains `key` and the text between it and the next
/// `</DataArray>`.
fn array_text<'a>(text: &'a str, key: &str) -> Option<(&'a str, &'a str)> {
    let start = text.find(key)?;
    let tag_start = text[..=start].rfind('<').unwrap_or(start);
    let open_end = start + text[start..].find('>')? + 1;
    // an empty element `<DataArray .../>` (VTK writes appended arrays so)
    if text[..open_end].ends_with("/>") {
        return Some((&text[tag_start..open_end], ""));
    }
    let close = open_end + text[open_end..].find("</DataArray>")?;
    // (ParaView puts <InformationKey> elements after the values, inside the array)
    let body = &text[open_end..close];
    let body = body.find('<').map_or(body, |k| &body[..k]);
    Some((&text[tag_start..open_end], body))
}

/// The value of attribute `key` in tag `tag`.
fn attribute<'a>(tag: &'a str, key: &str) -> Option<&'a str> {
    let k = tag.find(&format!(" {key}=\""))? + key.len() + 3;
    tag[k..].split('"').next()
}

/// How a file's binary arrays are laid out: its `<VTKFile>` attributes, and its raw
/// appended data (empty when it has none).
#[derive(Clone, Copy)]
struct Layout<'a> {
    /// bytes of a header item (`header_type`: UInt32, the default, or UInt64)
    header: usize,
    zlib: bool,
    appended: &'a [u8],
}

/// A `.vtu` read whole: the XML text before any `<AppendedData>` and the raw bytes of
/// that section after its `_` marker (the base of the arrays' offsets).
fn read_vtu(path: &Path) -> Result<(String, Vec<u8>), Error> {
    let mut bytes = super::read_bytes(path)?;
    let find = |what: &[u8], from: usize| {
        bytes[from.min(bytes.len())..]
            .windows(what.len())
            .position(|w| w == what)
            .map(|k| k + from)
    };
    let appended = match find(b"<AppendedData", 0) {
        None => Vec::new(),
        Some(start) => {
            let end = find(b">", start).unwrap_or(bytes.len());
            if !bytes[start..end]
                .windows(14)
                .any(|w| w == b"encoding=\"raw\"")
            {
                return Err(Error::new(format!(
                    "{}: <AppendedData> not raw (allowed: encoding=\"raw\")",
                    path.display()
                )));
            }
            // the '_' marker: the first byte after the tag and any white space
            let mark = (end + 1..bytes.len())
                .find(|&k| !bytes[k].is_ascii_whitespace())
                .filter(|&k| bytes[k] == b'_')
                .ok_or_else(|| {
                    Error::new(format!(
                        "{}: <AppendedData> without its '_' marker after the tag",
                        path.display()
                    ))
                })?;
            let appended = bytes.split_off(mark + 1);
            bytes.truncate(start);
            appended
        }
    };
    Ok((super::text_of(bytes), appended))
}

fn layout<'a>(text: &str, appended: &'a [u8]) -> Result<Layout<'a>, String> {
    let tag = text
        .find("<VTKFile")
        .and_then(|k| text[k..].find('>').map(|e| &text[k..k + e]))
        .ok_or("no <VTKFile> element")?;
    if attribute(tag, "byte_order").is_some_and(|o| o != "LittleEndian") {
        return Err("byte_order: allowed LittleEndian".into());
    }
    let header = match attribute(tag, "header_type") {
        None | Some("UInt32") => 4,
        Some("UInt64") => 8,
        Some(h) => return Err(format!("header_type=\"{h}\": allowed UInt32 or UInt64")),
    };
    let zlib = match attribute(tag, "compressor") {
        None => false,
        Some("vtkZLibDataCompressor") => true,
        Some(c) => {
            return Err(format!(
                "compressor=\"{c}\": allowed vtkZLibDataCompressor or none"
            ))
        }
    };
    Ok(Layout {
        header,
        zlib,
        appended,
    })
}

/// Header item `k` of `hb` bytes in `b` (which holds it).
fn item(b: &[u8], k: usize, hb: usize) -> u64 {
    let mut x = [0u8; 8];
    x[..hb].copy_from_slice(&b[k * hb..(k + 1) * hb]);
    u64::from_le_bytes(x)
}

/// The bytes of a raw appended array at `offset` (its header and blocks unencoded).
fn appended_bytes(tag: &str, layout: Layout) -> Result<Vec<u8>, String> {
    let offset: usize = attribute(tag, "offset")
        .and_then(|o| o.parse().ok())
        .ok_or("format=\"appended\" without a whole-number offset")?;
    let hb = layout.header;
    let raw = layout
        .appended
        .get(offset..)
        .filter(|r| r.len() >= hb)
        .ok_or(format!(
            "offset {offset} beyond the {} bytes of appended data",
            layout.appended.len()
        ))?;
    if !layout.zlib {
        let n = item(raw, 0, hb) as usize;
        return raw
            .get(hb..hb.saturating_add(n))
            .map(<[u8]>::to_vec)
            .ok_or(format!("an array of {n} bytes runs past the appended data"));
    }
    let blocks = item(raw, 0, hb) as usize;
    let hlen = blocks
        .checked_add(3)
        .and_then(|b| b.checked_mul(hb))
        .filter(|&h| h <= raw.len())
        .ok_or(format!(
            "a header of {blocks} blocks runs past the appended data"
        ))?;
    inflate(&raw[..hlen], &raw[hlen..], hb)
}

/// The blocks of a zlib-compressed array: `header` `[blocks, block size, last block's
/// size, compressed sizes…]` (items of `hb` bytes, all present) over the blocks `data`.
fn inflate(header: &[u8], data: &[u8], hb: usize) -> Result<Vec<u8>, String> {
    let blocks = item(header, 0, hb) as usize;
    let (size, last) = (item(header, 1, hb) as usize, item(header, 2, hb) as usize);
    let mut out = Vec::new();
    let mut at = 0usize;
    for k in 0..blocks {
        let c = item(header, 3 + k, hb) as usize;
        let block = data
            .get(at..at.saturating_add(c))
            .ok_or(format!("block {k} of {c} bytes runs past the data"))?;
        at += c;
        let want = if k + 1 == blocks && last > 0 {
            last
        } else {
            size
        };
        let mut inflated = Vec::new();
        use std::io::Read as _;
        flate2::read::ZlibDecoder::new(block)
            .take(want as u64)
            .read_to_end(&mut inflated)
            .map_err(|e| format!("block {k}: {e}"))?;
        if inflated.len() != want {
            return Err(format!(
                "block {k} inflates to {} bytes, its header says {want}",
                inflated.len()
            ));
        }
        out.extend_from_slice(&inflated);
    }
    Ok(out)
}

/// The values of the array with opening tag `tag` and text `body`, as f64: text
/// (`format="ascii"`), inline binary (base64, zlib-compressed or not, as `layout`
/// says) or raw appended (at the tag's `offset` in `layout`'s appended data). Every size
/// in a binary header is checked against the data it describes, and a block inflates to
/// at most its stated size, so no length field can make the reader allocate beyond a
/// bounded multiple of the file's size (with the arrays of a section each at their own
/// appended offset: [`arrays`] refuses a repeated one).
fn decode(tag: &str, body: &str, layout: Layout) -> Result<Vec<f64>, String> {
    let ty = attribute(tag, "type").unwrap_or("Float64");
    let appended = match attribute(tag, "format").unwrap_or("ascii") {
        "ascii" => {
            return body
                .split_whitespace()
                .map(|v| v.parse::<f64>().map_err(|_| format!("bad number '{v}'")))
                .collect()
        }
        "binary" => false,
        "appended" => true,
        f => return Err(format!("format=\"{f}\": allowed ascii, binary or appended")),
    };
    let body = body.trim();
    let hb = layout.header;
    let chars = |bytes: usize| bytes.div_ceil(3) * 4;
    let item = |b: &[u8], k: usize| item(b, k, hb);
    let b64 = |t: &str| super::base64::decode(t).map_err(|e| e.0);
    let prefix = |n: usize| body.get(..n.min(body.len())).unwrap_or("");
    let bytes = if appended {
        appended_bytes(tag, layout)?
    } else if layout.zlib {
        let first = b64(prefix(chars(hb)))?;
        if first.len() < hb {
            return Err("a binary array shorter than its header".into());
        }
        let blocks = item(&first, 0) as usize;
        if blocks > body.len() {
            return Err(format!(
                "a header of {blocks} blocks in {} characters",
                body.len()
            ));
        }
        let hchars = chars(hb * (3 + blocks));
        let header = b64(prefix(hchars))?;
        if header.len() < hb * (3 + blocks) || body.len() < hchars {
            return Err("a binary array shorter than its header".into());
        }
        inflate(&header, &b64(&body[hchars..])?, hb)?
    } else {
        // the header and the data as separate base64 streams (VTK) or as one
        let head = prefix(chars(hb));
        let (n, data) = if head.contains('=') {
            let h = b64(head)?;
            (h.get(..hb).map(|h| item(h, 0)), b64(&body[head.len()..])?)
        } else {
            let all = b64(body)?;
            let n = all.get(..hb).map(|h| item(h, 0));
            (n, all.get(hb..).unwrap_or(&[]).to_vec())
        };
        let n = n.ok_or("a binary array shorter than its header")? as usize;
        if n > data.len() {
            return Err(format!(
                "a header of {n} bytes over {} bytes of data",
                data.len()
            ));
        }
        data[..n].to_vec()
    };
    let size = match ty {
        "Float64" | "Int64" | "UInt64" => 8,
        "Float32" | "Int32" | "UInt32" => 4,
        "Int16" | "UInt16" => 2,
        "Int8" | "UInt8" => 1,
        t => {
            return Err(format!(
                "type=\"{t}\": allowed Float32/64, (U)Int8/16/32/64"
            ))
        }
    };
    if !bytes.len().is_multiple_of(size) {
        return Err(format!("{} bytes of {ty} values", bytes.len()));
    }
    Ok(bytes
        .chunks(size)
        .map(|b| {
            let mut x = [0u8; 8];
            x[..size].copy_from_slice(b);
            match ty {
                "Float64" => f64::from_le_bytes(x),
                "Float32" => f64::from(f32::from_le_bytes([x[0], x[1], x[2], x[3]])),
                "Int64" => i64::from_le_bytes(x) as f64,
                "Int32" => f64::from(i32::from_le_bytes([x[0], x[1], x[2], x[3]])),
                "Int16" => f64::from(i16::from_le_bytes([x[0], x[1]])),
                "Int8" => f64::from(x[0] as i8),
                _ => u64::from_le_bytes(x) as f64,
            }
        })
        .collect())
}

/// The point-data arrays of a `.vtu` (as [`write_fields`] writes them), by name:
/// `ncomp` values per point, point-major.
pub fn read_point_data(path: &Path) -> Result<Arrays, Error> {
    read_arrays(path, "PointData")
}

/// The cell-data arrays of a `.vtu`, by name (`ncomp` values per cell).
pub fn read_cell_data(path: &Path) -> Result<Arrays, Error> {
    read_arrays(path, "CellData")
}

/// A result file read once: its mesh, point data and cell data ([`read`],
/// [`read_point_data`], [`read_cell_data`] of one text).
pub type Frame = (Mesh, Arrays, Arrays);

/// Data arrays by name.
pub type Arrays = std::collections::HashMap<String, Vec<f64>>;

/// The mesh, point data and cell data of a result file, read and decoded once.
pub fn read_frame(path: &Path) -> Result<Frame, Error> {
    let name = path.display().to_string();
    let (text, appended) = read_vtu(path)?;
    Ok((
        parse(&text, &appended, &name)?,
        arrays(&text, &appended, &name, "PointData")?,
        arrays(&text, &appended, &name, "CellData")?,
    ))
}

fn read_arrays(path: &Path, section: &str) -> Result<Arrays, Error> {
    let (text, appended) = read_vtu(path)?;
    arrays(&text, &appended, &path.display().to_string(), section)
}

/// The arrays of `section` (PointData, CellData) of file text `text` (with its raw
/// `appended` data) named `name`.
fn arrays(text: &str, appended: &[u8], name: &str, section: &str) -> Result<Arrays, Error> {
    let err = |m: &str| Error::new(format!("{name}: {m}"));
    let start = text
        .find(&format!("<{section}"))
        .ok_or_else(|| err(&format!("no <{section}>")))?;
    let end = start
        + text[start..]
            .find(&format!("</{section}>"))
            .ok_or_else(|| err(&format!("no </{section}>")))?;
    let layout = layout(text, appended).map_err(|e| err(&e))?;
    let mut rest = &text[start..end];
    let mut out = std::collections::HashMap::new();
    // each appended array its own bytes: arrays sharing an offset could inflate one
    // block many times over
    let mut offsets = std::collections::HashSet::new();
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
        let (tag, body) =
            array_text(rest, "<DataArray").ok_or_else(|| err("an unclosed DataArray"))?;
        if attribute(tag, "format") == Some("appended") {
            let offset = attribute(tag, "offset").unwrap_or("");
            if !offsets.insert(offset) {
                return Err(err(&format!(
                    "{field}: a second array at appended offset {offset} (allowed: one array per offset)"
                )));
            }
        }
        let values = decode(tag, body, layout).map_err(|e| err(&format!("{field}: {e}")))?;
        out.insert(field, values);
        rest = &rest[tag_end..];
    }
    Ok(out)
}

/// Read a `.vtu` mesh as written by [`write_mesh`] (or by meshio or ParaView: ASCII,
/// inline binary or raw appended, zlib-compressed or not): the highest-dimensional
/// quadratic cells become the mesh, facets with a `region` value become boundary facets.
pub fn read(path: &Path) -> Result<Mesh, Error> {
    let (text, appended) = read_vtu(path)?;
    parse(&text, &appended, &path.display().to_string())
}

/// The mesh of file text `text` (with its raw `appended` data) named `name` ([`read`]).
fn parse(text: &str, appended: &[u8], name: &str) -> Result<Mesh, Error> {
    let err = |m: &str| Error::new(format!("{name}: {m}"));
    if !text.contains("<VTKFile") {
        return Err(err("not a VTK XML file (no <VTKFile> element; allowed: a .vtu as ParaView or meshio write it)"));
    }
    let layout = layout(text, appended).map_err(|e| err(&e))?;
    let nums = |key: &str| -> Result<Vec<f64>, Error> {
        let (tag, body) =
            array_text(text, key).ok_or_else(|| err(&format!("no DataArray {key}")))?;
        decode(tag, body, layout).map_err(|e| err(&format!("{key}: {e}")))
    };
    let pts_start = text.find("<Points>").ok_or_else(|| err("no <Points>"))?;
    let (tag, pts) =
        array_text(&text[pts_start..], "<DataArray").ok_or_else(|| err("no point coordinates"))?;
    let xyz: Vec<f64> =
        decode(tag, pts, layout).map_err(|e| err(&format!("point coordinates: {e}")))?;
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
    mesh.attach_boundary(&facets).map_err(|e| e.context(name))?;
    mesh.validate().map_err(|e| e.context(name))?;
    Ok(mesh)
}
