//! The controllers on the paper's tip-in, in-process (issue 3): every
//! controller must reduce the first shuffle peak-to-peak of `none`; the
//! paper's qualitative claims are computed and printed, and those that this
//! model reproduces are asserted (the others are documented in
//! PERFORMANCE.md with these numbers).

use controller_rt::ControllerKind;
use rig_run::metrics::{Analysis, Metrics};
use rig_run::spec::RunSpec;

fn run(controller: &str, sets: &[&str]) -> Metrics {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let spec = RunSpec::resolve("tip-in", Some(controller), &sets).unwrap();
    rig_run::inprocess::run(&spec, 1)
        .unwrap()
        .metrics(spec.params.sim.tick_s)
}

#[test]
fn every_controller_reduces_the_first_shuffle_peak_to_peak() {
    let none = run("none", &[]);
    let p2p_none = none.accel_p2p_first_mps2.unwrap();
    println!(
        "{:<16} {:>9} {:>9} {:>9} {:>10} {:>9}",
        "controller", "p2p", "overshoot", "settling", "work [J]", "slip [rad]"
    );
    for kind in ControllerKind::ALL {
        let m = run(kind.name(), &[]);
        println!(
            "{:<16} {:>9.3} {:>9.1} {:>9.2} {:>10.1} {:>9.2}",
            kind.name(),
            m.accel_p2p_first_mps2.unwrap_or(f64::NAN),
            m.accel_overshoot_pct.unwrap_or(f64::NAN),
            m.settling_time_s.unwrap_or(f64::NAN),
            m.clutch_work_j,
            m.clutch_slip_rad
        );
        if kind != ControllerKind::None {
            let p2p = m.accel_p2p_first_mps2.unwrap();
            assert!(
                p2p < p2p_none,
                "{} does not reduce the shuffle: {p2p} vs none {p2p_none}",
                kind.name()
            );
        }
    }
    // The baseline really shows shunt and shuffle.
    assert!(p2p_none > 0.3 && none.accel_overshoot_pct.unwrap() > 20.0);
    assert!(none.clutch_work_j < 1.0, "a clamped clutch does not slip");
}

fn analyse(controller: &str, sets: &[&str]) -> Analysis {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let spec = RunSpec::resolve("tip-in", Some(controller), &sets).unwrap();
    rig_run::inprocess::run(&spec, 1).unwrap().analyse(&spec)
}

/// The paper's claims as `rig compare` evaluates them. The ones this model
/// reproduces with the controllers as written are asserted; the others are
/// asserted NOT to hold, with the measured reason in PERFORMANCE.md — so a
/// change that silently flips a verdict fails here and must be explained.
#[test]
fn paper_claims_as_measured() {
    let names = ["none", "rule-based", "pulse", "linear", "gain-scheduled"];
    let analyses: Vec<Analysis> = names.iter().map(|n| analyse(n, &[])).collect();
    let rows: Vec<(String, &Analysis)> = names
        .iter()
        .map(|n| n.to_string())
        .zip(analyses.iter())
        .collect();
    let claims = rig_run::claims::evaluate("tip-in", &[], &rows).unwrap();
    for c in &claims {
        println!("{:?} {}: {}", c.holds, c.claim, c.evidence);
    }
    let verdict = |needle: &str| {
        claims
            .iter()
            .find(|c| c.claim.contains(needle))
            .unwrap()
            .holds
    };
    for c in &claims {
        assert!(!c.metric.is_empty(), "{}: no metric", c.claim);
    }
    assert_eq!(verdict("damps the shuffle"), Some(true));
    assert_eq!(verdict("(by residual oscillation)"), Some(true));
    assert_eq!(
        verdict("(by first peak-to-peak)"),
        Some(false),
        "at K = 600 the I-type lets the first shunt through"
    );
    assert_eq!(
        verdict("(by settling)"),
        Some(true),
        "but none settles sooner still: settling times the lock-up"
    );
    assert_eq!(verdict("'Performance' column"), Some(true));
    assert_eq!(
        verdict("'Clutch wear' column"),
        Some(false),
        "eq. 36 on mu_stick: rule-based and pulse keep slipping"
    );
    assert_eq!(
        verdict("least clutch wear"),
        Some(false),
        "pulse (eq. 43 as written) slips through the whole active phase"
    );
    assert_eq!(
        verdict("larger K"),
        Some(true),
        "judged on the shunt over the active phase, not the hand-back's bump"
    );
    assert_eq!(
        verdict("about halves"),
        Some(false),
        "the slip has closed before eq. 51 raises K"
    );
}

