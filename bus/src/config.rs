//! Run-configuration pieces of the transport that every process reads from
//! the resolved run spec (`run.json`, typed once as
//! `hil_core::run_file::RunFile`): the timing options (the per-link fault
//! injection, [`Links`], is pure and lives in `hil_core::link`).
//!
//! # Timing layout
//!
//! `[timing]` holds the knobs every process starts from; `[timing.plant]`,
//! `[timing.actuator]`, `[timing.controller]` and `[timing.viewer]` override
//! them field by field. [`TimingSpec::for_process`] resolves one process:
//!
//! | knob | own section | else | default layout |
//! |---|---|---|---|
//! | `rt_priority` | as given | rate-monotonic from `[timing] rt_priority = P`: plant P, actuator P−1, controller P−10 (≥ 1) | none (SCHED_OTHER) |
//! | `phase_us` | as given | — | plant 0, controller 300, actuator 600 |
//! | `cpus` | as given | `[timing]` | none; with `placement = "quiet-cpu"` a realtime run with the RT layout puts the loops on the CPU the device interrupts spare, the logger on the others, where they are lopsided (`rig_run::cpu_placement`) |
//! | `mlockall`, `timer_slack_ns`, `spin_us` | as given | `[timing]` | none |
//! | `cpu_dma_latency_us` (rig-wide) | — | `[timing]` | 0 with `rt_priority`, else untouched |
//!
//! The logger (`viewer`) is never real-time and never spins: it takes only
//! `cpus` and `timer_slack_ns`, applied by the rig from outside.
//!
//! Why this default: with every loop on the same phase the ECU sampled the
//! sensors of the tick being published at that moment (or the one before),
//! and the actuator and plant each added one more tick: ≈ 2 ms
//! sensor-to-actuation. Shifted, each stage runs just after the one it
//! consumes within the same plant tick, so a sample reaches the clamp force
//! the plant applies one tick later; and the loops no longer wake all at
//! once on two cores. Rate-monotonic priorities keep a long ECU step (up to
//! ~250 µs p99) from delaying a 1 kHz loop.

use serde::{Deserialize, Serialize};

use crate::rt::RtKnobs;
use crate::services::{CONTROLLER_PERIOD_NS, PLANT_PERIOD_NS};
use crate::timing::OverrunPolicy;
use hil_core::error::FieldError;
use hil_core::topology::TaskId;

pub use hil_core::link::Links;

/// The processes a timing section can name.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TimedProcess {
    Plant,
    Actuator,
    Controller,
    /// The logger: no periodic loop, never real-time.
    Viewer,
}

impl TimedProcess {
    pub const ALL: [TimedProcess; 4] = [
        TimedProcess::Plant,
        TimedProcess::Actuator,
        TimedProcess::Controller,
        TimedProcess::Viewer,
    ];

    /// The task it times (`None`: the logger).
    pub fn task(self) -> Option<TaskId> {
        match self {
            TimedProcess::Plant => Some(TaskId::Plant),
            TimedProcess::Actuator => Some(TaskId::Actuator),
            TimedProcess::Controller => Some(TaskId::Controller),
            TimedProcess::Viewer => None,
        }
    }

    pub fn name(self) -> &'static str {
        self.task().map_or("viewer", TaskId::name)
    }

    /// Default phase of the loop's deadlines after `start + k·period` [µs]:
    /// the task's row ([`hil_core::tasks::RealtimeSlot`]); the logger 0.
    pub fn default_phase_us(self) -> u64 {
        self.task().map_or(0, |t| t.spec().realtime.phase_us)
    }

    /// Rate-monotonic priority below `[timing] rt_priority = top` (the
    /// task's row: 1 kHz loops above the 100 Hz ECU, the plant, the time
    /// master, above the actuator); the logger never real-time.
    pub fn rate_monotonic_priority(self, top: i32) -> Option<i32> {
        self.task()
            .map(|t| (top - t.spec().realtime.priority_below_top).max(1))
    }
}

impl From<TaskId> for TimedProcess {
    fn from(k: TaskId) -> Self {
        match k {
            TaskId::Plant => TimedProcess::Plant,
            TaskId::Actuator => TimedProcess::Actuator,
            TaskId::Controller => TimedProcess::Controller,
        }
    }
}

