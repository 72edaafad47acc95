//! The ECU host's bridge (`rig remote --connect tcp/ADDR:PORT`): presents
//! the run's session id and ABI version, receives the run, offers the rig's
//! services on this host's own iceoryx2 and forwards between them and the
//! network. Every clock stamp is moved between the two hosts' clocks by the
//! offset measured at connect ([`crate::hello::offset_of`]), so the ECU
//! sees stamps on its clock and the rig sees the ECU's on the rig's.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering::Relaxed};
use std::sync::{mpsc, Arc};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use hil_bus::services::{
    topic, Bus, EventListener, EventNotifier, EventService, TopicPublisher, TopicService,
    TopicSubscriber, EVENT_ID_STOP,
};
use hil_core::msg::{ClutchCommand, ControllerState, RigControl, Sensors, TimingReport};
use iceoryx2::port::update_connections::UpdateConnections as _;
use iceoryx2::prelude::EventId;
use iceoryx2::service::port_factory::PortFactory as _;
use zenoh::Wait as _;

use crate::carry::{push, receive, send};
use crate::endpoint::Endpoint;
use crate::hello::{self, Attach, ClockOffset, Hello, Welcome};
use crate::stats::{Counters, SideStats};
use crate::wire::{self, BatchWriter, Event, Item};
use crate::{poll, zconfig, zerr, RemoteError};

/// How `rig remote` reaches the rig.
#[derive(Debug, Clone)]
pub struct EcuConnect {
    pub endpoint: Endpoint,
    pub zenoh_config: Option<PathBuf>,
    /// The run's session id (the rig prints it).
    pub session: u64,
    /// The bus ABI version presented (this build's; tests present another).
    pub abi_version: u32,
    /// Who is asking, for the rig's log.
    pub peer: String,
    /// How long to look for the rig.
    pub timeout: Duration,
}

/// A rig that accepted this host.
/// The rig's liveliness token as the ECU host sees it (put: there; delete: gone).
type RigAlive =
    zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>;

pub struct Connected {
    zs: zenoh::Session,
    rig_alive: RigAlive,
    endpoint: Endpoint,
    session: u64,
    welcome: Welcome,
    clock: ClockOffset,
}

/// Looks for the rig until the timeout, presents the session, measures the clock.
pub fn connect(c: &EcuConnect) -> Result<Connected, RemoteError> {
    let zs = zconfig::open(
        zconfig::Side::EcuHost,
        &c.endpoint,
        c.zenoh_config.as_deref(),
    )?;
    let deadline = Instant::now() + c.timeout;
    let mut hello = Hello::new(c.session, c.peer.clone());
    hello.abi_version = c.abi_version;
    let body = serde_json::to_vec(&hello).expect("Hello serialises");
    let bad = |reason: String| RemoteError::BadAnswer {
        endpoint: c.endpoint.to_string(),
        reason,
    };
    let welcome = 'found: loop {
        let left = deadline.saturating_duration_since(Instant::now());
        if left.is_zero() {
            let _ = zs.close().wait();
            return Err(RemoteError::NoRig {
                endpoint: c.endpoint.to_string(),
                timeout_s: c.timeout.as_secs_f64(),
            });
        }
        let replies = zs
            .get(hello::HELLO_KEY)
            .payload(body.clone())
            .timeout(left.min(Duration::from_secs(1)))
            .wait()
            .map_err(zerr)?;
        // The first reply decides (there is one rig per address).
        if let Ok(reply) = replies.recv() {
            match reply.result() {
                Ok(sample) => {
                    let w: Welcome = serde_json::from_slice(&sample.payload().to_bytes())
                        .map_err(|e| bad(e.to_string()))?;
                    break 'found w;
                }
                Err(e) => {
                    let reason = String::from_utf8_lossy(&e.payload().to_bytes()).into_owned();
                    let _ = zs.close().wait();
                    return Err(RemoteError::Refused {
                        endpoint: c.endpoint.to_string(),
                        reason,
                    });
                }
            }
        }
        // Nobody answered yet (the rig is not up, or the link not yet connected).
        std::thread::sleep(Duration::from_millis(50).min(left));
    };
    let clock =
        measure_clock(&zs, c.session).ok_or_else(|| bad("no answer to the clock query".into()))?;
    let rig_alive = zs
        .liveliness()
        .declare_subscriber(hello::rig_alive_key(c.session))
        .history(true)
        .wait()
        .map_err(zerr)?;
    Ok(Connected {
        zs,
        rig_alive,
        endpoint: c.endpoint,
        session: c.session,
        welcome,
        clock,
    })
}

