//! Mesh worlds: glTF and OBJ fixtures written by the tests themselves (a box room with a round
//! pillar and a slanted wall; a round room with a pillar), loaded, flown into, drawn (with the
//! built-in mesh worlds) by the mesh column renderer and wgpu against the oracle, a box world flown and drawn again as a mesh, and every
//! kind of bad mesh input refused with the file and the cause.

use std::path::Path;
use std::sync::Arc;

use crate::common::mesh::{camera, depth_agreement, draw, drone, env_file, views};
use crate::common::mismatch;
use navrl::config::Config;
use navrl::env::SimEnvBuilder;
use navrl::render::{ColumnRenderer, CpuRenderer, GpuRenderer, RayCaster, Renderer};
use navrl::sim::mesh::shapes::{cuboid, cylinder, quad, Soup};
use navrl::sim::mesh::write::{gltf, obj, NamedPart};
use navrl::sim::{Collision, DronePose, Library, TextureSet, Vec3, World};

const PILLAR_R: f32 = 0.5;
const SEGMENTS: usize = 48;
/// The slanted wall leans from x = 7 at the floor to x = 6 at the 3 m ceiling.
const SLANT: (f32, f32) = (7.0, 6.0);

/// An 8 x 6 x 3 m room (OBJ, +z up) with a round pillar at (3, 3) and a wall leaning in at x 6-7.
fn pillar_room(dir: &Path) {
    let mut walls = Soup::new();
    cuboid(&mut walls, Vec3::ZERO, Vec3::new(8.0, 6.0, 3.0), true);
    let mut pillar = Soup::new();
    cylinder(&mut pillar, (3.0, 3.0), PILLAR_R, 0.0, 3.0, SEGMENTS, false);
    let mut slant = Soup::new();
    let (x0, x1) = SLANT;
    // Seen from the room (-x side), counter-clockwise.
    quad(
        &mut slant,
        Vec3::new(x0, 6.0, 0.0),
        Vec3::new(x0, 0.0, 0.0),
        Vec3::new(x1, 0.0, 3.0),
        Vec3::new(x1, 6.0, 3.0),
    );
    let parts = [
        NamedPart::new("walls", &walls, [0.8; 3]),
        NamedPart::new("pillar", &pillar, [0.5; 3]),
        NamedPart::new("slant", &slant, [0.3; 3]),
    ];
    std::fs::write(dir.join("pillar_room.obj"), obj(&parts)).unwrap();
    let mesh = "[[mesh]]\nfile = \"pillar_room.obj\"\nup = \"z\"";
    let start = "[[start]]\nx = 1.5\ny = 1.5\nyaw_deg = 0.0";
    std::fs::write(
        dir.join("pillar_room.toml"),
        env_file("pillar_room", mesh, start),
    )
    .unwrap();
}

/// A round room of radius 4 about the origin (binary glTF, +y up) with a pillar at (1.5, 0).
fn round_room(dir: &Path) {
    let mut wall = Soup::new();
    cylinder(&mut wall, (0.0, 0.0), 4.0, 0.0, 3.0, 64, true);
    // Floor and ceiling, facing into the room.
    let c = |x: f32, y: f32, z: f32| Vec3::new(x, y, z);
    quad(
        &mut wall,
        c(-4.0, -4.0, 0.0),
        c(4.0, -4.0, 0.0),
        c(4.0, 4.0, 0.0),
        c(-4.0, 4.0, 0.0),
    );
    quad(
        &mut wall,
        c(-4.0, 4.0, 3.0),
        c(4.0, 4.0, 3.0),
        c(4.0, -4.0, 3.0),
        c(-4.0, -4.0, 3.0),
    );
    let mut pillar = Soup::new();
    cylinder(&mut pillar, (1.5, 0.0), 0.4, 0.0, 3.0, 32, false);
    let parts = [
        NamedPart::new("wall", &wall, [0.8; 3]),
        NamedPart::new("pillar", &pillar, [0.5; 3]),
    ];
    std::fs::write(dir.join("round_room.glb"), gltf(&parts, true)).unwrap();
    std::fs::write(dir.join("round_room.gltf"), gltf(&parts, false)).unwrap();
    let start = "[[start]]\nx = -2.0\ny = 0.0\nyaw_deg = 0.0";
    for (name, file) in [
        ("round_room", "round_room.glb"),
        ("round_text", "round_room.gltf"),
    ] {
        let mesh = format!("[[mesh]]\nfile = \"{file}\"\nup = \"y\"\ntexture = \"brick\"");
        std::fs::write(
            dir.join(format!("{name}.toml")),
            env_file(name, &mesh, start),
        )
        .unwrap();
    }
}

fn fixtures() -> (tempfile::TempDir, Library) {
    let dir = tempfile::tempdir().unwrap();
    pillar_room(dir.path());
    round_room(dir.path());
    let lib = Library::load(&[dir.path()]).unwrap();
    (dir, lib)
}