/// How lockstep processes wait for each other's tick events.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LockstepWait {
    /// Block in the listener (no CPU while waiting; ≈ one event round trip,
    /// 70–110 µs on this VM, per tick).
    #[default]
    Event,
    /// The plant and the actuator poll each other's pub-sub data (shared
    /// memory, no system call per tick), spinning briefly and then yielding
    /// the CPU between polls (`sched_yield`), so four processes on two cores
    /// still all make progress; the ECU still blocks (it is due on one tick
    /// in ten). Same messages as `event`: bit-identical results.
    Spin,
}

impl LockstepWait {
    pub fn name(self) -> &'static str {
        match self {
            LockstepWait::Event => "event",
            LockstepWait::Spin => "spin",
        }
    }
}

/// Whether a realtime run takes the RT layout by default where the user is
/// permitted it (`[timing] rt`; the rig decides, see `rigs::rt_permission`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RtDefault {
    /// SCHED_FIFO (rate-monotonic below 80) and mlockall where permitted.
    #[default]
    Auto,
    /// Never unless `rt_priority` is set (as `rig run --no-rt`).
    Off,
}

/// Where a realtime run with the RT layout puts its loops when no `cpus`
/// are given (`[timing] placement`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LoopPlacement {
    /// Every process on every CPU: the scheduler may move a loop off a
    /// stalled vCPU (PERFORMANCE.md: the false-INVALID rate measured both ways).
    #[default]
    Unpinned,
    /// Plant, actuator and ECU on the CPU the device interrupts spare, the
    /// logger on the others, where the interrupts are lopsided (the usual
    /// RT layout; `rig_run::cpu_placement`).
    QuietCpu,
}

/// One process's overrides (`[timing.plant]`, ...): every field left out
/// falls back to `[timing]` or the default layout ([`TimingSpec::for_process`]).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ProcessTimingSpec {
    /// SCHED_FIFO priority (1..=99).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rt_priority: Option<i32>,
    /// CPU affinity.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub cpus: Option<Vec<usize>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub mlockall: Option<bool>,
    /// Timer slack [ns].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub timer_slack_ns: Option<u64>,
    /// Sleep-then-spin tail before each deadline [µs].
    #[serde(skip_serializing_if = "Option::is_none")]
    pub spin_us: Option<u64>,
    /// Offset of the loop's deadlines: `start + k·period + phase` [µs], < period.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub phase_us: Option<u64>,
    /// This loop's overrun policy (default: `[timing] overrun`), e.g. only
    /// the plant may halt the run.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub overrun: Option<OverrunPolicy>,
}

/// The resolved timing of one process: what it requests from the OS and the
/// phase of its deadlines (`summary.rt.requested.<process>`).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ProcessTiming {
    #[serde(flatten)]
    pub knobs: RtKnobs,
    /// Phase of the deadlines after `start + k·period` [µs].
    pub phase_us: u64,
}

impl ProcessTiming {
    pub fn phase_ns(&self) -> u64 {
        self.phase_us.saturating_mul(1000)
    }
}

