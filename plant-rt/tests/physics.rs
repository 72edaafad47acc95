//! Physics verification of the driveline model against closed forms, the
//! paper's simplified model, energy balance and step-size convergence.

use nalgebra::{Vector2, Vector3};
use plant_rt::params::{apply_override, DrivelineParams};
use plant_rt::{
    driveline_at, Driveline, OperatingPoint, PlantInputs, SimplifiedModel, TorqueProfile,
};

fn params_with(sets: &[&str]) -> DrivelineParams {
    let mut doc = DrivelineParams::default_value();
    for s in sets {
        apply_override(&mut doc, s).unwrap();
    }
    DrivelineParams::from_value(doc).unwrap()
}

fn tip_in_profile() -> TorqueProfile {
    TorqueProfile(vec![[6.0, 10.0], [6.1, 90.0]])
}

/// Run a scenario with constant clamp force; returns per-tick vehicle accel.
fn run(
    p: &DrivelineParams,
    gear: u32,
    profile: &TorqueProfile,
    secs: f64,
    clamp: impl Fn(f64) -> f64,
) -> (Driveline, Vec<f64>) {
    let op = OperatingPoint {
        gear,
        engine_torque_nm: profile.initial(),
        vehicle_speed_mps: None,
        road_gradient_rad: 0.0,
        clamp_force_n: clamp(0.0),
    };
    let (mut d, _) = driveline_at(p, &op).unwrap();
    let ticks = (secs / p.sim.tick_s).round() as usize;
    let mut accel = Vec::with_capacity(ticks);
    for k in 0..ticks {
        let t = k as f64 * p.sim.tick_s;
        let u = PlantInputs {
            engine_torque_nm: profile.at(t),
            clamp_force_n: clamp(t),
            road_gradient_rad: 0.0,
        };
        d.step(&u);
        assert!(d.state().is_finite(), "non-finite state at tick {k}");
        accel.push(d.outputs(&u).vehicle_accel_mps2);
    }
    (d, accel)
}

/// First peak after `from` and the following trough, on a signal sampled at 1 kHz.
fn first_peak_and_p2p(a: &[f64], from: usize) -> (f64, f64) {
    let seg = &a[from..];
    let mut i = 1;
    while i + 1 < seg.len()
        && !(seg[i] >= seg[i - 1] && seg[i] > seg[i + 1] && seg[i] > seg[0] + 0.05)
    {
        i += 1;
    }
    let peak = seg[i];
    let mut j = i + 1;
    while j + 1 < seg.len() && !(seg[j] <= seg[j - 1] && seg[j] < seg[j + 1]) {
        j += 1;
    }
    (peak, peak - seg[j])
}

/// Shuffle frequency from the spacing of the first three local maxima after `from`.
fn oscillation_freq_hz(a: &[f64], from: usize, dt: f64) -> f64 {
    let seg = &a[from..];
    let peaks: Vec<usize> = (1..seg.len() - 1)
        .filter(|&k| seg[k] > seg[k - 1] && seg[k] >= seg[k + 1])
        .take(3)
        .collect();
    assert!(peaks.len() == 3, "too few oscillations: {peaks:?}");
    2.0 / ((peaks[2] - peaks[0]) as f64 * dt)
}

