//! Checkpoints: the state of one process (or of the coupler) after a committed step, to
//! continue a run from it bit for bit.
//!
//! A run checkpoints at the steps `[scene] checkpoint = { every = N, at = [k, ...] }`
//! names, into `OUT/checkpoints/step-NNNNNN/`: one file `NAME.ckpt` per process (the
//! fluid's `fluid.ckpt`, …) and, for a coupled run, `coupler.ckpt` last (the mark that
//! the directory is complete). `--restart PATH` continues from such a directory, from a
//! run's output directory (its newest complete checkpoint) or from one file.
//!
//! The file: the line `fsi-checkpoint 2`, the length of a TOML header (8 bytes, little
//! endian), the header, a checksum, then the arrays the header lists, `f64` little
//! endian, one after the other. The header names the process, the protocol version ([`crate::VERSION`]),
//! the scene, the steps committed, the time and the step length (their bits, so that
//! the continued run steps from the same numbers), the *identity* — the scene's
//! sections the state depends on, without the keys a continued run may change (the
//! number of steps and the end time, the threads, the memory cap, the checkpoints, the
//! output and history files); after the header an FNV-1a checksum (8 bytes) of the
//! header and the data. Reading checks all of
//! it; a checkpoint of another process, protocol version or scene (a key that differs
//! is named, with both values), of another step length, or a damaged file is refused
//! with a message that says which.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The file format's version (the first line).
pub const FORMAT: u32 = 2;
const MAGIC: &str = "fsi-checkpoint";
/// Keys of `[scene]` a continued run may change.
const FREE_HEADER_KEYS: [&str; 5] = ["steps", "t_end", "threads", "max_memory_gib", "checkpoint"];
/// Keys of a process section a continued run may change (what is written, not what is
/// computed).
const FREE_SECTION_KEYS: [&str; 1] = ["output"];

/// One process's state after a committed step.
#[derive(Clone, Debug, PartialEq)]
pub struct Checkpoint {
    /// the process's name in the run (`fluid`, `solid`, `grid`, `coupler`)
    pub process: String,
    pub protocol: u16,
    /// the scene's name
    pub scene: String,
    /// steps committed
    pub step: usize,
    /// the time of the last committed step and the step length
    pub time: f64,
    pub dt: f64,
    /// the scene's sections the state depends on ([`identity`])
    pub identity: toml::Table,
    /// named arrays of the state
    pub arrays: BTreeMap<String, Vec<f64>>,
}

/// The sections `sections` of a scene table, without the keys a continued run may
/// change: what a checkpoint must match.
pub fn identity(table: &toml::Table, sections: &[&str]) -> toml::Table {
    let mut out = toml::Table::new();
    for &name in sections {
        let Some(toml::Value::Table(t)) = table.get(name) else {
            continue;
        };
        let mut t = t.clone();
        let free: &[&str] = if name == "scene" {
            &FREE_HEADER_KEYS
        } else {
            &FREE_SECTION_KEYS
        };
        for k in free {
            t.remove(*k);
        }
        // the history's files are output; the time-averaged wall shear stress is state
        if let Some(toml::Value::Table(h)) = t.get_mut("history") {
            h.remove("boundaries");
            h.remove("probes");
        }
        out.insert(name.to_string(), toml::Value::Table(t));
    }
    out
}

