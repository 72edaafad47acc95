//! `rig run --external controller|actuator`: the rig does not spawn that
//! process. An external one — an ECU under test, a bench actuator — attaches
//! to the run's iceoryx2 namespace and speaks the bus ABI (`docs/bus.md`,
//! `bus/include/clutch_hil_bus.h`). The rig tells it where to connect
//! (printed, and `connect.json` in the run folder), waits up to
//! `--connect-timeout` for its ports, then runs as usual, watching what the
//! external process publishes: messages received, rejected (with the reason,
//! printed once per kind), the sample age it reports, silences.
//!
//! The orchestrator only asks three things of this module: whether to spawn
//! a process ([`spawns`]), whether the external ports are there
//! ([`connected`]), and an [`Observer`] to poll in its watch loop.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use hil_bus::msg::{
    self, ActuatorState, ClutchCommand, Header, Percentiles, RejectReason, Validate, ABI_VERSION,
};
use hil_bus::services::{self, topic, Bus, Topic, TopicSubscriber};
use iceoryx2::service::port_factory::PortFactory as _;
use serde::{Deserialize, Serialize};

use crate::error::bad;
use crate::summary::{ExternalReport, FaultKind, Process};

/// A process role an external program can take over.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    Controller,
    Actuator,
}

impl Role {
    pub fn parse(s: &str) -> anyhow::Result<Role> {
        match s {
            "controller" | "controller-rt" | "ecu" => Ok(Role::Controller),
            "actuator" | "actuator-model" => Ok(Role::Actuator),
            other => Err(bad(format!(
                "--external {other}: expected controller or actuator"
            ))),
        }
    }
    /// The sibling binary the rig would otherwise spawn.
    pub fn process(self) -> &'static str {
        match self {
            Role::Controller => "controller-rt",
            Role::Actuator => "actuator-model",
        }
    }
    pub fn name(self) -> &'static str {
        self.process_kind().name()
    }
    /// The rig process this role replaces.
    pub fn process_kind(self) -> Process {
        match self {
            Role::Controller => Process::Controller,
            Role::Actuator => Process::Actuator,
        }
    }
    /// The topic the external process publishes (what the rig waits for).
    fn output(self) -> &'static str {
        match self {
            Role::Controller => topic::ControllerCommand::SPEC.name,
            Role::Actuator => topic::ActuatorState::SPEC.name,
        }
    }
    /// Topics it must subscribe to.
    fn inputs(self) -> [&'static str; 2] {
        match self {
            Role::Controller => [topic::PlantSensors::SPEC.name, topic::RigControl::SPEC.name],
            Role::Actuator => [
                topic::ControllerCommand::SPEC.name,
                topic::RigControl::SPEC.name,
            ],
        }
    }
}

/// Parses `--external` (duplicates collapse); `--connect-timeout` is checked
/// with the other run options (`orchestrate::RunOptions::validated`).
pub fn parse(external: &[String]) -> anyhow::Result<Vec<Role>> {
    let mut roles = Vec::new();
    for e in external {
        let r = Role::parse(e)?;
        if !roles.contains(&r) {
            roles.push(r);
        }
    }
    Ok(roles)
}

/// Should the rig spawn this sibling process itself?
pub fn spawns(process: &str, external: &[Role]) -> bool {
    !external.iter().any(|r| r.process() == process)
}

/// Subscribers the built-in processes put on `plant/sensors` (viewer, and
/// the controller and actuator unless external; an external controller must
/// subscribe too, an external actuator need not).
pub fn expected_sensor_subscribers(external: &[Role]) -> usize {
    1 + 1 + usize::from(spawns(Role::Actuator.process(), external))
}

/// Are the external processes' ports there? Each must publish its output
/// topic (the subscriber counts are checked by the orchestrator as for
/// built-in processes).
pub fn connected(bus: &Bus, external: &[Role]) -> bool {
    external.iter().all(|r| match r {
        Role::Controller => bus
            .topic::<topic::ControllerCommand>()
            .is_ok_and(|t| t.dynamic_config().number_of_publishers() >= 1),
        Role::Actuator => bus
            .topic::<topic::ActuatorState>()
            .is_ok_and(|t| t.dynamic_config().number_of_publishers() >= 1),
    })
}

