//! Mesh and result files in formats the Python package meshio (and ParaView, Gmsh) read:
//! Gmsh MSH 4.1 ASCII ([`msh`]) and VTK XML unstructured grids with ParaView `.pvd` time
//! series ([`vtu`]).

pub mod msh;
pub mod vtu;

use crate::mesh::Mesh;
use crate::Error;
use std::path::Path;

/// A file's text for the ASCII readers. Bytes that are not UTF-8 (a binary MSH or VTU,
/// random data) are read lossily, so the reader sees the file's header and names what the
/// file is and what is allowed, instead of failing on the first byte.
pub(crate) fn read_text(path: &Path) -> Result<String, Error> {
    let bytes = std::fs::read(path)
        .map_err(|e| Error::new(format!("{}: cannot read: {e}", path.display())))?;
    Ok(match String::from_utf8(bytes) {
        Ok(s) => s,
        Err(e) => String::from_utf8_lossy(e.as_bytes()).into_owned(),
    })
}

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

/// The output directory of a run (none: no files): `summary.json`, other result files,
/// and the time series `NAME-NNNNN.vtu` indexed by `NAME.pvd` for ParaView, a frame
/// where the scene's `output` table ([`crate::scene::Output`]) makes it due.
pub struct OutputDir {
    dir: Option<std::path::PathBuf>,
    name: &'static str,
    settings: crate::scene::Output,
    default_interval: usize,
    pvd: Vec<(f64, String)>,
}

impl OutputDir {
    /// Create `dir` (when given) for process `name` with its `output` settings and its
    /// default interval ([`crate::scene::Output::due`]).
    pub fn create(
        dir: Option<&Path>,
        name: &'static str,
        settings: &crate::scene::Output,
        default_interval: usize,
    ) -> Result<OutputDir, Error> {
        if let Some(d) = dir {
            std::fs::create_dir_all(d)
                .map_err(|e| Error::new(format!("{}: cannot create: {e}", d.display())))?;
        }
        Ok(OutputDir {
            dir: dir.map(Path::to_path_buf),
            name,
            settings: settings.clone(),
            default_interval,
            pvd: Vec::new(),
        })
    }

    /// The directory, if the run writes files.
    pub fn dir(&self) -> Option<&Path> {
        self.dir.as_deref()
    }

    /// After step `k` (1-based) of `steps`, at time `t`: where a frame is due, `write` the
    /// VTU `NAME-{number:05}.vtu` to the path it is given and add it to `NAME.pvd`.
    pub fn frame(
        &mut self,
        (k, steps): (usize, usize),
        number: usize,
        t: f64,
        write: impl FnOnce(&Path) -> Result<(), Error>,
    ) -> Result<(), Error> {
        let Some(dir) = &self.dir else {
            return Ok(());
        };
        if !self.settings.due(k, steps, self.default_interval) {
            return Ok(());
        }
        let file = format!("{}-{number:05}.vtu", self.name);
        write(&dir.join(&file))?;
        self.pvd.push((t, file));
        vtu::write_pvd(&dir.join(format!("{}.pvd", self.name)), &self.pvd)
    }

    /// Write `file` (atomically) where the run has a directory.
    pub fn write(&self, file: &str, contents: &[u8]) -> Result<(), Error> {
        match &self.dir {
            Some(d) => write_atomic(&d.join(file), contents),
            None => Ok(()),
        }
    }

    /// Write `summary.json` where the run has a directory.
    pub fn summary<T: serde::Serialize>(&self, summary: &T) -> Result<(), Error> {
        match &self.dir {
            Some(d) => write_json(&d.join("summary.json"), summary).map(|_| ()),
            None => Ok(()),
        }
    }
}