/// The first key where `a` (the checkpoint's) and `b` (the scene's) differ, with both
/// values; none when equal.
pub fn first_difference(a: &toml::Value, b: &toml::Value, key: &str) -> Option<String> {
    let shown = |v: Option<&toml::Value>| v.map_or("(missing)".to_string(), |v| v.to_string());
    match (a, b) {
        (toml::Value::Table(x), toml::Value::Table(y)) => {
            let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            keys.into_iter().find_map(|k| {
                let sub = if key.is_empty() {
                    k.clone()
                } else {
                    format!("{key}.{k}")
                };
                match (x.get(k), y.get(k)) {
                    (Some(p), Some(q)) => first_difference(p, q, &sub),
                    (p, q) => Some(format!(
                        "{sub}: {} in the checkpoint, {} in the scene",
                        shown(p),
                        shown(q)
                    )),
                }
            })
        }
        (toml::Value::Array(x), toml::Value::Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .enumerate()
            .find_map(|(i, (p, q))| first_difference(p, q, &format!("{key}[{i}]"))),
        _ if a == b => None,
        // an integer and the same float are the same value
        _ if a.as_float().or(a.as_integer().map(|i| i as f64))
            == b.as_float().or(b.as_integer().map(|i| i as f64))
            && a.as_float().or(a.as_integer().map(|i| i as f64)).is_some() =>
        {
            None
        }
        _ => Some(format!("{key}: {a} in the checkpoint, {b} in the scene")),
    }
}

/// FNV-1a over the parts one after the other (the header and the data, hashed in place).
fn fnv(parts: &[&[u8]]) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in parts.iter().flat_map(|p| p.iter()) {
        h ^= *b as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01b3);
    }
    h
}

impl Checkpoint {
    /// An empty checkpoint of `process` after `step` steps, at `time`.
    pub fn new(
        process: &str,
        scene: &str,
        identity: toml::Table,
        step: usize,
        time: f64,
        dt: f64,
    ) -> Checkpoint {
        Checkpoint {
            process: process.to_string(),
            protocol: crate::VERSION,
            scene: scene.to_string(),
            step,
            time,
            dt,
            identity,
            arrays: BTreeMap::new(),
        }
    }

    /// Store an array under `name`.
    pub fn put(&mut self, name: &str, values: &[f64]) {
        self.arrays.insert(name.to_string(), values.to_vec());
    }

    /// Store a number under `name`.
    pub fn put_number(&mut self, name: &str, value: f64) {
        self.put(name, &[value]);
    }

    /// The array `name`, of length `len` where given (an error names the array).
    pub fn get(&self, name: &str, len: Option<usize>) -> Result<&[f64], String> {
        let v = self.arrays.get(name).ok_or_else(|| {
            format!(
                "the {} checkpoint has no array '{name}' (it holds {})",
                self.process,
                self.arrays.keys().cloned().collect::<Vec<_>>().join(", ")
            )
        })?;
        match len {
            Some(n) if v.len() != n => Err(format!(
                "the {} checkpoint's '{name}' has {} values, this run needs {n} (another mesh or discretization)",
                self.process,
                v.len()
            )),
            _ => Ok(v),
        }
    }

    /// The number `name`.
    pub fn number(&self, name: &str) -> Result<f64, String> {
        Ok(self.get(name, Some(1))?[0])
    }

    /// The array `name` into `out` (same length).
    pub fn get_into(&self, name: &str, out: &mut [f64]) -> Result<(), String> {
        out.copy_from_slice(self.get(name, Some(out.len()))?);
        Ok(())
    }

    /// Refuse a checkpoint that is not of process `process` for the scene `identity` at
    /// step length `dt`, or that leaves no step of a run of `steps` steps.
    pub fn check(
        &self,
        process: &str,
        identity: &toml::Table,
        dt: f64,
        steps: usize,
    ) -> Result<(), String> {
        if self.process != process {
            return Err(format!(
                "the checkpoint is the {}'s, not the {process}'s (give the checkpoint directory, or its {process}.ckpt)",
                self.process
            ));
        }
        if self.protocol != crate::VERSION {
            return Err(format!(
                "the checkpoint was written with protocol version {}; this program speaks version {}",
                self.protocol,
                crate::VERSION
            ));
        }
        let (a, b) = (
            toml::Value::Table(self.identity.clone()),
            toml::Value::Table(identity.clone()),
        );
        if let Some(d) = first_difference(&a, &b, "") {
            return Err(format!(
                "the checkpoint is of another scene (scene '{}'): {d} (a continued run may change scene.steps and scene.t_end in proportion, threads, max_memory_gib, checkpoint, the output, the history's boundaries and probes)",
                self.scene
            ));
        }
        // (to round-off: t_end / steps of another pair in the same ratio)
        if !((self.dt - dt).abs() <= 1e-12 * dt.abs()) {
            return Err(format!(
                "the checkpoint's time step is {:e}, this scene's {dt:e} (scene.t_end / scene.steps): a continued run keeps the step (give t_end and steps in the same ratio)",
                self.dt
            ));
        }
        if self.dt.to_bits() != dt.to_bits() {
            eprintln!(
                "{process}: warning: the time step {dt:e} differs from the checkpoint's {:e} by round-off (another t_end and steps in the same ratio): the continued run is not the uninterrupted one bit for bit",
                self.dt
            );
        }
        if self.step >= steps {
            return Err(format!(
                "the checkpoint is after step {} and the scene has {steps} steps: nothing to continue (raise scene.steps and scene.t_end together)",
                self.step
            ));
        }
        Ok(())
    }

