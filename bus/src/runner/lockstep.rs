//! Lockstep: the plant leads each tick with an event, the actuator and the
//! ECU follow; waiting by events or by spinning (`[timing] lockstep_wait`).

use super::*;
use crate::rt;
use hil_core::tasks::LockstepWake;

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
/// How it waits is `[timing] lockstep_wait` ([`lockstep_wait_slice`]).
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
        lockstep_wait_slice(listener, wait, |id| {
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

/// A spin wait's receive counters into the tick's: every rejected message
/// was drained once and counts once; a receive that fails on every poll is
/// one failure of this tick, not one per poll.
fn add_polled_io(io: &mut IoCounters, polled: &IoCounters) {
    io.rejected += polled.rejected;
    io.receive_failures += polled.receive_failures.min(1);
}

/// The lockstep event a stage's end is announced on, if any: the plant's
/// sample (the tick starts), the actuator's and the ECU's steps.
fn stage_event(stage: Stage) -> Option<EventSpec> {
    match stage {
        Stage::Sample(TaskId::Plant) => Some(events::PLANT_TICK),
        Stage::Step(TaskId::Actuator) => Some(events::ACTUATOR_DONE),
        Stage::Step(TaskId::Controller) => Some(events::CONTROLLER_DONE),
        _ => None,
    }
}

/// The event a follower is woken for its tick on (its row's
/// [`LockstepWake`]): the ECU on `controller_tick` (only the ticks it is
/// due), everyone else on `plant_tick`.
fn tick_event(task: TaskId) -> EventSpec {
    match task.spec().lockstep.wake {
        LockstepWake::ControllerTick => events::CONTROLLER_TICK,
        LockstepWake::PlantTick | LockstepWake::Leads => events::PLANT_TICK,
    }
}

/// How long the lockstep leader waits for a peer's stage of one tick, and
/// whether a silent peer is left behind (`true`: the ECU) or fails the run:
/// the task's row.
fn peer_timeout(task: TaskId) -> (Duration, bool) {
    let l = task.spec().lockstep;
    (Duration::from_millis(l.timeout_ms), l.may_be_left_behind)
}

/// The lockstep transport of one process: events (or spinning on the data)
/// order the stages of each tick across the processes.
struct Lockstep<'a> {
    ep: &'a mut Endpoints,
    control: &'a mut Control,
    io: IoCounters,
    wait: LockstepWait,
    topology: Topology,
    /// Notifier per stage of [`hil_core::topology::STAGES`] this process runs.
    done: [Option<EventNotifier>; 4],
    /// The leader: the ECU's wake-up on the ticks it is due.
    controller_wake: Option<EventNotifier>,
    /// Listener per remote stage this process waits for.
    listen: [Option<EventListener>; 4],
    /// Why the run cannot go on (a peer that must answer did not).
    failure: Option<String>,
    warnings: Vec<String>,
}

fn stage_slot(s: Stage) -> usize {
    STAGES.iter().position(|x| *x == s).unwrap_or(0)
}

impl<'a> Lockstep<'a> {
    fn open<P, A, C>(
        bus: &Bus,
        system: &System<P, A, C>,
        ep: &'a mut Endpoints,
        control: &'a mut Control,
        wait: LockstepWait,
    ) -> Result<Self, ProcessError>
    where
        P: PlantSlot,
        A: ActuatorSlot,
        C: ControllerSlot,
    {
        let topology = *system.topology();
        let mut done: [Option<EventNotifier>; 4] = Default::default();
        let mut listen: [Option<EventListener>; 4] = Default::default();
        for s in system.schedule().stages {
            let Some(ev) = stage_event(s) else { continue };
            if system.is_local(s.task()) {
                done[stage_slot(s)] = Some(bus.notifier(&ev)?);
            } else if s != Stage::Sample(TaskId::Plant) {
                // The leader waits for every peer; a follower for the peers
                // it reads at lag 0 (the tick start comes by `tick_event`).
                let read = system.schedule().stages.iter().any(|l| {
                    system.is_local(l.task()) && topology.zero_lag_producers(*l).any(|p| p == s)
                });
                if system.leads() || read {
                    listen[stage_slot(s)] = Some(bus.listener(&ev)?);
                }
            }
        }
        let controller_wake = if system.leads() && !system.is_local(TaskId::Controller) {
            Some(bus.notifier(&events::CONTROLLER_TICK)?)
        } else {
            None
        };
        Ok(Lockstep {
            ep,
            control,
            io: IoCounters::default(),
            wait,
            topology,
            done,
            controller_wake,
            listen,
            failure: None,
            warnings: Vec::new(),
        })
    }

    fn connect(&mut self) {
        for n in self.done.iter().flatten().chain(&self.controller_wake) {
            let _ = n.update_connections();
        }
    }

    /// The end of the run, to every follower.
    fn notify_end(&mut self) {
        let stop = EventId::new(EVENT_ID_STOP);
        if let Some(n) = &self.done[stage_slot(Stage::Sample(TaskId::Plant))] {
            notify(n, stop, &mut self.io);
        }
        if let Some(n) = &self.controller_wake {
            notify(n, stop, &mut self.io);
        }
    }
}

impl Transport for Lockstep<'_> {
    fn arrival(&self, _k: u64) -> Arrival {
        Arrival::Stamped
    }
    fn stamp_ns(&mut self) -> u64 {
        now_ns()
    }
    fn publish(&mut self, msg: &mut Message) {
        self.ep.publish(msg, false, &mut self.io);
    }
    fn stage_done(&mut self, stage: Stage, k: u64) {
        if let Some(n) = &self.done[stage_slot(stage)] {
            notify(n, tick_event_id(k), &mut self.io);
        }
        if stage == Stage::Sample(TaskId::Plant) && self.topology.due(TaskId::Controller, k) {
            if let Some(n) = &self.controller_wake {
                notify(n, tick_event_id(k), &mut self.io);
            }
        }
    }
    fn wait_for(&mut self, stage: Stage, k: u64, sink: &mut dyn FnMut(Message)) -> Wait {
        let task = stage.task();
        let (timeout, may_leave) = peer_timeout(task);
        let got = match (&self.listen[stage_slot(stage)], stage) {
            // A follower's tick start: it took the tick from the data already.
            (_, Stage::Sample(_)) => TickWait::Tick,
            (None, _) => TickWait::Tick,
            // Spin: poll the actuator's data (the command must have reached
            // every subscriber, so the ECU is always waited for by event).
            (Some(l), Stage::Step(TaskId::Actuator)) if self.wait == LockstepWait::Spin => {
                let (ep, control) = (&mut *self.ep, &mut *self.control);
                let mut polled = IoCounters::default();
                let got = spin_then_block(
                    l,
                    timeout,
                    control,
                    || {
                        ep.receive(&mut polled, sink);
                        ep.newest(Topic::ActuatorState).is_some_and(|t| t >= k)
                    },
                    |_| false,
                );
                add_polled_io(&mut self.io, &polled);
                got
            }
            (Some(l), _) => wait_for_tick(l, Some(k), timeout, self.control, self.wait),
        };
        match got {
            TickWait::Tick => Wait::Ready,
            _ if self.control.stop_requested() => Wait::Stop,
            _ if may_leave => {
                self.warnings.push(format!(
                    "the {} did not answer tick {k}; continuing without waiting for it",
                    task.name()
                ));
                Wait::Gone
            }
            _ => {
                self.failure = Some(format!(
                    "the {} did not answer tick {k} within {} s",
                    task.name(),
                    timeout.as_secs()
                ));
                Wait::Stop
            }
        }
    }
    fn receive(&mut self, sink: &mut dyn FnMut(Message)) {
        self.ep.receive(&mut self.io, sink);
    }
}

