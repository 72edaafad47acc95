//! The ECU around the laws: sensing on the samples' own stamps, the eq. 41
//! desired acceleration, tip-in/out detection (§3.1), the mode machine
//! (activation window, hand-back, `controller.ecu`), and eq. 36 with the
//! clamp-force limits. The law itself (`crate::laws`) only decides the
//! command while active.

use crate::calibration::Calibration;
use crate::inputs::EcuInputs;
use crate::laws::{Actuation, ControllerKind, Law, LawOutput, Step};
use crate::params::{ControllerParams, EcuPhases};
use crate::shaper::ZvShaper;
use driveline::params::DrivelineParams;
use hil_core::error::FieldError;

/// A sample whose stamp is more than this many ECU periods after the last
/// one restarts the estimators instead of being differentiated (after a
/// sensor outage or a restarted ECU, the old sample says nothing about now).
pub const MAX_SAMPLE_GAP_PERIODS: f64 = 5.0;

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

/// The last sensor sample the estimators used.
#[derive(Debug, Clone, Copy)]
struct LastSample {
    time_s: f64,
    /// Undriven-wheel speed as wheel angular speed [rad/s].
    wheel_equiv_speed_rad_s: f64,
    demand_nm: f64,
    engine_torque_nm: f64,
}

/// What the ECU makes of one step's demand: eq. 41 and what follows from
/// it (the law's view of the step, less the shaper and the clock).
#[derive(Debug, Clone, Copy)]
struct Targets {
    /// T_t, the road load at the wheels (eq. 28) [Nm].
    load_torque_nm: f64,
    /// T_f of eq. 41: the engine torque for the demand [Nm].
    engine_torque_nm: f64,
    /// Eq. 41: the desired wheel acceleration [rad/s²].
    desired_wheel_accel_rad_s2: f64,
    /// Desired − measured wheel acceleration [rad/s²].
    error_rad_s2: f64,
    /// Eq. 44: the clutch torque for the desired acceleration [Nm].
    predicted_torque_nm: f64,
}

impl Targets {
    /// The law's view of the step: these targets, the inputs, the measured
    /// acceleration [rad/s²], the time since activation [s] and the shaper.
    fn step<'a>(
        &self,
        inputs: &'a EcuInputs,
        shaper: &'a ZvShaper,
        active_for_s: f64,
        wheel_accel_rad_s2: f64,
    ) -> Step<'a> {
        Step {
            inputs,
            active_for_s,
            wheel_accel_rad_s2,
            desired_wheel_accel_rad_s2: self.desired_wheel_accel_rad_s2,
            error_rad_s2: self.error_rad_s2,
            predicted_torque_nm: self.predicted_torque_nm,
            engine_torque_nm: self.engine_torque_nm,
            load_torque_nm: self.load_torque_nm,
            shaper,
        }
    }
}

/// The ECU: the shared logic + one law.
#[derive(Debug)]
pub struct Ecu {
    kind: ControllerKind,
    /// Built once in [`Ecu::new`]; stepped without allocating.
    law: Box<dyn Law>,
    p: ControllerParams,
    cal: Calibration,
    shaper: ZvShaper,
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
    cmd: Actuation,
}