fn tiny(dir: &Path) -> Config {
    let mut cfg = Config::load("tiny", &[]).unwrap();
    cfg.library.env_dirs = vec![dir.to_path_buf()];
    cfg
}

#[test]
fn obj_and_gltf_worlds_load_with_their_triangles_and_extent() {
    let (_dir, lib) = fixtures();
    let tex = TextureSet::builtin().unwrap();
    let room = World::build(lib.get("pillar_room").unwrap(), &tex);
    assert_eq!(room.triangles.len(), 12 + 4 * SEGMENTS + 2);
    assert_eq!((room.origin, room.size), ((0.0, 0.0), (8.0, 6.0)));
    let round = World::build(lib.get("round_room").unwrap(), &tex);
    let text = World::build(lib.get("round_text").unwrap(), &tex);
    assert_eq!(round.triangles.len(), 2 * 64 + 4 + 4 * 32);
    // The binary and the text glTF hold the same scene.
    assert_eq!(round.triangles, text.triangles);
    // +y up: the walls stand from z = 0 to 3, and the room is centred on the origin.
    let zs = round.triangles.iter().flat_map(|t| t.v.map(|v| v.z));
    assert!(zs.clone().all(|z| (0.0..=3.0).contains(&z)));
    assert!((round.origin.0 + 4.0).abs() < 1e-3 && (round.size.0 - 8.0).abs() < 1e-2);
    // Every triangle of the texture = "brick" entry is brick.
    assert!(round
        .triangles
        .iter()
        .all(|t| tex.names[t.layer as usize].starts_with("brick-")));
}

#[test]
fn start_poses_are_drawn_inside_and_clear_of_every_triangle() {
    let (dir, lib) = fixtures();
    let cfg = tiny(dir.path());
    let mut env = SimEnvBuilder::new(&cfg, &lib, &["round_room"])
        .unwrap()
        .build()
        .unwrap();
    let poses = env.sample_free_poses(40, 11, &[]).unwrap();
    let again = env.sample_free_poses(40, 11, &[]).unwrap();
    assert_eq!(poses, again, "a seed fixes the poses");
    for p in &poses {
        let (x, y) = (p.pos.x, p.pos.y);
        // Inside the round wall (not in the corners of its bounding square), clear of the pillar.
        assert!(
            (x * x + y * y).sqrt() < 4.0 - 0.15,
            "{p:?} outside the room"
        );
        let d = ((x - 1.5).powi(2) + y * y).sqrt();
        assert!(d > 0.4 + 0.15, "{p:?} in the pillar");
        assert!(env.world().encloses(p.pos));
    }
    // Cells inside the solid pillar are enclosed by its walls but hit their back faces.
    assert!(!env.world().encloses(Vec3::new(1.5, 0.0, 1.2)));
    assert!(
        !env.world().encloses(Vec3::new(-3.9, -3.9, 1.2)),
        "a corner outside the wall"
    );
}

#[test]
fn the_drone_stops_where_the_pillar_and_the_slanted_wall_are() {
    let (_dir, lib) = fixtures();
    let tex = TextureSet::builtin().unwrap();
    let world = World::build(lib.get("pillar_room").unwrap(), &tex);
    let d = drone();
    // Towards the pillar's axis along +x: contact where the sphere meets the polygon's face.
    let from = DronePose {
        pos: Vec3::new(1.0, 3.0, 1.2),
        yaw: 0.0,
    };
    let out = d.step(&world, from, 0.0, Vec3::new(3.0, 0.0, 0.0));
    assert_eq!(out.collision, Some(Collision::Contact));
    // A vertex of the polygon lies on the ray, at the full radius; the skin keeps 5 mm.
    let gap = 3.0 - out.pose.pos.x - PILLAR_R - d.radius;
    assert!((0.0..0.01).contains(&gap), "gap {gap}");
    // Towards the slanted wall at 1.2 m: it stands at x = 7 - 1.2 / 3 there.
    let from = DronePose {
        pos: Vec3::new(5.0, 1.0, 1.2),
        yaw: 0.0,
    };
    let out = d.step(&world, from, 0.0, Vec3::new(2.5, 0.0, 0.0));
    assert_eq!(out.collision, Some(Collision::Contact));
    // Distance from the plane through (7, y, 0) with normal (-3, 0, -1)/sqrt(10).
    let p = out.pose.pos;
    let (x0, x1) = SLANT;
    let n = Vec3::new(-3.0, 0.0, -(x0 - x1)).normalize();
    let dist = (p - Vec3::new(x0, 0.0, 0.0)).dot(n);
    assert!((dist - d.radius).abs() < 0.01, "{dist}");
    // Not through the floor either: a straight drop ends on it.
    let out = d.step(&world, from, 0.0, Vec3::new(0.0, 0.0, -3.0));
    assert_eq!(out.collision, Some(Collision::Contact));
    assert!((out.pose.pos.z - d.radius).abs() < 0.01);
}

