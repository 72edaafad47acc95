//! viewer: the clutch-hil logger library.
//!
//! - [`trace`]: [`TraceWriter`] writes every bus signal to `trace.rrd` with
//!   Rerun (one entity per signal group, `sim_time` in integer nanoseconds and
//!   `tick` timelines, named series with units, flushed for crash safety).
//! - [`rrd`]: [`read_trace`] reads such a file back into plain columns
//!   (also a file whose writer was killed), [`summary`] for `rig inspect`.
//! - [`blueprint`]: the layout the Rerun viewer opens a recording with (the
//!   paper figures on the run's event, legends of just what they plot).
//! - [`event`]: the driver's event of a run and the window around it.
//! - [`layout`]: reading the layout a recording opens with back.
//! - [`diff`]: [`diff()`] compares two traces signal by signal.
//! - [`overlay`]: the `compare.rrd` of a baseline comparison (both runs and the tolerance bands).
//! - [`process`]: the `viewer` process (binary `viewer`): subscribes to a rig
//!   instance, logs everything with a [`TraceWriter`], counts drops and
//!   rejects, runs the lockstep flow control, writes a status JSON.
//! - [`counting`]: the logger's bookkeeping per stream (gaps, senders'
//!   numbering, lockstep acks).
//!
//! Only this crate depends on Rerun; the real-time processes never do.

pub mod blueprint;
pub mod counting;
pub mod diff;
pub mod error;
pub mod event;
pub mod layout;
pub mod live;
pub mod overlay;
pub mod process;
pub mod rrd;
mod streams;
pub mod trace;

pub use diff::{diff, diff_files, DiffReport, SeriesDiff};
pub use error::{ReadError, TraceError};
pub use rrd::{read_figures, read_trace, summary, EntityTrace, Summary, Trace};
pub use trace::{default_blueprint, SampleCounts, TraceOptions, TraceWriter};
