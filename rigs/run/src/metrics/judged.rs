//! The metrics `rig paper` and the claims judge a controller on, each named
//! for what it measures (issue 19):
//!
//! - `shunt_overshoot_pct`: the shunt, i.e. the response's peak above the
//!   final acceleration while the controller acts — from the event to the
//!   start of the rig's hand-back (to the end of the run when there is
//!   none), so a lock-up bump of the hand-back is not taken for a shunt;
//! - `handback_bump_pct`: that bump, from the hand-back's start to 0.5 s
//!   after it ends;
//! - `residual_rms_mps2`: the RMS of (a − a_final) over 0.3–2 s after the
//!   event: how much oscillation is left once the first shunt is over;
//! - the shuffle frequency and damping only where the oscillation is the
//!   shuffle: within ±35 % of the locked driveline's shuffle mode (a
//!   slipping clutch decouples the engine and the driveline rings at its
//!   own, higher frequency — that is not the shuffle).

use super::{filtfilt_lowpass, Metrics, Signals, ACCEL_FILTER_HZ};

/// Window of [`Metrics::residual_rms_mps2`] after the event [s].
pub const RESIDUAL_WINDOW_S: (f64, f64) = (0.3, 2.0);
/// An oscillation is the shuffle when its frequency is within this factor
/// band of the model's shuffle mode ([`Signals::shuffle_model_hz`]).
pub const SHUFFLE_BAND: (f64, f64) = (0.65, 1.35);
/// The hand-back bump is looked for until this long after the hand-back [s].
pub const BUMP_AFTER_S: f64 = 0.5;

/// The ECU mode in force at every plant tick (the newest step at or
/// before it); empty without ECU steps.
pub(super) fn mode_per_tick(s: &Signals, n: usize) -> Vec<u32> {
    if s.ecu.is_empty() {
        return Vec::new();
    }
    let mut mode = vec![0u32; n];
    let mut j = 0;
    for (k, slot) in mode.iter_mut().enumerate() {
        while j + 1 < s.ecu.len() && s.ecu[j + 1].tick as usize <= k {
            j += 1;
        }
        if s.ecu[j].tick as usize <= k {
            *slot = s.ecu[j].mode;
        }
    }
    mode
}

/// Fill in the judged metrics (after the acceleration metrics).
pub(super) fn judged(s: &Signals, m: &mut Metrics) {
    if let (Some(f), Some(f0)) = (m.shuffle_freq_hz, s.shuffle_model_hz) {
        if !(SHUFFLE_BAND.0 * f0..=SHUFFLE_BAND.1 * f0).contains(&f) {
            m.shuffle_freq_hz = None;
            m.shuffle_damping = None;
        }
    }
    let n = s.vehicle_accel_mps2.len();
    let (Some(t_event), Some(before), Some(fin)) =
        (m.event_time_s, m.accel_before_mps2, m.accel_final_mps2)
    else {
        return;
    };
    let dt = s.dt_s;
    let event = ((t_event / dt).round() as usize).min(n.saturating_sub(1));
    if n == 0 || event + 1 >= n {
        return;
    }
    let a = filtfilt_lowpass(&s.vehicle_accel_mps2, dt, ACCEL_FILTER_HZ);
    let at = |t: f64| (((t_event + t) / dt).round() as usize).clamp(event, n);
    let (from, to) = (at(RESIDUAL_WINDOW_S.0), at(RESIDUAL_WINDOW_S.1));
    if to > from {
        let sq: f64 = a[from..to].iter().map(|v| (v - fin).powi(2)).sum();
        m.residual_rms_mps2 = Some((sq / (to - from) as f64).sqrt());
    }
    let step = fin - before;
    if step.abs() < 1e-3 {
        return;
    }
    // Peak of the normalised response (0 before, 1 final) over ticks i..j, in % above 1.
    let over = |i: usize, j: usize| {
        (i < j).then(|| {
            let peak = a[i..j]
                .iter()
                .map(|v| (v - before) / step)
                .fold(f64::MIN, f64::max);
            100.0 * (peak - 1.0).max(0.0)
        })
    };
    let mode = mode_per_tick(s, n);
    let handback = (event..mode.len()).find(|&k| matches!(mode[k], 2 | 3));
    match handback {
        Some(hb) => {
            m.shunt_overshoot_pct = over(event, hb);
            let end = (hb..n).find(|&k| mode[k] == 0).unwrap_or(n);
            m.handback_bump_pct = over(hb, (end + (BUMP_AFTER_S / dt) as usize).min(n));
        }
        None => m.shunt_overshoot_pct = over(event, n),
    }
}

#[cfg(test)]
mod tests {
    use super::super::{compute, EcuSample, Signals};

