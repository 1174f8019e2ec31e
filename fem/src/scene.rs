//! What the processes' TOML scenes share: `--set key.path=value` overrides and typed
//! sections with messages that name the file and the section.
//!
//! A scene file holds a `[scene]` header and one section per process (`[fluid]`,
//! `[solid]`, ...); each process reads the header and its own section and ignores the
//! others.

use crate::Error;
use serde::Deserialize;

/// The `[scene]` header every process reads.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Header {
    pub name: String,
    pub dim: usize,
    /// end time (steady scenes: ignored)
    #[serde(default)]
    pub t_end: f64,
    /// number of time steps (steady scenes: ignored)
    #[serde(default = "one")]
    pub steps: usize,
    /// threads for assembly in every process (default 2, this machine's cores); the
    /// assembly is split into this many parts, so results are the same to the last bit
    /// for the same setting on any machine; the linear solvers run on one
    #[serde(default)]
    pub threads: Option<usize>,
    /// the memory a process may use, in GiB (default: what the machine has available;
    /// a run estimated beyond it is refused before it starts, fem::size)
    #[serde(default)]
    pub max_memory_gib: Option<f64>,
    /// the steps after which the run writes a checkpoint to continue from
    /// (`wire::checkpoint`)
    #[serde(default)]
    pub checkpoint: Option<CheckpointSchedule>,
}

/// `[scene] checkpoint = { every = N, at = [k, ...] }`: a checkpoint after every `N`-th
/// step and after the steps `at` (counted from the run's start, 1 the first).
#[derive(Clone, Debug, Default, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct CheckpointSchedule {
    #[serde(default)]
    pub every: Option<usize>,
    #[serde(default)]
    pub at: Vec<usize>,
}

impl CheckpointSchedule {
    /// Whether a checkpoint is due after `step` steps.
    pub fn due(&self, step: usize) -> bool {
        self.every.is_some_and(|n| n > 0 && step.is_multiple_of(n)) || self.at.contains(&step)
    }

    /// Checks against a run of `steps` steps.
    pub fn validate(&self, steps: usize) -> Result<(), String> {
        if self.every == Some(0) {
            return Err("scene.checkpoint.every = 0: at least 1 (leave it out for none)".into());
        }
        if let Some(k) = self.at.iter().find(|&&k| k == 0) {
            return Err(format!(
                "scene.checkpoint.at: step {k}: steps count from 1 (a checkpoint is written after a step)"
            ));
        }
        if let Some(k) = self.at.iter().find(|&&k| k > steps + 1) {
            return Err(format!(
                "scene.checkpoint.at: step {k} is beyond the run's {steps} steps (scene.steps)"
            ));
        }
        Ok(())
    }
}

impl Header {
    /// The threads a process uses for assembly.
    pub fn threads(&self) -> usize {
        self.threads.unwrap_or(2).max(1)
    }

    /// Checks of the header that every process makes.
    pub fn validate(&self) -> Result<(), String> {
        if let Some(g) = self.max_memory_gib.filter(|g| !(*g > 0.0)) {
            return Err(format!("scene.max_memory_gib = {g}: must be positive"));
        }
        if let Some(c) = &self.checkpoint {
            c.validate(self.steps)?;
        }
        match self.threads {
            Some(0) => Err("scene.threads = 0: allowed 1..=64 (default 2)".into()),
            Some(n) if n > 64 => Err(format!("scene.threads = {n}: allowed 1..=64 (default 2)")),
            _ => Ok(()),
        }
    }
}

fn one() -> usize {
    1
}

