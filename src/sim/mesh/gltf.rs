//! glTF 2.0 (`.gltf` with its buffers, or binary `.glb`) through the `gltf` crate. Buffers are
//! resolved here, not by the crate's importer, so that a URI can only read a file inside the
//! env file's folder; every accessor is bounds-checked before it is read, and what navrl cannot
//! draw faithfully (compression, sparse accessors, skins, morph targets) is refused by name.

use std::path::Path;

use gltf::accessor::{DataType, Dimensions};
use gltf::json::validation::Validate;
use gltf::mesh::Mode;

use super::error::MeshError;
use super::texels::{self, Texels};
use super::{uri, Part};

type Mat4 = [[f32; 4]; 4];

/// Node trees deeper than this are refused (a cycle would otherwise recurse for ever).
const MAX_DEPTH: usize = 64;

/// The parts (one per primitive) of the glTF file `file` holding `bytes`, in world space of its
/// default scene; the buffers it names must lie inside `root`.
pub fn parse(root: &Path, file: &Path, bytes: &[u8], images: bool) -> Result<Vec<Part>, MeshError> {
    let parse = |message: String| MeshError::Parse {
        file: file.to_path_buf(),
        message,
    };
    let unsupported = |feature: String| MeshError::Unsupported {
        file: file.to_path_buf(),
        feature,
    };
    // gltf 1.4 subtracts the 12-byte header from the declared length unchecked.
    if bytes.starts_with(b"glTF") {
        let declared = bytes
            .get(8..12)
            .map(|l| u32::from_le_bytes([l[0], l[1], l[2], l[3]]));
        if declared.is_none_or(|n| n < 12) {
            return Err(parse(
                "not a valid glTF file: a GLB header shorter than 12 bytes".into(),
            ));
        }
    }
    let gltf = gltf::Gltf::from_slice_without_validation(bytes)
        .map_err(|e| parse(format!("not a valid glTF file: {e}")))?;
    if let Some(ext) = gltf.extensions_required().next() {
        return Err(unsupported(match ext {
            "KHR_draco_mesh_compression" => {
                "Draco mesh compression (KHR_draco_mesh_compression)".into()
            }
            "EXT_meshopt_compression" | "KHR_meshopt_compression" => {
                format!("meshopt compression ({ext})")
            }
            other => format!("the required extension {other}"),
        }));
    }
    let json = gltf.document.as_json();
    // gltf-json 1.4's validator indexes POSITION's accessor before checking that it exists.
    let mut positions = json
        .meshes
        .iter()
        .flat_map(|m| &m.primitives)
        .filter_map(|p| {
            p.attributes.get(&gltf::json::validation::Checked::Valid(
                gltf::Semantic::Positions,
            ))
        });
    if let Some(bad) = positions.find(|a| a.value() >= json.accessors.len()) {
        return Err(parse(format!(
            "POSITION names accessor {}, and there are {}",
            bad.value(),
            json.accessors.len()
        )));
    }
    let mut invalid = vec![];
    json.validate(json, gltf::json::Path::new, &mut |path, e| {
        invalid.push(format!("{}: {e:?}", path()))
    });
    if let Some(first) = invalid.first() {
        return Err(parse(format!(
            "invalid glTF ({} problems; first: {first})",
            invalid.len()
        )));
    }
    if gltf.skins().next().is_some() {
        return Err(unsupported("skins (skinned meshes)".into()));
    }

    let dir = file.parent().unwrap_or(Path::new("."));
    let mut buffers = Vec::new();
    for b in gltf.buffers() {
        let data = match b.source() {
            gltf::buffer::Source::Bin => gltf
                .blob
                .clone()
                .ok_or_else(|| parse(format!("buffer {} needs a GLB binary chunk", b.index())))?,
            gltf::buffer::Source::Uri(u) if u.starts_with("data:") => data_uri(u)
                .ok_or_else(|| parse(format!("buffer {}: not a base64 data URI", b.index())))?,
            gltf::buffer::Source::Uri(u) => super::read(&uri::resolve(root, dir, u, file)?)?,
        };
        if data.len() < b.length() {
            return Err(parse(format!(
                "buffer {} holds {} bytes, fewer than its byteLength {}",
                b.index(),
                data.len(),
                b.length()
            )));
        }
        buffers.push(data);
    }

    let mut images = Images {
        read: images,
        decoded: vec![None; gltf.images().len()],
        doc: &gltf.document,
        buffers: &buffers,
        root,
        dir,
        file,
    };
    let scene = gltf.default_scene().or_else(|| gltf.scenes().next());
    let Some(scene) = scene else {
        return Err(parse("the file has no scene".into()));
    };
    let mut parts = vec![];
    let mut stack: Vec<(gltf::Node, Mat4, usize)> =
        scene.nodes().map(|n| (n, IDENTITY, 0)).collect();
    while let Some((node, parent, depth)) = stack.pop() {
        if depth > MAX_DEPTH {
            return Err(parse(format!(
                "the node tree is deeper than {MAX_DEPTH} (a cycle?)"
            )));
        }
        let world = mul(&parent, &node.transform().matrix());
        if let Some(mesh) = node.mesh() {
            for prim in mesh.primitives() {
                parts.push(primitive(&prim, &world, &mut images)?);
            }
        }
        stack.extend(node.children().map(|c| (c, world, depth + 1)));
    }
    Ok(parts)
}

