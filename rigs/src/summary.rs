//! `summary.json`: the record of one run (keys documented in the README).

use hil_bus::msg::Percentiles;
use hil_bus::timing::TimingSummary;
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

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Fault {
    /// Simulated time at which it was noticed [s].
    pub t_s: f64,
    pub process: String,
    /// "died", "overrun-halt", "failsafe", "rejected-messages", ...
    pub kind: String,
    #[serde(default)]
    pub detail: String,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub scenario: String,
    pub controller: String,
    pub mode: String,
    pub duration_s: f64,
    /// "completed", "halted", "failed", "interrupted".
    pub outcome: String,
    pub metrics: Metrics,
    /// What a user should look at (never locked up, ended slipping, limit
    /// cycle, fail-safe, hand-back timeout, rev limiter).
    #[serde(default)]
    pub warnings: Vec<Warning>,
    /// Per-process timing; null in inprocess mode (no real-time loops).
    pub timing: Option<TimingBlock>,
    pub trace: TraceInfo,
    pub faults: Vec<Fault>,
    /// Wall-clock time of the run [s] (including start-up and shut-down).
    pub wall_s: f64,
    /// Wall-clock time of the plant loop alone [s] (realtime/lockstep).
    #[serde(default)]
    pub loop_wall_s: Option<f64>,
    /// Real-time knobs requested and obtained, per process (realtime only).
    #[serde(default)]
    pub rt: serde_json::Value,
    /// What the rig saw of each external process (`rig run --external`).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub external: Vec<crate::external::ExternalReport>,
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
            outcome: "completed".into(),
            metrics: Metrics::default(),
            warnings: Vec::new(),
            timing: None,
            trace: TraceInfo::default(),
            faults: Vec::new(),
            wall_s: 0.0,
            loop_wall_s: None,
            rt: serde_json::Value::Null,
            external: Vec::new(),
            parameters: spec.clone(),
        }
    }

    /// Write atomically (temp file + rename) so a reader never sees half a
    /// file; a failure (a full disk) names the file and leaves no temp file.
    pub fn write(&self, path: &std::path::Path) -> anyhow::Result<()> {
        let text = serde_json::to_string_pretty(self)? + "\n";
        hil_bus::files::write_atomic(path, text.as_bytes())?;
        Ok(())
    }
}
