//! The controllers and the shared ECU logic around them.

use driveline::engine;
use driveline::params::{DrivelineParams, Switch};
use driveline::SimplifiedModel;
use hil_core::error::FieldError;
use serde::{Deserialize, Serialize};

/// Default ECU sample time [ms] (paper §3.7: the VW ECU runs at 0.01 s).
pub const DEFAULT_ECU_PERIOD_MS: f64 = 10.0;

/// A sample whose stamp is more than this many ECU periods after the last
/// one restarts the estimators instead of being differentiated (after a
/// sensor outage or a restarted ECU, the old sample says nothing about now).
pub const MAX_SAMPLE_GAP_PERIODS: f64 = 5.0;

/// Capacity of the shaper's demand history [ECU steps].
const SHAPER_HISTORY: usize = 256;

/// The only signals the ECU sees. Built from the bus's `Sensors` message.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EcuInputs {
    /// The ECU's own time at this step (its cycle × period) [s]: timers,
    /// the gain schedule and the hand-back run on it.
    pub ecu_time_s: f64,
    /// Plant time at which the sensor sample was taken (its stamp) [s]:
    /// derivatives and rates run on it.
    pub sample_time_s: f64,
    pub engine_speed_rad_s: f64,
    pub wheel_speed_rad_s: f64,
    /// Vehicle speed from the undriven wheels [m/s].
    pub vehicle_speed_mps: f64,
    /// Driver's torque demand (pedal map) [Nm].
    pub engine_torque_demand_nm: f64,
    /// Delivered engine torque (engine ECU: the engine map at this speed) [Nm].
    pub engine_torque_nm: f64,
    pub road_gradient_rad: f64,
}

impl EcuInputs {
    /// The inputs of an ECU step at `ecu_time_s` on the sensor sample `s`.
    pub fn from_sensors(s: &hil_core::msg::Sensors, ecu_time_s: f64) -> Self {
        EcuInputs {
            ecu_time_s,
            sample_time_s: s.header.sim_time_ns as f64 * 1e-9,
            engine_speed_rad_s: s.engine_speed_rad_s,
            wheel_speed_rad_s: s.wheel_speed_rad_s,
            vehicle_speed_mps: s.vehicle_speed_mps,
            engine_torque_demand_nm: s.engine_torque_demand_nm,
            engine_torque_nm: s.engine_torque_nm,
            road_gradient_rad: s.road_gradient_rad,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerKind {
    /// Clutch fully clamped (N_0): the baseline.
    None,
    /// Eq. 42: ±10 N per step inside a band around the eq. 36 force.
    RuleBased,
    /// Eq. 43: N_ave + N′ sin(ω(t − t0)).
    Pulse,
    /// I-type on (desired − measured) wheel acceleration, constant K (fig. 17–18).
    Linear,
    /// Eq. 51: K = 600 for 0.3 s after activation, then 600 + 600(t − 0.3).
    GainScheduled,
    /// Beyond the paper: zero-vibration input shaping of the clutch-torque
    /// limit at the shuffle mode of the simplified model, with I-type trim.
    InputShaping,
    /// Beyond the paper: the engine-side baseline — the clutch stays clamped
    /// and the engine torque is shaped (ZV) at the shuffle mode instead.
    EngineShaping,
}

impl ControllerKind {
    pub const ALL: [ControllerKind; 7] = [
        ControllerKind::None,
        ControllerKind::RuleBased,
        ControllerKind::Pulse,
        ControllerKind::Linear,
        ControllerKind::GainScheduled,
        ControllerKind::InputShaping,
        ControllerKind::EngineShaping,
    ];
    pub fn name(self) -> &'static str {
        match self {
            ControllerKind::None => "none",
            ControllerKind::RuleBased => "rule-based",
            ControllerKind::Pulse => "pulse",
            ControllerKind::Linear => "linear",
            ControllerKind::GainScheduled => "gain-scheduled",
            ControllerKind::InputShaping => "input-shaping",
            ControllerKind::EngineShaping => "engine-shaping",
        }
    }
    pub fn parse(s: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.name() == s)
    }
    pub fn describe(self) -> &'static str {
        match self {
            ControllerKind::None => "clutch fully clamped at N_0 (baseline)",
            ControllerKind::RuleBased => {
                "eq. 42: N -/+ 10 N per 10 ms inside a band around the eq. 36 force"
            }
            ControllerKind::Pulse => "eq. 43: N_ave + N' sin(w (t - t0))",
            ControllerKind::Linear => "I-type on the acceleration error, K = 600 (fig. 17-18)",
            ControllerKind::GainScheduled => "eq. 51: K = 600, then 600 + 600 (t - 0.3) (default)",
            ControllerKind::InputShaping => {
                "model-based: ZV-shaped clutch torque limit at the shuffle mode + I trim"
            }
            ControllerKind::EngineShaping => {
                "engine-side baseline: ZV-shaped engine torque, clutch clamped"
            }
        }
    }
}

/// Which friction coefficient eq. 36 divides by.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Eq36Friction {
    /// μ_stick (Table 2: 0.30): the clutch breaks away exactly at the
    /// torque limit — what §3.6 asks of N_c ("if the transferred torque
    /// exceeds N_c, the clutch slides").
    Stick,
    /// μ_slip (Table 2: 0.24): the Coulomb level the clutch slides at once
    /// the Stribeck effect has worn off (hundreds of rad/s of slip).
    Slip,
}

/// Which ECU runs the control law: the rig's, with its additions, or the
/// paper's as written (`controller.ecu`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum EcuPhases {
    /// The rig's ECU (default): three additions the paper does not have —
    /// an activation window (`min_active_s` .. `max_active_s`, ended once
    /// settled), a hand-back that closes the slip and ramps to N_0
    /// (`handback_*`), and a clamp-force floor (`min_clamp_force_n`). A HIL
    /// rig needs them: without a hand-back a clutch left slipping stays
    /// slipping to the end of the run.
    Rig,
    /// §3.7 as written: once the tip-in is detected the controller stays
    /// active to the end of the run; no window, no hand-back, no floor
    /// (the clamp force only within 0 .. N_0).
    Paper,
}

