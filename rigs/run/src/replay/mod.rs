//! `rig replay RUN_DIR`: re-execute a recorded run deterministically, in one
//! thread, with the same tasks the processes ran. One concern a file:
//! - [`core`]: the re-execution of a recording, every task in causal
//!   order, given a window of the recording at a time ([`Replayer`]);
//! - [`error`]: a recording that cannot be replayed;
//! - [`task_replay`]: one task's recorded steps re-executed, life by life
//!   (the same loop for every task);
//! - [`tasks`]: what differs per task slot, written once per slot;
//! - [`recorded`]: a recording's topics in send order, a sender's lives;
//! - [`published`]: the replayed messages a step may still use, found as
//!   the consumption map names them;
//! - [`loader`]: reading a `trace.rrd` with its bus bookkeeping;
//! - [`recorded_spec`]: the recorded run spec with `--set` changes;
//! - the `rig replay` command is [`crate::replay_command`], above the run
//!   pipeline whose output steps it shares (its flags are in the `rig` binary).

mod core;
mod error;
mod loader;
mod published;
mod recorded;
mod recorded_spec;
mod task_replay;
mod tasks;
#[cfg(test)]
mod tests;

pub use self::core::{replay, ReplayEnd, Replayed, Replayer};
pub use self::error::BadRecording;
pub use self::loader::{add_bookkeeping, load_recording};
pub use self::recorded_spec::replay_spec;
