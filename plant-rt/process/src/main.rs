//! plant-rt: the driveline plant process, 1 kHz. Builds `plant_rt::PlantTask`
//! from the run spec and hands it to the runner (`hil_bus::runner`): sensors
//! and full state out, clamp force (from the actuator) and engine-torque
//! limit (from the ECU) in. In lockstep mode the plant leads the tick. The
//! model is the rig's driveline, or the FMU the run's `[plant]` names.
//!
//! Usage: plant-rt --instance ID --session N --mode realtime|lockstep --spec RUN.json

use hil_bus::config::TimingSpec;
use hil_bus::error::ProcessError;
use hil_bus::process::{exit_on, ProcessArgs};
use hil_bus::runner::{run_process, RunConfig};
use hil_core::alloc_count::CountingAllocator;
use hil_core::system::PlantProcess;
use hil_core::topology::TaskId;
use plant_fmu::import::FmuSource;
use plant_fmu::{plant_task, AnyPlant};
use plant_rt::{PlantRun, PlantTask};

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

const NAME: &str = "plant-rt";

fn main() {
    let _ = hil_bus::shutdown::install();
    let (system, cfg) = build().unwrap_or_else(|e| exit_on(NAME, &e));
    run_process(NAME, "plant", system, cfg)
}

/// The process's system (its task) and runner configuration, from the
/// arguments and run spec.
fn build() -> Result<(PlantProcess<PlantTask<AnyPlant>>, RunConfig), ProcessError> {
    let args = ProcessArgs::parse()?;
    let run: PlantRun<TimingSpec> = args.load_run()?;
    let fmu = FmuSource::of(&run.plant);
    let (task, gaps) =
        plant_task(&run.params, &run.drive, fmu.as_ref(), args.session).map_err(|e| match e {
            plant_fmu::PlantError::Param(e) => args.spec_error(format!("params: {e}")),
            plant_fmu::PlantError::Fmu(e) => args.spec_error(format!("plant.fmu: {e}")),
        })?;
    if let (Some(f), false) = (&fmu, gaps.is_empty()) {
        let fmu = f.path.display().to_string();
        let w = plant_fmu::import::gaps_warning(&fmu, &gaps.missing, &gaps.ignored_inputs);
        eprintln!("{NAME}: warning: {w}");
    }
    let tick_s = run.params.sim.tick_s;
    let cfg = RunConfig::new(&args, run, tick_s, TaskId::Plant)?;
    Ok((cfg.system(Some(task), None, None)?, cfg))
}
