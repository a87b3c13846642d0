//! Triangle meshes an environment file names (`[[mesh]]`): read from glTF 2.0 or OBJ, placed
//! by the entry's transform, checked (finite vertices, no degenerate triangles, a size budget)
//! and kept as a flat list of triangles with a part index (material) each.

mod error;
pub mod generate;
mod gltf;
mod obj;
pub mod scenes;
pub mod shapes;
mod texels;
mod uri;
pub mod write;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use serde::Deserialize;

pub use error::MeshError;
pub use texels::Texels;

use super::Vec3;

/// How far from the origin a placed vertex may lie: the renderers' world-space texture lookup is
/// exact only within 2^22 tiles, and f32 depth loses centimetres far beyond this.
pub const MAX_COORD_M: f32 = 1.0e5;
/// How far texture coordinates may reach (in repeats of the image), for the same lookup.
const MAX_UV: f32 = 1.0e6;

/// The default of `library.max_mesh_triangles`: about 0.4 GB of triangles, normals and BVH.
pub const DEFAULT_MAX_TRIANGLES: usize = 4_000_000;

/// Which axis of the file points up; navrl's is +z.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Up {
    /// glTF's convention and most modelling tools' OBJ.
    #[default]
    Y,
    Z,
}

/// One `[[mesh]]` entry of an environment file.
#[derive(Debug, Clone, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct MeshEntry {
    /// `.gltf`, `.glb` or `.obj`, relative to the env file's folder.
    pub file: String,
    #[serde(default = "one")]
    pub scale: f32,
    #[serde(default)]
    pub up: Up,
    /// Added after scaling and turning, in metres of the world.
    #[serde(default)]
    pub offset: [f32; 3],
    /// Turn about the vertical axis, counter-clockwise seen from above.
    #[serde(default)]
    pub yaw_deg: f32,
    /// A texture family of the pool (its kind, e.g. "brick") for every part; absent: each part
    /// draws a pool texture from the env's `texture_seed`.
    #[serde(default)]
    pub texture: Option<String>,
    /// A texture family per part (a glTF material or OBJ material or object, by name), before
    /// `texture`: the walls of a scan one family, its furniture another.
    #[serde(default)]
    pub part_textures: BTreeMap<String, String>,
    /// Whether parts with their own base-colour image draw it (before `texture`; a part named
    /// in `part_textures` draws its family). Off: every part draws pool textures, as a meta
    /// world drawn for texture randomisation may want.
    #[serde(default = "yes")]
    pub images: bool,
}

fn one() -> f32 {
    1.0
}

fn yes() -> bool {
    true
}

/// Geometry as a loader reads it, in the file's own axes.
pub struct Part {
    pub name: String,
    pub positions: Vec<[f32; 3]>,
    pub triangles: Vec<[u32; 3]>,
    /// The material's colour (OBJ `Kd`, glTF `baseColorFactor`), if it has one.
    pub colour: Option<[f32; 3]>,
    /// The material's base-colour image (glTF `baseColorTexture`, OBJ `map_Kd`) and each
    /// vertex's coordinates on it, glTF's way (v downwards); `uvs` is empty without an image.
    pub image: Option<Texels>,
    pub uvs: Vec<[f32; 2]>,
    /// Each vertex's normal (glTF `NORMAL`, OBJ `vn`), in the same axes as the positions;
    /// empty without them (the part is shaded flat).
    pub normals: Vec<[f32; 3]>,
}

/// A mesh placed in the world: triangles and which part each belongs to.
#[derive(Debug, Clone)]
pub struct LoadedMesh {
    pub entry: MeshEntry,
    pub file: PathBuf,
    pub triangles: Arc<[[Vec3; 3]]>,
    pub part_of: Arc<[u32]>,
    pub part_names: Vec<String>,
    /// Per part: its material's colour, within [0, 1] (1 without one), which multiplies the
    /// texels of its texture.
    pub part_colours: Vec<[f32; 3]>,
    /// Per part: its own image, if it has one and the entry's `images` is on.
    pub part_images: Vec<Option<Texels>>,
    /// Per triangle, where its part has an image: each vertex's coordinates on it (empty when
    /// no part has one).
    pub uvs: Arc<[[[f32; 2]; 3]]>,
    /// Per triangle, where its part has vertex normals and all three are usable (finite, not
    /// zero): the unit normals its shading interpolates (empty when no triangle has them).
    pub normals: Arc<[Option<[Vec3; 3]>]>,
    /// Degenerate and zero-area triangles left out.
    pub dropped: usize,
}

/// Reads and places the mesh of `entry`, named by `env_file`, whose folder every file the mesh
/// reads must lie in; `budget` is what is left of `library.max_mesh_triangles`.
pub fn load(
    entry: &MeshEntry,
    env_file: &Path,
    budget: &mut usize,
) -> Result<LoadedMesh, MeshError> {
    let root = env_file.parent().unwrap_or(Path::new("."));
    let file = uri::resolve(root, root, &entry.file, env_file)?;
    let bytes = read(&file)?;
    load_bytes(entry, root, file, &bytes, budget)
}