/// Sixteen round trips on the rig's clock; the fastest one's estimate.
fn measure_clock(zs: &zenoh::Session, session: u64) -> Option<ClockOffset> {
    let key = hello::clock_key(session);
    let mut samples = Vec::new();
    for _ in 0..16 {
        let t0 = hil_bus::rt::now_ns();
        let Ok(replies) = zs.get(&key).timeout(Duration::from_secs(1)).wait() else {
            continue;
        };
        if let Ok(reply) = replies.recv() {
            let t2 = hil_bus::rt::now_ns();
            if let Ok(s) = reply.result() {
                if let Ok(b) = <[u8; 8]>::try_from(s.payload().to_bytes().as_ref()) {
                    samples.push(hello::offset_of(t0, u64::from_le_bytes(b), t2));
                }
            }
        }
    }
    hello::best(&samples)
}

#[derive(Debug, Default)]
struct Shared {
    stop: AtomicBool,
    /// A thread of the bridge's path the OS refused SCHED_FIFO.
    rt_refused: AtomicBool,
    /// The rig ended the run (stop, or the lockstep end event, came down).
    ended: AtomicBool,
    counters: Counters,
}

/// The running ECU-host bridge.
pub struct EcuBridge {
    zs: zenoh::Session,
    rig_alive: RigAlive,
    rt_priority: Option<i32>,
    shared: Arc<Shared>,
    threads: Vec<JoinHandle<Result<(), RemoteError>>>,
    session: u64,
    endpoint: Endpoint,
    clock: ClockOffset,
    life: u32,
    instance: String,
}

impl Connected {
    pub fn welcome(&self) -> &Welcome {
        &self.welcome
    }
    pub fn clock(&self) -> ClockOffset {
        self.clock
    }
    pub fn endpoint(&self) -> Endpoint {
        self.endpoint
    }

    /// Offers the rig's services on this host's instance `instance` and
    /// starts forwarding; returns once the ports are there (so connect.json
    /// can be written). `life` counts this host's bridge starts for the run.
    /// `rt_priority`: SCHED_FIFO for the bridge's path ([`crate::rtprio`]).
    pub fn serve(
        self,
        instance: &str,
        poll: Duration,
        life: u32,
        rt_priority: Option<i32>,
    ) -> Result<EcuBridge, RemoteError> {
        let refused = rt_priority.map_or(0, crate::rtprio::raise_path_of_zenoh);
        let shared = Arc::new(Shared::default());
        let lockstep = self.welcome.mode == "lockstep";
        let w = &self.welcome;
        let periods = (
            w.plant_period_ns,
            w.controller_period_ns / w.plant_period_ns.max(1),
        );
        let mut threads = Vec::new();
        let (ready_tx, ready_rx) = mpsc::channel::<Result<(), String>>();
        for dir in [Dir::Down, Dir::Up] {
            let (zs, sh, tx) = (self.zs.clone(), shared.clone(), ready_tx.clone());
            let (inst, session, offset) =
                (instance.to_string(), self.session, self.clock.offset_ns);
            threads.push(
                std::thread::Builder::new()
                    .name(format!("remote-{dir:?}").to_lowercase())
                    .spawn(move || {
                        let refused_here =
                            rt_priority.is_some_and(|p| !crate::rtprio::set_fifo(0, p));
                        if refused_here {
                            sh.rt_refused.store(true, Relaxed);
                        }
                        let r = match dir {
                            Dir::Down => downlink(&zs, &sh, &inst, session, offset, &tx),
                            Dir::Up => uplink(
                                &zs,
                                &sh,
                                &inst,
                                session,
                                offset,
                                Uplink {
                                    lockstep,
                                    poll,
                                    life,
                                    tick_ns: periods.0,
                                    ecu_every_ticks: periods.1,
                                },
                                &tx,
                            ),
                        };
                        if let Err(e) = &r {
                            let _ = tx.send(Err(e.to_string()));
                        }
                        sh.counters.add_thread_cpu();
                        r
                    })
                    .expect("spawning a thread"),
            );
        }
        drop(ready_tx);
        for _ in 0..2 {
            match ready_rx.recv() {
                Ok(Ok(())) => {}
                Ok(Err(e)) => {
                    shared.stop.store(true, Relaxed);
                    return Err(RemoteError::Zenoh(e));
                }
                Err(_) => return Err(RemoteError::Zenoh("a bridge thread ended".into())),
            }
        }
        if refused > 0 {
            shared.rt_refused.store(true, Relaxed);
        }
        Ok(EcuBridge {
            zs: self.zs,
            rig_alive: self.rig_alive,
            rt_priority,
            shared,
            threads,
            session: self.session,
            endpoint: self.endpoint,
            clock: self.clock,
            life,
            instance: instance.to_string(),
        })
    }
}

