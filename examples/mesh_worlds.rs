//! Writes the simulator benchmark's mesh worlds into a folder: `hall20k` (20,172 triangles)
//! and `hall200k` (199,692), for `sim_rate` and the MiniWorld peer, and `hall1m` (998,412),
//! the load benchmark's.
//!
//! `cargo run --release --example mesh_worlds -- DIR`

use navrl::sim::mesh::generate::{pillar_hall, BENCH_HALLS, LOAD_HALL};

fn main() -> anyhow::Result<()> {
    let dir = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "target/mesh-worlds".into());
    for hall in BENCH_HALLS.iter().chain([&LOAD_HALL]) {
        println!(
            "{}",
            pillar_hall(std::path::Path::new(&dir), hall)?.display()
        );
    }
    Ok(())
}
