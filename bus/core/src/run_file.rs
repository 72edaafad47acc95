//! `run.json`, the resolved run spec, typed once: [`RunFile`]'s field names
//! are the one home of its keys. The rig writes it with every section typed
//! (`rigs::spec::RunSpec`); each process reads it through the same type,
//! instantiating the sections it needs and [`IgnoredAny`] for the rest
//! (`plant_rt::PlantRun`, `actuator_model::ActuatorRun`,
//! `controller_rt::ControllerRun`). A renamed field is renamed for every
//! reader at once; a section a reader needs but the file lacks is a missing
//! key (`run.json: drive: missing`), not a default.
//!
//! The section types live with the crates that own them (driveline
//! parameters, controller parameters, the actuator, the transport's timing),
//! which is why they are type parameters here: this crate depends on none of
//! them. The run-wide fields (`links`, the bookkeeping) are concrete.
//!
//! The ECU period is the one `controller_params` field every process needs
//! (the tick schedule): [`EcuSection`] gives it from whichever type a reader
//! chose, and [`ecu_period_ticks`] turns it into plant ticks — the one place
//! that computation and its tolerance live.

pub use serde::de::IgnoredAny;
use serde::{Deserialize, Serialize};

use crate::error::FieldError;
use crate::link::Links;
use crate::topology::Topology;

/// `run.json`. Type parameters: the `drive` scenario, the driveline
/// `params`, the ECU's `controller_params`, the `actuator` and the `timing`
/// sections (each a reader's own typed view, or [`IgnoredAny`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunFile<Drive, Plant, Ecu, Actuator, Timing> {
    pub scenario: String,
    pub description: String,
    /// Where the scenario came from ("built-in" or a path).
    pub source: String,
    pub drive: Drive,
    pub params: Plant,
    /// The controller's name (a built-in, a variant, or [`EXTERNAL_CONTROLLER`]).
    pub controller: String,
    pub controller_params: Ecu,
    pub actuator: Actuator,
    pub links: Links,
    pub timing: Timing,
    /// The `--set` overrides applied, for the record.
    pub overrides: Vec<String>,
    /// The plant's model: the rig's own driveline (the section left out), or
    /// an FMU (`[plant] fmu`).
    #[serde(default, skip_serializing_if = "PlantSection::is_builtin")]
    pub plant: PlantSection,
    /// Processes attached from outside (`rig run --external`); with an
    /// external controller, `controller` is [`EXTERNAL_CONTROLLER`] and
    /// `controller_params` only give its period.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub external: Vec<ExternalSpec>,
    /// What the trace holds beside the signals (`[trace]`; left out at its
    /// defaults, so an older run.json reads the same).
    #[serde(default, skip_serializing_if = "TraceSection::is_default")]
    pub trace: TraceSection,
}

/// `[trace]`: what `trace.rrd` holds beside every signal.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TraceSection {
    /// The paper figures' own copies of the series they plot
    /// (`/figures/...`): a panel per figure whose legend lists just its
    /// curves. Off, the figure panels plot their signal groups' entities
    /// (every series of the group in the legend, the figure's own shown)
    /// and the trace is about half the size (the rig's addition for long
    /// runs; `rig list`).
    #[serde(default = "yes")]
    pub figure_copies: bool,
}

fn yes() -> bool {
    true
}

impl Default for TraceSection {
    fn default() -> Self {
        TraceSection {
            figure_copies: true,
        }
    }
}

impl TraceSection {
    pub fn is_default(&self) -> bool {
        *self == TraceSection::default()
    }
}

impl<D, P, E, A, T> RunFile<D, P, E, A, T> {
    /// Whether the run's ECU is an external process.
    pub fn has_external_controller(&self) -> bool {
        self.controller == EXTERNAL_CONTROLLER
    }
}

