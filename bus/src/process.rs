//! What the three loop processes share, so their `main`s stay thin:
//! command-line arguments, the resolved run spec, the start handshake with
//! the rig, exit codes and the status file. The loops themselves are
//! `crate::runner`.

use std::path::PathBuf;
use std::time::{Duration, Instant};

use crate::error::ProcessError;
use crate::rt::RtObtained;
use crate::services::{topic, Bus, TopicSubscriber};
use hil_core::error::FieldError;
use hil_core::msg::{RigControl, Validate};

pub use hil_core::run_mode::RunMode;

/// Arguments every loop process takes.
#[derive(Debug, Clone)]
pub struct ProcessArgs {
    pub instance: String,
    pub session: u64,
    pub mode: RunMode,
    /// The resolved run spec (`run.json`, as written by `rig run` or `rig resolve`).
    pub spec: PathBuf,
}

pub const USAGE: &str = "--instance ID --session N --mode realtime|lockstep --spec RUN.json";

impl ProcessArgs {
    /// Parse `std::env::args()`.
    pub fn parse() -> Result<Self, ProcessError> {
        Self::parse_from(std::env::args().skip(1))
    }

    /// Parse these arguments (without the program name).
    pub fn parse_from(args: impl IntoIterator<Item = String>) -> Result<Self, ProcessError> {
        let mut args = args.into_iter();
        let (mut instance, mut session, mut mode, mut spec) = (None, None, None, None);
        let required = |flag: &str| ProcessError::usage(flag, "required");
        while let Some(a) = args.next() {
            let mut val = |flag: &str| {
                args.next()
                    .ok_or_else(|| ProcessError::usage(flag, "missing value"))
            };
            match a.as_str() {
                "--instance" => instance = Some(val("--instance")?),
                "--session" => {
                    let v = val("--session")?;
                    session = Some(v.parse::<u64>().map_err(|_| {
                        ProcessError::usage("--session", format!("not a number: {v}"))
                    })?);
                }
                "--mode" => {
                    let m: RunMode = val("--mode")?
                        .parse()
                        .map_err(|e| ProcessError::usage("--mode", e))?;
                    if !m.runs_processes() {
                        return Err(ProcessError::usage(
                            "--mode",
                            format!(
                                "{m} runs no processes (a loop process runs in {})",
                                RunMode::names(&RunMode::PROCESS)
                            ),
                        ));
                    }
                    mode = Some(m);
                }
                "--spec" => spec = Some(PathBuf::from(val("--spec")?)),
                "-h" | "--help" => return Err(ProcessError::usage("usage", USAGE)),
                other => {
                    return Err(ProcessError::usage(
                        other,
                        format!("unexpected argument (usage: {USAGE})"),
                    ))
                }
            }
        }
        let instance = instance.ok_or_else(|| required("--instance"))?;
        crate::services::validate_instance_id(&instance)
            .map_err(|e| ProcessError::usage("--instance", e.to_string()))?;
        Ok(ProcessArgs {
            instance,
            session: session.ok_or_else(|| required("--session"))?,
            mode: mode.unwrap_or(RunMode::Realtime),
            spec: spec.ok_or_else(|| required("--spec"))?,
        })
    }

    /// The run spec (`--spec`) through a reader's typed view of it (a
    /// [`hil_core::run_file::RunFile`] with the sections it needs). A key the
    /// view needs but the file lacks, or a value of the wrong type, is bad
    /// input naming the file and the key's path: `run.json: drive: missing`,
    /// `run.json: params.sim.tick_s: invalid type: ...`.
    pub fn load_run<R: serde::de::DeserializeOwned>(&self) -> Result<R, ProcessError> {
        let text = std::fs::read_to_string(&self.spec).map_err(|e| self.spec_error(e))?;
        // Parsed first (syntax errors carry line and column), then typed from
        // the value (type errors carry the key's path, not a position).
        let value: serde_json::Value =
            serde_json::from_str(&text).map_err(|e| self.spec_error(e))?;
        serde_path_to_error::deserialize(value).map_err(|e| {
            let path = e.path().to_string();
            let reason = e.into_inner().to_string();
            // "missing field `x`" names its struct's path: name the key itself.
            let field_error = match reason
                .strip_prefix("missing field `")
                .and_then(|r| r.strip_suffix('`'))
            {
                Some(key) if path == "." => FieldError::new(key, "missing"),
                Some(key) => FieldError::new(format!("{path}.{key}"), "missing"),
                None => FieldError::new(path, reason),
            };
            self.spec_error(field_error)
        })
    }

