//! The `rig` binary's command layer: every command's clap arguments,
//! turned into the plain requests of [`rig_run`] and [`rig_tools`], and the
//! handlers of the small commands.

pub mod cli;
