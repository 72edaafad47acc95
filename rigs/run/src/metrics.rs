//! Drivability and wear metrics (SPEC §8) of one run, computed the same way
//! for every mode and for recordings read back from `.rrd`.
//!
//! Acceleration metrics use the vehicle longitudinal acceleration low-pass
//! filtered at 15 Hz (2nd-order Butterworth, run forward and backward, so no
//! phase lag shifts the timing metrics), like the paper's filtered
//! accelerometer data.

use serde::{Deserialize, Serialize};

use crate::spec::RunSpec;
use crate::trace::RunTrace;

mod acceleration;
mod from_trace;
mod judged;
pub use from_trace::{
    analyse_recorded, of_recording, shuffle_model_hz, Recorded, ECU_STATE_METRICS,
};
pub use judged::{BUMP_AFTER_S, RESIDUAL_WINDOW_S, SHUFFLE_BAND};

/// Low-pass corner for the acceleration metrics [Hz].
pub const ACCEL_FILTER_HZ: f64 = 15.0;

/// Signals the metrics need, one sample per plant tick (the `ecu` samples
/// at the ECU's rate).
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
    /// Empty where not recorded: the metrics that need them are then null.
    pub engine_speed_rad_s: Vec<f64>,
    pub clutch_stuck: Vec<bool>,
    /// Actuator in fail-safe, per actuator step.
    pub actuator_failsafe: Vec<bool>,
    /// The plant tick each of those steps had seen (the consumption map;
    /// its own tick before it saw any; empty: the index): the fail-safe
    /// warning's time, on the plant's clock like the `failsafe` fault's.
    pub actuator_tick: Vec<u64>,
    /// The ECU's steps, in order.
    pub ecu: Vec<EcuSample>,
    /// The speed the engine's fuel cut starts at [rad/s], for the rev-limiter warning.
    pub rev_limit_rad_s: Option<f64>,
    /// The locked driveline's shuffle mode [Hz] (the simplified model of
    /// §2.6): an oscillation far from it is not reported as the shuffle.
    pub shuffle_model_hz: Option<f64>,
}

/// One ECU step as recorded (`/controller`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EcuSample {
    /// Plant tick of the step.
    pub tick: u64,
    /// 0 idle, 1 active, 2 hand-back, 3 hand-back timed out.
    pub mode: u32,
    pub clamp_force_cmd_n: f64,
    /// Cumulative counts of the ECU's sensing.
    pub repeated_samples: u32,
    pub late_samples: u32,
}

/// Something about a run a user should look at, whatever the metrics say.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Warning {
    /// "never-locked-up", "ended-slipping", "limit-cycle", "failsafe",
    /// "handback-timeout", "rev-limiter", "trace-incomplete", "engine-envelope".
    pub kind: String,
    pub detail: String,
}

/// Warning kinds, as written to `summary.json`.
pub mod warning {
    pub const NEVER_LOCKED_UP: &str = "never-locked-up";
    pub const ENDED_SLIPPING: &str = "ended-slipping";
    pub const LIMIT_CYCLE: &str = "limit-cycle";
    pub const FAILSAFE: &str = "failsafe";
    pub const HANDBACK_TIMEOUT: &str = "handback-timeout";
    pub const REV_LIMITER: &str = "rev-limiter";
    /// The rig could not establish the trace's counts, link ages or metrics
    /// (the logger wrote no status, the recording lacks its consumption map,
    /// or it could not be read back into the run's trace).
    pub const TRACE_INCOMPLETE: &str = "trace-incomplete";
    /// The engine's envelope capped the scenario's torque demand
    /// (`crate::envelope`): demanded vs delivered, for how long.
    pub const ENGINE_ENVELOPE: &str = "engine-envelope";
    /// The ECU published no `controller/state` (an external ECU need not):
    /// the figures that need its mode and sensing counts are null.
    pub const ECU_STATE_MISSING: &str = "ecu-state-missing";
    /// An external process stopped delivering before the end of the run.
    pub const EXTERNAL_STOPPED: &str = "external-stopped";
    /// The plant FMU does not give some of the rig's plant signals: they are
    /// NaN in the trace and the metrics on them are null.
    pub const PLANT_SIGNALS_MISSING: &str = "plant-signals-missing";
    pub const ALL: [&str; 11] = [
        NEVER_LOCKED_UP,
        ENDED_SLIPPING,
        LIMIT_CYCLE,
        FAILSAFE,
        HANDBACK_TIMEOUT,
        REV_LIMITER,
        TRACE_INCOMPLETE,
        ENGINE_ENVELOPE,
        ECU_STATE_MISSING,
        EXTERNAL_STOPPED,
        PLANT_SIGNALS_MISSING,
    ];
}