/// The one-line error when nothing connected in time.
pub fn not_connected_error(
    external: &[Role],
    timeout_s: f64,
    connect_json: &Path,
) -> anyhow::Error {
    let what: Vec<String> = external
        .iter()
        .map(|r| {
            format!(
                "external {} (publisher on {}, subscribers on {})",
                r.name(),
                r.output(),
                r.inputs().join(", ")
            )
        })
        .collect();
    anyhow::anyhow!(
        "nothing connected within {timeout_s} s: expected {} (see {})",
        what.join(" and "),
        connect_json.display()
    )
}

/// One service as an external process must open it.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ServiceInfo {
    pub name: String,
    pub type_name: String,
    pub size: usize,
    pub alignment: usize,
    pub history_size: usize,
    pub subscriber_max_buffer_size: usize,
    pub max_publishers: usize,
    pub max_subscribers: usize,
    pub max_nodes: usize,
}

fn service<T: Topic>() -> ServiceInfo {
    let s = T::SPEC;
    ServiceInfo {
        name: s.name.into(),
        // SAFETY: type_name() only returns a &'static str.
        type_name: unsafe { <T::Payload as iceoryx2::prelude::ZeroCopySend>::type_name() }.into(),
        size: std::mem::size_of::<T::Payload>(),
        alignment: std::mem::align_of::<T::Payload>(),
        history_size: s.history_size,
        subscriber_max_buffer_size: s.subscriber_max_buffer_size,
        max_publishers: s.max_publishers,
        max_subscribers: s.max_subscribers,
        max_nodes: s.max_nodes,
    }
}

/// What an external process needs to attach (`connect.json`).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct ConnectInfo {
    pub abi_version: u32,
    pub instance: String,
    /// iceoryx2 config: `global.root-path` and `global.prefix`.
    pub iceoryx2_root_path: String,
    pub iceoryx2_prefix: String,
    pub session_id: u64,
    pub mode: String,
    /// The resolved run spec (parameters an ECU may calibrate from).
    pub spec: PathBuf,
    pub external: Vec<String>,
    pub connect_timeout_s: f64,
    pub plant_period_ns: u64,
    pub controller_period_ns: u64,
    pub services: Vec<ServiceInfo>,
    /// Lockstep event services: name → (notifier → listener).
    pub events: Vec<(String, String)>,
    pub event_id_stop: usize,
    pub tick_event_id_modulus: u64,
}

#[allow(clippy::too_many_arguments)]
pub fn connect_info(
    cfg: &iceoryx2::config::Config,
    instance: &str,
    session_id: u64,
    mode: &str,
    spec: &Path,
    external: &[Role],
    connect_timeout_s: f64,
    controller_period_ns: u64,
) -> ConnectInfo {
    use services::events;
    ConnectInfo {
        abi_version: ABI_VERSION,
        instance: instance.into(),
        iceoryx2_root_path: cfg.global.root_path().to_string(),
        iceoryx2_prefix: cfg.global.prefix.to_string(),
        session_id,
        mode: mode.into(),
        spec: spec.to_path_buf(),
        external: external.iter().map(|r| r.name().to_string()).collect(),
        connect_timeout_s,
        plant_period_ns: services::PLANT_PERIOD_NS,
        controller_period_ns,
        services: vec![
            service::<topic::PlantSensors>(),
            service::<topic::PlantState>(),
            service::<topic::ActuatorState>(),
            service::<topic::ControllerCommand>(),
            service::<topic::ControllerState>(),
            service::<topic::TimingReport>(),
            service::<topic::RigControl>(),
        ],
        events: [
            (
                events::PLANT_TICK,
                "plant -> actuator (every tick), external controller",
            ),
            (
                events::CONTROLLER_TICK,
                "plant -> controller (its ticks only)",
            ),
            (events::ACTUATOR_DONE, "actuator -> plant"),
            (events::CONTROLLER_DONE, "controller -> plant"),
            (events::VIEWER_DONE, "viewer -> plant"),
        ]
        .iter()
        .map(|(e, who)| (e.name.to_string(), who.to_string()))
        .collect(),
        event_id_stop: services::EVENT_ID_STOP,
        tick_event_id_modulus: services::TICK_EVENT_ID_MODULUS,
    }
}

