//! Writing triangles as OBJ or glTF 2.0 (text with an embedded buffer, or binary `.glb`): the
//! generated worlds' files and the tests' fixtures. glTF is written +y up, as its spec says
//! (load it with `up = "y"`); OBJ keeps navrl's +z up (`up = "z"`).

use std::fmt::Write as _;

use crate::sim::Vec3;

/// One named part (an OBJ object, a glTF primitive with its own material).
pub struct NamedPart<'a> {
    pub name: &'a str,
    pub triangles: &'a [[Vec3; 3]],
    pub colour: [f32; 3],
    /// glTF only: a PNG base-colour texture and each vertex's coordinates on it (3 a triangle).
    pub texture: Option<(&'a [u8], &'a [[f32; 2]])>,
    /// glTF only: each vertex's normal (3 a triangle), in navrl's axes.
    pub normals: Option<&'a [Vec3]>,
}

impl<'a> NamedPart<'a> {
    /// A part of one colour, without a texture.
    pub fn new(name: &'a str, triangles: &'a [[Vec3; 3]], colour: [f32; 3]) -> Self {
        NamedPart {
            name,
            triangles,
            colour,
            texture: None,
            normals: None,
        }
    }
}

pub fn obj(parts: &[NamedPart]) -> String {
    let mut s = String::from("# written by navrl\n");
    let mut base = 1;
    for p in parts {
        let _ = writeln!(s, "o {}", p.name);
        for t in p.triangles {
            for v in t {
                let _ = writeln!(s, "v {} {} {}", v.x, v.y, v.z);
            }
        }
        for k in 0..p.triangles.len() {
            let i = base + 3 * k;
            let _ = writeln!(s, "f {} {} {}", i, i + 1, i + 2);
        }
        base += 3 * p.triangles.len();
    }
    s
}