/// The clutch counts as slipping at the end above this slip speed [rad/s].
pub const FINAL_SLIP_LIMIT_RAD_S: f64 = 1.0;
/// Limit cycle: more stick↔slip transitions per second than this in the
/// active phase (a clutch that grabs and lets go at the shuffle rate) ...
pub const LIMIT_CYCLE_STICK_SLIP_PER_S: f64 = 4.0;
/// ... or a sustained oscillation after settling larger than this
/// peak-to-peak [m/s²] (twice the ±0.05 m/s² settling band).
pub const LIMIT_CYCLE_P2P_MPS2: f64 = 0.2;

/// Metrics and warnings of one run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Analysis {
    pub metrics: Metrics,
    pub warnings: Vec<Warning>,
}

/// Metrics, then the warnings they imply.
pub fn analyse(s: &Signals) -> Analysis {
    let metrics = compute(s);
    let warnings = warnings(s, &metrics);
    Analysis { metrics, warnings }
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
    /// ∫|T_fric·ω_slip| dt over the run [J]. NaN (JSON null) where the
    /// plant does not give the signal (an FMU plant), for these three.
    #[serde(deserialize_with = "nan_if_null")]
    pub clutch_work_j: f64,
    /// ∫|ω_slip| dt over the run [rad].
    #[serde(deserialize_with = "nan_if_null")]
    pub clutch_slip_rad: f64,
    #[serde(deserialize_with = "nan_if_null")]
    pub max_slip_speed_rad_s: f64,
    /// Clutch work while the controller was active (mode 1) [J] ...
    pub clutch_work_active_j: Option<f64>,
    /// ... and while it handed back to N_0 (modes 2, 3) [J].
    pub clutch_work_handback_j: Option<f64>,
    /// Event → the clutch sticks for good (stuck from then to the end) [s];
    /// 0 if it never slipped; null if it is slipping at the end.
    pub lockup_time_s: Option<f64>,
    /// |slip speed| averaged over the last 100 ms [rad/s].
    pub final_slip_rad_s: Option<f64>,
    /// Largest engine speed above the clutch disc after the event, in the
    /// direction of the torque step (tip-in: engine over disc) [rad/s].
    pub engine_flare_rad_s: Option<f64>,
    /// Limit-cycle figures of the active phase: stick↔slip transitions per
    /// second ...
    pub stick_slip_per_s: Option<f64>,
    /// ... and reversals of the clamp-force command's direction per second.
    pub command_reversals_per_s: Option<f64>,
    /// Peak-to-peak of the filtered acceleration from settling (or the last
    /// second, if it never settles) to the end [m/s²].
    pub residual_p2p_mps2: Option<f64>,
    /// ECU sensing: sensor samples seen twice (held) and late (a sample missed).
    pub ecu_repeated_samples: Option<u64>,
    pub ecu_late_samples: Option<u64>,
    /// The shunt: peak above the final acceleration while the controller
    /// acts (event → start of the hand-back, or the end of the run without
    /// one), % of the step. Unlike `accel_overshoot_pct`, never the
    /// hand-back's lock-up bump.
    #[serde(default)]
    pub shunt_overshoot_pct: Option<f64>,
    /// Peak above the final acceleration from the hand-back's start to
    /// 0.5 s after it ends, % of the step; null without a hand-back.
    #[serde(default)]
    pub handback_bump_pct: Option<f64>,
    /// RMS of (a − a_final) over 0.3–2 s after the event [m/s²]: the
    /// oscillation left after the first shunt.
    #[serde(default)]
    pub residual_rms_mps2: Option<f64>,
}

/// The metrics that read a plant signal the FMU does not give: null (NaN
/// for the plain numbers, JSON null), never a number made of NaN or 0.
fn null_missing(m: &mut Metrics, missing: &[String]) {
    let gone = |name: &str| missing.iter().any(|s| s == name);
    if gone("vehicle_accel") {
        *m = Metrics {
            clutch_work_j: m.clutch_work_j,
            clutch_slip_rad: m.clutch_slip_rad,
            max_slip_speed_rad_s: m.max_slip_speed_rad_s,
            clutch_work_active_j: m.clutch_work_active_j,
            clutch_work_handback_j: m.clutch_work_handback_j,
            lockup_time_s: m.lockup_time_s,
            final_slip_rad_s: m.final_slip_rad_s,
            engine_flare_rad_s: m.engine_flare_rad_s,
            stick_slip_per_s: m.stick_slip_per_s,
            command_reversals_per_s: m.command_reversals_per_s,
            ecu_repeated_samples: m.ecu_repeated_samples,
            ecu_late_samples: m.ecu_late_samples,
            ..Metrics::default()
        };
    }
    if gone("clutch_work") {
        m.clutch_work_j = f64::NAN;
        m.clutch_work_active_j = None;
        m.clutch_work_handback_j = None;
    }
    if gone("clutch_slip_angle") {
        m.clutch_slip_rad = f64::NAN;
    }
    if gone("clutch_slip_speed") {
        m.max_slip_speed_rad_s = f64::NAN;
        m.final_slip_rad_s = None;
        m.engine_flare_rad_s = None;
    }
    if gone("clutch_stuck") {
        m.lockup_time_s = None;
        m.stick_slip_per_s = None;
    }
}

