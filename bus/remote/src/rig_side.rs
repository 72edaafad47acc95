//! The rig host's bridge (`rig run --remote-listen tcp/ADDR:PORT`): answers
//! hellos, and once the ECU host says its ECU is attached, opens on the
//! rig's bus the ports that ECU would have opened — subscribers on
//! `rig/control` and `plant/sensors`, listeners on the tick events it
//! listens on, publishers on `controller/command`, `controller/state`,
//! `timing/report`, a notifier on `lockstep/controller_done` — so the rig
//! sees an external ECU connect exactly as a local one would, and forwards
//! between them and the network.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering::Relaxed};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use hil_bus::services::{topic, Bus, EventListener, EventNotifier, TopicPublisher, EVENT_ID_STOP};
use hil_core::msg::{ClutchCommand, ControllerState, TimingReport};
use iceoryx2::prelude::EventId;
use serde::{Deserialize, Serialize};
use zenoh::Wait as _;

use crate::carry::{push, receive, send};
use crate::endpoint::Endpoint;
use crate::hello::{self, Attach, Hello, Welcome};
use crate::stats::{Counters, SideStats, NAMES};
use crate::wire::{BatchWriter, Event, Item};
use crate::{poll, zconfig, zerr, RemoteError, TRANSPORT};

/// What `rig run --remote-listen` serves.
#[derive(Debug, Clone)]
pub struct RigServe {
    pub endpoint: Endpoint,
    /// A zenoh config file to start from (TLS, authentication).
    pub zenoh_config: Option<PathBuf>,
    /// The rig's iceoryx2 instance.
    pub instance: String,
    pub session: u64,
    pub lockstep: bool,
    pub welcome: Welcome,
    /// How often the realtime downlink looks at the bus.
    pub poll: Duration,
    /// SCHED_FIFO for the bridge's path ([`crate::rtprio`]), realtime runs
    /// with RT loops.
    pub rt_priority: Option<i32>,
}

/// The links whose samples cross the network.
pub const REMOTE_LINKS: [&str; 2] = ["sensors_controller", "controller_actuator"];

/// `summary.json`'s `remote`: the transport, both sides' counts and what
/// was lost between them.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct RemoteReport {
    /// `zenoh 1.10.0 tcp`.
    pub transport: String,
    /// The address the rig listened on.
    pub listen: String,
    /// The links that crossed the network (their ages in `timing.links` include it).
    pub links: Vec<String>,
    /// Hellos accepted (a restarted ECU-host bridge says hello again).
    pub attaches: u64,
    /// Peers refused, one line each (wrong session or ABI version).
    pub refused_peers: Vec<String>,
    /// The rig host's counts.
    pub rig: SideStats,
    /// The ECU host's counts (absent when it never sent them: killed, link down at the end).
    pub ecu_host: Option<SideStats>,
    /// Per service: sent by one side minus delivered by the other, i.e.
    /// what the network lost (both sides' counts known and one bridge life:
    /// a restarted ECU-host bridge counts from 0, so then it is empty).
    pub lost: std::collections::BTreeMap<String, u64>,
    /// Bridge failures (a port that could not be opened, zenoh errors).
    pub failures: Vec<String>,
}

#[derive(Debug, Default)]
struct Shared {
    stop: AtomicBool,
    /// Threads of the bridge's path the OS refused SCHED_FIFO.
    rt_refused: AtomicU64,
    attach: Mutex<Option<Attach>>,
    attaches: AtomicU64,
    refused_peers: Mutex<Vec<String>>,
    remote: Mutex<Option<SideStats>>,
    counters: Counters,
    failures: Mutex<Vec<String>>,
}

fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|e| e.into_inner())
}

impl Shared {
    /// SCHED_FIFO for the calling thread and zenoh's (again: zenoh starts
    /// some of its threads only when a peer connects).
    fn raise(&self, prio: Option<i32>) {
        if let Some(p) = prio {
            self.rt_refused
                .fetch_add(crate::rtprio::raise_path(p) as u64, Relaxed);
        }
    }
    fn fail(&self, what: String) {
        eprintln!("rig: remote bridge: {what}");
        let mut f = lock(&self.failures);
        if f.len() < 8 {
            f.push(what);
        }
    }
}

