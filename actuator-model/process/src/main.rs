//! actuator-model: the clutch actuator process, 1 kHz. Builds
//! `actuator_model::task::ActuatorTask` from the run spec and hands it to the
//! runner (`hil_bus::runner`): commands in, clamp force out.
//!
//! Usage: actuator-model --instance ID --session N --mode realtime|lockstep --spec RUN.json

use actuator_model::task::ActuatorTask;
use actuator_model::ActuatorRun;
use hil_bus::config::TimingSpec;
use hil_bus::error::ProcessError;
use hil_bus::process::{exit_on, ProcessArgs, TaskPeriod};
use hil_bus::runner::{run_process, ActuatorPorts, RunConfig};
use hil_core::alloc_count::CountingAllocator;

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

const NAME: &str = "actuator-model";

fn main() {
    let _ = hil_bus::shutdown::install();
    let (task, cfg) = build().unwrap_or_else(|e| exit_on(NAME, &e));
    run_process::<ActuatorPorts, _>(NAME, "actuator", task, cfg)
}

/// The task and its runner configuration, from the arguments and run spec.
fn build() -> Result<(ActuatorTask, RunConfig), ProcessError> {
    let args = ProcessArgs::parse()?;
    let run: ActuatorRun<TimingSpec> = args.load_run()?;
    let task = ActuatorTask::new(&run.actuator, run.params.clutch.nominal_clamp_force_n)
        .map_err(|e| args.spec_error(e))?;
    let tick_s = run.params.sim.tick_s;
    let cfg = args.run_config(run, tick_s, TaskPeriod::EveryTick)?;
    Ok((task, cfg))
}
