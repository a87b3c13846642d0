//! What a mesh part's material and vertices bring. Its own base-colour image: a picture of four
//! coloured quadrants hung in a room, as glTF (the image in the binary buffer, or a PNG file
//! beside it) and as OBJ + MTL (`map_Kd`, with OBJ's upward v), drawn the right way up by the
//! oracle, the mesh column renderer and wgpu; `images = false` and `part_textures` draw pool
//! textures instead; bad images or texture coordinates refused with the file and the cause.
//! Its vertex normals: a faceted pillar lit as the round one it stands for.

use std::path::Path;
use std::sync::Arc;

use crate::common::mesh::{camera, draw, env_file, LIGHT};
use crate::common::mismatch;
use navrl::render::{Camera, CpuRenderer, Frame, GpuRenderer, RayCaster, Renderer};
use navrl::sim::mesh::shapes::{cuboid, cylinder, quad, Soup};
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
            normals: None,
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
        agrees(name, &oracle(&w), &reference, 1, 0.005);
    }
    // The other renderers: the oracle's pictures but at triangle edges and texel borders.
    let columns = draw(&mut CpuRenderer::new(cam, tex.clone()), &glb, &poses);
    agrees("mesh columns", &columns, &reference, 2, 0.03);
    let Some(mut gpu) = wgpu(cam, &tex) else {
        return;
    };
    // A scene without images first, so the picture's is not the array's first layer.
    draw(&mut gpu, &world("pic_off"), &poses);
    let obj = world("pic_obj");
    for w in [&glb, &obj] {
        agrees("wgpu", &draw(&mut gpu, w, &poses), &reference, 2, 0.04);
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
    // With images off, an image is not even read: a broken one does not refuse the file.
    std::fs::write(dir.path().join("picture.png"), b"not a picture").unwrap();
    for name in ["pic_gltf", "pic_obj"] {
        let text = std::fs::read_to_string(dir.path().join(format!("{name}.toml"))).unwrap();
        let text = text.replace("[[mesh]]\n", "[[mesh]]\nimages = false\n");
        std::fs::write(dir.path().join(format!("{name}.toml")), text).unwrap();
    }
    let lib = Library::load(&[dir.path()]).unwrap();
    for name in ["pic_gltf", "pic_obj"] {
        assert!(
            World::build(lib.get(name).unwrap(), &tex).images.is_empty(),
            "{name}"
        );
    }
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

/// That every frame of `frames` shows `reference`'s picture but in fewer than `share` of its
/// pixels (a channel off by more than `tol`).
fn agrees(what: &str, frames: &[Frame], reference: &[Frame], tol: u8, share: f32) {
    for (a, b) in frames.iter().zip(reference) {
        let m = mismatch(&a.rgb, &b.rgb, tol);
        assert!(m < share, "{what}: {:.2}% of pixels differ", m * 100.0);
    }
}

/// wgpu on this machine's adapter, unless `NAVRL_SKIP_GPU` is set; in the child of
/// `images_and_vertex_normals_draw_alike_on_wgpus_gl_backend`, its GL adapter or none.
fn wgpu(cam: Camera, tex: &Arc<TextureSet>) -> Option<GpuRenderer> {
    if std::env::var_os("NAVRL_SKIP_GPU").is_some() {
        crate::common::skip("NAVRL_SKIP_GPU is set: wgpu's part");
        return None;
    }
    if std::env::var_os(GL_CHILD).is_some() {
        return match GpuRenderer::new(cam, tex.clone()) {
            Ok(gpu) if gpu.name().contains("(Gl)") => Some(gpu),
            Ok(gpu) => {
                crate::common::skip(&format!("{NO_GL}: wgpu chose {}", gpu.name()));
                None
            }
            Err(e) => {
                crate::common::skip(&format!("{NO_GL}: {e}"));
                None
            }
        };
    }
    let gpu = GpuRenderer::new(cam, tex.clone())
        .expect("no wgpu adapter: install mesa-vulkan-drivers, or set NAVRL_SKIP_GPU=1");
    Some(gpu)
}

/// The pillar of the shading test: 12 flat sides about (3, 2), radius 0.6.
const PILLAR: (f32, f32, f32) = (3.0, 2.0, 0.6);
const GREY: u8 = 200;

/// A room with a 12-sided pillar in one uniform grey (a 1 x 1 image), as `smooth_glb` (with
/// `NORMAL`s: round ones on its sides), `smooth_obj` (the same as `vn`s) and `flat_glb`
/// (without normals).
fn write_pillar_fixtures(dir: &Path) {
    let mut room = Soup::new();
    cuboid(&mut room, Vec3::ZERO, Vec3::new(6.0, 4.0, 3.0), true);
    let mut pillar = Soup::new();
    cylinder(
        &mut pillar,
        (PILLAR.0, PILLAR.1),
        PILLAR.2,
        0.0,
        3.0,
        12,
        false,
    );
    let normals: Vec<Vec3> = pillar
        .iter()
        .flat_map(|t| {
            let face = (t[1] - t[0]).cross(t[2] - t[0]).normalize();
            t.map(|v| {
                if face.z.abs() > 0.9 {
                    face
                } else {
                    Vec3::new(v.x - PILLAR.0, v.y - PILLAR.1, 0.0).normalize()
                }
            })
        })
        .collect();
    let mut png = std::io::Cursor::new(Vec::new());
    image::RgbaImage::from_pixel(1, 1, image::Rgba([GREY, GREY, GREY, 255]))
        .write_to(&mut png, image::ImageFormat::Png)
        .unwrap();
    let png = png.into_inner();
    let uvs = vec![[0.5f32; 2]; 3 * pillar.len()];
    std::fs::write(dir.join("grey.png"), &png).unwrap();
    for (file, smooth) in [("smooth.glb", true), ("flat.glb", false)] {
        let parts = [
            NamedPart::new("room", &room, [0.8; 3]),
            NamedPart {
                name: "pillar",
                triangles: &pillar,
                colour: [1.0; 3],
                texture: Some((&png, &uvs)),
                normals: smooth.then_some(&normals[..]),
            },
        ];
        std::fs::write(dir.join(file), gltf(&parts, true)).unwrap();
    }
    // The room first, as in the glTF files, so its parts draw the same pool textures.
    let mut obj = String::from("mtllib smooth.mtl\no room\nusemtl room\n");
    for (k, t) in room.iter().enumerate() {
        for p in t {
            obj += &format!("v {} {} {}\n", p.x, p.y, p.z);
        }
        let i = 1 + 3 * k;
        obj += &format!("f {i} {} {}\n", i + 1, i + 2);
    }
    obj += "o pillar\nusemtl pillar\n";
    for (p, n) in pillar.iter().flatten().zip(&normals) {
        obj += &format!(
            "v {} {} {}\nvn {} {} {}\nvt 0.5 0.5\n",
            p.x, p.y, p.z, n.x, n.y, n.z
        );
    }
    // Positions count on from the room's; normals and texture coordinates from 1.
    let base = 1 + 3 * room.len();
    for k in 0..pillar.len() {
        let (i, j) = (base + 3 * k, 1 + 3 * k);
        obj += &format!(
            "f {i}/{j}/{j} {}/{}/{} {}/{}/{}\n",
            i + 1,
            j + 1,
            j + 1,
            i + 2,
            j + 2,
            j + 2
        );
    }
    std::fs::write(dir.join("smooth.obj"), obj).unwrap();
    std::fs::write(
        dir.join("smooth.mtl"),
        "newmtl pillar\nKd 1 1 1\nmap_Kd grey.png\nnewmtl room\nKd 0.8 0.8 0.8\n",
    )
    .unwrap();
    for (name, mesh) in [
        ("smooth_glb", "file = \"smooth.glb\""),
        ("smooth_obj", "file = \"smooth.obj\"\nup = \"z\""),
        ("flat_glb", "file = \"flat.glb\""),
    ] {
        let text = env_file(name, &format!("[[mesh]]\n{mesh}"), START);
        std::fs::write(dir.join(format!("{name}.toml")), text).unwrap();
    }
}

/// Lambert with ambient under the tests' light (`LIGHT`: ambient 0.4, intensity 0.6, white).
fn lambert(n: Vec3) -> f32 {
    assert!(LIGHT.contains("ambient = 0.4") && LIGHT.contains("sun = [0.3, 0.2, 1.0]"));
    let sun = Vec3::new(0.3, 0.2, 1.0).normalize();
    0.4 + 0.6 * n.dot(sun).max(0.0)
}

#[test]
fn vertex_normals_light_a_faceted_pillar_as_a_round_one() {
    let dir = tempfile::tempdir().unwrap();
    write_pillar_fixtures(dir.path());
    let lib = Library::load(&[dir.path()]).unwrap();
    let tex = Arc::new(TextureSet::builtin().unwrap());
    let world = |name: &str| Arc::new(World::build(lib.get(name).unwrap(), &tex));
    let (smooth, flat) = (world("smooth_glb"), world("flat_glb"));
    let room_tris = 12;
    assert!(smooth.triangles[..room_tris]
        .iter()
        .all(|t| t.smooth.is_none()));
    assert!(smooth.triangles[room_tris..]
        .iter()
        .all(|t| t.smooth.is_some()));
    assert!(flat.triangles.iter().all(|t| t.smooth.is_none()));
    let cam = camera(96, 64);
    // Looking at the pillar from four sides, so its lit and its dark half are both seen.
    let poses: Vec<DronePose> = (0..4)
        .map(|k| {
            let a = k as f32 * std::f32::consts::FRAC_PI_2 + 0.3;
            DronePose {
                pos: Vec3::new(PILLAR.0 - 1.5 * a.cos(), PILLAR.1 - 1.5 * a.sin(), 1.5),
                yaw: a,
            }
        })
        .collect();
    let oracle = |w: &Arc<World>| draw(&mut RayCaster::new(cam, tex.clone()), w, &poses);
    let (a, b) = (oracle(&smooth), oracle(&flat));
    let (mut greys_smooth, mut greys_flat, mut pixels) = (vec![], vec![], 0);
    for ((fs, ff), pose) in a.iter().zip(&b).zip(&poses) {
        let (s, c) = pose.yaw.sin_cos();
        let (w, h) = (cam.width as usize, cam.height as usize);
        for i in 0..w * h {
            // Nearer than 1.5 m (the pillar's near side is 0.9 m away): the pillar.
            let t = fs.depth[i];
            if t > 1.5 {
                continue;
            }
            pixels += 1;
            let (px, py) = (i % w, i / w);
            let nx = 2.0 * (px as f32 + 0.5) / w as f32 - 1.0;
            let ny = 1.0 - 2.0 * (py as f32 + 0.5) / h as f32;
            let dir = Vec3::new(c, s, 0.0) * 1.0
                + Vec3::new(s, -c, 0.0) * (nx * cam.tan_h)
                + Vec3::Z * (ny * cam.tan_v);
            let p = pose.pos + dir * t;
            // Interpolated between two sides' round normals: the round normal at the point.
            let round = Vec3::new(p.x - PILLAR.0, p.y - PILLAR.1, 0.0).normalize();
            let want = (GREY as f32 / 255.0 * lambert(round) * 255.0).round();
            let got = fs.rgb[3 * i];
            assert!(
                (got as f32 - want).abs() <= 1.0,
                "pixel {i}: {got}, the round pillar's {want}"
            );
            greys_smooth.push(got);
            greys_flat.push(ff.rgb[3 * i]);
        }
    }
    assert!(pixels > 2000, "{pixels}");
    for g in [&mut greys_smooth, &mut greys_flat] {
        g.sort();
        g.dedup();
    }
    // Each flat side is one grey; the round one shades smoothly across them.
    assert!(greys_flat.len() <= 12, "{greys_flat:?}");
    assert!(greys_smooth.len() > 20, "{greys_smooth:?}");
    // export-mesh writes the normals back: the exported world is lit the same way.
    let mut cfg = navrl::config::Config::load("tiny", &[]).unwrap();
    cfg.library.env_dirs = vec![dir.path().to_path_buf()];
    let out = dir.path().join("exported.glb");
    navrl::pipeline::sim_tools::export_mesh(&cfg, "smooth_glb", &out).unwrap();
    let text = env_file("exported", "[[mesh]]\nfile = \"exported.glb\"", START);
    std::fs::write(dir.path().join("exported.toml"), text).unwrap();
    let lib = Library::load(&[dir.path()]).unwrap();
    let exported = Arc::new(World::build(lib.get("exported").unwrap(), &tex));
    assert_eq!(
        exported
            .triangles
            .iter()
            .filter(|t| t.smooth.is_some())
            .count(),
        smooth.triangles.len() - room_tris
    );
    // The OBJ's vn, the exported file, the mesh column renderer and wgpu light it the same way.
    agrees("exported", &oracle(&exported), &a, 1, 0.005);
    agrees("obj", &oracle(&world("smooth_obj")), &a, 1, 0.005);
    let columns = draw(&mut CpuRenderer::new(cam, tex.clone()), &smooth, &poses);
    agrees("mesh columns", &columns, &a, 2, 0.03);
    if let Some(mut gpu) = wgpu(cam, &tex) {
        agrees("wgpu", &draw(&mut gpu, &smooth, &poses), &a, 2, 0.04);
    }
}

/// Set in the child of `images_and_vertex_normals_draw_alike_on_wgpus_gl_backend`, which
/// hides every Vulkan driver from it.
const GL_CHILD: &str = "NAVRL_TEST_GL_CHILD";
const NO_GL: &str = "no GL adapter with Vulkan hidden";

/// On a machine without a Vulkan driver wgpu draws through GL, which took a one-layer image
/// array for a plain 2D texture and drew about half the pixels of these two tests wrong. They
/// run again in a child that sees no Vulkan driver.
#[test]
fn images_and_vertex_normals_draw_alike_on_wgpus_gl_backend() {
    if std::env::var_os("NAVRL_SKIP_GPU").is_some() {
        crate::common::skip("NAVRL_SKIP_GPU is set: wgpu's part");
        return;
    }
    let tests = [
        "a_parts_own_image_is_drawn_the_right_way_up_from_gltf_and_obj",
        "vertex_normals_light_a_faceted_pillar_as_a_round_one",
    ]
    .map(|t| crate::common::test_name(module_path!(), t));
    // The Vulkan loader reads its drivers from these when set (the second from loader 1.3.207).
    let none = "/nonexistent/navrl_no_icd.json";
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .arg("--exact")
        .args(&tests)
        .args(["--test-threads", "1"])
        .env(GL_CHILD, "1")
        .env("VK_ICD_FILENAMES", none)
        .env("VK_DRIVER_FILES", none)
        .output()
        .unwrap();
    let (stdout, stderr) = crate::common::succeeded(out);
    if stderr.contains(NO_GL) {
        crate::common::skip(&format!("{NO_GL}: wgpu's GL backend unchecked"));
        return;
    }
    assert!(stdout.contains("2 passed"), "the child ran: {stdout}");
}
