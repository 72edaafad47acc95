//! `summary.json`: the record of one run (keys documented in the README).

use hil_bus::timing::TimingSummary;
use hil_core::msg::Percentiles;
use hil_core::topology::TaskId;
use serde::{Deserialize, Serialize};

use crate::metrics::{Metrics, Warning};
use crate::spec::RunSpec;

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TimingBlock {
    pub plant: Option<TimingSummary>,
    pub actuator: Option<TimingSummary>,
    pub controller: Option<TimingSummary>,
    /// Plant sample → clamp force applied by the plant [µs].
    pub e2e_latency_us: Option<Percentiles>,
    /// Per link: age of the consumed sample at use, reused and skipped
    /// samples, from the recording's consumption map (every mode).
    #[serde(default)]
    pub links: crate::links::LinksBlock,
}

#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TraceInfo {
    /// Relative to the run folder.
    pub path: String,
    /// PlantState rows written (one per plant tick).
    pub samples: u64,
    /// Samples lost on the way to the trace, every topic counted
    /// (= the sum of `topics.*.dropped`; plant ticks only in in-process mode,
    /// where nothing can be lost).
    pub dropped: u64,
    /// Per bus topic (`plant/state`, `actuator/state`, …): sent, logged, dropped.
    /// Empty in in-process mode (no bus).
    #[serde(default)]
    pub topics: std::collections::BTreeMap<String, TopicTrace>,
    /// `--live`: what the Rerun viewer got while the file was written
    /// (`viewer.json` `live`); absent without `--live`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub live: Option<viewer::live::LiveStats>,
}

/// The accounting of one topic in `summary.trace.topics`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct TopicTrace {
    /// Messages the sender sent: its own count from `status-<process>.json`,
    /// or — when it wrote none (killed) or for `timing/report` — the number
    /// it gave the newest sample the logger saw (`header.seq` + 1).
    pub sent: u64,
    /// Samples written to the trace.
    pub logged: u64,
    /// `sent − logged`: lost in transit, rejected, or never drained.
    pub dropped: u64,
}

/// How a run ended (`summary.json` `outcome`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    /// The scenario ran to its end.
    Completed,
    /// A loop halted on its overrun policy.
    Halted,
    /// A process died (with `--on-death halt`) or the plant failed.
    Failed,
    /// Ctrl-C / SIGTERM.
    Interrupted,
    /// The scenario ran to its end, but an external process that connected
    /// had none of its messages accepted (another bus ABI version, another
    /// session, invalid values): the run measured the fail-safe, not it.
    Refused,
}

impl Outcome {
    pub const ALL: [Outcome; 5] = [
        Outcome::Completed,
        Outcome::Halted,
        Outcome::Failed,
        Outcome::Interrupted,
        Outcome::Refused,
    ];
    /// The name in `summary.json`.
    pub fn name(self) -> &'static str {
        match self {
            Outcome::Completed => "completed",
            Outcome::Halted => "halted",
            Outcome::Failed => "failed",
            Outcome::Interrupted => "interrupted",
            Outcome::Refused => "refused",
        }
    }
    /// By its name in `summary.json`.
    pub fn parse(s: &str) -> Option<Outcome> {
        Outcome::ALL.into_iter().find(|o| o.name() == s)
    }
}

/// `summary.outcome == "completed"` reads as the JSON does.
impl PartialEq<&str> for Outcome {
    fn eq(&self, other: &&str) -> bool {
        self.name() == *other
    }
}

impl std::fmt::Display for Outcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// A process of the rig, as named in faults and files (`status-<p>.json`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Process {
    Plant,
    Actuator,
    Controller,
    Viewer,
    /// The orchestrator itself.
    #[default]
    Rig,
}

impl Process {
    /// The processes the rig spawns, in spawn order.
    pub const SPAWNED: [Process; 4] = [
        Process::Viewer,
        Process::Actuator,
        Process::Controller,
        Process::Plant,
    ];
    /// The task it runs (`None`: the logger and the rig itself).
    pub fn task(self) -> Option<TaskId> {
        match self {
            Process::Plant => Some(TaskId::Plant),
            Process::Actuator => Some(TaskId::Actuator),
            Process::Controller => Some(TaskId::Controller),
            Process::Viewer | Process::Rig => None,
        }
    }
    /// Short name (faults, status files, `--kill`): the task's row's.
    pub fn name(self) -> &'static str {
        match (self, self.task()) {
            (_, Some(t)) => t.name(),
            (Process::Viewer, None) => "viewer",
            _ => "rig",
        }
    }
    /// The binary the rig spawns for it.
    pub fn binary(self) -> &'static str {
        match (self, self.task()) {
            (_, Some(t)) => t.binary(),
            (Process::Viewer, None) => "viewer",
            _ => "rig",
        }
    }
    /// By short or binary name.
    pub fn parse(s: &str) -> Option<Process> {
        TaskId::parse(s).map(Process::from).or_else(|| {
            [Process::Viewer, Process::Rig]
                .into_iter()
                .find(|p| p.name() == s || p.binary() == s)
        })
    }
}