    /// A checkpoint of a coupled run's process (its number `coupled` not 0) continues a
    /// coupled run only, a standalone one's a standalone run: the interface's data —
    /// the wall motion the fluid was given, the forces the solid carries — are state.
    pub fn same_coupling(&self, coupled: bool) -> Result<(), String> {
        match (self.number("coupled")? != 0.0, coupled) {
            (true, false) => Err(format!(
                "the checkpoint is of the {} of a coupled run: continue it with `coupler run --restart` (the checkpoint directory, with coupler.ckpt)",
                self.process
            )),
            (false, true) => Err(format!(
                "the checkpoint is of a standalone {} run: a coupled run continues from a coupled run's checkpoint",
                self.process
            )),
            _ => Ok(()),
        }
    }

    /// The bytes of the file.
    pub fn to_bytes(&self) -> Vec<u8> {
        let mut data = Vec::new();
        let mut list = Vec::new();
        for (name, v) in &self.arrays {
            let mut e = toml::Table::new();
            e.insert("name".into(), toml::Value::String(name.clone()));
            e.insert("len".into(), toml::Value::Integer(v.len() as i64));
            list.push(toml::Value::Table(e));
            for x in v {
                data.extend_from_slice(&x.to_le_bytes());
            }
        }
        let mut h = toml::Table::new();
        let s = |v: String| toml::Value::String(v);
        h.insert("process".into(), s(self.process.clone()));
        h.insert(
            "protocol".into(),
            toml::Value::Integer(self.protocol as i64),
        );
        h.insert("scene".into(), s(self.scene.clone()));
        h.insert("step".into(), toml::Value::Integer(self.step as i64));
        h.insert("time".into(), toml::Value::Float(self.time));
        h.insert(
            "time_bits".into(),
            s(format!("{:016x}", self.time.to_bits())),
        );
        h.insert("dt_bits".into(), s(format!("{:016x}", self.dt.to_bits())));
        h.insert("arrays".into(), toml::Value::Array(list));
        h.insert("identity".into(), toml::Value::Table(self.identity.clone()));
        let header = toml::to_string(&h).expect("a table serializes");
        let mut out = format!("{MAGIC} {FORMAT}\n").into_bytes();
        out.extend_from_slice(&(header.len() as u64).to_le_bytes());
        out.extend_from_slice(header.as_bytes());
        let sum = fnv(&[header.as_bytes(), &data]);
        out.extend_from_slice(&sum.to_le_bytes());
        out.extend_from_slice(&data);
        out
    }

