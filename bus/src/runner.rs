//! The runners: drive any [`Task`] over iceoryx2, in realtime (absolute
//! deadlines, newest-message links, statistics, overrun policy) or lockstep
//! (plant tick events). The tick schedule and the visibility rule live in
//! [`crate::schedule`]; this module only moves messages between the bus and
//! the task's typed inputs and outputs ([`Ports`]).
//!
//! A process `main` parses its arguments, builds its task and calls
//! [`run_process`].

use std::time::{Duration, Instant};

use iceoryx2::port::update_connections::UpdateConnections as _;
use iceoryx2::prelude::{EventId, PortFactory as _, ZeroCopySend};

use crate::alloc_count;
use crate::config::{Links, LockstepWait, TimingSpec};
use crate::error::ProcessError;
use crate::msg::{
    ActuatorState, ClutchCommand, ControllerState, HasHeader, Header, PlantState, ProcessKind,
    Sensors, Validate,
};
use crate::process::{
    Control, ExitCode, LockstepStats, ProcessArgs, ProcessOutcome, ProcessStatus, RtLoop, RunMode,
};
use crate::rt::now_ns;
use crate::schedule::{
    ActuatorIn, ActuatorInbound, Arrival, ControllerIn, ControllerInbound, ControllerOut, PlantIn,
    PlantInbound, PlantOut, Task,
};
use crate::services::{
    self, drain_each, events, tick_event_id, topic, Bus, EventListener, EventNotifier, EventSpec,
    TopicPublisher, TopicSubscriber, EVENT_ID_STOP, VIEWER_ACK_EVERY_TICKS,
};
use crate::timing::{IoCounters, OverrunAction};

/// How long a process waits for the rig's start time.
const START_TIMEOUT: Duration = Duration::from_secs(60);
/// How long a lockstep follower waits for its next plant tick.
const FOLLOWER_TICK_TIMEOUT: Duration = Duration::from_secs(30);
/// How long the lockstep plant waits for the actuator's state of a tick.
const ACTUATOR_TIMEOUT: Duration = Duration::from_secs(10);
/// How long the lockstep plant waits for the ECU before going on without it.
const CONTROLLER_TIMEOUT: Duration = Duration::from_secs(2);

/// What a runner needs besides the task: the run's timing and periods.
#[derive(Debug, Clone)]
pub struct RunConfig {
    pub args: ProcessArgs,
    pub links: Links,
    pub timing: TimingSpec,
    /// Plant tick [s] (every period below is in these ticks).
    pub tick_s: f64,
    /// This task's period in plant ticks (plant 1, actuator 1, ECU 10 by default).
    pub period_ticks: u64,
    /// The ECU's period in plant ticks (the lockstep leader waits for it).
    pub controller_period_ticks: u64,
}

impl RunConfig {
    pub fn tick_ns(&self) -> u64 {
        (self.tick_s * 1e9).round() as u64
    }
    /// Test hook for the overrun policy: the plant busy-waits in one chosen cycle.
    fn slow_cycle_hook(&self, kind: ProcessKind, tick: u64) {
        let t = &self.timing;
        if kind == ProcessKind::Plant && t.slow_cycle_us > 0 && tick == t.slow_cycle {
            let until = now_ns() + t.slow_cycle_us * 1000;
            while now_ns() < until {
                std::hint::spin_loop();
            }
        }
    }
}

/// How a run ended (mapped to the process exit code).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Finish {
    /// The scenario ended or the rig asked to stop.
    Done,
    /// The overrun policy stopped the run at this cycle / plant tick.
    OverrunHalt { cycle: u64, tick: u64 },
}

/// The bus side of one task: its publishers, subscribers and inbound links.
pub trait Ports: Sized {
    type Sample: Copy;
    type Inputs: Copy;
    type Outputs: Copy;
    const KIND: ProcessKind;
    /// Lockstep: the event this process acknowledges a tick on (none for the leader).
    const DONE_EVENT: Option<EventSpec>;
    /// Lockstep followers: the event the plant wakes this process with.
    const TICK_EVENT: EventSpec = events::PLANT_TICK;