/// The fixtures, by the views around a point, and the built-in mesh worlds, by their start
/// poses turned four ways.
fn scenes(lib: &Library, tex: &TextureSet) -> Vec<(&'static str, Arc<World>, Vec<DronePose>)> {
    let mut out = vec![];
    for (name, around) in [("pillar_room", (1.6, 1.6)), ("round_room", (-1.5, 0.5))] {
        let world = Arc::new(World::build(lib.get(name).unwrap(), tex));
        let poses = views(&world, around);
        out.push((name, world, poses));
    }
    for name in ["atrium", "ramp_hall", "apartment"] {
        let spec = lib.get(name).unwrap();
        let poses = spec
            .starts
            .iter()
            .flat_map(|s| {
                (0..4).map(|k| DronePose {
                    pos: Vec3::new(s.x, s.y, 1.2),
                    yaw: s.yaw_deg.to_radians() + k as f32 * std::f32::consts::FRAC_PI_2,
                })
            })
            .collect();
        out.push((name, Arc::new(World::build(spec, tex)), poses));
    }
    out
}

#[test]
fn the_mesh_column_renderer_draws_the_oracles_pictures() {
    let (_dir, lib) = fixtures();
    let tex = Arc::new(TextureSet::builtin().unwrap());
    let cam = camera(64, 48);
    for (name, world, poses) in scenes(&lib, &tex) {
        let b = draw(&mut RayCaster::new(cam, tex.clone()), &world, &poses);
        let c = draw(&mut CpuRenderer::new(cam, tex.clone()), &world, &poses);
        for (b, c) in b.iter().zip(&c) {
            // The column renderer cuts triangles by column planes: other floats, the same
            // picture but at edges.
            assert!(
                depth_agreement(c, b) > 0.99,
                "{name}: {}",
                depth_agreement(c, b)
            );
            assert!(mismatch(&c.rgb, &b.rgb, 2) < 0.03, "{name}");
        }
    }
}

#[test]
fn wgpu_draws_the_oracles_pictures_of_meshes() {
    if std::env::var_os("NAVRL_SKIP_GPU").is_some() {
        crate::common::skip("NAVRL_SKIP_GPU is set");
        return;
    }
    let (_dir, lib) = fixtures();
    let tex = Arc::new(TextureSet::builtin().unwrap());
    let cam = camera(96, 72);
    let mut gpu = GpuRenderer::new(cam, tex.clone())
        .expect("no wgpu adapter: install mesa-vulkan-drivers, or set NAVRL_SKIP_GPU=1");
    for (name, world, poses) in scenes(&lib, &tex) {
        let g = draw(&mut gpu, &world, &poses);
        let c = draw(&mut RayCaster::new(cam, tex.clone()), &world, &poses);
        for (g, c) in g.iter().zip(&c) {
            // Rasterised against ray cast: triangle edges and texel borders may differ.
            let m = mismatch(&g.rgb, &c.rgb, 2);
            assert!(m < 0.04, "{name}: {:.1}% of pixels differ", m * 100.0);
            let share = depth_agreement(g, c);
            assert!(
                share > 0.97,
                "{name}: {:.1}% of depths within 1%",
                share * 100.0
            );
        }
    }
}

/// The built-in box world `name` exported by `export-mesh`, with the env file it writes beside.
fn as_mesh_world(dir: &Path, name: &str) -> (String, usize) {
    let cfg = Config::load("tiny", &[]).unwrap();
    let e = navrl::pipeline::sim_tools::export_mesh(&cfg, name, &dir.join(format!("{name}.glb")))
        .unwrap();
    assert!(e.triangles > 12 && e.textures >= 3, "{name}");
    assert_eq!(e.env_file, dir.join(format!("{name}.toml")));
    (e.env_name, e.textures)
}