    /// Read the bytes of a file (`name`: the file, for the messages).
    pub fn from_bytes(b: &[u8], name: &str) -> Result<Checkpoint, String> {
        let bad = |what: String| format!("{name}: not a checkpoint ({what})");
        let nl = b
            .iter()
            .position(|&c| c == b'\n')
            .filter(|&i| i < 64)
            .ok_or_else(|| bad("no first line".into()))?;
        let first = std::str::from_utf8(&b[..nl]).map_err(|_| bad("first line".into()))?;
        let version = first
            .strip_prefix(MAGIC)
            .map(str::trim)
            .ok_or_else(|| bad(format!("it begins {first:?}")))?;
        if version != FORMAT.to_string() {
            return Err(format!(
                "{name}: checkpoint format {version}; this program reads format {FORMAT}"
            ));
        }
        let rest = &b[nl + 1..];
        let truncated = || format!("{name}: the checkpoint is truncated");
        let len = u64::from_le_bytes(rest.get(..8).ok_or_else(truncated)?.try_into().expect("8"))
            as usize;
        let end = 16usize.saturating_add(len);
        let header = rest
            .get(8..8usize.saturating_add(len))
            .ok_or_else(truncated)?;
        let sum = rest.get(end - 8..end).ok_or_else(truncated)?;
        let sum = u64::from_le_bytes(sum.try_into().expect("8"));
        let data = &rest[end..];
        if sum != fnv(&[header, data]) {
            return Err(format!(
                "{name}: the checkpoint does not match its checksum (the file is damaged or truncated)"
            ));
        }
        let header = std::str::from_utf8(header).map_err(|_| bad("header not UTF-8".into()))?;
        let h: toml::Table =
            toml::from_str(header).map_err(|e| bad(format!("header: {}", e.message())))?;
        let string = |k: &str| {
            h.get(k)
                .and_then(|v| v.as_str())
                .ok_or_else(|| bad(format!("no '{k}'")))
        };
        let integer = |k: &str| {
            h.get(k)
                .and_then(|v| v.as_integer())
                .filter(|&i| i >= 0)
                .ok_or_else(|| bad(format!("no '{k}'")))
        };
        let bits = |k: &str| {
            u64::from_str_radix(string(k)?, 16)
                .map_err(|_| bad(format!("'{k}' is not hexadecimal")))
        };
        let mut arrays = BTreeMap::new();
        let mut at = 0usize;
        let list = h
            .get("arrays")
            .and_then(|v| v.as_array())
            .ok_or_else(|| bad("no 'arrays'".into()))?;
        for e in list {
            let (Some(n), Some(l)) = (
                e.get("name").and_then(|v| v.as_str()),
                e.get("len")
                    .and_then(|v| v.as_integer())
                    .filter(|&l| l >= 0),
            ) else {
                return Err(bad(format!("array entry {e}")));
            };
            let end = (l as usize)
                .checked_mul(8)
                .and_then(|m| m.checked_add(at))
                .filter(|&end| end <= data.len())
                .ok_or_else(truncated)?;
            let v: Vec<f64> = data[at..end]
                .chunks_exact(8)
                .map(|c| f64::from_le_bytes(c.try_into().expect("8")))
                .collect();
            arrays.insert(n.to_string(), v);
            at = end;
        }
        if at != data.len() {
            return Err(bad(format!(
                "{} bytes beyond the arrays it lists",
                data.len() - at
            )));
        }
        Ok(Checkpoint {
            process: string("process")?.to_string(),
            protocol: integer("protocol")?.min(u16::MAX as i64) as u16,
            scene: string("scene")?.to_string(),
            step: integer("step")? as usize,
            time: f64::from_bits(bits("time_bits")?),
            dt: f64::from_bits(bits("dt_bits")?),
            identity: h
                .get("identity")
                .and_then(|v| v.as_table())
                .cloned()
                .ok_or_else(|| bad("no 'identity'".into()))?,
            arrays,
        })
    }

    /// Write to `path` (atomically: a temporary file renamed).
    pub fn write(&self, path: &Path) -> Result<(), String> {
        if let Some(d) = path.parent() {
            std::fs::create_dir_all(d)
                .map_err(|e| format!("{}: cannot create: {e}", d.display()))?;
        }
        let tmp = path.with_extension("ckpt.tmp");
        std::fs::write(&tmp, self.to_bytes())
            .and_then(|_| std::fs::rename(&tmp, path))
            .map_err(|e| format!("{}: cannot write: {e}", path.display()))
    }

