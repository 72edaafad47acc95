//! The controllers and the shared ECU logic around them.

use plant_rt::params::{DrivelineParams, Switch};
use plant_rt::SimplifiedModel;
use serde::{Deserialize, Serialize};

/// ECU sample time (paper §3.7: the VW ECU runs at 0.01 s).
pub const ECU_PERIOD_S: f64 = 0.01;

/// The only signals the ECU sees. Built from the bus's `Sensors` message.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EcuInputs {
    /// ECU time of this sample [s].
    pub time_s: f64,
    pub engine_speed_rad_s: f64,
    pub wheel_speed_rad_s: f64,
    /// Vehicle speed from the undriven wheels [m/s].
    pub vehicle_speed_mps: f64,
    /// Driver's torque demand (pedal map) [Nm].
    pub engine_torque_demand_nm: f64,
    /// Delivered engine torque (engine ECU) [Nm].
    pub engine_torque_nm: f64,
    pub road_gradient_rad: f64,
}

impl From<&hil_bus::msg::Sensors> for EcuInputs {
    fn from(s: &hil_bus::msg::Sensors) -> Self {
        EcuInputs {
            time_s: s.header.sim_time_ns as f64 * 1e-9,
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
            ControllerKind::RuleBased => "eq. 42: N -/+ 10 N per 10 ms inside a band around the eq. 36 force",
            ControllerKind::Pulse => "eq. 43: N_ave + N' sin(w (t - t0))",
            ControllerKind::Linear => "I-type on the acceleration error, K = 600 (fig. 17-18)",
            ControllerKind::GainScheduled => "eq. 51: K = 600, then 600 + 600 (t - 0.3) (default)",
            ControllerKind::InputShaping => "model-based: ZV-shaped clutch torque limit at the shuffle mode + I trim",
            ControllerKind::EngineShaping => "engine-side baseline: ZV-shaped engine torque, clutch clamped",
        }
    }
}

/// Controller parameters (`[controller]` in a scenario). Every value the
/// paper leaves open is documented with how it was chosen.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerParams {
    /// I-type gain K [Nm per rad/s² per s] (paper: 600).
    pub gain: f64,
    /// Gain-schedule: hold `gain` for this long after activation [s] (eq. 51: 0.3).
    pub schedule_hold_s: f64,
    /// Gain-schedule: slope after the hold [per s] (eq. 51: 600).
    pub schedule_slope_per_s: f64,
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
    /// needs [Nm]: the engine is pulled down gently (≈ 0.2 s for 10 rad/s)
    /// instead of the clutch grabbing at lock-up (a second shunt).
    pub handback_margin_nm: f64,
    /// Rule-based: step per sample [N] (eq. 42: 10).
    pub rule_step_n: f64,
    /// Rule-based: half-width of the band around the eq. 36 force [N].
    pub rule_band_n: f64,
    /// Pulse: amplitude N′ [N].
    pub pulse_amplitude_n: f64,
    /// Pulse: frequency [Hz]; 0 = the shuffle frequency of the simplified model.
    pub pulse_freq_hz: f64,
    /// Pulse: how many pulse periods after t_0 (then N = N_ave until the
    /// hand-back). Chosen: one period — the pulse cancels the first shuffle
    /// swing; pulsing on keeps the clutch slipping and only adds wear.
    pub pulse_periods: f64,
    /// Lowest clamp force any controller commands [N] (keeps the clutch
    /// from opening fully).
    pub min_clamp_force_n: f64,
    /// Input shaping: I-trim gain [Nm per rad/s² per s].
    pub shaping_trim_gain: f64,
}

impl Default for ControllerParams {
    fn default() -> Self {
        ControllerParams {
            gain: 600.0,
            schedule_hold_s: 0.3,
            schedule_slope_per_s: 600.0,
            detect_rate_nm_per_s: 200.0,
            min_active_s: 0.4,
            max_active_s: 2.5,
            settle_band: 0.05,
            settle_hold_s: 0.3,
            handback_rate_n_per_s: 2000.0,
            handback_slip_rad_s: 3.0,
            handback_margin_nm: 8.0,
            rule_step_n: 10.0,
            rule_band_n: 300.0,
            pulse_amplitude_n: 300.0,
            pulse_freq_hz: 0.0,
            pulse_periods: 1.0,
            min_clamp_force_n: 500.0,
            shaping_trim_gain: 200.0,
        }
    }
}