    /// 1 m/s² step at 2 s with an exponential rise, a shunt of `shunt`
    /// (fraction of the step) at 2.1 s, an optional bump at 3.5 s, and a
    /// sine of `ripple_mps2` at `ripple_hz` from 2.3 s on.
    fn response(shunt: f64, bump: Option<f64>, ripple_hz: f64, ripple_mps2: f64) -> Signals {
        let dt = 1e-3;
        let mut s = Signals {
            dt_s: dt,
            ..Default::default()
        };
        for k in 0..6000 {
            let t = k as f64 * dt;
            let te = t - 2.0;
            let mut y = if te <= 0.0 {
                0.0
            } else {
                1.0 - (-te / 0.03).exp()
            };
            y += shunt * (-((t - 2.1) / 0.03).powi(2)).exp();
            if let Some(b) = bump {
                y += b * (-((t - 3.5) / 0.05).powi(2)).exp();
            }
            let mut a = 0.5 + y;
            if t > 2.3 && t < 5.0 {
                a += ripple_mps2 * (2.0 * std::f64::consts::PI * ripple_hz * (t - 2.3)).sin();
            }
            s.vehicle_accel_mps2.push(a);
            s.engine_torque_demand_nm
                .push(if te <= 0.0 { 10.0 } else { 90.0 });
            s.clutch_work_j.push(0.0);
            s.clutch_slip_angle_rad.push(0.0);
            s.clutch_slip_speed_rad_s.push(0.0);
        }
        // ECU: active from 2 s, hand-back 3.4–3.6 s, idle after.
        for k in (0..6000).step_by(10) {
            let t = k as f64 * dt;
            let mode = if t < 2.0 {
                0
            } else if t < 3.4 {
                1
            } else if t < 3.6 {
                2
            } else {
                0
            };
            s.ecu.push(EcuSample {
                tick: k as u64,
                mode,
                ..Default::default()
            });
        }
        s
    }

    #[test]
    fn shunt_overshoot_ignores_the_hand_back_bump() {
        let m = compute(&response(0.2, Some(0.5), 1.0, 0.0));
        let shunt = m.shunt_overshoot_pct.unwrap();
        let bump = m.handback_bump_pct.unwrap();
        // The 15 Hz filter flattens the 30 ms shunt a little.
        assert!((10.0..=21.0).contains(&shunt), "shunt {shunt}");
        assert!((35.0..=51.0).contains(&bump), "bump {bump}");
        // The old first-peak figure sees the larger bump or the shunt, not both apart.
        assert!(m.accel_overshoot_pct.is_some());
        // No hand-back recorded: the whole run counts, the bump included.
        let mut s = response(0.2, Some(0.5), 1.0, 0.0);
        s.ecu.clear();
        let m = compute(&s);
        assert!(m.shunt_overshoot_pct.unwrap() > 35.0);
        assert_eq!(m.handback_bump_pct, None);
    }

    #[test]
    fn residual_rms_is_the_rms_over_its_window() {
        // A 3 Hz sine of 0.1 m/s² from 2.3 s: over 0.3–2 s after the event
        // (2.3–4.0 s, 1.7 s = 5.1 periods) the RMS is 0.1/√2 within the
        // part period and the rise's tail.
        let m = compute(&response(0.0, None, 3.0, 0.1));
        let rms = m.residual_rms_mps2.unwrap();
        assert!((rms - 0.1 / 2f64.sqrt()).abs() < 0.004, "rms {rms}");
        let still = compute(&response(0.0, None, 3.0, 0.0));
        assert!(still.residual_rms_mps2.unwrap() < 1e-3);
    }

    #[test]
    fn shuffle_frequency_is_null_when_it_is_not_the_shuffle() {
        // The known 4 Hz response of the parent tests, judged against a 4.1 Hz mode: kept.
        let mut s = super::super::tests::synthetic(4.0, 0.15);
        s.shuffle_model_hz = Some(4.1);
        let m = compute(&s);
        assert!((m.shuffle_freq_hz.unwrap() - 4.0).abs() < 0.2);
        assert!(m.shuffle_damping.is_some());
        // An 8.7 Hz ring (a slipping clutch's decoupled driveline) is not the shuffle.
        let mut s = super::super::tests::synthetic(8.7, 0.15);
        s.shuffle_model_hz = Some(4.1);
        let m = compute(&s);
        assert_eq!(m.shuffle_freq_hz, None);
        assert_eq!(m.shuffle_damping, None);
        // Without a model frequency, the 1–10 Hz band alone decides (as before).
        let m = compute(&super::super::tests::synthetic(8.7, 0.15));
        assert!((m.shuffle_freq_hz.unwrap() - 8.7).abs() < 0.5);
    }
}