impl From<TaskId> for Process {
    fn from(t: TaskId) -> Self {
        match t {
            TaskId::Plant => Process::Plant,
            TaskId::Actuator => Process::Actuator,
            TaskId::Controller => Process::Controller,
        }
    }
}

/// `summary.outcome == "completed"` reads as the JSON does.
impl PartialEq<&str> for Process {
    fn eq(&self, other: &&str) -> bool {
        self.name() == *other
    }
}

impl std::fmt::Display for Process {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What went wrong (`summary.json` `faults[].kind`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum FaultKind {
    /// A process exited on its own (or by a signal nobody injected).
    Died,
    /// SIGKILL injected by `--kill`.
    Killed,
    /// Started again by `--restart-after`.
    Restarted,
    /// A loop stopped on its overrun policy (exit code 3).
    OverrunHalt,
    /// The actuator's watchdog took over (no command within the timeout).
    Failsafe,
    /// The logger's file could not be read back.
    TraceUnreadable,
    /// Ctrl-C.
    Interrupted,
    /// An external process stopped sending.
    ExternalSilent,
    /// It sends again.
    ExternalResumed,
    /// It connected, but none of its messages was accepted.
    ExternalRefused,
    /// The plant's model could not step (an FMU's fmi2DoStep failed).
    ModelFailed,
}

impl FaultKind {
    pub const ALL: [FaultKind; 11] = [
        FaultKind::Died,
        FaultKind::Killed,
        FaultKind::Restarted,
        FaultKind::OverrunHalt,
        FaultKind::Failsafe,
        FaultKind::TraceUnreadable,
        FaultKind::Interrupted,
        FaultKind::ExternalSilent,
        FaultKind::ExternalResumed,
        FaultKind::ExternalRefused,
        FaultKind::ModelFailed,
    ];
    /// The name in `summary.json`.
    pub fn name(self) -> &'static str {
        match self {
            FaultKind::Died => "died",
            FaultKind::Killed => "killed",
            FaultKind::Restarted => "restarted",
            FaultKind::OverrunHalt => "overrun-halt",
            FaultKind::Failsafe => "failsafe",
            FaultKind::TraceUnreadable => "trace-unreadable",
            FaultKind::Interrupted => "interrupted",
            FaultKind::ExternalSilent => "external-silent",
            FaultKind::ExternalResumed => "external-resumed",
            FaultKind::ExternalRefused => "external-refused",
            FaultKind::ModelFailed => "model-failed",
        }
    }
    /// By its name in `summary.json`.
    pub fn parse(s: &str) -> Option<FaultKind> {
        FaultKind::ALL.into_iter().find(|k| k.name() == s)
    }
}

/// `summary.outcome == "completed"` reads as the JSON does.
impl PartialEq<&str> for FaultKind {
    fn eq(&self, other: &&str) -> bool {
        self.name() == *other
    }
}

impl std::fmt::Display for FaultKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What the rig saw of one external process (`summary.json` → `external`).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ExternalReport {
    pub process: Process,
    /// The topic watched (the external process's output).
    pub topic: String,
    /// Wall time from the rig's start to the external ports being there [s].
    pub connected_after_s: Option<f64>,
    /// Messages received on `topic` during the run.
    pub received: u64,
    pub accepted: u64,
    pub rejected: u64,
    pub rejected_abi_version: u64,
    pub rejected_session: u64,
    pub rejected_invalid: u64,
    /// The first reason of each kind, as printed.
    pub reject_reasons: Vec<String>,
    /// Its own reported sample age: `sent_ns − plant_stamp_ns` of the
    /// accepted messages (sensor sample published → its message sent) [µs].
    pub sample_age_us: Option<Percentiles>,
    /// Longest wall-clock gap between accepted messages, as the rig polls them [ms].
    pub max_gap_ms: Option<f64>,
    /// Whether it published a timing report (then it is in `timing`).
    pub timing_report: bool,
    /// Its iceoryx2 node (name, pid, executable), read from the service's
    /// publisher list when it connected; `None` if it could not be found.
    #[serde(default)]
    pub node: Option<ExternalNode>,
    /// The bus ABI version its first message claimed.
    #[serde(default)]
    pub abi_version: Option<u32>,
    /// Accepted messages per second of simulated time [Hz] ...
    #[serde(default)]
    pub rate_hz: Option<f64>,
    /// ... and the median step between the plant ticks its accepted
    /// messages carry [ms] (an ECU answering every sample it uses at 100 Hz: 10).
    #[serde(default)]
    pub period_ms: Option<f64>,
    /// Simulated time of its last accepted message [s].
    #[serde(default)]
    pub last_accepted_t_s: Option<f64>,
}

/// An external process's iceoryx2 node, as the rig found it.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ExternalNode {
    pub name: String,
    pub pid: i32,
    pub executable: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fault {
    /// Simulated time at which it was noticed [s].
    pub t_s: f64,
    pub process: Process,
    pub kind: FaultKind,
    #[serde(default)]
    pub detail: String,
}

/// `summary.rt`: the real-time knobs each process requested and what the
/// OS granted it, the rig's RT default and every warning the processes
/// wrote (`rt-<p>.json`, `status-<p>.json`), never parsed from their logs.
///
/// A key an older rig did not write reads as its default, so an old run
/// folder's summary.json still reads.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RtBlock {
    /// Per process: `[timing]` resolved (knobs and phase).
    pub requested: std::collections::BTreeMap<String, hil_bus::config::ProcessTiming>,
    /// Per process that started its loop (and the logger): what it got.
    pub obtained: std::collections::BTreeMap<String, hil_bus::rt::RtObtained>,
    /// `[timing] lockstep_wait`.
    pub lockstep_wait: String,
    /// The PM QoS request (`None`: none asked).
    pub cpu_dma_latency_us: Option<DmaLatency>,
    pub warnings: Vec<String>,
    /// The rig instance (iceoryx2 namespace) the run used.
    pub instance: String,
    /// `rig run`'s RT default: what it decided and why.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub default: Option<RtDecision>,
}

