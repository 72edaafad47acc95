//! plant-rt: the driveline plant process, 1 kHz. A thin loop around
//! `plant_rt::PlantTask`: sensors and full state out, clamp force (from the
//! actuator) and engine-torque limit (from the ECU) in.
//!
//! Usage: plant-rt --instance ID --session N --mode realtime|lockstep --spec RUN.json

use std::time::Duration;

use iceoryx2::port::update_connections::UpdateConnections as _;
use iceoryx2::prelude::*;

use hil_bus::alloc_count::CountingAllocator;
use hil_bus::config::{Links, TimingSpec};
use hil_bus::link::{ActuatorLink, CommandLink};
use hil_bus::msg::{ProcessKind, Validate};
use hil_bus::process::{self, exit_with, send, Control, LockstepStats, ProcessArgs, RtLoop, RunMode};
use hil_bus::rt::now_ns;
use hil_bus::services::{self, events, topic, tick_event_id, Bus, CONTROLLER_EVERY_TICKS, PLANT_PERIOD_NS, VIEWER_ACK_EVERY_TICKS};
use hil_bus::timing::OverrunAction;
use plant_rt::{DriveScenario, DrivelineParams, PlantTask};

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

const NAME: &str = "plant-rt";

fn main() {
    let _ = hil_bus::shutdown::install();
    let args = ProcessArgs::parse().unwrap_or_else(|e| exit_with(NAME, 2, &e));
    let spec = args.load_spec().unwrap_or_else(|e| exit_with(NAME, 2, &e));
    let params: DrivelineParams = args.section(&spec, "params").unwrap_or_else(|e| exit_with(NAME, 2, &e));
    let drive: DriveScenario = args.section(&spec, "drive").unwrap_or_else(|e| exit_with(NAME, 2, &e));
    let links: Links = args.section(&spec, "links").unwrap_or_else(|e| exit_with(NAME, 2, &e));
    let timing: TimingSpec = args.section(&spec, "timing").unwrap_or_else(|e| exit_with(NAME, 2, &e));
    let task = PlantTask::new(&params, &drive, args.session).unwrap_or_else(|e| exit_with(NAME, 2, &format!("params: {e}")));
    let code = match run(&args, task, &links, &timing, params.sim.tick_s) {
        Ok(code) => code,
        Err(e) => exit_with(NAME, 1, &e),
    };
    std::process::exit(code);
}

