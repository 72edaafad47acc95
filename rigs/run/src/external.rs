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

use hil_bus::services::{self, topic, Bus, Topic, TopicSubscriber};
use hil_core::msg::{
    ActuatorState, ClutchCommand, HasHeader, Percentiles, RejectReason, Validate, ABI_VERSION,
};
use iceoryx2::service::port_factory::PortFactory as _;

use crate::error::bad;
use crate::summary::{ExternalNode, ExternalReport, FaultKind, Process};
use hil_bus::connect::ConnectInfo;
use hil_core::topology::TaskId;

/// A process role an external program can take over.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Role {
    Controller,
    Actuator,
}

impl Role {
    /// By any name [`hil_core::tasks::TASKS`] gives an external-capable
    /// task (short name, binary, alias such as `ecu`).
    pub fn parse(s: &str) -> anyhow::Result<Role> {
        match TaskId::external_by_name(s) {
            Some(TaskId::Controller) => Ok(Role::Controller),
            Some(TaskId::Actuator) => Ok(Role::Actuator),
            _ => Err(bad(format!(
                "--external {s}: expected {}",
                external_names().join(" or ")
            ))),
        }
    }
    /// The task it takes over.
    pub fn task(self) -> TaskId {
        match self {
            Role::Controller => TaskId::Controller,
            Role::Actuator => TaskId::Actuator,
        }
    }
    /// The sibling binary the rig would otherwise spawn.
    pub fn process(self) -> &'static str {
        self.task().binary()
    }
    pub fn name(self) -> &'static str {
        self.task().name()
    }
    /// The rig process this role replaces.
    pub fn process_kind(self) -> Process {
        Process::from(self.task())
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

/// The short names of the tasks an external program may take over.
fn external_names() -> Vec<&'static str> {
    hil_core::tasks::TASKS
        .iter()
        .filter(|t| t.external.is_some())
        .map(|t| t.name)
        .collect()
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

/// Names the run after its external processes: the controller becomes
/// `external` (summary, run.json, recording name, run folder) and
/// `spec.external` records what the rig knows of each before it connects.
pub fn mark_spec(spec: &mut crate::spec::RunSpec, external: &[Role], connect_timeout_s: f64) {
    let tick_ns = hil_core::run_file::tick_ns(spec.params.sim.tick_s);
    // Validated at resolve time: a whole number of plant ticks.
    let ecu_ticks = spec
        .ecu_period_ticks(spec.params.sim.tick_s)
        .expect("the ECU period was validated when the spec was resolved");
    let ecu_ns = ecu_ticks * tick_ns;
    spec.external = external
        .iter()
        .map(|r| crate::spec::ExternalSpec {
            role: r.name().into(),
            abi_version: ABI_VERSION,
            period_ns: match r {
                Role::Controller => ecu_ns,
                Role::Actuator => tick_ns,
            },
            connect_timeout_s,
        })
        .collect();
    if external.contains(&Role::Controller) {
        spec.controller = crate::spec::EXTERNAL_CONTROLLER.into();
    }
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

/// What an external process publishes and the rig watches.
trait Watched:
    Copy + HasHeader + Validate + std::fmt::Debug + iceoryx2::prelude::ZeroCopySend + 'static
{
}
impl Watched for ClutchCommand {}
impl Watched for ActuatorState {}

struct Watch<T: Watched> {
    sub: TopicSubscriber<T>,
    report: ExternalReport,
    ages_ns: Vec<u64>,
    /// Plant ticks of the accepted messages, in arrival order (for the rate).
    ticks: Vec<u64>,
    last_rx: Option<Instant>,
    silent: bool,
}

impl<T: Watched> Watch<T> {
    fn new(sub: TopicSubscriber<T>, report: ExternalReport) -> Self {
        Watch {
            sub,
            report,
            ages_ns: Vec::new(),
            ticks: Vec::new(),
            last_rx: None,
            silent: false,
        }
    }
}

impl<T: Watched> Watch<T> {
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
            if self.report.abi_version.is_none() {
                self.report.abi_version = Some(v.header().abi_version);
            }
            match v.validate(session) {
                Ok(()) => {
                    self.report.accepted += 1;
                    let h = v.header();
                    self.ticks.push(h.tick);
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

    fn finish(mut self, tick_s: f64, duration_s: f64) -> ExternalReport {
        if let Some(&last) = self.ticks.last() {
            self.report.last_accepted_t_s = Some(last as f64 * tick_s);
            if duration_s > 0.0 {
                self.report.rate_hz = Some(self.report.accepted as f64 / duration_s);
            }
            // The median step between the plant ticks it answered (hold
            // commands before the first sample carry tick 0 and are skipped).
            let mut steps: Vec<u64> = self
                .ticks
                .windows(2)
                .filter(|w| w[0] > 0 && w[1] > w[0])
                .map(|w| w[1] - w[0])
                .collect();
            if !steps.is_empty() {
                steps.sort_unstable();
                self.report.period_ms = Some(steps[steps.len() / 2] as f64 * tick_s * 1e3);
            }
        }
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
                Role::Controller => AnyWatch::Command(Watch::new(
                    bus.subscriber::<topic::ControllerCommand>().map_err(e)?,
                    report,
                )),
                Role::Actuator => AnyWatch::Actuator(Watch::new(
                    bus.subscriber::<topic::ActuatorState>().map_err(e)?,
                    report,
                )),
            });
        }
        Ok(Observer { session, watches })
    }

    /// The external ports are there: record when, and whose they are.
    pub fn mark_connected(&mut self, bus: &Bus, after: Duration) {
        for w in &mut self.watches {
            let report = match w {
                AnyWatch::Command(w) => &mut w.report,
                AnyWatch::Actuator(w) => &mut w.report,
            };
            report.connected_after_s = Some(after.as_secs_f64());
            report.node = match report.process {
                Process::Controller => publisher_node::<topic::ControllerCommand>(bus),
                _ => publisher_node::<topic::ActuatorState>(bus),
            };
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

    /// The reports; `has_timing(process)` tells whether it sent a timing
    /// report; `tick_s` and `duration_s` (simulated) give its rates.
    pub fn finish(
        self,
        has_timing: impl Fn(hil_core::topology::TaskId) -> bool,
        tick_s: f64,
        duration_s: f64,
    ) -> Vec<ExternalReport> {
        self.watches
            .into_iter()
            .map(|w| match w {
                AnyWatch::Command(w) => {
                    let mut r = w.finish(tick_s, duration_s);
                    r.timing_report = has_timing(hil_core::topology::TaskId::Controller);
                    r
                }
                AnyWatch::Actuator(w) => {
                    let mut r = w.finish(tick_s, duration_s);
                    r.timing_report = has_timing(hil_core::topology::TaskId::Actuator);
                    r
                }
            })
            .collect()
    }
}

/// The iceoryx2 node behind the (first) publisher on topic `T` that is not
/// the rig's own: name, pid and executable from iceoryx2's node registry.
fn publisher_node<T: Topic>(bus: &Bus) -> Option<ExternalNode> {
    use iceoryx2::node::{NodeState, NodeView as _};
    use iceoryx2::prelude::CallbackProgression;
    let own = *bus.node().id();
    let mut ids = Vec::new();
    bus.topic::<T>()
        .ok()?
        .dynamic_config()
        .list_publishers(|p| {
            if p.node_id != own {
                ids.push(p.node_id);
            }
            CallbackProgression::Continue
        });
    let mut found = None;
    let _ = iceoryx2::node::Node::<iceoryx2::service::ipc::Service>::list(bus.config(), |n| {
        if let NodeState::Alive(v) = &n {
            if ids.contains(v.id()) {
                if let Some(d) = v.details() {
                    found = Some(ExternalNode {
                        name: d.name().as_str().to_string(),
                        pid: d.process_id().value(),
                        executable: d.executable().to_string(),
                    });
                    return CallbackProgression::Stop;
                }
            }
        }
        CallbackProgression::Continue
    });
    found
}

/// Why a run whose external processes connected is refused: one line per
/// process none of whose messages was accepted, naming the counts.
pub fn refusal(reports: &[ExternalReport]) -> Option<String> {
    let lines: Vec<String> = reports
        .iter()
        .filter(|r| r.connected_after_s.is_some() && r.accepted == 0)
        .map(|r| {
            if r.received == 0 {
                return format!(
                    "the external {} connected but sent no message on {}",
                    r.process, r.topic
                );
            }
            let first = r
                .reject_reasons
                .first()
                .map_or(String::new(), |w| format!(" (first: {w})"));
            format!(
                "the external {} connected but none of its {} messages on {} was accepted: {} rejected ({} bus ABI version, {} session, {} invalid){first}",
                r.process,
                r.received,
                r.topic,
                r.rejected,
                r.rejected_abi_version,
                r.rejected_session,
                r.rejected_invalid
            )
        })
        .collect();
    (!lines.is_empty()).then(|| lines.join("; "))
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

    #[test]
    fn a_connected_process_with_nothing_accepted_is_a_refusal_naming_the_counts() {
        let report = |received: u64, accepted: u64, abi: u64, session: u64| ExternalReport {
            process: Process::Controller,
            topic: "controller/command".into(),
            connected_after_s: Some(0.5),
            received,
            accepted,
            rejected: abi + session,
            rejected_abi_version: abi,
            rejected_session: session,
            rejected_invalid: 0,
            reject_reasons: Vec::new(),
            sample_age_us: None,
            max_gap_ms: None,
            timing_report: false,
            node: None,
            abi_version: None,
            rate_hz: None,
            period_ms: None,
            last_accepted_t_s: None,
        };
        assert_eq!(refusal(&[report(700, 700, 0, 0)]), None);
        assert_eq!(
            refusal(&[report(700, 1, 0, 699)]),
            None,
            "one accepted: not refused"
        );
        let line = refusal(&[report(200, 0, 200, 0)]).unwrap();
        assert_eq!(line, "the external controller connected but none of its 200 messages on controller/command was accepted: 200 rejected (200 bus ABI version, 0 session, 0 invalid)");
        assert_eq!(
            refusal(&[report(0, 0, 0, 0)]).unwrap(),
            "the external controller connected but sent no message on controller/command"
        );
        // Never connected: that is the connect timeout's error, not a refusal.
        let mut absent = report(0, 0, 0, 0);
        absent.connected_after_s = None;
        assert_eq!(refusal(&[absent]), None);
    }

    /// The digits right after each occurrence of `pat` in `text`.
    fn numbers_after(text: &str, pat: &str) -> Vec<u64> {
        text.match_indices(pat)
            .filter_map(|(i, _)| {
                let rest = &text[i + pat.len()..];
                let digits: String = rest.chars().take_while(char::is_ascii_digit).collect();
                digits.parse().ok()
            })
            .collect()
    }

    /// docs/bus.md is an interface: checked against the code where it can be.
    #[test]
    fn bus_md_documents_every_connect_json_key_the_abi_and_only_real_services() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../docs/bus.md");
        let doc = std::fs::read_to_string(&path).unwrap();
        let info = hil_bus::connect::connect_info(
            &iceoryx2::config::Config::default(),
            "rig0",
            1,
            "realtime",
            Path::new("run.json"),
            &[TaskId::Controller],
            30.0,
            services::CONTROLLER_PERIOD_NS,
        );
        let v = serde_json::to_value(&info).unwrap();
        // Every key connect.json has, nested ones included.
        let mut keys: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
        keys.extend(v["services"][0].as_object().unwrap().keys().cloned());
        keys.extend(v["events"][0].as_object().unwrap().keys().cloned());
        for k in &keys {
            assert!(
                doc.contains(&format!("`{k}`")),
                "{}: the connect.json key `{k}` is not documented",
                path.display()
            );
        }
        // The constants the table quotes.
        for (key, value) in [
            ("abi_version", u64::from(ABI_VERSION)),
            ("event_id_stop", services::EVENT_ID_STOP as u64),
            ("tick_event_id_modulus", services::TICK_EVENT_ID_MODULUS),
        ] {
            let row = doc
                .lines()
                .find(|l| l.starts_with(&format!("| `{key}` |")))
                .unwrap_or_else(|| panic!("{}: no table row for `{key}`", path.display()));
            assert!(
                row.contains(&format!("({value})")),
                "{row}: the code says {value}"
            );
        }
        // Every ABI version the document says the rig speaks is the code's
        // (the refusal example's "bus ABI version 9" is of a wrong peer).
        let quoted: Vec<u64> = ["(ABI version ", "speaks ", "ABI ", "abi_version: u32` ("]
            .iter()
            .flat_map(|p| numbers_after(&doc, p))
            .collect();
        assert!(quoted.len() >= 4, "{quoted:?}");
        for n in quoted {
            assert_eq!(
                n,
                u64::from(ABI_VERSION),
                "{}: ABI version {n} quoted",
                path.display()
            );
        }
        // Every service and event service named exists, and every one is named.
        let names: Vec<&str> = v["services"]
            .as_array()
            .unwrap()
            .iter()
            .chain(v["events"].as_array().unwrap())
            .map(|s| s["name"].as_str().unwrap())
            .collect();
        assert_eq!(names.len(), 7 + services::events::ALL.len());
        let prefixes = [
            "plant/",
            "actuator/",
            "controller/",
            "timing/",
            "rig/",
            "lockstep/",
        ];
        let named: Vec<&str> = doc
            .split('`')
            .skip(1)
            .step_by(2)
            .filter(|t| {
                prefixes.iter().any(|p| t.starts_with(p))
                    && t.chars()
                        .all(|c| c.is_ascii_lowercase() || c == '_' || c == '/')
                    && t.matches('/').count() == 1
            })
            .collect();
        for n in &named {
            assert!(
                names.contains(n),
                "{}: `{n}` is no service or event service of the bus",
                path.display()
            );
        }
        for n in &names {
            assert!(
                named.contains(n),
                "{}: the service `{n}` is not documented",
                path.display()
            );
        }
    }
}