/// `summary.rt.cpu_dma_latency_us`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct DmaLatency {
    /// [µs]
    pub requested: Option<i32>,
    /// The rig held `/dev/cpu_dma_latency` open for the run.
    pub held: bool,
}

/// What the rig decided about real-time priority (`summary.rt.default`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RtDecision {
    /// "granted" (the default layout requested), "refused" (not permitted:
    /// run as without it), "off" (`--no-rt` / `timing.rt = "off"`) or
    /// "explicit" (the scenario sets `rt_priority` itself).
    pub rt: String,
    /// The plant's priority requested (the others rate-monotonic below it).
    pub rt_priority: Option<i32>,
    pub mlockall: bool,
    /// Why, in the words of the permission probe.
    pub because: String,
    /// The one line printed when something was refused.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub refused: Option<String>,
    /// Where the default put the loops and the logger, and why
    /// ([`crate::cpu_placement`]); absent: unpinned or placed by the spec.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cpus: Option<crate::cpu_placement::Placement>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub scenario: String,
    pub controller: String,
    pub mode: String,
    pub duration_s: f64,
    pub outcome: Outcome,
    /// Why the outcome is not `completed`, on one line (what `rig run`
    /// prints last); absent for a completed run.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub outcome_reason: Option<String>,
    pub metrics: Metrics,
    /// What a user should look at (never locked up, ended slipping, limit
    /// cycle, fail-safe, hand-back timeout, rev limiter).
    #[serde(default)]
    pub warnings: Vec<Warning>,
    /// Per-process timing (in-process: only `links`, no real-time loops).
    pub timing: Option<TimingBlock>,
    pub trace: TraceInfo,
    pub faults: Vec<Fault>,
    /// Wall-clock time of the run [s] (including start-up and shut-down).
    pub wall_s: f64,
    /// Wall-clock time of the plant loop alone [s] (realtime/lockstep).
    #[serde(default)]
    pub loop_wall_s: Option<f64>,
    /// Real-time knobs requested and obtained, per process (realtime and
    /// lockstep; `null` in process).
    #[serde(default)]
    pub rt: Option<RtBlock>,
    /// What the rig saw of each external process (`rig run --external`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub external: Vec<ExternalReport>,
    /// The network bridge of a run whose ECU was on another host
    /// (`rig run --remote-listen`): transport, the links that crossed it,
    /// both hosts' counts and what was lost between them.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub remote: Option<hil_remote::rig_side::RemoteReport>,
    /// Every parameter used (the resolved run spec).
    pub parameters: RunSpec,
}

