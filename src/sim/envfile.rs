//! The environment file format (`assets/envs/*.toml`), its parsing and validation.
//!
//! A floor plan is an ASCII map: one character per cell of `cell_m` metres, the first line the
//! northmost row. `#` is a wall from floor to ceiling, `.` (or a space) is free, and the
//! letters of the legend are furniture. Errors name the file, the line and the field.
//!
//! A world with a map needs `cell_m`, `height_m`, `texture_seed` and `light`. A world of
//! `[[mesh]]` entries alone (a user's scan) needs only `name`, `role`, a `[[mesh]]` and a
//! `[[start]]`: its defaults are `cell_m = 0.5` (the spacing of the grid start poses are drawn
//! on), `height_m` the top of its meshes (the drone is out of bounds above it),
//! `texture_seed = 0` and [`Light::MESH_DEFAULT`] (`assets/examples/scan.toml` shows them).
//! `start_region` bounds where start poses are drawn, and `inside` which cells count as inside.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Context;

use serde::Deserialize;
use thiserror::Error;
use toml::Spanned;

use super::mesh::{LoadedMesh, MeshEntry, MeshError};
use super::texture::TextureSet;
use super::Vec3;

#[derive(Debug, Error)]
#[error("{file}:{line}: {field}: {message}")]
pub struct EnvFileError {
    pub file: String,
    pub line: usize,
    pub field: String,
    pub message: String,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// Used for meta (offline) training.
    Meta,
    /// Held out: fine-tuning and evaluation only.
    Test,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Light {
    /// Light that reaches every face.
    pub ambient: f32,
    /// Direction towards the main light (need not be normalised).
    pub sun: [f32; 3],
    pub intensity: f32,
    /// Colour of the light.
    pub tint: [f32; 3],
}

impl Light {
    /// A world of meshes alone without `light`: white light, mostly from above, bright enough
    /// that a scan's own images keep their look under it.
    pub const MESH_DEFAULT: Light = Light {
        ambient: 0.4,
        sun: [0.3, 0.2, 1.0],
        intensity: 0.6,
        tint: [1.0, 1.0, 1.0],
    };
}

/// `cell_m` of a world of meshes alone: the spacing of the grid its start poses are drawn on,
/// fine enough for a furnished room (the built-in mesh worlds' value).
pub const MESH_CELL_M: f32 = 0.5;

/// `texture_seed` of a world of meshes alone.
pub const MESH_TEXTURE_SEED: u64 = 0;

/// One furniture character of the legend: an axis-aligned box inside its cell.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Furniture {
    pub name: String,
    pub bottom_m: f32,
    /// Top of the box; a value at or above the room height reaches the ceiling.
    pub top_m: f32,
    /// Gap between the box and its cell's border on each side.
    pub inset_m: f32,
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BlockSpec {
    pub min: [f32; 3],
    pub max: [f32; 3],
}

/// `start_region`: the rectangle of the plan (world x and y, metres) whose free cells start
/// poses are drawn in, as when a scan holds more than the part meant for flying.
#[derive(Debug, Clone, Copy, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct StartRegion {
    pub min: [f32; 2],
    pub max: [f32; 2],
}

impl StartRegion {
    fn contains(&self, x: f32, y: f32) -> bool {
        (self.min[0]..=self.max[0]).contains(&x) && (self.min[1]..=self.max[1]).contains(&y)
    }
}

#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StartSpec {
    pub x: f32,
    pub y: f32,
    pub z: Option<f32>,
    pub yaw_deg: f32,
}

#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
struct RawEnvFile {
    name: String,
    role: Role,
    #[serde(default)]
    description: String,
    // Required with a map; a world of meshes alone has defaults (see the module's docs).
    cell_m: Option<f32>,
    height_m: Option<f32>,
    #[serde(default)]
    unseen_fraction: f32,
    texture_seed: Option<u64>,
    #[serde(default = "default_region")]
    texture_region_cells: usize,
    light: Option<Light>,
    #[serde(default)]
    start_region: Option<Spanned<StartRegion>>,
    #[serde(default)]
    map: Option<Spanned<String>>,
    #[serde(default)]
    mesh: Vec<MeshEntry>,
    #[serde(default)]
    inside: Option<Inside>,
    #[serde(default)]
    legend: BTreeMap<String, Furniture>,
    #[serde(default)]
    block: Vec<Spanned<BlockSpec>>,
    start: Vec<Spanned<StartSpec>>,
}

