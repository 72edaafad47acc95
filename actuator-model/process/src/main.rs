//! actuator-model: the clutch actuator process, 1 kHz. Builds
//! `actuator_model::task::ActuatorTask` from the run spec and hands it to the
//! runner (`hil_bus::runner`): commands in, clamp force out.
//!
//! Usage: actuator-model --instance ID --session N --mode realtime|lockstep --spec RUN.json

use actuator_model::task::ActuatorTask;
use actuator_model::ActuatorParams;
use hil_bus::error::ProcessError;
use hil_bus::process::{exit_on, ProcessArgs};
use hil_bus::runner::{run_process, RunConfig};
use hil_core::alloc_count::CountingAllocator;
use hil_core::system::ActuatorProcess;
use hil_core::topology::TaskId;

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

const NAME: &str = "actuator-model";

/// The two plant parameters the actuator needs (it does not link the plant).
#[derive(serde::Deserialize)]
struct ParamsView {
    clutch: ClutchNominal,
    sim: SimView,
}
#[derive(serde::Deserialize)]
struct ClutchNominal {
    nominal_clamp_force_n: f64,
}
#[derive(serde::Deserialize)]
struct SimView {
    tick_s: f64,
}

fn main() {
    let _ = hil_bus::shutdown::install();
    let (system, cfg) = build().unwrap_or_else(|e| exit_on(NAME, &e));
    run_process(NAME, "actuator", system, cfg)
}

/// The process's system (its task) and runner configuration, from the
/// arguments and run spec.
fn build() -> Result<(ActuatorProcess<ActuatorTask>, RunConfig), ProcessError> {
    let args = ProcessArgs::parse()?;
    let spec = args.load_spec()?;
    let params: ActuatorParams = args.section(&spec, "actuator")?;
    let plant: ParamsView = args.section(&spec, "params")?;
    let task = ActuatorTask::new(&params, plant.clutch.nominal_clamp_force_n)
        .map_err(|e| args.spec_error(e))?;
    let cfg = args.run_config(&spec, plant.sim.tick_s, TaskId::Actuator)?;
    Ok((cfg.system(None, Some(task), None)?, cfg))
}