    /// Read the file at `path`.
    pub fn read(path: &Path) -> Result<Checkpoint, String> {
        let b = std::fs::read(path).map_err(|e| format!("{}: cannot read: {e}", path.display()))?;
        Checkpoint::from_bytes(&b, &path.display().to_string())
    }
}

/// The directory of the checkpoint after `step` steps in the output directory `out`.
pub fn directory(out: &Path, step: usize) -> PathBuf {
    out.join("checkpoints").join(format!("step-{step:06}"))
}

/// The checkpoint file of process `process` that `path` names: the file itself, the
/// file `process.ckpt` in a checkpoint directory, or in a run's output directory the
/// newest checkpoint directory that has one (and, with `complete`, the coupler's mark
/// `coupler.ckpt` too). The error says what was looked for.
pub fn resolve(path: &Path, process: &str, complete: bool) -> Result<PathBuf, String> {
    let file = format!("{process}.ckpt");
    if path.is_file() {
        return Ok(path.to_path_buf());
    }
    if !path.is_dir() {
        return Err(format!(
            "--restart {}: no such file or directory",
            path.display()
        ));
    }
    let usable =
        |d: &Path| d.join(&file).is_file() && (!complete || d.join("coupler.ckpt").is_file());
    if usable(path) {
        return Ok(path.join(file));
    }
    let root = path.join("checkpoints");
    let mut steps: Vec<PathBuf> = std::fs::read_dir(&root)
        .map(|r| r.filter_map(|e| e.ok()).map(|e| e.path()).collect())
        .unwrap_or_default();
    let number = |d: &Path| {
        let n = d.file_name()?.to_str()?.strip_prefix("step-")?;
        n.bytes()
            .all(|b| b.is_ascii_digit())
            .then(|| n.parse::<u64>().ok())?
    };
    steps.retain(|d| number(d).is_some() && usable(d));
    steps.sort_by_key(|d| number(d));
    steps.pop().map(|d| d.join(&file)).ok_or_else(|| {
        format!(
            "--restart {}: no checkpoint of the {process} there (looked for {file}{} in it and in checkpoints/step-NNNNNN/)",
            path.display(),
            if complete && process != "coupler" { " beside coupler.ckpt" } else { "" }
        )
    })
}

/// Remove the checkpoints a run into `out` before this one left there (a run killed
/// before it could list its files, `wire::cli::OutDir`): directories
/// `checkpoints/step-NNNNNN` that hold checkpoint files only, so that `--restart OUT`
/// never continues from an earlier run's. Anything else is kept.
pub fn clear_stale(out: &Path) {
    let root = out.join("checkpoints");
    let Ok(dirs) = std::fs::read_dir(&root) else {
        return;
    };
    for d in dirs.filter_map(|e| e.ok()).map(|e| e.path()) {
        let ours = d
            .file_name()
            .and_then(|n| n.to_str())
            .and_then(|n| n.strip_prefix("step-"))
            .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()));
        let only_checkpoints = std::fs::read_dir(&d).is_ok_and(|files| {
            files.filter_map(|e| e.ok()).all(|e| {
                let n = e.file_name();
                let n = n.to_string_lossy();
                n.ends_with(".ckpt") || n.ends_with(".ckpt.tmp")
            })
        });
        if ours && only_checkpoints {
            let _ = std::fs::remove_dir_all(&d);
        }
    }
    let _ = std::fs::remove_dir(&root);
}

