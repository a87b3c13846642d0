//! The CPU renderers (the column renderer of boxes, the mesh column renderer) allocate nothing
//! once warm: a step of a K-drone env renders its batch
//! into the frames it already holds, with the scratch each thread already has. Its own test
//! binary, so the allocation count sees this test alone.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use navrl::config::Config;
use navrl::render::{Camera, ColumnRenderer, Frame, MeshColumns, Renderer, ViewRenderer};
use navrl::sim::{DronePose, Library, TextureSet, Vec3, World};

struct Counting;

static ALLOCATIONS: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        ALLOCATIONS.fetch_add(1, Ordering::Relaxed);
        // SAFETY: forwarded unchanged to the system allocator.
        unsafe { System.alloc(layout) }
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: `ptr` came from `alloc` above, i.e. from the system allocator.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// One test for both renderers: the allocation counter is the process's, so two tests running
/// side by side would count each other's.
#[test]
fn warm_cpu_renderers_allocate_nothing() {
    let mut cfg = Config::load("tiny", &[]).unwrap();
    cfg.camera.width = 64;
    cfg.camera.height = 48;
    let cam = Camera::from_config(&cfg.camera);
    let tex = Arc::new(TextureSet::builtin().unwrap());
    let lib = Library::load(&[] as &[&str]).unwrap();
    let column = ColumnRenderer::new(cam, tex.clone());
    warm_renders_allocate_nothing(column, lib.get("condo").unwrap(), &tex);
    let mesh = MeshColumns::new(cam, tex.clone());
    warm_renders_allocate_nothing(mesh, lib.get("apartment").unwrap(), &tex);
}

fn warm_renders_allocate_nothing(
    mut r: impl Renderer + ViewRenderer,
    spec: &navrl::sim::EnvSpec,
    tex: &TextureSet,
) {
    let scene = r.add_scene(Arc::new(World::build(spec, tex))).unwrap();
    let s = &spec.starts[0];
    // Enough views for the batch to spread over the cores (`render::PARALLEL_PIXELS`).
    let poses: Vec<DronePose> = (0..24)
        .map(|k| DronePose {
            pos: Vec3::new(s.x, s.y, 1.2),
            yaw: s.yaw_deg.to_radians() + k as f32 * 0.4,
        })
        .collect();
    assert!(navrl::render::worth_parallel(poses.len(), 64 * 48));
    let mut out = vec![];
    let cold = ALLOCATIONS.load(Ordering::Relaxed);
    r.render(scene, &poses, &mut out).unwrap();
    let cold = ALLOCATIONS.load(Ordering::Relaxed) - cold;
    assert!(
        cold >= poses.len() * 2,
        "the first render made its frames: {cold} allocations"
    );
    // Warm: frames, rayon's threads and every thread's scratch (whichever thread takes a view
    // draws it) come into being here.
    rayon::broadcast(|_| {
        let mut frame = Frame::default();
        r.draw(scene, &poses[0], &mut frame).unwrap();
    });
    for _ in 0..3 {
        r.render(scene, &poses, &mut out).unwrap();
        r.render(scene, &poses[..1], &mut out[..1].to_vec())
            .unwrap();
    }
    let mut single = vec![out[0].clone()];
    let before = ALLOCATIONS.load(Ordering::Relaxed);
    for _ in 0..5 {
        r.render(scene, &poses, &mut out).unwrap();
        r.render(scene, &poses[..1], &mut single).unwrap();
    }
    let made = ALLOCATIONS.load(Ordering::Relaxed) - before;
    assert_eq!(
        made, 0,
        "{}: 10 warm renders allocated {made} times",
        spec.name
    );
    assert_eq!(single[0], out[0]);
}