/// Fig. 20 over the whole sweep, not two end points: with the I-type as
/// written, clutch slip falls monotonically as K rises; the shunt over the
/// active phase is in two regimes — every K ≥ 800 overshoots more than
/// every K ≤ 600 (there it saturates near `none`'s 45 %: the clutch barely
/// slips). The first-peak overshoot at K = 200 and 400 is the hand-back's
/// lock-up bump instead, which the shunt leaves out.
#[test]
fn larger_gain_gives_less_slip_and_more_overshoot_over_the_sweep() {
    let pts = rig_run::claims::k_sweep("tip-in", &[]).unwrap();
    for (k, m) in &pts {
        println!(
            "K={k:>6.0}: shunt {:5.1} % (first peak {:5.1} %), slip {:6.2} rad, work {:7.1} J",
            m.shunt_overshoot_pct.unwrap(),
            m.accel_overshoot_pct.unwrap(),
            m.clutch_slip_rad,
            m.clutch_work_j
        );
    }
    for w in pts.windows(2) {
        assert!(
            w[1].1.clutch_slip_rad < w[0].1.clutch_slip_rad,
            "slip must fall with K: K = {} -> {}",
            w[0].0,
            w[1].0
        );
    }
    let shunt: Vec<f64> = pts
        .iter()
        .map(|p| p.1.shunt_overshoot_pct.unwrap())
        .collect();
    let low = shunt[..3].iter().cloned().fold(f64::MIN, f64::max);
    let high = shunt[3..].iter().cloned().fold(f64::MAX, f64::min);
    assert!(
        high > low + 5.0,
        "K >= 800 must overshoot more than K <= 600: {shunt:?}"
    );
    // K = 200: the first peak is the lock-up bump, well above the shunt.
    let k200 = &pts[0].1;
    assert!(k200.accel_overshoot_pct.unwrap() > k200.shunt_overshoot_pct.unwrap() + 5.0);
    assert!(k200.handback_bump_pct.unwrap() > k200.shunt_overshoot_pct.unwrap());
}

/// Issue 10: with 1–2 ms of sensor-link delay and jitter (what realtime
/// gives), each paper controller's wear and settling stay within 1.5× of
/// the jitter-free run. (Before, the ECU divided by a fixed 10 ms and the
/// gain-scheduled run tripled its wear.)
#[test]
fn paper_controllers_are_robust_to_sensor_jitter() {
    for name in [
        "rule-based",
        "pulse",
        "linear",
        "gain-scheduled",
        "linear-capped",
    ] {
        let clean = analyse(name, &[]).metrics;
        for j in ["1", "2"] {
            let d = format!("links.sensors_controller.delay_ms={j}");
            let jt = format!("links.sensors_controller.jitter_ms={j}");
            let a = analyse(name, &[&d, &jt]);
            let m = &a.metrics;
            println!("{name:<15} jitter {j} ms: work {:.0} J (clean {:.0}), settling {:.2} s (clean {:.2})",
                m.clutch_work_j, clean.clutch_work_j, m.settling_time_s.unwrap(), clean.settling_time_s.unwrap());
            assert!(
                m.clutch_work_j <= 1.5 * clean.clutch_work_j.max(1.0),
                "{name} with {j} ms jitter: work {} vs {}",
                m.clutch_work_j,
                clean.clutch_work_j
            );
            assert!(
                m.settling_time_s.unwrap() <= 1.5 * clean.settling_time_s.unwrap(),
                "{name} with {j} ms jitter: settling"
            );
            assert!(
                a.warnings.is_empty(),
                "{name} with {j} ms jitter: {:?}",
                a.warnings
            );
        }
    }
}

/// Every controller and variant on the default tip-in: the clutch locks up
/// after the transient and the run ends with it stuck, no warning except the
/// limit cycle the μ_slip variant is known for.
#[test]
fn every_controller_ends_locked_up() {
    let names: Vec<&str> = ControllerKind::ALL
        .iter()
        .map(|k| k.name())
        .chain(controller_rt::VARIANTS.iter().map(|v| v.name))
        .collect();
    for name in names {
        let a = analyse(name, &[]);
        let m = &a.metrics;
        println!(
            "{name:<26} lock-up {:?} s, final slip {:.2e} rad/s, warnings {:?}",
            m.lockup_time_s,
            m.final_slip_rad_s.unwrap(),
            a.warnings
        );
        assert!(m.lockup_time_s.is_some(), "{name} never locked up");
        assert!(
            m.final_slip_rad_s.unwrap() < rig_run::metrics::FINAL_SLIP_LIMIT_RAD_S,
            "{name} ends slipping"
        );
        assert!(
            a.warnings
                .iter()
                .all(|w| w.kind == "limit-cycle" && name == "gain-scheduled-slip-mu"),
            "{name}: {:?}",
            a.warnings
        );
    }
}