    fn open(bus: &Bus, cfg: &RunConfig) -> Result<Self, ProcessError>;
    /// Connect to every peer now, outside the measured loop (the first
    /// receive/send would otherwise open shared memory inside cycle 0).
    fn connect(&mut self);
    /// Drain every subscriber into its inbound link. Real-time safe.
    fn receive(&mut self, arrival: Arrival, io: &mut IoCounters);
    /// The inputs visible at `tick`. Real-time safe.
    fn inputs(&mut self, tick: u64) -> Self::Inputs;
    fn publish_sample(&mut self, sample: &Self::Sample, io: &mut IoCounters);
    /// `missed`: the previous cycle missed its deadline (trace marker).
    fn publish(&mut self, out: &Self::Outputs, missed: bool, io: &mut IoCounters);
    /// Header of the newest message published (stamps timing reports).
    fn header(&self) -> Header;
    /// Messages sent so far per data topic (the sender's own count).
    fn sent(&self) -> Vec<(&'static str, u64)>;
    /// Realtime: the tick (in the plant's time base) the task steps at, once
    /// its inputs are taken. The plant counts its own ticks (after a skipped
    /// cycle it lags the wall clock); the ECU stamps its step with the tick
    /// of the sample it answers, so its outputs line up with the plant's
    /// time even when the plant lags. Default: the wall tick.
    fn task_tick(&self, wall_tick: u64) -> u64 {
        wall_tick
    }
    /// Lockstep followers: the tick of the newest sensor sample received
    /// (the plant's clock), `None` before the first.
    fn newest_tick(&self) -> Option<u64> {
        None
    }
    /// Lockstep followers: how this process waits for its ticks, given
    /// `[timing] lockstep_wait`. Default: as configured.
    fn lockstep_wait(configured: LockstepWait) -> LockstepWait {
        configured
    }
    /// Sensor-to-actuation latency these inputs complete [ns] (the plant's).
    fn e2e_latency_ns(&mut self, _inputs: &Self::Inputs, _now_ns: u64) -> Option<u64> {
        None
    }
    /// Lockstep role: followers wait for plant ticks; the plant overrides this.
    fn run_lockstep<T>(
        &mut self,
        bus: &Bus,
        task: &mut T,
        cfg: &RunConfig,
        control: &mut Control,
        warnings: &mut Vec<String>,
    ) -> Result<Finish, ProcessError>
    where
        T: Task<Sample = Self::Sample, Inputs = Self::Inputs, Outputs = Self::Outputs>,
    {
        let _ = warnings;
        lockstep_follower(self, bus, task, cfg, control)
    }
}

/// Run a process: open the bus and ports, run the task in the requested
/// mode, write `status-<process>.json` next to the run spec (how it ended,
/// warnings: the rig reads this, not the log) and exit with the documented
/// code ([`ExitCode`]). Never returns.
pub fn run_process<P, T>(name: &str, node_name: &str, task: T, cfg: RunConfig) -> !
where
    P: Ports,
    T: Task<Sample = P::Sample, Inputs = P::Inputs, Outputs = P::Outputs>,
{
    let mut task = task;
    let mut warnings = Vec::new();
    let mut sent = Vec::new();
    let result = run_ports::<P, T>(node_name, &mut task, &cfg, &mut warnings, &mut sent);
    let (status, code) = match &result {
        Ok(Finish::Done) => (ProcessOutcome::Done, ExitCode::Ok),
        Ok(Finish::OverrunHalt { .. }) => (ProcessOutcome::OverrunHalt, ExitCode::OverrunHalt),
        Err(_) => (ProcessOutcome::Failed, ExitCode::Failure),
    };
    let detail = match &result {
        Ok(Finish::Done) => String::new(),
        Ok(Finish::OverrunHalt { cycle, tick }) => {
            format!(
                "overrun policy \"{}\" halted the run at cycle {cycle} (tick {tick})",
                cfg.timing
                    .overrun_for(crate::config::TimedProcess::from(P::KIND))
            )
        }
        Err(e) => e.to_string(),
    };
    for w in &warnings {
        eprintln!("{name}: warning: {w}");
    }
    if let Err(e) = cfg.args.write_status(
        P::KIND.name(),
        &ProcessStatus {
            outcome: status,
            detail: detail.clone(),
            warnings,
            sent: sent.into_iter().map(|(t, n)| (t.to_string(), n)).collect(),
        },
    ) {
        eprintln!("{name}: warning: {e}");
    }
    if code != ExitCode::Ok {
        eprintln!("{name}: {detail}");
    }
    std::process::exit(code as i32)
}

fn run_ports<P, T>(
    node_name: &str,
    task: &mut T,
    cfg: &RunConfig,
    warnings: &mut Vec<String>,
    sent: &mut Vec<(&'static str, u64)>,
) -> Result<Finish, ProcessError>
where
    P: Ports,
    T: Task<Sample = P::Sample, Inputs = P::Inputs, Outputs = P::Outputs>,
{
    let bus = Bus::open(&cfg.args.instance, node_name)?;
    let mut ports = P::open(&bus, cfg)?;
    let mut control = Control::new(&bus, cfg.args.session)?;
    let finish = match cfg.args.mode {
        RunMode::Realtime => realtime(&mut ports, &bus, task, cfg, &mut control),
        RunMode::Lockstep => ports.run_lockstep(&bus, task, cfg, &mut control, warnings),
    };
    *sent = ports.sent();
    finish
}

/// The realtime loop: tick k = cycle · period, absolute deadlines from the
/// rig's start time, every message through its link at the tick it was drained.
pub fn realtime<P, T>(
    ports: &mut P,
    bus: &Bus,
    task: &mut T,
    cfg: &RunConfig,
    control: &mut Control,
) -> Result<Finish, ProcessError>
where
    P: Ports,
    T: Task<Sample = P::Sample, Inputs = P::Inputs, Outputs = P::Outputs>,
{
    let start = control.wait_for_start(START_TIMEOUT)?;
    let period_ns = cfg.period_ticks * cfg.tick_ns();
    let mut lp = RtLoop::new(
        bus,
        P::KIND,
        cfg.args.session,
        start,
        period_ns,
        &cfg.timing,
    )?;
    // rt-<process>.json now, and the wake log (timing.wake_log) when the loop ends.
    lp.record_to(&cfg.args, P::KIND.name());
    ports.connect();
    let mut io = IoCounters::default();
    while !task.done() {
        let k = lp.begin() * cfg.period_ticks;
        control.poll();
        if control.stop_requested() {
            break;
        }
        let now = now_ns();
        let sample = task.sample(k, now);
        ports.publish_sample(&sample, &mut io);
        ports.receive(Arrival::Drained { wall_tick: k }, &mut io);
        let inputs = ports.inputs(k);
        // The step's stamp is when its inputs were taken: the "use" time the
        // link ages (`timing.links`) measure the consumed samples against.
        let used_ns = now_ns();
        if let Some(latency) = ports.e2e_latency_ns(&inputs, used_ns) {
            lp.stats_mut().record_e2e_latency_ns(latency);
        }
        let tick = ports.task_tick(k);
        cfg.slow_cycle_hook(P::KIND, tick);
        let out = task.step(tick, &inputs, used_ns);
        ports.publish(&out, lp.last_missed(), &mut io);
        io.rejected += std::mem::take(&mut control.rejected);
        lp.stats_mut().add_io(&std::mem::take(&mut io));
        let header = ports.header();
        if let OverrunAction::Halt { cycle } = lp.end(header) {
            lp.publish_report(header, true);
            return Ok(Finish::OverrunHalt {
                cycle,
                tick: header.tick,
            });
        }
    }
    lp.publish_report(ports.header(), true);
    Ok(Finish::Done)
}

/// Outcome of waiting for a plant tick event.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum TickWait {
    Tick,
    /// The plant signalled the end of the run.
    End,
    /// Stop requested, or nothing within the timeout.
    Stopped,
}

/// Wait until `listener` delivers the event of plant tick `tick` (`None`:
/// any plant tick). Other ids and iceoryx2's own notifier events are
/// ignored; events coalesce, so everything pending is drained. Real-time safe.
/// How it waits is `[timing] lockstep_wait` ([`crate::process::lockstep_wait_slice`]).
pub fn wait_for_tick(
    listener: &EventListener,
    tick: Option<u64>,
    timeout: Duration,
    control: &mut Control,
    wait: crate::config::LockstepWait,
) -> TickWait {
    let t0 = Instant::now();
    loop {
        let (mut got, mut end) = (false, false);
        // A failed wait (e.g. interrupted by a signal) is retried below; the
        // shutdown flag and the timeout end the loop.
        crate::process::lockstep_wait_slice(listener, wait, |id| {
            got |= match tick {
                Some(t) => services::is_tick_event(id, t),
                None => id.as_value() < EVENT_ID_STOP,
            };
            end |= id.as_value() == EVENT_ID_STOP;
            got || end
        });
        if got {
            return TickWait::Tick;
        }
        if end {
            return TickWait::End;
        }
        control.poll();
        if control.stop_requested() || t0.elapsed() > timeout {
            return TickWait::Stopped;
        }
    }
}

/// Spin lockstep: the poller checks the data, then `sched_yield`s, and
/// checks again; it never sleeps in the first [`SPIN_BEFORE_BLOCK_NS`]. A
/// peer running on the other core answers within a few µs and is seen at
/// the next poll; a peer that shares this core (or waits behind another
/// busy task) gets the core by the yield. Measured on this 2-vCPU VM under
/// a load of 2 (10 s tip-in, loop wall time, 4 runs each): yielding after 0
/// / 4 / 16 / 32 / 256 pure spins took 0.087–0.098 / 0.10–0.15 / 0.10–0.14 /
/// 0.20–0.21 / 0.10–0.95 s, and blocking in the listener after a 5–200 µs
/// spin 0.34–4.2 s (a woken task waits up to a time slice for a busy core).
const SPIN_BEFORE_BLOCK_NS: u64 = 1_000_000;
/// Spin lockstep: after [`SPIN_BEFORE_BLOCK_NS`] without data the poller
/// blocks in its listener in slices of this (the peer notifies it after
/// publishing; the end of the run travels there too) and checks for a stop.
const SPIN_BLOCK_SLICE: Duration = Duration::from_millis(1);

/// Spin lockstep: wait until `arrived` (a poll of the pub-sub data, no
/// system call) is true: yield between polls, and after
/// [`SPIN_BEFORE_BLOCK_NS`] block in `listener`, polling again after each
/// wake-up. Drain, poll, block in that order, so a notification cannot be
/// lost between the poll and the wait. `on_event` sees every event id
/// drained; it returns true to stop waiting (the end of the run). Real-time safe.
fn spin_then_block(
    listener: &EventListener,
    timeout: Duration,
    control: &mut Control,
    mut arrived: impl FnMut() -> bool,
    mut on_event: impl FnMut(EventId) -> bool,
) -> TickWait {
    let t0 = now_ns();
    let mut polls = 0u32;
    loop {
        if arrived() {
            return TickWait::Tick;
        }
        polls = polls.wrapping_add(1);
        // SAFETY: plain syscall without arguments; gives the core to
        // another runnable task (a peer sharing it) and returns.
        unsafe { libc::sched_yield() };
        if !polls.is_multiple_of(64) || now_ns().saturating_sub(t0) < SPIN_BEFORE_BLOCK_NS {
            continue;
        }
        // Blocking phase: drain, poll, block.
        let mut end = false;
        let _ = listener.try_wait(|a| end |= on_event(a.id));
        if arrived() {
            return TickWait::Tick;
        }
        if end {
            return TickWait::End;
        }
        let _ = listener.timed_wait(|a| end |= on_event(a.id), SPIN_BLOCK_SLICE);
        if end && !arrived() {
            return TickWait::End;
        }
        control.poll();
        if control.stop_requested() || now_ns().saturating_sub(t0) > timeout.as_nanos() as u64 {
            return TickWait::Stopped;
        }
    }
}

/// Spin lockstep follower: wait until a sensor sample newer than the newest
/// seen so far has arrived (polling the follower's subscribers), or the end of
/// the run on the tick listener. Real-time safe.
fn wait_for_new_sample<P: Ports>(
    ports: &mut P,
    listener: &EventListener,
    timeout: Duration,
    control: &mut Control,
    io: &mut IoCounters,
) -> TickWait {
    let seen = ports.newest_tick();
    let mut polled = IoCounters::default();
    let got = spin_then_block(
        listener,
        timeout,
        control,
        || {
            ports.receive(Arrival::Stamped, &mut polled);
            ports.newest_tick() != seen
        },
        |id| id.as_value() == EVENT_ID_STOP,
    );
    add_polled_io(io, &polled);
    got
}

/// A spin wait's receive counters into the tick's: every rejected message
/// was drained once and counts once; a receive that fails on every poll is
/// one failure of this tick, not one per poll.
fn add_polled_io(io: &mut IoCounters, polled: &IoCounters) {
    io.rejected += polled.rejected;
    io.receive_failures += polled.receive_failures.min(1);
}

/// Spin lockstep plant: wait until the actuator's state of tick `k` has
/// arrived (polling the plant's subscribers; `actuator_done` wakes it once
/// it blocks). Real-time safe.
fn wait_for_actuator_state(
    ports: &mut PlantPorts,
    actuator_done: &EventListener,
    k: u64,
    timeout: Duration,
    control: &mut Control,
    io: &mut IoCounters,
) -> TickWait {
    let mut polled = IoCounters::default();
    let got = spin_then_block(
        actuator_done,
        timeout,
        control,
        || {
            ports.receive(Arrival::Stamped, &mut polled);
            ports.newest_actuator_tick.is_some_and(|t| t >= k)
        },
        |_| false,
    );
    add_polled_io(io, &polled);
    got
}

/// Lockstep follower (actuator, ECU): step on every plant tick that is a
/// multiple of the period, then acknowledge it.
pub fn lockstep_follower<P, T>(
    ports: &mut P,
    bus: &Bus,
    task: &mut T,
    cfg: &RunConfig,
    control: &mut Control,
) -> Result<Finish, ProcessError>
where
    P: Ports,
    T: Task<Sample = P::Sample, Inputs = P::Inputs, Outputs = P::Outputs>,
{
    let done_event = P::DONE_EVENT
        .ok_or_else(|| ProcessError::Lockstep("this process has no tick acknowledgement".into()))?;
    let wait = P::lockstep_wait(cfg.timing.lockstep_wait);
    let tick_listener = bus.listener(&P::TICK_EVENT)?;
    let done = bus.notifier(&done_event)?;
    let period_ns = cfg.period_ticks * cfg.tick_ns();
    let mut stats = LockstepStats::new(bus, P::KIND, cfg.args.session, period_ns)?;
    control.wait_for_start(START_TIMEOUT)?;
    ports.connect();
    let report_every = (1_000_000_000 / period_ns).max(1);
    let mut io = IoCounters::default();
    let mut last_step: Option<u64> = None;
    loop {
        let got = match wait {
            LockstepWait::Event => {
                wait_for_tick(&tick_listener, None, FOLLOWER_TICK_TIMEOUT, control, wait)
            }
            LockstepWait::Spin => wait_for_new_sample(
                ports,
                &tick_listener,
                FOLLOWER_TICK_TIMEOUT,
                control,
                &mut io,
            ),
        };
        if got != TickWait::Tick {
            break;
        }
        // Everything up to the notified tick was published before the
        // notification; the newest sensor sample names that tick.
        ports.receive(Arrival::Stamped, &mut io);
        let Some(newest) = ports.newest_tick() else {
            continue;
        };
        // Step on the newest due tick; a follower that fell behind (the plant
        // stopped waiting for it) skips the overdue steps, never bursts.
        let k = newest - newest % cfg.period_ticks;
        if last_step.is_some_and(|l| k <= l) {
            continue;
        }
        last_step = Some(k);
        // The plant's listener exists once it ticks: connect outside the
        // measured step, not in its first notify.
        let _ = done.update_connections();
        stats.begin();
        let now = now_ns();
        let sample = task.sample(k, now);
        ports.publish_sample(&sample, &mut io);
        let inputs = ports.inputs(k);
        let out = task.step(k, &inputs, now);
        ports.publish(&out, false, &mut io);
        notify(&done, tick_event_id(k), &mut io);
        io.rejected += std::mem::take(&mut control.rejected);
        stats.stats.add_io(&std::mem::take(&mut io));
        let step = k / cfg.period_ticks;
        stats.end(step);
        if step % report_every == report_every - 1 {
            stats.publish_report(ports.header(), false);
        }
    }
    stats.publish_report(ports.header(), true);
    Ok(Finish::Done)
}

/// Lockstep leader (the plant): publishes its sensors, notifies the tick,
/// waits for the actuator (every tick), the ECU (every period) and — for
/// flow control — the viewer, then steps.
pub fn lockstep_leader<T>(
    ports: &mut PlantPorts,
    bus: &Bus,
    task: &mut T,
    cfg: &RunConfig,
    control: &mut Control,
    warnings: &mut Vec<String>,
) -> Result<Finish, ProcessError>
where
    T: Task<Sample = Sensors, Inputs = PlantIn, Outputs = PlantOut>,
{
    let tick_svc = bus.event(&events::PLANT_TICK)?;
    let tick_notifier = tick_svc
        .notifier_builder()
        .create()
        .map_err(services::ice(events::PLANT_TICK.name))?;
    let controller_tick_svc = bus.event(&events::CONTROLLER_TICK)?;
    let controller_tick_notifier = controller_tick_svc
        .notifier_builder()
        .create()
        .map_err(services::ice(events::CONTROLLER_TICK.name))?;
    let actuator_done = bus.listener(&events::ACTUATOR_DONE)?;
    let controller_done = bus.listener(&events::CONTROLLER_DONE)?;
    let viewer_svc = bus.event(&events::VIEWER_DONE)?;
    let viewer_done = viewer_svc
        .listener_builder()
        .create()
        .map_err(services::ice(events::VIEWER_DONE.name))?;
    let mut stats = LockstepStats::new(bus, ProcessKind::Plant, cfg.args.session, cfg.tick_ns())?;
    let start = control.wait_for_start(START_TIMEOUT)?;
    // The actuator listens on plant_tick, the ECU on controller_tick (ours)
    // or plant_tick (an external one following the bus ABI).
    if !services::wait_for_listeners_total(
        &[&tick_svc, &controller_tick_svc],
        2,
        Duration::from_secs(30),
    ) {
        return Err(ProcessError::Lockstep(
            "actuator and controller did not connect".into(),
        ));
    }
    ports.connect();
    // The first notify would otherwise connect to the listeners (allocating inside tick 0).
    let _ = tick_notifier.update_connections();
    let _ = controller_tick_notifier.update_connections();
    let wait = cfg.timing.lockstep_wait;
    let mut viewer = ViewerPacing::new(viewer_svc.dynamic_config().number_of_notifiers() > 0);
    let mut controller_alive = true;
    let mut io = IoCounters::default();
    // Start at the common start time, so the rig can time the loop.
    crate::rt::sleep_until_ns(start);
    let mut k = 0u64;
    while !task.done() {
        stats.begin();
        control.poll();
        if control.stop_requested() {
            break;
        }
        if viewer.pace(&viewer_done, k) {
            warnings.push("the viewer stopped acknowledging; no longer waiting for it".into());
        }
        let now = now_ns();
        let sensors = task.sample(k, now);
        ports.publish_sample(&sensors, &mut io);
        notify(&tick_notifier, tick_event_id(k), &mut io);
        let ecu_tick = k.is_multiple_of(cfg.controller_period_ticks);
        if ecu_tick {
            notify(&controller_tick_notifier, tick_event_id(k), &mut io);
        }
        let actuator = match wait {
            LockstepWait::Event => {
                wait_for_tick(&actuator_done, Some(k), ACTUATOR_TIMEOUT, control, wait)
            }
            LockstepWait::Spin => wait_for_actuator_state(
                ports,
                &actuator_done,
                k,
                ACTUATOR_TIMEOUT,
                control,
                &mut io,
            ),
        };
        match actuator {
            TickWait::Tick => {}
            _ if control.stop_requested() => break,
            _ => {
                return Err(ProcessError::Lockstep(format!(
                    "the actuator did not answer tick {k} within 10 s"
                )))
            }
        }
        ports.receive(Arrival::Stamped, &mut io);
        // The ECU's command of tick k is visible from tick k + 1 on, so the
        // plant steps tick k while the ECU computes and waits for it only
        // before the next tick's sensors (the actuator reads the command then).
        let inputs = ports.inputs(k);
        let out = task.step(k, &inputs, now);
        ports.publish(&out, false, &mut io);
        if controller_alive && ecu_tick {
            match wait_for_tick(&controller_done, Some(k), CONTROLLER_TIMEOUT, control, wait) {
                TickWait::Tick => {}
                _ if control.stop_requested() => break,
                _ => {
                    warnings.push(format!(
                        "the controller did not answer tick {k}; continuing without waiting for it"
                    ));
                    controller_alive = false;
                }
            }
        }
        io.rejected += std::mem::take(&mut control.rejected);
        stats.stats.add_io(&std::mem::take(&mut io));
        stats.end(k);
        if k % 1000 == 999 {
            stats.publish_report(ports.header(), false);
        }
        k += 1;
    }
    stats.publish_report(ports.header(), true);
    notify(&tick_notifier, EventId::new(EVENT_ID_STOP), &mut io);
    notify(
        &controller_tick_notifier,
        EventId::new(EVENT_ID_STOP),
        &mut io,
    );
    Ok(Finish::Done)
}

/// Lockstep flow control so the logger never loses a sample: the viewer
/// acknowledges every `VIEWER_ACK_EVERY_TICKS` ticks and the plant never runs
/// more than two such blocks ahead (see `bus::services`).
struct ViewerPacing {
    alive: bool,
    acks: u64,
}

impl ViewerPacing {
    fn new(alive: bool) -> Self {
        ViewerPacing { alive, acks: 0 }
    }