/// How a mesh world decides that a point is inside the building, where start poses may be drawn.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Inside {
    /// Every free map cell (the box worlds' rule: their walls close the plan).
    Map,
    /// Free cells from which level rays in eight directions, and rays up and down, all hit
    /// geometry: not outside an open scan, not under the open sky.
    Rays,
}

fn default_region() -> usize {
    6
}

/// A validated environment description.
#[derive(Debug, Clone)]
pub struct EnvSpec {
    pub name: String,
    pub role: Role,
    pub description: String,
    pub cell_m: f32,
    /// A world of meshes alone without `height_m` gets its meshes' top once they are loaded.
    pub height_m: f32,
    pub unseen_fraction: f32,
    pub texture_seed: u64,
    pub texture_region_cells: usize,
    pub light: Light,
    /// Rows of the map, first = northmost, all padded to the same width with walls. A world of
    /// meshes alone gets free rows over its meshes' extent.
    pub rows: Vec<Vec<char>>,
    /// Whether the file has a map. A world with one has the map's floor and ceiling; a world of
    /// meshes alone has what its meshes hold (floor and ceiling among them).
    pub has_map: bool,
    /// World (x, y) of the map's south-west corner: (0, 0) for a map, the meshes' lowest corner
    /// without one.
    pub origin: (f32, f32),
    /// The `[[mesh]]` entries, and once loaded ([`EnvSpec::attach_meshes`]) their triangles.
    pub mesh_entries: Vec<MeshEntry>,
    pub meshes: Vec<LoadedMesh>,
    pub inside: Inside,
    /// Where start poses are drawn, if not in every free cell.
    pub start_region: Option<StartRegion>,
    pub legend: BTreeMap<char, Furniture>,
    pub blocks: Vec<BlockSpec>,
    pub starts: Vec<StartSpec>,
    /// Whether the file gave `height_m` (else the meshes' top is taken).
    height_given: bool,
}

impl EnvSpec {
    pub fn cols(&self) -> usize {
        self.rows.first().map_or(0, |r| r.len())
    }
    /// Size of the floor plan in metres (x, y).
    pub fn extent(&self) -> (f32, f32) {
        (
            self.cols() as f32 * self.cell_m,
            self.rows.len() as f32 * self.cell_m,
        )
    }
    /// The map cell holding a world point, if inside the plan.
    pub fn cell_at(&self, x: f32, y: f32) -> Option<(usize, usize)> {
        let (w, h) = self.extent();
        let (x, y) = (x - self.origin.0, y - self.origin.1);
        if !(0.0..w).contains(&x) || !(0.0..h).contains(&y) {
            return None;
        }
        let col = (x / self.cell_m) as usize;
        let row = self.rows.len() - 1 - (y / self.cell_m) as usize;
        Some((col, row))
    }
    /// World (x, y) of the centre of every free ('.') cell in `start_region` (all of them
    /// without one), row by row: where start poses are drawn.
    pub fn free_cell_centres(&self) -> impl Iterator<Item = (f32, f32)> + '_ {
        let n = self.rows.len();
        self.rows
            .iter()
            .enumerate()
            .flat_map(move |(r, row)| {
                row.iter()
                    .enumerate()
                    .filter(|(_, ch)| **ch == '.')
                    .map(move |(c, _)| {
                        (
                            self.origin.0 + (c as f32 + 0.5) * self.cell_m,
                            self.origin.1 + ((n - 1 - r) as f32 + 0.5) * self.cell_m,
                        )
                    })
            })
            .filter(|&(x, y)| self.start_region.is_none_or(|s| s.contains(x, y)))
    }

    /// Why `start_region` cannot be drawn from: no free cell's centre lies in it.
    fn check_start_region(&self) -> Result<(), String> {
        match self.start_region {
            Some(s) if self.free_cell_centres().next().is_none() => {
                let (w, h) = self.extent();
                let (ox, oy) = self.origin;
                Err(format!(
                    "{:?}..{:?} holds no free cell's centre; the plan spans x {ox}..{} and y {oy}..{} in cells of {} m",
                    s.min,
                    s.max,
                    ox + w,
                    oy + h,
                    self.cell_m
                ))
            }
            _ => Ok(()),
        }
    }
}

