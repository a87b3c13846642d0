//! What a drone sees, in the shapes outside callers take it: the planar depth on the
//! observation's grid, and the last view of an episode that just ended (Gymnasium's "final
//! observation", which the learning loop never needs because the environment resets a crashed
//! drone at once).

use crate::render::Frame;

use super::sensor::resample_nearest;

/// Planar depth of `frame` in metres on the `input` grid: the frame's own when the renderer
/// drew at that size, else sampled at the grid's pixel centres (what the reward reads).
pub fn depth_on_grid(frame: &Frame, input: (u32, u32), out: &mut Vec<f32>) {
    if (frame.width, frame.height) == input {
        out.clear();
        out.extend_from_slice(&frame.depth);
    } else {
        resample_nearest(&frame.depth, (frame.width, frame.height), input, out);
    }
}

/// The last view of an episode: the observation as the drone's sensor showed it, and the
/// depth on the observation's grid.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FinalView {
    pub observation: Vec<u8>,
    pub depth: Vec<f32>,
}
