//! `[expect]` and `[test]` in scenario files: parsed and validated before
//! anything runs, then checked against a finished run's `summary.json`.
//!
//! ```toml
//! [test]
//! mode = "lockstep"                        # realtime (default) | lockstep | inprocess
//! kill = "controller@6.05"                 # optional fault injection, as `rig run --kill`
//!
//! [expect]
//! outcome = "completed"                    # the default
//! faults = ["killed", "failsafe"]          # kinds that must occur; any other kind fails (default: none)
//! warnings = []                            # or allow_warnings = ["limit-cycle"] (default: not checked)
//! accel_p2p_first_mps2 = "< 0.2"           # a bare name is a metric: metrics.accel_p2p_first_mps2
//! "timing.plant.deadline_misses" = "<= 10" # any number in summary.json by dotted path
//! golden = { path = "golden/tip-in.rrd", rel_tol = 1e-9, abs_tol = 1e-9 }
//! ```
//!
//! Bounds: `< x`, `<= x`, `> x`, `>= x`, `== x`, `!= x`, `a..b` (inclusive),
//! `x +- tol` (or `x ± tol`), or a bare number (equality).
//!
//! One concern a file: [`tables`] (reading both tables of a scenario),
//! [`expect_table`] (the `[expect]` parser), [`bound`] (bounds),
//! [`test_table`] (the `[test]` parser), [`check`] (the checker against a
//! summary), [`schema`] (what summary.json holds), [`assessed`] (printing
//! signal assessments).

pub mod assessed;
mod bound;
mod check;
mod expect_table;
pub mod schema;
mod tables;
mod test_table;
#[cfg(test)]
mod tests;

pub use bound::{Bound, FigureBound};
pub use check::{lookup, Check, CheckStatus};
pub use expect_table::{resolve_path, Expectations, Golden, WarningRule};
pub use tables::{parse_tables, resolve, resolve_tables};
pub use test_table::{parse_mode, TestOptions};
