//! How the rig fails: bad input (exit 2, one line naming the file or flag,
//! the field and the reason) versus a run that failed (exit 1).
//!
//! Every layer returns `anyhow::Error`; the binary maps it to an exit code
//! with [`exit_code_for`]. A [`BadInput`] or a [`SpecError`] anywhere in the
//! chain is bad input.

use std::process::ExitCode;

use crate::spec::SpecError;

/// Exit code of a completed run (and of `rig test` when every test passed).
pub const EXIT_OK: u8 = 0;
/// Exit code of a run that failed, halted or was interrupted.
pub const EXIT_FAILED: u8 = 1;
/// Exit code of bad input: nothing ran.
pub const EXIT_BAD_INPUT: u8 = 2;

/// Bad input: one line, exit code 2.
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadInput(pub String);

/// A [`BadInput`] as an `anyhow::Error`.
pub fn bad(msg: impl std::fmt::Display) -> anyhow::Error {
    anyhow::Error::new(BadInput(msg.to_string()))
}

/// 2 for bad input, 1 for everything else.
pub fn exit_code_for(e: &anyhow::Error) -> ExitCode {
    if e.downcast_ref::<BadInput>().is_some() || e.downcast_ref::<SpecError>().is_some() {
        ExitCode::from(EXIT_BAD_INPUT)
    } else {
        ExitCode::from(EXIT_FAILED)
    }
}

/// The error and its causes on one line.
pub fn one_line_error(e: &anyhow::Error) -> String {
    plant_rt::params::one_line(&format!("{e:#}"))
}