/// Furniture every environment knows; a file's `[legend]` adds characters or replaces these.
pub fn default_legend() -> BTreeMap<char, Furniture> {
    let f = |name: &str, bottom_m, top_m, inset_m| Furniture {
        name: name.into(),
        bottom_m,
        top_m,
        inset_m,
    };
    BTreeMap::from([
        ('t', f("table", 0.0, 0.75, 0.15)),
        ('c', f("crate", 0.0, 0.5, 0.3)),
        ('s', f("shelf", 0.0, 2.0, 0.05)),
        ('k', f("cabinet", 0.0, 1.1, 0.1)),
        ('b', f("sofa", 0.0, 0.6, 0.05)),
        ('p', f("pillar", 0.0, 99.0, 0.35)),
        ('h', f("duct", 2.2, 99.0, 0.0)),
        ('o', f("plant", 0.0, 1.4, 0.3)),
    ])
}

fn line_of(text: &str, offset: usize) -> usize {
    text[..offset.min(text.len())]
        .bytes()
        .filter(|&b| b == b'\n')
        .count()
        + 1
}

/// Parses and validates one environment file. `file` is used in error messages only.
pub fn parse_env(file: &str, text: &str) -> Result<EnvSpec, EnvFileError> {
    let err = |line, field: &str, message: String| EnvFileError {
        file: file.into(),
        line,
        field: field.into(),
        message,
    };
    let raw: RawEnvFile = toml::from_str(text).map_err(|e| {
        let line = e.span().map_or(0, |s| line_of(text, s.start));
        let field = e.message().split('`').nth(1).unwrap_or("toml").to_string();
        err(line, &field, e.message().trim().to_string())
    })?;

    let positive = |v: f32, field: &str| {
        if v > 0.0 && v.is_finite() {
            Ok(())
        } else {
            Err(err(1, field, format!("must be positive, got {v}")))
        }
    };
    // A map's cells, walls and slabs need these; a world of meshes alone has defaults.
    let has_map = raw.map.is_some();
    let cell_m = needed(raw.cell_m, has_map, || MESH_CELL_M, "cell_m", &err)?;
    // Taken from the meshes' top in attach_meshes_with; positive until then.
    let height_m = needed(raw.height_m, has_map, || 1.0, "height_m", &err)?;
    let texture_seed = needed(
        raw.texture_seed,
        has_map,
        || MESH_TEXTURE_SEED,
        "texture_seed",
        &err,
    )?;
    let light = needed(raw.light, has_map, || Light::MESH_DEFAULT, "light", &err)?;
    positive(cell_m, "cell_m")?;
    positive(height_m, "height_m")?;
    let region_line = raw
        .start_region
        .as_ref()
        .map_or(1, |s| line_of(text, s.span().start));
    let start_region = raw.start_region.map(Spanned::into_inner);
    if let Some(s) = &start_region {
        let finite = s.min.iter().chain(&s.max).all(|v| v.is_finite());
        if !finite || s.max[0] <= s.min[0] || s.max[1] <= s.min[1] {
            return Err(err(
                region_line,
                "start_region",
                format!(
                    "needs finite min = [x, y] and max = [x, y] with max > min on both axes, got min = {:?}, max = {:?}",
                    s.min, s.max
                ),
            ));
        }
    }
    if !(0.0..=1.0).contains(&raw.unseen_fraction) {
        return Err(err(
            1,
            "unseen_fraction",
            format!("must lie in 0..1, got {}", raw.unseen_fraction),
        ));
    }
    if raw.role == Role::Meta && raw.unseen_fraction > 0.0 {
        return Err(err(
            1,
            "unseen_fraction",
            "meta environments use only pool textures".into(),
        ));
    }
    if raw.texture_region_cells == 0 {
        return Err(err(1, "texture_region_cells", "must be at least 1".into()));
    }

    let mut legend = default_legend();
    for (key, f) in raw.legend {
        let mut chars = key.chars();
        let (Some(c), None) = (chars.next(), chars.next()) else {
            return Err(err(
                1,
                "legend",
                format!("key {key:?} must be a single character"),
            ));
        };
        if matches!(c, '#' | '.' | ' ') {
            return Err(err(
                1,
                "legend",
                format!("{c:?} is reserved (wall or free)"),
            ));
        }
        if f.top_m <= f.bottom_m || f.inset_m < 0.0 || f.inset_m * 2.0 >= cell_m {
            return Err(err(
                1,
                &format!("legend.{c}"),
                "needs top_m > bottom_m and 0 <= inset_m < cell_m/2".into(),
            ));
        }
        legend.insert(c, f);
    }

    let rows = match &raw.map {
        Some(map) => map_rows(text, map, &legend, &err)?,
        None if !raw.mesh.is_empty() => vec![],
        None => {
            return Err(err(
                1,
                "map",
                "an environment needs a map, [[mesh]] entries, or both".into(),
            ))
        }
    };
    for m in &raw.mesh {
        if !(m.scale > 0.0 && m.scale.is_finite()) {
            return Err(err(
                1,
                "mesh.scale",
                format!("must be positive, got {}", m.scale),
            ));
        }
        if !m.offset.iter().chain([&m.yaw_deg]).all(|v| v.is_finite()) {
            return Err(err(1, "mesh", "offset and yaw_deg must be finite".into()));
        }
    }
    let inside = raw.inside.unwrap_or(if raw.mesh.is_empty() {
        Inside::Map
    } else {
        Inside::Rays
    });

    let blocks: Vec<BlockSpec> = raw
        .block
        .iter()
        .map(|b| {
            let v = b.get_ref();
            if (0..3).all(|k| v.max[k] > v.min[k]) {
                Ok(v.clone())
            } else {
                Err(err(
                    line_of(text, b.span().start),
                    "block",
                    "max must exceed min on every axis".into(),
                ))
            }
        })
        .collect::<Result<_, _>>()?;

    if raw.start.is_empty() {
        return Err(err(1, "start", "at least one start pose is needed".into()));
    }
    let spec_no_starts = EnvSpec {
        name: raw.name,
        role: raw.role,
        description: raw.description,
        cell_m,
        height_m,
        unseen_fraction: raw.unseen_fraction,
        texture_seed,
        texture_region_cells: raw.texture_region_cells,
        light,
        has_map: !rows.is_empty(),
        rows,
        origin: (0.0, 0.0),
        mesh_entries: raw.mesh,
        meshes: vec![],
        inside,
        start_region,
        legend,
        blocks,
        starts: vec![],
        height_given: raw.height_m.is_some(),
    };
    if !spec_no_starts.rows.is_empty() {
        spec_no_starts
            .check_start_region()
            .map_err(|m| err(region_line, "start_region", m))?;
    }
    let mut starts = Vec::with_capacity(raw.start.len());
    for s in &raw.start {
        let line = line_of(text, s.span().start);
        let v = s.get_ref();
        // A world of meshes alone has its extent once they are loaded (attach_meshes).
        if !spec_no_starts.rows.is_empty() {
            spec_no_starts
                .check_start(v)
                .map_err(|(field, message)| err(line, field, message))?;
        }
        starts.push(v.clone());
    }
    Ok(EnvSpec {
        starts,
        ..spec_no_starts
    })
}

