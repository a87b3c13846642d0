//! Mesh parts with their own base-colour images: a picture of four coloured quadrants hung in a
//! room, as glTF (the image in the binary buffer, or a PNG file beside it) and as OBJ + MTL
//! (`map_Kd`, with OBJ's upward v), drawn the right way up by the oracle, the mesh column
//! renderer and wgpu; `images = false` and `part_textures` draw pool textures instead; and bad
//! images or texture coordinates refused with the file and the cause.

use std::path::Path;
use std::sync::Arc;

mod common;

use common::mesh::{camera, draw, env_file};
use common::mismatch;
use navrl::render::{CpuRenderer, Frame, GpuRenderer, RayCaster};
use navrl::sim::mesh::shapes::{cuboid, quad, Soup};
use navrl::sim::mesh::write::{gltf, NamedPart};
use navrl::sim::{DronePose, Library, TextureSet, Vec3, World};

/// The picture hangs at x = 4, facing -x, over y in [0.5, 3.5] and z in [0.5, 2.5].
const X: f32 = 4.0;
const Y: (f32, f32) = (0.5, 3.5);
const Z: (f32, f32) = (0.5, 2.5);
/// Its quadrants, as the camera at (1, 2) looking along +x sees them (+y is on its left).
const TOP_LEFT: [u8; 3] = [255, 0, 0];
const TOP_RIGHT: [u8; 3] = [0, 0, 255];
const BOTTOM_LEFT: [u8; 3] = [0, 255, 0];
const BOTTOM_RIGHT: [u8; 3] = [255, 255, 0];

fn picture_png() -> Vec<u8> {
    let img = image::RgbaImage::from_fn(32, 32, |x, y| {
        let c = match (x < 16, y < 16) {
            (true, true) => TOP_LEFT,
            (false, true) => TOP_RIGHT,
            (true, false) => BOTTOM_LEFT,
            (false, false) => BOTTOM_RIGHT,
        };
        image::Rgba([c[0], c[1], c[2], 255])
    });
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png).unwrap();
    out.into_inner()
}

/// glTF's texture coordinates of a point on the picture: u from its left edge (+y), v from its
/// top.
fn uv_of(p: Vec3) -> [f32; 2] {
    [(Y.1 - p.y) / (Y.1 - Y.0), (Z.1 - p.z) / (Z.1 - Z.0)]
}

fn room_and_picture() -> (Soup, Soup) {
    let mut room = Soup::new();
    cuboid(&mut room, Vec3::ZERO, Vec3::new(6.0, 4.0, 3.0), true);
    let mut picture = Soup::new();
    let c = |y: f32, z: f32| Vec3::new(X, y, z);
    // Counter-clockwise seen from -x.
    quad(
        &mut picture,
        c(Y.1, Z.0),
        c(Y.0, Z.0),
        c(Y.0, Z.1),
        c(Y.1, Z.1),
    );
    (room, picture)
}

const START: &str = "[[start]]\nx = 1.0\ny = 2.0\nyaw_deg = 0.0";

/// The picture's room in four files: `pic_glb` (the PNG in the GLB's buffer), `pic_gltf` (a
/// PNG file the glTF names), `pic_obj` (OBJ + MTL naming it), and `pic_off` (the GLB, with
/// `images = false`).
fn write_fixtures(dir: &Path) {
    let (room, picture) = room_and_picture();
    let png = picture_png();
    std::fs::write(dir.join("picture.png"), &png).unwrap();
    let uvs: Vec<[f32; 2]> = picture.iter().flatten().map(|p| uv_of(*p)).collect();
    let parts = [
        NamedPart::new("room", &room, [0.8; 3]),
        NamedPart {
            name: "picture",
            triangles: &picture,
            colour: [1.0; 3],
            texture: Some((&png, &uvs)),
        },
    ];
    std::fs::write(dir.join("pic.glb"), gltf(&parts, true)).unwrap();
    let mut json: serde_json::Value = serde_json::from_slice(&gltf(&parts, false)).unwrap();
    json["images"][0] = serde_json::json!({ "uri": "picture.png" });
    std::fs::write(dir.join("pic.gltf"), serde_json::to_vec(&json).unwrap()).unwrap();
    std::fs::write(dir.join("pic.obj"), obj_text(&room, &picture)).unwrap();
    std::fs::write(
        dir.join("pic.mtl"),
        "newmtl room\nKd 0.8 0.8 0.8\n\nnewmtl picture\nKd 1 1 1\nmap_Kd -bm 1.0 picture.png\n",
    )
    .unwrap();
    for (name, mesh) in [
        ("pic_glb", "file = \"pic.glb\""),
        ("pic_gltf", "file = \"pic.gltf\""),
        ("pic_obj", "file = \"pic.obj\"\nup = \"z\""),
        ("pic_off", "file = \"pic.glb\"\nimages = false"),
    ] {
        let text = env_file(name, &format!("[[mesh]]\n{mesh}"), START);
        std::fs::write(dir.join(format!("{name}.toml")), text).unwrap();
    }
}

