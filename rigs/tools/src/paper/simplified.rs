//! The gain-schedule finding on the paper's own simplified model: the
//! rig's ECU (the real I-type law, [`controller_rt::Ecu`]) against eq. 44's
//! rigid driveline (I_c·θ̈_w = n·T_c − T_t) behind a slipping clutch with
//! the engine inertia on the other side (eq. 6: I_f·ω̇_e = T_f − T_c), an
//! ideal actuator and a Coulomb clutch that passes exactly the ECU's torque
//! limit while it slides (eq. 36 with the plant's μ_stick). Once a = a_d the
//! clutch passes T_c* = (I_c·a_d + T_t)/n whatever K is, so the slip rate
//! ṡ = (T_f − T_c*)/I_f − n·a_d has no K in it — and with eq. 41's a_d (the
//! stuck driveline's acceleration) it is zero: the law neither closes nor
//! opens the slip the transient left, and a gain schedule that raises K
//! after the transient has nothing to act on.

use controller_rt::{ControllerKind, ControllerParams, EcuInputs, EcuPhases};
use plant_rt::params::{DrivelineParams, Switch};
use plant_rt::SimplifiedModel;

/// Plant step of the simulation [s] (the rig's tick).
const TICK_S: f64 = 1e-3;

/// One closed-loop run on the simplified model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SlipRun {
    /// Gain K (the schedule's initial K for gain-scheduled).
    pub gain: f64,
    pub kind: ControllerKind,
    /// Measured slip rate over the last 0.5 s [rad/s²].
    pub slip_rate_rad_s2: f64,
    /// (T_f − T_c*)/I_f − n·a_d from the parameters [rad/s²].
    pub closed_form_rad_s2: f64,
    /// |a − a_d| at the end [m/s²] (shows a = a_d was reached).
    pub accel_error_mps2: f64,
    /// Slip speed at the end [rad/s].
    pub final_slip_rad_s: f64,
    /// ∫ T_c·ṡ dt [J].
    pub clutch_work_j: f64,
}