#[derive(Debug, Clone, Copy)]
enum Dir {
    Down,
    Up,
}

impl EcuBridge {
    /// Has the rig ended the run?
    fn ended(&self) -> bool {
        self.shared.ended.load(Relaxed)
    }

    /// Bridges until the run is over and the local ECU has stopped (its
    /// last messages forwarded), `ecu_gone` says it exited, or a shutdown
    /// is requested; then sends this side's counts to the rig and closes.
    pub fn run(self, mut ecu_gone: impl FnMut() -> bool) -> Result<SideStats, RemoteError> {
        let watch = Bus::open(&self.instance, "remote-ecu-watch")?;
        let command = watch.topic::<topic::ControllerCommand>()?;
        let mut ended_at: Option<Instant> = None;
        let mut gone_at: Option<Instant> = None;
        let mut rig_gone = false;
        loop {
            std::thread::sleep(Duration::from_millis(10));
            if hil_bus::shutdown::requested() || self.threads.iter().any(|t| t.is_finished()) {
                break;
            }
            while let Ok(Some(s)) = self.rig_alive.try_recv() {
                rig_gone = s.kind() == zenoh::sample::SampleKind::Delete;
            }
            // The rig went away without ending the run (it gave up waiting
            // for the ECU, or died): nothing more will come.
            if rig_gone && !self.ended() {
                break;
            }
            if self.ended() && ended_at.is_none() {
                ended_at = Some(Instant::now());
            }
            if let Some(t) = ended_at {
                let ecu_stopped = command.dynamic_config().number_of_publishers() == 0;
                if (ecu_stopped && t.elapsed() > Duration::from_millis(100))
                    || t.elapsed() > Duration::from_secs(5)
                {
                    break;
                }
            }
            if gone_at.is_none() && ecu_gone() {
                gone_at = Some(Instant::now());
            }
            // What it sent last is forwarded within a few polls.
            if gone_at.is_some_and(|t| t.elapsed() > Duration::from_millis(200)) {
                break;
            }
        }
        self.shared.stop.store(true, Relaxed);
        let mut failure = None;
        for t in self.threads {
            if let Ok(Err(e)) = t.join() {
                failure.get_or_insert(e);
            }
        }
        let mut stats = self.shared.counters.snapshot();
        stats.clock = Some(self.clock);
        stats.bridge_life = self.life;
        stats.rt_priority = self
            .rt_priority
            .filter(|_| !self.shared.rt_refused.load(Relaxed));
        // The same session and key as the data: it arrives after all of it.
        if let Ok(p) = self
            .zs
            .declare_publisher(hello::up_key(self.session))
            .wait()
        {
            let mut b = BatchWriter::new(self.session);
            b.push(&Item::Stats(
                serde_json::to_vec(&stats).expect("SideStats serialises"),
            ));
            let _ = p.put(b.bytes()).wait();
        }
        // Give the last message time to leave before the session closes.
        std::thread::sleep(Duration::from_millis(100));
        let _ = self.zs.close().wait();
        match failure {
            Some(e) => Err(e),
            None if rig_gone && !self.shared.ended.load(Relaxed) => Err(RemoteError::RigGone {
                endpoint: self.endpoint.to_string(),
            }),
            None => Ok(stats),
        }
    }
}

/// The ECU host's bus ports for what comes down.
struct DownPorts {
    control: TopicPublisher<RigControl>,
    sensors: TopicPublisher<Sensors>,
    plant_tick: EventNotifier,
    controller_tick: EventNotifier,
}