#[test]
fn all_simplifications_reproduce_the_section_2_6_model() {
    // The 3-state model neglects disc and transmission inertia and b_t.
    let p = params_with(&[
        "model.clutch=rigid",
        "model.backlash=off",
        "model.tire=rigid",
        "model.resistance=off",
        "clutch.disc_inertia_kg_m2=0",
        "transmission.inertia_kg_m2=0",
        "transmission.damping_nm_s_per_rad=0",
    ]);
    let lin = SimplifiedModel::new(&p, 2).unwrap();
    let (t0, t1) = (10.0, 90.0);
    let op = OperatingPoint {
        gear: 2,
        engine_torque_nm: t0,
        vehicle_speed_mps: Some(10.0),
        road_gradient_rad: 0.0,
        clamp_force_n: 4000.0,
    };
    let (mut d, eq) = driveline_at(&p, &op).unwrap();
    let r = p.wheel.radius_m;
    // Linear model in deviation from the same uniformly accelerating start.
    let y0 = eq.vehicle_accel_mps2 / r;
    let ticks = 3000;
    let profile = TorqueProfile(vec![[0.5, t0], [0.6, t1]]);
    let mut plant = Vec::new();
    for k in 0..ticks {
        let t = k as f64 * 1e-3;
        let u = PlantInputs {
            engine_torque_nm: profile.at(t),
            clamp_force_n: 4000.0,
            road_gradient_rad: 0.0,
        };
        d.step(&u);
        plant.push(d.outputs(&u).wheel_accel_rad_s2);
    }
    // x1 preload: T_d = k_s x1 (no damping in steady state).
    let shaft_twist0 = {
        let ic = lin.lumped_inertia_kg_m2;
        ic * y0 / p.driveshaft.stiffness_nm_per_rad
    };
    let w0 = 10.0 / r;
    let x0 = Vector3::new(shaft_twist0, w0, lin.ratio * w0);
    let linear = lin.simulate(x0, 1e-4, ticks * 10, |t| {
        Vector2::new(profile.at((t / 1e-3).floor() * 1e-3), 0.0)
    });
    let mut sq = 0.0;
    for k in 0..ticks {
        let e = plant[k] - linear[k * 10 + 9];
        sq += e * e;
    }
    let rms = (sq / ticks as f64).sqrt();
    let amplitude = (t1 - t0) * lin.dc_gain_engine();
    println!(
        "RMS difference {rms:.3e} rad/s² = {:.4} % of the step amplitude {amplitude:.3} rad/s²",
        100.0 * rms / amplitude
    );
    assert!(rms / amplitude < 0.01);
}

#[test]
fn steady_cruise_matches_closed_form_traction_equals_resistance() {
    let p = DrivelineParams::default();
    let (gear, torque) = (4, 60.0);
    let n = p.gear_ratio(gear).unwrap();
    let r = p.wheel.radius_m;
    let v = &p.vehicle;
    // n·T/r = ½ρC_dA v² + (b_t/r²)·v + f_R·m·g   (slip and tanh fade negligible)
    let a = 0.5 * v.air_density_kg_m3 * v.drag_coefficient * v.frontal_area_m2;
    let b = p.transmission.damping_nm_s_per_rad / (r * r);
    let c = v.rolling_resistance * v.mass_kg * v.gravity_mps2 - n * torque / r;
    let closed = (-b + (b * b - 4.0 * a * c).sqrt()) / (2.0 * a);
    // Start 5 % too fast and let it settle.
    let op = OperatingPoint {
        gear,
        engine_torque_nm: torque,
        vehicle_speed_mps: Some(1.05 * closed),
        road_gradient_rad: 0.0,
        clamp_force_n: 4000.0,
    };
    let (mut d, _) = driveline_at(&p, &op).unwrap();
    let u = PlantInputs {
        engine_torque_nm: torque,
        clamp_force_n: 4000.0,
        road_gradient_rad: 0.0,
    };
    for _ in 0..250_000 {
        d.step(&u);
    }
    let settled = d.state().vehicle_speed_mps();
    println!("closed form {closed:.3} m/s, simulated {settled:.3} m/s");
    assert!(((settled - closed) / closed).abs() < 0.005);
    // The equilibrium solver itself lands on it directly.
    let op = OperatingPoint {
        vehicle_speed_mps: None,
        ..op
    };
    let (_, eq) = driveline_at(&p, &op).unwrap();
    let v_eq = eq.state.vehicle_speed_mps();
    assert!(
        ((v_eq - closed) / closed).abs() < 0.005,
        "{v_eq} vs {closed}"
    );
}

#[test]
fn equilibrium_start_has_no_transient() {
    let p = DrivelineParams::default();
    let profile = TorqueProfile(vec![[0.0, 10.0]]);
    let (d, accel) = run(&p, 2, &profile, 2.0, |_| 4000.0);
    let max = accel.iter().fold(0.0_f64, |m, a| m.max(a.abs()));
    println!(
        "max |accel| at constant 10 Nm from equilibrium: {max:.2e} m/s²; speed {:.3} m/s",
        d.state().vehicle_speed_mps()
    );
    assert!(max < 1e-3, "start-up transient {max} m/s²");
}

