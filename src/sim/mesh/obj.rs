//! Wavefront OBJ (+ MTL) through `tobj`: faces triangulated, one part per object and material,
//! with its `Kd` colour, its `map_Kd` image and its vertices' normals (`vn`).

use std::cell::RefCell;
use std::io::BufReader;
use std::path::{Path, PathBuf};

use super::error::MeshError;
use super::texels::{self, Texels};
use super::{uri, Part};

/// The parts of the OBJ file `file` holding `bytes`; its `mtllib` must lie inside `root`.
pub fn parse(root: &Path, file: &Path, bytes: &[u8], images: bool) -> Result<Vec<Part>, MeshError> {
    let dir = file.parent().unwrap_or(Path::new("."));
    let refused: RefCell<Option<MeshError>> = RefCell::new(None);
    // map_Kd names files relative to its MTL file.
    let mtl_dir: RefCell<Option<PathBuf>> = RefCell::new(None);
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ..Default::default()
    };
    let (models, materials) = tobj::load_obj_buf(&mut &bytes[..], &options, |mtl| {
        let name = mtl.to_string_lossy();
        match uri::resolve(root, dir, &name, file) {
            Ok(path) => match std::fs::File::open(&path) {
                Ok(f) => {
                    mtl_dir
                        .borrow_mut()
                        .get_or_insert_with(|| path.parent().unwrap_or(dir).to_path_buf());
                    tobj::load_mtl_buf(&mut BufReader::new(f))
                }
                Err(source) => {
                    *refused.borrow_mut() = Some(MeshError::Io { file: path, source });
                    Err(tobj::LoadError::OpenFileFailed)
                }
            },
            Err(e) => {
                *refused.borrow_mut() = Some(e);
                Err(tobj::LoadError::OpenFileFailed)
            }
        }
    })
    .map_err(|e| MeshError::Parse {
        file: file.to_path_buf(),
        message: format!("not a valid OBJ file: {e}"),
    })?;
    if let Some(e) = refused.into_inner() {
        return Err(e);
    }
    let materials = materials.unwrap_or_default();
    let mtl_dir = mtl_dir.into_inner().unwrap_or_else(|| dir.to_path_buf());
    // Each map_Kd file decoded once, however many materials name it.
    let mut decoded: Vec<(PathBuf, Texels)> = vec![];
    let mut parts = Vec::with_capacity(models.len());
    for m in models {
        let mesh = m.mesh;
        let material = mesh.material_id.and_then(|i| materials.get(i));
        let positions: Vec<[f32; 3]> = mesh
            .positions
            .chunks_exact(3)
            .map(|p| [p[0], p[1], p[2]])
            .collect();
        let triangles: Vec<[u32; 3]> = mesh
            .indices
            .chunks_exact(3)
            .map(|t| [t[0], t[1], t[2]])
            .collect();
        let map = material
            .and_then(|mat| mat.diffuse_texture.as_deref())
            .filter(|_| images);
        let image = match map.map(texture_file) {
            Some(name) => {
                let path = uri::resolve(root, &mtl_dir, name, file)?;
                match decoded.iter().find(|(p, _)| *p == path) {
                    Some((_, t)) => Some(t.clone()),
                    None => {
                        let bytes = std::fs::read(&path).map_err(|source| MeshError::Io {
                            file: path.clone(),
                            source,
                        })?;
                        let t = texels::decode(&bytes, &path, &format!("map_Kd {name}"))?;
                        decoded.push((path, t.clone()));
                        Some(t)
                    }
                }
            }
            None => None,
        };
        // OBJ's v runs upwards, glTF's (navrl's) downwards.
        let uvs = mesh
            .texcoords
            .chunks_exact(2)
            .map(|t| [t[0], 1.0 - t[1]])
            .collect();
        let normals = mesh
            .normals
            .chunks_exact(3)
            .map(|n| [n[0], n[1], n[2]])
            .collect();
        parts.push(Part {
            name: material.map_or(m.name.clone(), |mat| mat.name.clone()),
            positions,
            triangles,
            colour: material.and_then(|mat| mat.diffuse),
            image,
            uvs,
            normals,
        });
    }
    Ok(parts)
}

/// The file of a `map_Kd` value: its last word when options (`-s 1 1 1 wall.png`) come first.
fn texture_file(value: &str) -> &str {
    let value = value.trim();
    if value.starts_with('-') {
        value.rsplit(char::is_whitespace).next().unwrap_or(value)
    } else {
        value
    }
}