/// A running rig-side bridge; [`RigBridge::finish`] ends it.
pub struct RigBridge {
    zs: zenoh::Session,
    shared: Arc<Shared>,
    threads: Vec<JoinHandle<()>>,
    endpoint: Endpoint,
    rt_priority: Option<i32>,
    _queryables: Vec<zenoh::query::Queryable<()>>,
    _alive: zenoh::liveliness::LivelinessToken,
}

impl RigBridge {
    /// Listens on the endpoint and answers hellos; the bus ports follow when the ECU attaches.
    pub fn serve(cfg: RigServe) -> Result<RigBridge, RemoteError> {
        cfg.endpoint
            .check_listen()
            .map_err(|reason| RemoteError::Config {
                what: "--remote-listen".into(),
                reason,
            })?;
        let zs = zconfig::open(
            zconfig::Side::Rig,
            &cfg.endpoint,
            cfg.zenoh_config.as_deref(),
        )?;
        let shared = Arc::new(Shared::default());
        let session = cfg.session;
        let welcome = serde_json::to_vec(&cfg.welcome).expect("Welcome serialises");
        let sh = shared.clone();
        let hello_q = zs
            .declare_queryable(hello::HELLO_KEY)
            .callback(move |q| {
                let hello: Option<Hello> = q
                    .payload()
                    .and_then(|p| serde_json::from_slice(&p.to_bytes()).ok());
                let Some(h) = hello else {
                    let _ = q.reply_err("not a clutch-hil hello").wait();
                    return;
                };
                match hello::refusal(&h, session) {
                    None => {
                        sh.attaches.fetch_add(1, Relaxed);
                        let _ = q.reply(q.key_expr().clone(), welcome.clone()).wait();
                    }
                    Some(reason) => {
                        let line = format!("refused the ECU host {}: {reason}", h.peer);
                        eprintln!("rig: {line}");
                        let mut r = lock(&sh.refused_peers);
                        if r.len() < 8 {
                            r.push(line);
                        }
                        let _ = q.reply_err(reason).wait();
                    }
                }
            })
            .wait()
            .map_err(zerr)?;
        let clock_q = zs
            .declare_queryable(hello::clock_key(session))
            .callback(|q| {
                let now = hil_bus::rt::now_ns().to_le_bytes();
                let _ = q.reply(q.key_expr().clone(), now.to_vec()).wait();
            })
            .wait()
            .map_err(zerr)?;
        // The ECU host learns from it when the rig is gone without a stop
        // (it gave up waiting, or died).
        let alive = zs
            .liveliness()
            .declare_token(hello::rig_alive_key(session))
            .wait()
            .map_err(zerr)?;
        type Direction = fn(&zenoh::Session, &Shared, &RigServe) -> Result<(), RemoteError>;
        let directions: [(&str, &str, Direction); 2] = [
            ("remote-down", "rig → ECU host", downlink),
            ("remote-up", "ECU host → rig", uplink),
        ];
        let threads = directions
            .into_iter()
            .map(|(name, what, run)| {
                let (zs, sh, cfg) = (zs.clone(), shared.clone(), cfg.clone());
                std::thread::Builder::new()
                    .name(name.into())
                    .spawn(move || {
                        sh.raise(cfg.rt_priority);
                        if let Err(e) = run(&zs, &sh, &cfg) {
                            sh.fail(format!("{what}: {e}"));
                        }
                        sh.counters.add_thread_cpu();
                    })
                    .expect("spawning a thread")
            })
            .collect();
        Ok(RigBridge {
            zs,
            shared,
            threads,
            endpoint: cfg.endpoint,
            rt_priority: cfg.rt_priority,
            _queryables: vec![hello_q, clock_q],
            _alive: alive,
        })
    }

    /// Has an ECU host attached its ECU (so the rig's bus has its ports)?
    pub fn attached(&self) -> bool {
        lock(&self.shared.attach).is_some()
    }

