//! Wavefront OBJ (+ MTL) through `tobj`: faces triangulated, one part per object and material.

use std::cell::RefCell;
use std::io::BufReader;
use std::path::Path;

use super::error::MeshError;
use super::{uri, Part};

/// The parts of the OBJ file `file` holding `bytes`; its `mtllib` must lie inside `root`.
pub fn parse(root: &Path, file: &Path, bytes: &[u8]) -> Result<Vec<Part>, MeshError> {
    let dir = file.parent().unwrap_or(Path::new("."));
    let refused: RefCell<Option<MeshError>> = RefCell::new(None);
    let options = tobj::LoadOptions {
        triangulate: true,
        single_index: true,
        ..Default::default()
    };
    let (models, materials) = tobj::load_obj_buf(&mut &bytes[..], &options, |mtl| {
        let name = mtl.to_string_lossy();
        match uri::resolve(root, dir, &name, file) {
            Ok(path) => match std::fs::File::open(&path) {
                Ok(f) => tobj::load_mtl_buf(&mut BufReader::new(f)),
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
        parts.push(Part {
            name: material.map_or(m.name.clone(), |mat| mat.name.clone()),
            positions,
            triangles,
            colour: material.and_then(|mat| mat.diffuse),
        });
    }
    Ok(parts)
}