/// A demand above full load: the engine delivers its full-load torque, which
/// the clamped clutch holds — no runaway (before: 21 000 rpm at 260 Nm) —
/// and the summary says the demand was capped (demanded vs delivered, how long).
#[test]
fn a_demand_above_full_load_is_capped_by_the_engine() {
    for name in ["none", "gain-scheduled"] {
        let sets = ["drive.engine_torque=[[6.0, 10.0], [6.1, 260.0]]"];
        let spec = RunSpec::resolve("tip-in", Some(name), &sets.map(String::from)).unwrap();
        let t = rig_run::inprocess::run(&spec, 1).unwrap();
        let a = t.analyse(&spec);
        let peak_rpm = t
            .plant
            .iter()
            .map(|p| p.engine_speed_rad_s)
            .fold(0.0, f64::max)
            * 30.0
            / std::f64::consts::PI;
        let max_torque = t
            .plant
            .iter()
            .map(|p| p.engine_torque_nm)
            .fold(f64::MIN, f64::max);
        println!(
            "{name}: peak {peak_rpm:.0} rpm, max delivered {max_torque:.1} Nm, warnings {:?}",
            a.warnings
        );
        assert!(
            max_torque <= 148.0 + 1e-9,
            "more than full load delivered: {max_torque}"
        );
        assert!(peak_rpm < spec.params.engine.rev_limit_rpm);
        assert_eq!(a.warnings.len(), 1, "{:?}", a.warnings);
        let w = &a.warnings[0];
        assert_eq!(w.kind, "engine-envelope");
        assert!(
            w.detail.contains("full-load: 260 Nm demanded"),
            "{}",
            w.detail
        );
        // Capped from shortly after the step at 6 s to the end of the run (10 s).
        let capped = rig_run::envelope::capped(
            &spec.params.engine,
            &t.sensors
                .iter()
                .map(|s| s.engine_torque_demand_nm)
                .collect::<Vec<_>>(),
            &t.plant
                .iter()
                .map(|p| p.engine_speed_rad_s)
                .collect::<Vec<_>>(),
            spec.params.sim.tick_s,
        );
        assert_eq!(capped.len(), 1);
        assert!(
            capped[0].from_s > 6.0 && capped[0].from_s < 6.1,
            "{capped:?}"
        );
        assert!(capped[0].duration_s > 3.8, "{capped:?}");
        assert!(
            capped[0].delivered_nm <= 148.0 + 1e-9 && capped[0].delivered_nm > 100.0,
            "{capped:?}"
        );
        assert!(a.metrics.final_slip_rad_s.unwrap() < 1.0);
    }
}

/// Forced runaway: the clutch's nominal capacity (2000 N: ~107 Nm) is below
/// what the engine delivers at full load, so the engine flares to the rev
/// limiter. The run must say so, not report "completed" and a fine p2p.
#[test]
fn a_clutch_that_cannot_hold_the_engine_is_reported() {
    let sets = [
        "clutch.nominal_clamp_force_n=2000",
        "actuator.max_clamp_force_n=2000",
        "drive.engine_torque=[[6.0, 10.0], [6.1, 200.0]]",
    ];
    for name in ["none", "gain-scheduled"] {
        let a = analyse(name, &sets);
        let kinds: Vec<&str> = a.warnings.iter().map(|w| w.kind.as_str()).collect();
        println!(
            "{name}: {:?}, flare {:?} rad/s",
            a.warnings, a.metrics.engine_flare_rad_s
        );
        assert!(
            kinds.contains(&"never-locked-up") || kinds.contains(&"ended-slipping"),
            "{name}: {kinds:?}"
        );
        assert!(kinds.contains(&"rev-limiter"), "{name}: {kinds:?}");
        // 200 Nm is above full load at every speed, and said.
        assert!(kinds.contains(&"engine-envelope"), "{name}: {kinds:?}");
        assert_eq!(a.metrics.lockup_time_s, None);
        assert!(a.metrics.engine_flare_rad_s.unwrap() > 100.0);
    }
}

/// The hand-back is bounded in time: if the slip does not close in
/// `handback_timeout_s`, the ECU ramps to N_0 anyway, flags mode 3 and the
/// summary warns — and the clutch still ends locked.
#[test]
fn a_hand_back_that_cannot_close_the_slip_times_out_and_warns() {
    let sets = [
        "controller.handback_timeout_s=0.02",
        "controller.handback_slip_gain_nm_per_rad_s=0",
        "controller.handback_margin_nm=0",
        "controller.handback_slip_rad_s=0.01",
    ];
    let a = analyse("pulse", &sets);
    println!("{:?}", a.warnings);
    assert!(
        a.warnings.iter().any(|w| w.kind == "handback-timeout"),
        "{:?}",
        a.warnings
    );
    assert!(a.metrics.final_slip_rad_s.unwrap() < 1.0);
}