/// `export-mesh` over every built-in world, loaded back as a mesh world: the same depth and
/// colour images (but at edges: its textures come back as the mesh's own images, at the texture
/// coordinates it wrote) and the same crashes for a fixed action sequence.
#[test]
fn every_box_world_exported_and_loaded_as_a_mesh_is_seen_and_flown_as_the_boxes() {
    let dir = tempfile::tempdir().unwrap();
    let tex = Arc::new(TextureSet::builtin().unwrap());
    let builtin = Library::load(&[] as &[&str]).unwrap();
    let names: Vec<String> = builtin
        .envs
        .iter()
        .filter(|e| e.meshes.is_empty())
        .map(|e| e.name.clone())
        .collect();
    assert_eq!(names.len(), 11);
    let (meshes, exported): (Vec<String>, std::collections::HashMap<&str, usize>) = names
        .iter()
        .map(|n| {
            let (mesh, textures) = as_mesh_world(dir.path(), n);
            (mesh, (n.as_str(), textures))
        })
        .unzip();
    let lib = Library::load(&[dir.path()]).unwrap();
    for (name, mesh_name) in names.iter().zip(&meshes) {
        let name = name.as_str();
        let boxes = Arc::new(World::build(lib.get(name).unwrap(), &tex));
        let mesh = Arc::new(World::build(lib.get(mesh_name).unwrap(), &tex));
        assert_eq!((mesh.origin, mesh.size), ((0.0, 0.0), boxes.size));
        let spec = lib.get(name).unwrap();
        let poses: Vec<DronePose> = spec
            .starts
            .iter()
            .flat_map(|s| {
                (0..4).map(move |k| DronePose {
                    pos: Vec3::new(s.x, s.y, 1.2),
                    yaw: s.yaw_deg.to_radians() + k as f32 * 1.3,
                })
            })
            .collect();
        let cam = camera(64, 48);
        let a = draw(&mut ColumnRenderer::new(cam, tex.clone()), &boxes, &poses);
        let b = draw(&mut CpuRenderer::new(cam, tex.clone()), &mesh, &poses);
        // The exported textures come back as the mesh's own images, so the colours agree too.
        assert_eq!(mesh.images.len(), exported[name], "{name}");
        assert!(mesh.triangles.iter().all(|t| t.image.is_some()), "{name}");
        for (a, b) in a.iter().zip(&b) {
            let share = depth_agreement(a, b);
            assert!(
                share > 0.99,
                "{name}: {:.2}% of depths agree",
                share * 100.0
            );
            let m = mismatch(&a.rgb, &b.rgb, 2);
            assert!(m < 0.01, "{name}: {:.2}% of pixels differ", m * 100.0);
        }
        // A fixed action sequence: the same crashes at the same places.
        let d = drone();
        for start in &poses {
            let (mut p, mut q) = (*start, *start);
            for k in 0..40 {
                let yaw = start.yaw + (k % 7) as f32 * 0.4;
                let delta = Vec3::new(yaw.cos(), yaw.sin(), 0.0) * 0.6;
                let (oa, ob) = (d.step(&boxes, p, yaw, delta), d.step(&mesh, q, yaw, delta));
                assert_eq!(oa.collision, ob.collision, "{name} step {k} from {start:?}");
                assert!(
                    (oa.pose.pos - ob.pose.pos).length() < 2e-3,
                    "{name} step {k}"
                );
                if oa.collision.is_some() {
                    break;
                }
                (p, q) = (oa.pose, ob.pose);
            }
        }
    }
}

/// Writes `files` and an env file naming `mesh_file` into a fresh folder and loads it.
fn load_error(files: &[(&str, &[u8])], mesh_file: &str, max_triangles: usize) -> String {
    let dir = tempfile::tempdir().unwrap();
    let sub = dir.path().join("envs");
    std::fs::create_dir(&sub).unwrap();
    std::fs::write(dir.path().join("secret.bin"), [0u8; 64]).unwrap();
    for (name, bytes) in files {
        std::fs::write(sub.join(name), bytes).unwrap();
    }
    let mesh = format!("[[mesh]]\nfile = \"{mesh_file}\"");
    let start = "[[start]]\nx = 0.5\ny = 0.5\nyaw_deg = 0.0";
    std::fs::write(sub.join("bad.toml"), env_file("bad", &mesh, start)).unwrap();
    match Library::load_within(&[&sub], max_triangles) {
        Ok(_) => panic!("{mesh_file} loaded"),
        Err(e) => format!("{e:#}"),
    }
}

fn room_gltf() -> serde_json::Value {
    let mut tris = Soup::new();
    cuboid(&mut tris, Vec3::ZERO, Vec3::new(4.0, 4.0, 3.0), true);
    let part = NamedPart::new("room", &tris, [0.5; 3]);
    serde_json::from_slice(&gltf(&[part], false)).unwrap()
}

fn edited(edit: impl Fn(&mut serde_json::Value)) -> Vec<u8> {
    let mut v = room_gltf();
    edit(&mut v);
    serde_json::to_vec(&v).unwrap()
}