/// The rig's additions to the paper's ECU, as `rig list` and `rig paper`
/// name them: (addition, the `[controller]` keys that set it, what it does).
pub const RIG_ADDITIONS: [(&str, &str, &str); 3] = [
    (
        "activation window",
        "min_active_s, max_active_s, settle_band, settle_hold_s",
        "the law acts 0.4..2.5 s after the event and stops once |a - a_d| has settled (paper: active to the end)",
    ),
    (
        "hand-back",
        "handback_rate_n_per_s, handback_slip_rad_s, handback_margin_nm, handback_slip_gain_nm_per_rad_s, handback_timeout_s",
        "after the window: close the slip by feedback on it, then ramp to N_0 (paper: none)",
    ),
    (
        "clamp-force floor",
        "min_clamp_force_n",
        "no command below 500 N (paper: none)",
    ),
];

/// Where the rule-based controller's band lies relative to the eq. 36 force.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RuleBand {
    /// §3.1/§3.4: the eq. 36 force for the desired acceleration is the
    /// *maximum* clamp force ("the maximum of T_c and the maximum of N_c are
    /// calculated"); the band lies below it: [N_36 − band, N_36].
    Below,
    /// Earlier rig default (a deviation): [N_36 − band, N_36 + band].
    Centred,
}

/// Controller parameters (`[controller]` in a scenario). Every value the
/// paper leaves open is documented with how it was chosen; every deviation
/// from the paper is an option, off by default.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerParams {
    /// ECU sample period [ms] (paper §3.7: 10). A multiple of the plant tick.
    pub period_ms: f64,
    /// I-type gain K [Nm per rad/s² per s] (paper: 600).
    pub gain: f64,
    /// Gain-schedule: hold `gain` for this long after activation [s] (eq. 51: 0.3).
    pub schedule_hold_s: f64,
    /// Gain-schedule: slope after the hold [per s] (eq. 51: 600).
    pub schedule_slope_per_s: f64,
    /// Beyond the paper (off): the predictive cap grows with K(t)/K(0)
    /// after the hold, giving the clutch the authority to close the slip
    /// sooner.
    pub schedule_scales_cap: bool,
    /// Linear / gain-scheduled: cap the integrated torque limit at the
    /// predicted clutch torque for the desired acceleration (eq. 41 into
    /// eq. 44). Off by default: in §3.6 the I-type's output *is* the torque
    /// limit ("the controller makes a supposition torque T_c which the
    /// restriction of clutch normal force N_c is predicted by", fig. 17–18
    /// have no saturation block), and §4.1 / fig. 20 report the overshoot
    /// growing with K — impossible if the clutch torque were capped at the
    /// torque for the desired acceleration. §3.1's "maximum of T_c" reads as
    /// that same prediction; with the cap on (variant `linear-capped`) the
    /// integrator saturates within ~0.1 s for K ≥ 600 and K stops mattering
    /// (measured, PERFORMANCE.md). Off: bounded by the nominal capacity.
    pub predictive_cap: bool,
    /// Eq. 36, N = margin·T / (μ·r_c·faces): which μ (default stick, see
    /// [`Eq36Friction`]) ...
    pub eq36_mu: Eq36Friction,
    /// ... and a torque margin factor (1 = the paper's eq. 36).
    pub eq36_margin: f64,
    /// Tip-in/out detection: |d(torque demand)/dt| above this [Nm/s] (§3.1).
    /// Chosen: 200 Nm/s, a quarter of the paper's 800 Nm/s tip-in ramp and
    /// far above part-throttle driving.
    pub detect_rate_nm_per_s: f64,
    /// Transient window: the controller acts at least this long [s].
    pub min_active_s: f64,
    /// ...and at most this long before handing back [s].
    pub max_active_s: f64,
    /// The transient is over when |a − a_d| stays under this fraction of
    /// |a_d| (or 0.05 m/s², whichever is larger) for `settle_hold_s`.
    pub settle_band: f64,
    pub settle_hold_s: f64,
    /// Hand-back ramp to N_0 [N/s]; slow enough not to cause a second shunt.
    pub handback_rate_n_per_s: f64,
    /// Hand-back: while the clutch still slips more than this [rad/s]
    /// (engine speed − n·wheel speed), close the slip first ...
    pub handback_slip_rad_s: f64,
    /// ... by passing this much more torque than the desired acceleration
    /// needs [Nm] ...
    pub handback_margin_nm: f64,
    /// ... plus this much per rad/s of slip [Nm per rad/s]: feedback on the
    /// slip itself, so a slip the margin cannot close (eq. 36's μ_stick
    /// over-estimates a sliding clutch) pulls harder the larger it is, and
    /// the extra torque fades as the slip closes (a small torque step at
    /// lock-up, no second shunt). Margin 4 Nm + 0.3 Nm per rad/s below 1
    /// rad/s chosen from a sweep: lock-up bump ≤ 0.241 m/s² for every paper
    /// controller (PERFORMANCE.md) ...
    pub handback_slip_gain_nm_per_rad_s: f64,
    /// ... for at most this long [s]; then ramp to N_0 regardless and
    /// flag it (mode 3, warning "handback-timeout").
    pub handback_timeout_s: f64,
    /// Rule-based: step per sample [N] (eq. 42: 10).
    pub rule_step_n: f64,
    /// Rule-based: width of the band [N] (see `rule_band`).
    pub rule_band_n: f64,
    /// Rule-based: where the band lies ([`RuleBand`], default below N_36).
    pub rule_band: RuleBand,
    /// Pulse: amplitude N′ [N].
    pub pulse_amplitude_n: f64,
    /// Pulse: frequency [Hz]; 0 = the damped shuffle frequency of the
    /// simplified model of §2.6 (4.1 Hz; the ECU's own calibration; the full
    /// plant shuffles at 3.6 Hz because the 3-state model omits the clutch
    /// damper and the tire compliance).
    pub pulse_freq_hz: f64,
    /// Pulse: how many pulse periods after t_0, then N = N_ave until the
    /// hand-back; 0 = pulse for the whole active phase (eq. 43 as written).
    pub pulse_periods: f64,
    /// Lowest clamp force any controller commands [N] (keeps the clutch
    /// from opening fully).
    pub min_clamp_force_n: f64,
    /// Input shaping: I-trim gain [Nm per rad/s² per s].
    pub shaping_trim_gain: f64,
    /// Input / engine shaping: shaped frequency [Hz]; 0 = the simplified
    /// model's shuffle mode (as `pulse_freq_hz`).
    pub shaping_freq_hz: f64,
    /// The rig's ECU with its additions (default) or the paper's as
    /// written ([`EcuPhases`]).
    pub ecu: EcuPhases,
}

