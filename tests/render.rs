//! The three renderers draw the same pictures: wgpu and the column renderer against the ray
//! caster (the oracle), and `auto` picks the column renderer on a software adapter.

use std::sync::Arc;

use crate::common::mesh::{camera, depth_agreement};
use crate::common::mismatch;
use navrl::render::{
    find_adapter, is_software, Choice, ColumnRenderer, GpuRenderer, RayCaster, Renderer,
    RendererKind,
};
use navrl::sim::{Drone, DronePose, Library, TextureSet, Vec3, World};

#[test]
fn gpu_and_ray_caster_images_agree() {
    if std::env::var_os("NAVRL_SKIP_GPU").is_some() {
        crate::common::skip("NAVRL_SKIP_GPU is set");
        return;
    }
    let cam = camera(96, 72);
    let tex = Arc::new(TextureSet::builtin().unwrap());
    let mut gpu = GpuRenderer::new(cam, tex.clone())
        .expect("no wgpu adapter: install mesa-vulkan-drivers, or set NAVRL_SKIP_GPU=1");
    let mut cpu = RayCaster::new(cam, tex.clone());
    let lib = Library::load(&[] as &[&str]).unwrap();
    for name in ["condo", "techno", "updown"] {
        let world = Arc::new(World::build(lib.get(name).unwrap(), &tex));
        let (sg, sc) = (
            gpu.add_scene(world.clone()).unwrap(),
            cpu.add_scene(world.clone()).unwrap(),
        );
        let spec = lib.get(name).unwrap();
        let poses: Vec<DronePose> = spec
            .starts
            .iter()
            .map(|s| DronePose {
                pos: Vec3::new(s.x, s.y, 1.2),
                yaw: s.yaw_deg.to_radians() + 0.3,
            })
            .collect();
        let (mut fg, mut fc) = (vec![], vec![]);
        gpu.render(sg, &poses, &mut fg).unwrap();
        cpu.render(sc, &poses, &mut fc).unwrap();
        for (g, c) in fg.iter().zip(&fc) {
            // Colours: the same texel and shading; edges and texel borders may differ.
            let m = mismatch(&g.rgb, &c.rgb, 2);
            assert!(m < 0.03, "{name}: {:.1}% of pixels differ", m * 100.0);
            let share = depth_agreement(g, c);
            assert!(
                share > 0.97,
                "{name}: only {:.1}% of depths within 1%",
                share * 100.0
            );
        }
    }
}

/// Poses over a world: each start at three heights and four headings, and free-cell poses
/// close to walls and furniture (where the column renderer's walk ends early or sees tops).
fn poses_over(world: &World, starts: &[DronePose]) -> Vec<DronePose> {
    let drone = Drone {
        radius: 0.1,
        stuck_m: 0.01,
    };
    let mut poses = vec![];
    for s in starts {
        for z in [0.35, 1.2, world.height_m - 0.35] {
            for dyaw in [0.0f32, 0.7, 2.1, -1.3] {
                let pos = Vec3::new(s.pos.x, s.pos.y, z);
                if !drone.overlaps(world, pos) {
                    poses.push(DronePose {
                        pos,
                        yaw: s.yaw + dyaw,
                    });
                }
            }
        }
    }
    // A lattice over the plan: poses inside boxes are skipped, the rest look every way.
    let (w, h) = world.size;
    for k in 0..40 {
        let pos = Vec3::new(
            0.3 + (k as f32 * 0.618_034).fract() * (w - 0.6),
            0.3 + (k as f32 * 0.414_214).fract() * (h - 0.6),
            0.3 + (k as f32 * 0.732_051).fract() * (world.height_m - 0.6),
        );
        if !drone.overlaps(world, pos) {
            poses.push(DronePose {
                pos,
                yaw: k as f32 * 0.9,
            });
        }
    }
    poses
}

