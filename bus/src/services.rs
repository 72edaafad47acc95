//! iceoryx2 set-up shared by every process: the per-instance namespace, the
//! service names and their fixed settings, the lockstep event services, and
//! stale-resource clean-up.
//!
//! # Namespaces
//! Each rig instance has an id (`[A-Za-z0-9_-]`, 1..=32 chars). Its iceoryx2
//! [`Config`] gets the file prefix `clutch-hil.<uid>.<id>.` ([`instance_config`]),
//! so two rigs on one machine never see each other's nodes or services. The
//! `.` separators cannot occur in an id, so no instance's prefix is a prefix
//! of another's (`a` vs `a_b`).
//!
//! # Per-user runtime directory
//! Everything else a rig keeps on disk lives in the user's own
//! [`runtime_dir`] (`<tmp>/clutch-hil-<uid>/`, mode 0700, checked to be ours):
//! the iceoryx2 root (node and service records, event sockets) and the
//! instance lock files (`locks/`). iceoryx2's shared-memory segments are in
//! `/dev/shm`, named with the prefix above, which carries the uid: two users
//! running `rig0` at once never touch each other's files, and only the owner
//! (files are 0600) can attach to a rig.
//!
//! # Services
//! The iceoryx2 service *creator* fixes a service's settings and later openers
//! with stricter needs fail, so every service is built by one function here
//! ([`open_topic`], [`open_event`]) from a fixed spec; every process opens it
//! identically with `open_or_create`, in any start order.
//!
//! | service | payload | rate | publishers → subscribers |
//! |---|---|---|---|
//! | `plant/sensors` | [`msg::Sensors`](hil_core::msg::Sensors) | 1 kHz | plant → actuator, controller, viewer |
//! | `plant/state` | [`msg::PlantState`](hil_core::msg::PlantState) | 1 kHz | plant → viewer, rig |
//! | `actuator/state` | [`msg::ActuatorState`](hil_core::msg::ActuatorState) | 1 kHz | actuator → plant, viewer |
//! | `controller/command` | [`msg::ClutchCommand`](hil_core::msg::ClutchCommand) | 100 Hz | controller → actuator, plant (engine limit), viewer |
//! | `controller/state` | [`msg::ControllerState`](hil_core::msg::ControllerState) | 100 Hz | controller → viewer |
//! | `timing/report` | [`msg::TimingReport`](hil_core::msg::TimingReport) | ~1 Hz | plant, actuator, controller → rig, viewer |
//! | `rig/control` | [`msg::RigControl`](hil_core::msg::RigControl) | on change | rig → everyone |
//!
//! Settings common to all topics: history 1 (a late or restarted subscriber
//! gets the latest value at once), safe overflow on (a full subscriber buffer
//! drops its *oldest* sample — a slow reader can never stall a publisher;
//! readers that must see every sample compare `header.tick` to count gaps),
//! and publishers use `DiscardData` (never block). Buffers: 2048 samples
//! (≈ 2 s) for the 1 kHz topics so the logger can fall behind for a while,
//! 256 (2.5 s) for 100 Hz, 64 for timing reports, 16 for rig control.
//! Port counts leave room for plant, actuator, controller, a restarted
//! controller (plus the dead one's ports until clean-up), viewer, rig and a
//! bench/test process.
//!
//! # Lockstep handshake (event services)
//! | event | notifier → listener | meaning |
//! |---|---|---|
//! | `lockstep/plant_tick` | plant → actuator (and an external ECU) | sensors of tick k published, every tick |
//! | `lockstep/controller_tick` | plant → the ECU | sensors of tick k published, k a multiple of the ECU's period |
//! | `lockstep/actuator_done` | actuator → plant | actuator state for tick k published |
//! | `lockstep/controller_done` | controller → plant | command for tick k published (every 10th tick) |
//! | `lockstep/viewer_done` | viewer → plant | flow control so the logger loses nothing (below) |
//!
//! The tick itself travels in the pub-sub payload's `header.tick`; the event
//! id is [`tick_event_id`]`(k)` = `k mod 250` as a cheap consistency check,
//! and ids 251..=254 are reserved ([`EVENT_ID_STOP`] and the notifier
//! created / dropped / dead events, which iceoryx2 emits by itself). Events
//! coalesce, so a listener always drains (`try_wait` / `timed_wait` callbacks
//! see each id once with a count) and then reads the pub-sub data.
//!
//! A notification only reaches listeners connected at that moment: at start
//! the plant waits with [`wait_for_listeners_total`] until the expected
//! listeners are there (the actuator on `plant_tick`, the ECU on either).
//!
//! With `lockstep_wait = "spin"` the plant and the actuator follow each
//! other's pub-sub data (`plant/sensors`, `actuator/state` in shared memory,
//! no system call) instead of draining `plant_tick` / `actuator_done` on every
//! tick; the events are still notified (a notification nobody drained yet
//! costs the notifier one atomic, no system call), and `plant_tick` still
//! carries the end of the run. The ECU always blocks on `controller_tick`.
//!
//! Viewer flow control (lockstep only; realtime never waits for the viewer):
//! the viewer notifies `lockstep/viewer_done` once each time it has logged a
//! `plant/state` sample whose tick is a positive multiple of
//! [`VIEWER_ACK_EVERY_TICKS`]. Before publishing tick `n·W` (n ≥ 2) the plant
//! waits until it has received at least `n − 1` acks (sum of the activation
//! counts), so the viewer is never more than `2W` = 1024 < 2048 ticks behind
//! and no buffer overflows. If no viewer notifier is connected
//! (`number_of_notifiers() == 0`), the plant does not wait; if the viewer dies
//! the plant stops waiting after a timeout and the summary reports the drops.

