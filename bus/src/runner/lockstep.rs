//! Lockstep: the plant leads each tick with an event, the actuator and the
//! ECU follow; waiting by events or by spinning (`[timing] lockstep_wait`).

use super::*;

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