impl ControllerParams {
    /// Reject impossible values, naming the key (`controller.<field>`).
    pub fn validate(&self) -> Result<(), String> {
        let fields: [(&str, f64, bool); 18] = [
            ("gain", self.gain, false),
            ("schedule_hold_s", self.schedule_hold_s, true),
            ("schedule_slope_per_s", self.schedule_slope_per_s, true),
            ("detect_rate_nm_per_s", self.detect_rate_nm_per_s, false),
            ("min_active_s", self.min_active_s, true),
            ("max_active_s", self.max_active_s, false),
            ("settle_band", self.settle_band, false),
            ("settle_hold_s", self.settle_hold_s, true),
            ("handback_rate_n_per_s", self.handback_rate_n_per_s, false),
            ("handback_slip_rad_s", self.handback_slip_rad_s, false),
            ("handback_margin_nm", self.handback_margin_nm, true),
            ("rule_step_n", self.rule_step_n, false),
            ("rule_band_n", self.rule_band_n, true),
            ("pulse_amplitude_n", self.pulse_amplitude_n, true),
            ("pulse_freq_hz", self.pulse_freq_hz, true),
            ("pulse_periods", self.pulse_periods, true),
            ("min_clamp_force_n", self.min_clamp_force_n, true),
            ("shaping_trim_gain", self.shaping_trim_gain, true),
        ];
        for (k, v, zero_ok) in fields {
            let ok = v.is_finite() && if zero_ok { v >= 0.0 } else { v > 0.0 };
            if !ok {
                let want = if zero_ok { ">= 0" } else { "> 0" };
                return Err(format!("controller.{k}: must be a finite number {want}, got {v}"));
            }
        }
        if self.max_active_s < self.min_active_s {
            return Err(format!("controller.max_active_s: must be >= min_active_s ({}), got {}", self.min_active_s, self.max_active_s));
        }
        Ok(())
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum EcuMode {
    #[default]
    Idle = 0,
    Active = 1,
    HandBack = 2,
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
}

/// Calibration the ECU derives from the parameters once, at start.
#[derive(Debug, Clone, Copy)]
struct Calibration {
    ratio: f64,
    wheel_radius_m: f64,
    /// I_c = 2 I_w + m r² [kg·m²].
    lumped_inertia: f64,
    engine_inertia: f64,
    /// Eq. 39 / 40 [rad/s² per Nm].
    gain_engine: f64,
    gain_load: f64,
    /// Eq. 36 denominator μ_stick·r_c·faces [m].
    torque_per_n: f64,
    nominal_n: f64,
    /// Road-load model for T_t (eq. 28).
    mass: f64,
    gravity: f64,
    rolling: f64,
    drag: f64,
    resistance: bool,
    /// Shuffle mode of the simplified model.
    shuffle_wd_rad_s: f64,
}

/// The ECU: shared logic + one controller.
#[derive(Debug, Clone)]
pub struct Ecu {
    kind: ControllerKind,
    p: ControllerParams,
    cal: Calibration,
    // Sensor history.
    prev_wheel_speed: Option<f64>,
    prev_demand: Option<f64>,
    wheel_accel: f64,
    // Transient state.
    mode: EcuMode,
    t0: f64,
    settled_since: Option<f64>,
    torque_limit: f64,
    /// Integrated (I-type) part on top of the feed-forward [Nm].
    trim_nm: f64,
    clamp_n: f64,
    /// Demand at activation and the new demand (for shaping).
    demand_before: f64,
    /// Ring buffer of demand samples for the shaper delay (fixed size).
    demand_hist: [f64; 64],
    hist_len: usize,
    hist_head: usize,
    hist_filled: u8,
    shaper_delay_samples: usize,
    shaper_a1: f64,
}

impl Ecu {
    /// Calibrate from the driveline parameters (gear fixed for the run).
    pub fn new(kind: ControllerKind, p: &ControllerParams, plant: &DrivelineParams, gear: u32) -> Result<Self, String> {
        p.validate()?;
        let model = SimplifiedModel::new(plant, gear).map_err(|e| e.to_string())?;
        let (wn, zeta) = model.shuffle_mode();
        let wd = wn * (1.0 - zeta * zeta).max(1e-6).sqrt();
        let cal = Calibration {
            ratio: model.ratio,
            wheel_radius_m: plant.wheel.radius_m,
            lumped_inertia: model.lumped_inertia_kg_m2,
            engine_inertia: plant.engine.flywheel_inertia_kg_m2,
            gain_engine: model.dc_gain_engine(),
            gain_load: model.dc_gain_load(),
            // Eq. 36 with the stiction coefficient: the clutch breaks away
            // exactly when the transmitted torque exceeds the limit (and then
            // slides at μ(v) ≈ μ_stick at the small slip speeds involved).
            torque_per_n: plant.clutch.mu_stick * plant.clutch_torque_per_mu_n(),
            nominal_n: plant.clutch.nominal_clamp_force_n,
            mass: plant.vehicle.mass_kg,
            gravity: plant.vehicle.gravity_mps2,
            rolling: plant.vehicle.rolling_resistance,
            drag: 0.5 * plant.vehicle.air_density_kg_m3 * plant.vehicle.drag_coefficient * plant.vehicle.frontal_area_m2,
            resistance: plant.model.resistance == Switch::On,
            shuffle_wd_rad_s: wd,
        };
        // ZV shaper: impulses A1 at 0 and A2 = 1 − A1 at half the damped period.
        let k = (-zeta * std::f64::consts::PI / (1.0 - zeta * zeta).sqrt()).exp();
        let half_period = std::f64::consts::PI / wd;
        let delay = (half_period / ECU_PERIOD_S).round() as usize;
        if delay >= 64 {
            return Err(format!("shuffle half period {half_period:.3} s too long for the shaper buffer"));
        }
        Ok(Ecu {
            kind,
            p: p.clone(),
            cal,
            prev_wheel_speed: None,
            prev_demand: None,
            wheel_accel: 0.0,
            mode: EcuMode::Idle,
            t0: 0.0,
            settled_since: None,
            torque_limit: 0.0,
            trim_nm: 0.0,
            clamp_n: cal.nominal_n,
            demand_before: 0.0,
            demand_hist: [0.0; 64],
            hist_len: delay + 1,
            hist_head: 0,
            hist_filled: 0,
            shaper_delay_samples: delay,
            shaper_a1: 1.0 / (1.0 + k),
        })
    }

    pub fn kind(&self) -> ControllerKind { self.kind }
    pub fn mode(&self) -> EcuMode { self.mode }
    /// Nominal clamp force N_0 [N]: what the ECU commands while it has no
    /// sensor data yet (a heartbeat that keeps the actuator's watchdog fed).
    pub fn nominal_clamp_force_n(&self) -> f64 { self.cal.nominal_n }

    /// Load torque at the wheels T_t (eq. 28) from the wheel speed and gradient.
    fn load_torque(&self, inp: &EcuInputs) -> f64 {
        if !self.cal.resistance {
            return 0.0;
        }
        let c = &self.cal;
        let v = inp.vehicle_speed_mps;
        let f = c.rolling * c.mass * c.gravity * inp.road_gradient_rad.cos() * if v > 0.05 { 1.0 } else { v / 0.05 }
            + c.drag * v * v.abs()
            + c.mass * c.gravity * inp.road_gradient_rad.sin();
        f * c.wheel_radius_m
    }

    /// Clutch torque the driveline needs to follow wheel acceleration `wheel_accel`
    /// (eq. 44, plus the engine side's share of a locked chain) [Nm].
    fn clutch_torque_for(&self, wheel_accel: f64, load: f64) -> f64 {
        (self.cal.lumped_inertia * wheel_accel + load) / self.cal.ratio
    }

    /// Slip torque at the nominal clamp force [Nm].
    fn max_torque(&self) -> f64 {
        self.cal.nominal_n * self.cal.torque_per_n
    }

    /// Eq. 36: clamp force for a clutch-torque limit (torque ≥ 0 for traction).
    fn clamp_for_torque(&self, torque_nm: f64) -> f64 {
        (torque_nm.max(0.0) / self.cal.torque_per_n).clamp(self.p.min_clamp_force_n.min(self.cal.nominal_n), self.cal.nominal_n)
    }

    /// ZV-shaped torque demand (needs the demand history).
    fn shaped_demand(&self, demand_now: f64) -> f64 {
        let delayed = self.demand_hist[(self.hist_head + 1) % self.hist_len];
        self.shaper_a1 * demand_now + (1.0 - self.shaper_a1) * delayed
    }

    /// One 100 Hz step. Allocation-free.
    pub fn step(&mut self, inp: &EcuInputs) -> EcuOutput {
        let c = self.cal;
        let t = inp.time_s;
        let demand = inp.engine_torque_demand_nm;
        // Car acceleration (the paper's feedback, §3.6) from the undriven
        // wheels' speed sensors, expressed as wheel angular acceleration
        // (backward difference of 10 ms mean speeds). The driven wheel's
        // speed carries the driveshaft/tire modes and aliases at 100 Hz.
        let wheel_equiv_speed = inp.vehicle_speed_mps / c.wheel_radius_m;
        if let Some(prev) = self.prev_wheel_speed {
            self.wheel_accel = (wheel_equiv_speed - prev) / ECU_PERIOD_S;
        }
        self.prev_wheel_speed = Some(wheel_equiv_speed);
        let demand_rate = self.prev_demand.map_or(0.0, |d| (demand - d) / ECU_PERIOD_S);
        let demand_before = self.prev_demand.unwrap_or(demand);
        self.prev_demand = Some(demand);
        // Demand history for the shaper; the first sample fills it so the
        // shaper starts in steady state.
        if demand_rate == 0.0 && self.hist_filled == 0 {
            self.demand_hist[..self.hist_len].fill(demand);
        }
        self.hist_filled = 1;
        self.demand_hist[self.hist_head] = demand;
        self.hist_head = (self.hist_head + 1) % self.hist_len;

        let load = self.load_torque(inp);
        // Eq. 41 on the demand (what the driver asks for) [rad/s²].
        let desired_wheel_accel = c.gain_engine * demand + c.gain_load * load;
        let error = desired_wheel_accel - self.wheel_accel;

        // Tip-in / tip-out detection (§3.1).
        if self.kind != ControllerKind::None && demand_rate.abs() > self.p.detect_rate_nm_per_s && self.mode != EcuMode::Active {
            self.mode = EcuMode::Active;
            self.t0 = t;
            self.settled_since = None;
            self.demand_before = demand_before;
            self.trim_nm = 0.0;
            // Start from the torque the clutch transmits now: the engine
            // torque before the change, less what accelerates the flywheel.
            let engine_share = c.engine_inertia * c.ratio * self.wheel_accel;
            self.torque_limit = demand_before - engine_share;
            if self.kind == ControllerKind::RuleBased {
                let need = self.clutch_torque_for(desired_wheel_accel, load);
                self.clamp_n = self.clamp_for_torque(need) + self.p.rule_band_n;
            }
        }

        let mut gain = 0.0;
        let mut engine_limit = None;
        let active_for = t - self.t0;
        if self.mode == EcuMode::Active {
            // End of transient: settled for long enough, or timed out.
            let band = (self.p.settle_band * (desired_wheel_accel * c.wheel_radius_m).abs()).max(0.05);
            if (error * c.wheel_radius_m).abs() < band {
                self.settled_since.get_or_insert(t);
            } else {
                self.settled_since = None;
            }
            let settled = self.settled_since.is_some_and(|s| t - s >= self.p.settle_hold_s);
            if active_for >= self.p.max_active_s || (active_for >= self.p.min_active_s && settled) {
                self.mode = EcuMode::HandBack;
            }
        }
        match self.mode {
            EcuMode::Idle => {
                self.clamp_n = c.nominal_n;
                self.torque_limit = self.clutch_torque_for(self.wheel_accel, load);
            }
            EcuMode::HandBack => {
                let slip = inp.engine_speed_rad_s - c.ratio * inp.wheel_speed_rad_s;
                let ramped = (self.clamp_n + self.p.handback_rate_n_per_s * ECU_PERIOD_S).min(c.nominal_n);
                self.clamp_n = if slip.abs() > self.p.handback_slip_rad_s {
                    let closing = self.clutch_torque_for(desired_wheel_accel, load) + self.p.handback_margin_nm;
                    self.clamp_for_torque(closing).min(ramped)
                } else {
                    ramped
                };
                if self.clamp_n >= c.nominal_n {
                    self.mode = EcuMode::Idle;
                }
            }
            EcuMode::Active => match self.kind {
                ControllerKind::None => {}
                ControllerKind::RuleBased => {
                    let need = self.clutch_torque_for(desired_wheel_accel, load);
                    let centre = self.clamp_for_torque(need);
                    let step = if error < 0.0 { -self.p.rule_step_n } else { self.p.rule_step_n };
                    self.clamp_n = (self.clamp_n + step).clamp(centre - self.p.rule_band_n, centre + self.p.rule_band_n);
                    self.torque_limit = self.clamp_n * c.torque_per_n;
                }
                ControllerKind::Pulse => {
                    let need = self.clutch_torque_for(desired_wheel_accel, load);
                    let f = if self.p.pulse_freq_hz > 0.0 { self.p.pulse_freq_hz * 2.0 * std::f64::consts::PI } else { c.shuffle_wd_rad_s };
                    let pulsing = f * active_for < 2.0 * std::f64::consts::PI * self.p.pulse_periods;
                    let pulse = if pulsing { self.p.pulse_amplitude_n * (f * active_for).sin() } else { 0.0 };
                    self.clamp_n = self.clamp_for_torque(need) + pulse;
                    self.torque_limit = self.clamp_n * c.torque_per_n;
                }
                ControllerKind::Linear | ControllerKind::GainScheduled => {
                    gain = self.p.gain;
                    if self.kind == ControllerKind::GainScheduled && active_for > self.p.schedule_hold_s {
                        gain += self.p.schedule_slope_per_s * (active_for - self.p.schedule_hold_s);
                    }
                    // I-type (fig. 17): the clutch-torque limit integrates
                    // K·(u − y) from the torque transmitted at activation,
                    // capped by the predictive maximum of §3.1–3.2: the clutch
                    // torque that gives the desired acceleration (eq. 41 into
                    // eq. 44). The cap is also the anti-windup.
                    // With the gain schedule (eq. 51) the cap grows with
                    // K(t)/K(0): once the shunt is past, the clutch gets the
                    // authority to close the slip sooner, which is where the
                    // paper's wear reduction comes from.
                    let authority = gain / self.p.gain;
                    let cap = (authority * self.clutch_torque_for(desired_wheel_accel, load)).clamp(0.0, self.max_torque());
                    self.torque_limit = (self.torque_limit + gain * error * ECU_PERIOD_S).clamp(0.0, cap);
                    self.clamp_n = self.clamp_for_torque(self.torque_limit);
                }
                ControllerKind::InputShaping => {
                    gain = self.p.shaping_trim_gain;
                    // The clutch passes the torque that gives the acceleration
                    // of the ZV-shaped demand (two steps half a shuffle period
                    // apart cancel the mode), plus a small I-trim.
                    let shaped = self.shaped_demand(demand);
                    let shaped_accel = c.gain_engine * shaped + c.gain_load * load;
                    let feed_forward = self.clutch_torque_for(shaped_accel, load);
                    self.trim_nm = (self.trim_nm + gain * error * ECU_PERIOD_S).clamp(-0.2 * self.max_torque(), 0.2 * self.max_torque());
                    self.torque_limit = (feed_forward + self.trim_nm).clamp(0.0, self.max_torque());
                    self.clamp_n = self.clamp_for_torque(self.torque_limit);
                }
                ControllerKind::EngineShaping => {
                    self.clamp_n = c.nominal_n;
                    engine_limit = Some(self.shaped_demand(demand));
                }
            },
        }
        if self.kind == ControllerKind::None {
            self.clamp_n = c.nominal_n;
        }
        EcuOutput {
            clamp_force_cmd_n: self.clamp_n,
            engine_torque_limit_nm: engine_limit,
            desired_accel_mps2: desired_wheel_accel * c.wheel_radius_m,
            measured_accel_mps2: self.wheel_accel * c.wheel_radius_m,
            gain,
            clutch_torque_limit_nm: self.torque_limit,
            mode: self.mode,
        }
    }

    /// Shaper parameters (for reporting).
    pub fn shaper(&self) -> (usize, f64) { (self.shaper_delay_samples, self.shaper_a1) }
}