#[test]
fn bad_mesh_input_is_refused_with_the_file_and_the_cause() {
    let cases: Vec<(&str, Vec<u8>, &str)> = vec![
        ("missing.obj", vec![], "missing.obj: cannot read"),
        (
            "draco.gltf",
            edited(|v| v["extensionsRequired"] = serde_json::json!(["KHR_draco_mesh_compression"])),
            "Draco mesh compression",
        ),
        (
            "meshopt.gltf",
            edited(|v| v["extensionsRequired"] = serde_json::json!(["EXT_meshopt_compression"])),
            "meshopt compression",
        ),
        (
            "sparse.gltf",
            edited(|v| {
                v["accessors"][0]["sparse"] = serde_json::json!({"count": 1,
                    "indices": {"bufferView": 0, "componentType": 5125},
                    "values": {"bufferView": 0}})
            }),
            "sparse accessors",
        ),
        (
            "skin.gltf",
            edited(|v| {
                v["skins"] = serde_json::json!([{"joints": [0]}]);
            }),
            "skins",
        ),
        (
            "morph.gltf",
            edited(|v| {
                v["meshes"][0]["primitives"][0]["targets"] = serde_json::json!([{"POSITION": 0}])
            }),
            "morph targets",
        ),
        (
            "outside.gltf",
            edited(|v| v["buffers"][0]["uri"] = serde_json::json!("../secret.bin")),
            "leaves the folder",
        ),
        (
            "network.gltf",
            edited(|v| v["buffers"][0]["uri"] = serde_json::json!("https://example.com/a.bin")),
            "points to the network",
        ),
        (
            "nobuffer.gltf",
            edited(|v| v["buffers"][0]["uri"] = serde_json::json!("room.bin")),
            "room.bin: cannot read",
        ),
        (
            "short.gltf",
            edited(|v| v["accessors"][0]["count"] = serde_json::json!(100_000)),
            "reads past its buffer view",
        ),
        (
            "nan.obj",
            b"v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n".to_vec(),
            "vertex 2 is not finite",
        ),
        (
            "junk.glb",
            b"glTF\x02\0\0\0garbage".to_vec(),
            "not a valid glTF file",
        ),
        (
            "room.fbx",
            b"whatever".to_vec(),
            "navrl reads .gltf, .glb and .obj",
        ),
        (
            "far.obj",
            b"v 0 0 0\nv 1 0 0\nv 0 1e6 1\nf 1 2 3\n".to_vec(),
            "vertex 2 lies at",
        ),
        (
            "wall.obj",
            b"v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3\nf 1 3 4\n".to_vec(),
            "span no area in plan",
        ),
        (
            "flat.obj",
            b"v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\nf 1 1 2\n".to_vec(),
            "no triangle left (2 degenerate",
        ),
    ];
    for (file, bytes, want) in &cases {
        let files: Vec<(&str, &[u8])> = if file.starts_with("missing") {
            vec![]
        } else {
            vec![(file, bytes)]
        };
        let e = load_error(&files, file, 1_000_000);
        assert!(e.contains(file) && e.contains(want), "{file}: {e}");
    }
    // Too many triangles for the budget: both counts are named.
    let room = serde_json::to_vec(&room_gltf()).unwrap();
    let e = load_error(&[("room.gltf", &room)], "room.gltf", 10);
    assert!(
        e.contains("12 triangles exceed the limit of 10") && e.contains("max_mesh_triangles"),
        "{e}"
    );
}

#[test]
fn degenerate_triangles_are_dropped_and_counted() {
    let dir = tempfile::tempdir().unwrap();
    let mut tris = Soup::new();
    cuboid(&mut tris, Vec3::ZERO, Vec3::new(4.0, 4.0, 3.0), true);
    let mut text = obj(&[NamedPart::new("room", &tris, [0.5; 3])]);
    // A repeated vertex and a collinear one.
    text.push_str("v 1 1 1\nv 2 2 2\nv 3 3 3\nf 37 37 38\nf 37 38 39\n");
    std::fs::write(dir.path().join("room.obj"), text).unwrap();
    let start = "[[start]]\nx = 2.0\ny = 2.0\nyaw_deg = 0.0";
    std::fs::write(
        dir.path().join("room.toml"),
        env_file("room", "[[mesh]]\nfile = \"room.obj\"\nup = \"z\"", start),
    )
    .unwrap();
    let lib = Library::load(&[dir.path()]).unwrap();
    let spec = lib.get("room").unwrap();
    assert_eq!(spec.meshes[0].dropped, 2);
    assert_eq!(spec.meshes[0].triangles.len(), 12);
}

#[test]
fn a_scene_without_free_space_inside_says_so() {
    let dir = tempfile::tempdir().unwrap();
    // A floor and one wall: nothing encloses a point, so no start can be drawn.
    let mut tris = Soup::new();
    cuboid(&mut tris, Vec3::ZERO, Vec3::new(4.0, 0.2, 3.0), false);
    let part = NamedPart::new("wall", &tris, [0.5; 3]);
    std::fs::write(dir.path().join("open.obj"), obj(&[part])).unwrap();
    let start = "[[start]]\nx = 1.0\ny = 0.1\nz = 2.9\nyaw_deg = 0.0";
    let text = env_file("open", "[[mesh]]\nfile = \"open.obj\"\nup = \"z\"", start);
    std::fs::write(dir.path().join("open.toml"), text).unwrap();
    let lib = Library::load(&[dir.path()]).unwrap();
    let cfg = tiny(dir.path());
    let mut env = SimEnvBuilder::new(&cfg, &lib, &["open"])
        .unwrap()
        .build()
        .unwrap();
    let e = env.sample_free_poses(5, 1, &[]).unwrap_err();
    assert!(format!("{e:#}").contains("open has no free cell"), "{e:#}");
}

