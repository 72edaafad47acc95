//! The metrics of a run's trace: its metric inputs ([`Signals`]) from the
//! in-memory trace, the analysis with the run spec's model, and the metrics
//! recomputed from a recording.

use super::*;

impl RunTrace {
    /// The metric inputs (the rev limit and the shuffle mode, which come
    /// from the spec, unset: [`analyse_recorded`] sets them).
    pub fn signals(&self, dt_s: f64) -> Signals {
        Signals {
            dt_s,
            vehicle_accel_mps2: self.plant.iter().map(|p| p.vehicle_accel_mps2).collect(),
            engine_torque_demand_nm: self
                .sensors
                .iter()
                .map(|s| s.engine_torque_demand_nm)
                .collect(),
            clutch_work_j: self.plant.iter().map(|p| p.clutch_work_j).collect(),
            clutch_slip_angle_rad: self.plant.iter().map(|p| p.clutch_slip_angle_rad).collect(),
            clutch_slip_speed_rad_s: self
                .plant
                .iter()
                .map(|p| p.clutch_slip_speed_rad_s)
                .collect(),
            engine_speed_rad_s: self.plant.iter().map(|p| p.engine_speed_rad_s).collect(),
            clutch_stuck: self.plant.iter().map(|p| p.clutch_stuck != 0).collect(),
            actuator_failsafe: self.actuator.iter().map(|a| a.failsafe != 0).collect(),
            actuator_tick: self
                .actuator
                .iter()
                .map(|a| {
                    if a.sensors_used.valid != 0 {
                        a.sensors_used.tick
                    } else {
                        a.header.tick
                    }
                })
                .collect(),
            ecu: self
                .controller
                .iter()
                .map(|c| EcuSample {
                    tick: c.header.tick,
                    mode: c.mode,
                    clamp_force_cmd_n: c.clamp_force_cmd_n,
                    repeated_samples: c.repeated_samples,
                    late_samples: c.late_samples,
                })
                .collect(),
            rev_limit_rad_s: None,
            shuffle_model_hz: None,
        }
    }

    pub fn metrics(&self, dt_s: f64) -> Metrics {
        compute(&self.signals(dt_s))
    }

    /// Metrics and warnings, with the run's parameters.
    pub fn analyse(&self, spec: &RunSpec) -> Analysis {
        let shape = Recorded {
            controller_state: !self.controller.is_empty(),
            commands: !self.command.is_empty(),
        };
        analyse_recorded(self.signals(spec.params.sim.tick_s), shape, spec)
    }
}

/// Which of the ECU's topics a run's record holds.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Recorded {
    /// `controller/state` (the ECU's own telemetry).
    pub controller_state: bool,
    /// `controller/command`.
    pub commands: bool,
}

/// Metrics and warnings of a run's metric inputs `s` (as
/// [`RunTrace::signals`] gives them; its rev limit and shuffle mode are set
/// here from `spec`), with the run's parameters.
pub fn analyse_recorded(mut s: Signals, shape: Recorded, spec: &RunSpec) -> Analysis {
    s.rev_limit_rad_s = (spec.params.engine.envelope == plant_rt::params::Switch::On)
        .then(|| plant_rt::engine::fuel_cut_from_rad_s(&spec.params.engine));
    s.shuffle_model_hz = shuffle_model_hz(spec);
    let plant = &spec.plant;
    if plant.missing.iter().any(|m| m == "clutch_stuck") {
        // A flag the FMU does not give is logged 0: no metric may read it.
        s.clutch_stuck.clear();
    }
    let mut a = analyse(&s);
    null_missing(&mut a.metrics, &plant.missing);
    if !(plant.missing.is_empty() && plant.ignored_inputs.is_empty()) {
        a.warnings.push(Warning {
            kind: warning::PLANT_SIGNALS_MISSING.into(),
            detail: plant_fmu::import::gaps_warning(
                plant.fmu.as_deref().unwrap_or("?"),
                &plant.missing,
                &plant.ignored_inputs,
            ),
        });
    }
    a.warnings.extend(envelope_warning(&s, spec));
    if !shape.controller_state && shape.commands {
        a.warnings.push(Warning {
            kind: warning::ECU_STATE_MISSING.into(),
            detail: format!(
                "no controller/state in the recording (the ECU sent commands only): {} are null; the drivability and wear metrics come from the plant and actuator",
                ECU_STATE_METRICS.join(", ")
            ),
        });
    }
    a
}

/// An `engine-envelope` warning where the engine could not deliver the
/// scenario's demand (one line per limit that capped it).
fn envelope_warning(s: &Signals, spec: &RunSpec) -> Option<Warning> {
    let n = s
        .engine_torque_demand_nm
        .len()
        .min(s.engine_speed_rad_s.len());
    let capped = crate::envelope::capped(
        &spec.params.engine,
        &s.engine_torque_demand_nm[..n],
        &s.engine_speed_rad_s[..n],
        spec.params.sim.tick_s,
    );
    (!capped.is_empty()).then(|| Warning {
        kind: warning::ENGINE_ENVELOPE.to_string(),
        detail: format!(
            "the engine could not deliver the demand: {}",
            capped
                .iter()
                .map(crate::envelope::Capped::describe)
                .collect::<Vec<_>>()
                .join("; ")
        ),
    })
}

/// The shuffle mode of the run's driveline in its gear (simplified model, §2.6) [Hz].
pub fn shuffle_model_hz(spec: &RunSpec) -> Option<f64> {
    plant_rt::SimplifiedModel::new(&spec.params, spec.drive.gear)
        .ok()
        .map(|m| m.shuffle_freq_hz())
}

/// The metrics that need the ECU's own telemetry (`controller/state`: its
/// mode and sensing counts); every other metric needs only what the plant
/// and the actuator record.
pub const ECU_STATE_METRICS: [&str; 6] = [
    "clutch_work_active_j",
    "clutch_work_handback_j",
    "stick_slip_per_s",
    "command_reversals_per_s",
    "ecu_repeated_samples",
    "ecu_late_samples",
];

/// Metrics and warnings recomputed from a recording (same code as the
/// live run), with the run's parameters (for the engine's rev limit).
pub fn of_recording(
    t: &viewer::rrd::Trace,
    spec: &crate::spec::RunSpec,
) -> anyhow::Result<Analysis> {
    Ok(crate::trace::trace_from_loaded(t)?.analyse(spec))
}