/// Timing options of a run (`[timing]` in a scenario, with per-process
/// sections `[timing.plant]` etc.; see the module docs for the layout).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TimingSpec {
    /// SCHED_FIFO priority of the highest loop (the plant); the others follow
    /// rate-monotonically unless they set their own (1..=99).
    pub rt_priority: Option<i32>,
    /// CPU affinity for every process without its own `cpus`.
    pub cpus: Option<Vec<usize>>,
    /// mlockall in every loop process without its own setting.
    pub mlockall: bool,
    /// Timer slack [ns].
    pub timer_slack_ns: Option<u64>,
    /// Sleep-then-spin tail before each deadline [µs] (loops only, never the logger).
    pub spin_us: u64,
    /// Overrun policy: "ignore", "tolerate N", "halt".
    pub overrun: OverrunPolicy,
    /// Start-up grace: misses in the first cycles are counted but never halt.
    pub grace_cycles: u64,
    /// How lockstep processes wait for each other: "event" or "spin".
    pub lockstep_wait: LockstepWait,
    /// PM QoS CPU wake-up latency limit the rig holds during a run [µs]
    /// (`/dev/cpu_dma_latency`, as cyclictest): 0 keeps idle CPUs polling.
    /// Absent: 0 when `rt_priority` is set (the real-time layout), else
    /// untouched; −1: never request it.
    pub cpu_dma_latency_us: Option<i32>,
    /// Realtime loops record every cycle's wake-up lateness
    /// (`wake-<process>.json` next to `run.json`, for `rig bench`'s timeline).
    pub wake_log: bool,
    /// Realtime runs without `rt_priority`: the RT layout where permitted
    /// ("auto") or not ("off").
    pub rt: RtDefault,
    /// Where the loops run when no `cpus` are given: "unpinned" or "quiet-cpu".
    pub placement: LoopPlacement,
    /// Test hook: the plant's cycle `slow_cycle` busy-waits `slow_cycle_us`
    /// (to prove the overrun policy fires). 0 = off.
    pub slow_cycle: u64,
    pub slow_cycle_us: u64,
    pub plant: ProcessTimingSpec,
    pub actuator: ProcessTimingSpec,
    pub controller: ProcessTimingSpec,
    pub viewer: ProcessTimingSpec,
}

impl Default for TimingSpec {
    fn default() -> Self {
        TimingSpec {
            rt_priority: None,
            cpus: None,
            mlockall: false,
            timer_slack_ns: None,
            spin_us: 0,
            overrun: OverrunPolicy::Ignore,
            grace_cycles: 100,
            lockstep_wait: LockstepWait::Event,
            cpu_dma_latency_us: None,
            wake_log: false,
            rt: RtDefault::Auto,
            placement: LoopPlacement::Unpinned,
            slow_cycle: 0,
            slow_cycle_us: 0,
            plant: ProcessTimingSpec::default(),
            actuator: ProcessTimingSpec::default(),
            controller: ProcessTimingSpec::default(),
            viewer: ProcessTimingSpec::default(),
        }
    }
}

impl TimingSpec {
    /// The common `[timing]` knobs as the rt module takes them.
    pub fn knobs(&self) -> RtKnobs {
        RtKnobs {
            rt_priority: self.rt_priority,
            cpus: self.cpus.clone(),
            mlockall: self.mlockall,
            timer_slack_ns: self.timer_slack_ns,
            spin_us: self.spin_us,
        }
    }

    /// The CPU wake-up latency limit to hold during a run, if any (see the field).
    pub fn cpu_dma_latency(&self) -> Option<i32> {
        match self.cpu_dma_latency_us {
            Some(v) if v < 0 => None,
            Some(v) => Some(v),
            None => self.rt_priority.map(|_| 0),
        }
    }

    /// The override section of one process.
    pub fn section(&self, p: TimedProcess) -> &ProcessTimingSpec {
        match p {
            TimedProcess::Plant => &self.plant,
            TimedProcess::Actuator => &self.actuator,
            TimedProcess::Controller => &self.controller,
            TimedProcess::Viewer => &self.viewer,
        }
    }

    /// Resolves the timing of one process (see the module docs): its own
    /// section, else `[timing]` (priorities rate-monotonic below it), else the
    /// default layout. The logger gets only `cpus` and `timer_slack_ns`.
    pub fn for_process(&self, p: TimedProcess) -> ProcessTiming {
        let own = self.section(p);
        let cpus = own.cpus.clone().or_else(|| self.cpus.clone());
        let timer_slack_ns = own.timer_slack_ns.or(self.timer_slack_ns);
        if p == TimedProcess::Viewer {
            return ProcessTiming {
                knobs: RtKnobs {
                    cpus,
                    timer_slack_ns,
                    ..RtKnobs::default()
                },
                phase_us: 0,
            };
        }
        ProcessTiming {
            knobs: RtKnobs {
                rt_priority: own.rt_priority.or_else(|| {
                    self.rt_priority
                        .and_then(|top| p.rate_monotonic_priority(top))
                }),
                cpus,
                mlockall: own.mlockall.unwrap_or(self.mlockall),
                timer_slack_ns,
                spin_us: own.spin_us.unwrap_or(self.spin_us),
            },
            phase_us: own.phase_us.unwrap_or_else(|| p.default_phase_us()),
        }
    }