/// A glTF asset: one mesh with a primitive per part, under one node.
pub fn gltf(parts: &[NamedPart], binary: bool) -> Vec<u8> {
    let mut bin: Vec<u8> = vec![];
    let (mut views, mut accessors, mut prims, mut materials) = (vec![], vec![], vec![], vec![]);
    let (mut images, mut textures) = (vec![], vec![]);
    for (k, p) in parts.iter().enumerate() {
        let y_up = |v: &Vec3| [v.x, v.z, -v.y];
        let (mut lo, mut hi) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
        for v in p.triangles.iter().flatten() {
            let v = Vec3::from(y_up(v));
            lo = lo.min(v);
            hi = hi.max(v);
        }
        let count = 3 * p.triangles.len();
        let bounds = format!(
            r#","min":[{},{},{}],"max":[{},{},{}]"#,
            lo.x, lo.y, lo.z, hi.x, hi.y, hi.z
        );
        let floats = p.triangles.iter().flatten().flat_map(y_up);
        let mut out = Buffers {
            bin: &mut bin,
            views: &mut views,
            accessors: &mut accessors,
        };
        let position = out.attribute(floats, count, "VEC3", &bounds);
        let mut normal = String::new();
        if let Some(ns) = p.normals {
            let k = out.attribute(ns.iter().flat_map(y_up), ns.len(), "VEC3", "");
            normal = format!(r#","NORMAL":{k}"#);
        }
        let c = p.colour;
        // glTF's base colour is the factor times the texture, as navrl draws it.
        let (factor, mut uv, mut tex) = ([c[0], c[1], c[2]], String::new(), String::new());
        if let Some((png, uvs)) = p.texture {
            let k = out.attribute(uvs.iter().flatten().copied(), uvs.len(), "VEC2", "");
            uv = format!(r#","TEXCOORD_0":{k}"#);
            let start = bin.len();
            bin.extend_from_slice(png);
            views.push(format!(
                r#"{{"buffer":0,"byteOffset":{start},"byteLength":{}}}"#,
                png.len()
            ));
            while !bin.len().is_multiple_of(4) {
                bin.push(0);
            }
            images.push(format!(
                r#"{{"bufferView":{},"mimeType":"image/png"}}"#,
                views.len() - 1
            ));
            textures.push(format!(r#"{{"sampler":0,"source":{}}}"#, images.len() - 1));
            tex = format!(r#","baseColorTexture":{{"index":{}}}"#, textures.len() - 1);
        }
        materials.push(format!(
            r#"{{"name":{:?},"doubleSided":true,"pbrMetallicRoughness":{{"baseColorFactor":[{},{},{},1.0]{tex},"metallicFactor":0.0}}}}"#,
            p.name, factor[0], factor[1], factor[2]
        ));
        prims.push(format!(
            r#"{{"attributes":{{"POSITION":{position}{normal}{uv}}},"material":{k}}}"#
        ));
    }
    // Nearest texels, repeated: the simulator's own sampling.
    let images = if images.is_empty() {
        String::new()
    } else {
        format!(
            r#","images":[{}],"textures":[{}],"samplers":[{{"magFilter":9728,"minFilter":9728}}]"#,
            images.join(","),
            textures.join(",")
        )
    };
    let uri = if binary {
        String::new()
    } else {
        format!(
            r#","uri":"data:application/octet-stream;base64,{}""#,
            base64(&bin)
        )
    };
    let json = format!(
        r#"{{"asset":{{"version":"2.0","generator":"navrl"}},"scene":0,"scenes":[{{"nodes":[0]}}],"nodes":[{{"mesh":0}}],"meshes":[{{"primitives":[{}]}}],"materials":[{}],"buffers":[{{"byteLength":{}{uri}}}],"bufferViews":[{}],"accessors":[{}]{images}}}"#,
        prims.join(","),
        materials.join(","),
        bin.len(),
        views.join(","),
        accessors.join(",")
    );
    if !binary {
        return json.into_bytes();
    }
    glb(json.into_bytes(), bin)
}

/// The binary buffer being written and the views and accessors into it.
struct Buffers<'a> {
    bin: &'a mut Vec<u8>,
    views: &'a mut Vec<String>,
    accessors: &'a mut Vec<String>,
}

impl Buffers<'_> {
    /// `values` as a float vertex attribute of `count` elements of `kind` (`VEC2`, `VEC3`), with
    /// `extra` JSON in its accessor: the accessor's index.
    fn attribute(
        &mut self,
        values: impl IntoIterator<Item = f32>,
        count: usize,
        kind: &str,
        extra: &str,
    ) -> usize {
        let start = self.bin.len();
        for v in values {
            self.bin.extend_from_slice(&v.to_le_bytes());
        }
        self.views.push(format!(
            r#"{{"buffer":0,"byteOffset":{start},"byteLength":{},"target":34962}}"#,
            self.bin.len() - start
        ));
        self.accessors.push(format!(
            r#"{{"bufferView":{},"componentType":5126,"count":{count},"type":"{kind}"{extra}}}"#,
            self.views.len() - 1
        ));
        self.accessors.len() - 1
    }
}

/// The GLB container: header, JSON chunk (space-padded), BIN chunk (zero-padded).
fn glb(mut json: Vec<u8>, mut bin: Vec<u8>) -> Vec<u8> {
    while !json.len().is_multiple_of(4) {
        json.push(b' ');
    }
    while !bin.len().is_multiple_of(4) {
        bin.push(0);
    }
    let total = 12 + 8 + json.len() + 8 + bin.len();
    let mut out = Vec::with_capacity(total);
    out.extend_from_slice(b"glTF");
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&(total as u32).to_le_bytes());
    out.extend_from_slice(&(json.len() as u32).to_le_bytes());
    out.extend_from_slice(b"JSON");
    out.extend_from_slice(&json);
    out.extend_from_slice(&(bin.len() as u32).to_le_bytes());
    out.extend_from_slice(b"BIN\0");
    out.extend_from_slice(&bin);
    out
}

fn base64(data: &[u8]) -> String {
    const A: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut s = String::with_capacity(data.len().div_ceil(3) * 4);
    for c in data.chunks(3) {
        let n = (c[0] as u32) << 16
            | (*c.get(1).unwrap_or(&0) as u32) << 8
            | *c.get(2).unwrap_or(&0) as u32;
        for k in 0..4 {
            if k <= c.len() {
                s.push(A[(n >> (18 - 6 * k) & 63) as usize] as char);
            } else {
                s.push('=');
            }
        }
    }
    s
}