    /// Returns true when the viewer just stopped answering (then it is no longer waited for).
    fn pace(&mut self, viewer_done: &EventListener, k: u64) -> bool {
        // Viewer acks carry tick ids (< 251); iceoryx2's own notifier
        // created/dropped/dead events (ids 252–254) are not acks.
        let ack_count = |id: usize, count: u64| if id < EVENT_ID_STOP { count } else { 0 };
        if !self.alive {
            return false;
        }
        // Acks are drained only where they are needed, once per
        // VIEWER_ACK_EVERY_TICKS ticks (their counts accumulate in the event
        // meanwhile), not with a system call on every tick.
        if k >= 2 * VIEWER_ACK_EVERY_TICKS && k.is_multiple_of(VIEWER_ACK_EVERY_TICKS) {
            let need = k / VIEWER_ACK_EVERY_TICKS - 1;
            let acks = &mut self.acks;
            let _ = viewer_done.try_wait(|a| *acks += ack_count(a.id.as_value(), a.count));
            let t0 = Instant::now();
            while self.acks < need {
                let acks = &mut self.acks;
                let _ = viewer_done.timed_wait(
                    |a| *acks += ack_count(a.id.as_value(), a.count),
                    Duration::from_millis(50),
                );
                if t0.elapsed() > Duration::from_secs(5) {
                    self.alive = false;
                    return true;
                }
            }
        }
        false
    }
}

/// A publisher that numbers what it sends: `header.seq` is the count of
/// messages sent before (the sender's own count, `summary.trace.topics.*.sent`).
/// A failed send is counted in `io.send_failures` and takes no number, so a
/// gap in `seq` on the receiving side is always a lost sample.
pub struct CountedPublisher<T: std::fmt::Debug + Copy + ZeroCopySend + 'static> {
    publisher: TopicPublisher<T>,
    topic: &'static str,
    sent: u64,
}