/// The file's images, each decoded once however many materials name it.
struct Images<'a> {
    /// The entry's `images`: off, no part gets one.
    read: bool,
    decoded: Vec<Option<Texels>>,
    doc: &'a gltf::Document,
    buffers: &'a [Vec<u8>],
    root: &'a Path,
    dir: &'a Path,
    file: &'a Path,
}

impl Images<'_> {
    /// Image `k` (an index the validator checked).
    fn get(&mut self, k: usize) -> Result<Texels, MeshError> {
        if let Some(Some(t)) = self.decoded.get(k) {
            return Ok(t.clone());
        }
        let file = self.file;
        let Some(json) = self.doc.as_json().images.get(k) else {
            return Err(MeshError::Parse {
                file: file.to_path_buf(),
                message: format!("image {k} does not exist"),
            });
        };
        let what = match &json.uri {
            Some(u) if !u.starts_with("data:") => format!("image {k} ({u})"),
            _ => format!("image {k}"),
        };
        let parse = |message: &str| MeshError::Parse {
            file: file.to_path_buf(),
            message: format!("{what}: {message}"),
        };
        // Read from the JSON: the crate's `Image::source` unwraps what a file may lack.
        let bytes = match (json.buffer_view, &json.uri) {
            (Some(v), _) => {
                let view = self
                    .doc
                    .views()
                    .nth(v.value())
                    .ok_or_else(|| parse("names a buffer view that does not exist"))?;
                let data = self
                    .buffers
                    .get(view.buffer().index())
                    .map_or(&[][..], |b| b);
                let end = view.offset().saturating_add(view.length());
                data.get(view.offset()..end)
                    .ok_or_else(|| parse("its buffer view reads past its buffer"))?
                    .to_vec()
            }
            (None, Some(u)) if u.starts_with("data:") => {
                data_uri(u).ok_or_else(|| parse("not a base64 data URI"))?
            }
            (None, Some(u)) => super::read(&uri::resolve(self.root, self.dir, u, file)?)?,
            (None, None) => return Err(parse("names neither a buffer view nor a URI")),
        };
        let t = texels::decode(&bytes, file, &what)?;
        if let Some(slot) = self.decoded.get_mut(k) {
            *slot = Some(t.clone());
        }
        Ok(t)
    }
}