/// A key a world with a map must give and a world of meshes alone may leave to `default`.
fn needed<T>(
    v: Option<T>,
    has_map: bool,
    default: impl FnOnce() -> T,
    field: &str,
    err: &dyn Fn(usize, &str, String) -> EnvFileError,
) -> Result<T, EnvFileError> {
    match v {
        Some(v) => Ok(v),
        None if !has_map => Ok(default()),
        None => Err(err(
            1,
            field,
            format!(
                "missing field `{field}`: a world with a map needs it (only a world of [[mesh]] entries alone has a default)"
            ),
        )),
    }
}

/// The map's rows, each padded with walls to the widest.
fn map_rows(
    text: &str,
    map: &Spanned<String>,
    legend: &BTreeMap<char, Furniture>,
    err: &dyn Fn(usize, &str, String) -> EnvFileError,
) -> Result<Vec<Vec<char>>, EnvFileError> {
    let map_line = line_of(text, map.span().start);
    let first_row_line = map_line
        + usize::from(
            text[map.span().start..].starts_with("'''\n")
                || text[map.span().start..].starts_with("\"\"\"\n"),
        );
    let lines: Vec<&str> = map.get_ref().lines().collect();
    let lines: Vec<&str> = lines
        .into_iter()
        .skip_while(|l| l.trim().is_empty())
        .collect();
    let lines: Vec<&str> = match lines.iter().rposition(|l| !l.trim().is_empty()) {
        Some(last) => lines[..=last].to_vec(),
        None => return Err(err(map_line, "map", "the map is empty".into())),
    };
    let width = lines.iter().map(|l| l.chars().count()).max().unwrap_or(0);
    let mut rows = Vec::with_capacity(lines.len());
    for (r, line) in lines.iter().enumerate() {
        let mut row: Vec<char> = Vec::with_capacity(width);
        for (c, ch) in line.chars().enumerate() {
            let ok = matches!(ch, '#' | '.' | ' ') || legend.contains_key(&ch);
            if !ok {
                return Err(err(
                    first_row_line + r,
                    "map",
                    format!("unknown character {ch:?} in column {}", c + 1),
                ));
            }
            row.push(if ch == ' ' { '.' } else { ch });
        }
        row.resize(width, '#');
        rows.push(row);
    }
    Ok(rows)
}

