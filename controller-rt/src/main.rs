//! controller-rt: the ECU process, 100 Hz. A thin loop around
//! `controller_rt::task::ControllerTask`: sensors in, clamp-force command
//! (and, for the engine-side baseline, an engine-torque limit) out.
//! Any ECU speaking these messages can replace it.
//!
//! Usage: controller-rt --instance ID --session N --mode realtime|lockstep --spec RUN.json

use std::time::Duration;

use iceoryx2::port::update_connections::UpdateConnections as _;

use controller_rt::task::ControllerTask;
use controller_rt::ControllerParams;
use hil_bus::alloc_count::CountingAllocator;
use hil_bus::config::{Links, TimingSpec};
use hil_bus::link::SensorLink;
use hil_bus::msg::{Header, ProcessKind, Validate};
use hil_bus::process::{self, exit_with, send, Control, LockstepStats, ProcessArgs, RtLoop, RunMode};
use hil_bus::rt::now_ns;
use hil_bus::services::{events, tick_event_id, topic, Bus, CONTROLLER_EVERY_TICKS, CONTROLLER_PERIOD_NS};
use hil_bus::timing::OverrunAction;
use plant_rt::{DriveScenario, DrivelineParams};

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

const NAME: &str = "controller-rt";

fn main() {
    let _ = hil_bus::shutdown::install();
    let args = ProcessArgs::parse().unwrap_or_else(|e| exit_with(NAME, 2, &e));
    let spec = args.load_spec().unwrap_or_else(|e| exit_with(NAME, 2, &e));
    let name: String = args.section(&spec, "controller").unwrap_or_else(|e| exit_with(NAME, 2, &e));
    let kind = controller_rt::resolve_controller(&name)
        .map(|(k, _)| k)
        .unwrap_or_else(|| exit_with(NAME, 2, &format!("controller: unknown \"{name}\"")));
    let cp: ControllerParams = args.section(&spec, "controller_params").unwrap_or_else(|e| exit_with(NAME, 2, &e));
    let params: DrivelineParams = args.section(&spec, "params").unwrap_or_else(|e| exit_with(NAME, 2, &e));
    let drive: DriveScenario = args.section(&spec, "drive").unwrap_or_else(|e| exit_with(NAME, 2, &e));
    let links: Links = args.section(&spec, "links").unwrap_or_else(|e| exit_with(NAME, 2, &e));
    let timing: TimingSpec = args.section(&spec, "timing").unwrap_or_else(|e| exit_with(NAME, 2, &e));
    let task = ControllerTask::new(kind, &cp, &params, drive.gear).unwrap_or_else(|e| exit_with(NAME, 2, &e));
    match run(&args, task, &links, &timing, params.sim.tick_s) {
        Ok(code) => std::process::exit(code),
        Err(e) => exit_with(NAME, 1, &e),
    }
}

fn run(args: &ProcessArgs, mut task: ControllerTask, links: &Links, timing: &TimingSpec, tick_s: f64) -> Result<i32, String> {
    let bus = Bus::open(&args.instance, &format!("controller-{}", std::process::id())).map_err(|e| e.to_string())?;
    let command_pub = bus.publisher::<topic::ControllerCommand>().map_err(|e| e.to_string())?;
    let state_pub = bus.publisher::<topic::ControllerState>().map_err(|e| e.to_string())?;
    let sensors_sub = bus.subscriber::<topic::PlantSensors>().map_err(|e| e.to_string())?;
    let mut sensor_link = SensorLink::new(&links.sensors_controller, tick_s)?;
    let mut control = Control::new(&bus, args.session)?;
    let session = args.session;
    let mut rejected = 0u64;
    let mut last_header = Header { session_id: session, ..Default::default() };

    match args.mode {
        RunMode::Realtime => {
            let start = control.wait_for_start(Duration::from_secs(60))?;
            let mut lp = RtLoop::new(&bus, ProcessKind::Controller, session, start, CONTROLLER_PERIOD_NS, timing)?;
            args.write_rt_obtained("controller", &lp.obtained);
            // Every publisher exists once the rig starts the run: connect to
            // them now, or the loop's first receive() does it (opening shared
            // memory and allocating inside cycle 0).
            let _ = sensors_sub.update_connections();
            let _ = command_pub.update_connections();
            let _ = state_pub.update_connections();
            loop {
                let cycle = lp.begin();
                let wall_tick = cycle * CONTROLLER_EVERY_TICKS;
                control.poll();
                if control.stop_requested() {
                    break;
                }
                while let Ok(Some(s)) = sensors_sub.receive() {
                    let v = *s.payload();
                    if v.validate(session).is_ok() { sensor_link.send(wall_tick, v) } else { rejected += 1 }
                }
                if let Some(sample) = sensor_link.receive(wall_tick).or_else(|| sensor_link.latest()) {
                    let (cmd, mut state) = task.step(sample.value.header.tick, &sample.value, now_ns());
                    state.overrun = lp.last_missed() as u32;
                    send(&command_pub, cmd);
                    send(&state_pub, state);
                    last_header = cmd.header;
                } else {
                    // No sensor data yet (the plant started late): hold N_0.
                    send(&command_pub, task.hold(Header { sent_ns: now_ns(), ..last_header }));
                }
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
            let done = bus.notifier(&events::CONTROLLER_DONE).map_err(|e| e.to_string())?;
            let mut stats = LockstepStats::new(&bus, ProcessKind::Controller, session, CONTROLLER_PERIOD_NS)?;
            control.wait_for_start(Duration::from_secs(60))?;
            let _ = command_pub.update_connections();
            let _ = state_pub.update_connections();
            let _ = sensors_sub.update_connections();
            while process::wait_plant_tick(&tick_listener, Duration::from_secs(30), &mut control) {
                // Every sensor sample goes through the link in tick order; the
                // ECU steps on ticks that are multiples of 10, as in-process.
                while let Ok(Some(s)) = sensors_sub.receive() {
                    let v = *s.payload();
                    if v.validate(session).is_err() {
                        rejected += 1;
                        continue;
                    }
                    let k = v.header.tick;
                    sensor_link.send(k, v);
                    if k % CONTROLLER_EVERY_TICKS != 0 {
                        continue;
                    }
                    // The plant's listener exists once it ticks: connect
                    // outside the measured step, not in its first notify.
                    let _ = done.update_connections();
                    stats.begin();
                    if let Some(sample) = sensor_link.receive(k).or_else(|| sensor_link.latest()) {
                        let (cmd, state) = task.step(k, &sample.value, now_ns());
                        send(&command_pub, cmd);
                        send(&state_pub, state);
                        last_header = cmd.header;
                    } else {
                        // As in-process: hold N_0 until a sample arrives.
                        send(&command_pub, task.hold(Header { sent_ns: now_ns(), ..v.header }));
                    }
                    let _ = done.notify_with_custom_event_id(tick_event_id(k));
                    stats.stats.add_rejected(std::mem::take(&mut rejected));
                    stats.end(k / CONTROLLER_EVERY_TICKS);
                    if k % 1000 == 0 {
                        stats.publish_report(v.header, false);
                    }
                }
            }
            stats.publish_report(last_header, true);
        }
    }
    Ok(0)
}