impl<T: std::fmt::Debug + Copy + ZeroCopySend + HasHeader + 'static> CountedPublisher<T> {
    pub fn new<Tp: services::Topic<Payload = T>>(bus: &Bus) -> Result<Self, ProcessError> {
        Ok(CountedPublisher {
            publisher: bus.publisher::<Tp>()?,
            topic: Tp::SPEC.name,
            sent: 0,
        })
    }
    /// Real-time safe.
    #[inline]
    pub fn send(&mut self, mut v: T, io: &mut IoCounters) {
        v.header_mut().seq = self.sent as u32; // wraps after 2^32 messages (50 days at 1 kHz)
        if alloc_count::excluded(|| self.publisher.send_copy(v)).is_ok() {
            self.sent += 1;
        } else {
            io.send_failures += 1;
        }
    }
    fn update_connections(&self) {
        let _ = self.publisher.update_connections();
    }
    /// (topic name, messages sent).
    pub fn sent(&self) -> (&'static str, u64) {
        (self.topic, self.sent)
    }
}

/// Send a payload; a failed send is counted, never dropped silently.
/// iceoryx2's internal per-send allocation is kept out of our per-cycle
/// allocation count (see `bus::alloc_count`). Real-time safe.
#[inline]
pub fn send<T: std::fmt::Debug + Copy + ZeroCopySend + 'static>(
    p: &TopicPublisher<T>,
    v: T,
    io: &mut IoCounters,
) {
    if alloc_count::excluded(|| p.send_copy(v)).is_err() {
        io.send_failures += 1;
    }
}