/// OBJ text (+z up) of the room and the picture, each triangle's corners with their `vt`
/// (OBJ's v upwards), the materials from `pic.mtl`.
fn obj_text(room: &[[Vec3; 3]], picture: &[[Vec3; 3]]) -> String {
    let mut s = String::from("mtllib pic.mtl\n");
    let mut base = 1;
    for (name, tris) in [("room", room), ("picture", picture)] {
        s += &format!("o {name}\nusemtl {name}\n");
        for p in tris.iter().flatten() {
            let [u, v] = uv_of(*p);
            s += &format!("v {} {} {}\nvt {} {}\n", p.x, p.y, p.z, u, 1.0 - v);
        }
        for k in 0..tris.len() {
            let i = base + 3 * k;
            s += &format!("f {i}/{i} {}/{} {}/{}\n", i + 1, i + 1, i + 2, i + 2);
        }
        base += 3 * tris.len();
    }
    s
}

/// Views of the picture's front from the start, turned a little either way and moved about;
/// then views of its back, from behind it.
fn poses() -> Vec<DronePose> {
    let mut out = vec![];
    for (x, dy, yaw) in [
        (1.0, 0.0, 0.0),
        (1.4, 0.3, 0.15),
        (0.7, -0.4, -0.2),
        (1.8, 0.0, 0.3),
        (5.6, 0.0, std::f32::consts::PI),
        (5.4, 0.4, 3.0),
    ] {
        out.push(DronePose {
            pos: Vec3::new(x, 2.0 + dy, 1.5),
            yaw,
        });
    }
    out
}

/// Per quadrant colour (top-left, top-right, bottom-left, bottom-right): how many pixels show
/// it lit (its channels' ratios kept exactly, as lighting by a white light does) and their mean
/// column and row.
fn quadrants(f: &Frame) -> [(usize, f32, f32); 4] {
    let mut out = [(0, 0.0, 0.0); 4];
    for (i, p) in f.rgb.chunks(3).enumerate() {
        let (x, y) = ((i % f.width as usize) as f32, (i / f.width as usize) as f32);
        let q = [TOP_LEFT, TOP_RIGHT, BOTTOM_LEFT, BOTTOM_RIGHT]
            .iter()
            .position(|c| {
                let peak = *p.iter().max().unwrap();
                peak > 40
                    && (0..3).all(|k| {
                        if c[k] == 0 {
                            p[k] == 0
                        } else {
                            p[k].abs_diff(peak) <= 1
                        }
                    })
            });
        if let Some(q) = q {
            out[q].0 += 1;
            out[q].1 += x;
            out[q].2 += y;
        }
    }
    out.map(|(n, x, y)| (n, x / n.max(1) as f32, y / n.max(1) as f32))
}

#[test]
fn a_parts_own_image_is_drawn_the_right_way_up_from_gltf_and_obj() {
    let dir = tempfile::tempdir().unwrap();
    write_fixtures(dir.path());
    let lib = Library::load(&[dir.path()]).unwrap();
    let tex = Arc::new(TextureSet::builtin().unwrap());
    let cam = camera(64, 48);
    let poses = poses();
    let world = |name: &str| Arc::new(World::build(lib.get(name).unwrap(), &tex));
    let oracle = |w: &Arc<World>| draw(&mut RayCaster::new(cam, tex.clone()), w, &poses);
    let glb = world("pic_glb");
    assert_eq!(glb.images.len(), 1);
    let on_image = glb.triangles.iter().filter(|t| t.image.is_some()).count();
    assert_eq!(on_image, 2, "the picture's two triangles, not the room's");
    let reference = oracle(&glb);
    for (f, pose) in reference.iter().zip(&poses) {
        let [tl, tr, bl, br] = quadrants(f);
        for (n, _, _) in [tl, tr, bl, br] {
            assert!(n > 30, "{:?}", [tl, tr, bl, br]);
        }
        // Above below (rows run downwards); left of right from the front, mirrored behind.
        assert!(tl.2 < bl.2 && tr.2 < br.2, "{:?}", [tl, tr, bl, br]);
        let front = pose.pos.x < X;
        assert_eq!(tl.1 < tr.1 && bl.1 < br.1, front, "{:?}", [tl, tr, bl, br]);
    }
    for name in ["pic_gltf", "pic_obj"] {
        let w = world(name);
        assert_eq!(w.images, glb.images, "{name}");
        for (a, b) in oracle(&w).iter().zip(&reference) {
            let m = mismatch(&a.rgb, &b.rgb, 1);
            assert!(m < 0.005, "{name}: {:.2}% of pixels differ", m * 100.0);
        }
    }
    // The other renderers: the oracle's pictures but at triangle edges and texel borders.
    let columns = draw(&mut CpuRenderer::new(cam, tex.clone()), &glb, &poses);
    for (a, b) in columns.iter().zip(&reference) {
        let m = mismatch(&a.rgb, &b.rgb, 2);
        assert!(m < 0.03, "mesh columns: {:.2}% of pixels differ", m * 100.0);
    }
    if std::env::var_os("NAVRL_SKIP_GPU").is_some() {
        eprintln!("NAVRL_SKIP_GPU set: skipping wgpu");
        return;
    }
    let mut gpu = GpuRenderer::new(cam, tex.clone())
        .expect("no wgpu adapter: install mesa-vulkan-drivers, or set NAVRL_SKIP_GPU=1");
    // A scene without images first, so the picture's is not the array's first layer.
    draw(&mut gpu, &world("pic_off"), &poses);
    let obj = world("pic_obj");
    for w in [&glb, &obj] {
        for (a, b) in draw(&mut gpu, w, &poses).iter().zip(&reference) {
            let m = mismatch(&a.rgb, &b.rgb, 2);
            assert!(m < 0.04, "wgpu: {:.2}% of pixels differ", m * 100.0);
        }
    }
}

