//! Drivability and wear metrics (SPEC §8) of one run, computed the same way
//! for every mode and for recordings read back from `.rrd`.
//!
//! Acceleration metrics use the vehicle longitudinal acceleration low-pass
//! filtered at 15 Hz (2nd-order Butterworth, run forward and backward, so no
//! phase lag shifts the timing metrics), like the paper's filtered
//! accelerometer data.

use serde::{Deserialize, Serialize};

/// Low-pass corner for the acceleration metrics [Hz].
pub const ACCEL_FILTER_HZ: f64 = 15.0;

/// Signals the metrics need, one sample per plant tick.
#[derive(Debug, Clone, Default)]
pub struct Signals {
    pub dt_s: f64,
    pub vehicle_accel_mps2: Vec<f64>,
    pub engine_torque_demand_nm: Vec<f64>,
    /// Cumulative clutch friction work [J].
    pub clutch_work_j: Vec<f64>,
    /// Cumulative clutch slip angle [rad].
    pub clutch_slip_angle_rad: Vec<f64>,
    pub clutch_slip_speed_rad_s: Vec<f64>,
}

/// SPEC §8 / §9 `metrics`. `None` (JSON null) where a metric does not apply.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
pub struct Metrics {
    /// Time of the torque-demand step [s].
    pub event_time_s: Option<f64>,
    pub accel_before_mps2: Option<f64>,
    pub accel_final_mps2: Option<f64>,
    /// Peak-to-peak of the first shuffle oscillation [m/s²].
    pub accel_p2p_first_mps2: Option<f64>,
    /// First-peak overshoot over the final acceleration, % of the step.
    pub accel_overshoot_pct: Option<f64>,
    pub jerk_max_mps3: Option<f64>,
    pub shuffle_freq_hz: Option<f64>,
    pub shuffle_damping: Option<f64>,
    /// Last exit from ±5 % of the step (at least ±0.05 m/s²), after the event [s].
    pub settling_time_s: Option<f64>,
    /// Event → 10 % of the step [s].
    pub response_delay_s: Option<f64>,
    /// 10 % → 90 % of the step [s].
    pub rise_time_s: Option<f64>,
    /// Event → 90 % of the demanded (final) acceleration [s].
    pub time_to_90pct_s: Option<f64>,
    /// ∫|T_fric·ω_slip| dt over the run [J].
    pub clutch_work_j: f64,
    /// ∫|ω_slip| dt over the run [rad].
    pub clutch_slip_rad: f64,
    pub max_slip_speed_rad_s: f64,
}

/// 2nd-order Butterworth low-pass, forward then backward.
pub fn filtfilt_lowpass(x: &[f64], dt: f64, corner_hz: f64) -> Vec<f64> {
    if x.len() < 3 {
        return x.to_vec();
    }
    let k = (std::f64::consts::PI * corner_hz * dt).tan();
    let q = std::f64::consts::SQRT_2;
    let norm = 1.0 / (1.0 + q * k + k * k);
    let b0 = k * k * norm;
    let (b1, b2) = (2.0 * b0, b0);
    let a1 = 2.0 * (k * k - 1.0) * norm;
    let a2 = (1.0 - q * k + k * k) * norm;
    let pass = |input: &[f64]| {
        let mut y = vec![0.0; input.len()];
        // Start in steady state at the first sample (no start-up transient).
        let (mut x1, mut x2, mut y1, mut y2) = (input[0], input[0], input[0], input[0]);
        for (i, &xi) in input.iter().enumerate() {
            let yi = b0 * xi + b1 * x1 + b2 * x2 - a1 * y1 - a2 * y2;
            y[i] = yi;
            x2 = x1;
            x1 = xi;
            y2 = y1;
            y1 = yi;
        }
        y
    };
    let mut f = pass(x);
    f.reverse();
    let mut b = pass(&f);
    b.reverse();
    b
}

fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len().max(1) as f64
}