use std::fmt::Debug;
use std::time::{Duration, Instant};

use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::port_factory::{event, publish_subscribe};

use hil_core::msg::{RejectReason, Validate};

/// Errors of bus set-up (never produced on the real-time path except by the
/// drain helpers' receive failures).
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    #[error("instance id \"{id}\": {reason}")]
    InvalidInstanceId { id: String, reason: &'static str },
    #[error("{what} \"{name}\": not a valid iceoryx2 name ({reason})")]
    InvalidName {
        what: &'static str,
        name: String,
        reason: String,
    },
    #[error("{context}: {message}")]
    Iceoryx { context: String, message: String },
    #[error("{path}: {reason}")]
    RuntimeDir { path: String, reason: String },
}

pub(crate) fn ice<E: Debug>(context: impl Into<String>) -> impl FnOnce(E) -> BusError {
    move |e| BusError::Iceoryx {
        context: context.into(),
        message: format!("{e:?}"),
    }
}

pub type IpcNode = Node<ipc::Service>;
pub type TopicService<T> = publish_subscribe::PortFactory<ipc::Service, T, ()>;
pub type EventService = event::PortFactory<ipc::Service>;
pub type TopicPublisher<T> = Publisher<ipc::Service, T, ()>;
pub type TopicSubscriber<T> = Subscriber<ipc::Service, T, ()>;
pub type EventNotifier = Notifier<ipc::Service>;
pub type EventListener = Listener<ipc::Service>;

// ---------------------------------------------------------------------------
// Rates shared by everyone (spec §2)
// ---------------------------------------------------------------------------

/// Plant and actuator period: 1 kHz [ns].
pub use hil_core::run_file::PLANT_PERIOD_NS;
/// Controller period by default: 100 Hz, the paper's 0.01 s [ns].
pub const CONTROLLER_PERIOD_NS: u64 = (hil_core::run_file::DEFAULT_ECU_PERIOD_MS * 1e6) as u64;
/// The controller runs every this many plant ticks.
pub const CONTROLLER_EVERY_TICKS: u64 = CONTROLLER_PERIOD_NS / PLANT_PERIOD_NS;
/// Viewer acknowledges every this many plant ticks in lockstep (see module docs).
pub const VIEWER_ACK_EVERY_TICKS: u64 = 512;

// ---------------------------------------------------------------------------
// Instance namespace: `namespace.rs` (ids, prefixes, the per-user runtime
// directory, the instance config, listing nodes and stale clean-up).
// ---------------------------------------------------------------------------

pub use crate::namespace::*;

/// A node of this instance. Signal handling is disabled: our processes install
/// [`crate::shutdown`] instead.
pub fn create_node(cfg: &Config, node_name: &str) -> Result<IpcNode, BusError> {
    let name = NodeName::new(node_name).map_err(|e| BusError::InvalidName {
        what: "node name",
        name: node_name.to_string(),
        reason: format!("{e:?}"),
    })?;
    NodeBuilder::new()
        .name(&name)
        .config(cfg)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .map_err(ice(format!("creating iceoryx2 node \"{node_name}\"")))
}

fn service_name(name: &'static str) -> Result<ServiceName, BusError> {
    ServiceName::new(name).map_err(|e| BusError::InvalidName {
        what: "service name",
        name: name.to_string(),
        reason: format!("{e:?}"),
    })
}

// ---------------------------------------------------------------------------
// Publish-subscribe topics
// ---------------------------------------------------------------------------

/// Fixed settings of one publish-subscribe service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TopicSpec {
    pub name: &'static str,
    pub history_size: usize,
    pub subscriber_max_buffer_size: usize,
    pub max_publishers: usize,
    pub max_subscribers: usize,
    pub max_nodes: usize,
}

/// A topic binds a service name to its payload type, so no process can open
/// `plant/sensors` with the wrong type.
pub trait Topic {
    type Payload: Debug + ZeroCopySend + Copy + 'static;
    const SPEC: TopicSpec;
}

/// Enough for: plant, actuator, controller, restarted controller, viewer,
/// rig, bench/test, plus spares for not-yet-cleaned dead nodes.
pub const MAX_NODES: usize = 16;
/// Buffer of the 1 kHz topics: ≈ 2 s of samples.
pub const BUFFER_1KHZ: usize = 2048;
/// Buffer of the 100 Hz topics: 2.5 s.
pub const BUFFER_100HZ: usize = 256;