    /// An error in this process's run spec file (bad input).
    pub fn spec_error(&self, reason: impl std::fmt::Display) -> ProcessError {
        ProcessError::spec(&self.spec, reason)
    }
}

impl ProcessArgs {
    /// Write this process's [`ProcessStatus`] next to the run spec (atomically:
    /// a temporary file renamed into place). Called once, after the loop.
    pub fn write_status(
        &self,
        process: &str,
        status: &ProcessStatus,
    ) -> Result<(), crate::files::FileError> {
        let dir = self.spec.parent().unwrap_or(std::path::Path::new("."));
        let path = ProcessStatus::path(dir, process);
        // A struct of strings and numbers: serialising it cannot fail.
        let text = serde_json::to_string_pretty(status).expect("ProcessStatus serialises");
        crate::files::write_atomic(&path, text.as_bytes())
    }

    /// Record what the OS granted next to the run spec (`rt-<process>.json`),
    /// for the rig's summary (requested vs obtained). Called once, before the loop.
    /// A failure is a warning on stderr: the run goes on without the record.
    pub fn write_rt_obtained(&self, process: &str, obtained: &RtObtained) {
        let dir = self.spec.parent().unwrap_or(std::path::Path::new("."));
        let path = rt_obtained_path(dir, process);
        let text = serde_json::to_string_pretty(obtained).expect("RtObtained serialises");
        if let Err(e) = crate::files::write_atomic(&path, text.as_bytes()) {
            eprintln!("{process}: warning: {e}");
        }
    }
}

/// `rt-<process>.json` in a run folder: what the OS granted the process.
pub fn rt_obtained_path(run_dir: &std::path::Path, process: &str) -> std::path::PathBuf {
    run_dir.join(format!("rt-{process}.json"))
}

/// `rt-<process>.json` read back through the type that wrote it: `None`
/// when the process wrote none (it did not start its loop), an error naming
/// the file when it is unreadable.
pub fn read_rt_obtained(
    run_dir: &std::path::Path,
    process: &str,
) -> Result<Option<RtObtained>, crate::files::ReadError> {
    crate::files::read_json_if_present(&rt_obtained_path(run_dir, process))
}

/// How a loop process exits; the rig maps these codes to a run outcome
/// (documented in ARCHITECTURE.md).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[repr(i32)]
pub enum ExitCode {
    /// The scenario ended or the rig stopped the run.
    Ok = 0,
    /// Something failed at run time (bus, peers, files).
    Failure = 1,
    /// Bad arguments or run spec; nothing ran.
    BadInput = 2,
    /// The overrun policy halted the run.
    OverrunHalt = 3,
    /// The plant's model could not step (an FMU's fmi2DoStep failed): the
    /// run ended at that tick.
    ModelFailed = 4,
}

/// How a loop process ended, as written to its status file.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ProcessOutcome {
    Done,
    OverrunHalt,
    Failed,
    /// The task's model stopped ([`ExitCode::ModelFailed`]).
    ModelFailed,
}

/// `status-<process>.json`, written next to the run spec when a loop process
/// ends: the process ↔ rig protocol for halts and warnings (the rig does not
/// read the processes' logs).
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ProcessStatus {
    pub outcome: ProcessOutcome,
    /// One line: why it halted or failed (empty when done).
    pub detail: String,
    /// Things the rig should know, e.g. a peer that stopped answering.
    pub warnings: Vec<String>,
    /// Messages this process sent per data topic (its own count; the rig's
    /// `summary.trace.topics.<topic>.sent`). Timing reports are not in it.
    #[serde(default)]
    pub sent: std::collections::BTreeMap<String, u64>,
}