impl EnvSpec {
    /// Why a start pose cannot be used: (field, message).
    fn check_start(&self, v: &StartSpec) -> Result<(), (&'static str, String)> {
        match self.cell_at(v.x, v.y) {
            None => return Err(("start", format!("({}, {}) lies outside the map", v.x, v.y))),
            Some((c, r)) if self.rows[r][c] != '.' => {
                return Err((
                    "start",
                    format!(
                        "({}, {}) lies in a wall or furniture cell ({:?})",
                        v.x, v.y, self.rows[r][c]
                    ),
                ))
            }
            _ => {}
        }
        if let Some(z) = v.z {
            if !(0.0 < z && z < self.height_m) {
                return Err(("start.z", format!("{z} is not between floor and ceiling")));
            }
        }
        Ok(())
    }
}

impl EnvSpec {
    /// Loads the `[[mesh]]` entries of the file at `env_file` (their paths are relative to its
    /// folder), gives a world of meshes alone free rows over their extent, and checks the start
    /// poses that needed that extent. `max_triangles` bounds all of the env's meshes together.
    pub fn attach_meshes(&mut self, env_file: &Path, max_triangles: usize) -> anyhow::Result<()> {
        self.attach_meshes_with(env_file, max_triangles, &|e, budget| {
            super::mesh::load(e, env_file, budget)
        })
    }