impl<D, P, E: EcuSection, A, T> RunFile<D, P, E, A, T> {
    /// The ECU period in plant ticks of `tick_s` ([`ecu_period_ticks`]).
    pub fn ecu_period_ticks(&self, tick_s: f64) -> Result<u64, FieldError> {
        ecu_period_ticks(self.controller_params.period_ms(), tick_s)
    }

    /// The run's topology: the standard links at its ECU period — the one
    /// place a run's [`Topology`] is built (the loops, in-process, replay).
    pub fn topology(&self, tick_s: f64) -> Result<Topology, FieldError> {
        Ok(Topology::standard(self.ecu_period_ticks(tick_s)?))
    }
}

/// The plant tick the rig is built for, 1 kHz [ns] (spec §2; the shipped
/// driveline's `sim.tick_s`): the one home of the default plant period.
pub const PLANT_PERIOD_NS: u64 = 1_000_000;

/// The ECU period by default, 100 Hz: the paper's 0.01 s [ms]; the one home
/// of the default (`[controller] period_ms`, the bus's settings).
pub const DEFAULT_ECU_PERIOD_MS: f64 = 10.0;

/// A period [s] in whole nanoseconds: the one conversion of the plant tick
/// (and of any period given in seconds) every loop, timeline and the rig use.
pub fn tick_ns(tick_s: f64) -> u64 {
    (tick_s * 1e9).round() as u64
}

/// The controller name of a run whose ECU is an external process.
pub const EXTERNAL_CONTROLLER: &str = "external";

/// A process the rig does not spawn, as the rig knows it before it connects
/// (what it learns of it afterwards is in `summary.json` `external`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExternalSpec {
    /// `controller` or `actuator`.
    pub role: String,
    /// The bus ABI version it must speak.
    pub abi_version: u32,
    /// The period the rig expects of it [ns]: the ECU period for a
    /// controller, the plant tick for an actuator.
    pub period_ns: u64,
    /// How long the rig waits for its ports [s].
    pub connect_timeout_s: f64,
}

/// `[plant]`: which model the plant process steps.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlantSection {
    /// An FMI 2.0 co-simulation FMU to step instead of the rig's driveline
    /// (an absolute path in `run.json`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fmu: Option<String>,
    /// Rig signal name → the FMU's variable name, where they differ.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub fmu_map: std::collections::BTreeMap<String, String>,
    /// The FMU's own parameters to set (name → value; a Boolean is 0 or 1),
    /// after the rig's driveline parameters of the same names.
    #[serde(default, skip_serializing_if = "std::collections::BTreeMap::is_empty")]
    pub fmu_params: std::collections::BTreeMap<String, f64>,
    /// The rig's plant signals the FMU does not give, as found when the run
    /// was resolved (recorded NaN, flags 0; the metrics on them are null).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub missing: Vec<String>,
    /// The rig's inputs the FMU does not take (the scenario's values of them
    /// do not reach the model).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub ignored_inputs: Vec<String>,
}

impl PlantSection {
    /// The rig's own driveline (nothing to write in `run.json`).
    pub fn is_builtin(&self) -> bool {
        self.fmu.is_none()
            && self.fmu_map.is_empty()
            && self.fmu_params.is_empty()
            && self.missing.is_empty()
            && self.ignored_inputs.is_empty()
    }
}

/// A `controller_params` section as some reader types it: whatever else it
/// holds, it gives the ECU period.
pub trait EcuSection {
    /// ECU sample period [ms].
    fn period_ms(&self) -> f64;
}

/// `controller_params` as the processes that are not the ECU read it: only
/// the period (the tick schedule). Required, no default: a file whose ECU
/// section lost `period_ms` is bad input, never a silent 100 Hz.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EcuPeriod {
    /// ECU sample period [ms].
    pub period_ms: f64,
}

impl EcuSection for EcuPeriod {
    fn period_ms(&self) -> f64 {
        self.period_ms
    }
}