impl Default for ControllerParams {
    fn default() -> Self {
        ControllerParams {
            period_ms: DEFAULT_ECU_PERIOD_MS,
            gain: 600.0,
            schedule_hold_s: 0.3,
            schedule_slope_per_s: 600.0,
            schedule_scales_cap: false,
            predictive_cap: false,
            eq36_mu: Eq36Friction::Stick,
            eq36_margin: 1.0,
            detect_rate_nm_per_s: 200.0,
            min_active_s: 0.4,
            max_active_s: 2.5,
            settle_band: 0.05,
            settle_hold_s: 0.3,
            handback_rate_n_per_s: 2000.0,
            handback_slip_rad_s: 1.0,
            handback_margin_nm: 4.0,
            handback_slip_gain_nm_per_rad_s: 0.3,
            handback_timeout_s: 1.5,
            rule_step_n: 10.0,
            rule_band_n: 300.0,
            rule_band: RuleBand::Below,
            pulse_amplitude_n: 300.0,
            pulse_freq_hz: 0.0,
            pulse_periods: 0.0,
            min_clamp_force_n: 500.0,
            shaping_trim_gain: 200.0,
            shaping_freq_hz: 0.0,
            ecu: EcuPhases::Rig,
        }
    }
}

impl ControllerParams {
    /// Reject impossible values, naming the key (`controller.<field>`).
    pub fn validate(&self) -> Result<(), FieldError> {
        let fields: [(&str, f64, bool); 23] = [
            ("period_ms", self.period_ms, false),
            ("gain", self.gain, false),
            ("schedule_hold_s", self.schedule_hold_s, true),
            ("schedule_slope_per_s", self.schedule_slope_per_s, true),
            ("eq36_margin", self.eq36_margin, false),
            ("detect_rate_nm_per_s", self.detect_rate_nm_per_s, false),
            ("min_active_s", self.min_active_s, true),
            ("max_active_s", self.max_active_s, false),
            ("settle_band", self.settle_band, false),
            ("settle_hold_s", self.settle_hold_s, true),
            ("handback_rate_n_per_s", self.handback_rate_n_per_s, false),
            ("handback_slip_rad_s", self.handback_slip_rad_s, false),
            ("handback_margin_nm", self.handback_margin_nm, true),
            (
                "handback_slip_gain_nm_per_rad_s",
                self.handback_slip_gain_nm_per_rad_s,
                true,
            ),
            ("handback_timeout_s", self.handback_timeout_s, false),
            ("rule_step_n", self.rule_step_n, false),
            ("rule_band_n", self.rule_band_n, true),
            ("pulse_amplitude_n", self.pulse_amplitude_n, true),
            ("pulse_freq_hz", self.pulse_freq_hz, true),
            ("pulse_periods", self.pulse_periods, true),
            ("min_clamp_force_n", self.min_clamp_force_n, true),
            ("shaping_trim_gain", self.shaping_trim_gain, true),
            ("shaping_freq_hz", self.shaping_freq_hz, true),
        ];
        for (k, v, zero_ok) in fields {
            let ok = v.is_finite() && if zero_ok { v >= 0.0 } else { v > 0.0 };
            if !ok {
                let want = if zero_ok { ">= 0" } else { "> 0" };
                return Err(FieldError::new(
                    format!("controller.{k}"),
                    format!("must be a finite number {want}, got {v}"),
                ));
            }
        }
        if self.period_ms > 100.0 {
            return Err(FieldError::new(
                "controller.period_ms",
                format!("must be <= 100 ms, got {}", self.period_ms),
            ));
        }
        if self.max_active_s < self.min_active_s {
            return Err(FieldError::new(
                "controller.max_active_s",
                format!(
                    "must be >= min_active_s ({}), got {}",
                    self.min_active_s, self.max_active_s
                ),
            ));
        }
        Ok(())
    }

    /// ECU period [s].
    pub fn period_s(&self) -> f64 {
        self.period_ms * 1e-3
    }

    /// ECU period in plant ticks, or why it is not a whole number of them
    /// ([`hil_core::run_file::ecu_period_ticks`], the one computation).
    pub fn period_ticks(&self, tick_s: f64) -> Result<u64, FieldError> {
        hil_core::run_file::ecu_period_ticks(self.period_ms, tick_s)
    }
}

impl hil_core::run_file::EcuSection for ControllerParams {
    fn period_ms(&self) -> f64 {
        self.period_ms
    }
}

/// A named controller variant: a paper controller with some options set.
/// Listed by `rig list`, usable wherever a controller name is.
#[derive(Debug, Clone, Copy)]
pub struct Variant {
    pub name: &'static str,
    pub kind: ControllerKind,
    /// `[controller]` keys and TOML values it sets (unless the scenario or
    /// `--set` sets them).
    pub sets: &'static [(&'static str, &'static str)],
    pub describe: &'static str,
}

