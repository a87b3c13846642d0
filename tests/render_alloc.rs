//! The column renderer allocates nothing once warm: a step of a K-drone env renders its batch
//! into the frames it already holds, with the scratch each thread already has. Its own test
//! binary, so the allocation count sees this test alone.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

use navrl::config::Config;
use navrl::render::{Camera, ColumnRenderer, Frame, Renderer, ViewRenderer};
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

#[test]
fn a_warm_column_renderer_allocates_nothing() {
    let mut cfg = Config::load("tiny", &[]).unwrap();
    cfg.camera.width = 64;
    cfg.camera.height = 48;
    let tex = Arc::new(TextureSet::builtin().unwrap());
    let lib = Library::load(&[] as &[&str]).unwrap();
    let spec = lib.get("condo").unwrap();
    let mut r = ColumnRenderer::new(Camera::from_config(&cfg.camera), tex.clone());
    let scene = r.add_scene(Arc::new(World::build(spec, &tex))).unwrap();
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
    assert_eq!(made, 0, "10 warm renders allocated {made} times");
    assert_eq!(single[0], out[0]);
}