/// Tip-in 10 → 90 Nm at 0.5 s (800 Nm/s ramp, fig. 13), 2nd gear, from a
/// steady 11 m/s with the clutch stuck, 3 s; the paper's ECU (active to
/// the end), road load and engine envelope off (eq. 44 with T_t = 0). The
/// clutch is Coulomb with μ_stick on both sides of zero slip, so it passes
/// exactly the ECU's eq. 36 torque limit while it slides.
pub fn run(kind: ControllerKind, gain: f64) -> anyhow::Result<SlipRun> {
    let mut p = DrivelineParams::default();
    p.model.resistance = Switch::Off;
    p.engine.envelope = Switch::Off;
    let gear = 2;
    let model = SimplifiedModel::new(&p, gear).map_err(|e| anyhow::anyhow!("{}", e.reason))?;
    let cp = ControllerParams {
        gain,
        ecu: EcuPhases::Paper,
        ..Default::default()
    };
    let mut ecu =
        controller_rt::Ecu::new(kind, &cp, &p, gear).map_err(|e| anyhow::anyhow!("{e:?}"))?;
    let (n, i_c, i_f, r) = (
        model.ratio,
        model.lumped_inertia_kg_m2,
        p.engine.flywheel_inertia_kg_m2,
        p.wheel.radius_m,
    );
    // The stuck driveline's acceleration per engine torque: eq. 41's gain.
    let locked_gain = model.dc_gain_engine();
    let torque_per_n = p.clutch.mu_stick * p.clutch_torque_per_mu_n();
    let every = (cp.period_s() / TICK_S).round() as usize;
    let mut w_w = 11.0 / r;
    let mut w_e = n * w_w;
    let mut stuck = true;
    let (mut clamp, mut work) = (p.clutch.nominal_clamp_force_n, 0.0);
    let (mut t_f, mut desired) = (0.0, 0.0);
    let ticks = (3.0 / TICK_S) as usize;
    let rate_from = ticks - (0.5 / TICK_S) as usize;
    let mut slip_from = 0.0;
    let mut accel = 0.0;
    for k in 0..ticks {
        let t = k as f64 * TICK_S;
        let demand = 10.0 + 80.0 * ((t - 0.5) / 0.1).clamp(0.0, 1.0);
        t_f = plant_rt::engine::delivered_torque(&p.engine, demand, w_e).torque_nm;
        if k % every == 0 {
            let out = ecu.step(&EcuInputs {
                ecu_time_s: t,
                sample_time_s: t,
                engine_speed_rad_s: w_e,
                wheel_speed_rad_s: w_w,
                vehicle_speed_mps: w_w * r,
                engine_torque_demand_nm: demand,
                engine_torque_nm: t_f,
                road_gradient_rad: 0.0,
            });
            clamp = out.clamp_force_cmd_n;
            desired = out.desired_accel_mps2;
        }
        if k == rate_from {
            slip_from = w_e - n * w_w;
        }
        let capacity = clamp * torque_per_n;
        // Stuck: the torque the clutch must carry for the whole driveline
        // to turn together; it breaks away when that exceeds the capacity.
        let carried = i_c * locked_gain * t_f / n;
        if stuck && carried.abs() > capacity {
            stuck = false;
        }
        // Piecewise-constant torques over a tick: Euler is exact.
        let (a_w, a_e) = if stuck {
            let a_w = locked_gain * t_f;
            (a_w, n * a_w)
        } else {
            let slip = w_e - n * w_w;
            let t_c = capacity
                * if slip != 0.0 {
                    slip.signum()
                } else {
                    t_f.signum()
                };
            work += (t_c * slip).abs() * TICK_S;
            (n * t_c / i_c, (t_f - t_c) / i_f)
        };
        let slip_before = w_e - n * w_w;
        w_w += a_w * TICK_S;
        w_e += a_e * TICK_S;
        if !stuck && slip_before != 0.0 && (w_e - n * w_w) * slip_before <= 0.0 {
            // The slip closed within the tick: stick, momentum conserved.
            w_w = (i_c * w_w + n * i_f * w_e) / (i_c + n * n * i_f);
            w_e = n * w_w;
            stuck = true;
        }
        accel = a_w * r;
    }
    let slip = w_e - n * w_w;
    let a_d = locked_gain * t_f;
    // Eq. 44 with T_t = 0 at a = a_d: the clutch passes T_c* = I_c·a_d/n.
    let t_c_star = i_c * a_d / n;
    Ok(SlipRun {
        gain,
        kind,
        slip_rate_rad_s2: (slip - slip_from) / 0.5,
        closed_form_rad_s2: (t_f - t_c_star) / i_f - n * a_d,
        accel_error_mps2: (accel - desired).abs(),
        final_slip_rad_s: slip,
        clutch_work_j: work,
    })
}

/// The finding over a few gains and the gain schedule.
pub fn study() -> anyhow::Result<Vec<SlipRun>> {
    let mut out = Vec::new();
    for k in [200.0, 600.0, 1800.0] {
        out.push(run(ControllerKind::Linear, k)?);
    }
    out.push(run(ControllerKind::GainScheduled, 600.0)?);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 19: under the I-type law, once a = a_d the slip rate does not
    /// depend on K (nor on the schedule), and equals the closed form.
    #[test]
    fn slip_rate_does_not_depend_on_k_once_a_equals_a_d() {
        let runs = study().unwrap();
        for r in &runs {
            println!("{r:?}");
            assert!(r.accel_error_mps2 < 1e-6, "a = a_d not reached: {r:?}");
            assert!(
                (r.slip_rate_rad_s2 - r.closed_form_rad_s2).abs() < 1e-6,
                "slip rate vs closed form: {r:?}"
            );
            assert!(r.final_slip_rad_s > 1.0, "the clutch still slips: {r:?}");
        }
        for w in runs.windows(2) {
            assert!(
                (w[0].slip_rate_rad_s2 - w[1].slip_rate_rad_s2).abs() < 1e-6,
                "slip rate depends on K: {:?} vs {:?}",
                w[0],
                w[1]
            );
        }
        // The transient sets the slip left over, and so the wear: a larger
        // constant K leaves less ...
        assert!(runs[0].final_slip_rad_s > 2.0 * runs[1].final_slip_rad_s);
        assert!(runs[1].final_slip_rad_s > 2.0 * runs[2].final_slip_rad_s);
        // ... but eq. 51 raises K only after the transient: the same slip
        // and the same wear as constant K = 600.
        let (lin, sched) = (&runs[1], &runs[3]);
        assert!((sched.final_slip_rad_s / lin.final_slip_rad_s - 1.0).abs() < 1e-3);
        assert!((sched.clutch_work_j / lin.clutch_work_j - 1.0).abs() < 1e-3);
    }
}
