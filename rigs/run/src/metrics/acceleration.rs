//! The acceleration metrics: the response of the filtered vehicle
//! acceleration to the torque-demand step (levels, timing, jerk, first
//! swing, shuffle mode, settling, residual), and the clutch totals.

use super::{filtfilt_lowpass, Metrics, Signals, ACCEL_FILTER_HZ};

/// The acceleration metrics of the response to the torque-demand step
/// (and the clutch totals, which need no step).
pub(super) fn acceleration_metrics(s: &Signals) -> Metrics {
    let n = s.vehicle_accel_mps2.len();
    let dt = s.dt_s;
    let mut m = Metrics::default();
    if n == 0 {
        return m;
    }
    clutch_totals(s, &mut m);
    let Some(DemandStep {
        event,
        a,
        before,
        fin,
    }) = demand_step(s)
    else {
        return m;
    };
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
    response_times(&y, event, dt, &mut m);
    m.jerk_max_mps3 = Some(max_jerk(&a, event, dt));
    // Local extrema of the response after it reached half the step.
    let start = (event..n).find(|&i| y[i] >= 0.5).unwrap_or(n);
    let extrema = response_extrema(&y, start);
    let peak = a[start..]
        .iter()
        .map(|v| (v - before) * sign)
        .fold(f64::MIN, f64::max);
    (m.accel_overshoot_pct, m.accel_p2p_first_mps2) = first_swing(&extrema, peak, step);
    // Shuffle frequency and damping: only from a consistent oscillation —
    // a peak above and a trough below the final value, then a second peak,
    // within 2 s of the event, with half periods that agree within 25 % and
    // a frequency in the 1–10 Hz shuffle band. Anything else (a controlled
    // response with a wiggle, a limit cycle) is not a shuffle mode.
    (m.shuffle_freq_hz, m.shuffle_damping) = shuffle_mode(&extrema, dt, event);
    m.settling_time_s = settling_time(&y, event, dt, step);
    m.residual_p2p_mps2 = Some(residual_p2p(&a, m.settling_time_s, t_event, dt));
    // Engine flare: slip in the direction of the step, after the event.
    m.engine_flare_rad_s = Some(
        s.clutch_slip_speed_rad_s
            .get(event..)
            .unwrap_or(&[])
            .iter()
            .fold(0.0, |f: f64, &w| f.max(w * sign)),
    );
    m
}

/// Clutch work and slip angle over the run, the largest slip speed.
fn clutch_totals(s: &Signals, m: &mut Metrics) {
    let first = |v: &Vec<f64>| v.first().copied().unwrap_or(0.0);
    let last = |v: &Vec<f64>| v.last().copied().unwrap_or(0.0);
    m.clutch_work_j = last(&s.clutch_work_j) - first(&s.clutch_work_j);
    m.clutch_slip_rad = last(&s.clutch_slip_angle_rad) - first(&s.clutch_slip_angle_rad);
    m.max_slip_speed_rad_s = s
        .clutch_slip_speed_rad_s
        .iter()
        .fold(0.0, |a, v| a.max(v.abs()));
}

/// The torque-demand step and the filtered acceleration around it.
struct DemandStep {
    /// The sample before the demand first changes.
    event: usize,
    /// The acceleration low-pass filtered at [`ACCEL_FILTER_HZ`] [m/s²].
    a: Vec<f64>,
    /// Mean filtered acceleration over 0.5 s before and at the end [m/s²].
    before: f64,
    fin: f64,
}

/// The event (the first change of the torque demand) and the acceleration
/// levels before it and at the end; `None` without a change, or without
/// samples after it.
fn demand_step(s: &Signals) -> Option<DemandStep> {
    let n = s.vehicle_accel_mps2.len();
    let dt = s.dt_s;
    let d0 = s.engine_torque_demand_nm.first().copied().unwrap_or(0.0);
    let event = s
        .engine_torque_demand_nm
        .iter()
        .position(|d| (d - d0).abs() > 0.5)?;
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
        return None;
    }
    let fin = mean(&a[after_start..]);
    Some(DemandStep {
        event,
        a,
        before,
        fin,
    })
}

/// Response delay (event → 10 %), time to 90 % and rise time (10 → 90 %)
/// of the normalised response `y`.
fn response_times(y: &[f64], event: usize, dt: f64, m: &mut Metrics) {
    let n = y.len();
    let t_event = event as f64 * dt;
    let cross = |level: f64| (event..n).find(|&i| y[i] >= level).map(|i| i as f64 * dt);
    let t10 = cross(0.1);
    let t90 = cross(0.9);
    m.response_delay_s = t10.map(|t| t - t_event);
    m.time_to_90pct_s = t90.map(|t| t - t_event);
    m.rise_time_s = match (t10, t90) {
        (Some(a), Some(b)) => Some(b - a),
        _ => None,
    };
}