/// Writes `connect.json` into the run folder and tells the operator (stderr,
/// also under `--quiet`: someone has to start the external process).
pub fn announce(dir: &Path, info: &ConnectInfo, quiet: bool) -> anyhow::Result<PathBuf> {
    let path = dir.join("connect.json");
    hil_bus::files::write_atomic(
        &path,
        (serde_json::to_string_pretty(info)? + "\n").as_bytes(),
    )?;
    let who = info.external.join(" and ");
    if quiet {
        eprintln!(
            "rig: waiting up to {} s for the external {who}: connect with {}",
            info.connect_timeout_s,
            path.display()
        );
    } else {
        eprintln!(
            "rig: waiting up to {} s for the external {who} (bus ABI {}):",
            info.connect_timeout_s, info.abi_version
        );
        eprintln!(
            "  iceoryx2 root {}  prefix {}  (instance {})",
            info.iceoryx2_root_path, info.iceoryx2_prefix, info.instance
        );
        eprintln!(
            "  session {}  mode {}  plant 1 kHz, controller every {} ms",
            info.session_id,
            info.mode,
            info.controller_period_ns / 1_000_000
        );
        for s in &info.services {
            eprintln!(
                "  service {:<20} type {:<28} {} bytes",
                s.name, s.type_name, s.size
            );
        }
        eprintln!("  everything above, machine-readable: {}", path.display());
    }
    Ok(path)
}

/// A silence longer than this after the first message is recorded as a
/// fault (`external-silent`) [wall time]. The actuator's watchdog (3
/// controller periods) reacts on its own, earlier.
pub const SILENCE: Duration = Duration::from_millis(100);

trait Stamped: Copy + Validate + std::fmt::Debug + iceoryx2::prelude::ZeroCopySend + 'static {
    fn header(&self) -> &Header;
}
impl Stamped for ClutchCommand {
    fn header(&self) -> &Header {
        &self.header
    }
}
impl Stamped for ActuatorState {
    fn header(&self) -> &Header {
        &self.header
    }
}

struct Watch<T: Stamped> {
    sub: TopicSubscriber<T>,
    report: ExternalReport,
    ages_ns: Vec<u64>,
    last_rx: Option<Instant>,
    silent: bool,
}

impl<T: Stamped> Watch<T> {
    /// Drains the subscriber; returns a fault (kind, detail) when a silence starts or ends.
    fn poll(&mut self, session: u64, now: Instant) -> Option<(FaultKind, String)> {
        loop {
            let s = match self.sub.receive() {
                Ok(Some(s)) => s,
                Ok(None) => break,
                Err(e) => {
                    // Counted as a rejected message, its reason kept once.
                    self.report.rejected += 1;
                    if self
                        .report
                        .reject_reasons
                        .iter()
                        .all(|r| !r.starts_with("receive"))
                    {
                        self.report
                            .reject_reasons
                            .push(format!("receive failed on {}: {e:?}", self.report.topic));
                    }
                    break;
                }
            };
            let v = *s.payload();
            self.report.received += 1;
            match v.validate(session) {
                Ok(()) => {
                    self.report.accepted += 1;
                    let h = v.header();
                    if h.sent_ns >= h.plant_stamp_ns && h.plant_stamp_ns > 0 {
                        self.ages_ns.push(h.sent_ns - h.plant_stamp_ns);
                    }
                    if let Some(last) = self.last_rx {
                        let gap = (now - last).as_secs_f64() * 1e3;
                        self.report.max_gap_ms =
                            Some(self.report.max_gap_ms.map_or(gap, |g: f64| g.max(gap)));
                    }
                    self.last_rx = Some(now);
                }
                Err(r) => self.reject(r),
            }
        }
        match self.last_rx {
            Some(last) if !self.silent && now - last > SILENCE => {
                self.silent = true;
                Some((
                    FaultKind::ExternalSilent,
                    format!(
                        "no valid message on {} for {} ms",
                        self.report.topic,
                        SILENCE.as_millis()
                    ),
                ))
            }
            Some(last) if self.silent && now - last < SILENCE => {
                self.silent = false;
                Some((
                    FaultKind::ExternalResumed,
                    format!("{} again", self.report.topic),
                ))
            }
            _ => None,
        }
    }

    fn reject(&mut self, r: RejectReason) {
        self.report.rejected += 1;
        let first = match r {
            RejectReason::AbiVersion { .. } => {
                self.report.rejected_abi_version += 1;
                self.report.rejected_abi_version == 1
            }
            RejectReason::WrongSession { .. } => {
                self.report.rejected_session += 1;
                self.report.rejected_session == 1
            }
            _ => {
                self.report.rejected_invalid += 1;
                self.report.rejected_invalid == 1
            }
        };
        if first {
            let line = format!(
                "refused {} from the external {}: {r}",
                self.report.topic, self.report.process
            );
            eprintln!("rig: {line} (counted in summary.json external.rejected)");
            self.report.reject_reasons.push(line);
        }
    }

