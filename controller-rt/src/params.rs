//! The ECU's parameters (`[controller]` of a scenario): every value the
//! paper leaves open with how it was chosen, every deviation an option.

use hil_core::error::FieldError;
use serde::{Deserialize, Serialize};

/// Default ECU sample time [ms] (paper §3.7: the VW ECU runs at 0.01 s).
pub use hil_core::run_file::DEFAULT_ECU_PERIOD_MS;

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