    /// Ends the bridge once the run is over: waits up to `wait` for the ECU
    /// host's final counts (it sends them once its ECU has stopped), then
    /// stops the threads and closes the session.
    pub fn finish(mut self, wait: Duration) -> RemoteReport {
        let t0 = Instant::now();
        while lock(&self.shared.remote).is_none()
            && lock(&self.shared.attach).is_some()
            && t0.elapsed() < wait
        {
            std::thread::sleep(Duration::from_millis(5));
        }
        self.shared.stop.store(true, Relaxed);
        for t in std::mem::take(&mut self.threads) {
            let _ = t.join();
        }
        // Before the close: the zenoh threads' CPU is read from them.
        let mut rig = self.shared.counters.snapshot();
        rig.rt_priority = self
            .rt_priority
            .filter(|_| self.shared.rt_refused.load(Relaxed) == 0);
        let _ = self.zs.close().wait();
        let ecu_host = lock(&self.shared.remote).clone();
        let attaches = self.shared.attaches.load(Relaxed);
        // A restarted ECU-host bridge counts from 0: the two sides' counts
        // are comparable for one life only.
        let lost = ecu_host
            .as_ref()
            .filter(|_| attaches == 1)
            .map(|e| lost_between(&rig, e))
            .unwrap_or_default();
        RemoteReport {
            transport: format!("{TRANSPORT} {}", self.endpoint.scheme.name()),
            listen: self.endpoint.to_string(),
            links: REMOTE_LINKS.iter().map(|s| s.to_string()).collect(),
            attaches,
            refused_peers: lock(&self.shared.refused_peers).clone(),
            rig,
            ecu_host,
            lost,
            failures: lock(&self.shared.failures).clone(),
        }
    }
}

impl Drop for RigBridge {
    /// A bridge dropped without [`RigBridge::finish`] (a run that failed to
    /// start) stops its threads too.
    fn drop(&mut self) {
        self.shared.stop.store(true, Relaxed);
    }
}

/// What one side sent and the other did not deliver, per service.
pub fn lost_between(rig: &SideStats, ecu: &SideStats) -> std::collections::BTreeMap<String, u64> {
    NAMES
        .iter()
        .filter_map(|n| {
            let get = |m: &std::collections::BTreeMap<String, u64>| m.get(*n).copied().unwrap_or(0);
            let (sent, delivered) = if rig.sent.contains_key(*n) {
                (get(&rig.sent), get(&ecu.delivered))
            } else {
                (get(&ecu.sent), get(&rig.delivered))
            };
            (sent > 0).then(|| (n.to_string(), sent.saturating_sub(delivered)))
        })
        .collect()
}

/// Rig bus → network: control, sensors and the tick events the ECU listens on.
fn downlink(zs: &zenoh::Session, sh: &Shared, cfg: &RigServe) -> Result<(), RemoteError> {
    let publisher = zs
        .declare_publisher(hello::down_key(cfg.session))
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .express(true)
        .wait()
        .map_err(zerr)?;
    let attach = loop {
        if sh.stop.load(Relaxed) {
            return Ok(());
        }
        if let Some(a) = *lock(&sh.attach) {
            break a;
        }
        std::thread::sleep(Duration::from_millis(1));
    };
    let bus = Bus::open(&cfg.instance, "remote-rig-down")?;
    let control = bus.subscriber::<topic::RigControl>()?;
    let sensors = bus.subscriber::<topic::PlantSensors>()?;
    let mut listeners: Vec<(Event, EventListener)> = Vec::new();
    mirror_listeners(&bus, cfg.lockstep, &attach, &mut listeners)?;
    let mut mirrored = attach;
    poll::tight_timer_slack();
    let mut batch = BatchWriter::new(cfg.session);
    let mut events: Vec<(Event, u16)> = Vec::with_capacity(64);
    let mut last_control: Option<hil_core::msg::RigControl> = None;
    // Realtime: on the plant's schedule (a sample every tick).
    let mut pacer = poll::Pacer::new(cfg.welcome.plant_period_ns, 1, cfg.poll, cfg.poll * 4);
    while !sh.stop.load(Relaxed) {
        // An ECU may open its tick listener only after the start (the
        // Python example does): the ECU host says so, the rig side follows.
        if let Some(a) = *lock(&sh.attach) {
            if a != mirrored {
                mirror_listeners(&bus, cfg.lockstep, &a, &mut listeners)?;
                // A restarted ECU-host bridge has a new bus: it needs the
                // start time again (a local ECU gets it from the history).
                if a.bridge_id != mirrored.bridge_id {
                    if let Some(c) = last_control {
                        push(&mut batch, Item::Control(c), &sh.counters);
                    }
                }
                mirrored = a;
            }
        }
        if listeners.is_empty() {
            pacer.wait();
        } else {
            poll::wait(&listeners, cfg.poll, &mut events);
        }
        // Data after the events seen: each event's sample was published
        // before it was notified, so it is in this batch or an earlier one.
        while let Ok(Some(s)) = control.receive() {
            last_control = Some(*s.payload());
            push(&mut batch, Item::Control(*s.payload()), &sh.counters);
        }
        while let Ok(Some(s)) = sensors.receive() {
            pacer.arrived(s.payload().header.tick, hil_bus::rt::now_ns());
            push(&mut batch, Item::Sensors(*s.payload()), &sh.counters);
        }
        for (e, id) in events.drain(..) {
            push(&mut batch, Item::Event(e, id), &sh.counters);
        }
        if !batch.is_empty() {
            send(&publisher, &batch, &sh.counters)?;
            batch.clear();
        }
    }
    Ok(())
}

