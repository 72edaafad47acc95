//! How a run executes — the one run-mode type of the rig, the processes and
//! the logger, with its one parser ([`RunMode::from_str`](std::str::FromStr))
//! and its one spelling ([`RunMode::name`], also the serde form).

use serde::{Deserialize, Serialize};

/// How a run executes: the real processes on the wall clock (`realtime`),
/// the real processes stepped tick by tick (`lockstep`), or the same tasks
/// in one thread of the rig (`inprocess`, no processes).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RunMode {
    Realtime,
    Lockstep,
    Inprocess,
}

impl RunMode {
    pub const ALL: [RunMode; 3] = [RunMode::Realtime, RunMode::Lockstep, RunMode::Inprocess];
    /// The modes a spawned process (loop or logger) runs in.
    pub const PROCESS: [RunMode; 2] = [RunMode::Realtime, RunMode::Lockstep];

    /// The name on the command line, in `run.json`, `summary.json` and recordings.
    pub const fn name(self) -> &'static str {
        match self {
            RunMode::Realtime => "realtime",
            RunMode::Lockstep => "lockstep",
            RunMode::Inprocess => "inprocess",
        }
    }

    /// Whether the run spawns processes (realtime, lockstep).
    pub const fn runs_processes(self) -> bool {
        !matches!(self, RunMode::Inprocess)
    }

    /// The names of `modes`, for help texts and errors ("realtime, lockstep
    /// or inprocess").
    pub fn names(modes: &[RunMode]) -> String {
        match modes.split_last() {
            None => String::new(),
            Some((last, [])) => last.name().to_string(),
            Some((last, rest)) => {
                let rest: Vec<&str> = rest.iter().map(|m| m.name()).collect();
                format!("{} or {}", rest.join(", "), last.name())
            }
        }
    }
}

impl std::fmt::Display for RunMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for RunMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        RunMode::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| format!("expected {}, got \"{s}\"", RunMode::names(&RunMode::ALL)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn name_parse_and_serde_agree() {
        for m in RunMode::ALL {
            assert_eq!(m.name().parse::<RunMode>(), Ok(m));
            assert_eq!(m.to_string(), m.name());
            let json = serde_json::to_string(&m).unwrap();
            assert_eq!(json, format!("\"{}\"", m.name()));
            assert_eq!(serde_json::from_str::<RunMode>(&json).unwrap(), m);
        }
        let e = "fast".parse::<RunMode>().unwrap_err();
        assert_eq!(e, "expected realtime, lockstep or inprocess, got \"fast\"");
        assert_eq!(RunMode::names(&RunMode::PROCESS), "realtime or lockstep");
        assert!(RunMode::PROCESS.iter().all(|m| m.runs_processes()));
        assert!(!RunMode::Inprocess.runs_processes());
    }
}
