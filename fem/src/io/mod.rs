//! Mesh and result files in formats the Python package meshio (and ParaView, Gmsh) read:
//! Gmsh MSH 4.1 ASCII ([`msh`]) and VTK XML unstructured grids with ParaView `.pvd` time
//! series ([`vtu`]).

pub mod msh;
pub mod vtu;

use crate::mesh::Mesh;
use crate::Error;
use std::path::Path;

/// Read a mesh, choosing the format by extension (`.msh` or `.vtu`).
pub fn read_mesh(path: &Path) -> Result<Mesh, Error> {
    match path.extension().and_then(|e| e.to_str()) {
        Some("msh") => msh::read(path),
        Some("vtu") => vtu::read(path),
        other => Err(Error::new(format!(
            "{}: unknown mesh format '{}' (allowed: .msh, .vtu)",
            path.display(),
            other.unwrap_or("")
        ))),
    }
}

/// Write a mesh with its regions, choosing the format by extension (`.msh` or `.vtu`).
pub fn write_mesh(path: &Path, mesh: &Mesh) -> Result<(), Error> {
    match path.extension().and_then(|e| e.to_str()) {
        Some("msh") => msh::write(path, mesh),
        Some("vtu") => vtu::write_mesh(path, mesh),
        other => Err(Error::new(format!(
            "{}: unknown mesh format '{}' (allowed: .msh, .vtu)",
            path.display(),
            other.unwrap_or("")
        ))),
    }
}

/// Write `value` as pretty JSON to `path` (atomically, [`write_atomic`]); the text.
pub fn write_json<T: serde::Serialize>(path: &Path, value: &T) -> Result<String, Error> {
    let json = serde_json::to_string_pretty(value).expect("plain data serializes");
    write_atomic(path, json.as_bytes())?;
    Ok(json)
}

/// Write `contents` to `path` through a temporary file and a rename, so that a failed
/// write never leaves a truncated file behind.
pub fn write_atomic(path: &Path, contents: &[u8]) -> Result<(), Error> {
    let tmp = path.with_extension(format!(
        "{}.tmp",
        path.extension().and_then(|e| e.to_str()).unwrap_or("")
    ));
    std::fs::write(&tmp, contents)
        .map_err(|e| Error::new(format!("{}: cannot write: {e}", path.display())))?;
    std::fs::rename(&tmp, path)
        .map_err(|e| Error::new(format!("{}: cannot rename into place: {e}", path.display())))
}