/// `newton = { .. }` of every process section: one set of keys with one meaning; each
/// process takes the keys it uses (with its own defaults) and refuses the others by name
/// ([`Newton::uses`]).
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Newton {
    /// converged when the residual norm is below `rtol` times the first
    pub rtol: Option<f64>,
    /// … or below `atol`
    pub atol: Option<f64>,
    /// … or a correction (after the first) is below `utol` times the state
    pub utol: Option<f64>,
    /// iterations per step (per load increment) before the step fails
    pub max_iterations: Option<usize>,
    /// halvings of a correction that made the residual grow
    pub max_backtracks: Option<usize>,
    /// load stepping: the smallest increment of a cutback (in load factor)
    pub min_increment: Option<f64>,
    /// reuse the factorization across iterations and steps while the residual contracts
    /// by at least `reuse_ratio` per iteration (modified Newton)
    pub reuse_factorization: Option<bool>,
    pub reuse_ratio: Option<f64>,
    /// the matrix of the corrections: "symmetric" (LDLᵀ of the symmetric part) or
    /// "jacobian" (LU of the Newton Jacobian)
    pub matrix: Option<String>,
    /// a generalized-Newtonian viscosity: "picard" (successive substitution, eq. 14) or
    /// "newton" (its full tangent)
    pub viscosity: Option<String>,
    /// the linear solve of a Jacobian correction: "direct" (the LU, refactorized when the
    /// contraction slows) or "gmres" (GMRES on the current Jacobian preconditioned by the
    /// last LU, refactorized only when GMRES needs more than `gmres_iterations`) or, for
    /// the fluid's symmetric corrections, "iterative" (flexible GMRES with a block
    /// preconditioner, no factorization: [`crate::saddle`])
    pub linear: Option<String>,
    /// GMRES's tolerance relative to the Newton residual (inexact Newton)
    pub gmres_rtol: Option<f64>,
    pub gmres_iterations: Option<usize>,
    /// the LU's pivoting: "restricted" (inside the supernodes of the symmetric pattern,
    /// [`crate::linsolve::SymmetricPatternLu`]) or "partial" (faer's, fill of AᵀA)
    pub pivoting: Option<String>,
}

impl Newton {
    /// The keys of the table that are set, in the order of the table.
    fn set_keys(&self) -> Vec<&'static str> {
        [
            ("rtol", self.rtol.is_some()),
            ("atol", self.atol.is_some()),
            ("utol", self.utol.is_some()),
            ("max_iterations", self.max_iterations.is_some()),
            ("max_backtracks", self.max_backtracks.is_some()),
            ("min_increment", self.min_increment.is_some()),
            ("reuse_factorization", self.reuse_factorization.is_some()),
            ("reuse_ratio", self.reuse_ratio.is_some()),
            ("matrix", self.matrix.is_some()),
            ("viscosity", self.viscosity.is_some()),
            ("linear", self.linear.is_some()),
            ("gmres_rtol", self.gmres_rtol.is_some()),
            ("gmres_iterations", self.gmres_iterations.is_some()),
            ("pivoting", self.pivoting.is_some()),
        ]
        .into_iter()
        .filter_map(|(k, set)| set.then_some(k))
        .collect()
    }

    /// An error naming the first key set that `process` does not use (it uses `keys`).
    pub fn uses(&self, process: &str, keys: &[&str]) -> Result<(), String> {
        match self.set_keys().into_iter().find(|k| !keys.contains(k)) {
            Some(k) => Err(format!(
                "{process}.newton.{k}: the {process} does not use it (it uses {})",
                keys.join(", ")
            )),
            None => Ok(()),
        }
    }
}

/// `output = { interval, every, start, end, fields, format, precision, vtu }` of every process
/// section: VTU/PVD files for ParaView. A frame is due by step (`interval`) or by time
/// (`every`), inside the window `[start, end]` of the run's time, and the last step is
/// written when it is inside the window.
#[derive(Clone, Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Output {
    /// write the VTU of every `interval`-th step (counted from 1) and of the last; 0:
    /// the last only (default: the process's, see [`Output::due`])
    pub interval: Option<usize>,
    /// write a frame every `every` time units instead: at the first step that reaches
    /// each `start + j every` (j ≥ 0 with a `start`, j ≥ 1 from t = 0 without)
    pub every: Option<f64>,
    /// no frame before this time (default: the start of the run)
    pub start: Option<f64>,
    /// no frame after this time (default: the end of the run)
    pub end: Option<f64>,
    /// the fields to write (default: all the process writes); the geometry always
    pub fields: Option<Vec<String>>,
    /// `"binary"` (zlib-compressed inline base64, the default), `"appended"` (the same
    /// blocks raw in an appended section, a quarter smaller) or `"ascii"`
    pub format: Option<crate::io::vtu::VtuFormat>,
    /// `"double"` (the default: every bit) or `"single"` field values and coordinates
    pub precision: Option<crate::io::vtu::Precision>,
    /// write VTU/PVD at all (default true)
    pub vtu: Option<bool>,
}

