//! What a realtime or lockstep run is asked to do besides its spec
//! (instance, fault injection, external processes), validated before
//! anything starts. The CLI builds it from its flags; orchestration never
//! sees a flag.

use crate::error::bad;
use crate::external::{self, Role};
use crate::spec::Mode;
use crate::summary::Process;

/// What to do when a process dies during the run.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum OnDeath {
    /// Record the fault, finish the run.
    Continue,
    /// End the run as failed.
    Halt,
}

impl std::str::FromStr for OnDeath {
    type Err = anyhow::Error;
    fn from_str(s: &str) -> anyhow::Result<OnDeath> {
        match s {
            "continue" => Ok(OnDeath::Continue),
            "halt" => Ok(OnDeath::Halt),
            other => Err(bad(format!(
                "--on-death: expected continue or halt, got {other}"
            ))),
        }
    }
}

/// Fault injection: SIGKILL `process` at simulated time `at_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Kill {
    pub process: Process,
    pub at_s: f64,
}

impl std::str::FromStr for Kill {
    type Err = anyhow::Error;
    /// `PROCESS@T_S`, e.g. `controller@6.05`.
    fn from_str(s: &str) -> anyhow::Result<Kill> {
        let (who, at) = s.split_once('@').ok_or_else(|| {
            bad(format!(
                "--kill {s}: expected PROCESS@T_S, e.g. controller@6.05"
            ))
        })?;
        let process = Process::parse(who)
            .filter(|p| *p != Process::Rig)
            .ok_or_else(|| {
                bad(format!(
                    "--kill {s}: unknown process {who} (plant, actuator, controller, viewer)"
                ))
            })?;
        let at_s: f64 = at
            .parse()
            .map_err(|_| bad(format!("--kill {s}: {at} is not a time in seconds")))?;
        if !(at_s.is_finite() && at_s >= 0.0) {
            return Err(bad(format!("--kill {s}: time must be >= 0")));
        }
        Ok(Kill { process, at_s })
    }
}

/// Everything [`super::run`] needs besides the spec and the output folder.
#[derive(Debug, Clone)]
pub struct RunOptions {
    pub mode: Mode,
    /// iceoryx2 instance id (namespace); `None`: the first free `rigN`.
    pub instance: Option<String>,
    pub on_death: OnDeath,
    pub kill: Option<Kill>,
    /// Restart the killed process after this many seconds.
    pub restart_after_s: Option<f64>,
    /// No progress bar, no connect banner.
    pub quiet: bool,
    /// Processes the rig does not spawn (attached from outside).
    pub external: Vec<Role>,
    /// How long to wait for external processes' ports [s].
    pub connect_timeout_s: f64,
    /// `--remote-listen`: the external controller's services, served to an
    /// ECU on another host (`rig remote`).
    pub remote: Option<RemoteListen>,
    /// `--live`: the Rerun viewer the logger also streams to (gRPC URL).
    pub live: Option<String>,
    /// Set to the common start time (CLOCK_MONOTONIC [ns]) once it is
    /// published: what measures beside the run (`rig bench`'s floor) can
    /// measure the run's own seconds.
    pub start_notice: Option<std::sync::Arc<std::sync::atomic::AtomicU64>>,
}

/// Where and how the rig serves its ECU's services across a network.
#[derive(Debug, Clone)]
pub struct RemoteListen {
    pub endpoint: hil_remote::Endpoint,
    /// A zenoh config file to start from (TLS, authentication).
    pub zenoh_config: Option<std::path::PathBuf>,
    /// The controller the scenario names (the run itself is `external`):
    /// what `rig remote --ecu` runs by default.
    pub scenario_controller: String,
    /// How often the realtime bridge looks at the bus [µs].
    pub poll_us: u64,
}

impl RunOptions {
    /// Defaults of `rig run`: continue on death, no faults, nothing external.
    pub fn new(mode: Mode) -> RunOptions {
        RunOptions {
            mode,
            instance: None,
            on_death: OnDeath::Continue,
            kill: None,
            restart_after_s: None,
            quiet: false,
            external: Vec::new(),
            connect_timeout_s: 30.0,
            start_notice: None,
            remote: None,
            live: None,
        }
    }