#[test]
fn column_renderer_draws_the_ray_casters_pictures_in_every_world() {
    let tex = Arc::new(TextureSet::builtin().unwrap());
    let lib = Library::load(&[] as &[&str]).unwrap();
    // An odd height puts a row exactly on the horizon (slope 0); a wide one stretches columns.
    for (w, h) in [(64, 64), (61, 47), (120, 40)] {
        let cam = camera(w, h);
        let mut column = ColumnRenderer::new(cam, tex.clone());
        let mut oracle = RayCaster::new(cam, tex.clone());
        // The mesh worlds are MeshColumns' (tests/mesh.rs checks it against the oracle).
        for spec in lib.envs.iter().filter(|s| s.meshes.is_empty()) {
            let world = Arc::new(World::build(spec, &tex));
            let sc = column.add_scene(world.clone()).unwrap();
            let so = oracle.add_scene(world.clone()).unwrap();
            let starts: Vec<DronePose> = spec
                .starts
                .iter()
                .map(|s| DronePose {
                    pos: Vec3::new(s.x, s.y, 1.2),
                    yaw: s.yaw_deg.to_radians(),
                })
                .collect();
            let poses = poses_over(&world, &starts);
            let (mut fc, mut fo) = (vec![], vec![]);
            // Batches render on every core; frame k must not depend on its neighbours.
            column.render(sc, &poses, &mut fc).unwrap();
            oracle.render(so, &poses, &mut fo).unwrap();
            // The same slab tests on the same floats: the same bits, not just close.
            for (k, (c, o)) in fc.iter().zip(&fo).enumerate() {
                let m = mismatch(&c.rgb, &o.rgb, 0);
                let d = c.depth.iter().zip(&o.depth).filter(|(x, y)| x != y).count();
                assert!(
                    m == 0.0 && d == 0,
                    "{w}x{h} {} pose {k} {:?}: {:.2}% of colours and {d} depths differ",
                    spec.name,
                    poses[k],
                    m * 100.0
                );
            }
            assert!(
                poses.len() > 20,
                "{}: only {} poses",
                spec.name,
                poses.len()
            );
            let mut single = vec![];
            column.render(sc, &poses[..1], &mut single).unwrap();
            assert_eq!(single[0], fc[0], "{}: a batch changed a frame", spec.name);
            // The fallbacks draw the same pictures as the widest path the CPU has, a whole
            // batch at a time: the cap reaches the views drawn on the pool's threads.
            let mut under_cap = vec![];
            for cap in [
                navrl_kernels::simd::Level::Scalar,
                navrl_kernels::simd::Level::Avx2,
            ] {
                navrl_kernels::simd::capped(cap, || column.render(sc, &poses, &mut under_cap))
                    .unwrap();
                for (k, frame) in under_cap.iter().enumerate() {
                    assert!(
                        *frame == fc[k],
                        "{w}x{h} {} pose {k}: the {cap:?} path drew another picture",
                        spec.name
                    );
                }
            }
        }
    }
}

#[test]
fn auto_draws_on_the_cpu_when_the_adapter_is_a_software_one() {
    let choice = Choice::new(RendererKind::Auto).unwrap();
    match find_adapter() {
        Ok(a) if !is_software(&a.get_info()) => {
            assert_eq!(choice.kind, RendererKind::Gpu, "{}", choice.why)
        }
        Ok(a) => {
            assert_eq!(choice.kind, RendererKind::Cpu, "{}", choice.why);
            assert!(choice.why.contains(&a.get_info().name), "{}", choice.why);
        }
        Err(_) => assert_eq!(choice.kind, RendererKind::Cpu, "{}", choice.why),
    }
    let tex = Arc::new(TextureSet::builtin().unwrap());
    let r = Choice::new(RendererKind::Auto)
        .unwrap()
        .build(camera(32, 32), tex)
        .unwrap();
    assert_eq!(
        r.name().contains("column"),
        choice.kind == RendererKind::Cpu
    );
}