    /// [`EnvSpec::attach_meshes`] with each entry's mesh read by `load` (given what is left of
    /// the budget): the built-in worlds' meshes are generated, not read from files.
    pub fn attach_meshes_with(
        &mut self,
        env_file: &Path,
        max_triangles: usize,
        load: &dyn Fn(&MeshEntry, &mut usize) -> Result<LoadedMesh, MeshError>,
    ) -> anyhow::Result<()> {
        let mut budget = max_triangles;
        let mut families = None;
        for e in &self.mesh_entries {
            for family in e.texture.iter().chain(e.part_textures.values()) {
                let families = match &families {
                    Some(f) => f,
                    None => families.insert(TextureSet::builtin_families()?),
                };
                let Some((_, in_pool)) = families.iter().find(|(k, _)| k == family) else {
                    let kinds: Vec<&str> = families.iter().map(|(k, _)| k.as_str()).collect();
                    anyhow::bail!(
                        "{}: [[mesh]] {}: no texture family {family:?}; there are: {}",
                        env_file.display(),
                        e.file,
                        kinds.join(", ")
                    );
                };
                if self.role == Role::Meta && !in_pool {
                    anyhow::bail!(
                        "{}: [[mesh]] {}: texture {family:?} is not a pool family, and meta environments use only those",
                        env_file.display(),
                        e.file
                    );
                }
            }
            let m = load(e, &mut budget)
                .with_context(|| format!("{}: [[mesh]] {}", env_file.display(), e.file))?;
            self.meshes.push(m);
        }
        if self.rows.is_empty() {
            let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
            for t in self.meshes.iter().flat_map(|m| m.triangles.iter()) {
                for v in t {
                    lo = lo.min(*v);
                    hi = hi.max(*v);
                }
            }
            if !(hi.x - lo.x > 0.0 && hi.y - lo.y > 0.0) {
                anyhow::bail!(
                    "{}: the meshes ({}) span no area in plan (x {} to {}, y {} to {} m), so \
                     there is nothing to fly over; is up right ([[mesh]] up = \"y\" or \"z\")?",
                    env_file.display(),
                    self.mesh_entries
                        .iter()
                        .map(|e| e.file.as_str())
                        .collect::<Vec<_>>()
                        .join(", "),
                    lo.x,
                    hi.x,
                    lo.y,
                    hi.y
                );
            }
            let n = |span: f32| ((span / self.cell_m).ceil() as usize).max(1);
            self.origin = (lo.x, lo.y);
            self.rows = vec![vec!['.'; n(hi.x - lo.x)]; n(hi.y - lo.y)];
            if !self.height_given {
                let top = self.blocks.iter().map(|b| b.max[2]).fold(hi.z, f32::max);
                if !(top > 0.0 && top.is_finite()) {
                    anyhow::bail!(
                        "{}: height_m: the meshes reach no higher than z = {top} m, so the \
                         default (their top) leaves no room to fly; place the floor at z = 0 \
                         with [[mesh]] offset, or give height_m",
                        env_file.display()
                    );
                }
                self.height_m = top;
            }
            self.check_start_region()
                .map_err(|m| anyhow::anyhow!("{}: start_region: {m}", env_file.display()))?;
        }
        for s in &self.starts {
            self.check_start(s).map_err(|(field, message)| {
                anyhow::anyhow!("{}: {field}: {message}", env_file.display())
            })?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const GOOD: &str = r#"name = "box"
role = "meta"
cell_m = 1.0
height_m = 3.0
texture_seed = 1
light = { ambient = 0.4, sun = [0.3, 0.2, 1.0], intensity = 0.6, tint = [1.0, 1.0, 1.0] }
map = '''
#####
#..t#
#...#
#####
'''
[[start]]
x = 1.5
y = 1.5
yaw_deg = 0.0
"#;

    #[test]
    fn good_file_parses() {
        let spec = parse_env("box.toml", GOOD).unwrap();
        assert_eq!(spec.rows.len(), 4);
        assert_eq!(spec.cols(), 5);
        assert_eq!(spec.extent(), (5.0, 4.0));
        // The first map line is the northmost row: y = 3.5 lies in row 0.
        assert_eq!(spec.cell_at(3.5, 2.5), Some((3, 1)));
        assert_eq!(spec.rows[1][3], 't');
    }

    #[test]
    fn unknown_map_character_names_its_line() {
        let bad = GOOD.replace("#...#", "#.?.#");
        let e = parse_env("box.toml", &bad).unwrap_err();
        assert_eq!((e.field.as_str(), e.line), ("map", 10), "{e}");
        assert!(e.to_string().starts_with("box.toml:10: map:"), "{e}");
    }

    #[test]
    fn start_in_wall_names_its_line() {
        let bad = GOOD.replace("x = 1.5", "x = 0.5");
        let e = parse_env("box.toml", &bad).unwrap_err();
        assert_eq!((e.field.as_str(), e.line), ("start", 13), "{e}");
    }

    #[test]
    fn unknown_key_and_bad_type_are_reported() {
        let e = parse_env("b.toml", &GOOD.replace("cell_m", "cel_m")).unwrap_err();
        assert!(e.message.contains("cel_m"), "{e}");
        assert_eq!(e.line, 3);
        let e = parse_env(
            "b.toml",
            &GOOD.replace("height_m = 3.0", "height_m = \"tall\""),
        )
        .unwrap_err();
        assert_eq!(e.line, 4, "{e}");
    }

    const SCAN: &str = "name = \"scan\"\nrole = \"test\"\n[[mesh]]\nfile = \"scan.glb\"\n[[start]]\nx = 1.0\ny = 1.0\nyaw_deg = 0.0\n";

    #[test]
    fn a_world_of_meshes_alone_needs_no_cell_size_seed_light_or_height() {
        let spec = parse_env("scan.toml", SCAN).unwrap();
        assert_eq!(spec.cell_m, MESH_CELL_M);
        assert_eq!(spec.texture_seed, MESH_TEXTURE_SEED);
        assert_eq!(spec.light.sun, Light::MESH_DEFAULT.sun);
        assert!(!spec.height_given && spec.inside == Inside::Rays);
        // Given, they are kept.
        let given = SCAN.replace(
            "[[mesh]]",
            "cell_m = 0.25\nheight_m = 4.0\ntexture_seed = 9\ninside = \"map\"\n[[mesh]]",
        );
        let spec = parse_env("scan.toml", &given).unwrap();
        assert_eq!(
            (spec.cell_m, spec.height_m, spec.texture_seed),
            (0.25, 4.0, 9)
        );
        assert!(spec.height_given && spec.inside == Inside::Map);
    }

    #[test]
    fn a_map_still_needs_its_cell_size_height_seed_and_light() {
        for key in ["cell_m", "height_m", "texture_seed", "light"] {
            let text: String = GOOD
                .lines()
                .filter(|l| !l.starts_with(key))
                .map(|l| format!("{l}\n"))
                .collect();
            let e = parse_env("box.toml", &text).unwrap_err();
            assert_eq!(e.field, key, "{e}");
            assert!(
                e.to_string()
                    .starts_with(&format!("box.toml:1: {key}: missing")),
                "{e}"
            );
        }
    }

    #[test]
    fn the_documented_scan_example_parses_to_its_stated_defaults() {
        let text = include_str!("../../assets/examples/scan.toml");
        let spec = parse_env("scan.toml", text).unwrap();
        assert_eq!(
            (spec.cell_m, spec.texture_seed),
            (MESH_CELL_M, MESH_TEXTURE_SEED)
        );
        // Each commented default, uncommented, gives the spec it would have had anyway.
        let uncommented: String = text
            .lines()
            .map(|l| {
                let kv = l.strip_prefix("# ").unwrap_or("");
                let key = kv.split(" = ").next().unwrap_or("");
                let is_key = kv.contains(" = ")
                    && !key.is_empty()
                    && key.bytes().all(|b| b.is_ascii_lowercase() || b == b'_');
                // The height and the region are examples, not defaults.
                match is_key && !["height_m", "start_region"].contains(&key) {
                    true => format!("{kv}\n"),
                    false => format!("{l}\n"),
                }
            })
            .collect();
        let keys = |t: &str| {
            t.lines()
                .filter(|l| !l.starts_with('#') && l.contains(" = "))
                .count()
        };
        // cell_m, texture_seed, light, inside, up, scale, yaw_deg, offset.
        assert_eq!(keys(&uncommented) - keys(text), 8, "{uncommented}");
        let explicit = parse_env("scan.toml", &uncommented).unwrap();
        assert_eq!(explicit.cell_m, spec.cell_m);
        assert_eq!(explicit.texture_seed, spec.texture_seed);
        assert_eq!(explicit.inside, spec.inside);
        let (a, b) = (&explicit.light, &spec.light);
        assert_eq!(
            (a.ambient, a.sun, a.intensity, a.tint),
            (b.ambient, b.sun, b.intensity, b.tint)
        );
        assert_eq!(explicit.mesh_entries, spec.mesh_entries);
    }

    #[test]
    fn start_region_bounds_the_free_cells_start_poses_are_drawn_in() {
        let all: Vec<_> = parse_env("box.toml", GOOD)
            .unwrap()
            .free_cell_centres()
            .collect();
        let with = |region: &str| {
            parse_env(
                "box.toml",
                &GOOD.replace(
                    "texture_seed = 1",
                    &format!("texture_seed = 1\nstart_region = {region}"),
                ),
            )
        };
        let spec = with("{ min = [2.0, 0.0], max = [5.0, 4.0] }").unwrap();
        let some: Vec<_> = spec.free_cell_centres().collect();
        assert!(
            !some.is_empty() && some.len() < all.len(),
            "{some:?} of {all:?}"
        );
        assert!(some.iter().all(|&(x, _)| x >= 2.0));
        let e = with("{ min = [3.0, 0.0], max = [1.0, 4.0] }").unwrap_err();
        assert_eq!((e.field.as_str(), e.line), ("start_region", 6), "{e}");
        // Over walls only: no free cell to draw from.
        let e = with("{ min = [0.0, 0.0], max = [0.9, 4.0] }").unwrap_err();
        assert!(
            e.field == "start_region" && e.message.contains("no free cell"),
            "{e}"
        );
    }

    #[test]
    fn meta_env_may_not_use_unseen_textures() {
        let e = parse_env(
            "b.toml",
            &GOOD.replace(
                "texture_seed = 1",
                "texture_seed = 1\nunseen_fraction = 0.5",
            ),
        )
        .unwrap_err();
        assert_eq!(e.field, "unseen_fraction");
    }
}