    fn finish(mut self) -> ExternalReport {
        if !self.ages_ns.is_empty() {
            self.ages_ns.sort_unstable();
            let q = |p: f64| {
                self.ages_ns[((self.ages_ns.len() - 1) as f64 * p).round() as usize] as f64 * 1e-3
            };
            self.report.sample_age_us = Some(Percentiles {
                min: q(0.0),
                p50: q(0.5),
                p99: q(0.99),
                p999: q(0.999),
                max: q(1.0),
            });
        }
        self.report
    }
}

enum AnyWatch {
    Command(Watch<ClutchCommand>),
    Actuator(Watch<ActuatorState>),
}

/// Watches the output topic of every external process.
pub struct Observer {
    session: u64,
    watches: Vec<AnyWatch>,
}

impl Observer {
    /// Subscribes before the external process connects, so nothing it sends is missed.
    pub fn new(bus: &Bus, session: u64, external: &[Role]) -> anyhow::Result<Observer> {
        let mut watches = Vec::new();
        for r in external {
            let report = ExternalReport {
                process: r.process_kind(),
                topic: r.output().into(),
                ..Default::default()
            };
            let e = |e: services::BusError| anyhow::anyhow!("{e}");
            watches.push(match r {
                Role::Controller => AnyWatch::Command(Watch {
                    sub: bus.subscriber::<topic::ControllerCommand>().map_err(e)?,
                    report,
                    ages_ns: Vec::new(),
                    last_rx: None,
                    silent: false,
                }),
                Role::Actuator => AnyWatch::Actuator(Watch {
                    sub: bus.subscriber::<topic::ActuatorState>().map_err(e)?,
                    report,
                    ages_ns: Vec::new(),
                    last_rx: None,
                    silent: false,
                }),
            });
        }
        Ok(Observer { session, watches })
    }

    /// The external ports are there: record when.
    pub fn mark_connected(&mut self, after: Duration) {
        for w in &mut self.watches {
            match w {
                AnyWatch::Command(w) => w.report.connected_after_s = Some(after.as_secs_f64()),
                AnyWatch::Actuator(w) => w.report.connected_after_s = Some(after.as_secs_f64()),
            }
        }
    }

    /// Drain everything new; returns faults (process, kind, detail) to record.
    pub fn poll(&mut self) -> Vec<(Process, FaultKind, String)> {
        let now = Instant::now();
        let mut out = Vec::new();
        for w in &mut self.watches {
            let (process, f) = match w {
                AnyWatch::Command(w) => (w.report.process, w.poll(self.session, now)),
                AnyWatch::Actuator(w) => (w.report.process, w.poll(self.session, now)),
            };
            if let Some((kind, detail)) = f {
                out.push((process, kind, detail));
            }
        }
        out
    }

    /// The reports; `has_timing(process)` tells whether it sent a timing report.
    pub fn finish(self, has_timing: impl Fn(msg::ProcessKind) -> bool) -> Vec<ExternalReport> {
        self.watches
            .into_iter()
            .map(|w| match w {
                AnyWatch::Command(w) => {
                    let mut r = w.finish();
                    r.timing_report = has_timing(msg::ProcessKind::Controller);
                    r
                }
                AnyWatch::Actuator(w) => {
                    let mut r = w.finish();
                    r.timing_report = has_timing(msg::ProcessKind::Actuator);
                    r
                }
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn roles_parse_and_decide_what_is_spawned() {
        let roles = parse(&["controller".into(), "ecu".into()]).unwrap();
        assert_eq!(roles, vec![Role::Controller]);
        assert!(!spawns("controller-rt", &roles));
        assert!(spawns("actuator-model", &roles));
        assert!(spawns("plant-rt", &roles));
        assert_eq!(expected_sensor_subscribers(&roles), 3);
        assert_eq!(expected_sensor_subscribers(&[Role::Actuator]), 2);
        let e = parse(&["plant".into()]).unwrap_err();
        assert!(e.to_string().starts_with("--external plant:"), "{e}");
    }
}
