//! The plant model a run steps: the rig's own driveline, or an FMU
//! (`[plant] fmu`). One enum so the processes, the in-process loop and
//! replay keep one concrete plant type.

use plant_rt::{
    DriveScenario, DrivelineParams, ModelFault, ModelInputs, ModelOutputs, NativeDriveline,
    ParamError, PlantModel, PlantTask, Speeds,
};

use crate::import::{FmuPlant, FmuSource, Gaps, PlantFmuError};

/// The plant's model.
// The built-in driveline stays inline (one per process; its tick chases no
// pointer); the FMU's handle is boxed.
#[allow(clippy::large_enum_variant)]
pub enum AnyPlant {
    Native(NativeDriveline),
    Fmu(Box<FmuPlant>),
}

impl PlantModel for AnyPlant {
    fn outputs(&mut self, u: &ModelInputs) -> ModelOutputs {
        match self {
            AnyPlant::Native(m) => m.outputs(u),
            AnyPlant::Fmu(m) => m.outputs(u),
        }
    }
    fn speeds(&mut self) -> Speeds {
        match self {
            AnyPlant::Native(m) => m.speeds(),
            AnyPlant::Fmu(m) => m.speeds(),
        }
    }
    fn step(&mut self, u: &ModelInputs, t_s: f64, h_s: f64) -> Result<(), ModelFault> {
        match self {
            AnyPlant::Native(m) => m.step(u, t_s, h_s),
            AnyPlant::Fmu(m) => m.step(u, t_s, h_s),
        }
    }
    fn gear(&self) -> u32 {
        match self {
            AnyPlant::Native(m) => m.gear(),
            AnyPlant::Fmu(m) => m.gear(),
        }
    }
}

/// Why the plant could not be built.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlantError {
    /// The scenario or parameters (the key names which).
    #[error(transparent)]
    Param(#[from] ParamError),
    /// The FMU (names the FMU and the variable).
    #[error(transparent)]
    Fmu(#[from] PlantFmuError),
}

/// The plant task of a run: on the FMU if one is named, else the rig's
/// driveline; with what the FMU lacks of the rig's signals.
pub fn plant_task(
    params: &DrivelineParams,
    scenario: &DriveScenario,
    fmu: Option<&FmuSource>,
    session_id: u64,
) -> Result<(PlantTask<AnyPlant>, Gaps), PlantError> {
    let (model, gaps) = match fmu {
        None => (
            AnyPlant::Native(PlantTask::new(params, scenario, session_id)?.into_model()),
            Gaps::default(),
        ),
        Some(source) => {
            scenario.validate()?;
            let (plant, gaps) = FmuPlant::open(source, params, scenario)?;
            (AnyPlant::Fmu(Box::new(plant)), gaps)
        }
    };
    Ok((
        PlantTask::with_model(model, params, scenario, session_id),
        gaps,
    ))
}