/// The key [`ecu_period_ticks`] names: the scenario's, as every controller
/// parameter error names it (`--set controller.period_ms=…`).
pub const ECU_PERIOD_KEY: &str = "controller.period_ms";

/// How far from a whole number of plant ticks an ECU period may be and still
/// count as that number [ticks]: far above the rounding of a ms → s
/// conversion (~1e-15), far below any period a user means (2.5 ms on a 1 ms
/// tick is 0.5 off).
pub const ECU_PERIOD_TOLERANCE_TICKS: f64 = 1e-6;

/// The ECU period in plant ticks — the one computation of it (processes,
/// the in-process runner, the logger's gap counting, external ECUs). The
/// period must be a whole number (≥ 1) of plant ticks, within
/// [`ECU_PERIOD_TOLERANCE_TICKS`]; the error names [`ECU_PERIOD_KEY`].
pub fn ecu_period_ticks(period_ms: f64, tick_s: f64) -> Result<u64, FieldError> {
    let ticks = period_ms * 1e-3 / tick_s;
    let whole = ticks.round();
    if !(ticks.is_finite() && whole >= 1.0 && (ticks - whole).abs() <= ECU_PERIOD_TOLERANCE_TICKS) {
        return Err(FieldError::new(
            ECU_PERIOD_KEY,
            format!(
                "must be a whole number of plant ticks ({} ms), got {period_ms} ms",
                tick_s * 1e3
            ),
        ));
    }
    Ok(whole as u64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ecu_period_ticks_at_the_tolerance_edges() {
        let tick_s = 0.001;
        assert_eq!(ecu_period_ticks(10.0, tick_s), Ok(10));
        assert_eq!(ecu_period_ticks(5.0, tick_s), Ok(5));
        assert_eq!(ecu_period_ticks(1.0, tick_s), Ok(1));
        // Within the tolerance either side: that whole number.
        assert_eq!(ecu_period_ticks(10.0 + 0.9e-6, tick_s), Ok(10));
        assert_eq!(ecu_period_ticks(10.0 - 0.9e-6, tick_s), Ok(10));
        // Just beyond it: not a whole number of ticks.
        for bad in [
            10.0 + 1.1e-6,
            10.0 - 1.1e-6,
            2.5,
            0.4,
            0.0,
            -10.0,
            f64::NAN,
            f64::INFINITY,
        ] {
            let e = ecu_period_ticks(bad, tick_s).unwrap_err();
            assert_eq!(e.key, ECU_PERIOD_KEY, "{bad}");
            assert!(
                e.reason
                    .starts_with("must be a whole number of plant ticks (1 ms)"),
                "{e}"
            );
        }
        // A period that rounds to a whole number of a fractional tick.
        assert_eq!(ecu_period_ticks(10.0, 0.0005), Ok(20));
        assert!(ecu_period_ticks(10.0, 0.003).is_err());
    }

    /// A reader that needs only some sections reads a full file, and a
    /// section it needs but the file lacks is a missing key.
    #[test]
    fn readers_take_the_sections_they_need() {
        let full = serde_json::json!({
            "scenario": "s", "description": "", "source": "built-in",
            "drive": {"gear": 1}, "params": {"sim": {"tick_s": 0.001}},
            "controller": "linear", "controller_params": {"period_ms": 5.0, "gain": 1.0},
            "actuator": {}, "links": {}, "timing": {}, "overrides": [],
        });
        type Plant = RunFile<IgnoredAny, IgnoredAny, EcuPeriod, IgnoredAny, IgnoredAny>;
        let r: Plant = serde_json::from_value(full.clone()).unwrap();
        assert_eq!(r.ecu_period_ticks(0.001), Ok(5));
        assert!(!r.has_external_controller());
        let mut lacking = full;
        lacking.as_object_mut().unwrap().remove("drive");
        let e = serde_json::from_value::<Plant>(lacking).unwrap_err();
        assert_eq!(e.to_string(), "missing field `drive`");
    }
}