/// A number as `summary.json` writes it: NaN is written null (serde_json),
/// so null reads back as NaN.
fn nan_if_null<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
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

/// Compute all metrics.
pub fn compute(s: &Signals) -> Metrics {
    let mut m = acceleration::acceleration_metrics(s);
    clutch_and_ecu(s, &mut m);
    judged::judged(s, &mut m);
    m
}

/// The metrics of the clutch and the ECU that need more than the
/// acceleration (filled in by [`compute`] where the signals exist).
fn clutch_and_ecu(s: &Signals, m: &mut Metrics) {
    let n = s.clutch_slip_speed_rad_s.len();
    if n == 0 {
        return;
    }
    let dt = s.dt_s;
    let last = (0.1 / dt).max(1.0) as usize;
    let tail = &s.clutch_slip_speed_rad_s[n.saturating_sub(last)..];
    m.final_slip_rad_s = Some(tail.iter().map(|w| w.abs()).sum::<f64>() / tail.len() as f64);
    let event = m
        .event_time_s
        .map_or(0, |t| (t / dt).round() as usize)
        .min(n - 1);
    if s.clutch_stuck.len() == n {
        let stuck = &s.clutch_stuck;
        m.lockup_time_s = if stuck[n - 1] {
            // The last tick the clutch slipped, after the event.
            match (event..n).rev().find(|&i| !stuck[i]) {
                Some(i) => Some((i + 1 - event) as f64 * dt),
                None => Some(0.0),
            }
        } else {
            None
        };
    }
    // Per plant tick: the ECU mode in force (the newest step at or before it).
    if s.ecu.is_empty() {
        return;
    }
    let mode = judged::mode_per_tick(s, n);
    if s.clutch_work_j.len() == n {
        let (mut active, mut handback) = (0.0, 0.0);
        for k in 1..n {
            let w = s.clutch_work_j[k] - s.clutch_work_j[k - 1];
            match mode[k - 1] {
                1 => active += w,
                2 | 3 => handback += w,
                _ => {}
            }
        }
        m.clutch_work_active_j = Some(active);
        m.clutch_work_handback_j = Some(handback);
    }
    let active_ticks = mode.iter().filter(|&&md| md == 1).count();
    if active_ticks > 0 {
        let active_s = active_ticks as f64 * dt;
        if s.clutch_stuck.len() == n {
            let transitions = (1..n)
                .filter(|&k| mode[k] == 1 && s.clutch_stuck[k] != s.clutch_stuck[k - 1])
                .count();
            m.stick_slip_per_s = Some(transitions as f64 / active_s);
        }
        let steps: Vec<&EcuSample> = s.ecu.iter().filter(|e| e.mode == 1).collect();
        let mut reversals = 0;
        let mut last_dir = 0.0;
        for w in steps.windows(2) {
            let d = w[1].clamp_force_cmd_n - w[0].clamp_force_cmd_n;
            if d != 0.0 {
                if last_dir != 0.0 && d.signum() != last_dir {
                    reversals += 1;
                }
                last_dir = d.signum();
            }
        }
        m.command_reversals_per_s = Some(reversals as f64 / active_s);
    }
    let last = s.ecu[s.ecu.len() - 1];
    m.ecu_repeated_samples = Some(u64::from(last.repeated_samples));
    m.ecu_late_samples = Some(u64::from(last.late_samples));
}