const fn spec(name: &'static str, buffer: usize, max_publishers: usize) -> TopicSpec {
    TopicSpec {
        name,
        history_size: 1,
        subscriber_max_buffer_size: buffer,
        max_publishers,
        max_subscribers: 8,
        max_nodes: MAX_NODES,
    }
}

/// The topics, one type each: `bus.publisher::<topic::PlantSensors>()`.
pub mod topic {
    use super::{spec, Topic, TopicSpec, BUFFER_100HZ, BUFFER_1KHZ};
    use hil_core::msg;

    /// `plant/sensors`: what an ECU can see, 1 kHz.
    pub struct PlantSensors;
    impl Topic for PlantSensors {
        type Payload = msg::Sensors;
        const SPEC: TopicSpec = spec("plant/sensors", BUFFER_1KHZ, 2);
    }
    /// `plant/state`: full plant truth for logging, 1 kHz.
    pub struct PlantState;
    impl Topic for PlantState {
        type Payload = msg::PlantState;
        const SPEC: TopicSpec = spec("plant/state", BUFFER_1KHZ, 2);
    }
    /// `actuator/state`: actual clamp force etc., 1 kHz.
    pub struct ActuatorState;
    impl Topic for ActuatorState {
        type Payload = msg::ActuatorState;
        const SPEC: TopicSpec = spec("actuator/state", BUFFER_1KHZ, 2);
    }
    /// `controller/command`: clamp-force command, 100 Hz. Four publishers: a
    /// restarted controller joins while the dead one's port may linger.
    pub struct ControllerCommand;
    impl Topic for ControllerCommand {
        type Payload = msg::ClutchCommand;
        const SPEC: TopicSpec = spec("controller/command", BUFFER_100HZ, 4);
    }
    /// `controller/state`: controller internals, 100 Hz.
    pub struct ControllerState;
    impl Topic for ControllerState {
        type Payload = msg::ControllerState;
        const SPEC: TopicSpec = spec("controller/state", BUFFER_100HZ, 4);
    }
    /// `timing/report`: loop statistics of every process, ~1 Hz.
    pub struct TimingReport;
    impl Topic for TimingReport {
        type Payload = msg::TimingReport;
        const SPEC: TopicSpec = spec("timing/report", 64, 8);
    }
    /// `rig/control`: session, start time, stop.
    pub struct RigControl;
    impl Topic for RigControl {
        type Payload = msg::RigControl;
        const SPEC: TopicSpec = spec("rig/control", 16, 2);
    }
}

/// The service of a data topic, by its payload (`Data<msg::Sensors>` is
/// `plant/sensors`): what code generic over
/// [`hil_core::per_topic::TopicPayload`] opens.
pub struct Data<T>(std::marker::PhantomData<T>);

impl<T: hil_core::per_topic::TopicPayload> Topic for Data<T> {
    type Payload = T;
    const SPEC: TopicSpec = data_spec(T::TOPIC);
}

/// The settings of a data topic's service (one of [`topic`]'s).
pub const fn data_spec(t: hil_core::topology::Topic) -> TopicSpec {
    use hil_core::topology::Topic as T;
    match t {
        T::Sensors => topic::PlantSensors::SPEC,
        T::PlantState => topic::PlantState::SPEC,
        T::ActuatorState => topic::ActuatorState::SPEC,
        T::Command => topic::ControllerCommand::SPEC,
        T::ControllerState => topic::ControllerState::SPEC,
    }
}

/// Opens (or creates) the service of topic `T` with its fixed settings.
pub fn open_topic<T: Topic>(node: &IpcNode) -> Result<TopicService<T::Payload>, BusError> {
    let s = T::SPEC;
    node.service_builder(&service_name(s.name)?)
        .publish_subscribe::<T::Payload>()
        .history_size(s.history_size)
        .subscriber_max_buffer_size(s.subscriber_max_buffer_size)
        .max_publishers(s.max_publishers)
        .max_subscribers(s.max_subscribers)
        .max_nodes(s.max_nodes)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(ice(format!("opening service \"{}\"", s.name)))
}

// ---------------------------------------------------------------------------
// Event services (lockstep handshake)
// ---------------------------------------------------------------------------

/// Fixed settings of one event service.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EventSpec {
    pub name: &'static str,
    pub max_notifiers: usize,
    pub max_listeners: usize,
    pub max_nodes: usize,
}

/// Tick ids are `tick mod 250` (0..=249).
pub const TICK_EVENT_ID_MODULUS: u64 = 250;
/// "Stop waiting, the run is over" (e.g. the plant or rig on `plant_tick`).
pub const EVENT_ID_STOP: usize = 251;
/// Emitted by iceoryx2 when a notifier of the service is created.
pub const EVENT_ID_NOTIFIER_CREATED: usize = 252;
/// Emitted by iceoryx2 when a notifier is dropped (its process ended cleanly).
pub const EVENT_ID_NOTIFIER_DROPPED: usize = 253;
/// Emitted by iceoryx2 when a dead notifier is cleaned up (its process died).
pub const EVENT_ID_NOTIFIER_DEAD: usize = 254;
/// Largest event id; keeps the listeners' event bitsets small.
pub const EVENT_ID_MAX: usize = 255;

