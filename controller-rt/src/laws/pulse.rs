//! `pulse`, eq. 43: N = N_ave + N′ sin(ω(t − t_0)), N_ave the eq. 36 force
//! for the desired acceleration, ω the simplified model's damped shuffle
//! frequency unless `pulse_freq_hz` sets one.

use super::{Actuation, Law, LawOutput, Registered, Step};
use crate::calibration::Calibration;
use crate::params::ControllerParams;
use std::f64::consts::PI;

pub const LAW: Registered = Registered {
    name: "pulse",
    describe: "eq. 43: N_ave + N' sin(w (t - t0))",
    build: |cal, p| Ok(Box::new(Pulse::new(cal, p))),
};

#[derive(Debug)]
pub struct Pulse {
    amplitude_n: f64,
    /// ω [rad/s].
    omega_rad_s: f64,
    /// Pulse periods after t_0, then N_ave; 0 = for the whole active phase.
    periods: f64,
}

impl Pulse {
    pub fn new(cal: &Calibration, p: &ControllerParams) -> Self {
        Pulse {
            amplitude_n: p.pulse_amplitude_n,
            omega_rad_s: if p.pulse_freq_hz > 0.0 {
                p.pulse_freq_hz * 2.0 * PI
            } else {
                cal.shuffle_wd_rad_s
            },
            periods: p.pulse_periods,
        }
    }
}

impl Law for Pulse {
    fn act(&mut self, cal: &Calibration, s: &Step, cmd: &mut Actuation) -> LawOutput {
        let f = self.omega_rad_s;
        let pulsing = self.periods == 0.0 || f * s.active_for_s < 2.0 * PI * self.periods;
        let pulse = if pulsing {
            self.amplitude_n * (f * s.active_for_s).sin()
        } else {
            0.0
        };
        let (force_lo, force_hi) = cal.force_limits();
        cmd.clamp_force_n =
            (cal.clamp_for_torque(s.predicted_torque_nm) + pulse).clamp(force_lo, force_hi);
        cmd.clutch_torque_limit_nm = cmd.clamp_force_n * cal.torque_per_n;
        LawOutput::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::laws::testing::{calibration, step};

    #[test]
    fn n_ave_plus_n_prime_sine_at_the_given_frequency() {
        let p = ControllerParams {
            pulse_freq_hz: 2.0,
            ..Default::default()
        };
        let (cal, shaper) = calibration(&p);
        let mut law = Pulse::new(&cal, &p);
        let n_ave = 50.0 / cal.torque_per_n;
        let mut cmd = Actuation::default();
        // A quarter period (0.125 s at 2 Hz): the crest, N_ave + 300 N.
        law.act(&cal, &step(&shaper, 0.125, 0.0, 50.0), &mut cmd);
        assert!((cmd.clamp_force_n - (n_ave + 300.0)).abs() < 1e-9);
        assert_eq!(cmd.clutch_torque_limit_nm, cmd.clamp_force_n * cal.torque_per_n);
        // Three quarters: the trough; and at t_0 itself N_ave.
        law.act(&cal, &step(&shaper, 0.375, 0.0, 50.0), &mut cmd);
        assert!((cmd.clamp_force_n - (n_ave - 300.0)).abs() < 1e-9);
        law.act(&cal, &step(&shaper, 0.0, 0.0, 50.0), &mut cmd);
        assert_eq!(cmd.clamp_force_n, n_ave);
    }

    #[test]
    fn by_default_it_pulses_at_the_shuffle_mode_for_the_whole_phase() {
        let p = ControllerParams::default();
        let (cal, shaper) = calibration(&p);
        let mut law = Pulse::new(&cal, &p);
        assert_eq!(law.omega_rad_s, cal.shuffle_wd_rad_s);
        // 10.25 periods in: still the crest.
        let t = 10.25 * 2.0 * PI / cal.shuffle_wd_rad_s;
        let mut cmd = Actuation::default();
        law.act(&cal, &step(&shaper, t, 0.0, 50.0), &mut cmd);
        assert!((cmd.clamp_force_n - (50.0 / cal.torque_per_n + 300.0)).abs() < 1e-6);
    }

    #[test]
    fn with_pulse_periods_it_holds_n_ave_after_them() {
        let p = ControllerParams {
            pulse_freq_hz: 2.0,
            pulse_periods: 1.0,
            ..Default::default()
        };
        let (cal, shaper) = calibration(&p);
        let mut law = Pulse::new(&cal, &p);
        let mut cmd = Actuation::default();
        law.act(&cal, &step(&shaper, 1.125, 0.0, 50.0), &mut cmd);
        assert_eq!(cmd.clamp_force_n, 50.0 / cal.torque_per_n);
    }
}