/// Deviations from the paper, each a named variant so it can be compared
/// side by side with the controller as written.
pub const VARIANTS: [Variant; 6] = [
    Variant {
        name: "linear-capped",
        kind: ControllerKind::Linear,
        sets: &[("predictive_cap", "true")],
        describe:
            "I-type capped at the predicted clutch torque for the desired acceleration (3.1-3.2)",
    },
    Variant {
        name: "gain-scheduled-capped",
        kind: ControllerKind::GainScheduled,
        sets: &[("predictive_cap", "true")],
        describe: "eq. 51 on the capped I-type",
    },
    Variant {
        name: "gain-scheduled-cap-scaled",
        kind: ControllerKind::GainScheduled,
        sets: &[("predictive_cap", "true"), ("schedule_scales_cap", "true")],
        describe: "beyond the paper: eq. 51, the predictive cap grown by K(t)/K(0) after the hold",
    },
    Variant {
        name: "pulse-one-period",
        kind: ControllerKind::Pulse,
        sets: &[("pulse_periods", "1.0")],
        describe: "beyond the paper: one pulse period, then N_ave",
    },
    Variant {
        name: "rule-based-centred",
        kind: ControllerKind::RuleBased,
        sets: &[("rule_band", "\"centred\"")],
        describe: "rule-based band centred on the eq. 36 force (not below it)",
    },
    Variant {
        name: "gain-scheduled-slip-mu",
        kind: ControllerKind::GainScheduled,
        sets: &[("eq36_mu", "\"slip\"")],
        describe: "eq. 51 with eq. 36 on mu_slip instead of mu_stick",
    },
];

/// A controller name: a [`ControllerKind`] or a [`Variant`].
pub fn resolve_controller(
    name: &str,
) -> Option<(ControllerKind, &'static [(&'static str, &'static str)])> {
    if let Some(k) = ControllerKind::parse(name) {
        return Some((k, &[]));
    }
    VARIANTS
        .iter()
        .find(|v| v.name == name)
        .map(|v| (v.kind, v.sets))
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum EcuMode {
    #[default]
    Idle = 0,
    Active = 1,
    HandBack = 2,
    /// Hand-back whose slip did not close in `handback_timeout_s`: ramping
    /// to N_0 regardless.
    HandBackTimeout = 3,
}

/// What the ECU commands and why.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EcuOutput {
    pub clamp_force_cmd_n: f64,
    /// Engine-torque limit (engine-side baseline only).
    pub engine_torque_limit_nm: Option<f64>,
    /// Desired vehicle acceleration, eq. 41 × r_w [m/s²].
    pub desired_accel_mps2: f64,
    /// Vehicle acceleration estimated from the wheel-speed sensor [m/s²].
    pub measured_accel_mps2: f64,
    pub gain: f64,
    pub clutch_torque_limit_nm: f64,
    pub mode: EcuMode,
    /// Samples seen twice (same stamp) so far: held, not differentiated.
    pub repeated_samples: u32,
    /// Samples that came more than 1.5 periods after the previous one
    /// (a sample was missed) so far: differentiated over the real interval.
    pub late_samples: u32,
}

/// Calibration the ECU derives from the parameters once, at start.
#[derive(Debug, Clone)]
struct Calibration {
    ratio: f64,
    wheel_radius_m: f64,
    /// I_c = 2 I_w + m r² [kg·m²].
    lumped_inertia: f64,
    engine_inertia: f64,
    /// Eq. 39 / 40 [rad/s² per Nm].
    gain_engine: f64,
    gain_load: f64,
    /// Eq. 36: clutch torque per newton of clamp force, μ·r_c·faces / margin [m].
    torque_per_n: f64,
    nominal_n: f64,
    /// Road-load model for T_t (eq. 28).
    mass: f64,
    gravity: f64,
    rolling: f64,
    drag: f64,
    resistance: bool,
    /// Damped shuffle frequency of the simplified model [rad/s].
    shuffle_wd_rad_s: f64,
    /// The engine map (full-load curve), as an engine ECU knows it.
    engine: driveline::params::EngineParams,
}

/// The last sensor sample the estimators used.
#[derive(Debug, Clone, Copy)]
struct LastSample {
    time_s: f64,
    /// Undriven-wheel speed as wheel angular speed [rad/s].
    wheel_equiv_speed_rad_s: f64,
    demand_nm: f64,
    engine_torque_nm: f64,
}

/// The ECU: shared logic + one controller.
#[derive(Debug, Clone)]
pub struct Ecu {
    kind: ControllerKind,
    p: ControllerParams,
    cal: Calibration,
    period_s: f64,
    // Sensing on the samples' own time stamps.
    last: Option<LastSample>,
    wheel_accel: f64,
    demand_rate: f64,
    repeated_samples: u32,
    late_samples: u32,
    // Transient state.
    mode: EcuMode,
    t0: f64,
    handback_since: f64,
    settled_since: Option<f64>,
    torque_limit: f64,
    /// Integrated (I-type) part on top of the feed-forward [Nm].
    trim_nm: f64,
    clamp_n: f64,
    /// Ring buffer of demand samples for the shaper delay (fixed size).
    demand_hist: [f64; SHAPER_HISTORY],
    hist_len: usize,
    hist_head: usize,
    hist_filled: bool,
    shaper_delay_samples: usize,
    shaper_a1: f64,
}

