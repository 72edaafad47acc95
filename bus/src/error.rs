//! The errors of the transport side: why a loop process could not run.

/// Why a loop process (plant, actuator, ECU) could not run or stopped
/// failing: what its runner writes to `status-<process>.json` and maps to its
/// exit code ([`crate::process::ExitCode`]).
#[derive(Debug, thiserror::Error)]
pub enum ProcessError {
    /// A command-line argument is missing, malformed or unknown.
    #[error("{flag}: {reason}")]
    Usage { flag: String, reason: String },
    /// The run spec file: unreadable, not JSON, a section missing or not of
    /// its type, or a value refused (`key` dotted from the file's root).
    #[error("{}: {reason}", path.display())]
    Spec {
        path: std::path::PathBuf,
        reason: String,
    },
    /// The bus: a node, service or port could not be opened.
    #[error(transparent)]
    Bus(#[from] crate::services::BusError),
    /// The rig stopped the run before starting it.
    #[error("stopped before start")]
    StoppedBeforeStart,
    /// The rig never sent the start time.
    #[error("no start from the rig within {0:.0} s")]
    NoStart(f64),
    /// Lockstep: a peer did not connect or answer, or the process has no
    /// lockstep role.
    #[error("lockstep: {0}")]
    Lockstep(String),
}

impl ProcessError {
    /// A usage error naming `flag`.
    pub fn usage(flag: impl Into<String>, reason: impl Into<String>) -> Self {
        ProcessError::Usage {
            flag: flag.into(),
            reason: reason.into(),
        }
    }

    /// An error in the run spec file at `path`.
    pub fn spec(path: &std::path::Path, reason: impl std::fmt::Display) -> Self {
        ProcessError::Spec {
            path: path.to_path_buf(),
            reason: reason.to_string(),
        }
    }

    /// Bad input (arguments, run spec): nothing ran, exit 2. Anything else
    /// failed at run time, exit 1.
    pub fn is_bad_input(&self) -> bool {
        matches!(self, ProcessError::Usage { .. } | ProcessError::Spec { .. })
    }
}

#[cfg(test)]
mod tests {
    use super::ProcessError;
    use hil_core::error::FieldError;

    #[test]
    fn process_errors_say_what_and_where() {
        let e = ProcessError::spec(
            std::path::Path::new("/run/run.json"),
            FieldError::new("period_ms", "must be > 0").under("controller_params"),
        );
        assert_eq!(
            e.to_string(),
            "/run/run.json: controller_params.period_ms: must be > 0"
        );
        assert!(e.is_bad_input());
        assert!(ProcessError::usage("--session", "not a number: x").is_bad_input());
        assert!(!ProcessError::NoStart(30.0).is_bad_input());
        assert_eq!(
            ProcessError::NoStart(30.0).to_string(),
            "no start from the rig within 30 s"
        );
    }

    #[test]
    fn names_the_key_and_nests() {
        let e =
            FieldError::new("delay_ms", "must be >= 0, got -1").under("links.sensors_controller");
        assert_eq!(e.key, "links.sensors_controller.delay_ms");
        assert_eq!(
            e.to_string(),
            "links.sensors_controller.delay_ms: must be >= 0, got -1"
        );
    }
}