fn energy_check(clamp: impl Fn(f64) -> f64 + Copy, label: &str) -> f64 {
    let p = DrivelineParams::default();
    let profile = tip_in_profile();
    let op = OperatingPoint {
        gear: 2,
        engine_torque_nm: 10.0,
        vehicle_speed_mps: None,
        road_gradient_rad: 0.0,
        clamp_force_n: clamp(0.0),
    };
    let (d0, _) = driveline_at(&p, &op).unwrap();
    let e_kin0 = d0.kinetic_energy_j();
    let e_spring0 = d0.spring_energy_j(clamp(0.0));
    let (d, _) = run(&p, 2, &profile, 10.0, clamp);
    let s = d.state();
    let engine = s.engine_work_j();
    let kinetic = d.kinetic_energy_j() - e_kin0;
    let spring = d.spring_energy_j(clamp(10.0)) - e_spring0;
    let dissipated = s.clutch_work_j() + s.other_losses_j();
    let balance = engine - kinetic - spring - dissipated;
    println!("{label}: engine {engine:.1} J = kinetic {kinetic:.1} + spring {spring:.2} + clutch {:.1} + other {:.1}; residual {balance:.3} J ({:.4} % of engine work, {:.4} % of clutch work)",
        s.clutch_work_j(), s.other_losses_j(), 100.0 * balance / engine, 100.0 * balance / s.clutch_work_j().max(1e-12));
    assert!((balance / engine).abs() < 0.01);
    s.clutch_work_j()
}

#[test]
fn energy_balance_over_tip_in() {
    energy_check(|_| 4000.0, "clutch clamped");
    // With the clutch forced to slip during the transient (clamp force dips).
    energy_check(
        |t| {
            if (6.0..6.6).contains(&t) {
                1500.0
            } else {
                4000.0
            }
        },
        "clutch slipping",
    );
}

/// The balance must close to a small fraction of the clutch work itself,
/// not only of the (much larger) engine work: a plant that lost or
/// double-counted the friction work would pass the engine-normalised check
/// but fails this one.
#[test]
fn energy_balance_closes_to_a_fraction_of_the_clutch_work() {
    let p = DrivelineParams::default();
    let clamp = |t: f64| {
        if (6.0..6.6).contains(&t) {
            1500.0
        } else {
            4000.0
        }
    };
    let op = OperatingPoint {
        gear: 2,
        engine_torque_nm: 10.0,
        vehicle_speed_mps: None,
        road_gradient_rad: 0.0,
        clamp_force_n: clamp(0.0),
    };
    let (d0, _) = driveline_at(&p, &op).unwrap();
    let (d, _) = run(&p, 2, &tip_in_profile(), 10.0, clamp);
    let s = d.state();
    let stored = d.kinetic_energy_j() - d0.kinetic_energy_j() + d.spring_energy_j(clamp(10.0))
        - d0.spring_energy_j(clamp(0.0));
    let clutch = s.clutch_work_j();
    assert!(
        clutch > 100.0,
        "the clutch must really slip in this test: {clutch} J"
    );
    let residual = s.engine_work_j() - stored - clutch - s.other_losses_j();
    println!(
        "clutch work {clutch:.1} J, residual {residual:.4} J ({:.4} % of the clutch work)",
        100.0 * residual / clutch
    );
    assert!(
        (residual / clutch).abs() < 0.005,
        "residual {residual} J vs clutch work {clutch} J"
    );
}

/// A car at rest with the clutch open stays at rest whatever the engine
/// does (no torque leaks through an open clutch), and the engine spins up
/// exactly as its inertia says.
#[test]
fn open_clutch_at_standstill_does_not_move_the_car() {
    let p = DrivelineParams::default();
    let mut d = Driveline::new(&p, 1).unwrap();
    let w0 = 90.0;
    d.set_state(plant_rt::DrivelineState::standstill(w0));
    let torque = 40.0;
    let u = PlantInputs {
        engine_torque_nm: torque,
        clamp_force_n: 0.0,
        road_gradient_rad: 0.0,
    };
    let secs = 2.0;
    for _ in 0..(secs * 1000.0) as usize {
        d.step(&u);
    }
    let s = d.state();
    println!(
        "after {secs} s: v = {:.2e} m/s, engine {:.3} rad/s",
        s.vehicle_speed_mps(),
        s.engine_speed_rad_s()
    );
    assert!(
        s.vehicle_speed_mps().abs() < 1e-9,
        "the car moved: {} m/s",
        s.vehicle_speed_mps()
    );
    assert!(s.vehicle_position_m().abs() < 1e-9);
    let expected = w0 + torque / p.engine.flywheel_inertia_kg_m2 * secs;
    assert!(
        (s.engine_speed_rad_s() - expected).abs() < 1e-6 * expected,
        "engine {} vs {expected}",
        s.engine_speed_rad_s()
    );
}