#[inline]
fn notify(n: &EventNotifier, id: EventId, io: &mut IoCounters) {
    if n.notify_with_custom_event_id(id).is_err() {
        io.send_failures += 1;
    }
}

/// Drain `sub` through [`drain_each`], counting rejects and receive failures.
#[inline]
fn drain<T>(sub: &TopicSubscriber<T>, session_id: u64, io: &mut IoCounters, f: impl FnMut(T))
where
    T: std::fmt::Debug + ZeroCopySend + Copy + Validate + 'static,
{
    match drain_each(sub, session_id, f) {
        Ok(d) => io.rejected += d.rejected,
        Err(_) => io.receive_failures += 1,
    }
}

/// The plant's ports: sensors and full state out; actuator state and ECU command in.
pub struct PlantPorts {
    session: u64,
    sensors_pub: CountedPublisher<Sensors>,
    state_pub: CountedPublisher<PlantState>,
    actuator_sub: TopicSubscriber<ActuatorState>,
    command_sub: TopicSubscriber<ClutchCommand>,
    inbound: PlantInbound,
    header: Header,
    sample_tick: u64,
    last_command_stamp_ns: u64,
    /// Tick of the newest actuator state received (before its link's faults).
    newest_actuator_tick: Option<u64>,
}

impl Ports for PlantPorts {
    type Sample = Sensors;
    type Inputs = PlantIn;
    type Outputs = PlantOut;
    const KIND: ProcessKind = ProcessKind::Plant;
    const DONE_EVENT: Option<EventSpec> = None;

