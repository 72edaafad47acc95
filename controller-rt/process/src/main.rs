//! controller-rt: the ECU process, 100 Hz by default. Builds
//! `controller_rt::task::ControllerTask` from the run spec and hands it to the
//! runner (`hil_bus::runner`): sensors in, clamp-force command (and, for the
//! engine-side baseline, an engine-torque limit) out. Any ECU speaking these
//! messages can replace it.
//!
//! Usage: controller-rt --instance ID --session N --mode realtime|lockstep --spec RUN.json

use controller_rt::task::ControllerTask;
use controller_rt::ControllerRun;
use hil_bus::config::TimingSpec;
use hil_bus::error::ProcessError;
use hil_bus::process::{exit_on, ProcessArgs};
use hil_bus::runner::{run_process, RunConfig};
use hil_core::alloc_count::CountingAllocator;
use hil_core::system::ControllerProcess;
use hil_core::topology::TaskId;

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

const NAME: &str = "controller-rt";

fn main() {
    let _ = hil_bus::shutdown::install();
    let (system, cfg) = build().unwrap_or_else(|e| exit_on(NAME, &e));
    // A restarted ECU must not collide with the old node's name.
    run_process(
        NAME,
        &format!("controller-{}", std::process::id()),
        system,
        cfg,
    )
}

/// The process's system (its task) and runner configuration, from the
/// arguments and run spec.
fn build() -> Result<(ControllerProcess<ControllerTask>, RunConfig), ProcessError> {
    let args = ProcessArgs::parse()?;
    let run: ControllerRun<TimingSpec> = args.load_run()?;
    let name = &run.controller;
    let kind = controller_rt::resolve_controller(name)
        .map(|(k, _)| k)
        .ok_or_else(|| args.spec_error(format!("controller: unknown \"{name}\"")))?;
    let task = ControllerTask::new(kind, &run.controller_params, &run.params, run.drive.gear)
        .map_err(|e| args.spec_error(e))?;
    let tick_s = run.params.sim.tick_s;
    let cfg = RunConfig::new(&args, run, tick_s, TaskId::Controller)?;
    Ok((cfg.system(None, None, Some(task))?, cfg))
}