fn primitive(prim: &gltf::Primitive, world: &Mat4, images: &mut Images) -> Result<Part, MeshError> {
    let (buffers, file) = (images.buffers, images.file);
    let parse = |message: String| MeshError::Parse {
        file: file.to_path_buf(),
        message,
    };
    if prim.morph_targets().next().is_some() {
        return Err(MeshError::Unsupported {
            file: file.to_path_buf(),
            feature: "morph targets".into(),
        });
    }
    let Some(pos) = prim.get(&gltf::Semantic::Positions) else {
        return Err(parse("a primitive has no POSITION".into()));
    };
    if pos.dimensions() != Dimensions::Vec3 || pos.data_type() != DataType::F32 {
        return Err(parse("POSITION must be float VEC3".into()));
    }
    checked(&pos, buffers, file)?;
    let indices = match prim.indices() {
        Some(a) => {
            if a.dimensions() != Dimensions::Scalar
                || !matches!(a.data_type(), DataType::U8 | DataType::U16 | DataType::U32)
            {
                return Err(parse("indices must be unsigned scalars".into()));
            }
            checked(&a, buffers, file)?;
            Some(a)
        }
        None => None,
    };
    let reader = prim.reader(|b| buffers.get(b.index()).map(|d| &d[..]));
    let positions: Vec<[f32; 3]> = reader
        .read_positions()
        .ok_or_else(|| parse("POSITION cannot be read".into()))?
        .map(|p| transform(world, p))
        .collect();
    let order: Vec<u32> = match (indices, reader.read_indices()) {
        (Some(_), Some(ix)) => ix.into_u32().collect(),
        (Some(_), None) => return Err(parse("indices cannot be read".into())),
        (None, _) => (0..positions.len() as u32).collect(),
    };
    let triangles = match prim.mode() {
        Mode::Triangles => order.chunks_exact(3).map(|t| [t[0], t[1], t[2]]).collect(),
        Mode::TriangleStrip => (2..order.len())
            .map(|i| {
                let (a, b, c) = (order[i - 2], order[i - 1], order[i]);
                if i % 2 == 0 {
                    [a, b, c]
                } else {
                    [b, a, c]
                }
            })
            .collect(),
        Mode::TriangleFan => (2..order.len())
            .map(|i| [order[0], order[i - 1], order[i]])
            .collect(),
        other => {
            return Err(MeshError::Unsupported {
                file: file.to_path_buf(),
                feature: format!("primitives of mode {other:?} (only triangles are drawn)"),
            })
        }
    };
    let mut normals = vec![];
    if let Some(a) = prim.get(&gltf::Semantic::Normals) {
        if a.dimensions() != Dimensions::Vec3 || a.data_type() != DataType::F32 {
            return Err(parse("NORMAL must be float VEC3".into()));
        }
        checked(&a, buffers, file)?;
        let m = normal_matrix(world);
        normals = reader
            .read_normals()
            .ok_or_else(|| parse("NORMAL cannot be read".into()))?
            .map(|n| turn(&m, n))
            .collect();
    }
    let pbr = prim.material().pbr_metallic_roughness();
    let c = pbr.base_color_factor();
    let (mut image, mut uvs) = (None, vec![]);
    if let Some(info) = pbr.base_color_texture().filter(|_| images.read) {
        let set = info.tex_coord();
        // The texture's sampler's wrap modes are read as repeat; its filters as nearest.
        image = Some(images.get(info.texture().source().index())?);
        if let Some(a) = prim.get(&gltf::Semantic::TexCoords(set)) {
            if a.dimensions() != Dimensions::Vec2 {
                return Err(parse(format!("TEXCOORD_{set} must be VEC2")));
            }
            let normalized = a.normalized() || a.data_type() == DataType::F32;
            if !normalized || !matches!(a.data_type(), DataType::F32 | DataType::U8 | DataType::U16)
            {
                return Err(parse(format!(
                    "TEXCOORD_{set} must be float, or normalized unsigned bytes or shorts"
                )));
            }
            checked(&a, buffers, file)?;
            uvs = reader
                .read_tex_coords(set)
                .ok_or_else(|| parse(format!("TEXCOORD_{set} cannot be read")))?
                .into_f32()
                .collect();
        }
    }
    Ok(Part {
        name: prim.material().name().map_or_else(
            || format!("material-{:?}", prim.material().index()),
            String::from,
        ),
        positions,
        triangles,
        colour: Some([c[0], c[1], c[2]]),
        image,
        uvs,
        normals,
    })
}

/// That reading `a` stays inside its view and its buffer (the crate's reader slices unchecked).
fn checked(a: &gltf::Accessor, buffers: &[Vec<u8>], file: &Path) -> Result<(), MeshError> {
    let bad = |why: &str| MeshError::Parse {
        file: file.to_path_buf(),
        message: format!("accessor {}: {why}", a.index()),
    };
    if a.sparse().is_some() {
        return Err(MeshError::Unsupported {
            file: file.to_path_buf(),
            feature: format!("sparse accessors (accessor {})", a.index()),
        });
    }
    let Some(view) = a.view() else {
        return Err(bad("has no buffer view"));
    };
    if a.count() == 0 {
        return Err(bad("has no elements"));
    }
    let size = a.size();
    let stride = view.stride().unwrap_or(size);
    if stride < size {
        return Err(bad("its stride is shorter than an element"));
    }
    let end = (a.count() - 1)
        .checked_mul(stride)
        .and_then(|x| x.checked_add(size))
        .and_then(|x| x.checked_add(a.offset()));
    if end.is_none_or(|e| e > view.length()) {
        return Err(bad("reads past its buffer view"));
    }
    let data = buffers.get(view.buffer().index()).map_or(0, |b| b.len());
    if view
        .offset()
        .checked_add(view.length())
        .is_none_or(|e| e > data)
    {
        return Err(bad("its buffer view reads past its buffer"));
    }
    Ok(())
}