    fn open(bus: &Bus, cfg: &RunConfig) -> Result<Self, ProcessError> {
        Ok(PlantPorts {
            session: cfg.args.session,
            sensors_pub: CountedPublisher::new::<topic::PlantSensors>(bus)?,
            state_pub: CountedPublisher::new::<topic::PlantState>(bus)?,
            actuator_sub: bus.subscriber::<topic::ActuatorState>()?,
            command_sub: bus.subscriber::<topic::ControllerCommand>()?,
            inbound: PlantInbound::new(
                &cfg.links.actuator_plant,
                &cfg.links.controller_plant,
                cfg.tick_s,
            )
            .map_err(|e| cfg.args.spec_error(e))?,
            header: Header {
                session_id: cfg.args.session,
                ..Default::default()
            },
            sample_tick: 0,
            last_command_stamp_ns: 0,
            newest_actuator_tick: None,
        })
    }
    fn connect(&mut self) {
        self.sensors_pub.update_connections();
        self.state_pub.update_connections();
        let _ = self.actuator_sub.update_connections();
        let _ = self.command_sub.update_connections();
    }
    fn receive(&mut self, arrival: Arrival, io: &mut IoCounters) {
        let (inbound, newest) = (&mut self.inbound, &mut self.newest_actuator_tick);
        drain(&self.actuator_sub, self.session, io, |a| {
            *newest = Some(a.header.tick);
            inbound.actuator.accept(arrival, a)
        });
        drain(&self.command_sub, self.session, io, |c| {
            inbound.command.accept(arrival, c)
        });
    }
    fn inputs(&mut self, tick: u64) -> PlantIn {
        self.inbound.inputs(tick)
    }
    fn publish_sample(&mut self, sensors: &Sensors, io: &mut IoCounters) {
        self.sample_tick = sensors.header.tick;
        self.sensors_pub.send(*sensors, io);
    }
    fn task_tick(&self, _wall_tick: u64) -> u64 {
        self.sample_tick
    }
    fn publish(&mut self, out: &PlantOut, missed: bool, io: &mut IoCounters) {
        let mut state = out.state;
        state.overrun = missed as u32;
        self.state_pub.send(state, io);
        self.header = state.header;
    }
    fn header(&self) -> Header {
        self.header
    }
    fn sent(&self) -> Vec<(&'static str, u64)> {
        vec![self.sensors_pub.sent(), self.state_pub.sent()]
    }
    /// Plant sample → the clamp force answering it applied: once per new command.
    fn e2e_latency_ns(&mut self, inputs: &PlantIn, now_ns: u64) -> Option<u64> {
        let stamp = inputs.actuator?.value.command_stamp_ns;
        if stamp == 0 || stamp == self.last_command_stamp_ns {
            return None;
        }
        self.last_command_stamp_ns = stamp;
        Some(now_ns.saturating_sub(stamp))
    }
    fn run_lockstep<T>(
        &mut self,
        bus: &Bus,
        task: &mut T,
        cfg: &RunConfig,
        control: &mut Control,
        warnings: &mut Vec<String>,
    ) -> Result<Finish, ProcessError>
    where
        T: Task<Sample = Sensors, Inputs = PlantIn, Outputs = PlantOut>,
    {
        lockstep_leader(self, bus, task, cfg, control, warnings)
    }
}

