//! `rig replay RUN_DIR`: re-execute a recorded run deterministically, in one
//! thread, with the same tasks the processes ran. One concern a file:
//! - [`core`]: the tick-by-tick re-execution of a recording;
//! - [`loader`]: reading a `trace.rrd` with its bus bookkeeping;
//! - [`recorded_spec`]: the recorded run spec with `--set` changes;
//! - [`trace_writer`]: writing the replayed trace;
//! - [`command`]: the `rig replay` command (its flags are in [`crate::cli`]).

mod command;
mod core;
mod loader;
mod recorded_spec;
#[cfg(test)]
mod tests;
mod trace_writer;

pub use self::command::{cmd, ReplayRequest};
pub use self::core::{replay, BadRecording, Replayed};
pub use self::loader::load_recording;
pub use self::trace_writer::write_trace;