/// `--restart` may not lie inside `--out`: a run empties its output directory of the
/// last run's files, its checkpoints among them.
pub fn outside(restart: &Path, out: &Path) -> Result<(), String> {
    let abs = |p: &Path| std::fs::canonicalize(p).unwrap_or_else(|_| p.to_path_buf());
    if abs(restart).starts_with(abs(out)) {
        return Err(format!(
            "--restart {} lies in --out {}, which the continued run empties: write the continued run to another directory",
            restart.display(),
            out.display()
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample() -> Checkpoint {
        let t: toml::Table = toml::from_str(
            "[scene]\nname = \"a\"\nsteps = 4\nt_end = 1.0\n[fluid]\ndensity = 1.0\nviscosity = { eta0 = 3e-3 }\noutput = { interval = 1 }\n",
        )
        .unwrap();
        let mut c = Checkpoint::new(
            "fluid",
            "a",
            identity(&t, &["scene", "fluid"]),
            2,
            0.5,
            0.25,
        );
        c.put("u", &[1.0, -0.0, f64::MIN_POSITIVE, 1e300]);
        c.put_number("pc", 0.1 + 0.2);
        c
    }

    #[test]
    fn a_checkpoint_reads_back_bit_for_bit() {
        let c = sample();
        let b = c.to_bytes();
        let r = Checkpoint::from_bytes(&b, "x").unwrap();
        assert_eq!(r, c);
        let u = r.get("u", Some(4)).unwrap();
        assert_eq!(u[1].to_bits(), (-0.0f64).to_bits());
        assert_eq!(r.number("pc").unwrap().to_bits(), (0.1f64 + 0.2).to_bits());
    }

    #[test]
    fn damaged_or_foreign_files_are_refused_naming_why() {
        let b = sample().to_bytes();
        let e = Checkpoint::from_bytes(&b[..b.len() - 3], "x").unwrap_err();
        assert!(e.contains("truncated"), "{e}");
        // a header that still reads, another step: refused too
        let mut h = b.clone();
        let at = h.windows(8).position(|w| w == b"step = 2").unwrap();
        h[at + 7] = b'3';
        let e = Checkpoint::from_bytes(&h, "x").unwrap_err();
        assert!(e.contains("checksum"), "{e}");
        let mut d = b.clone();
        let n = d.len();
        d[n - 1] ^= 1;
        let e = Checkpoint::from_bytes(&d, "x").unwrap_err();
        assert!(e.contains("checksum"), "{e}");
        let e = Checkpoint::from_bytes(b"<?xml version", "x").unwrap_err();
        assert!(e.contains("not a checkpoint"), "{e}");
        let mut v = b.clone();
        v[15] = b'9';
        let e = Checkpoint::from_bytes(&v, "x").unwrap_err();
        assert!(e.contains("format 9"), "{e}");
    }

    #[test]
    fn another_scene_process_protocol_or_step_is_refused() {
        let c = sample();
        let other: toml::Table = toml::from_str(
            "[scene]\nname = \"a\"\nsteps = 8\nt_end = 2.0\n[fluid]\ndensity = 1.0\nviscosity = { eta0 = 4e-3 }\n",
        )
        .unwrap();
        let id = identity(&other, &["scene", "fluid"]);
        let e = c.check("fluid", &id, 0.25, 8).unwrap_err();
        assert!(
            e.contains("fluid.viscosity.eta0: 0.003 in the checkpoint, 0.004 in the scene"),
            "{e}"
        );
        // more steps, another end time and other output: the same scene
        let same: toml::Table = toml::from_str(
            "[scene]\nname = \"a\"\nsteps = 8\nt_end = 2.0\n[fluid]\ndensity = 1\nviscosity = { eta0 = 3e-3 }\n",
        )
        .unwrap();
        let id = identity(&same, &["scene", "fluid"]);
        c.check("fluid", &id, 0.25, 8).unwrap();
        assert!(c
            .check("solid", &id, 0.25, 8)
            .unwrap_err()
            .contains("the fluid's, not the solid's"));
        assert!(c
            .check("fluid", &id, 0.2, 8)
            .unwrap_err()
            .contains("time step"));
        assert!(c
            .check("fluid", &id, 0.25, 2)
            .unwrap_err()
            .contains("nothing to continue"));
        let mut old = c.clone();
        old.protocol = 1;
        assert!(old
            .check("fluid", &id, 0.25, 8)
            .unwrap_err()
            .contains("protocol version 1"));
    }
}