/// The event id announcing tick `tick`. Real-time safe.
#[inline]
pub fn tick_event_id(tick: u64) -> EventId {
    EventId::new((tick % TICK_EVENT_ID_MODULUS) as usize)
}

/// Whether `id` announces `tick` (ids repeat every 250 ticks). Real-time safe.
#[inline]
pub fn is_tick_event(id: EventId, tick: u64) -> bool {
    id.as_value() == (tick % TICK_EVENT_ID_MODULUS) as usize
}

/// The lockstep event services.
pub mod events {
    use super::{EventSpec, MAX_NODES};

    /// Plant → actuator, controller, viewer: sensors of tick k are published.
    pub const PLANT_TICK: EventSpec = EventSpec {
        name: "lockstep/plant_tick",
        max_notifiers: 4,
        max_listeners: 8,
        max_nodes: MAX_NODES,
    };
    /// Plant → the ECU: sensors of one of the ECU's ticks (k a multiple of
    /// its period) are published. The ECU is woken only when it has work,
    /// not on the nine ticks in ten it skips.
    pub const CONTROLLER_TICK: EventSpec = EventSpec {
        name: "lockstep/controller_tick",
        max_notifiers: 4,
        max_listeners: 8,
        max_nodes: MAX_NODES,
    };
    /// Actuator → plant: actuator state of tick k is published.
    pub const ACTUATOR_DONE: EventSpec = EventSpec {
        name: "lockstep/actuator_done",
        max_notifiers: 4,
        max_listeners: 4,
        max_nodes: MAX_NODES,
    };
    /// Controller → plant: command for tick k is published (every 10th tick).
    pub const CONTROLLER_DONE: EventSpec = EventSpec {
        name: "lockstep/controller_done",
        max_notifiers: 4,
        max_listeners: 4,
        max_nodes: MAX_NODES,
    };
    /// Viewer → plant: flow-control acks (see the module docs).
    pub const VIEWER_DONE: EventSpec = EventSpec {
        name: "lockstep/viewer_done",
        max_notifiers: 4,
        max_listeners: 4,
        max_nodes: MAX_NODES,
    };

    pub const ALL: [EventSpec; 5] = [
        PLANT_TICK,
        CONTROLLER_TICK,
        ACTUATOR_DONE,
        CONTROLLER_DONE,
        VIEWER_DONE,
    ];
}

/// The services of `rig bench`'s IPC round trip (ping-pong of a
/// [`msg::Sensors`](hil_core::msg::Sensors) payload between the rig and a child
/// process), built here like every other service. Each is a topic and an
/// event service of the same name (allowed by iceoryx2).
pub mod bench {
    use super::{EventSpec, Topic, TopicSpec};
    use hil_core::msg;

    /// One sample in flight at a time; history 0, so a late subscriber never
    /// sees an old ping. Room for a not-yet-cleaned dead peer.
    const fn bench_topic(name: &'static str) -> TopicSpec {
        TopicSpec {
            name,
            history_size: 0,
            subscriber_max_buffer_size: 16,
            max_publishers: 2,
            max_subscribers: 2,
            max_nodes: 8,
        }
    }
    const fn bench_event(name: &'static str) -> EventSpec {
        EventSpec {
            name,
            max_notifiers: 2,
            max_listeners: 2,
            max_nodes: 8,
        }
    }

    /// `bench/ping`: the measuring side → the pong child.
    pub struct Ping;
    impl Topic for Ping {
        type Payload = msg::Sensors;
        const SPEC: TopicSpec = bench_topic("bench/ping");
    }
    /// `bench/pong`: the pong child → the measuring side (the echo).
    pub struct Pong;
    impl Topic for Pong {
        type Payload = msg::Sensors;
        const SPEC: TopicSpec = bench_topic("bench/pong");
    }
    /// Event of `bench/ping` (event-driven round trips).
    pub const PING_EVENT: EventSpec = bench_event("bench/ping");
    /// Event of `bench/pong`.
    pub const PONG_EVENT: EventSpec = bench_event("bench/pong");
}

/// Opens (or creates) an event service with its fixed settings.
pub fn open_event(node: &IpcNode, spec: &EventSpec) -> Result<EventService, BusError> {
    node.service_builder(&service_name(spec.name)?)
        .event()
        .max_notifiers(spec.max_notifiers)
        .max_listeners(spec.max_listeners)
        .max_nodes(spec.max_nodes)
        .event_id_max_value(EVENT_ID_MAX)
        .notifier_created_event(EventId::new(EVENT_ID_NOTIFIER_CREATED))
        .notifier_dropped_event(EventId::new(EVENT_ID_NOTIFIER_DROPPED))
        .notifier_dead_event(EventId::new(EVENT_ID_NOTIFIER_DEAD))
        .open_or_create()
        .map_err(ice(format!("opening event service \"{}\"", spec.name)))
}

// ---------------------------------------------------------------------------
// Bus: node + port helpers
// ---------------------------------------------------------------------------