#[test]
fn render_and_drive_work_in_a_mesh_world() {
    let (dir, _lib) = fixtures();
    let cfg = tiny(dir.path());
    let out = dir.path().join("out");
    let (files, renderer) =
        navrl::pipeline::sim_tools::render_start(&cfg, "round_room", 0, &out).unwrap();
    assert_eq!(files.len(), 3);
    assert!(files.iter().all(|f| f.metadata().unwrap().len() > 100));
    assert!(renderer.contains("mesh column"), "{renderer}");
    // The grid's centre, straight on from (-2, 0) towards +x: the pillar at 1.5, or with the
    // angle noise the round wall, ends the flight.
    let forward = (cfg.actions.grid * cfg.actions.grid / 2) as usize;
    let gif = out.join("drive.gif");
    let r = navrl::pipeline::sim_tools::drive(&cfg, "round_room", 0, &[forward; 60], Some(&gif))
        .unwrap();
    assert!(
        r.crash.is_some(),
        "{:?} m in {} steps",
        r.distance_m,
        r.steps
    );
    assert!(r.distance_m > 0.5 && r.distance_m < 6.0, "{}", r.distance_m);
    assert!(gif.metadata().unwrap().len() > 1000);
}

/// A material's colour multiplies its part's texels in every renderer, and `part_textures`
/// gives each named part its family; a part it names that the file lacks is an error.
#[test]
fn material_colours_and_part_textures_are_drawn() {
    let dir = tempfile::tempdir().unwrap();
    let c = Vec3::new;
    let mut wall = Soup::new();
    cylinder(&mut wall, (0.0, 0.0), 4.0, 0.0, 3.0, 64, true);
    let (a, b, d, e) = (
        c(-4.0, -4.0, 0.0),
        c(4.0, -4.0, 0.0),
        c(4.0, 4.0, 0.0),
        c(-4.0, 4.0, 0.0),
    );
    let up = Vec3::new(0.0, 0.0, 3.0);
    quad(&mut wall, a, b, d, e);
    quad(&mut wall, e + up, d + up, b + up, a + up);
    let mut pillar = Soup::new();
    cylinder(&mut pillar, (1.5, 0.0), 0.6, 0.0, 3.0, 32, false);
    let tints = [[1.0, 0.5, 0.25], [0.25, 0.5, 1.0]];
    for (name, colours) in [("tinted", tints), ("plain", [[1.0; 3]; 2])] {
        let parts = [
            NamedPart::new("wall", &wall, colours[0]),
            NamedPart::new("pillar", &pillar, colours[1]),
        ];
        std::fs::write(dir.path().join(format!("{name}.glb")), gltf(&parts, true)).unwrap();
        let mesh = format!(
            "[[mesh]]\nfile = \"{name}.glb\"\npart_textures = {{ wall = \"tiles\", pillar = \"brick\" }}"
        );
        let start = "[[start]]\nx = -2.0\ny = 0.0\nyaw_deg = 0.0";
        std::fs::write(
            dir.path().join(format!("{name}.toml")),
            env_file(name, &mesh, start),
        )
        .unwrap();
    }
    let lib = Library::load(&[dir.path()]).unwrap();
    let tex = Arc::new(TextureSet::builtin().unwrap());
    let all: Vec<u32> = tex.pool.iter().chain(&tex.unseen).copied().collect();
    let [tinted, plain] =
        ["tinted", "plain"].map(|n| Arc::new(World::build(lib.get(n).unwrap(), &tex)));
    for (k, t) in tinted.triangles.iter().enumerate() {
        let (family, tint) = if k < wall.len() {
            ("tiles", tints[0])
        } else {
            ("brick", tints[1])
        };
        assert!(tex.family_layers(&all, family).contains(&t.layer), "{k}");
        assert_eq!(t.tint, tint, "{k}");
        assert_eq!(t.layer, plain.triangles[k].layer, "{k}");
    }
    let poses = views(&tinted, (-1.5, 0.0));
    let renderers: [Box<dyn Renderer>; 2] = [
        Box::new(CpuRenderer::new(camera(48, 48), tex.clone())),
        Box::new(RayCaster::new(camera(48, 48), tex.clone())),
    ];
    for mut r in renderers {
        let a = draw(r.as_mut(), &tinted, &poses);
        let b = draw(r.as_mut(), &plain, &poses);
        // Pixels of each part: the tinted picture is the plain one times the part's colour,
        // to within rounding.
        let mut seen = [0; 2];
        for (fa, fb) in a.iter().zip(&b) {
            for (pa, pb) in fa.rgb.chunks(3).zip(fb.rgb.chunks(3)) {
                let is =
                    |t: [f32; 3]| (0..3).all(|k| (pb[k] as f32 * t[k] - pa[k] as f32).abs() <= 1.0);
                let part = tints.iter().position(|t| is(*t));
                assert!(
                    part.is_some(),
                    "{}: {pa:?} is {pb:?} tinted by neither",
                    r.name()
                );
                if pb.iter().any(|&x| x > 24) {
                    seen[part.unwrap()] += 1;
                }
            }
        }
        assert!(seen.iter().all(|&n| n > 500), "{}: {seen:?}", r.name());
    }
    // A part named that the file does not have.
    let text = std::fs::read_to_string(dir.path().join("plain.toml"))
        .unwrap()
        .replace("pillar = \"brick\"", "column = \"brick\"");
    std::fs::write(dir.path().join("plain.toml"), text).unwrap();
    let e = format!("{:#}", Library::load(&[dir.path()]).unwrap_err());
    assert!(
        e.contains("plain.glb") && e.contains("\"column\"") && e.contains("wall, pillar"),
        "{e}"
    );
}

