//! actuator-model: the clutch actuator process, 1 kHz. Builds
//! `actuator_model::task::ActuatorTask` from the run spec and hands it to the
//! runner (`hil_bus::runner`): commands in, clamp force out.
//!
//! Usage: actuator-model --instance ID --session N --mode realtime|lockstep --spec RUN.json

use actuator_model::task::ActuatorTask;
use actuator_model::ActuatorRun;
use hil_bus::config::TimingSpec;
use hil_bus::error::ProcessError;
use hil_bus::process::{exit_on, ProcessArgs};
use hil_bus::runner::{run_process, RunConfig};
use hil_core::alloc_count::CountingAllocator;
use hil_core::system::ActuatorProcess;
use hil_core::topology::TaskId;

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

const NAME: &str = "actuator-model";

fn main() {
    let _ = hil_bus::shutdown::install();
    let (system, cfg) = build().unwrap_or_else(|e| exit_on(NAME, &e));
    run_process(NAME, "actuator", system, cfg)
}

/// The process's system (its task) and runner configuration, from the
/// arguments and run spec.
fn build() -> Result<(ActuatorProcess<ActuatorTask>, RunConfig), ProcessError> {
    let args = ProcessArgs::parse()?;
    let run: ActuatorRun<TimingSpec> = args.load_run()?;
    let task = ActuatorTask::new(&run.actuator, run.params.clutch.nominal_clamp_force_n)
        .map_err(|e| args.spec_error(e))?;
    let tick_s = run.params.sim.tick_s;
    let cfg = RunConfig::new(&args, run, tick_s, TaskId::Actuator)?;
    Ok((cfg.system(None, Some(task), None)?, cfg))
}