/// Network → ECU host bus.
fn downlink(
    zs: &zenoh::Session,
    sh: &Shared,
    instance: &str,
    session: u64,
    offset_ns: i64,
    ready: &mpsc::Sender<Result<(), String>>,
) -> Result<(), RemoteError> {
    let bus = Bus::open(instance, "remote-ecu-down")?;
    let p = DownPorts {
        control: bus.publisher::<topic::RigControl>()?,
        sensors: bus.publisher::<topic::PlantSensors>()?,
        plant_tick: bus.notifier(&Event::PlantTick.spec())?,
        controller_tick: bus.notifier(&Event::ControllerTick.spec())?,
    };
    // The session, for an ECU that learns it from rig/control (history 1),
    // before the rig's own announcement can come down.
    let _ = p.control.send_copy(RigControl::new(session, 0, false));
    let sub = zs
        .declare_subscriber(hello::down_key(session))
        .wait()
        .map_err(zerr)?;
    let _ = ready.send(Ok(()));
    let mut connected = Instant::now();
    while !sh.stop.load(Relaxed) {
        // iceoryx2 hands its history (the session, the start time) to a
        // subscriber that came later only when the publisher looks: an ECU
        // started after the start (a restarted one) must get it too.
        if connected.elapsed() > Duration::from_millis(10) {
            connected = Instant::now();
            let _ = p.control.update_connections();
            let _ = p.sensors.update_connections();
        }
        let Some(items) = receive(&sub, session, Duration::from_millis(10), &sh.counters)? else {
            continue;
        };
        for mut item in items {
            wire::shift_item(&mut item, offset_ns);
            let ok = match &item {
                Item::Control(c) => {
                    if c.stop == 1 {
                        sh.ended.store(true, Relaxed);
                    }
                    p.control.send_copy(*c).is_ok()
                }
                Item::Sensors(s) => p.sensors.send_copy(*s).is_ok(),
                Item::Event(e, id) => {
                    if *id as usize == EVENT_ID_STOP {
                        sh.ended.store(true, Relaxed);
                    }
                    let n = match e {
                        Event::PlantTick => &p.plant_tick,
                        Event::ControllerTick => &p.controller_tick,
                        Event::ControllerDone => continue,
                    };
                    n.notify_with_custom_event_id(EventId::new(*id as usize))
                        .is_ok()
                }
                _ => false,
            };
            if ok {
                sh.counters.delivered(&item);
            } else {
                sh.counters.publish_failed();
            }
        }
    }
    Ok(())
}

/// How long a lockstep ECU may take between its command port and its tick
/// listener before it is taken to be one that polls without events.
const LISTENER_GRACE: Duration = Duration::from_secs(1);

/// How the uplink runs: the run's mode and periods, how often it looks.
struct Uplink {
    lockstep: bool,
    poll: Duration,
    life: u32,
    tick_ns: u64,
    ecu_every_ticks: u64,
}

/// The ECU host's bus ports for what goes up.
struct UpPorts {
    /// The command service: its publisher count says the ECU is there.
    command_svc: TopicService<ClutchCommand>,
    command: TopicSubscriber<ClutchCommand>,
    state: TopicSubscriber<ControllerState>,
    report: TopicSubscriber<TimingReport>,
    /// The tick events: their listener counts say how the ECU is driven.
    plant_tick: EventService,
    controller_tick: EventService,
    /// Lockstep: the ECU's done event, woken on; empty otherwise (paced).
    listeners: Vec<(Event, EventListener)>,
}

impl UpPorts {
    /// Opens them on this host's bus (in lockstep with the done listener).
    fn open(bus: &Bus, lockstep: bool) -> Result<Self, RemoteError> {
        let command_svc = bus.topic::<topic::ControllerCommand>()?;
        let command = command_svc
            .subscriber_builder()
            .create()
            .map_err(zerr_dbg)?;
        let state = bus.subscriber::<topic::ControllerState>()?;
        let report = bus.subscriber::<topic::TimingReport>()?;
        let plant_tick = bus.event(&Event::PlantTick.spec())?;
        let controller_tick = bus.event(&Event::ControllerTick.spec())?;
        let listeners: Vec<(Event, EventListener)> = if lockstep {
            vec![(
                Event::ControllerDone,
                bus.listener(&Event::ControllerDone.spec())?,
            )]
        } else {
            Vec::new()
        };
        Ok(UpPorts {
            command_svc,
            command,
            state,
            report,
            plant_tick,
            controller_tick,
            listeners,
        })
    }

    /// What the rig is told of this bridge: the ECU's tick listeners now.
    fn attach(&self, life: u32, bridge_id: u64) -> Attach {
        Attach {
            plant_tick_listeners: self.plant_tick.dynamic_config().number_of_listeners(),
            controller_tick_listeners: self.controller_tick.dynamic_config().number_of_listeners(),
            bridge_life: life,
            bridge_id,
        }
    }
}