/// `record` flies a policy through a built-in mesh world and writes its GIF.
#[test]
fn a_flight_is_recorded_in_the_apartment() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = Config::load("tiny", &[]).unwrap();
    let spec = cfg.net_spec().unwrap();
    let device = navrl::model::device_for(cfg.model.backend).unwrap();
    let m = navrl::model::AlexNetDuel::init(&spec, cfg.seed, &device);
    let gif = dir.path().join("apartment.gif");
    let (metres, steps) =
        navrl::picture::record_flight(&cfg, "apartment", &m, 1, 40, &gif).unwrap();
    assert!(
        (1..=40).contains(&steps) && metres >= 0.0,
        "{steps} {metres}"
    );
    assert!(gif.metadata().unwrap().len() > 1000);
}

/// A room `size` (m) seen from inside, without its ceiling if `open`, and a round pillar at
/// its middle, written as `NAME.glb` beside an env file of `name`, `role`, the `[[mesh]]`, one
/// `[[start]]` and `extra` keys.
fn scan(dir: &Path, name: &str, size: Vec3, open: bool, extra: &str) {
    let mut room = Soup::new();
    cuboid(&mut room, Vec3::ZERO, size, true);
    if open {
        room.retain(|t| t.iter().any(|v| v.z < size.z));
    }
    let mut pillar = Soup::new();
    cylinder(
        &mut pillar,
        (size.x / 2.0, size.y / 2.0),
        0.3,
        0.0,
        size.z,
        24,
        false,
    );
    let parts = [
        NamedPart::new("room", &room, [0.8; 3]),
        NamedPart::new("pillar", &pillar, [0.5; 3]),
    ];
    std::fs::write(dir.join(format!("{name}.glb")), gltf(&parts, true)).unwrap();
    let text = format!(
        "name = \"{name}\"\nrole = \"test\"\n{extra}\n[[mesh]]\nfile = \"{name}.glb\"\n\n[[start]]\nx = 1.0\ny = 1.0\nyaw_deg = 0.0\n"
    );
    std::fs::write(dir.join(format!("{name}.toml")), text).unwrap();
}

/// A scan's env file needs only a name, a role, a `[[mesh]]` and a start: the cell size, the
/// texture seed, the light and the height have defaults (the height the mesh's top), and
/// the world loads, is drawn as the oracle draws it, and gives start poses.
#[test]
fn a_scan_needs_only_a_name_a_role_a_mesh_and_a_start() {
    let dir = tempfile::tempdir().unwrap();
    scan(dir.path(), "my_scan", Vec3::new(6.0, 4.0, 2.6), false, "");
    let lib = Library::load(&[dir.path()]).unwrap();
    let spec = lib.get("my_scan").unwrap();
    assert_eq!((spec.cell_m, spec.texture_seed), (0.5, 0));
    assert!((spec.height_m - 2.6).abs() < 1e-4, "{}", spec.height_m);
    assert_eq!(spec.light.sun, navrl::sim::Light::MESH_DEFAULT.sun);
    assert_eq!(
        (spec.origin, spec.cols(), spec.rows.len()),
        ((0.0, 0.0), 12, 8)
    );
    let tex = Arc::new(TextureSet::builtin().unwrap());
    let world = Arc::new(World::build(spec, &tex));
    assert!((world.height_m - 2.6).abs() < 1e-4);
    let poses = views(&world, (1.5, 1.2));
    let cam = camera(48, 36);
    let a = draw(&mut CpuRenderer::new(cam, tex.clone()), &world, &poses);
    let b = draw(&mut RayCaster::new(cam, tex.clone()), &world, &poses);
    for (a, b) in a.iter().zip(&b) {
        // Every pixel sees a wall, the floor or the ceiling of the closed room.
        assert!(
            a.depth.iter().all(|d| *d > 0.0 && *d < 8.0),
            "{:?}",
            a.depth
        );
        assert!(depth_agreement(a, b) > 0.99);
        assert!(mismatch(&a.rgb, &b.rgb, 2) < 0.03);
    }
    let cfg = tiny(dir.path());
    let starts = navrl::eval::msf_starts(&cfg, &lib, "my_scan", 6).unwrap();
    assert_eq!(starts.len(), 6);
    // Above the mesh's top the drone is out of bounds, as under a ceiling it would hit.
    let d = drone();
    let up = d.step(&world, starts[0], 0.0, Vec3::new(0.0, 0.0, 3.0));
    assert!(up.collision.is_some(), "{up:?}");
}