impl Output {
    /// Check the settings of `section` (`"fluid.output"`) against the fields its process
    /// writes: one of `interval` and `every`, positive and finite times, `start ≤ end`,
    /// known field names (each error names the key, the value and what is allowed).
    pub fn validate(&self, section: &str, fields: &[&str]) -> Result<(), crate::Error> {
        let err = |m: String| Err(crate::Error::new(format!("{section}.{m}")));
        if self.interval.is_some() && self.every.is_some() {
            return err(
                "interval and every: give one (interval counts steps, every time units)".into(),
            );
        }
        if let Some(e) = self.every {
            if !(e > 0.0 && e.is_finite()) {
                return err(format!("every = {e}: allowed a positive time"));
            }
        }
        for (key, v) in [("start", self.start), ("end", self.end)] {
            if let Some(v) = v.filter(|v| !v.is_finite()) {
                return err(format!("{key} = {v}: allowed a finite time"));
            }
        }
        if let (Some(a), Some(b)) = (self.start, self.end) {
            if a > b {
                return err(format!("start = {a} after end = {b}: allowed start <= end"));
            }
        }
        if let Some(names) = &self.fields {
            for n in names {
                if !fields.contains(&n.as_str()) {
                    return err(format!(
                        "fields: '{n}' is not written (allowed: {})",
                        fields.join(", ")
                    ));
                }
            }
        }
        Ok(())
    }

    /// Whether step `k` (1-based) of `steps`, ending at time `t`, gets a VTU, with the
    /// process's default interval (the fluid: 0, the last only; the solid: 1, every load
    /// level); `next` is the time of the next frame by `every` (advanced past `t` when
    /// the frame is due).
    pub fn due(
        &self,
        k: usize,
        steps: usize,
        t: f64,
        next: &mut f64,
        default_interval: usize,
    ) -> bool {
        let inside = self.start.is_none_or(|a| t >= a - 1e-12 * a.abs().max(1.0))
            && self.end.is_none_or(|b| t <= b + 1e-12 * b.abs().max(1.0));
        if !self.vtu.unwrap_or(true) || !inside {
            return false;
        }
        let by_rule = match self.every {
            Some(e) => {
                // the schedule start + j·every, from the run's start (t = 0) by default,
                // in closed form (no drift, no loop however small `every` is)
                let start = self.start.unwrap_or(0.0);
                if !next.is_finite() {
                    // (the initial state is no frame: without a start the first is at
                    // one `every`)
                    *next = self.start.unwrap_or(e);
                }
                let due = t >= *next - 1e-9 * e;
                if due {
                    let j = ((t - start) / e + 1e-9).floor() + 1.0;
                    *next = start + j * e;
                }
                due
            }
            None => {
                let interval = self.interval.unwrap_or(default_interval);
                interval > 0 && k.is_multiple_of(interval)
            }
        };
        by_rule || k == steps
    }

    /// The time of the first frame by `every` after time `t` (NaN without `every`: the
    /// schedule starts with the first frame).
    pub fn next_after(&self, t: f64) -> f64 {
        let Some(e) = self.every else {
            return f64::NAN;
        };
        match self.start {
            Some(a) if t < a => a,
            None if t < e => e,
            _ => {
                let start = self.start.unwrap_or(0.0);
                start + (((t - start) / e + 1e-9).floor() + 1.0) * e
            }
        }
    }

    /// Whether a field goes into the frames.
    pub fn writes(&self, field: &str) -> bool {
        self.fields
            .as_ref()
            .is_none_or(|f| f.iter().any(|n| n == field))
    }

    /// The encoding of the frames.
    pub fn encoding(&self) -> crate::io::vtu::Encoding {
        crate::io::vtu::Encoding {
            format: self.format.unwrap_or_default(),
            precision: self.precision.unwrap_or_default(),
        }
    }
}

/// Cells per edge of a generated mesh: one number or one per direction.
#[derive(Clone, Debug)]
pub enum Cells {
    One(usize),
    Each(Vec<usize>),
}

impl<'de> Deserialize<'de> for Cells {
    /// One count or a list of counts, each a whole number; anything else (a negative,
    /// fractional or empty value) is named with what is allowed (an untagged enum would
    /// say only that no variant matched).
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        use serde::de::Error as _;
        let allowed = "allowed: a whole number of cells per edge (1 or more), or one per direction such as [8, 4]";
        let v = toml::Value::deserialize(d)?;
        let count = |c: &toml::Value| match c.as_integer() {
            // 0 is the generator's to name with its allowed range
            Some(n) if n >= 0 => Ok(n as usize),
            _ => Err(D::Error::custom(format!("mesh.cells = {v}: {allowed}"))),
        };
        match &v {
            toml::Value::Array(a) if !a.is_empty() => a
                .iter()
                .map(count)
                .collect::<Result<_, _>>()
                .map(Cells::Each),
            toml::Value::Array(_) => Err(D::Error::custom(format!("mesh.cells = []: {allowed}"))),
            _ => count(&v).map(Cells::One),
        }
    }
}