/// Compute all metrics.
pub fn compute(s: &Signals) -> Metrics {
    let n = s.vehicle_accel_mps2.len();
    let dt = s.dt_s;
    let mut m = Metrics::default();
    if n == 0 {
        return m;
    }
    let first = |v: &Vec<f64>| v.first().copied().unwrap_or(0.0);
    let last = |v: &Vec<f64>| v.last().copied().unwrap_or(0.0);
    m.clutch_work_j = last(&s.clutch_work_j) - first(&s.clutch_work_j);
    m.clutch_slip_rad = last(&s.clutch_slip_angle_rad) - first(&s.clutch_slip_angle_rad);
    m.max_slip_speed_rad_s = s.clutch_slip_speed_rad_s.iter().fold(0.0, |a, v| a.max(v.abs()));

    // The event: the first change of the torque demand.
    let d0 = s.engine_torque_demand_nm.first().copied().unwrap_or(0.0);
    let Some(event) = s.engine_torque_demand_nm.iter().position(|d| (d - d0).abs() > 0.5) else {
        return m;
    };
    let event = event.saturating_sub(1);
    let a = filtfilt_lowpass(&s.vehicle_accel_mps2, dt, ACCEL_FILTER_HZ);
    let win = ((0.5 / dt) as usize).max(1);
    // The baseline ends 50 ms before the event: the zero-phase filter rings
    // a little ahead of a step.
    let guard = (0.05 / dt) as usize;
    let before_end = event.saturating_sub(guard).max(1);
    let before = mean(&a[before_end.saturating_sub(win)..before_end]);
    let after_start = n.saturating_sub(win).max(event + 1);
    if after_start >= n {
        return m;
    }
    let fin = mean(&a[after_start..]);
    let step = fin - before;
    let t_event = event as f64 * dt;
    m.event_time_s = Some(t_event);
    m.accel_before_mps2 = Some(before);
    m.accel_final_mps2 = Some(fin);
    if step.abs() < 1e-3 {
        return m;
    }
    let sign = step.signum();
    // Everything below works on the normalised response: 0 before, 1 final.
    let y: Vec<f64> = a.iter().map(|v| (v - before) / step).collect();
    let cross = |level: f64| (event..n).find(|&i| y[i] >= level).map(|i| i as f64 * dt);
    let t10 = cross(0.1);
    let t90 = cross(0.9);
    m.response_delay_s = t10.map(|t| t - t_event);
    m.time_to_90pct_s = t90.map(|t| t - t_event);
    m.rise_time_s = match (t10, t90) {
        (Some(a), Some(b)) => Some(b - a),
        _ => None,
    };
    // Jerk from the filtered acceleration.
    let from = event.saturating_sub((0.1 / dt) as usize);
    m.jerk_max_mps3 = Some((from + 1..n).map(|i| ((a[i] - a[i - 1]) / dt).abs()).fold(0.0, f64::max));
    // Local extrema of the response after it reached half the step.
    let start = (event..n).find(|&i| y[i] >= 0.5).unwrap_or(n);
    let prominence = 0.02;
    let mut extrema: Vec<(usize, f64)> = Vec::new(); // (index, y); alternating max/min
    let mut looking_for_max = true;
    let mut cand = start;
    for i in start..n {
        if looking_for_max {
            if y[i] > y[cand] { cand = i; }
            if y[cand] - y[i] > prominence {
                extrema.push((cand, y[cand]));
                looking_for_max = false;
                cand = i;
            }
        } else {
            if y[i] < y[cand] { cand = i; }
            if y[i] - y[cand] > prominence {
                extrema.push((cand, y[cand]));
                looking_for_max = true;
                cand = i;
            }
        }
    }
    let peak = a[start..].iter().map(|v| (v - before) * sign).fold(f64::MIN, f64::max);
    if let Some(&(_, y_peak)) = extrema.first() {
        m.accel_overshoot_pct = Some(100.0 * (y_peak - 1.0).max(0.0));
        m.accel_p2p_first_mps2 = extrema.get(1).map(|&(_, y_min)| (y_peak - y_min) * step.abs()).or(Some(0.0));
    } else {
        m.accel_overshoot_pct = Some(100.0 * (peak / step.abs() - 1.0).max(0.0));
        m.accel_p2p_first_mps2 = Some(0.0);
    }
    // Shuffle frequency and damping from successive maxima (≥ 2 needed).
    let maxima: Vec<(usize, f64)> = extrema.iter().step_by(2).copied().collect();
    if maxima.len() >= 2 {
        let period = (maxima[1].0 - maxima[0].0) as f64 * dt;
        m.shuffle_freq_hz = Some(1.0 / period);
        let (x1, x2) = (maxima[0].1 - 1.0, maxima[1].1 - 1.0);
        if x1 > 0.0 && x2 > 0.0 && x2 < x1 {
            let delta = (x1 / x2).ln();
            m.shuffle_damping = Some(delta / (4.0 * std::f64::consts::PI.powi(2) + delta * delta).sqrt());
        }
    }
    // Settling: last sample outside the band.
    let band = (0.05_f64).max(0.05 / step.abs());
    m.settling_time_s = (event..n).rev().find(|&i| (y[i] - 1.0).abs() > band).map(|i| (i + 1) as f64 * dt - t_event);
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A second-order step response with known frequency and damping.
    fn synthetic(freq_hz: f64, zeta: f64) -> Signals {
        let dt = 1e-3;
        let wn = 2.0 * std::f64::consts::PI * freq_hz / (1.0 - zeta * zeta).sqrt();
        let wd = wn * (1.0 - zeta * zeta).sqrt();
        let mut s = Signals { dt_s: dt, ..Default::default() };
        for k in 0..6000 {
            let t = k as f64 * dt;
            let te = t - 2.0;
            let y = if te <= 0.0 { 0.0 } else {
                1.0 - (-zeta * wn * te).exp() * ((wd * te).cos() + zeta * wn / wd * (wd * te).sin())
            };
            s.vehicle_accel_mps2.push(0.5 + 1.5 * y);
            s.engine_torque_demand_nm.push(if te <= 0.0 { 10.0 } else { 90.0 });
            s.clutch_work_j.push(k as f64);
            s.clutch_slip_angle_rad.push(0.0);
            s.clutch_slip_speed_rad_s.push(if k == 100 { -3.0 } else { 0.0 });
        }
        s
    }

    #[test]
    fn recovers_frequency_damping_and_overshoot_of_a_known_response() {
        let (f, zeta) = (4.0, 0.15);
        let m = compute(&synthetic(f, zeta));
        let overshoot = 100.0 * (-zeta * std::f64::consts::PI / (1.0 - zeta * zeta).sqrt()).exp();
        println!("{m:?}, expected overshoot {overshoot:.1} %");
        assert!((m.shuffle_freq_hz.unwrap() - f).abs() < 0.05 * f);
        assert!((m.shuffle_damping.unwrap() - zeta).abs() < 0.03);
        assert!((m.accel_overshoot_pct.unwrap() - overshoot).abs() < 3.0);
        assert!((m.accel_final_mps2.unwrap() - 2.0).abs() < 0.01);
        assert!((m.accel_before_mps2.unwrap() - 0.5).abs() < 1e-3);
        // Peak at 1 + o, following trough at 1 − o² (the same decay per half period).
        let o = overshoot / 100.0;
        let p2p = 1.5 * (o + o * o);
        assert!((m.accel_p2p_first_mps2.unwrap() - p2p).abs() < 0.05 * p2p, "p2p {:?} vs {p2p}", m.accel_p2p_first_mps2);
        assert_eq!(m.clutch_work_j, 5999.0);
        assert_eq!(m.max_slip_speed_rad_s, 3.0);
        assert!(m.settling_time_s.unwrap() > 0.5 && m.settling_time_s.unwrap() < 3.0);
    }

    #[test]
    fn a_monotone_response_has_no_shuffle() {
        let mut s = synthetic(4.0, 0.15);
        for (k, a) in s.vehicle_accel_mps2.iter_mut().enumerate() {
            let te = k as f64 * 1e-3 - 2.0;
            *a = 0.5 + 1.5 * if te <= 0.0 { 0.0 } else { 1.0 - (-te / 0.2).exp() };
        }
        let m = compute(&s);
        assert_eq!(m.shuffle_freq_hz, None);
        assert_eq!(m.accel_p2p_first_mps2, Some(0.0));
        assert!(m.accel_overshoot_pct.unwrap() < 0.5);
    }
}