/// Lockstep, either role: the process whose task runs the tick's first
/// stage leads (steps every tick, announces it, waits for every peer due);
/// the others follow (wake on the leader's tick, step when due, announce).
pub fn lockstep<P, A, C>(
    system: &mut System<P, A, C>,
    ep: &mut Endpoints,
    bus: &Bus,
    cfg: &RunConfig,
    control: &mut Control,
    warnings: &mut Vec<String>,
) -> Result<Finish, ProcessError>
where
    P: PlantSlot,
    A: ActuatorSlot,
    C: ControllerSlot,
{
    if system.leads() {
        lockstep_leader(system, ep, bus, cfg, control, warnings)
    } else {
        lockstep_follower(system, ep, bus, cfg, control, warnings)
    }
}

fn lockstep_leader<P, A, C>(
    system: &mut System<P, A, C>,
    ep: &mut Endpoints,
    bus: &Bus,
    cfg: &RunConfig,
    control: &mut Control,
    warnings: &mut Vec<String>,
) -> Result<Finish, ProcessError>
where
    P: PlantSlot,
    A: ActuatorSlot,
    C: ControllerSlot,
{
    let viewer_svc = bus.event(&events::VIEWER_DONE)?;
    let viewer_done = viewer_svc
        .listener_builder()
        .create()
        .map_err(services::ice(events::VIEWER_DONE.name))?;
    let mut stats = LockstepStats::new(bus, cfg.task, cfg.args.session, cfg.tick_ns())?;
    // Every event service is opened (created, with our settings) before the
    // start: an external peer opens them as we made them.
    let wait = cfg.timing.lockstep_wait;
    let mut t = Lockstep::open(bus, system, ep, control, wait)?;
    let start = t.control.wait_for_start(START_TIMEOUT)?;
    // Every follower listens on one tick event (the actuator on plant_tick,
    // the ECU on controller_tick, or plant_tick for an external one).
    let followers = TaskId::ALL
        .into_iter()
        .filter(|t| !system.is_local(*t))
        .count();
    let tick_svc = bus.event(&events::PLANT_TICK)?;
    let controller_tick_svc = bus.event(&events::CONTROLLER_TICK)?;
    if !services::wait_for_listeners_total(
        &[&tick_svc, &controller_tick_svc],
        followers,
        Duration::from_secs(30),
    ) {
        return Err(ProcessError::Lockstep(format!(
            "{followers} followers (actuator and controller) did not connect"
        )));
    }
    let mut viewer = ViewerPacing::new(viewer_svc.dynamic_config().number_of_notifiers() > 0);
    t.ep.connect();
    // The first notify would otherwise connect to the listeners (allocating inside tick 0).
    t.connect();
    // Start at the common start time, so the rig can time the loop.
    crate::rt::sleep_until_ns(start);
    let mut k = 0u64;
    while !system.done() {
        stats.begin();
        t.control.poll();
        if t.control.stop_requested() {
            break;
        }
        if viewer.pace(&viewer_done, k) {
            warnings.push("the viewer stopped acknowledging; no longer waiting for it".into());
        }
        if system.step_tick(k, &mut t).is_none() {
            break;
        }
        t.io.rejected += std::mem::take(&mut t.control.rejected);
        stats.stats.add_io(&std::mem::take(&mut t.io));
        stats.end(k);
        if k % 1000 == 999 {
            stats.publish_report(t.ep.header(), false);
        }
        k += 1;
    }
    warnings.append(&mut t.warnings);
    if let Some(f) = t.failure.take() {
        return Err(ProcessError::Lockstep(f));
    }
    stats.publish_report(t.ep.header(), true);
    t.notify_end();
    Ok(Finish::Done)
}