impl ProcessStatus {
    /// The status file of `process` (`plant`, `actuator`, `controller`) in a run folder.
    pub fn path(run_dir: &std::path::Path, process: &str) -> PathBuf {
        run_dir.join(format!("status-{process}.json"))
    }
    /// Read a process's status; `Ok(None)` when it wrote none (it was killed).
    pub fn read(
        run_dir: &std::path::Path,
        process: &str,
    ) -> Result<Option<Self>, crate::files::ReadError> {
        crate::files::read_json_if_present(&Self::path(run_dir, process))
    }
}

/// Print one line and exit: 2 for bad input, 1 for a failure.
pub fn exit_with(process: &str, code: i32, msg: &str) -> ! {
    eprintln!("{process}: {msg}");
    std::process::exit(code)
}

/// Print the error on one line and exit with its code (2 for bad input).
pub fn exit_on(process: &str, e: &ProcessError) -> ! {
    let code = if e.is_bad_input() {
        ExitCode::BadInput
    } else {
        ExitCode::Failure
    };
    exit_with(process, code as i32, &e.to_string())
}

/// Watches `rig/control` for the start time and the stop request.
pub struct Control {
    sub: TopicSubscriber<RigControl>,
    session: u64,
    start_mono_ns: Option<u64>,
    stop: bool,
    pub rejected: u64,
}

impl Control {
    pub fn new(bus: &Bus, session: u64) -> Result<Self, ProcessError> {
        let sub = bus.subscriber::<topic::RigControl>()?;
        Ok(Control {
            sub,
            session,
            start_mono_ns: None,
            stop: false,
            rejected: 0,
        })
    }

    /// Drain control messages. Real-time safe (receive does not allocate).
    pub fn poll(&mut self) {
        loop {
            let sample = match self.sub.receive() {
                Ok(Some(s)) => s,
                Ok(None) => break,
                // Counted with the rejected control messages (the loop's
                // `rejected_messages`); the next poll tries again.
                Err(_) => {
                    self.rejected += 1;
                    break;
                }
            };
            let c = *sample.payload();
            if c.validate(self.session).is_err() {
                self.rejected += 1;
                continue;
            }
            if c.start_mono_ns > 0 {
                self.start_mono_ns = Some(c.start_mono_ns);
            }
            if c.stop == 1 {
                self.stop = true;
            }
        }
    }