/// The actuator's ports: ECU command and sensor headers in, actuator state out.
pub struct ActuatorPorts {
    session: u64,
    state_pub: CountedPublisher<ActuatorState>,
    sensors_sub: TopicSubscriber<Sensors>,
    command_sub: TopicSubscriber<ClutchCommand>,
    inbound: ActuatorInbound,
    header: Header,
    newest_tick: Option<u64>,
}

impl Ports for ActuatorPorts {
    type Sample = ();
    type Inputs = ActuatorIn;
    type Outputs = ActuatorState;
    const KIND: ProcessKind = ProcessKind::Actuator;
    const DONE_EVENT: Option<EventSpec> = Some(events::ACTUATOR_DONE);

    fn open(bus: &Bus, cfg: &RunConfig) -> Result<Self, ProcessError> {
        Ok(ActuatorPorts {
            session: cfg.args.session,
            state_pub: CountedPublisher::new::<topic::ActuatorState>(bus)?,
            sensors_sub: bus.subscriber::<topic::PlantSensors>()?,
            command_sub: bus.subscriber::<topic::ControllerCommand>()?,
            inbound: ActuatorInbound::new(
                &cfg.links.controller_actuator,
                cfg.tick_s,
                cfg.args.session,
            )
            .map_err(|e| cfg.args.spec_error(e))?,
            header: Header {
                session_id: cfg.args.session,
                ..Default::default()
            },
            newest_tick: None,
        })
    }
    fn connect(&mut self) {
        self.state_pub.update_connections();
        let _ = self.sensors_sub.update_connections();
        let _ = self.command_sub.update_connections();
    }
    fn receive(&mut self, arrival: Arrival, io: &mut IoCounters) {
        let (inbound, newest) = (&mut self.inbound, &mut self.newest_tick);
        drain(&self.sensors_sub, self.session, io, |s| {
            inbound.see_sensors(s.header);
            *newest = Some(s.header.tick);
        });
        drain(&self.command_sub, self.session, io, |c| {
            inbound.command.accept(arrival, c)
        });
    }
    fn inputs(&mut self, tick: u64) -> ActuatorIn {
        self.inbound.inputs(tick)
    }
    fn publish_sample(&mut self, _: &(), _: &mut IoCounters) {}
    fn newest_tick(&self) -> Option<u64> {
        self.newest_tick
    }
    fn publish(&mut self, out: &ActuatorState, missed: bool, io: &mut IoCounters) {
        let mut state = *out;
        state.overrun = missed as u32;
        self.state_pub.send(state, io);
        self.header = state.header;
    }
    fn header(&self) -> Header {
        self.header
    }
    fn sent(&self) -> Vec<(&'static str, u64)> {
        vec![self.state_pub.sent()]
    }
}