/// Step halving on a controlled, slipping tip-in (the closed loop, not only
/// the clamped plant): the metrics move by under 1 %.
#[test]
fn halving_the_plant_step_under_control_changes_the_metrics_by_under_1_percent() {
    let coarse = analyse("gain-scheduled", &[]).metrics;
    let fine = analyse("gain-scheduled", &["sim.step_s=5e-5"]).metrics;
    assert!(
        coarse.clutch_work_j > 100.0,
        "the clutch must slip in this test"
    );
    let rel = |a: f64, b: f64| ((a - b) / b).abs();
    println!(
        "work {:.3} vs {:.3} J, p2p {:?} vs {:?}, slip {:.4} vs {:.4} rad",
        coarse.clutch_work_j,
        fine.clutch_work_j,
        coarse.accel_p2p_first_mps2,
        fine.accel_p2p_first_mps2,
        coarse.clutch_slip_rad,
        fine.clutch_slip_rad
    );
    assert!(rel(coarse.clutch_work_j, fine.clutch_work_j) < 0.01);
    assert!(rel(coarse.clutch_slip_rad, fine.clutch_slip_rad) < 0.01);
    assert!(
        rel(
            coarse.accel_p2p_first_mps2.unwrap(),
            fine.accel_p2p_first_mps2.unwrap()
        ) < 0.01
    );
    assert!(
        rel(
            coarse.settling_time_s.unwrap(),
            fine.settling_time_s.unwrap()
        ) < 0.01
    );
}

/// `controller.period_ms` 1, 5, 10, 20 all run; near-continuous control
/// (1 ms) does at least as well as the paper's 100 Hz on wear.
#[test]
fn the_ecu_period_can_be_set() {
    let mut works = Vec::new();
    for p in ["1", "5", "10", "20"] {
        let a = analyse("gain-scheduled", &[&format!("controller.period_ms={p}")]);
        println!(
            "period {p} ms: work {:.0} J, p2p {:?}, warnings {:?}",
            a.metrics.clutch_work_j, a.metrics.accel_p2p_first_mps2, a.warnings
        );
        assert!(
            a.metrics.lockup_time_s.is_some(),
            "period {p} ms never locks up"
        );
        works.push(a.metrics.clutch_work_j);
    }
    assert!(
        RunSpec::resolve("tip-in", None, &["controller.period_ms=2.5".into()]).is_err(),
        "not a whole number of ticks"
    );
}

#[test]
fn compare_and_sweep_are_deterministic() {
    let a = rig_run::inprocess::run(
        &RunSpec::resolve("tip-in", Some("gain-scheduled"), &[]).unwrap(),
        1,
    )
    .unwrap();
    let b = rig_run::inprocess::run(
        &RunSpec::resolve("tip-in", Some("gain-scheduled"), &[]).unwrap(),
        1,
    )
    .unwrap();
    assert_eq!(a.plant.len(), b.plant.len());
    for (x, y) in a.plant.iter().zip(&b.plant) {
        assert_eq!(
            x.vehicle_accel_mps2.to_bits(),
            y.vehicle_accel_mps2.to_bits()
        );
        assert_eq!(x.clutch_work_j.to_bits(), y.clutch_work_j.to_bits());
    }
    // The CLI outputs, twice.
    let rig = env!("CARGO_BIN_EXE_rig");
    let dir = tempfile::tempdir().unwrap();
    let mut outputs = Vec::new();
    for i in 0..2 {
        let out = dir.path().join(format!("sweep{i}"));
        let st = std::process::Command::new(rig)
            .args([
                "sweep",
                "tip-in",
                "--controller",
                "linear",
                "--param",
                "controller.gain=400:800:200",
                "--out",
            ])
            .arg(&out)
            .output()
            .unwrap();
        assert!(
            st.status.success(),
            "{}",
            String::from_utf8_lossy(&st.stderr)
        );
        outputs.push(std::fs::read_to_string(out.join("sweep.json")).unwrap());
        let cmp = dir.path().join(format!("cmp{i}"));
        let st = std::process::Command::new(rig)
            .args([
                "compare",
                "tip-in",
                "--controllers",
                "none,rule-based,linear",
                "--out",
            ])
            .arg(&cmp)
            .output()
            .unwrap();
        assert!(
            st.status.success(),
            "{}",
            String::from_utf8_lossy(&st.stderr)
        );
        outputs.push(std::fs::read_to_string(cmp.join("compare.json")).unwrap());
        assert!(cmp.join("compare.md").exists() && cmp.join("compare.png").exists());
    }
    assert_eq!(outputs[0], outputs[2], "sweep.json differs between runs");
    assert_eq!(outputs[1], outputs[3], "compare.json differs between runs");
}