    /// Checks the options together; every error is bad input (exit 2),
    /// found before anything runs.
    pub fn validated(self) -> anyhow::Result<RunOptions> {
        let needs_processes = "need --mode realtime or lockstep (inprocess runs no processes)";
        if self.mode == Mode::Inprocess && (self.kill.is_some() || self.restart_after_s.is_some()) {
            return Err(bad(format!("--kill/--restart-after: {needs_processes}")));
        }
        if self.mode == Mode::Inprocess && !self.external.is_empty() {
            return Err(bad(format!("--external: {needs_processes}")));
        }
        if self.restart_after_s.is_some() && self.kill.is_none() {
            return Err(bad("--restart-after: needs --kill PROCESS@T_S"));
        }
        if let Some(r) = self
            .restart_after_s
            .filter(|r| !(r.is_finite() && *r >= 0.0))
        {
            return Err(bad(format!(
                "--restart-after: must be a finite number of seconds >= 0, got {r}"
            )));
        }
        if !(self.connect_timeout_s.is_finite() && self.connect_timeout_s > 0.0) {
            return Err(bad(format!(
                "--connect-timeout: must be a finite number of seconds > 0, got {}",
                self.connect_timeout_s
            )));
        }
        if let Some(r) = &self.remote {
            if self.mode == Mode::Inprocess {
                return Err(bad(format!("--remote-listen: {needs_processes}")));
            }
            if !self.external.contains(&Role::Controller) {
                return Err(bad(
                    "--remote-listen: serves an external controller (add --external controller)",
                ));
            }
            r.endpoint
                .check_listen()
                .map_err(|e| bad(format!("--remote-listen {e}")))?;
            if !(10..=10_000).contains(&r.poll_us) {
                return Err(bad(format!(
                    "--remote-poll-us: must be 10..=10000, got {}",
                    r.poll_us
                )));
            }
        }
        if let Some(k) = self
            .kill
            .filter(|k| !external::spawns(k.process.binary(), &self.external))
        {
            return Err(bad(format!(
                "--kill {}: that process is external (the rig does not own it)",
                k.process
            )));
        }
        Ok(self)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kill_flags_parse_or_name_the_problem() {
        let k: Kill = "controller@6.05".parse().unwrap();
        assert_eq!((k.process, k.at_s), (Process::Controller, 6.05));
        let k: Kill = "plant-rt@0".parse().unwrap();
        assert_eq!(k.process, Process::Plant);
        for bad in [
            "controller",
            "rig@1",
            "nobody@1",
            "controller@x",
            "controller@-1",
        ] {
            let e = bad.parse::<Kill>().unwrap_err().to_string();
            assert!(e.starts_with("--kill "), "{bad}: {e}");
        }
    }

    #[test]
    fn options_are_checked_together() {
        let mut o = RunOptions::new(Mode::Inprocess);
        o.kill = Some("controller@1".parse().unwrap());
        assert!(o.validated().is_err());
        let mut o = RunOptions::new(Mode::Realtime);
        o.restart_after_s = Some(1.0);
        assert!(o
            .validated()
            .unwrap_err()
            .to_string()
            .contains("needs --kill"));
        let mut o = RunOptions::new(Mode::Realtime);
        o.kill = Some("controller@1".parse().unwrap());
        o.external = vec![Role::Controller];
        assert!(o.validated().unwrap_err().to_string().contains("external"));
        let mut o = RunOptions::new(Mode::Lockstep);
        o.kill = Some("controller@1".parse().unwrap());
        o.restart_after_s = Some(0.5);
        assert!(o.validated().is_ok());
        assert!("sometimes".parse::<OnDeath>().is_err());
        for t in [0.0, -1.0, f64::NAN] {
            let mut o = RunOptions::new(Mode::Realtime);
            o.connect_timeout_s = t;
            assert!(o
                .validated()
                .unwrap_err()
                .to_string()
                .contains("--connect-timeout"));
        }
    }
}