fn run(args: &ProcessArgs, mut task: PlantTask, links: &Links, timing: &TimingSpec, tick_s: f64) -> Result<i32, String> {
    let bus = Bus::open(&args.instance, "plant").map_err(|e| e.to_string())?;
    let sensors_pub = bus.publisher::<topic::PlantSensors>().map_err(|e| e.to_string())?;
    let state_pub = bus.publisher::<topic::PlantState>().map_err(|e| e.to_string())?;
    let actuator_sub = bus.subscriber::<topic::ActuatorState>().map_err(|e| e.to_string())?;
    let command_sub = bus.subscriber::<topic::ControllerCommand>().map_err(|e| e.to_string())?;
    let mut actuator_link = ActuatorLink::new(&links.actuator_plant, tick_s)?;
    let mut engine_link = CommandLink::new(&links.controller_plant, tick_s)?;
    let mut control = Control::new(&bus, args.session)?;
    let session = args.session;
    let mut rejected = 0u64;

    match args.mode {
        RunMode::Realtime => {
            let start = control.wait_for_start(Duration::from_secs(60))?;
            let mut lp = RtLoop::new(&bus, ProcessKind::Plant, session, start, PLANT_PERIOD_NS, timing)?;
            args.write_rt_obtained("plant", &lp.obtained);
            // Every publisher exists once the rig starts the run: connect to
            // them now, or the loop's first receive() does it (opening shared
            // memory and allocating inside cycle 0).
            let _ = actuator_sub.update_connections();
            let _ = command_sub.update_connections();
            let mut last_command_stamp = 0u64;
            while !task.done() {
                let wall_tick = lp.begin();
                control.poll();
                if control.stop_requested() {
                    break;
                }
                while let Ok(Some(s)) = actuator_sub.receive() {
                    let a = *s.payload();
                    if a.validate(session).is_ok() { actuator_link.send(wall_tick, a) } else { rejected += 1 }
                }
                if let Some(d) = actuator_link.receive(wall_tick) {
                    task.set_clamp_force(d.value.clamp_force_n);
                    let stamp = d.value.command_stamp_ns;
                    if stamp != 0 && stamp != last_command_stamp {
                        last_command_stamp = stamp;
                        lp.stats_mut().record_e2e_latency_ns(now_ns().saturating_sub(stamp));
                    }
                }
                while let Ok(Some(s)) = command_sub.receive() {
                    let c = *s.payload();
                    if c.validate(session).is_ok() { engine_link.send(wall_tick, c) } else { rejected += 1 }
                }
                if let Some(d) = engine_link.receive(wall_tick) {
                    task.set_engine_limit((d.value.engine_limit_active == 1).then_some(d.value.engine_torque_limit_nm));
                }
                let now = now_ns();
                send(&sensors_pub, task.sensors(now));
                let mut state = task.state(now);
                state.overrun = lp.last_missed() as u32;
                send(&state_pub, state);
                let header = state.header;
                slow_cycle_hook(timing, task.tick());
                task.advance();
                lp.stats_mut().add_rejected(std::mem::take(&mut rejected));
                if let OverrunAction::Halt { cycle } = lp.end(header) {
                    lp.publish_report(header, true);
                    eprintln!("{NAME}: overrun policy \"{}\" halted the run at cycle {cycle} (tick {})", timing.overrun, header.tick);
                    return Ok(3);
                }
            }
            lp.publish_report(task.header(now_ns(), now_ns()), true);
        }
        RunMode::Lockstep => {
            let tick_svc = bus.event(&events::PLANT_TICK).map_err(|e| e.to_string())?;
            let tick_notifier = tick_svc.notifier_builder().create().map_err(|e| e.to_string())?;
            let actuator_done = bus.listener(&events::ACTUATOR_DONE).map_err(|e| e.to_string())?;
            let controller_done = bus.listener(&events::CONTROLLER_DONE).map_err(|e| e.to_string())?;
            let viewer_svc = bus.event(&events::VIEWER_DONE).map_err(|e| e.to_string())?;
            let viewer_done = viewer_svc.listener_builder().create().map_err(|e| e.to_string())?;
            let mut stats = LockstepStats::new(&bus, ProcessKind::Plant, session, PLANT_PERIOD_NS)?;
            let start = control.wait_for_start(Duration::from_secs(60))?;
            if !services::wait_for_listeners(&tick_svc, 2, Duration::from_secs(30)) {
                return Err("lockstep: actuator and controller did not connect".into());
            }
            let _ = sensors_pub.update_connections();
            let _ = state_pub.update_connections();
            let _ = actuator_sub.update_connections();
            let _ = command_sub.update_connections();
            // The first notify would otherwise connect to the listeners
            // (allocating inside tick 0).
            let _ = tick_notifier.update_connections();
            let pace_viewer = viewer_svc.dynamic_config().number_of_notifiers() > 0;
            let mut viewer_acks = 0u64;
            let mut controller_alive = true;
            let mut viewer_alive = pace_viewer;
            // Start at the common start time, so the rig can time the loop.
            hil_bus::rt::sleep_until_ns(start);
            while !task.done() {
                let k = task.tick();
                stats.begin();
                control.poll();
                if control.stop_requested() {
                    break;
                }
                // Flow control so the logger never loses a sample (see bus::services).
                if viewer_alive && k >= 2 * VIEWER_ACK_EVERY_TICKS && k % VIEWER_ACK_EVERY_TICKS == 0 {
                    let need = k / VIEWER_ACK_EVERY_TICKS - 1;
                    let t0 = std::time::Instant::now();
                    while viewer_acks < need {
                        let _ = viewer_done.timed_wait(|a| viewer_acks += ack_count(a.id.as_value(), a.count), Duration::from_millis(50));
                        if t0.elapsed() > Duration::from_secs(5) {
                            eprintln!("{NAME}: warning: the viewer stopped acknowledging; no longer waiting for it");
                            viewer_alive = false;
                            break;
                        }
                    }
                } else if viewer_alive {
                    let _ = viewer_done.try_wait(|a| viewer_acks += ack_count(a.id.as_value(), a.count));
                }
                let now = now_ns();
                send(&sensors_pub, task.sensors(now));
                let _ = tick_notifier.notify_with_custom_event_id(tick_event_id(k));
                if !process::wait_tick_event(&actuator_done, k, Duration::from_secs(10), &mut control) {
                    if control.stop_requested() {
                        break;
                    }
                    return Err(format!("lockstep: the actuator did not answer tick {k} within 10 s"));
                }
                while let Ok(Some(s)) = actuator_sub.receive() {
                    let a = *s.payload();
                    if a.validate(session).is_ok() { actuator_link.send(a.header.tick, a) } else { rejected += 1 }
                }
                if let Some(d) = actuator_link.receive(k) {
                    task.set_clamp_force(d.value.clamp_force_n);
                }
                while let Ok(Some(s)) = command_sub.receive() {
                    let c = *s.payload();
                    // Commands become visible the tick after they were issued.
                    if c.validate(session).is_ok() { engine_link.send(c.header.tick + 1, c) } else { rejected += 1 }
                }
                if let Some(d) = engine_link.receive(k) {
                    task.set_engine_limit((d.value.engine_limit_active == 1).then_some(d.value.engine_torque_limit_nm));
                }
                if controller_alive && k % CONTROLLER_EVERY_TICKS == 0
                    && !process::wait_tick_event(&controller_done, k, Duration::from_secs(2), &mut control)
                {
                    if control.stop_requested() {
                        break;
                    }
                    eprintln!("{NAME}: warning: the controller did not answer tick {k}; continuing without waiting for it");
                    controller_alive = false;
                }
                send(&state_pub, task.state(now));
                task.advance();
                stats.stats.add_rejected(std::mem::take(&mut rejected));
                stats.end(k);
                if k % 1000 == 999 {
                    stats.publish_report(task.header(now, now), false);
                }
            }
            stats.publish_report(task.header(now_ns(), now_ns()), true);
            let _ = tick_notifier.notify_with_custom_event_id(iceoryx2::prelude::EventId::new(services::EVENT_ID_STOP));
        }
    }
    Ok(0)
}

/// Viewer acks carry tick ids (< 251); iceoryx2's own notifier
/// created/dropped/dead events (ids 252–254) are not acks.
fn ack_count(id: usize, count: u64) -> u64 {
    if id < services::EVENT_ID_STOP { count } else { 0 }
}

/// Test hook for the overrun policy: busy-wait in one chosen cycle.
fn slow_cycle_hook(timing: &TimingSpec, tick: u64) {
    if timing.slow_cycle_us > 0 && tick == timing.slow_cycle {
        let until = now_ns() + timing.slow_cycle_us * 1000;
        while now_ns() < until {
            std::hint::spin_loop();
        }
    }
}
