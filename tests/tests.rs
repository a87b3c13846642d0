//! navrl's integration tests in one binary (one link, not one per area), a module per area,
//! as ripgrep lays its tests out. `fuzz` and `render_alloc` stay binaries of their own: each
//! counts allocations through a global allocator of its own.

mod common;

mod architecture;
mod claims;
mod disk_full;
mod fly;
mod job_graph;
mod kernels;
mod kill;
mod learning;
mod mesh;
mod mesh_materials;
mod onnx;
mod phase_loop;
mod pipeline;
mod render;
mod sim;
mod tello;
mod tensorboard;
