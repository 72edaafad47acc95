//! plant-rt: the driveline plant process, 1 kHz. Builds `plant_rt::PlantTask`
//! from the run spec and hands it to the runner (`hil_bus::runner`): sensors
//! and full state out, clamp force (from the actuator) and engine-torque
//! limit (from the ECU) in. In lockstep mode the plant leads the tick.
//!
//! Usage: plant-rt --instance ID --session N --mode realtime|lockstep --spec RUN.json

use hil_bus::alloc_count::CountingAllocator;
use hil_bus::process::{exit_with, ExitCode, ProcessArgs, TaskPeriod};
use hil_bus::runner::{run_process, PlantPorts};
use plant_rt::{DriveScenario, DrivelineParams, PlantTask};

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

const NAME: &str = "plant-rt";

fn main() {
    let _ = hil_bus::shutdown::install();
    let bad = |e: String| -> ! { exit_with(NAME, ExitCode::BadInput as i32, &e) };
    let args = ProcessArgs::parse().unwrap_or_else(|e| bad(e));
    let spec = args.load_spec().unwrap_or_else(|e| bad(e));
    let params: DrivelineParams = args.section(&spec, "params").unwrap_or_else(|e| bad(e));
    let drive: DriveScenario = args.section(&spec, "drive").unwrap_or_else(|e| bad(e));
    let task = PlantTask::new(&params, &drive, args.session)
        .unwrap_or_else(|e| bad(format!("params: {e}")));
    let cfg = args
        .run_config(&spec, params.sim.tick_s, TaskPeriod::EveryTick)
        .unwrap_or_else(|e| bad(e));
    run_process::<PlantPorts, _>(NAME, "plant", task, cfg)
}
