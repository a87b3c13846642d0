//! What a drone sees, in the shapes outside callers take it: the planar depth on the
//! observation's grid, and the last view of an episode that just ended (Gymnasium's "final
//! observation", which the learning loop never needs because the environment resets a crashed
//! drone at once).

use crate::render::Frame;

use super::sensor::append_nearest;

/// Planar depth of `frame` in metres on the `input` grid: the frame's own when the renderer
/// drew at that size, else sampled at the grid's pixel centres (what the reward reads).
pub fn depth_on_grid(frame: &Frame, input: (u32, u32), out: &mut Vec<f32>) {
    out.clear();
    append_depth_on_grid(frame, input, out);
}

/// [`depth_on_grid`] appended to `out` (a batch of drones' depth, gathered in one pass).
pub fn append_depth_on_grid(frame: &Frame, input: (u32, u32), out: &mut Vec<f32>) {
    if (frame.width, frame.height) == input {
        out.extend_from_slice(&frame.depth);
    } else {
        append_nearest(&frame.depth, (frame.width, frame.height), input, out);
    }
}

/// The last view of an episode: the observation as the drone's sensor showed it, and the
/// depth on the observation's grid.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FinalView {
    pub observation: Vec<u8>,
    pub depth: Vec<f32>,
}