/// One process's connection to a rig instance: its config and node, and
/// shorthands to create ports with the fixed settings.
///
/// ```ignore
/// let bus = Bus::open("default", "plant")?;
/// let sensors_pub = bus.publisher::<topic::PlantSensors>()?;
/// let actuator_sub = bus.subscriber::<topic::ActuatorState>()?;
/// let tick = bus.notifier(&events::PLANT_TICK)?;
/// ```
#[derive(Debug)]
pub struct Bus {
    instance_id: String,
    config: Config,
    node: IpcNode,
}

impl Bus {
    /// Validates the id, builds the instance config and creates the node.
    pub fn open(instance_id: &str, node_name: &str) -> Result<Self, BusError> {
        let config = instance_config(instance_id)?;
        let node = create_node(&config, node_name)?;
        Ok(Self {
            instance_id: instance_id.to_string(),
            config,
            node,
        })
    }
    pub fn instance_id(&self) -> &str {
        &self.instance_id
    }
    pub fn config(&self) -> &Config {
        &self.config
    }
    pub fn node(&self) -> &IpcNode {
        &self.node
    }
    pub fn topic<T: Topic>(&self) -> Result<TopicService<T::Payload>, BusError> {
        open_topic::<T>(&self.node)
    }
    /// A publisher that never blocks (`DiscardData`; with safe overflow the
    /// oldest sample of a full subscriber is replaced).
    pub fn publisher<T: Topic>(&self) -> Result<TopicPublisher<T::Payload>, BusError> {
        self.topic::<T>()?
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(ice(format!("creating publisher on \"{}\"", T::SPEC.name)))
    }
    /// A subscriber with the topic's full buffer.
    pub fn subscriber<T: Topic>(&self) -> Result<TopicSubscriber<T::Payload>, BusError> {
        self.topic::<T>()?
            .subscriber_builder()
            .create()
            .map_err(ice(format!("creating subscriber on \"{}\"", T::SPEC.name)))
    }
    pub fn event(&self, spec: &EventSpec) -> Result<EventService, BusError> {
        open_event(&self.node, spec)
    }
    pub fn notifier(&self, spec: &EventSpec) -> Result<EventNotifier, BusError> {
        self.event(spec)?
            .notifier_builder()
            .create()
            .map_err(ice(format!("creating notifier on \"{}\"", spec.name)))
    }
    pub fn listener(&self, spec: &EventSpec) -> Result<EventListener, BusError> {
        self.event(spec)?
            .listener_builder()
            .create()
            .map_err(ice(format!("creating listener on \"{}\"", spec.name)))
    }
}

/// Outcome of draining a subscriber with [`drain_latest`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Drained<T> {
    /// Newest valid sample received in this call, if any.
    pub latest: Option<T>,
    /// Samples received (valid or not).
    pub received: u64,
    /// Samples rejected by [`Validate`].
    pub rejected: u64,
    /// Reason of the last rejection (for a rate-limited log outside the loop).
    pub last_reject: Option<RejectReason>,
}

/// Receives everything pending and keeps the newest valid sample — the "use
/// the latest message you have" rule of realtime mode. Invalid samples
/// (wrong session, NaN, out of range) are counted and skipped, never returned.
/// Real-time safe on the success path.
pub fn drain_latest<T>(sub: &TopicSubscriber<T>, session_id: u64) -> Result<Drained<T>, BusError>
where
    T: Debug + ZeroCopySend + Copy + Validate + 'static,
{
    drain_each(sub, session_id, |_| {})
}

/// The one receive path: receives everything pending, hands every valid
/// sample to `on_valid` in arrival order (so a fault-injecting link sees each
/// message) and keeps the newest in [`Drained::latest`]. Invalid samples are
/// counted and skipped. Real-time safe on the success path.
pub fn drain_each<T>(
    sub: &TopicSubscriber<T>,
    session_id: u64,
    mut on_valid: impl FnMut(T),
) -> Result<Drained<T>, BusError>
where
    T: Debug + ZeroCopySend + Copy + Validate + 'static,
{
    let mut out = Drained {
        latest: None,
        received: 0,
        rejected: 0,
        last_reject: None,
    };
    loop {
        match sub.receive() {
            Ok(Some(sample)) => {
                out.received += 1;
                let v: T = *sample.payload();
                match v.validate(session_id) {
                    Ok(()) => {
                        on_valid(v);
                        out.latest = Some(v);
                    }
                    Err(r) => {
                        out.rejected += 1;
                        out.last_reject = Some(r);
                    }
                }
            }
            Ok(None) => return Ok(out),
            Err(e) => return Err(ice("receiving")(e)),
        }
    }
}

/// Polls (1 ms) until the event service has at least `n` listeners, or the
/// timeout passes. Returns whether they are there. For start-up only.
pub fn wait_for_listeners(svc: &EventService, n: usize, timeout: Duration) -> bool {
    wait_until(timeout, || svc.dynamic_config().number_of_listeners() >= n)
}

/// Polls (1 ms) until the event services have at least `n` listeners
/// together (a follower listens on one of them). For start-up only.
pub fn wait_for_listeners_total(svcs: &[&EventService], n: usize, timeout: Duration) -> bool {
    wait_until(timeout, || {
        svcs.iter()
            .map(|s| s.dynamic_config().number_of_listeners())
            .sum::<usize>()
            >= n
    })
}