#[test]
fn halving_the_step_changes_tip_in_metrics_by_under_1_percent() {
    let coarse = DrivelineParams::default();
    let fine = params_with(&["sim.step_s=5e-5"]);
    let (_, a1) = run(&coarse, 2, &tip_in_profile(), 8.0, |_| 4000.0);
    let (_, a2) = run(&fine, 2, &tip_in_profile(), 8.0, |_| 4000.0);
    let (pk1, pp1) = first_peak_and_p2p(&a1, 6000);
    let (pk2, pp2) = first_peak_and_p2p(&a2, 6000);
    println!("peak {pk1:.4} vs {pk2:.4} m/s², first p2p {pp1:.4} vs {pp2:.4} m/s²");
    assert!(((pk1 - pk2) / pk2).abs() < 0.01);
    assert!(((pp1 - pp2) / pp2).abs() < 0.01);
}

#[test]
fn tip_in_without_control_shows_shunt_and_shuffle() {
    let p = DrivelineParams::default();
    let (_, a) = run(&p, 2, &tip_in_profile(), 10.0, |_| 4000.0);
    let f = oscillation_freq_hz(&a, 6150, 1e-3);
    let (peak, p2p) = first_peak_and_p2p(&a, 6000);
    let settled = a[9500..].iter().sum::<f64>() / 500.0;
    println!("tip-in: shuffle {f:.2} Hz, first peak {peak:.3} m/s², first p2p {p2p:.3} m/s², settled {settled:.3} m/s²");
    assert!((2.0..=6.0).contains(&f), "shuffle frequency {f} Hz");
    assert!(
        peak > 1.2 * settled,
        "no shunt overshoot: peak {peak}, settled {settled}"
    );
}

#[test]
fn clutch_slips_at_eq3_capacity_and_resticks() {
    let p = DrivelineParams::default();
    let profile = TorqueProfile(vec![[0.0, 80.0]]);
    let op = OperatingPoint {
        gear: 2,
        engine_torque_nm: 80.0,
        vehicle_speed_mps: Some(15.0),
        road_gradient_rad: 0.0,
        clamp_force_n: 4000.0,
    };
    let (mut d, _) = driveline_at(&p, &op).unwrap();
    // Ramp the clamp force down to 1000 N (capacity ≈ 43–53 Nm < 80 Nm) over 0.5 s, hold, then back up.
    let clamp = |t: f64| {
        if t < 0.5 {
            4000.0 - 6000.0 * t
        } else if t < 1.5 {
            1000.0
        } else {
            (1000.0 + 6000.0 * (t - 1.5)).min(4000.0)
        }
    };
    let arm = p.clutch_torque_per_mu_n();
    let mut slipped = false;
    let mut restuck_at = None;
    for k in 0..4000 {
        let t = k as f64 * 1e-3;
        let u = PlantInputs {
            engine_torque_nm: profile.at(t),
            clamp_force_n: clamp(t),
            road_gradient_rad: 0.0,
        };
        d.step(&u);
        let o = d.outputs(&u);
        let slip = d.state().clutch_slip_speed_rad_s();
        if (1.0..1.5).contains(&t) {
            assert!(!o.clutch_stuck, "must slip at t={t}");
            let mu = p.clutch.mu_slip
                + (p.clutch.mu_stick - p.clutch.mu_slip)
                    * (-3.0 * slip.abs() / p.clutch.stribeck_speed_rad_s).exp();
            let expected = mu * 1000.0 * arm;
            assert!(
                (o.clutch_friction_torque_nm - expected).abs() < 1e-9 * expected,
                "{} vs {expected}",
                o.clutch_friction_torque_nm
            );
            assert!(slip > 0.0);
            slipped = true;
        }
        if t > 1.5 && restuck_at.is_none() && o.clutch_stuck && slip.abs() < 1e-2 {
            restuck_at = Some(t);
        }
    }
    assert!(slipped);
    let t = restuck_at.expect("clutch re-sticks once the capacity exceeds the torque again");
    println!(
        "clutch re-stuck at t = {t:.3} s, final slip {:.2e} rad/s",
        d.state().clutch_slip_speed_rad_s()
    );
    assert!(d.state().clutch_slip_speed_rad_s().abs() < 1e-3);
}