impl Ecu {
    /// Calibrate from the driveline parameters (gear fixed for the run).
    pub fn new(
        kind: ControllerKind,
        p: &ControllerParams,
        plant: &DrivelineParams,
        gear: u32,
    ) -> Result<Self, FieldError> {
        p.validate()?;
        p.period_ticks(plant.sim.tick_s)?;
        let model =
            SimplifiedModel::new(plant, gear).map_err(|e| FieldError::new(e.key, e.reason))?;
        let (wn, zeta) = model.shuffle_mode();
        let wd = wn * (1.0 - zeta * zeta).max(1e-6).sqrt();
        let mu = match p.eq36_mu {
            Eq36Friction::Stick => plant.clutch.mu_stick,
            Eq36Friction::Slip => plant.clutch.mu_slip,
        };
        let cal = Calibration {
            ratio: model.ratio,
            wheel_radius_m: plant.wheel.radius_m,
            lumped_inertia: model.lumped_inertia_kg_m2,
            engine_inertia: plant.engine.flywheel_inertia_kg_m2,
            gain_engine: model.dc_gain_engine(),
            gain_load: model.dc_gain_load(),
            torque_per_n: mu * plant.clutch_torque_per_mu_n() / p.eq36_margin,
            nominal_n: plant.clutch.nominal_clamp_force_n,
            mass: plant.vehicle.mass_kg,
            gravity: plant.vehicle.gravity_mps2,
            rolling: plant.vehicle.rolling_resistance,
            drag: 0.5
                * plant.vehicle.air_density_kg_m3
                * plant.vehicle.drag_coefficient
                * plant.vehicle.frontal_area_m2,
            resistance: plant.model.resistance == Switch::On,
            shuffle_wd_rad_s: wd,
            engine: plant.engine.clone(),
        };
        // ZV shaper: impulses A1 at 0 and A2 = 1 − A1 at half the damped
        // period, at the simplified model's mode or a given frequency.
        let (shaper_wd, shaper_zeta) = if p.shaping_freq_hz > 0.0 {
            (2.0 * std::f64::consts::PI * p.shaping_freq_hz, zeta)
        } else {
            (wd, zeta)
        };
        let k =
            (-shaper_zeta * std::f64::consts::PI / (1.0 - shaper_zeta * shaper_zeta).sqrt()).exp();
        let half_period = std::f64::consts::PI / shaper_wd;
        let delay = (half_period / p.period_s()).round() as usize;
        if delay + 1 >= SHAPER_HISTORY {
            return Err(FieldError::new(
                "controller.period_ms",
                format!(
                    "the shaper's half period {half_period:.3} s needs {delay} samples at {} ms (at most {})",
                    p.period_ms,
                    SHAPER_HISTORY - 2
                ),
            ));
        }
        Ok(Ecu {
            kind,
            p: p.clone(),
            clamp_n: cal.nominal_n,
            cal,
            period_s: p.period_s(),
            last: None,
            wheel_accel: 0.0,
            demand_rate: 0.0,
            repeated_samples: 0,
            late_samples: 0,
            mode: EcuMode::Idle,
            t0: 0.0,
            handback_since: 0.0,
            settled_since: None,
            torque_limit: 0.0,
            trim_nm: 0.0,
            demand_hist: [0.0; SHAPER_HISTORY],
            hist_len: delay + 1,
            hist_head: 0,
            hist_filled: false,
            shaper_delay_samples: delay,
            shaper_a1: 1.0 / (1.0 + k),
        })
    }

    pub fn kind(&self) -> ControllerKind {
        self.kind
    }
    pub fn mode(&self) -> EcuMode {
        self.mode
    }
    pub fn params(&self) -> &ControllerParams {
        &self.p
    }
    /// Nominal clamp force N_0 [N]: what the ECU commands while it has no
    /// sensor data yet (a heartbeat that keeps the actuator's watchdog fed).
    pub fn nominal_clamp_force_n(&self) -> f64 {
        self.cal.nominal_n
    }

    /// Load torque at the wheels T_t (eq. 28) from the wheel speed and gradient.
    fn load_torque(&self, inp: &EcuInputs) -> f64 {
        if !self.cal.resistance {
            return 0.0;
        }
        let c = &self.cal;
        let v = inp.vehicle_speed_mps;
        let f = c.rolling
            * c.mass
            * c.gravity
            * inp.road_gradient_rad.cos()
            * if v > 0.05 { 1.0 } else { v / 0.05 }
            + c.drag * v * v.abs()
            + c.mass * c.gravity * inp.road_gradient_rad.sin();
        f * c.wheel_radius_m
    }

    /// Clutch torque the driveline needs to follow wheel acceleration `wheel_accel`
    /// (eq. 44) [Nm], signed (negative in overrun).
    fn clutch_torque_for(&self, wheel_accel: f64, load: f64) -> f64 {
        (self.cal.lumped_inertia * wheel_accel + load) / self.cal.ratio
    }

    /// Slip torque at the nominal clamp force [Nm].
    fn max_torque(&self) -> f64 {
        self.cal.nominal_n * self.cal.torque_per_n
    }

    /// The clamp-force limits every command stays within [N].
    fn force_limits(&self) -> (f64, f64) {
        let floor = match self.p.ecu {
            EcuPhases::Rig => self.p.min_clamp_force_n.min(self.cal.nominal_n),
            // The paper has no floor: the actuator's own range.
            EcuPhases::Paper => 0.0,
        };
        (floor, self.cal.nominal_n)
    }

    /// Eq. 36: clamp force for a clutch-torque limit. The clutch holds |T|
    /// whichever way the torque flows (traction or overrun).
    fn clamp_for_torque(&self, torque_nm: f64) -> f64 {
        let (lo, hi) = self.force_limits();
        (torque_nm.abs() / self.cal.torque_per_n).clamp(lo, hi)
    }

    /// Rule-based band [N] around the eq. 36 force for `predicted_torque`
    /// (see [`RuleBand`]).
    fn rule_band(&self, predicted_torque: f64) -> (f64, f64) {
        let n36 = self.clamp_for_torque(predicted_torque);
        match self.p.rule_band {
            RuleBand::Below => (n36 - self.p.rule_band_n, n36),
            RuleBand::Centred => (n36 - self.p.rule_band_n, n36 + self.p.rule_band_n),
        }
    }

    /// ZV-shaped torque demand (needs the demand history).
    fn shaped_demand(&self, demand_now: f64) -> f64 {
        let delayed = self.demand_hist[(self.hist_head + 1) % self.hist_len];
        self.shaper_a1 * demand_now + (1.0 - self.shaper_a1) * delayed
    }