impl Ecu {
    /// Calibrate from the driveline parameters (gear fixed for the run) and
    /// build the law.
    pub fn new(
        kind: ControllerKind,
        p: &ControllerParams,
        plant: &DrivelineParams,
        gear: u32,
    ) -> Result<Self, FieldError> {
        let cal = Calibration::new(p, plant, gear)?;
        let shaper = ZvShaper::new(p, cal.shuffle_wd_rad_s, cal.shuffle_zeta)?;
        let law = (kind.registered().build)(&cal, p)?;
        Ok(Ecu {
            kind,
            law,
            p: p.clone(),
            cmd: Actuation {
                clamp_force_n: cal.nominal_n,
                clutch_torque_limit_nm: 0.0,
            },
            cal,
            shaper,
            last: None,
            wheel_accel: 0.0,
            demand_rate: 0.0,
            repeated_samples: 0,
            late_samples: 0,
            mode: EcuMode::Idle,
            t0: 0.0,
            handback_since: 0.0,
            settled_since: None,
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
    pub fn calibration(&self) -> &Calibration {
        &self.cal
    }
    /// Nominal clamp force N_0 [N]: what the ECU commands while it has no
    /// sensor data yet (a heartbeat that keeps the actuator's watchdog fed).
    pub fn nominal_clamp_force_n(&self) -> f64 {
        self.cal.nominal_n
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
        let period_s = self.cal.period_s;
        if dt <= 1e-9 {
            // The same sample again (or an older one): nothing new to
            // differentiate. Hold the estimates; no demand rate.
            self.repeated_samples += 1;
            self.demand_rate = 0.0;
            return Some(prev);
        }
        if dt > MAX_SAMPLE_GAP_PERIODS * period_s {
            self.late_samples += 1;
            self.demand_rate = 0.0;
            self.last = Some(now);
            return Some(prev);
        }
        if dt > 1.5 * period_s {
            self.late_samples += 1;
        }
        self.wheel_accel = (now.wheel_equiv_speed_rad_s - prev.wheel_equiv_speed_rad_s) / dt;
        self.demand_rate = (now.demand_nm - prev.demand_nm) / dt;
        self.last = Some(now);
        Some(prev)
    }

    /// One ECU step. Allocation-free.
    pub fn step(&mut self, inp: &EcuInputs) -> EcuOutput {
        let t = inp.ecu_time_s;
        let prev = self.sense(inp);
        // Demand history for the shaper (one entry per ECU step).
        self.shaper.push(inp.engine_torque_demand_nm);
        let targets = self.targets(inp);
        let activated = self.detect_transient(t, inp, prev);
        let active_for = t - self.t0;
        if activated {
            let step = targets.step(inp, &self.shaper, active_for, self.wheel_accel);
            self.law.activate(&self.cal, &step, &mut self.cmd);
        }
        // The paper's ECU stays active to the end: no window, no hand-back.
        if self.mode == EcuMode::Active && self.p.ecu == EcuPhases::Rig {
            self.end_transient(t, active_for, &targets);
        }
        let report = match self.mode {
            EcuMode::Idle => {
                self.hold_nominal(targets.load_torque_nm);
                LawOutput::default()
            }
            EcuMode::HandBack | EcuMode::HandBackTimeout => {
                self.hand_back(t, inp, targets.predicted_torque_nm);
                LawOutput::default()
            }
            EcuMode::Active => {
                let step = targets.step(inp, &self.shaper, active_for, self.wheel_accel);
                self.law.act(&self.cal, &step, &mut self.cmd)
            }
        };
        self.output(&targets, report)
    }

    /// Eq. 41's desired wheel acceleration for this step's demand, and
    /// what follows from it (the error, eq. 44's clutch torque).
    fn targets(&self, inp: &EcuInputs) -> Targets {
        let cal = &self.cal;
        let load = cal.load_torque(inp);
        // Eq. 41 [rad/s²] on the torque the engine will deliver for the demand.
        let engine_torque =
            cal.engine_torque_for_eq41(inp.engine_torque_demand_nm, inp.engine_speed_rad_s);
        let desired_wheel_accel = cal.gain_engine * engine_torque + cal.gain_load * load;
        Targets {
            load_torque_nm: load,
            engine_torque_nm: engine_torque,
            desired_wheel_accel_rad_s2: desired_wheel_accel,
            error_rad_s2: desired_wheel_accel - self.wheel_accel,
            predicted_torque_nm: cal.clutch_torque_for(desired_wheel_accel, load),
        }
    }

    /// Tip-in / tip-out detection (§3.1): a fast enough demand change
    /// activates a law that wants it, unless already active. Returns
    /// whether it did.
    fn detect_transient(&mut self, t: f64, inp: &EcuInputs, prev: Option<LastSample>) -> bool {
        let activated = self.law.activates()
            && self.demand_rate.abs() > self.p.detect_rate_nm_per_s
            && self.mode != EcuMode::Active;
        if activated {
            self.mode = EcuMode::Active;
            self.t0 = t;
            self.settled_since = None;
            // Start from the torque the clutch transmits now: the engine
            // torque before the change, less what accelerates the flywheel.
            let before = prev.map_or(inp.engine_torque_nm, |s| s.engine_torque_nm);
            let engine_share = self.cal.engine_inertia * self.cal.ratio * self.wheel_accel;
            self.cmd.clutch_torque_limit_nm = before - engine_share;
        }
        activated
    }

    /// End of transient (the rig's ECU): settled for long enough, or
    /// timed out, the law hands back.
    fn end_transient(&mut self, t: f64, active_for: f64, targets: &Targets) {
        let wheel_radius = self.cal.wheel_radius_m;
        let band = (self.p.settle_band * (targets.desired_wheel_accel_rad_s2 * wheel_radius).abs())
            .max(0.05);
        if (targets.error_rad_s2 * wheel_radius).abs() < band {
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

    /// Idle: the nominal clamp force N_0, the clutch torque limit following
    /// the measured acceleration under the road load `load` [Nm].
    fn hold_nominal(&mut self, load: f64) {
        self.cmd.clamp_force_n = self.cal.nominal_n;
        self.cmd.clutch_torque_limit_nm = self.cal.clutch_torque_for(self.wheel_accel, load);
    }

    /// Hand-back: the clamp force ramps back to N_0, closing the slip
    /// first (unless that timed out); idle again once at N_0.
    /// `predicted_torque` is eq. 44's clutch torque [Nm].
    fn hand_back(&mut self, t: f64, inp: &EcuInputs, predicted_torque: f64) {
        let cal = &self.cal;
        let nominal = cal.nominal_n;
        let slip = inp.engine_speed_rad_s - cal.ratio * inp.wheel_speed_rad_s;
        let ramped =
            (self.cmd.clamp_force_n + self.p.handback_rate_n_per_s * cal.period_s).min(nominal);
        let slipping = slip.abs() > self.p.handback_slip_rad_s;
        if self.mode == EcuMode::HandBack
            && slipping
            && t - self.handback_since > self.p.handback_timeout_s
        {
            self.mode = EcuMode::HandBackTimeout;
        }
        self.cmd.clamp_force_n = if self.mode == EcuMode::HandBack && slipping {
            // Close the slip first: feedback on the slip itself,
            // the clamp force rising no faster than the ramp.
            let closing = predicted_torque.abs()
                + self.p.handback_margin_nm
                + self.p.handback_slip_gain_nm_per_rad_s * slip.abs();
            cal.clamp_for_torque(closing).min(ramped)
        } else {
            ramped
        };
        if self.cmd.clamp_force_n >= nominal {
            self.mode = EcuMode::Idle;
        }
    }

    /// This step's output: the command, the accelerations at the wheel
    /// radius, what the law reported, the mode and the sample counts.
    fn output(&self, targets: &Targets, report: LawOutput) -> EcuOutput {
        let wheel_radius = self.cal.wheel_radius_m;
        EcuOutput {
            clamp_force_cmd_n: self.cmd.clamp_force_n,
            engine_torque_limit_nm: report.engine_torque_limit_nm,
            desired_accel_mps2: targets.desired_wheel_accel_rad_s2 * wheel_radius,
            measured_accel_mps2: self.wheel_accel * wheel_radius,
            gain: report.gain,
            clutch_torque_limit_nm: self.cmd.clutch_torque_limit_nm,
            mode: self.mode,
            repeated_samples: self.repeated_samples,
            late_samples: self.late_samples,
        }
    }

    /// Shaper parameters (for reporting): delay [ECU steps], first impulse.
    pub fn shaper(&self) -> (usize, f64) {
        (self.shaper.delay_samples(), self.shaper.a1())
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
        assert_eq!(e.cal.clamp_for_torque(-60.0), e.cal.clamp_for_torque(60.0));
        assert!(e.cal.clamp_for_torque(60.0) > 1000.0);
    }
}