#[test]
fn backlash_transmits_nothing_inside_the_lash_and_never_pulls() {
    let p = DrivelineParams::default();
    let profile = TorqueProfile(vec![[1.0, -40.0], [1.15, 130.0]]);
    let op = OperatingPoint {
        gear: 2,
        engine_torque_nm: -40.0,
        vehicle_speed_mps: Some(12.0),
        road_gradient_rad: 0.0,
        clamp_force_n: 4000.0,
    };
    let (mut d, _) = driveline_at(&p, &op).unwrap();
    let alpha = 0.5 * p.driveshaft.backlash_rad;
    let (mut inside, mut crossed_neg, mut crossed_pos) = (0, false, false);
    for k in 0..3000 {
        let t = k as f64 * 1e-3;
        let u = PlantInputs {
            engine_torque_nm: profile.at(t),
            clamp_force_n: 4000.0,
            road_gradient_rad: 0.0,
        };
        d.step(&u);
        let o = d.outputs(&u);
        let th = d.state().shaft_twist_rad();
        if th.abs() <= alpha {
            assert_eq!(o.shaft_torque_nm, 0.0, "torque inside the lash at t={t}");
            inside += 1;
        }
        assert!(
            o.shaft_torque_nm * th >= 0.0,
            "pulling torque {} at twist {th}",
            o.shaft_torque_nm
        );
        crossed_neg |= th < -alpha;
        crossed_pos |= th > alpha;
    }
    println!("{inside} ticks inside the lash");
    assert!(
        crossed_neg && crossed_pos && inside > 0,
        "the ramp must traverse the lash"
    );
}

#[test]
fn drive_away_from_standstill_in_first_gear_is_finite_and_bounded() {
    let p = DrivelineParams::default();
    let mut d = Driveline::new(&p, 1).unwrap();
    d.set_state(plant_rt::DrivelineState::standstill(90.0));
    let mut max_slip = 0.0_f64;
    for k in 0..5000 {
        let t = k as f64 * 1e-3;
        // Clutch engages over 1.5 s while the engine delivers 40 Nm.
        let clamp = (t / 1.5).min(1.0) * 4000.0;
        let u = PlantInputs {
            engine_torque_nm: 40.0,
            clamp_force_n: clamp,
            road_gradient_rad: 0.0,
        };
        d.step(&u);
        assert!(d.state().is_finite(), "NaN at t={t}");
        max_slip = max_slip.max(d.state().clutch_slip_speed_rad_s().abs());
        let o = d.outputs(&u);
        assert!(o.vehicle_accel_mps2.is_finite() && o.tire_force_n.is_finite());
    }
    let s = d.state();
    println!("substeps per tick in gear 1: {}", d.substeps());
    println!(
        "after 5 s: v = {:.2} m/s, engine {:.1} rad/s, max slip {max_slip:.1} rad/s",
        s.vehicle_speed_mps(),
        s.engine_speed_rad_s()
    );
    assert!(max_slip < 200.0);
    assert!(s.vehicle_speed_mps() > 1.0, "the car must drive away");
    assert!(
        s.clutch_slip_speed_rad_s().abs() < 1.0,
        "clutch should have locked up"
    );
}

#[test]
fn car_at_rest_without_torque_stays_at_rest() {
    let p = DrivelineParams::default();
    let mut d = Driveline::new(&p, 1).unwrap();
    d.set_state(plant_rt::DrivelineState::standstill(0.0));
    let u = PlantInputs {
        engine_torque_nm: 0.0,
        clamp_force_n: 4000.0,
        road_gradient_rad: 0.0,
    };
    for _ in 0..3000 {
        d.step(&u);
    }
    assert!(
        d.state().vehicle_speed_mps().abs() < 1e-6,
        "{}",
        d.state().vehicle_speed_mps()
    );
}
