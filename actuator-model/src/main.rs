//! actuator-model: the clutch actuator process, 1 kHz. A thin loop around
//! `actuator_model::task::ActuatorTask`: commands in, clamp force out.
//!
//! Usage: actuator-model --instance ID --session N --mode realtime|lockstep --spec RUN.json

use std::time::Duration;

use iceoryx2::port::update_connections::UpdateConnections as _;

use actuator_model::task::ActuatorTask;
use actuator_model::ActuatorParams;
use hil_bus::alloc_count::CountingAllocator;
use hil_bus::config::{Links, TimingSpec};
use hil_bus::link::CommandLink;
use hil_bus::msg::{Header, ProcessKind, Validate};
use hil_bus::process::{self, exit_with, send, Control, LockstepStats, ProcessArgs, RtLoop, RunMode};
use hil_bus::services::{events, tick_event_id, topic, Bus, PLANT_PERIOD_NS};
use hil_bus::timing::OverrunAction;

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

const NAME: &str = "actuator-model";

#[derive(serde::Deserialize)]
struct ClutchNominal {
    nominal_clamp_force_n: f64,
}
#[derive(serde::Deserialize)]
struct ParamsView {
    clutch: ClutchNominal,
    sim: SimView,
}
#[derive(serde::Deserialize)]
struct SimView {
    tick_s: f64,
}

fn main() {
    let _ = hil_bus::shutdown::install();
    let args = ProcessArgs::parse().unwrap_or_else(|e| exit_with(NAME, 2, &e));
    let spec = args.load_spec().unwrap_or_else(|e| exit_with(NAME, 2, &e));
    let params: ActuatorParams = args.section(&spec, "actuator").unwrap_or_else(|e| exit_with(NAME, 2, &e));
    let plant: ParamsView = args.section(&spec, "params").unwrap_or_else(|e| exit_with(NAME, 2, &e));
    let links: Links = args.section(&spec, "links").unwrap_or_else(|e| exit_with(NAME, 2, &e));
    let timing: TimingSpec = args.section(&spec, "timing").unwrap_or_else(|e| exit_with(NAME, 2, &e));
    let task = ActuatorTask::new(&params, plant.clutch.nominal_clamp_force_n).unwrap_or_else(|e| exit_with(NAME, 2, &e));
    match run(&args, task, &links, &timing, plant.sim.tick_s) {
        Ok(code) => std::process::exit(code),
        Err(e) => exit_with(NAME, 1, &e),
    }
}

fn run(args: &ProcessArgs, mut task: ActuatorTask, links: &Links, timing: &TimingSpec, tick_s: f64) -> Result<i32, String> {
    let bus = Bus::open(&args.instance, "actuator").map_err(|e| e.to_string())?;
    let state_pub = bus.publisher::<topic::ActuatorState>().map_err(|e| e.to_string())?;
    let sensors_sub = bus.subscriber::<topic::PlantSensors>().map_err(|e| e.to_string())?;
    let command_sub = bus.subscriber::<topic::ControllerCommand>().map_err(|e| e.to_string())?;
    let mut command_link = CommandLink::new(&links.controller_actuator, tick_s)?;
    let mut control = Control::new(&bus, args.session)?;
    let session = args.session;
    let mut rejected = 0u64;
    let mut last_header = Header { session_id: session, ..Default::default() };

    match args.mode {
        RunMode::Realtime => {
            let start = control.wait_for_start(Duration::from_secs(60))?;
            let mut lp = RtLoop::new(&bus, ProcessKind::Actuator, session, start, PLANT_PERIOD_NS, timing)?;
            args.write_rt_obtained("actuator", &lp.obtained);
            // Every publisher exists once the rig starts the run: connect to
            // them now, or the loop's first receive() does it (opening shared
            // memory and allocating inside cycle 0).
            let _ = sensors_sub.update_connections();
            let _ = command_sub.update_connections();
            let _ = state_pub.update_connections();
            loop {
                let tick = lp.begin();
                control.poll();
                if control.stop_requested() {
                    break;
                }
                while let Ok(Some(s)) = sensors_sub.receive() {
                    let v = *s.payload();
                    if v.validate(session).is_ok() { last_header = v.header } else { rejected += 1 }
                }
                while let Ok(Some(s)) = command_sub.receive() {
                    let c = *s.payload();
                    if c.validate(session).is_ok() { command_link.send(tick, c) } else { rejected += 1 }
                }
                if let Some(d) = command_link.receive(tick) {
                    task.on_command(&d.value, tick);
                }
                let mut state = task.step(tick, last_header);
                state.overrun = lp.last_missed() as u32;
                send(&state_pub, state);
                lp.stats_mut().add_rejected(std::mem::take(&mut rejected));
                if let OverrunAction::Halt { cycle } = lp.end(last_header) {
                    lp.publish_report(last_header, true);
                    eprintln!("{NAME}: overrun policy \"{}\" halted the run at cycle {cycle}", timing.overrun);
                    return Ok(3);
                }
            }
            lp.publish_report(last_header, true);
        }
        RunMode::Lockstep => {
            let tick_listener = bus.listener(&events::PLANT_TICK).map_err(|e| e.to_string())?;
            let done = bus.notifier(&events::ACTUATOR_DONE).map_err(|e| e.to_string())?;
            let mut stats = LockstepStats::new(&bus, ProcessKind::Actuator, session, PLANT_PERIOD_NS)?;
            control.wait_for_start(Duration::from_secs(60))?;
            let _ = state_pub.update_connections();
            let _ = sensors_sub.update_connections();
            let _ = command_sub.update_connections();
            while process::wait_plant_tick(&tick_listener, Duration::from_secs(30), &mut control) {
                // Sensors of tick k were published before the notification.
                let mut newest = None;
                while let Ok(Some(s)) = sensors_sub.receive() {
                    let v = *s.payload();
                    if v.validate(session).is_ok() { newest = Some(v.header) } else { rejected += 1 }
                }
                let Some(header) = newest else { continue };
                let k = header.tick;
                // The plant's listener exists once it ticks: connect outside
                // the measured tick, not in its first notify.
                let _ = done.update_connections();
                stats.begin();
                while let Ok(Some(s)) = command_sub.receive() {
                    let c = *s.payload();
                    // Visible from the tick after it was issued (as in-process).
                    if c.validate(session).is_ok() { command_link.send(c.header.tick + 1, c) } else { rejected += 1 }
                }
                if let Some(d) = command_link.receive(k) {
                    task.on_command(&d.value, k);
                }
                let state = task.step(k, header);
                send(&state_pub, state);
                let _ = done.notify_with_custom_event_id(tick_event_id(k));
                last_header = header;
                stats.stats.add_rejected(std::mem::take(&mut rejected));
                stats.end(k);
                if k % 1000 == 999 {
                    stats.publish_report(header, false);
                }
            }
            stats.publish_report(last_header, true);
        }
    }
    Ok(0)
}