impl Default for Cells {
    fn default() -> Self {
        Cells::One(4)
    }
}

impl Cells {
    pub fn to_vec(&self) -> Vec<usize> {
        match self {
            Cells::One(n) => vec![*n],
            Cells::Each(v) => v.clone(),
        }
    }
}

/// Set `path = value` in a TOML table, creating tables on the way. The value is TOML
/// (`8`, `"tet"`, `[1, 0, 0]`); anything that does not parse as TOML is taken as a string.
/// A key `name[k]` picks entry `k` of an array of tables (`solid.load[0].value=2.0`).
pub fn set_key(table: &mut toml::Table, path: &str, value: &str) -> Result<(), Error> {
    let parsed: toml::Value = match toml::from_str::<toml::Table>(&format!("v = {value}")) {
        Ok(mut t) => t.remove("v").expect("v"),
        Err(_) => toml::Value::String(value.to_string()),
    };
    let keys: Vec<&str> = path.split('.').collect();
    if keys.iter().any(|k| k.is_empty()) {
        return Err(Error::new(format!(
            "--set {path}: empty key (allowed: dotted names such as solid.mesh.cells)"
        )));
    }
    let mut t = table;
    for (i, k) in keys.iter().enumerate() {
        let so_far = keys[..=i].join(".");
        // name[k]: entry k of an array of tables
        let (name, index) = match k.strip_suffix(']').and_then(|k| k.split_once('[')) {
            Some((name, idx)) => {
                let idx: usize = idx.parse().map_err(|_| {
                    Error::new(format!("--set {path}: '{so_far}': index must be a number"))
                })?;
                (name, Some(idx))
            }
            None => (*k, None),
        };
        if i + 1 == keys.len() && index.is_none() {
            t.insert(name.to_string(), parsed);
            return Ok(());
        }
        let entry = match index {
            None => t
                .entry(name.to_string())
                .or_insert_with(|| toml::Value::Table(Default::default())),
            Some(idx) => {
                let array = t
                    .get_mut(name)
                    .and_then(|v| v.as_array_mut())
                    .ok_or_else(|| Error::new(format!("--set {path}: '{name}' is not an array")))?;
                let len = array.len();
                let item = array.get_mut(idx).ok_or_else(|| {
                    Error::new(format!(
                        "--set {path}: '{so_far}': '{name}' has {len} entries (indices 0 to {})",
                        len.saturating_sub(1)
                    ))
                })?;
                if i + 1 == keys.len() {
                    *item = parsed;
                    return Ok(());
                }
                item
            }
        };
        t = entry
            .as_table_mut()
            .ok_or_else(|| Error::new(format!("--set {path}: '{so_far}' is not a table")))?;
    }
    Ok(())
}

/// Parse scene text (`name` is the file, for messages) and apply the overrides.
pub fn table(text: &str, name: &str, sets: &[(String, String)]) -> Result<toml::Table, Error> {
    table_with(text, name, sets, &[])
}

/// [`table`] allowing the process sections `extra` too ([`check_sections`]).
pub fn table_with(
    text: &str,
    name: &str,
    sets: &[(String, String)],
    extra: &[String],
) -> Result<toml::Table, Error> {
    let mut table: toml::Table = toml::from_str(text)
        .map_err(|e| Error::new(format!("{name}: {}", e.to_string().trim())))?;
    for (k, v) in sets {
        set_key(&mut table, k, v)?;
    }
    check_sections(&table, name, extra)?;
    check_finite(&table, name)?;
    Ok(table)
}

/// Every number of a scene is finite: TOML's `inf` and `nan` are refused where they are
/// read, with their key, before any process starts work (no scene quantity has an
/// infinite or undefined value; a value without bound is a key left out).
pub fn check_finite(table: &toml::Table, name: &str) -> Result<(), Error> {
    fn walk(v: &toml::Value, key: &str, name: &str) -> Result<(), Error> {
        match v {
            toml::Value::Float(x) if !x.is_finite() => Err(Error::new(format!(
                "{name}: {key} = {x}: must be a finite number (inf and nan are not allowed)"
            ))),
            toml::Value::Table(t) => t.iter().try_for_each(|(k, v)| {
                let path = if key.is_empty() {
                    k.clone()
                } else {
                    format!("{key}.{k}")
                };
                walk(v, &path, name)
            }),
            toml::Value::Array(a) => a
                .iter()
                .enumerate()
                .try_for_each(|(i, v)| walk(v, &format!("{key}[{i}]"), name)),
            _ => Ok(()),
        }
    }
    table.iter().try_for_each(|(k, v)| walk(v, k, name))
}