/// The warnings a run's signals and metrics imply.
pub fn warnings(s: &Signals, m: &Metrics) -> Vec<Warning> {
    let mut out = Vec::new();
    let mut warn = |kind: &str, detail: String| {
        out.push(Warning {
            kind: kind.to_string(),
            detail,
        })
    };
    let n = s.clutch_slip_speed_rad_s.len();
    let event = m.event_time_s.map_or(0, |t| (t / s.dt_s).round() as usize);
    if s.clutch_stuck.len() == n && n > 0 && event < n {
        let slipped = s.clutch_stuck[event..].iter().any(|&st| !st);
        let relocked = slipped && {
            let first_slip = event
                + s.clutch_stuck[event..]
                    .iter()
                    .position(|&st| !st)
                    .unwrap_or(0);
            s.clutch_stuck[first_slip..].iter().any(|&st| st)
        };
        let final_slip = m.final_slip_rad_s.unwrap_or(0.0);
        if slipped && !relocked {
            warn(warning::NEVER_LOCKED_UP, format!("the clutch slipped from the event on and never stuck again (final slip {final_slip:.1} rad/s)"));
        } else if final_slip > FINAL_SLIP_LIMIT_RAD_S {
            warn(
                warning::ENDED_SLIPPING,
                format!("the run ended with the clutch slipping at {final_slip:.1} rad/s"),
            );
        }
    }
    let stick_slip = m.stick_slip_per_s.unwrap_or(0.0);
    let residual = m.residual_p2p_mps2.unwrap_or(0.0);
    if stick_slip > LIMIT_CYCLE_STICK_SLIP_PER_S || residual > LIMIT_CYCLE_P2P_MPS2 {
        warn(warning::LIMIT_CYCLE, format!(
            "{stick_slip:.1} stick-slip transitions/s while active (limit {LIMIT_CYCLE_STICK_SLIP_PER_S}), residual oscillation {residual:.3} m/s² p2p (limit {LIMIT_CYCLE_P2P_MPS2})"));
    }
    if let Some(i) = s.actuator_failsafe.iter().position(|&f| f) {
        let k = s.actuator_tick.get(i).map_or(i, |&t| t as usize);
        let ticks = s.actuator_failsafe.iter().filter(|&&f| f).count();
        warn(
            warning::FAILSAFE,
            format!(
                "actuator in fail-safe from t = {:.3} s ({:.3} s in all)",
                k as f64 * s.dt_s,
                ticks as f64 * s.dt_s
            ),
        );
    }
    if let Some(e) = s.ecu.iter().find(|e| e.mode == 3) {
        warn(
            warning::HANDBACK_TIMEOUT,
            format!(
                "the hand-back could not close the slip; ramped to N_0 regardless from t = {:.3} s",
                e.tick as f64 * s.dt_s
            ),
        );
    }
    if let Some(limit) = s.rev_limit_rad_s {
        if let Some(k) = s.engine_speed_rad_s.iter().position(|&w| w >= limit) {
            let peak = s.engine_speed_rad_s.iter().fold(0.0f64, |a, &w| a.max(w));
            warn(
                warning::REV_LIMITER,
                format!(
                    "engine at the rev limiter from t = {:.3} s (peak {:.0} rpm)",
                    k as f64 * s.dt_s,
                    peak * 30.0 / std::f64::consts::PI
                ),
            );
        }
    }
    out
}

// From a run's trace: `metrics/from_trace.rs`.

#[cfg(test)]
mod tests {
    use super::*;

    /// A second-order step response with known frequency and damping.
    pub(super) fn synthetic(freq_hz: f64, zeta: f64) -> Signals {
        let dt = 1e-3;
        let wn = 2.0 * std::f64::consts::PI * freq_hz / (1.0 - zeta * zeta).sqrt();
        let wd = wn * (1.0 - zeta * zeta).sqrt();
        let mut s = Signals {
            dt_s: dt,
            ..Default::default()
        };
        for k in 0..6000 {
            let t = k as f64 * dt;
            let te = t - 2.0;
            let y = if te <= 0.0 {
                0.0
            } else {
                1.0 - (-zeta * wn * te).exp() * ((wd * te).cos() + zeta * wn / wd * (wd * te).sin())
            };
            s.vehicle_accel_mps2.push(0.5 + 1.5 * y);
            s.engine_torque_demand_nm
                .push(if te <= 0.0 { 10.0 } else { 90.0 });
            s.clutch_work_j.push(k as f64);
            s.clutch_slip_angle_rad.push(0.0);
            s.clutch_slip_speed_rad_s
                .push(if k == 100 { -3.0 } else { 0.0 });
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
        assert!(
            (m.accel_p2p_first_mps2.unwrap() - p2p).abs() < 0.05 * p2p,
            "p2p {:?} vs {p2p}",
            m.accel_p2p_first_mps2
        );
        assert_eq!(m.clutch_work_j, 5999.0);
        assert_eq!(m.max_slip_speed_rad_s, 3.0);
        assert!(m.settling_time_s.unwrap() > 0.5 && m.settling_time_s.unwrap() < 3.0);
    }

    #[test]
    fn a_monotone_response_has_no_shuffle() {
        let mut s = synthetic(4.0, 0.15);
        for (k, a) in s.vehicle_accel_mps2.iter_mut().enumerate() {
            let te = k as f64 * 1e-3 - 2.0;
            *a = 0.5
                + 1.5
                    * if te <= 0.0 {
                        0.0
                    } else {
                        1.0 - (-te / 0.2).exp()
                    };
        }
        let m = compute(&s);
        assert_eq!(m.shuffle_freq_hz, None);
        assert_eq!(m.accel_p2p_first_mps2, Some(0.0));
        assert!(m.accel_overshoot_pct.unwrap() < 0.5);
    }
}
