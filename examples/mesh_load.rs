//! A mesh world's load, stage by stage: read and place (the env file parsed, its meshes read
//! and placed), the world built (boxes merged, parry's collider and its BVH over the
//! triangles) and the CPU renderer's scene binned (`add_scene`). `benches/sim.rs`'s
//! `mesh_load` times the whole; this says where the time goes.
//!
//! `cargo run --release --example mesh_load -- ENV_FILE [ROUNDS]` (write the halls with the
//! `mesh_worlds` example). Prints one line of medians over the rounds (default 5):
//! `read_place_s=... build_s=... bin_s=... total_s=... triangles=...`. A first load faults its
//! memory in page by page, later rounds reuse the heap's: `ROUNDS=1`, run a few times, gives
//! what opening a world costs.

use std::sync::Arc;
use std::time::Instant;

use anyhow::Context;
use navrl::config::Config;
use navrl::render::make_renderer;
use navrl::sim::mesh::DEFAULT_MAX_TRIANGLES;
use navrl::sim::{parse_env, TextureSet, World};

fn main() -> anyhow::Result<()> {
    // As `navrl`'s main does: large blocks from the heap, kept when freed.
    navrl::model::keep_large_blocks();
    let args: Vec<String> = std::env::args().skip(1).collect();
    let file = args.first().context("usage: mesh_load ENV_FILE [ROUNDS]")?;
    let rounds: usize = match args.get(1) {
        Some(r) => r.parse().context("ROUNDS")?,
        None => 5,
    };
    let cfg = Config::load(
        "paper",
        &["camera.width=64".into(), "camera.height=64".into()],
    )?;
    let textures = Arc::new(TextureSet::builtin()?);
    let text = std::fs::read_to_string(file).with_context(|| format!("reading {file}"))?;
    let mut stages: [Vec<f64>; 4] = Default::default();
    let mut triangles = 0;
    for _ in 0..rounds {
        let t0 = Instant::now();
        let mut spec = parse_env(file, &text)?;
        spec.attach_meshes(std::path::Path::new(file), DEFAULT_MAX_TRIANGLES)?;
        let t1 = Instant::now();
        let world = Arc::new(World::build(&spec, &textures));
        triangles = world.triangles.len();
        let t2 = Instant::now();
        let mut renderer = make_renderer(&cfg.camera, textures.clone())?;
        renderer.add_scene(world)?;
        let t3 = Instant::now();
        for (s, (a, b)) in stages
            .iter_mut()
            .zip([(t0, t1), (t1, t2), (t2, t3), (t0, t3)])
        {
            s.push((b - a).as_secs_f64());
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let [a, b, c, d] = stages.each_mut().map(median);
    println!(
        "read_place_s={a:.3} build_s={b:.3} bin_s={c:.3} total_s={d:.3} triangles={triangles}"
    );
    Ok(())
}