/// An open scene (a courtyard: walls and a floor, no ceiling) has no cell that rays keep as
/// inside, so no start pose can be drawn; the error names what to try, with the keys spelled
/// as the env file and the config take them, and the first of them works.
#[test]
fn an_open_scene_without_start_poses_names_the_keys_to_try() {
    let dir = tempfile::tempdir().unwrap();
    let size = Vec3::new(8.0, 6.0, 3.0);
    scan(dir.path(), "courtyard", size, true, "");
    let lib = Library::load(&[dir.path()]).unwrap();
    let cfg = tiny(dir.path());
    let e = format!(
        "{:#}",
        navrl::eval::msf_starts(&cfg, &lib, "courtyard", 5).unwrap_err()
    );
    for key in [
        "courtyard",
        "inside = \"rays\"",
        "inside = \"map\"",
        "start_region = { min = [x, y], max = [x, y] }",
        "[[mesh]] offset",
        "drone.altitude_m",
        "has no free cell",
    ] {
        assert!(e.contains(key), "{key:?} is not in: {e}");
    }
    // As advised: every free cell, then only those of a region.
    scan(dir.path(), "courtyard", size, true, "inside = \"map\"");
    let lib = Library::load(&[dir.path()]).unwrap();
    let starts = navrl::eval::msf_starts(&cfg, &lib, "courtyard", 5).unwrap();
    assert_eq!(starts.len(), 5);
    let region = "inside = \"map\"\nstart_region = { min = [0.0, 0.0], max = [3.0, 6.0] }";
    scan(dir.path(), "courtyard", size, true, region);
    let lib = Library::load(&[dir.path()]).unwrap();
    let starts = navrl::eval::msf_starts(&cfg, &lib, "courtyard", 8).unwrap();
    // The listed start, then drawn ones in the region.
    assert!(starts[1..].iter().all(|p| p.pos.x <= 3.0), "{starts:?}");
    // A region over no free cell is refused by file and key.
    let far = "inside = \"map\"\nstart_region = { min = [20.0, 20.0], max = [30.0, 30.0] }";
    scan(dir.path(), "courtyard", size, true, far);
    let e = format!("{:#}", Library::load(&[dir.path()]).unwrap_err());
    assert!(
        e.contains("courtyard.toml") && e.contains("start_region") && e.contains("no free cell"),
        "{e}"
    );
}

/// Set in the child process of `no_window_system_error_where_xdg_runtime_dir_is_unset`.
const HEADLESS_CHILD: &str = "NAVRL_TEST_HEADLESS_CHILD";

/// The child's half: what `navrl.Sim` does first (the cpu preset's `camera.renderer = "auto"`,
/// which probes the wgpu adapter), then a wgpu renderer on the adapter where there is one.
#[test]
#[ignore = "the child process that no_window_system_error_where_xdg_runtime_dir_is_unset starts"]
fn headless_child_makes_an_env_and_a_wgpu_renderer() {
    if std::env::var_os(HEADLESS_CHILD).is_none() {
        crate::common::skip("started by hand, not as the headless child: nothing to check");
        return;
    }
    let cfg = Config::load("cpu", &[]).unwrap();
    let lib = Library::load(&[] as &[&str]).unwrap();
    let env = SimEnvBuilder::new(&cfg, &lib, &["condo"])
        .unwrap()
        .build()
        .unwrap();
    println!("renderer: {}", env.renderer_name());
    match navrl::render::find_adapter() {
        Ok(a) => {
            let info = a.get_info();
            println!("adapter: {} ({:?})", info.name, info.backend);
            let tex = Arc::new(TextureSet::builtin().unwrap());
            let gpu = GpuRenderer::on_adapter(a, camera(32, 24), tex).unwrap();
            println!("drew with: {}", gpu.name());
        }
        Err(e) => println!("no adapter: {e}"),
    }
}

/// Where XDG_RUNTIME_DIR is unset (most servers and containers), making an env or a wgpu
/// renderer prints no error: nothing is wrong there, navrl draws off-screen.
#[test]
fn no_window_system_error_where_xdg_runtime_dir_is_unset() {
    let out = std::process::Command::new(std::env::current_exe().unwrap())
        .args([
            "--exact",
            &crate::common::test_name(
                module_path!(),
                "headless_child_makes_an_env_and_a_wgpu_renderer",
            ),
            "--ignored",
            "--nocapture",
            "--test-threads",
            "1",
        ])
        .env(HEADLESS_CHILD, "1")
        .env_remove("XDG_RUNTIME_DIR")
        .env_remove("WAYLAND_DISPLAY")
        .env_remove("DISPLAY")
        .output()
        .unwrap();
    let (stdout, stderr) = crate::common::succeeded(out);
    assert!(
        stdout.contains("renderer: "),
        "the child ran nothing: {stdout}"
    );
    if !stdout.contains("(Vulkan)") {
        // Mesa's device-select layer, the message's source, sits in Vulkan's loader.
        crate::common::skip(
            "no Vulkan adapter (install mesa-vulkan-drivers): its part is unchecked",
        );
    }
    let noisy: Vec<&str> = stderr
        .lines()
        .filter(|l| l.contains("XDG_RUNTIME_DIR") || l.to_lowercase().contains("error"))
        .collect();
    assert!(noisy.is_empty(), "{noisy:?}\n{stdout}");
}
