//! Run outputs on request (SPEC §9): CSV export and PNG figures in the
//! paper's layout.
//!
//! - [`write_csv`]: one CSV per rate group, `plant_1khz.csv` (plant truth,
//!   sensors and actuator, one row per 1 ms tick) and `controller_100hz.csv`
//!   (controller internals and the command it issued, one row per 10 ms).
//!   Columns are the signal schema's ([`hil_core::signals`]), named with their
//!   units (`vehicle_accel [m/s²]`); values are
//!   written with Rust's shortest round-trip formatting, so parsing a cell
//!   gives back the exact f64.
//! - [`plot_run`]: the paper's 2×2 response figure (figs. 14, 15, 19, 22):
//!   (a) vehicle acceleration, (b) clutch torque, (c) clutch wear (friction
//!   work), (d) clutch normal (clamp) force, every run overlaid in its own
//!   colour ("with vs without controller").
//! - [`plot_sweep`]: two panels against a swept parameter (fig. 20:
//!   acceleration overshoot and clutch work vs controller gain).
//! - [`plot_map`]: the pass/fail map of a tolerance boundary (`rig search
//!   --boundary`).
//!
//! - [`mdf4::write_mdf4`]: the recording as ASAM MDF 4 (`trace.mf4`), one
//!   channel group per process and rate (see [`mdf4`]).
//!
//! Figures use plotters' bitmap backend with ab_glyph text; the font is read
//! once at run time from the system (see [`ensure_font`]).

mod csv;
mod font;
mod map;
pub mod mdf4;
mod mdf4_rows;
mod mdf4_spool;
mod plot;
#[cfg(test)]
mod tests;

pub use csv::{controller_csv_header, plant_csv_header, write_csv, CONTROLLER_CSV, PLANT_CSV};
pub use font::{ensure_font, DEFAULT_FONT, FONT_ENV};
pub use map::{plot_map, MapCell, MAP_FIGURE_PX};
pub use plot::{event_time_s, plot_run, plot_sweep, PlotOptions, RUN_FIGURE_PX, SWEEP_FIGURE_PX};