/// The ECU's ports: sensors in; clamp-force command and internals out.
pub struct ControllerPorts {
    session: u64,
    command_pub: CountedPublisher<ClutchCommand>,
    state_pub: CountedPublisher<ControllerState>,
    sensors_sub: TopicSubscriber<Sensors>,
    inbound: ControllerInbound,
    header: Header,
    newest_tick: Option<u64>,
    /// Tick of the sample the current step answers.
    step_tick: Option<u64>,
}

impl Ports for ControllerPorts {
    type Sample = ();
    type Inputs = ControllerIn;
    type Outputs = ControllerOut;
    const KIND: ProcessKind = ProcessKind::Controller;
    const DONE_EVENT: Option<EventSpec> = Some(events::CONTROLLER_DONE);
    const TICK_EVENT: EventSpec = events::CONTROLLER_TICK;

    fn open(bus: &Bus, cfg: &RunConfig) -> Result<Self, ProcessError> {
        Ok(ControllerPorts {
            session: cfg.args.session,
            command_pub: CountedPublisher::new::<topic::ControllerCommand>(bus)?,
            state_pub: CountedPublisher::new::<topic::ControllerState>(bus)?,
            sensors_sub: bus.subscriber::<topic::PlantSensors>()?,
            inbound: ControllerInbound::new(
                &cfg.links.sensors_controller,
                cfg.tick_s,
                cfg.args.session,
            )
            .map_err(|e| cfg.args.spec_error(e))?,
            header: Header {
                session_id: cfg.args.session,
                ..Default::default()
            },
            newest_tick: None,
            step_tick: None,
        })
    }
    fn connect(&mut self) {
        let _ = self.sensors_sub.update_connections();
        self.command_pub.update_connections();
        self.state_pub.update_connections();
    }
    fn receive(&mut self, arrival: Arrival, io: &mut IoCounters) {
        let (inbound, newest) = (&mut self.inbound, &mut self.newest_tick);
        drain(&self.sensors_sub, self.session, io, |s| {
            inbound.accept(arrival, s);
            *newest = Some(s.header.tick);
        });
    }
    fn inputs(&mut self, tick: u64) -> ControllerIn {
        let inputs = self.inbound.inputs(tick);
        self.step_tick = inputs.sensors.map(|d| d.value.header.tick);
        inputs
    }
    fn task_tick(&self, wall_tick: u64) -> u64 {
        self.step_tick.unwrap_or(wall_tick)
    }
    /// The ECU blocks on `controller_tick` in both modes: it is due on one
    /// tick in ten, and spinning through the other nine would take a core
    /// from the plant and the actuator (two cores here).
    fn lockstep_wait(_configured: LockstepWait) -> LockstepWait {
        LockstepWait::Event
    }
    fn publish_sample(&mut self, _: &(), _: &mut IoCounters) {}
    fn newest_tick(&self) -> Option<u64> {
        self.newest_tick
    }
    fn publish(&mut self, out: &ControllerOut, missed: bool, io: &mut IoCounters) {
        self.command_pub.send(out.command, io);
        if let Some(mut state) = out.state {
            state.overrun = missed as u32;
            self.state_pub.send(state, io);
        }
        self.header = out.command.header;
    }
    fn header(&self) -> Header {
        self.header
    }
    fn sent(&self) -> Vec<(&'static str, u64)> {
        vec![self.command_pub.sent(), self.state_pub.sent()]
    }
}
