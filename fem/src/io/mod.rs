//! Mesh and result files in formats the Python package meshio (and ParaView, Gmsh) read:
//! Gmsh MSH 4.1 ASCII ([`msh`]) and VTK XML unstructured grids with ParaView `.pvd` time
//! series ([`vtu`]).

pub mod base64;
pub mod msh;
pub mod vtu;

use crate::mesh::Mesh;
use crate::Error;
use std::path::Path;

/// A file's text for the ASCII readers. Bytes that are not UTF-8 (a binary MSH or VTU,
/// random data) are read lossily, so the reader sees the file's header and names what the
/// file is and what is allowed, instead of failing on the first byte.
pub(crate) fn read_text(path: &Path) -> Result<String, Error> {
    Ok(text_of(read_bytes(path)?))
}

/// A file's bytes, or an error naming it.
pub(crate) fn read_bytes(path: &Path) -> Result<Vec<u8>, Error> {
    std::fs::read(path).map_err(|e| Error::new(format!("{}: cannot read: {e}", path.display())))
}

/// `bytes` as text, lossily where they are not UTF-8 ([`read_text`]).
pub(crate) fn text_of(bytes: Vec<u8>) -> String {
    match String::from_utf8(bytes) {
        Ok(s) => s,
        Err(e) => String::from_utf8_lossy(e.as_bytes()).into_owned(),
    }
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

/// A CSV time series written a row at a time (flushed after each, so that a run
/// stopped at any point leaves every committed row readable).
pub struct CsvLog {
    file: std::io::BufWriter<std::fs::File>,
    path: std::path::PathBuf,
}

impl CsvLog {
    /// Create `dir/name` with its header line.
    pub fn create(dir: &Path, name: &str, header: &str) -> Result<CsvLog, Error> {
        let path = dir.join(name);
        let file = std::fs::File::create(&path)
            .map(std::io::BufWriter::new)
            .map_err(|e| Error::new(format!("{}: cannot create: {e}", path.display())))?;
        let mut log = CsvLog { file, path };
        log.row(header)?;
        Ok(log)
    }

    /// Append one line.
    pub fn row(&mut self, row: &str) -> Result<(), Error> {
        use std::io::Write as _;
        writeln!(self.file, "{row}")
            .and_then(|_| self.file.flush())
            .map_err(|e| Error::new(format!("{}: {e}", self.path.display())))
    }
}

/// The output directory of a run (none: no files): `summary.json`, other result files,
/// and the time series `NAME-NNNNN.vtu` indexed by `NAME.pvd` for ParaView, a frame
/// where the scene's `output` table ([`crate::scene::Output`]) makes it due.
pub struct OutputDir {
    dir: Option<std::path::PathBuf>,
    name: &'static str,
    settings: crate::scene::Output,
    default_interval: usize,
    /// the time of the next frame by `output.every`
    next: f64,
    pvd: Vec<(f64, String)>,
}

/// A frame due: where to write it and how ([`OutputDir::frame`]).
pub struct Frame {
    pub path: std::path::PathBuf,
    settings: crate::scene::Output,
}

impl Frame {
    /// A frame at `path` with the default settings (every field, compressed binary,
    /// double precision).
    pub fn new(path: impl Into<std::path::PathBuf>) -> Frame {
        Frame {
            path: path.into(),
            settings: Default::default(),
        }
    }

    /// Write the frame: the mesh with the point and cell fields that `output.fields`
    /// selects, encoded as `output.format` says.
    pub fn write(
        &self,
        mesh: &Mesh,
        point_data: &[vtu::Field],
        cell_data: &[vtu::Field],
    ) -> Result<(), Error> {
        let writes = |f: &&vtu::Field| self.settings.writes(f.name);
        let point: Vec<vtu::Field> = point_data.iter().filter(writes).copied().collect();
        let cell: Vec<vtu::Field> = cell_data.iter().filter(writes).copied().collect();
        vtu::write_fields(&self.path, mesh, &point, &cell, self.settings.encoding())
    }

    /// [`write`](Self::write) for cells given as (VTK cell type, node indices) over
    /// `nodes`: a polyline of segments (type 3), an interface that is not a [`Mesh`].
    pub fn write_cells(
        &self,
        nodes: &[[f64; 3]],
        cells: &[(u8, Vec<usize>)],
        point_data: &[vtu::Field],
        cell_data: &[vtu::Field],
    ) -> Result<(), Error> {
        let writes = |f: &&vtu::Field| self.settings.writes(f.name);
        let point: Vec<vtu::Field> = point_data.iter().filter(writes).copied().collect();
        let cell: Vec<vtu::Field> = cell_data.iter().filter(writes).copied().collect();
        vtu::write_cells(
            &self.path,
            nodes,
            cells,
            &point,
            &cell,
            self.settings.encoding(),
        )
    }
}

impl OutputDir {
    /// Create `dir` (when given) for process `name` with its `output` settings, checked
    /// against the `fields` it writes, and its default interval
    /// ([`crate::scene::Output::due`]).
    pub fn create(
        dir: Option<&Path>,
        name: &'static str,
        settings: &crate::scene::Output,
        default_interval: usize,
        fields: &[&str],
    ) -> Result<OutputDir, Error> {
        settings.validate(&format!("{name}.output"), fields)?;
        if let Some(d) = dir {
            std::fs::create_dir_all(d)
                .map_err(|e| Error::new(format!("{}: cannot create: {e}", d.display())))?;
        }
        Ok(OutputDir {
            dir: dir.map(Path::to_path_buf),
            name,
            settings: settings.clone(),
            default_interval,
            next: f64::NAN,
            pvd: Vec::new(),
        })
    }

    /// A run continued after time `t` (a restart): the frames by `output.every` go on
    /// at the schedule's next time after `t`, as in the uninterrupted run.
    pub fn resume(&mut self, t: f64) {
        self.next = self.settings.next_after(t);
    }

    /// The directory, if the run writes files.
    pub fn dir(&self) -> Option<&Path> {
        self.dir.as_deref()
    }

    /// After step `k` (1-based) of `steps`, at time `t`: where a frame is due, `write` the
    /// VTU `NAME-{number:05}.vtu` (with the [`Frame`] it is given) and add it to
    /// `NAME.pvd`, which indexes exactly the frames written.
    pub fn frame(
        &mut self,
        (k, steps): (usize, usize),
        number: usize,
        t: f64,
        write: impl FnOnce(&Frame) -> Result<(), Error>,
    ) -> Result<(), Error> {
        let Some(dir) = &self.dir else {
            return Ok(());
        };
        if !self
            .settings
            .due(k, steps, t, &mut self.next, self.default_interval)
        {
            return Ok(());
        }
        let file = format!("{}-{number:05}.vtu", self.name);
        write(&Frame {
            path: dir.join(&file),
            settings: self.settings.clone(),
        })?;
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