/// Opens on the rig's bus the lockstep tick listeners the remote ECU has
/// (and keeps those already open). With none yet, `controller_tick`: the
/// plant starts once every follower listens, and an ECU is woken on its ticks.
fn mirror_listeners(
    bus: &Bus,
    lockstep: bool,
    a: &Attach,
    listeners: &mut Vec<(Event, EventListener)>,
) -> Result<(), RemoteError> {
    if !lockstep {
        return Ok(());
    }
    let want = [
        (
            Event::ControllerTick,
            a.controller_tick_listeners > 0 || a.plant_tick_listeners == 0,
        ),
        (Event::PlantTick, a.plant_tick_listeners > 0),
    ];
    for (e, wanted) in want {
        if wanted && !listeners.iter().any(|(x, _)| *x == e) {
            listeners.push((e, bus.listener(&e.spec())?));
        }
    }
    Ok(())
}

/// The rig-bus ports of an attached ECU's outputs.
struct UpPorts {
    command: TopicPublisher<ClutchCommand>,
    state: TopicPublisher<ControllerState>,
    report: TopicPublisher<TimingReport>,
    done: Option<EventNotifier>,
}

/// Network → rig bus: the ECU's outputs, and the attach and final counts.
fn uplink(zs: &zenoh::Session, sh: &Shared, cfg: &RigServe) -> Result<(), RemoteError> {
    let sub = zs
        .declare_subscriber(hello::up_key(cfg.session))
        .wait()
        .map_err(zerr)?;
    let bus = Bus::open(&cfg.instance, "remote-rig-up")?;
    let mut ports: Option<UpPorts> = None;
    while !sh.stop.load(Relaxed) {
        let Some(items) = receive(&sub, cfg.session, Duration::from_millis(20), &sh.counters)?
        else {
            continue;
        };
        for item in items {
            match &item {
                Item::Attach(json) => {
                    let Ok(a) = serde_json::from_slice::<Attach>(json) else {
                        sh.counters
                            .refused("an attach message this rig cannot read".into());
                        continue;
                    };
                    if ports.is_none() {
                        // The connection's zenoh threads exist now.
                        sh.raise(cfg.rt_priority);
                        ports = Some(UpPorts {
                            command: bus.publisher::<topic::ControllerCommand>()?,
                            state: bus.publisher::<topic::ControllerState>()?,
                            report: bus.publisher::<topic::TimingReport>()?,
                            done: if cfg.lockstep {
                                Some(bus.notifier(&Event::ControllerDone.spec())?)
                            } else {
                                None
                            },
                        });
                    }
                    *lock(&sh.attach) = Some(a);
                }
                Item::Stats(json) => {
                    if let Ok(s) = serde_json::from_slice::<SideStats>(json) {
                        *lock(&sh.remote) = Some(s);
                    }
                }
                other => match &ports {
                    Some(p) => {
                        if deliver(p, other) {
                            sh.counters.delivered(other);
                        } else {
                            sh.counters.publish_failed();
                        }
                    }
                    None => sh.counters.publish_failed(),
                },
            }
        }
    }
    Ok(())
}

/// Puts one ECU output on the rig's bus; false if it could not.
fn deliver(p: &UpPorts, item: &Item) -> bool {
    match item {
        Item::Command(v) => p.command.send_copy(*v).is_ok(),
        Item::ControllerState(v) => p.state.send_copy(*v).is_ok(),
        Item::TimingReport(v) => p.report.send_copy(*v).is_ok(),
        Item::Event(Event::ControllerDone, id) if (*id as usize) <= EVENT_ID_STOP => {
            p.done.as_ref().is_some_and(|n| {
                n.notify_with_custom_event_id(EventId::new(*id as usize))
                    .is_ok()
            })
        }
        // Not something an ECU sends.
        _ => false,
    }
}