/// Largest jerk of the filtered acceleration `a` from 0.1 s before the
/// event [m/s³].
fn max_jerk(a: &[f64], event: usize, dt: f64) -> f64 {
    let from = event.saturating_sub((0.1 / dt) as usize);
    (from + 1..a.len())
        .map(|i| ((a[i] - a[i - 1]) / dt).abs())
        .fold(0.0, f64::max)
}

/// The alternating maxima and minima, (index, y), of the normalised
/// response `y` from `start`, each at least 2 % of the step from the next.
fn response_extrema(y: &[f64], start: usize) -> Vec<(usize, f64)> {
    let prominence = 0.02;
    let mut extrema: Vec<(usize, f64)> = Vec::new(); // (index, y); alternating max/min
    let mut looking_for_max = true;
    let mut cand = start;
    for i in start..y.len() {
        if looking_for_max {
            if y[i] > y[cand] {
                cand = i;
            }
            if y[cand] - y[i] > prominence {
                extrema.push((cand, y[cand]));
                looking_for_max = false;
                cand = i;
            }
        } else {
            if y[i] < y[cand] {
                cand = i;
            }
            if y[i] - y[cand] > prominence {
                extrema.push((cand, y[cand]));
                looking_for_max = true;
                cand = i;
            }
        }
    }
    extrema
}

/// Overshoot [% of the step] and peak-to-peak [m/s²] of the first swing:
/// from the first extrema, else (none) from the `peak` of the response in
/// the step's direction.
fn first_swing(extrema: &[(usize, f64)], peak: f64, step: f64) -> (Option<f64>, Option<f64>) {
    if let Some(&(_, y_peak)) = extrema.first() {
        (
            Some(100.0 * (y_peak - 1.0).max(0.0)),
            extrema
                .get(1)
                .map(|&(_, y_min)| (y_peak - y_min) * step.abs())
                .or(Some(0.0)),
        )
    } else {
        (Some(100.0 * (peak / step.abs() - 1.0).max(0.0)), Some(0.0))
    }
}

/// Settling: the last sample outside ±5 % of the step (at least
/// ±0.05 m/s²), after the event [s].
fn settling_time(y: &[f64], event: usize, dt: f64, step: f64) -> Option<f64> {
    let t_event = event as f64 * dt;
    let band = (0.05_f64).max(0.05 / step.abs());
    (event..y.len())
        .rev()
        .find(|&i| (y[i] - 1.0).abs() > band)
        .map(|i| (i + 1) as f64 * dt - t_event)
}

/// Peak-to-peak of the filtered acceleration `a` after settling (or over
/// the last second) [m/s²].
fn residual_p2p(a: &[f64], settling_time_s: Option<f64>, t_event: f64, dt: f64) -> f64 {
    let n = a.len();
    let from = settling_time_s
        .map_or(n.saturating_sub((1.0 / dt) as usize), |ts| {
            ((t_event + ts) / dt) as usize
        })
        .min(n - 1);
    let (lo, hi) = a[from..]
        .iter()
        .fold((f64::MAX, f64::MIN), |(lo, hi), &v| (lo.min(v), hi.max(v)));
    hi - lo
}

/// Shuffle frequency [Hz] and damping ratio from the first extrema of the
/// normalised response (see [`acceleration_metrics`]).
fn shuffle_mode(extrema: &[(usize, f64)], dt: f64, event: usize) -> (Option<f64>, Option<f64>) {
    if extrema.len() < 3 {
        return (None, None);
    }
    let (p1, t1, p2) = (extrema[0], extrema[1], extrema[2]);
    let window = (2.0 / dt) as usize;
    let oscillates = p1.1 > 1.0 && t1.1 < 1.0 && p2.1 > 1.0 && p2.0 <= event + window;
    let half1 = (t1.0 - p1.0) as f64 * dt;
    let half2 = (p2.0 - t1.0) as f64 * dt;
    if !oscillates || (half1 - half2).abs() > 0.25 * half1.max(half2) {
        return (None, None);
    }
    let freq = 1.0 / (half1 + half2);
    if !(1.0..=10.0).contains(&freq) {
        return (None, None);
    }
    let (x1, x2) = (p1.1 - 1.0, p2.1 - 1.0);
    let damping = (x2 < x1).then(|| {
        let delta = (x1 / x2).ln();
        delta / (4.0 * std::f64::consts::PI.powi(2) + delta * delta).sqrt()
    });
    (Some(freq), damping)
}

/// The arithmetic mean (0 of no samples).
fn mean(x: &[f64]) -> f64 {
    x.iter().sum::<f64>() / x.len().max(1) as f64
}