/// [`load`] from the mesh file's bytes: `file` names it in errors and says its format; the files
/// it names must lie in `root`.
pub fn load_bytes(
    entry: &MeshEntry,
    root: &Path,
    file: PathBuf,
    bytes: &[u8],
    budget: &mut usize,
) -> Result<LoadedMesh, MeshError> {
    let kind = Format::of(&file)?;
    let parts = parse(kind, root, &file, bytes, entry.images)?;
    let total: usize = parts.iter().map(|p| p.triangles.len()).sum();
    if total > *budget {
        return Err(MeshError::TooLarge {
            file,
            triangles: total,
            limit: *budget,
        });
    }
    let place = placement(entry);
    let part_images = own_images(entry, &parts, &file)?;
    let mut triangles = Vec::new();
    let mut part_of = Vec::new();
    if triangles.try_reserve_exact(total).is_err() || part_of.try_reserve_exact(total).is_err() {
        return Err(MeshError::OutOfMemory {
            file,
            triangles: total,
        });
    }
    let mut uvs = vec![];
    let mut normals = vec![];
    let turn = turning(entry);
    let mut dropped = 0;
    let mut seen = 0;
    for (k, part) in parts.iter().enumerate() {
        let mapped = part_images[k].is_some();
        let smooth = part.normals.len() == part.positions.len();
        let mut placed = Vec::with_capacity(part.positions.len());
        for (i, p) in part.positions.iter().enumerate() {
            if !p.iter().all(|v| v.is_finite()) {
                return Err(MeshError::NonFinite {
                    file,
                    index: seen + i,
                    value: *p,
                });
            }
            let q = place(*p);
            if q.abs().max_element() > MAX_COORD_M {
                return Err(MeshError::OutOfRange {
                    file,
                    what: format!(
                        "vertex {} lies at {q:?} once placed, beyond the {MAX_COORD_M} m from \
                         the origin the renderers are exact to",
                        seen + i
                    ),
                });
            }
            placed.push(q);
        }
        seen += part.positions.len();
        for t in &part.triangles {
            let v = t.map(|i| placed.get(i as usize).copied());
            let [Some(a), Some(b), Some(c)] = v else {
                return Err(MeshError::Parse {
                    file,
                    message: format!(
                        "part {:?} has a vertex index past its {} vertices",
                        part.name,
                        placed.len()
                    ),
                });
            };
            if degenerate(a, b, c) {
                dropped += 1;
                continue;
            }
            if mapped || !uvs.is_empty() {
                // Parts before the first with an image get coordinates they never use.
                uvs.resize(triangles.len(), [[0.0; 2]; 3]);
                uvs.push(if mapped {
                    let uv = t.map(|i| part.uvs[i as usize]);
                    if !uv.iter().flatten().all(|c| c.abs() <= MAX_UV) {
                        return Err(MeshError::OutOfRange {
                            file,
                            what: format!(
                                "part {:?} has texture coordinates {uv:?}, not finite or \
                                 beyond +-{MAX_UV} (images repeat; the renderers' texel \
                                 lookup is exact within that)",
                                part.name
                            ),
                        });
                    }
                    uv
                } else {
                    [[0.0; 2]; 3]
                });
            }
            if smooth || !normals.is_empty() {
                normals.resize(triangles.len(), None);
                normals.push(
                    smooth
                        .then(|| vertex_normals(&part.normals, t, &turn))
                        .flatten(),
                );
            }
            triangles.push([a, b, c]);
            part_of.push(k as u32);
        }
    }
    if normals.iter().all(Option::is_none) {
        normals.clear();
    }
    if triangles.is_empty() {
        return Err(MeshError::Empty { file, dropped });
    }
    if dropped > 0 {
        tracing::info!(file = %file.display(), dropped, "degenerate triangles dropped");
    }
    if let Some(name) = entry
        .part_textures
        .keys()
        .find(|n| !parts.iter().any(|p| &p.name == *n))
    {
        let names: Vec<&str> = parts.iter().map(|p| p.name.as_str()).collect();
        return Err(MeshError::Parse {
            file,
            message: format!(
                "part_textures names part {name:?}; its parts are: {}",
                names.join(", ")
            ),
        });
    }
    *budget -= total;
    let part_colours = parts
        .iter()
        .map(|p| {
            p.colour.unwrap_or([1.0; 3]).map(|c| {
                if c.is_finite() {
                    c.clamp(0.0, 1.0)
                } else {
                    1.0
                }
            })
        })
        .collect();
    Ok(LoadedMesh {
        entry: entry.clone(),
        file,
        triangles: triangles.into(),
        part_of: part_of.into(),
        part_names: parts.into_iter().map(|p| p.name).collect(),
        part_colours,
        part_images,
        uvs: uvs.into(),
        normals: normals.into(),
        dropped,
    })
}

/// At most this many distinct images in one mesh file (a GPU texture array's guaranteed layers).
pub const MAX_IMAGES: usize = 256;