/// The top-level sections a scene may have: `[scene]`, `[coupling]`, the processes
/// `[fluid]`, `[solid]`, `[grid]`, `[valve]` (and `[valve_NAME]`; in a fictitious-domain
/// scene `[solid_NAME]`), and any process the scene names a command for
/// (`coupling.NAME_command`). Anything else — a misspelled section, a `--set` path that
/// matches no section — is an error naming it and what is allowed (within a section,
/// each process refuses the keys it does not know). `extra`: more process names (the
/// coupler's `--command NAME=…`). A Setup text from the coupler (it has `[serve]`) was
/// checked by the coupler.
pub fn check_sections(table: &toml::Table, name: &str, extra: &[String]) -> Result<(), Error> {
    if table.contains_key("serve") {
        return Ok(());
    }
    let mut allowed: Vec<String> = ["scene", "coupling", "fluid", "solid", "grid", "valve"]
        .iter()
        .map(|s| s.to_string())
        .chain(extra.iter().cloned())
        .collect();
    if let Some(c) = table.get("coupling").and_then(|c| c.as_table()) {
        allowed.extend(
            c.keys()
                .filter_map(|k| k.strip_suffix("_command"))
                .map(str::to_string),
        );
    }
    // more solids are bodies of the fictitious domain only ([solid_in], …)
    let fictitious = table
        .get("coupling")
        .and_then(|c| c.get("scheme"))
        .and_then(|s| s.as_str())
        == Some("fictitious_domain");
    for k in table.keys() {
        // bodies of the fictitious domain: [valve], [valve_in], …, [solid], [solid_in], …
        let body = k.starts_with("valve_") || (fictitious && k.starts_with("solid_"));
        if !allowed.contains(k) && !body {
            let list: Vec<String> = allowed.iter().map(|a| format!("[{a}]")).collect();
            return Err(Error::new(format!(
                "{name}: unknown section [{k}] (or a --set path under it): allowed {}, [valve_NAME], [solid_NAME] (coupling.scheme = \"fictitious_domain\"), or a process named by coupling.NAME_command",
                list.join(", ")
            )));
        }
    }
    Ok(())
}

/// Read a scene file into a table with the overrides applied.
pub fn read_table(path: &std::path::Path, sets: &[(String, String)]) -> Result<toml::Table, Error> {
    read_table_with(path, sets, &[])
}

/// [`read_table`] for a coupler that also runs the processes named in `extra`.
pub fn read_table_with(
    path: &std::path::Path,
    sets: &[(String, String)],
    extra: &[String],
) -> Result<toml::Table, Error> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::new(format!("{}: cannot read: {e}", path.display())))?;
    table_with(&text, &path.display().to_string(), sets, extra)
}

/// The typed section `[key]` of a scene table.
pub fn section<T: serde::de::DeserializeOwned>(
    table: &toml::Table,
    key: &str,
    name: &str,
) -> Result<T, Error> {
    table
        .get(key)
        .cloned()
        .ok_or_else(|| Error::new(format!("{name}: missing section [{key}]")))?
        .try_into()
        .map_err(|e: toml::de::Error| Error::new(format!("{name}: [{key}]: {}", e.message())))
}

/// The directory of a scene file: its mesh files are relative to it. A Setup text from
/// the coupler names the scene's directory in `[serve] base`, so a relative path means
/// the same file under the coupler as standalone.
pub fn base_dir(table: &toml::Table, name: &str) -> std::path::PathBuf {
    if let Some(base) = table
        .get("serve")
        .and_then(|s| s.get("base"))
        .and_then(|b| b.as_str())
    {
        return std::path::PathBuf::from(base);
    }
    std::path::Path::new(name)
        .parent()
        .map(|p| p.to_path_buf())
        .unwrap_or_default()
}

