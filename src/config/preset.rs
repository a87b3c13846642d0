//! Where a config's text comes from and how it is layered: built-in presets, `base = "NAME"`,
//! and `--set key=value` overrides, all on the TOML table before it is typed.

use anyhow::{bail, Context, Result};

/// Presets compiled into the binary, so `navrl` works from any directory.
pub const BUILTIN_PRESETS: &[(&str, &str)] = &[
    ("paper", include_str!("../../configs/paper.toml")),
    ("cpu", include_str!("../../configs/cpu.toml")),
    ("tiny", include_str!("../../configs/tiny.toml")),
    ("tello", include_str!("../../configs/tello.toml")),
];

/// A preset with `base = "NAME"` is that built-in preset with its own keys laid over it, so a
/// variant names only what differs.
pub(super) fn with_base(mut table: toml::Table, depth: usize) -> Result<toml::Table> {
    let Some(base) = table.remove("base") else {
        return Ok(table);
    };
    let name = base
        .as_str()
        .with_context(|| format!("base = {base} is not a preset name"))?;
    if depth > 4 {
        bail!("base presets nest too deep (at {name:?})");
    }
    let text = BUILTIN_PRESETS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, t)| *t)
        .with_context(|| format!("base = {name:?} is not a built-in preset"))?;
    let mut merged = with_base(toml::from_str(text)?, depth + 1)?;
    for (k, v) in table {
        match (merged.get_mut(&k), v) {
            (Some(toml::Value::Table(into)), toml::Value::Table(over)) => into.extend(over),
            (_, v) => {
                merged.insert(k, v);
            }
        }
    }
    Ok(merged)
}

/// `a.b.c=value`: the value is parsed as TOML (a number, bool, array, quoted string), and a bare
/// word is taken as a string, so `--set actions.variant=rotated` works without quotes.
pub(super) fn apply_override(root: &mut toml::Table, spec: &str) -> Result<()> {
    let (key, raw) = spec
        .split_once('=')
        .with_context(|| format!("override {spec:?} is not of the form key=value"))?;
    let value = toml::from_str::<toml::Table>(&format!("v = {raw}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| toml::Value::String(raw.to_string()));
    let parts: Vec<&str> = key.trim().split('.').collect();
    let (last, path) = parts.split_last().context("empty override key")?;
    let mut table = root;
    for p in path {
        table = table
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(Default::default()))
            .as_table_mut()
            .with_context(|| format!("override {key}: {p} is not a table"))?;
    }
    table.insert(last.to_string(), value);
    Ok(())
}