/// ECU host bus → network: the ECU's outputs (attach first).
fn uplink(
    zs: &zenoh::Session,
    sh: &Shared,
    instance: &str,
    session: u64,
    offset_ns: i64,
    how: Uplink,
    ready: &mpsc::Sender<Result<(), String>>,
) -> Result<(), RemoteError> {
    let bus = Bus::open(instance, "remote-ecu-up")?;
    let ports = UpPorts::open(&bus, how.lockstep)?;
    let publisher = zs
        .declare_publisher(hello::up_key(session))
        .congestion_control(zenoh::qos::CongestionControl::Block)
        .express(true)
        .wait()
        .map_err(zerr)?;
    let _ = ready.send(Ok(()));
    let bridge_id = hil_bus::rt::now_ns() ^ (u64::from(std::process::id()) << 40);
    let Some(attach) = wait_for_attach(&ports, sh, &how, bridge_id) else {
        return Ok(());
    };
    let mut batch = BatchWriter::new(session);
    batch.push(&Item::Attach(
        serde_json::to_vec(&attach).expect("Attach serialises"),
    ));
    send(&publisher, &batch, &sh.counters)?;
    batch.clear();
    poll::tight_timer_slack();
    forward_up(&ports, &publisher, sh, offset_ns, &how, attach, batch)
}

/// Attach: waits for the ECU's command port, and in lockstep for its tick
/// listener (or [`LISTENER_GRACE`] without one). `None`: stopped first.
fn wait_for_attach(ports: &UpPorts, sh: &Shared, how: &Uplink, bridge_id: u64) -> Option<Attach> {
    let mut seen_publisher: Option<Instant> = None;
    loop {
        if sh.stop.load(Relaxed) {
            return None;
        }
        if ports.command_svc.dynamic_config().number_of_publishers() > 0 {
            let since = *seen_publisher.get_or_insert_with(Instant::now);
            let a = ports.attach(how.life, bridge_id);
            let listens = a.plant_tick_listeners + a.controller_tick_listeners > 0;
            if !how.lockstep || listens || since.elapsed() > LISTENER_GRACE {
                return Some(a);
            }
        }
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// The steady state, until the stop (one last drain after it): on the
/// ECU's schedule, what it published goes up in one batch. No allocation
/// but a changed attach (a listener the ECU opened later) told to the rig.
fn forward_up(
    ports: &UpPorts,
    publisher: &zenoh::pubsub::Publisher<'_>,
    sh: &Shared,
    offset_ns: i64,
    how: &Uplink,
    attach: Attach,
    mut batch: BatchWriter,
) -> Result<(), RemoteError> {
    let poll_every = how.poll;
    let mut events: Vec<(Event, u16)> = Vec::with_capacity(64);
    let mut told = attach;
    // Realtime: on the ECU's schedule (a command every ECU period).
    let mut pacer = poll::Pacer::new(how.tick_ns, how.ecu_every_ticks, poll_every, poll_every * 4);
    let mut checked = Instant::now();
    loop {
        let stopping = sh.stop.load(Relaxed);
        // A listener the ECU opened later (after the start) is told to the rig.
        if how.lockstep && checked.elapsed() > Duration::from_millis(5) {
            checked = Instant::now();
            let now = ports.attach(how.life, attach.bridge_id);
            if now != told {
                batch.push(&Item::Attach(
                    serde_json::to_vec(&now).expect("Attach serialises"),
                ));
                told = now;
            }
        }
        if ports.listeners.is_empty() {
            pacer.wait();
        } else {
            poll::wait(&ports.listeners, poll_every, &mut events);
        }
        collect_up(
            ports,
            &mut pacer,
            &mut events,
            &mut batch,
            offset_ns,
            &sh.counters,
        );
        if !batch.is_empty() {
            send(publisher, &batch, &sh.counters)?;
            batch.clear();
        }
        // One last drain after the stop, then out.
        if stopping {
            return Ok(());
        }
    }
}

/// Everything the ECU published since the last look, and the events woken
/// on, into `batch` with their stamps moved to the rig's clock; the pacer
/// learns when the commands arrive.
fn collect_up(
    ports: &UpPorts,
    pacer: &mut poll::Pacer,
    events: &mut Vec<(Event, u16)>,
    batch: &mut BatchWriter,
    offset_ns: i64,
    counters: &Counters,
) {
    let mut up = |item: Item| {
        let mut item = item;
        wire::shift_item(&mut item, -offset_ns);
        push(batch, item, counters);
    };
    while let Ok(Some(s)) = ports.command.receive() {
        pacer.arrived(s.payload().header.tick, hil_bus::rt::now_ns());
        up(Item::Command(*s.payload()));
    }
    while let Ok(Some(s)) = ports.state.receive() {
        up(Item::ControllerState(*s.payload()));
    }
    while let Ok(Some(s)) = ports.report.receive() {
        up(Item::TimingReport(*s.payload()));
    }
    for (e, id) in events.drain(..) {
        up(Item::Event(e, id));
    }
}

fn zerr_dbg(e: impl std::fmt::Debug) -> RemoteError {
    RemoteError::Zenoh(format!("{e:?}"))
}