const IDENTITY: Mat4 = [
    [1.0, 0.0, 0.0, 0.0],
    [0.0, 1.0, 0.0, 0.0],
    [0.0, 0.0, 1.0, 0.0],
    [0.0, 0.0, 0.0, 1.0],
];

/// Column-major 4x4 product `a · b`, as glTF stores matrices.
fn mul(a: &Mat4, b: &Mat4) -> Mat4 {
    let mut out = [[0.0; 4]; 4];
    for (c, col) in out.iter_mut().enumerate() {
        for (r, v) in col.iter_mut().enumerate() {
            *v = (0..4).map(|k| a[k][r] * b[c][k]).sum();
        }
    }
    out
}

fn transform(m: &Mat4, p: [f32; 3]) -> [f32; 3] {
    let r = |i: usize| m[0][i] * p[0] + m[1][i] * p[1] + m[2][i] * p[2] + m[3][i];
    [r(0), r(1), r(2)]
}

/// What turns normals as `m` turns positions: the inverse transpose of its 3 x 3 part (its
/// cofactors; the determinant's size does not matter, since normals are made unit length
/// later, but its sign does).
fn normal_matrix(m: &Mat4) -> [[f32; 3]; 3] {
    let a = |r: usize, c: usize| m[c][r];
    let mut out = [[0.0; 3]; 3];
    for (r, row) in out.iter_mut().enumerate() {
        for (c, v) in row.iter_mut().enumerate() {
            let (r1, r2) = ((r + 1) % 3, (r + 2) % 3);
            let (c1, c2) = ((c + 1) % 3, (c + 2) % 3);
            *v = a(r1, c1) * a(r2, c2) - a(r1, c2) * a(r2, c1);
        }
    }
    let det: f32 = (0..3).map(|c| a(0, c) * out[0][c]).sum();
    let sign = if det < 0.0 { -1.0 } else { 1.0 };
    out.map(|row| row.map(|v| v * sign))
}

/// `n` turned by the row-major normal matrix `m`.
fn turn(m: &[[f32; 3]; 3], n: [f32; 3]) -> [f32; 3] {
    m.map(|row| row[0] * n[0] + row[1] * n[1] + row[2] * n[2])
}

/// The bytes of a `data:...;base64,` URI.
fn data_uri(u: &str) -> Option<Vec<u8>> {
    let (head, body) = u.split_once(',')?;
    if !head.ends_with(";base64") {
        return None;
    }
    let value = |c: u8| match c {
        b'A'..=b'Z' => Some(c - b'A'),
        b'a'..=b'z' => Some(c - b'a' + 26),
        b'0'..=b'9' => Some(c - b'0' + 52),
        b'+' | b'-' => Some(62),
        b'/' | b'_' => Some(63),
        _ => None,
    };
    let mut out = Vec::with_capacity(body.len() * 3 / 4);
    let (mut acc, mut bits) = (0u32, 0);
    for &c in body.as_bytes().iter().filter(|c| **c != b'=') {
        acc = acc << 6 | value(c)? as u32;
        bits += 6;
        if bits >= 8 {
            bits -= 8;
            out.push((acc >> bits) as u8);
            acc &= (1 << bits) - 1;
        }
    }
    Some(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn data_uris_decode() {
        assert_eq!(
            data_uri("data:application/octet-stream;base64,aGVsbG8gd29ybGQ=").unwrap(),
            b"hello world"
        );
        assert!(data_uri("data:text/plain,hello").is_none());
    }

    #[test]
    fn normals_turn_with_the_inverse_transpose() {
        // Squashed to half its height: a 45-degree slope's normal tilts towards the vertical.
        let mut m = IDENTITY;
        m[1][1] = 0.5;
        let n = turn(&normal_matrix(&m), [1.0, 1.0, 0.0]);
        assert!((n[1] / n[0] - 2.0).abs() < 1e-6, "{n:?}");
        // A mirror turns the normal with the surface.
        let mut mirror = IDENTITY;
        mirror[0][0] = -1.0;
        assert_eq!(
            turn(&normal_matrix(&mirror), [1.0, 0.0, 0.0]),
            [-1.0, 0.0, 0.0]
        );
    }

    #[test]
    fn node_matrices_compose_column_major() {
        let mut t = IDENTITY;
        t[3] = [1.0, 2.0, 3.0, 1.0];
        let mut s = IDENTITY;
        s[0][0] = 2.0;
        // Translate after scaling: x = 2 * 1 + 1.
        assert_eq!(transform(&mul(&t, &s), [1.0, 1.0, 1.0]), [3.0, 3.0, 4.0]);
    }
}