/// `scene` if `validate` accepts it; else its message, prefixed with the file name.
pub fn checked<T>(
    scene: T,
    name: &str,
    validate: impl FnOnce(&T) -> Result<(), String>,
) -> Result<T, Error> {
    validate(&scene).map_err(|e| Error::new(format!("{name}: {e}")))?;
    Ok(scene)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Frames by time: the first step reaching each `start + j every` (from one `every`
    /// without a start), closed form whatever `every` is against the time.
    #[test]
    fn output_by_time_is_due_at_the_first_step_reaching_each_slot() {
        let by = |every: f64, start: Option<f64>| Output {
            every: Some(every),
            start,
            ..Default::default()
        };
        let due = |o: &Output, times: &[f64]| -> Vec<usize> {
            let mut next = f64::NAN;
            (0..times.len())
                .filter(|&k| o.due(k + 1, times.len() + 1, times[k], &mut next, 0))
                .map(|k| k + 1)
                .collect()
        };
        let times: Vec<f64> = (1..=10).map(|k| 0.1 * k as f64).collect();
        assert_eq!(due(&by(0.3, None), &times), [3, 6, 9]);
        assert_eq!(due(&by(0.3, Some(0.15)), &times), [2, 5, 8]);
        // every shorter than the step: each step once
        assert_eq!(due(&by(0.01, None), &times).len(), 10);
        // a tiny every at a large time does not loop
        let mut next = f64::NAN;
        assert!(by(1e-11, None).due(1, 2, 1e6, &mut next, 0));
        assert!((next - 1e6).abs() < 1e-6, "{next}");
        let bad = Output {
            start: Some(f64::NAN),
            ..Default::default()
        };
        assert!(bad
            .validate("fluid.output", &[])
            .unwrap_err()
            .0
            .contains("start = NaN"));
    }

    #[test]
    fn set_key_overrides_nested_values() {
        let mut t: toml::Table = toml::from_str("[fluid]\nmesh = { cells = 4 }").unwrap();
        set_key(&mut t, "fluid.mesh.cells", "8").unwrap();
        set_key(&mut t, "fluid.mesh.shape", "tet").unwrap();
        set_key(&mut t, "fluid.body_force", "[1, 0, 0]").unwrap();
        assert_eq!(t["fluid"]["mesh"]["cells"].as_integer(), Some(8));
        assert_eq!(t["fluid"]["mesh"]["shape"].as_str(), Some("tet"));
        assert!(t["fluid"]["body_force"].is_array());
        assert!(set_key(&mut t, "fluid.mesh.cells.x", "1").is_err());
        assert!(set_key(&mut t, "fluid..x", "1").is_err());
        let mut a: toml::Table =
            toml::from_str("[[solid.load]]\nvalue = 1.0\n[[solid.load]]\nvalue = 2.0").unwrap();
        set_key(&mut a, "solid.load[1].value", "3.5").unwrap();
        assert_eq!(a["solid"]["load"][1]["value"].as_float(), Some(3.5));
        let e = set_key(&mut a, "solid.load[2].value", "1").unwrap_err();
        assert!(e.0.contains("has 2 entries"), "{e}");
        assert!(set_key(&mut a, "solid.load[x].value", "1").is_err());
    }

    #[test]
    fn non_finite_numbers_are_named_with_their_key() {
        for (text, key) in [
            ("[fluid]\ndensity = inf", "fluid.density = inf"),
            (
                "[fluid]\nviscosity = { eta0 = nan }",
                "fluid.viscosity.eta0 = NaN",
            ),
            (
                "[[solid.load]]\nvalue = [0.0, -inf]",
                "solid.load[0].value[1] = -inf",
            ),
        ] {
            let e = table(text, "s.toml", &[]).unwrap_err().0;
            assert!(e.starts_with("s.toml: ") && e.contains(key), "{e}");
        }
        let sets = [("coupling.timeout_s".to_string(), "nan".to_string())];
        let e = table("[scene]\nname = 'x'", "s.toml", &sets).unwrap_err().0;
        assert!(e.contains("coupling.timeout_s = NaN"), "{e}");
        assert!(table("[fluid]\ndensity = 1e300", "s.toml", &[]).is_ok());
    }

    #[test]
    fn cells_are_whole_counts() {
        #[derive(Deserialize)]
        struct M {
            cells: Cells,
        }
        let cells = |t: &str| toml::from_str::<M>(t).map(|m| m.cells.to_vec());
        assert_eq!(cells("cells = 4").unwrap(), vec![4]);
        assert_eq!(cells("cells = [4, 2]").unwrap(), vec![4, 2]);
        for bad in [
            "cells = -2",
            "cells = 2.5",
            "cells = []",
            "cells = [4, -1]",
            "cells = 'x'",
        ] {
            let e = cells(bad).expect_err(bad).to_string();
            assert!(e.contains("a whole number of cells per edge"), "{bad}: {e}");
        }
    }
}