/// Lockstep follower (actuator, ECU): step on every plant tick that is a
/// multiple of the period, then announce it.
fn lockstep_follower<P, A, C>(
    system: &mut System<P, A, C>,
    ep: &mut Endpoints,
    bus: &Bus,
    cfg: &RunConfig,
    control: &mut Control,
    warnings: &mut Vec<String>,
) -> Result<Finish, ProcessError>
where
    P: PlantSlot,
    A: ActuatorSlot,
    C: ControllerSlot,
{
    let task = cfg.task;
    let period_ticks = system.topology().period_ticks(task);
    // The ECU blocks on controller_tick in both modes: it is due on one
    // tick in ten, and spinning through the other nine would take a core
    // from the plant and the actuator (two cores here).
    let wait = match task {
        TaskId::Controller => LockstepWait::Event,
        _ => cfg.timing.lockstep_wait,
    };
    let tick_listener = bus.listener(&tick_event(task))?;
    let period_ns = period_ticks * cfg.tick_ns();
    let mut stats = LockstepStats::new(bus, cfg.task, cfg.args.session, period_ns)?;
    let mut t = Lockstep::open(bus, system, ep, control, wait)?;
    t.control.wait_for_start(START_TIMEOUT)?;
    t.ep.connect();
    let report_every = (1_000_000_000 / period_ns).max(1);
    let mut last_step: Option<u64> = None;
    loop {
        let seen = t.ep.newest(Topic::Sensors);
        let got = match wait {
            LockstepWait::Event => {
                wait_for_tick(&tick_listener, None, FOLLOWER_TICK_TIMEOUT, t.control, wait)
            }
            LockstepWait::Spin => {
                let (ep, control) = (&mut *t.ep, &mut *t.control);
                let mut polled = IoCounters::default();
                let got = spin_then_block(
                    &tick_listener,
                    FOLLOWER_TICK_TIMEOUT,
                    control,
                    || {
                        ep.receive(&mut polled, &mut |m| system.accept(Arrival::Stamped, &m));
                        ep.newest(Topic::Sensors) != seen
                    },
                    |id| id.as_value() == EVENT_ID_STOP,
                );
                add_polled_io(&mut t.io, &polled);
                got
            }
        };
        if got != TickWait::Tick {
            break;
        }
        // Everything up to the notified tick was published before the
        // notification; the newest sensor sample names that tick.
        t.receive(&mut |m| system.accept(Arrival::Stamped, &m));
        let Some(newest) = t.ep.newest(Topic::Sensors) else {
            continue;
        };
        // Step on the newest due tick; a follower that fell behind (the plant
        // stopped waiting for it) skips the overdue steps, never bursts.
        let k = newest - newest % period_ticks;
        if last_step.is_some_and(|l| k <= l) {
            continue;
        }
        last_step = Some(k);
        // The leader's listener exists once it ticks: connect outside the
        // measured step, not in its first notify.
        t.connect();
        stats.begin();
        if system.step_tick(k, &mut t).is_none() {
            break;
        }
        t.io.rejected += std::mem::take(&mut t.control.rejected);
        stats.stats.add_io(&std::mem::take(&mut t.io));
        let step = k / period_ticks;
        stats.end(step);
        if step % report_every == report_every - 1 {
            stats.publish_report(t.ep.header(), false);
        }
    }
    warnings.append(&mut t.warnings);
    stats.publish_report(t.ep.header(), true);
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

/// One wait of a lockstep process for events on `listener`, by the chosen
/// strategy ([`LockstepWait`]). `on_event` sees every pending event id once
/// (events coalesce). Returns after events arrived or after a slice of
/// waiting (event: blocks up to 50 ms; spin: polls without blocking for up to
/// ~1 ms, spinning briefly and then yielding the CPU between polls, so the
/// processes it waits for can run on the same core). The caller loops,
/// checking stop/timeout between slices. Real-time safe (no allocation).
pub fn lockstep_wait_slice(
    listener: &EventListener,
    wait: LockstepWait,
    mut on_event: impl FnMut(EventId) -> bool,
) -> bool {
    match wait {
        LockstepWait::Event => {
            let mut done = false;
            let _ = listener.timed_wait(|a| done |= on_event(a.id), Duration::from_millis(50));
            done
        }
        LockstepWait::Spin => {
            let t0 = rt::now_ns();
            let mut polls = 0u32;
            loop {
                let mut done = false;
                let _ = listener.try_wait(|a| done |= on_event(a.id));
                if done {
                    return true;
                }
                polls = polls.wrapping_add(1);
                if polls <= SPIN_POLLS_BEFORE_YIELD {
                    std::hint::spin_loop();
                } else {
                    // SAFETY: plain syscall; gives the core to another runnable task.
                    unsafe { libc::sched_yield() };
                    if polls.is_multiple_of(64) && rt::now_ns() - t0 > 1_000_000 {
                        return false;
                    }
                }
            }
        }
    }
}

/// Spin lockstep: polls before each poll is followed by a `sched_yield`. A
/// peer on the other core answers within a few µs, so a short spin catches
/// it without a syscall; beyond that, yielding lets a peer on the same core run.
const SPIN_POLLS_BEFORE_YIELD: u32 = 32;