#[test]
fn images_off_or_a_named_family_draw_pool_textures() {
    let dir = tempfile::tempdir().unwrap();
    write_fixtures(dir.path());
    let named = env_file(
        "pic_brick",
        "[[mesh]]\nfile = \"pic.glb\"\npart_textures = { picture = \"brick\" }",
        START,
    );
    std::fs::write(dir.path().join("pic_brick.toml"), named).unwrap();
    let lib = Library::load(&[dir.path()]).unwrap();
    let tex = Arc::new(TextureSet::builtin().unwrap());
    let cam = camera(64, 48);
    for name in ["pic_off", "pic_brick"] {
        let w = Arc::new(World::build(lib.get(name).unwrap(), &tex));
        assert!(w.images.is_empty(), "{name}");
        assert!(w.triangles.iter().all(|t| t.image.is_none()), "{name}");
        let f = draw(&mut RayCaster::new(cam, tex.clone()), &w, &poses());
        assert!(
            quadrants(&f[0]).iter().all(|q| q.0 < 5),
            "{name}: {:?}",
            quadrants(&f[0])
        );
    }
    let brick = World::build(lib.get("pic_brick").unwrap(), &tex);
    let all: Vec<u32> = tex.pool.iter().chain(&tex.unseen).copied().collect();
    let picture = &brick.triangles[brick.triangles.len() - 1];
    assert!(tex.family_layers(&all, "brick").contains(&picture.layer));
}

/// The picture's files, with `edit` applied to them, loaded: the error.
fn load_error(edit: impl Fn(&Path)) -> String {
    let dir = tempfile::tempdir().unwrap();
    let envs = dir.path().join("envs");
    std::fs::create_dir(&envs).unwrap();
    std::fs::write(dir.path().join("secret.png"), picture_png()).unwrap();
    write_fixtures(&envs);
    for name in ["pic_glb", "pic_off"] {
        std::fs::remove_file(envs.join(format!("{name}.toml"))).unwrap();
    }
    edit(&envs);
    match Library::load(&[&envs]) {
        Ok(_) => panic!("loaded"),
        Err(e) => format!("{e:#}"),
    }
}

#[test]
fn bad_images_and_texture_coordinates_are_refused_with_the_file_and_the_cause() {
    let mtl = |map: &'static str| {
        move |d: &Path| {
            let text = std::fs::read_to_string(d.join("pic.mtl")).unwrap();
            let text = text.replace("map_Kd -bm 1.0 picture.png", &format!("map_Kd {map}"));
            std::fs::write(d.join("pic.mtl"), text).unwrap();
        }
    };
    let gltf_edit = |edit: fn(&mut serde_json::Value)| {
        move |d: &Path| {
            let mut v: serde_json::Value =
                serde_json::from_slice(&std::fs::read(d.join("pic.gltf")).unwrap()).unwrap();
            edit(&mut v);
            std::fs::write(d.join("pic.gltf"), serde_json::to_vec(&v).unwrap()).unwrap();
        }
    };
    type Edit = Box<dyn Fn(&Path)>;
    let cases: Vec<(Edit, &[&str])> = vec![
        (Box::new(mtl("gone.png")), &["gone.png", "cannot read"]),
        (
            Box::new(mtl("../secret.png")),
            &["pic.obj", "leaves the folder"],
        ),
        (
            Box::new(|d: &Path| std::fs::write(d.join("picture.png"), b"GIF89a...").unwrap()),
            &[
                "pic.gltf",
                "image 0 (picture.png)",
                "Gif images",
                "navrl reads PNG and JPEG",
            ],
        ),
        (
            Box::new(gltf_edit(|v| {
                v["images"][0]["uri"] = "http://x/a.png".into()
            })),
            &["pic.gltf", "points to the network"],
        ),
        (
            Box::new(gltf_edit(|v| {
                v["meshes"][0]["primitives"][1]["attributes"]
                    .as_object_mut()
                    .unwrap()
                    .remove("TEXCOORD_0");
            })),
            &[
                "pic.gltf",
                "\"picture\"",
                "texture coordinates for 0 of its 6 vertices",
            ],
        ),
        (
            Box::new(gltf_edit(|v| {
                v["images"][0] = serde_json::json!({ "bufferView": 0 });
            })),
            &["pic.gltf", "image 0", "PNG or JPEG"],
        ),
    ];
    for (edit, want) in cases {
        let e = load_error(edit);
        for w in want {
            assert!(e.contains(w), "want {w:?} in: {e}");
        }
    }
}
