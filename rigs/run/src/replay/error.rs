//! A recording that cannot be replayed: the one error of `rig replay`'s
//! re-execution (bad input, exit 2), shared by every replay module.

/// A recording that cannot be replayed (bad input: exit 2).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct BadRecording(pub String);

impl std::fmt::Display for BadRecording {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}
impl std::error::Error for BadRecording {}

pub(super) fn bad(msg: impl std::fmt::Display) -> BadRecording {
    BadRecording(msg.to_string())
}

/// Why a replay stops: a recording that cannot be replayed, or one that
/// cannot be replayed a window at a time (its messages go back in send
/// order across windows, or a step uses a sample older than the replay
/// holds), which is then replayed whole.
#[derive(Debug, Clone, PartialEq, Eq)]
pub(super) enum Halt {
    Bad(BadRecording),
    Whole(String),
}

impl From<BadRecording> for Halt {
    fn from(e: BadRecording) -> Self {
        Halt::Bad(e)
    }
}