/// Polls (1 ms) until the topic has at least `n` subscribers, or the timeout passes.
pub fn wait_for_subscribers<T: Debug + ZeroCopySend + 'static>(
    svc: &TopicService<T>,
    n: usize,
    timeout: Duration,
) -> bool {
    wait_until(timeout, || {
        svc.dynamic_config().number_of_subscribers() >= n
    })
}

fn wait_until(timeout: Duration, mut cond: impl FnMut() -> bool) -> bool {
    let t0 = Instant::now();
    loop {
        if cond() {
            return true;
        }
        if t0.elapsed() >= timeout {
            return false;
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hil_core::msg::{self, ActuatorState, Header, Sensors};
    use iceoryx2::port::update_connections::UpdateConnections as _;

    /// A data topic opened by its payload is the topic of that payload.
    #[test]
    fn a_data_topic_by_payload_is_the_named_topic() {
        fn same<X: Topic>()
        where
            X::Payload: hil_core::per_topic::TopicPayload,
        {
            assert_eq!(Data::<X::Payload>::SPEC, X::SPEC, "{}", X::SPEC.name);
        }
        same::<topic::PlantSensors>();
        same::<topic::PlantState>();
        same::<topic::ActuatorState>();
        same::<topic::ControllerCommand>();
        same::<topic::ControllerState>();
    }

    /// An instance id unique per test process and tag, so parallel and
    /// repeated runs never collide. iceoryx2 keeps one tiny persistent
    /// "global management" segment per prefix in /dev/shm; the guard removes
    /// it when dropped (declare it first, so it drops after the nodes).
    struct TestId(String);

    impl TestId {
        fn new(tag: &str) -> Self {
            Self(format!("t{}-{tag}", std::process::id()))
        }
    }

    impl std::ops::Deref for TestId {
        type Target = str;
        fn deref(&self) -> &str {
            &self.0
        }
    }

    impl Drop for TestId {
        fn drop(&mut self) {
            let prefix = instance_prefix(&self.0);
            if let Ok(dir) = std::fs::read_dir("/dev/shm") {
                for e in dir.flatten() {
                    if e.file_name().to_string_lossy().starts_with(&prefix) {
                        let _ = std::fs::remove_file(e.path());
                    }
                }
            }
        }
    }

    fn test_id(tag: &str) -> TestId {
        TestId::new(tag)
    }

    fn sensors(session: u64, tick: u64) -> Sensors {
        Sensors {
            header: Header {
                session_id: session,
                tick,
                ..Default::default()
            },
            gear: 2,
            ..Default::default()
        }
    }

    #[test]
    fn instance_ids_are_validated() {
        assert!(validate_instance_id("rig_01-A").is_ok());
        assert!(validate_instance_id(&"x".repeat(32)).is_ok());
        for bad in ["", "a b", "a/b", "a.b", "ü", &"x".repeat(33)] {
            let e = validate_instance_id(bad).unwrap_err();
            assert!(e.to_string().starts_with("instance id"), "{e}");
        }
        assert!(instance_config("bad id").is_err());
        let cfg = instance_config("abc").unwrap();
        assert_eq!(
            cfg.global.prefix.as_str(),
            format!("clutch-hil.{}.abc.", uid())
        );
        let root = cfg.global.root_path().to_string();
        assert!(
            root.ends_with(&format!("clutch-hil-{}/iox2/", uid())),
            "{root}"
        );
    }

    #[test]
    fn two_instances_never_see_each_other() {
        let (id_a, id_b) = (test_id("iso-a"), test_id("iso-b"));
        let a = Bus::open(&id_a, "plant").unwrap();
        let b = Bus::open(&id_b, "plant").unwrap();
        let publisher = a.publisher::<topic::PlantSensors>().unwrap();
        let sub_a = a.subscriber::<topic::PlantSensors>().unwrap();
        let sub_b = b.subscriber::<topic::PlantSensors>().unwrap();

        let delivered = publisher.send_copy(sensors(1, 7)).unwrap();
        assert_eq!(
            delivered, 1,
            "only the same-instance subscriber may be connected"
        );
        let got = sub_a
            .receive()
            .unwrap()
            .expect("same instance: message crosses");
        assert_eq!(got.payload().header.tick, 7);
        assert!(
            sub_b.receive().unwrap().is_none(),
            "other instance: nothing crosses"
        );

        assert_eq!(
            a.topic::<topic::PlantSensors>()
                .unwrap()
                .dynamic_config()
                .number_of_subscribers(),
            1
        );
        assert_eq!(
            b.topic::<topic::PlantSensors>()
                .unwrap()
                .dynamic_config()
                .number_of_publishers(),
            0
        );

        // nodes are separate too
        let names = |bus: &Bus| list_nodes(bus.config()).unwrap().len();
        assert_eq!(names(&a), 1);
        assert_eq!(names(&b), 1);
    }

    #[test]
    fn every_opener_gets_the_same_fixed_settings() {
        let id = test_id("settings");
        let first = Bus::open(&id, "plant").unwrap();
        let second = Bus::open(&id, "viewer").unwrap();
        let s1 = first.topic::<topic::PlantState>().unwrap();
        let s2 = second.topic::<topic::PlantState>().unwrap();
        let c = s2.static_config();
        assert_eq!(c.subscriber_max_buffer_size(), BUFFER_1KHZ);
        assert_eq!(c.history_size(), 1);
        assert!(c.has_safe_overflow());
        assert_eq!(c.max_subscribers(), 8);
        assert_eq!(s1.static_config().max_nodes(), MAX_NODES);
        // every topic and event service opens from two nodes
        macro_rules! both {
            ($($t:ty),*) => {$(
                first.topic::<$t>().unwrap();
                second.topic::<$t>().unwrap();
            )*};
        }
        both!(
            topic::PlantSensors,
            topic::ActuatorState,
            topic::ControllerCommand,
            topic::ControllerState,
            topic::TimingReport,
            topic::RigControl
        );
        for e in events::ALL {
            first.event(&e).unwrap();
            let svc = second.event(&e).unwrap();
            assert_eq!(svc.static_config().event_id_max_value(), EVENT_ID_MAX);
        }
    }

    #[test]
    fn history_gives_a_late_subscriber_the_latest_value() {
        let id = test_id("history");
        let bus = Bus::open(&id, "rig").unwrap();
        let p = bus.publisher::<topic::RigControl>().unwrap();
        p.send_copy(msg::RigControl::new(5, 1, false)).unwrap();
        p.send_copy(msg::RigControl::new(5, 2, false)).unwrap();
        let late = bus.subscriber::<topic::RigControl>().unwrap();
        p.update_connections().unwrap(); // history is delivered on the publisher's next update
        let got = late.receive().unwrap().expect("history sample");
        assert_eq!(got.payload().start_mono_ns, 2);
        assert!(late.receive().unwrap().is_none());
    }

    #[test]
    fn drain_latest_keeps_newest_valid_and_counts_rejects() {
        let id = test_id("drain");
        let bus = Bus::open(&id, "actuator").unwrap();
        let p = bus.publisher::<topic::PlantSensors>().unwrap();
        let sub = bus.subscriber::<topic::PlantSensors>().unwrap();
        p.send_copy(sensors(9, 1)).unwrap();
        p.send_copy(sensors(9, 2)).unwrap();
        let mut nan = sensors(9, 3);
        nan.engine_speed_rad_s = f64::NAN;
        p.send_copy(nan).unwrap();
        p.send_copy(sensors(8, 4)).unwrap(); // wrong session
        let d = drain_latest(&sub, 9).unwrap();
        assert_eq!(d.received, 4);
        assert_eq!(d.rejected, 2);
        assert_eq!(d.latest.unwrap().header.tick, 2);
        assert_eq!(
            d.last_reject,
            Some(RejectReason::WrongSession {
                expected: 9,
                got: 8
            })
        );
        assert_eq!(drain_latest(&sub, 9).unwrap().received, 0);
    }

    #[test]
    fn tick_event_ids() {
        assert_eq!(tick_event_id(0).as_value(), 0);
        assert_eq!(tick_event_id(251).as_value(), 1);
        assert!(is_tick_event(tick_event_id(1234), 1234));
        assert!(!is_tick_event(tick_event_id(1234), 1235));
        assert!((0..10_000).all(|k| tick_event_id(k).as_value() < EVENT_ID_STOP));
    }

    /// The lockstep handshake between two threads with their own nodes:
    /// plant publishes sensors + notifies the tick, actuator answers with its
    /// state + "done"; the plant checks each answer belongs to its tick.
    /// Also measures allocations per steady-state round trip.
    #[test]
    fn event_round_trip_lockstep() {
        const TICKS: u64 = 300;
        const SESSION: u64 = 77;
        let id = test_id("lockstep");
        let (ready_tx, ready_rx) = std::sync::mpsc::channel::<()>();

        let actuator_id = id.0.clone();
        let actuator = std::thread::spawn(move || {
            let bus = Bus::open(&actuator_id, "actuator").unwrap();
            let sensors_sub = bus.subscriber::<topic::PlantSensors>().unwrap();
            let state_pub = bus.publisher::<topic::ActuatorState>().unwrap();
            let tick_listener = bus.listener(&events::PLANT_TICK).unwrap();
            let done = bus.notifier(&events::ACTUATOR_DONE).unwrap();
            ready_tx.send(()).unwrap();
            let mut answered = 0u64;
            let mut stop = false;
            while !stop {
                tick_listener
                    .timed_wait(
                        |a| stop |= a.id.as_value() == EVENT_ID_STOP,
                        Duration::from_secs(5),
                    )
                    .unwrap();
                let d = drain_latest(&sensors_sub, SESSION).unwrap();
                if let Some(s) = d.latest {
                    let reply = ActuatorState {
                        header: s.header,
                        clamp_force_n: s.header.tick as f64,
                        ..Default::default()
                    };
                    state_pub.send_copy(reply).unwrap();
                    done.notify_with_custom_event_id(tick_event_id(s.header.tick))
                        .unwrap();
                    answered += 1;
                }
            }
            answered
        });

        let bus = Bus::open(&id, "plant").unwrap();
        let sensors_pub = bus.publisher::<topic::PlantSensors>().unwrap();
        let state_sub = bus.subscriber::<topic::ActuatorState>().unwrap();
        let tick_svc = bus.event(&events::PLANT_TICK).unwrap();
        let tick = tick_svc.notifier_builder().create().unwrap();
        let done_listener = bus.listener(&events::ACTUATOR_DONE).unwrap();
        ready_rx.recv().unwrap();
        assert!(wait_for_listeners(&tick_svc, 1, Duration::from_secs(5)));
        assert!(wait_for_subscribers(
            &bus.topic::<topic::PlantSensors>().unwrap(),
            1,
            Duration::from_secs(5)
        ));
        // the subscriber side must see our publisher before the first sample
        sensors_pub.update_connections().unwrap();

        let mut allocs_steady = 0u64;
        let mut allocs_in_send = 0u64;
        for k in 0..TICKS {
            let a0 = hil_core::alloc_count::thread_allocations();
            let x0 = hil_core::alloc_count::thread_excluded_allocations();
            hil_core::alloc_count::excluded(|| sensors_pub.send_copy(sensors(SESSION, k))).unwrap();
            tick.notify_with_custom_event_id(tick_event_id(k)).unwrap();
            let mut got_done = false;
            let t0 = Instant::now();
            while !got_done {
                assert!(
                    t0.elapsed() < Duration::from_secs(5),
                    "no answer for tick {k}"
                );
                done_listener
                    .timed_wait(
                        |a| got_done |= is_tick_event(a.id, k),
                        Duration::from_millis(100),
                    )
                    .unwrap();
            }
            let d = drain_latest(&state_sub, SESSION).unwrap();
            let reply = d.latest.expect("actuator state after done");
            assert_eq!(reply.header.tick, k, "answer belongs to this tick");
            assert_eq!(reply.clamp_force_n, k as f64);
            if k >= 10 {
                allocs_steady += hil_core::alloc_count::thread_allocations() - a0;
                allocs_in_send += hil_core::alloc_count::thread_excluded_allocations() - x0;
            }
        }
        tick.notify_with_custom_event_id(EventId::new(EVENT_ID_STOP))
            .unwrap();
        assert_eq!(actuator.join().unwrap(), TICKS);
        // Known iceoryx2 0.10 behaviour: one small Arc per loaned sample. If
        // this changes (upgrade), update the alloc_count::excluded docs.
        assert!(
            allocs_in_send <= TICKS - 10,
            "send_copy allocated more than once per sample: {allocs_in_send}"
        );
        assert_eq!(
            allocs_steady, 0,
            "notify/timed_wait/receive/drain allocated on the plant side"
        );
    }

    /// Helper process, not a test: the child half of
    /// `cleanup_removes_dead_nodes`. Creates a node and SIGKILLs itself.
    #[test]
    #[ignore = "helper process started by cleanup_removes_dead_nodes"]
    fn child_process_helper() {
        let id = std::env::var("HIL_BUS_TEST_DEAD_CHILD").expect(
            "child_process_helper is started by cleanup_removes_dead_nodes, which sets HIL_BUS_TEST_DEAD_CHILD",
        );
        let bus = Bus::open(&id, "doomed").unwrap();
        let _p = bus.publisher::<topic::PlantSensors>().unwrap();
        // SAFETY: killing ourselves; nothing after this runs.
        unsafe { libc::kill(libc::getpid(), libc::SIGKILL) };
        unreachable!();
    }

    #[test]
    fn cleanup_removes_dead_nodes() {
        let id = test_id("stale");
        let status = std::process::Command::new(std::env::current_exe().unwrap())
            .args([
                "services::tests::child_process_helper",
                "--ignored",
                "--exact",
                "--test-threads=1",
                "--nocapture",
            ])
            .env("HIL_BUS_TEST_DEAD_CHILD", &*id)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .status() // waits, so the child is reaped (a zombie would look alive)
            .unwrap();
        assert!(!status.success(), "child should have been killed");

        let cfg = instance_config(&id).unwrap();
        let nodes = list_nodes(&cfg).unwrap();
        assert_eq!(nodes.len(), 1, "{nodes:?}");
        assert_eq!(nodes[0].liveness, NodeLiveness::Dead);
        assert_eq!(nodes[0].name.as_deref(), Some("doomed"));

        let r = cleanup_stale(&cfg).unwrap();
        assert_eq!(
            r,
            CleanupReport {
                removed: 1,
                failed: 0
            }
        );
        assert!(list_nodes(&cfg).unwrap().is_empty());
        assert_eq!(cleanup_stale(&cfg).unwrap(), CleanupReport::default());

        // and the service the dead node had created can be opened and used again
        let bus = Bus::open(&id, "fresh").unwrap();
        let p = bus.publisher::<topic::PlantSensors>().unwrap();
        let s = bus.subscriber::<topic::PlantSensors>().unwrap();
        p.send_copy(sensors(1, 1)).unwrap();
        assert!(s.receive().unwrap().is_some());
    }
}