    /// Update the estimators from a sample, on its own time stamp. A sample
    /// seen again (same or older stamp) holds the estimates; one after a
    /// long gap restarts them; one after a missed sample is differentiated
    /// over the real interval. Returns the previous sample (for the values
    /// "before" an event).
    fn sense(&mut self, inp: &EcuInputs) -> Option<LastSample> {
        let now = LastSample {
            time_s: inp.sample_time_s,
            wheel_equiv_speed_rad_s: inp.vehicle_speed_mps / self.cal.wheel_radius_m,
            demand_nm: inp.engine_torque_demand_nm,
            engine_torque_nm: inp.engine_torque_nm,
        };
        let Some(prev) = self.last else {
            self.last = Some(now);
            return None;
        };
        let dt = now.time_s - prev.time_s;
        if dt <= 1e-9 {
            // The same sample again (or an older one): nothing new to
            // differentiate. Hold the estimates; no demand rate.
            self.repeated_samples += 1;
            self.demand_rate = 0.0;
            return Some(prev);
        }
        if dt > MAX_SAMPLE_GAP_PERIODS * self.period_s {
            self.late_samples += 1;
            self.demand_rate = 0.0;
            self.last = Some(now);
            return Some(prev);
        }
        if dt > 1.5 * self.period_s {
            self.late_samples += 1;
        }
        self.wheel_accel = (now.wheel_equiv_speed_rad_s - prev.wheel_equiv_speed_rad_s) / dt;
        self.demand_rate = (now.demand_nm - prev.demand_nm) / dt;
        self.last = Some(now);
        Some(prev)
    }

    /// T_f of eq. 41: the torque the engine delivers for the driver's demand
    /// at the measured engine speed — "calculated from the engine map by the
    /// data from the engine speed sensor and electronic gas pedal sensor"
    /// (§3.2). Independent of any limit the ECU itself puts on the engine.
    fn engine_torque_for_eq41(&self, demand_nm: f64, engine_speed_rad_s: f64) -> f64 {
        engine::delivered_torque(&self.cal.engine, demand_nm, engine_speed_rad_s).torque_nm
    }

