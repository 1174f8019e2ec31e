//! What the processes' TOML scenes share: `--set key.path=value` overrides and typed
//! sections with messages that name the file and the section.
//!
//! A scene file holds a `[scene]` header and one section per process (`[fluid]`,
//! `[solid]`, ...); each process reads the header and its own section and ignores the
//! others.

use crate::Error;

/// Set `path = value` in a TOML table, creating tables on the way. The value is TOML
/// (`8`, `"tet"`, `[1, 0, 0]`); anything that does not parse as TOML is taken as a string.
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
        if i + 1 == keys.len() {
            t.insert(k.to_string(), parsed);
            return Ok(());
        }
        let entry = t
            .entry(k.to_string())
            .or_insert_with(|| toml::Value::Table(Default::default()));
        t = entry.as_table_mut().ok_or_else(|| {
            Error::new(format!(
                "--set {path}: '{}' is not a table",
                keys[..=i].join(".")
            ))
        })?;
    }
    Ok(())
}

/// Parse scene text (`name` is the file, for messages) and apply the overrides.
pub fn table(text: &str, name: &str, sets: &[(String, String)]) -> Result<toml::Table, Error> {
    let mut table: toml::Table = toml::from_str(text)
        .map_err(|e| Error::new(format!("{name}: {}", e.to_string().trim())))?;
    for (k, v) in sets {
        set_key(&mut table, k, v)?;
    }
    Ok(table)
}

/// Read a scene file into a table with the overrides applied.
pub fn read_table(path: &std::path::Path, sets: &[(String, String)]) -> Result<toml::Table, Error> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| Error::new(format!("{}: cannot read: {e}", path.display())))?;
    table(&text, &path.display().to_string(), sets)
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

/// Parse a `KEY=VALUE` command-line override.
pub fn parse_set(s: &str) -> Result<(String, String), String> {
    let (k, v) = s
        .split_once('=')
        .ok_or_else(|| format!("'{s}' is not KEY=VALUE"))?;
    if k.trim().is_empty() || v.trim().is_empty() {
        return Err(format!("'{s}' is not KEY=VALUE"));
    }
    Ok((k.trim().to_string(), v.trim().to_string()))
}

#[cfg(test)]
mod tests {
    use super::*;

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
        assert_eq!(parse_set("a.b=2"), Ok(("a.b".into(), "2".into())));
        assert!(parse_set("a.b").is_err());
    }
}