    /// Wait (polling every 1 ms) for the rig's start time.
    pub fn wait_for_start(&mut self, timeout: Duration) -> Result<u64, ProcessError> {
        let t0 = Instant::now();
        loop {
            self.poll();
            if let Some(s) = self.start_mono_ns {
                return Ok(s);
            }
            if self.stop || crate::shutdown::requested() {
                return Err(ProcessError::StoppedBeforeStart);
            }
            if t0.elapsed() > timeout {
                return Err(ProcessError::NoStart(timeout.as_secs_f64()));
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    pub fn stop_requested(&self) -> bool {
        self.stop || crate::shutdown::requested()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rt_obtained_reads_back_through_its_type_and_a_damaged_one_is_named() {
        let dir = tempfile::tempdir().unwrap();
        assert!(read_rt_obtained(dir.path(), "plant").unwrap().is_none());
        let granted = RtObtained {
            sched_policy: "SCHED_FIFO".into(),
            rt_priority: Some(80),
            warnings: vec!["mlockall: refused".into()],
            ..Default::default()
        };
        let text = serde_json::to_string(&granted).unwrap();
        std::fs::write(rt_obtained_path(dir.path(), "plant"), text).unwrap();
        assert_eq!(
            read_rt_obtained(dir.path(), "plant").unwrap(),
            Some(granted)
        );
        std::fs::write(
            rt_obtained_path(dir.path(), "actuator"),
            "{\"sched_policy\": 3",
        )
        .unwrap();
        let e = read_rt_obtained(dir.path(), "actuator")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("rt-actuator.json") && e.contains("not valid"),
            "{e}"
        );
    }

    fn parse(args: &[&str]) -> Result<ProcessArgs, ProcessError> {
        ProcessArgs::parse_from(args.iter().map(|s| s.to_string()))
    }

    fn usage_flag(e: ProcessError) -> String {
        match e {
            ProcessError::Usage { flag, .. } => flag,
            other => panic!("not a usage error: {other}"),
        }
    }

    #[test]
    fn arguments_parse_and_errors_name_the_flag() {
        let a = parse(&[
            "--instance",
            "r1",
            "--session",
            "7",
            "--spec",
            "/x/run.json",
        ])
        .unwrap();
        assert_eq!((a.instance.as_str(), a.session), ("r1", 7));
        assert_eq!(a.mode, RunMode::Realtime, "realtime by default");
        assert_eq!(usage_flag(parse(&[]).unwrap_err()), "--instance");
        assert_eq!(
            usage_flag(parse(&["--instance", "r1", "--spec", "s"]).unwrap_err()),
            "--session"
        );
        let e = parse(&["--instance", "r1", "--session", "one"]).unwrap_err();
        assert_eq!(e.to_string(), "--session: not a number: one");
        assert!(e.is_bad_input());
        assert_eq!(
            usage_flag(parse(&["--mode", "fast"]).unwrap_err()),
            "--mode"
        );
        let e = parse(&["--mode", "inprocess"]).unwrap_err();
        assert_eq!(
            e.to_string(),
            "--mode: inprocess runs no processes (a loop process runs in realtime or lockstep)"
        );
        let a = parse(&[
            "--instance",
            "r1",
            "--session",
            "1",
            "--mode",
            "lockstep",
            "--spec",
            "s",
        ]);
        assert_eq!(a.unwrap().mode, RunMode::Lockstep);
        assert_eq!(usage_flag(parse(&["--session"]).unwrap_err()), "--session");
        assert_eq!(usage_flag(parse(&["--bogus"]).unwrap_err()), "--bogus");
        assert_eq!(
            usage_flag(parse(&["--instance", "not an id"]).unwrap_err()),
            "--instance"
        );
    }

    #[test]
    fn spec_errors_name_the_file_and_the_key() {
        let a = parse(&[
            "--instance",
            "r1",
            "--session",
            "1",
            "--spec",
            "/no/run.json",
        ])
        .unwrap();
        let e = a.load_run::<serde_json::Value>().unwrap_err();
        assert!(e.is_bad_input());
        assert!(e.to_string().starts_with("/no/run.json: "), "{e}");
        #[derive(Debug, serde::Deserialize)]
        #[allow(dead_code)]
        struct View {
            drive: u64,
            params: Sim,
        }
        #[derive(Debug, serde::Deserialize)]
        #[allow(dead_code)]
        struct Sim {
            sim: Tick,
        }
        #[derive(Debug, serde::Deserialize)]
        #[allow(dead_code)]
        struct Tick {
            tick_s: f64,
        }
        let dir = std::env::temp_dir().join(format!("hil-bus-spec-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("run.json");
        let with = |text: &str| {
            std::fs::write(&path, text).unwrap();
            let mut a = a.clone();
            a.spec = path.clone();
            a.load_run::<View>().unwrap_err().to_string()
        };
        let file = path.display();
        assert_eq!(
            with(r#"{"params": {"sim": {"tick_s": 0.001}}}"#),
            format!("{file}: drive: missing")
        );
        assert_eq!(
            with(r#"{"drive": 1, "params": {"sim": {}}}"#),
            format!("{file}: params.sim.tick_s: missing")
        );
        let e = with(r#"{"drive": 1, "params": {"sim": {"tick_s": "x"}}}"#);
        assert!(
            e.starts_with(&format!("{file}: params.sim.tick_s: invalid type")),
            "{e}"
        );
        assert!(!e.contains('\n'), "one line: {e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