    /// One ECU step. Allocation-free.
    pub fn step(&mut self, inp: &EcuInputs) -> EcuOutput {
        let t = inp.ecu_time_s;
        let demand = inp.engine_torque_demand_nm;
        let prev = self.sense(inp);
        let ratio = self.cal.ratio;
        let wheel_radius = self.cal.wheel_radius_m;
        let nominal = self.cal.nominal_n;
        // Demand history for the shaper (one entry per ECU step); the first
        // sample fills it so the shaper starts in steady state.
        if !self.hist_filled {
            self.demand_hist[..self.hist_len].fill(demand);
            self.hist_filled = true;
        }
        self.demand_hist[self.hist_head] = demand;
        self.hist_head = (self.hist_head + 1) % self.hist_len;

        let load = self.load_torque(inp);
        // Eq. 41 [rad/s²] on the torque the engine will deliver for the demand.
        let engine_torque = self.engine_torque_for_eq41(demand, inp.engine_speed_rad_s);
        let desired_wheel_accel = self.cal.gain_engine * engine_torque + self.cal.gain_load * load;
        let error = desired_wheel_accel - self.wheel_accel;
        let predicted_torque = self.clutch_torque_for(desired_wheel_accel, load);

        // Tip-in / tip-out detection (§3.1).
        if self.kind != ControllerKind::None
            && self.demand_rate.abs() > self.p.detect_rate_nm_per_s
            && self.mode != EcuMode::Active
        {
            self.mode = EcuMode::Active;
            self.t0 = t;
            self.settled_since = None;
            self.trim_nm = 0.0;
            // Start from the torque the clutch transmits now: the engine
            // torque before the change, less what accelerates the flywheel.
            let before = prev.map_or(inp.engine_torque_nm, |s| s.engine_torque_nm);
            let engine_share = self.cal.engine_inertia * ratio * self.wheel_accel;
            self.torque_limit = before - engine_share;
            if self.kind == ControllerKind::RuleBased {
                // Start at the top of the band.
                self.clamp_n = self.rule_band(predicted_torque).1;
            }
        }

        let mut gain = 0.0;
        let mut engine_limit = None;
        let active_for = t - self.t0;
        // The paper's ECU stays active to the end: no window, no hand-back.
        if self.mode == EcuMode::Active && self.p.ecu == EcuPhases::Rig {
            // End of transient: settled for long enough, or timed out.
            let band = (self.p.settle_band * (desired_wheel_accel * wheel_radius).abs()).max(0.05);
            if (error * wheel_radius).abs() < band {
                self.settled_since.get_or_insert(t);
            } else {
                self.settled_since = None;
            }
            let settled = self
                .settled_since
                .is_some_and(|s| t - s >= self.p.settle_hold_s);
            if active_for >= self.p.max_active_s || (active_for >= self.p.min_active_s && settled) {
                self.mode = EcuMode::HandBack;
                self.handback_since = t;
            }
        }
        let (force_lo, force_hi) = self.force_limits();
        match self.mode {
            EcuMode::Idle => {
                self.clamp_n = nominal;
                self.torque_limit = self.clutch_torque_for(self.wheel_accel, load);
            }
            EcuMode::HandBack | EcuMode::HandBackTimeout => {
                let slip = inp.engine_speed_rad_s - ratio * inp.wheel_speed_rad_s;
                let ramped =
                    (self.clamp_n + self.p.handback_rate_n_per_s * self.period_s).min(nominal);
                let slipping = slip.abs() > self.p.handback_slip_rad_s;
                if self.mode == EcuMode::HandBack
                    && slipping
                    && t - self.handback_since > self.p.handback_timeout_s
                {
                    self.mode = EcuMode::HandBackTimeout;
                }
                self.clamp_n = if self.mode == EcuMode::HandBack && slipping {
                    // Close the slip first: feedback on the slip itself,
                    // the clamp force rising no faster than the ramp.
                    let closing = predicted_torque.abs()
                        + self.p.handback_margin_nm
                        + self.p.handback_slip_gain_nm_per_rad_s * slip.abs();
                    self.clamp_for_torque(closing).min(ramped)
                } else {
                    ramped
                };
                if self.clamp_n >= nominal {
                    self.mode = EcuMode::Idle;
                }
            }
            EcuMode::Active => match self.kind {
                ControllerKind::None => {}
                ControllerKind::RuleBased => {
                    // Eq. 42: ±step inside the band, re-clamped to the
                    // actuator's force limits.
                    let (lo, hi) = self.rule_band(predicted_torque);
                    let step = if error < 0.0 {
                        -self.p.rule_step_n
                    } else {
                        self.p.rule_step_n
                    };
                    self.clamp_n = (self.clamp_n + step)
                        .clamp(lo, hi)
                        .clamp(force_lo, force_hi);
                    self.torque_limit = self.clamp_n * self.cal.torque_per_n;
                }
                ControllerKind::Pulse => {
                    // Eq. 43: N_ave (eq. 36 for the desired acceleration) + N′ sin(ω(t − t0)).
                    let f = if self.p.pulse_freq_hz > 0.0 {
                        self.p.pulse_freq_hz * 2.0 * std::f64::consts::PI
                    } else {
                        self.cal.shuffle_wd_rad_s
                    };
                    let pulsing = self.p.pulse_periods == 0.0
                        || f * active_for < 2.0 * std::f64::consts::PI * self.p.pulse_periods;
                    let pulse = if pulsing {
                        self.p.pulse_amplitude_n * (f * active_for).sin()
                    } else {
                        0.0
                    };
                    self.clamp_n =
                        (self.clamp_for_torque(predicted_torque) + pulse).clamp(force_lo, force_hi);
                    self.torque_limit = self.clamp_n * self.cal.torque_per_n;
                }
                ControllerKind::Linear | ControllerKind::GainScheduled => {
                    gain = self.p.gain;
                    if self.kind == ControllerKind::GainScheduled
                        && active_for > self.p.schedule_hold_s
                    {
                        // Eq. 51.
                        gain += self.p.schedule_slope_per_s * (active_for - self.p.schedule_hold_s);
                    }
                    // I-type (fig. 17): the clutch-torque limit integrates
                    // K·(u − y) over the ECU period from the torque
                    // transmitted at activation. Bounded on the side of the
                    // predicted torque's sign (traction or overrun) by the
                    // predictive maximum of §3.1–3.2 (the anti-windup too),
                    // or by the nominal capacity without it.
                    let authority = if self.p.schedule_scales_cap {
                        gain / self.p.gain
                    } else {
                        1.0
                    };
                    let bound = if self.p.predictive_cap {
                        (authority * predicted_torque.abs()).min(self.max_torque())
                    } else {
                        self.max_torque()
                    };
                    let (lo, hi) = if predicted_torque >= 0.0 {
                        (0.0, bound)
                    } else {
                        (-bound, 0.0)
                    };
                    self.torque_limit =
                        (self.torque_limit + gain * error * self.period_s).clamp(lo, hi);
                    self.clamp_n = self.clamp_for_torque(self.torque_limit);
                }
                ControllerKind::InputShaping => {
                    gain = self.p.shaping_trim_gain;
                    // The clutch passes the torque that gives the acceleration
                    // of the ZV-shaped demand (two steps half a shuffle period
                    // apart cancel the mode), plus a small I-trim.
                    let shaped = self.shaped_demand(engine_torque);
                    let shaped_accel = self.cal.gain_engine * shaped + self.cal.gain_load * load;
                    let feed_forward = self.clutch_torque_for(shaped_accel, load);
                    let trim_max = 0.2 * self.max_torque();
                    self.trim_nm =
                        (self.trim_nm + gain * error * self.period_s).clamp(-trim_max, trim_max);
                    self.torque_limit =
                        (feed_forward + self.trim_nm).clamp(-self.max_torque(), self.max_torque());
                    self.clamp_n = self.clamp_for_torque(self.torque_limit);
                }
                ControllerKind::EngineShaping => {
                    self.clamp_n = nominal;
                    engine_limit = Some(self.shaped_demand(demand));
                }
            },
        }
        if self.kind == ControllerKind::None {
            self.clamp_n = nominal;
        }
        EcuOutput {
            clamp_force_cmd_n: self.clamp_n,
            engine_torque_limit_nm: engine_limit,
            desired_accel_mps2: desired_wheel_accel * wheel_radius,
            measured_accel_mps2: self.wheel_accel * wheel_radius,
            gain,
            clutch_torque_limit_nm: self.torque_limit,
            mode: self.mode,
            repeated_samples: self.repeated_samples,
            late_samples: self.late_samples,
        }
    }