impl Summary {
    pub fn new(spec: &RunSpec, mode: &str) -> Summary {
        Summary {
            scenario: spec.scenario.clone(),
            controller: spec.controller.clone(),
            mode: mode.to_string(),
            duration_s: spec.drive.duration_s,
            outcome: Outcome::Completed,
            outcome_reason: None,
            metrics: Metrics::default(),
            warnings: Vec::new(),
            timing: None,
            trace: TraceInfo::default(),
            faults: Vec::new(),
            wall_s: 0.0,
            loop_wall_s: None,
            rt: None,
            external: Vec::new(),
            remote: None,
            parameters: spec.clone(),
        }
    }

    /// Write atomically (temp file + rename) so a reader never sees half a
    /// file; a failure (a full disk) names the file and leaves no temp file.
    /// The summary of an in-process run (no files, no wall time): its
    /// metrics and warnings, and the link ages the schedule gives (no
    /// real-time loops, so no other timing).
    pub fn of_inprocess(
        spec: &RunSpec,
        trace: &crate::trace::RunTrace,
        analysis: crate::metrics::Analysis,
    ) -> Result<Summary, hil_core::error::FieldError> {
        let mut s = Summary::new(spec, "inprocess");
        s.metrics = analysis.metrics;
        s.warnings = analysis.warnings;
        let ecu_period_ticks = spec
            .controller_params
            .period_ticks(spec.params.sim.tick_s)?;
        s.timing = Some(TimingBlock {
            links: crate::links::LinksBlock::from_map(crate::links::from_trace(
                trace,
                ecu_period_ticks,
                spec.has_external_controller(),
            )),
            ..Default::default()
        });
        Ok(s)
    }

    pub fn write(&self, path: &std::path::Path) -> anyhow::Result<()> {
        let text = serde_json::to_string_pretty(self)? + "\n";
        hil_bus::files::write_atomic(path, text.as_bytes())?;
        Ok(())
    }

    /// Reads back what [`Summary::write`] wrote; the error names the file
    /// (a missing one is [`ReadError::Io`](hil_bus::files::ReadError::Io)
    /// with `NotFound`: see [`Summary::read_if_there`]).
    pub fn read(path: &std::path::Path) -> Result<Summary, hil_bus::files::ReadError> {
        use hil_bus::files::ReadError;
        let text = std::fs::read_to_string(path).map_err(|e| ReadError::io(path, e))?;
        serde_json::from_str(&text)
            .map_err(|e| ReadError::parse(path, format!("not a run summary: {e}")))
    }

    /// [`Summary::read`], `Ok(None)` when there is no such file (a run that
    /// was stopped before it wrote one, a bare recording).
    pub fn read_if_there(
        path: &std::path::Path,
    ) -> Result<Option<Summary>, hil_bus::files::ReadError> {
        match Summary::read(path) {
            Ok(s) => Ok(Some(s)),
            Err(hil_bus::files::ReadError::Io { io, .. })
                if io.kind() == std::io::ErrorKind::NotFound =>
            {
                Ok(None)
            }
            Err(e) => Err(e),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// summary.json is read back through [`Summary`]: what it wrote, or
    /// `None` for no file, or an error naming a damaged one.
    #[test]
    fn summary_json_reads_back_through_its_type() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("summary.json");
        assert_eq!(Summary::read_if_there(&path).unwrap(), None);
        let e = Summary::read(&path).unwrap_err().to_string();
        assert!(e.contains("summary.json: cannot read"), "{e}");
        let spec = RunSpec::resolve("tip-in", None, &[]).unwrap();
        let mut s = Summary::new(&spec, "lockstep");
        s.outcome = Outcome::Halted;
        s.write(&path).unwrap();
        assert_eq!(Summary::read(&path).unwrap(), s);
        std::fs::write(&path, "{\"outcome\": \"completed\"").unwrap();
        let e = Summary::read_if_there(&path).unwrap_err().to_string();
        assert!(
            e.contains("summary.json: not valid: not a run summary"),
            "{e}"
        );
    }

    #[test]
    fn enum_names_are_their_json_strings() {
        for o in Outcome::ALL {
            assert_eq!(serde_json::to_value(o).unwrap(), o.name());
        }
        for k in FaultKind::ALL {
            assert_eq!(serde_json::to_value(k).unwrap(), k.name());
        }
        for p in Process::SPAWNED.into_iter().chain([Process::Rig]) {
            assert_eq!(serde_json::to_value(p).unwrap(), p.name());
            assert_eq!(Process::parse(p.binary()), Some(p));
        }
    }
}
