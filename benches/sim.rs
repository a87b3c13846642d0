//! Simulator throughput: views per second (RGB + depth at 227x227) for batches of 1 and 16,
//! env steps per second (physics + render + reward) for 1 and 16 drones, world load time; for
//! the column renderer ("cpu") beside wgpu ("gpu", lavapipe without a GPU), and the column
//! renderer at the cpu preset's 64x64 too. `cargo bench --bench sim`; views/s = batch / time
//! per iteration. `benches/vizdoom_peer.py` pins one core and runs ViZDoom beside it.
//!
//! Mesh rows (`mesh_`, see `bench_mesh`): the box condo beside the condo exported and loaded
//! back as triangles, the apartment and the generated pillar halls of 20k and 200k triangles,
//! env steps/s for one drone at 64 and 227 px with the CPU renderer, and each world's load.
//! One drone draws on one core; run under `taskset -c 1` to pin it.

use std::sync::Arc;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use navrl::config::Config;
use navrl::env::{Environment, SimEnvBuilder};
use navrl::pipeline::sim_tools::export_mesh;
use navrl::render::make_renderer;
use navrl::sim::mesh::generate::{pillar_hall, BENCH_HALLS, LOAD_HALL};
use navrl::sim::mesh::DEFAULT_MAX_TRIANGLES;
use navrl::sim::{parse_env, DronePose, Library, TextureSet, World};

fn cfg(renderer: &str, size: u32) -> Config {
    Config::load(
        "paper",
        &[
            format!("camera.renderer={renderer}"),
            format!("camera.width={size}"),
            format!("camera.height={size}"),
        ],
    )
    .expect("paper preset")
}

fn bench_render(c: &mut Criterion) {
    for renderer in ["cpu", "gpu"] {
        render_group(c, renderer);
    }
}

fn render_group(c: &mut Criterion, renderer: &str) {
    let cfg = cfg(renderer, 227);
    let lib = Library::load(&[] as &[&str]).unwrap();
    let tex = Arc::new(TextureSet::builtin().unwrap());
    let mut r = make_renderer(&cfg.camera, tex.clone()).expect("renderer");
    let spec = lib.get("condo").unwrap();
    let scene = r.add_scene(Arc::new(World::build(spec, &tex))).unwrap();
    let s = &spec.starts[0];
    let mut g = c.benchmark_group(format!("render_227_{renderer}"));
    for batch in [1usize, 16] {
        let poses: Vec<DronePose> = (0..batch)
            .map(|k| DronePose {
                pos: navrl::sim::Vec3::new(s.x, s.y, 1.2),
                yaw: s.yaw_deg.to_radians() + k as f32 * 0.05,
            })
            .collect();
        let mut out = vec![];
        g.throughput(Throughput::Elements(batch as u64));
        g.bench_function(format!("views_batch{batch}"), |b| {
            b.iter(|| r.render(scene, &poses, &mut out).unwrap())
        });
    }
    g.finish();
}

fn bench_env(c: &mut Criterion) {
    for (renderer, size) in [("cpu", 227), ("cpu", 64), ("gpu", 227)] {
        env_group(c, renderer, size);
    }
}

fn env_group(c: &mut Criterion, renderer: &str, size: u32) {
    let cfg = cfg(renderer, size);
    let lib = Library::load(&[] as &[&str]).unwrap();
    let mut g = c.benchmark_group(format!("env_step_{size}_{renderer}"));
    for k in [1usize, 16] {
        let mut env = SimEnvBuilder::new(&cfg, &lib, &["condo"])
            .unwrap()
            .agents(k)
            .build()
            .unwrap();
        let mut t = 0usize;
        g.throughput(Throughput::Elements(k as u64));
        g.bench_function(format!("drones{k}"), |b| {
            b.iter(|| {
                t += 1;
                let actions: Vec<usize> = (0..k).map(|i| (t * 7 + i * 3) % 25).collect();
                env.step(&actions).unwrap()
            })
        });
    }
    g.finish();
}

fn bench_load(c: &mut Criterion) {
    let lib = Library::load(&[] as &[&str]).unwrap();
    let tex = TextureSet::builtin().unwrap();
    c.bench_function("load_library_and_build_11_worlds", |b| {
        b.iter(|| {
            let lib2 = Library::load(&[] as &[&str]).unwrap();
            lib2.envs
                .iter()
                .map(|s| World::build(s, &tex).blocks.len())
                .sum::<usize>()
        })
    });
    c.bench_function("build_textures", |b| {
        b.iter(|| TextureSet::builtin().unwrap().layers.len())
    });
    let spec = lib.get("condo").unwrap();
    c.bench_function("build_world_condo", |b| {
        b.iter(|| World::build(spec, &tex).blocks.len())
    });
}

/// Mesh worlds beside the box condo, one drone each (`taskset -c 1` pins it to one core): the
/// condo's boxes (column renderer), the same condo exported by `export-mesh` and loaded back as
/// triangles, the apartment and the generated halls (mesh column renderer), at 64 and 227 px;
/// then each mesh world's load (files read, placed, collider built, plan grid binned), and a
/// hall of a million triangles'.
fn bench_mesh(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    for hall in BENCH_HALLS.iter().chain([&LOAD_HALL]) {
        pillar_hall(dir.path(), hall).unwrap();
    }
    let condo = export_mesh(&cfg("cpu", 64), "condo", &dir.path().join("condo_mesh.glb")).unwrap();
    let tex = Arc::new(TextureSet::builtin().unwrap());
    let worlds = [
        "condo",
        condo.env_name.as_str(),
        "apartment",
        "hall20k",
        "hall200k",
    ];
    for size in [64, 227] {
        let mut cfg = cfg("cpu", size);
        cfg.library.env_dirs = vec![dir.path().to_path_buf()];
        let lib = Library::from_config(&cfg.library).unwrap();
        let mut g = c.benchmark_group(format!("mesh_env_step_{size}_cpu"));
        g.throughput(Throughput::Elements(1));
        for name in worlds {
            let mut env = SimEnvBuilder::new(&cfg, &lib, &[name])
                .unwrap()
                .build()
                .unwrap();
            let mut t = 0usize;
            g.bench_function(name, |b| {
                b.iter(|| {
                    t += 1;
                    env.step(&[(t * 7) % 25]).unwrap()
                })
            });
        }
        g.finish();
    }
    let cfg = cfg("cpu", 64);
    let mut g = c.benchmark_group("mesh_load");
    g.sample_size(10);
    for name in [
        condo.env_name.as_str(),
        "hall20k",
        "hall200k",
        LOAD_HALL.name,
    ] {
        let file = dir.path().join(format!("{name}.toml"));
        let text = std::fs::read_to_string(&file).unwrap();
        g.bench_function(name, |b| {
            b.iter(|| {
                let mut spec = parse_env(&file.to_string_lossy(), &text).unwrap();
                spec.attach_meshes(&file, DEFAULT_MAX_TRIANGLES).unwrap();
                let world = Arc::new(World::build(&spec, &tex));
                let mut r = make_renderer(&cfg.camera, tex.clone()).unwrap();
                r.add_scene(world).unwrap()
            })
        });
    }
    g.finish();
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(20).measurement_time(std::time::Duration::from_secs(4));
    targets = bench_render, bench_env, bench_load, bench_mesh
}
criterion_main!(benches);