    /// Shaper parameters (for reporting): delay [ECU steps], first impulse.
    pub fn shaper(&self) -> (usize, f64) {
        (self.shaper_delay_samples, self.shaper_a1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ecu() -> Ecu {
        Ecu::new(
            ControllerKind::Linear,
            &ControllerParams::default(),
            &DrivelineParams::default(),
            2,
        )
        .unwrap()
    }

    /// Inputs at ECU time `t_ecu` on a sample stamped `t_sample`, the car
    /// accelerating at `accel` [m/s²] from 10 m/s, demand constant.
    fn at(t_ecu: f64, t_sample: f64, accel: f64) -> EcuInputs {
        EcuInputs {
            ecu_time_s: t_ecu,
            sample_time_s: t_sample,
            vehicle_speed_mps: 10.0 + accel * t_sample,
            engine_speed_rad_s: 250.0,
            wheel_speed_rad_s: 31.25,
            engine_torque_demand_nm: 10.0,
            engine_torque_nm: 10.0,
            ..Default::default()
        }
    }

    #[test]
    fn acceleration_is_differentiated_on_the_samples_own_stamps() {
        // Realtime: the sample the ECU gets is a tick older or newer than
        // its nominal 10 ms grid. A fixed 10 ms divisor would read 0.9× /
        // 1.1× the true acceleration; on the stamps it is exact.
        let mut e = ecu();
        let stamps = [0.0, 0.009, 0.020, 0.029, 0.041, 0.050];
        for (i, &ts) in stamps.iter().enumerate() {
            let out = e.step(&at(i as f64 * 0.01, ts, 1.5));
            if i > 0 {
                assert!(
                    (out.measured_accel_mps2 - 1.5).abs() < 1e-9,
                    "step {i}: {}",
                    out.measured_accel_mps2
                );
            }
        }
        assert_eq!((e.repeated_samples, e.late_samples), (0, 0));
    }

    #[test]
    fn a_repeated_sample_is_held_and_counted_not_differentiated_as_zero() {
        let mut e = ecu();
        e.step(&at(0.00, 0.000, 2.0));
        e.step(&at(0.01, 0.010, 2.0));
        // The same sample again (the plant's next one has not arrived).
        let out = e.step(&at(0.02, 0.010, 2.0));
        assert!(
            (out.measured_accel_mps2 - 2.0).abs() < 1e-9,
            "held, not zero: {}",
            out.measured_accel_mps2
        );
        assert_eq!(out.repeated_samples, 1);
        // The next one spans 20 ms: one derivative over the real interval, not a double step.
        let out = e.step(&at(0.03, 0.030, 2.0));
        assert!(
            (out.measured_accel_mps2 - 2.0).abs() < 1e-9,
            "{}",
            out.measured_accel_mps2
        );
        assert_eq!(out.late_samples, 1);
    }

    #[test]
    fn a_long_gap_restarts_the_estimator_instead_of_differentiating_across_it() {
        let mut e = ecu();
        e.step(&at(0.00, 0.00, 1.0));
        e.step(&at(0.01, 0.01, 1.0));
        // 100 ms later the car is decelerating; the first sample after the
        // gap holds the old estimate, the next one measures the new slope.
        let mut late = at(0.11, 0.11, 1.0);
        late.vehicle_speed_mps = 9.0;
        let out = e.step(&late);
        assert!((out.measured_accel_mps2 - 1.0).abs() < 1e-9);
        let mut next = at(0.12, 0.12, 1.0);
        next.vehicle_speed_mps = 9.0 - 0.5 * 0.01;
        let out = e.step(&next);
        assert!(
            (out.measured_accel_mps2 + 0.5).abs() < 1e-9,
            "{}",
            out.measured_accel_mps2
        );
    }

    #[test]
    fn the_demand_rate_uses_the_stamps_too() {
        // A 800 Nm/s ramp sampled 12 ms apart is 800 Nm/s, not 960.
        let mut e = ecu();
        let mut a = at(0.0, 0.0, 0.0);
        e.step(&a);
        a.ecu_time_s = 0.01;
        a.sample_time_s = 0.012;
        a.engine_torque_demand_nm = 10.0 + 800.0 * 0.012;
        e.step(&a);
        assert!((e.demand_rate - 800.0).abs() < 1e-9, "{}", e.demand_rate);
    }

    #[test]
    fn pulse_and_rule_based_stay_within_the_force_limits() {
        let p = ControllerParams {
            pulse_amplitude_n: 5000.0,
            rule_band_n: 8000.0,
            ..Default::default()
        };
        for kind in [ControllerKind::Pulse, ControllerKind::RuleBased] {
            let mut e = Ecu::new(kind, &p, &DrivelineParams::default(), 2).unwrap();
            for k in 0..200 {
                let t = k as f64 * 0.01;
                let mut inp = at(t, t, 0.0);
                inp.engine_torque_demand_nm = if t < 0.5 { 10.0 } else { 90.0 };
                let out = e.step(&inp);
                assert!(
                    (500.0..=4000.0).contains(&out.clamp_force_cmd_n),
                    "{kind:?} at {t}: {}",
                    out.clamp_force_cmd_n
                );
            }
        }
    }

    /// `controller.ecu = "paper"`: once the tip-in is detected the law acts
    /// to the end (no window, no hand-back) and nothing holds the clamp
    /// force above 0; the rig's ECU hands back within its window.
    #[test]
    fn the_papers_ecu_stays_active_to_the_end_without_a_floor() {
        let run = |ecu: EcuPhases| {
            let p = ControllerParams {
                pulse_amplitude_n: 5000.0,
                ecu,
                ..Default::default()
            };
            let mut e =
                Ecu::new(ControllerKind::Pulse, &p, &DrivelineParams::default(), 2).unwrap();
            let mut modes = Vec::new();
            let mut lowest = f64::INFINITY;
            for k in 0..600 {
                let t = k as f64 * 0.01;
                let mut inp = at(t, t, 0.0);
                inp.engine_torque_demand_nm = 10.0 + 80.0 * ((t - 0.5) / 0.1).clamp(0.0, 1.0);
                let out = e.step(&inp);
                modes.push(out.mode);
                lowest = lowest.min(out.clamp_force_cmd_n);
            }
            (modes, lowest)
        };
        let (modes, lowest) = run(EcuPhases::Paper);
        let first = modes.iter().position(|m| *m == EcuMode::Active).unwrap();
        assert!(modes[first..].iter().all(|m| *m == EcuMode::Active));
        assert_eq!(lowest, 0.0, "the paper has no clamp-force floor");
        let (modes, lowest) = run(EcuPhases::Rig);
        assert!(
            modes.contains(&EcuMode::HandBack),
            "the rig's ECU hands back"
        );
        assert_eq!(lowest, 500.0, "the rig's floor");
    }

    #[test]
    fn eq36_holds_the_torque_magnitude_in_overrun() {
        let e = ecu();
        assert_eq!(e.clamp_for_torque(-60.0), e.clamp_for_torque(60.0));
        assert!(e.clamp_for_torque(60.0) > 1000.0);
    }

    #[test]
    fn variants_name_real_options() {
        for v in VARIANTS {
            let (kind, sets) = resolve_controller(v.name).unwrap();
            assert_eq!(kind, v.kind);
            let fields = serde_json::to_value(ControllerParams::default()).unwrap();
            for (key, _) in sets {
                assert!(
                    fields.get(key).is_some(),
                    "{}: unknown option {key}",
                    v.name
                );
            }
        }
        assert!(resolve_controller("nope").is_none());
    }
}
