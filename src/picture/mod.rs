//! Pictures a person would rather look at than read: charts (bars, grouped bars, lines, panel
//! grids) and the GIF of a flight (frame, Q heat map, trajectory).

mod heat_map;
pub mod plot;
mod record;

pub use heat_map::heat_map;
pub use plot::{bar_chart, grouped_bar_chart, line_chart, panels};
pub use record::{action_grid, frame_and_q, png, record_flight};
