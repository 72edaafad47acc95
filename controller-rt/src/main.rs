//! controller-rt: the ECU process, 100 Hz by default. Builds
//! `controller_rt::task::ControllerTask` from the run spec and hands it to the
//! runner (`hil_bus::runner`): sensors in, clamp-force command (and, for the
//! engine-side baseline, an engine-torque limit) out. Any ECU speaking these
//! messages can replace it.
//!
//! Usage: controller-rt --instance ID --session N --mode realtime|lockstep --spec RUN.json

use controller_rt::task::ControllerTask;
use controller_rt::ControllerParams;
use driveline::{DriveScenario, DrivelineParams};
use hil_bus::alloc_count::CountingAllocator;
use hil_bus::process::{exit_with, ExitCode, ProcessArgs, TaskPeriod};
use hil_bus::runner::{run_process, ControllerPorts};

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

const NAME: &str = "controller-rt";

fn main() {
    let _ = hil_bus::shutdown::install();
    let bad = |e: String| -> ! { exit_with(NAME, ExitCode::BadInput as i32, &e) };
    let args = ProcessArgs::parse().unwrap_or_else(|e| bad(e));
    let spec = args.load_spec().unwrap_or_else(|e| bad(e));
    let name: String = args.section(&spec, "controller").unwrap_or_else(|e| bad(e));
    let kind = controller_rt::resolve_controller(&name)
        .map(|(k, _)| k)
        .unwrap_or_else(|| bad(format!("controller: unknown \"{name}\"")));
    let cp: ControllerParams = args
        .section(&spec, "controller_params")
        .unwrap_or_else(|e| bad(e));
    let params: DrivelineParams = args.section(&spec, "params").unwrap_or_else(|e| bad(e));
    let drive: DriveScenario = args.section(&spec, "drive").unwrap_or_else(|e| bad(e));
    let task =
        ControllerTask::new(kind, &cp, &params, drive.gear).unwrap_or_else(|e| bad(e.to_string()));
    let cfg = args
        .run_config(&spec, params.sim.tick_s, TaskPeriod::Controller)
        .unwrap_or_else(|e| bad(e));
    // A restarted ECU must not collide with the old node's name.
    run_process::<ControllerPorts, _>(
        NAME,
        &format!("controller-{}", std::process::id()),
        task,
        cfg,
    )
}