    /// The overrun policy of one loop: its own `overrun`, else `[timing]`'s.
    pub fn overrun_for(&self, p: TimedProcess) -> OverrunPolicy {
        self.section(p).overrun.unwrap_or(self.overrun)
    }

    /// Every process's resolved timing, keyed by name (`summary.rt.requested`).
    pub fn requested(&self) -> std::collections::BTreeMap<&'static str, ProcessTiming> {
        TimedProcess::ALL
            .iter()
            .map(|&p| (p.name(), self.for_process(p)))
            .collect()
    }

    /// Checks everything with the default periods (plant and actuator 1 ms,
    /// controller 10 ms); see [`validate_with_periods`](Self::validate_with_periods).
    pub fn validate(&self) -> Result<(), FieldError> {
        self.validate_with_periods(PLANT_PERIOD_NS, CONTROLLER_PERIOD_NS)
    }

    /// Checks the values before anything runs; the error names the field
    /// (`timing.plant.phase_us: ...`). A phase must be shorter than the
    /// loop's period; the logger takes no priority, spin, phase or mlockall.
    pub fn validate_with_periods(
        &self,
        plant_period_ns: u64,
        controller_period_ns: u64,
    ) -> Result<(), FieldError> {
        self.knobs().validate().map_err(|e| e.under("timing"))?;
        if self.slow_cycle_us > 1_000_000 {
            return Err(FieldError::new(
                "timing.slow_cycle_us",
                format!("at most 1000000, got {}", self.slow_cycle_us),
            ));
        }
        if let Some(v) = self.cpu_dma_latency_us {
            if !(-1..=1_000_000).contains(&v) {
                return Err(FieldError::new(
                    "timing.cpu_dma_latency_us",
                    format!("must be -1 (never request) or 0..=1000000 µs, got {v}"),
                ));
            }
        }
        for p in TimedProcess::ALL {
            let own = self.section(p);
            let name = p.name();
            let as_knobs = RtKnobs {
                rt_priority: own.rt_priority,
                cpus: own.cpus.clone(),
                mlockall: own.mlockall.unwrap_or(false),
                timer_slack_ns: own.timer_slack_ns,
                spin_us: own.spin_us.unwrap_or(0),
            };
            as_knobs
                .validate()
                .map_err(|e| e.under(&format!("timing.{name}")))?;
            if p == TimedProcess::Viewer {
                let refuse = |field: &str, why: &str| {
                    Err(FieldError::new(format!("timing.viewer.{field}"), why))
                };
                if own.rt_priority.is_some() {
                    return refuse("rt_priority", "the logger never runs real-time (it would compete with the 1 kHz loops); only cpus and timer_slack_ns apply to it");
                }
                if own.spin_us.is_some() {
                    return refuse(
                        "spin_us",
                        "the logger never spins; only cpus and timer_slack_ns apply to it",
                    );
                }
                if own.phase_us.is_some() {
                    return refuse(
                        "phase_us",
                        "the logger has no periodic loop; only cpus and timer_slack_ns apply to it",
                    );
                }
                if own.mlockall.is_some() {
                    return refuse(
                        "mlockall",
                        "not applied to the logger; only cpus and timer_slack_ns apply to it",
                    );
                }
                if own.overrun.is_some() {
                    return refuse(
                        "overrun",
                        "the logger has no periodic loop; only cpus and timer_slack_ns apply to it",
                    );
                }
                continue;
            }
            let period_ns = if p == TimedProcess::Controller {
                controller_period_ns
            } else {
                plant_period_ns
            };
            if let Some(ph) = own.phase_us {
                if ph.saturating_mul(1000) >= period_ns {
                    return Err(FieldError::new(
                        format!("timing.{name}.phase_us"),
                        format!(
                            "must be less than the {name}'s period ({} µs), got {ph}",
                            period_ns / 1000
                        ),
                    ));
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The realtime phases are the schedule's intra-tick order on the
    /// clock: every zero-lag link of the standard topology has its producer
    /// run before its consumer within the tick. The plant samples at its
    /// phase and steps at the end of the tick (its next wake-up), so a
    /// consumer of the plant's sample must come after the plant's phase and a
    /// producer for the plant's step before the tick's end.
    #[test]
    fn default_phases_follow_the_topologys_schedule() {
        use hil_core::topology::{Stage, Topology};
        let phase_ns = |t: TaskId| TimedProcess::from(t).default_phase_us() * 1000;
        let at = |s: Stage| match s {
            Stage::Sample(t) => phase_ns(t),
            Stage::Step(TaskId::Plant) => phase_ns(TaskId::Plant) + PLANT_PERIOD_NS,
            Stage::Step(t) => phase_ns(t),
        };
        let topology = Topology::standard(CONTROLLER_PERIOD_NS / PLANT_PERIOD_NS);
        let schedule = topology.schedule().unwrap();
        let mut links = 0;
        for consumer in schedule.stages {
            for producer in topology.zero_lag_producers(consumer) {
                links += 1;
                assert!(
                    at(producer) < at(consumer),
                    "{producer:?} at {} ns must run before {consumer:?} at {} ns",
                    at(producer),
                    at(consumer)
                );
            }
        }
        assert!(
            links >= 3,
            "the standard topology's zero-lag links: {links}"
        );
    }

    fn parse(text: &str) -> Result<TimingSpec, String> {
        let t: TimingSpec = toml::from_str(text).map_err(|e| e.to_string())?;
        t.validate().map_err(|e| e.to_string())?;
        Ok(t)
    }

    #[test]
    fn a_loop_can_have_its_own_overrun_policy() {
        let t = parse("overrun = \"tolerate 3\"\n[plant]\noverrun = \"halt\"").unwrap();
        assert_eq!(t.overrun_for(TimedProcess::Plant), OverrunPolicy::Halt);
        for p in [TimedProcess::Actuator, TimedProcess::Controller] {
            assert_eq!(t.overrun_for(p), OverrunPolicy::Tolerate(3), "{p:?}");
        }
        let e = parse("[viewer]\noverrun = \"halt\"").unwrap_err();
        assert!(e.starts_with("timing.viewer.overrun:"), "{e}");
    }

    #[test]
    fn default_layout_has_phases_and_no_rt() {
        let t = parse("").unwrap();
        let plant = t.for_process(TimedProcess::Plant);
        let ctrl = t.for_process(TimedProcess::Controller);
        let act = t.for_process(TimedProcess::Actuator);
        assert_eq!((plant.phase_us, ctrl.phase_us, act.phase_us), (0, 300, 600));
        for p in TimedProcess::ALL {
            assert_eq!(t.for_process(p).knobs.rt_priority, None, "{p:?}");
        }
        assert_eq!(t.lockstep_wait, LockstepWait::Event);
        assert_eq!(
            t.cpu_dma_latency(),
            None,
            "no PM QoS request without the real-time layout"
        );
    }

    #[test]
    fn common_priority_becomes_rate_monotonic_and_the_logger_stays_normal() {
        let t = parse("rt_priority = 80\nspin_us = 150\ncpus = [1]").unwrap();
        let prio = |p| t.for_process(p).knobs.rt_priority;
        assert_eq!(prio(TimedProcess::Plant), Some(80));
        assert_eq!(prio(TimedProcess::Actuator), Some(79));
        assert_eq!(prio(TimedProcess::Controller), Some(70));
        assert_eq!(prio(TimedProcess::Viewer), None);
        let v = t.for_process(TimedProcess::Viewer);
        assert_eq!(v.knobs.spin_us, 0, "the logger never spins");
        assert_eq!(
            v.knobs.cpus,
            Some(vec![1]),
            "cpus are the common default for everyone"
        );
        assert_eq!(t.for_process(TimedProcess::Controller).knobs.spin_us, 150);
        assert_eq!(
            t.cpu_dma_latency(),
            Some(0),
            "the real-time layout keeps idle CPUs polling"
        );
        assert_eq!(
            parse("rt_priority = 80\ncpu_dma_latency_us = -1")
                .unwrap()
                .cpu_dma_latency(),
            None
        );
        assert_eq!(
            parse("cpu_dma_latency_us = 20").unwrap().cpu_dma_latency(),
            Some(20)
        );
        // low priorities never go below 1
        let t = parse("rt_priority = 5").unwrap();
        assert_eq!(
            t.for_process(TimedProcess::Controller).knobs.rt_priority,
            Some(1)
        );
    }

    #[test]
    fn per_process_sections_override_field_by_field() {
        let t = parse(
            "rt_priority = 80\nspin_us = 100\nmlockall = true\nlockstep_wait = \"spin\"\n[plant]\n",
        )
        .unwrap();
        assert_eq!(t.lockstep_wait, LockstepWait::Spin);
        let t2: TimingSpec = toml::from_str(
            "rt_priority = 80\nspin_us = 100\n[plant]\nphase_us = 50\ncpus = [1]\n[controller]\nrt_priority = 40\nspin_us = 0\nmlockall = true\n[viewer]\ncpus = [0]\n",
        )
        .unwrap();
        t2.validate().unwrap();
        let plant = t2.for_process(TimedProcess::Plant);
        assert_eq!(
            (
                plant.phase_us,
                plant.knobs.cpus.clone(),
                plant.knobs.spin_us,
                plant.knobs.rt_priority
            ),
            (50, Some(vec![1]), 100, Some(80))
        );
        let ctrl = t2.for_process(TimedProcess::Controller);
        assert_eq!(
            (
                ctrl.knobs.rt_priority,
                ctrl.knobs.spin_us,
                ctrl.knobs.mlockall,
                ctrl.phase_us
            ),
            (Some(40), 0, true, 300)
        );
        assert_eq!(t2.for_process(TimedProcess::Actuator).knobs.cpus, None);
        assert_eq!(
            t2.for_process(TimedProcess::Viewer).knobs.cpus,
            Some(vec![0])
        );
        assert!(t.for_process(TimedProcess::Plant).knobs.mlockall);
        let req = t2.requested();
        assert_eq!(
            req.keys().copied().collect::<Vec<_>>(),
            vec!["actuator", "controller", "plant", "viewer"]
        );
        // requested serialises flat: {rt_priority, cpus, ..., phase_us}
        let v = serde_json::to_value(&req["plant"]).unwrap();
        assert_eq!(v["phase_us"], 50);
        assert_eq!(v["rt_priority"], 80);
    }

    #[test]
    fn bad_timing_names_the_field() {
        let cases = [
            (
                "[actuator]\nphase_us = 1000",
                "timing.actuator.phase_us: must be less than the actuator's period (1000 µs)",
            ),
            (
                "[controller]\nphase_us = 10000",
                "timing.controller.phase_us: must be less than the controller's period (10000 µs)",
            ),
            ("[plant]\nrt_priority = 0", "timing.plant.rt_priority:"),
            ("[controller]\ncpus = []", "timing.controller.cpus:"),
            (
                "[viewer]\nrt_priority = 10",
                "timing.viewer.rt_priority: the logger never runs real-time",
            ),
            ("[viewer]\nspin_us = 10", "timing.viewer.spin_us:"),
            ("[viewer]\nphase_us = 10", "timing.viewer.phase_us:"),
            ("rt_priority = 100", "timing.rt_priority:"),
            ("cpu_dma_latency_us = -5", "timing.cpu_dma_latency_us:"),
        ];
        for (text, want) in cases {
            let e = parse(text).unwrap_err();
            assert!(e.starts_with(want), "{text:?}: got {e:?}, want {want:?}");
        }
        // unknown names are rejected by the parser
        for text in [
            "lockstep_wait = \"poll\"",
            "[ecu]\nrt_priority = 1",
            "phase_us = 10",
            "[plant]\nphase = 1",
        ] {
            assert!(
                toml::from_str::<TimingSpec>(text).is_err(),
                "{text:?} must not parse"
            );
        }
        // a shorter ECU period tightens its phase limit
        let t: TimingSpec = toml::from_str("[controller]\nphase_us = 1500").unwrap();
        assert!(t.validate().is_ok());
        assert!(t
            .validate_with_periods(PLANT_PERIOD_NS, 1_000_000)
            .unwrap_err()
            .key
            .starts_with("timing.controller.phase_us"));
    }
}