/// Per part: the image it draws, if it has one, the entry lets it and `part_textures` does not
/// name it; checked to have finite coordinates for every vertex.
fn own_images(
    entry: &MeshEntry,
    parts: &[Part],
    file: &Path,
) -> Result<Vec<Option<Texels>>, MeshError> {
    let parse = |message: String| MeshError::Parse {
        file: file.to_path_buf(),
        message,
    };
    let mut out = Vec::with_capacity(parts.len());
    let mut distinct: Vec<&Texels> = vec![];
    for part in parts {
        let image = part
            .image
            .as_ref()
            .filter(|_| entry.images && !entry.part_textures.contains_key(&part.name));
        if let Some(img) = image {
            if part.uvs.len() != part.positions.len() {
                return Err(parse(format!(
                    "part {:?} has a base-colour image but texture coordinates for {} of its {} vertices",
                    part.name,
                    part.uvs.len(),
                    part.positions.len()
                )));
            }
            if let Some(i) = part
                .uvs
                .iter()
                .position(|t| !t.iter().all(|c| c.is_finite()))
            {
                return Err(parse(format!(
                    "part {:?}: texture coordinate {i} is not finite ({:?})",
                    part.name, part.uvs[i]
                )));
            }
            if !distinct.iter().any(|d| Arc::ptr_eq(d, img)) {
                distinct.push(img);
            }
        }
        out.push(image.cloned());
    }
    if distinct.len() > MAX_IMAGES {
        return Err(MeshError::Unsupported {
            file: file.to_path_buf(),
            feature: format!(
                "{} distinct images in one file (at most {MAX_IMAGES}; `images = false` draws pool textures)",
                distinct.len()
            ),
        });
    }
    Ok(out)
}

/// The mesh formats navrl reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Format {
    Gltf,
    Obj,
}

impl Format {
    /// By the file's extension.
    pub fn of(file: &Path) -> Result<Format, MeshError> {
        let ext = file
            .extension()
            .and_then(|e| e.to_str())
            .map(str::to_ascii_lowercase);
        match ext.as_deref() {
            Some("gltf" | "glb") => Ok(Format::Gltf),
            Some("obj") => Ok(Format::Obj),
            _ => Err(MeshError::Unsupported {
                file: file.to_path_buf(),
                feature: "this file type (navrl reads .gltf, .glb and .obj)".into(),
            }),
        }
    }
}

/// The parts of a mesh file's bytes, in the file's own axes; files it names must lie in `root`.
/// With `images` off, no image is read (nor can a bad one refuse the file).
pub fn parse(
    kind: Format,
    root: &Path,
    file: &Path,
    bytes: &[u8],
    images: bool,
) -> Result<Vec<Part>, MeshError> {
    match kind {
        Format::Gltf => gltf::parse(root, file, bytes, images),
        Format::Obj => obj::parse(root, file, bytes, images),
    }
}

/// Zero area, within a millionth of the squared edge length (collinear or repeated vertices).
fn degenerate(a: Vec3, b: Vec3, c: Vec3) -> bool {
    let n = (b - a).cross(c - a);
    let scale = (b - a).length_squared().max((c - a).length_squared());
    // NaN compares false, so a NaN area counts as degenerate too.
    let area_ok = n.length_squared() > 1e-12 * scale * scale;
    !area_ok || scale == 0.0
}

/// The entry's transform: the file's up axis to +z, then scale, yaw and offset.
fn placement(e: &MeshEntry) -> impl Fn([f32; 3]) -> Vec3 {
    transform(e.up, e.scale, e.yaw_deg, Vec3::from(e.offset))
}

/// What the entry's transform does to a direction: the up axis to +z and the yaw; a negative
/// scale turns normals round (uniform scaling leaves their directions alone).
fn turning(e: &MeshEntry) -> impl Fn([f32; 3]) -> Vec3 {
    transform(e.up, e.scale.signum(), e.yaw_deg, Vec3::ZERO)
}

/// The file's up axis to +z, then `scale`, the turn by `yaw_deg` and `offset`.
fn transform(up: Up, scale: f32, yaw_deg: f32, offset: Vec3) -> impl Fn([f32; 3]) -> Vec3 {
    let (s, c) = yaw_deg.to_radians().sin_cos();
    move |p| {
        let p = match up {
            // A right-handed turn of 90 degrees about x: +y becomes +z, +z becomes -y.
            Up::Y => Vec3::new(p[0], -p[2], p[1]),
            Up::Z => Vec3::from(p),
        } * scale;
        Vec3::new(c * p.x - s * p.y, s * p.x + c * p.y, p.z) + offset
    }
}

/// Triangle `t`'s vertex normals, placed and made unit length; None if one is not finite or
/// zero (the triangle is then shaded flat).
fn vertex_normals(
    normals: &[[f32; 3]],
    t: &[u32; 3],
    turn: &impl Fn([f32; 3]) -> Vec3,
) -> Option<[Vec3; 3]> {
    let n = t.map(|i| turn(normals[i as usize]));
    n.iter()
        .all(|v| v.is_finite() && v.length_squared() > 1e-12)
        .then(|| n.map(Vec3::normalize))
}

/// A whole file, with its name in the error.
fn read(file: &Path) -> Result<Vec<u8>, MeshError> {
    std::fs::read(file).map_err(|source| MeshError::Io {
        file: file.to_path_buf(),
        source,
    })
}