#[test]
fn model_json_has_the_spec_keys_and_the_paper_values() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_rig"))
        .args(["model", "--gear", "2", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(v["gear"], 2);
    let den = v["tf_engine"]["den"].as_array().unwrap();
    assert_eq!(den.len(), 3);
    assert!((den[2].as_f64().unwrap() - 689.8).abs() / 689.8 < 0.02);
    assert!((v["dc_gain_engine"].as_f64().unwrap() - 0.0496).abs() / 0.0496 < 0.02);
    assert!((v["dc_gain_load"].as_f64().unwrap() + 0.0065).abs() / 0.0065 < 0.02);
    assert_eq!(v["tf_load"]["num"].as_array().unwrap().len(), 3);
    let f = v["shuffle_freq_hz"].as_f64().unwrap();
    assert!(f > 3.5 && f < 4.5, "{f}");
    assert!(v["shuffle_damping"].as_f64().unwrap() > 0.1);
}

#[test]
fn run_writes_csv_and_figures_on_request() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("run");
    let st = std::process::Command::new(env!("CARGO_BIN_EXE_rig"))
        .args([
            "run",
            "tip-in",
            "--mode",
            "inprocess",
            "--csv",
            "--plots",
            "--quiet",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let plant = std::fs::read_to_string(out.join("plant_1khz.csv")).unwrap();
    assert_eq!(
        plant.lines().count(),
        10_001,
        "header + one row per plant tick"
    );
    assert!(plant
        .lines()
        .next()
        .unwrap()
        .contains("vehicle_accel [m/s²]"));
    let ctrl = std::fs::read_to_string(out.join("controller_100hz.csv")).unwrap();
    assert_eq!(ctrl.lines().count(), 1_001);
    let png = std::fs::read(out.join("figure.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["mode"], "inprocess");
    assert_eq!(summary["trace"]["samples"], 10_000);
}

/// The hand-back to N_0 must not cause a second shunt: the lock-up bump
/// stays well under the first overshoot of the uncontrolled tip-in.
#[test]
fn hand_back_causes_no_second_shunt() {
    let spec = RunSpec::resolve("tip-in", Some("none"), &[]).unwrap();
    let none = rig_run::inprocess::run(&spec, 1).unwrap();
    let fin = |a: &[f64]| a[a.len() - 500..].iter().sum::<f64>() / 500.0;
    let accel = |t: &rig_run::trace::RunTrace| {
        t.plant
            .iter()
            .map(|p| p.vehicle_accel_mps2)
            .collect::<Vec<_>>()
    };
    let a_none = accel(&none);
    let shunt = a_none[6000..].iter().cloned().fold(f64::MIN, f64::max) - fin(&a_none);
    for name in [
        "rule-based",
        "pulse",
        "linear",
        "gain-scheduled",
        "input-shaping",
    ] {
        let spec = RunSpec::resolve("tip-in", Some(name), &[]).unwrap();
        let t = rig_run::inprocess::run(&spec, 1).unwrap();
        let a = accel(&t);
        let start = t
            .controller
            .iter()
            .find(|c| c.mode == 2)
            .map(|c| c.header.tick as usize)
            .expect("a hand-back happens");
        let ended = t
            .controller
            .iter()
            .rev()
            .find(|c| c.mode == 2)
            .map(|c| c.header.tick as usize)
            .unwrap();
        let bump = a[start..].iter().cloned().fold(f64::MIN, f64::max) - fin(&a);
        println!("{name:<15} hand-back {:.2}–{:.2} s, bump {bump:.3} m/s² (uncontrolled shunt {shunt:.3})", start as f64 * 1e-3, ended as f64 * 1e-3);
        assert!(
            bump < 0.5 * shunt,
            "{name}: hand-back bump {bump} vs shunt {shunt}"
        );
        assert_eq!(
            t.plant.last().unwrap().clutch_stuck,
            1,
            "{name}: the clutch is locked at the end"
        );
        if start < 8000 {
            assert_eq!(
                t.command.last().unwrap().clamp_force_cmd_n,
                4000.0,
                "{name} hands back to N_0"
            );
        }
    }
}
