//! The controllers on the paper's tip-in, in-process (issue 3): every
//! controller must reduce the first shuffle peak-to-peak of `none`; the
//! paper's qualitative claims are computed and printed, and those that this
//! model reproduces are asserted (the others are documented in
//! PERFORMANCE.md with these numbers).

use controller_rt::ControllerKind;
use rigs::metrics::Metrics;
use rigs::spec::RunSpec;

fn run(controller: &str, sets: &[&str]) -> Metrics {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let spec = RunSpec::resolve("tip-in", Some(controller), &sets).unwrap();
    rigs::inprocess::run(&spec, 1).unwrap().metrics(spec.params.sim.tick_s)
}

#[test]
fn every_controller_reduces_the_first_shuffle_peak_to_peak() {
    let none = run("none", &[]);
    let p2p_none = none.accel_p2p_first_mps2.unwrap();
    println!("{:<16} {:>9} {:>9} {:>9} {:>10} {:>9}", "controller", "p2p", "overshoot", "settling", "work [J]", "slip [rad]");
    for kind in ControllerKind::ALL {
        let m = run(kind.name(), &[]);
        println!(
            "{:<16} {:>9.3} {:>9.1} {:>9.2} {:>10.1} {:>9.2}",
            kind.name(), m.accel_p2p_first_mps2.unwrap_or(f64::NAN), m.accel_overshoot_pct.unwrap_or(f64::NAN),
            m.settling_time_s.unwrap_or(f64::NAN), m.clutch_work_j, m.clutch_slip_rad
        );
        if kind != ControllerKind::None {
            let p2p = m.accel_p2p_first_mps2.unwrap();
            assert!(p2p < p2p_none, "{} does not reduce the shuffle: {p2p} vs none {p2p_none}", kind.name());
        }
    }
    // The baseline really shows shunt and shuffle.
    assert!(p2p_none > 0.3 && none.accel_overshoot_pct.unwrap() > 20.0);
    assert!(none.clutch_work_j < 1.0, "a clamped clutch does not slip");
}

#[test]
fn paper_qualitative_results() {
    let rule = run("rule-based", &[]);
    let pulse = run("pulse", &[]);
    let linear = run("linear", &[]);
    let gs = run("gain-scheduled", &[]);
    let settle = |m: &Metrics| m.settling_time_s.unwrap();
    // 1. Linear has the best acceleration response of the three (settling, time to 90 %).
    let linear_best = settle(&linear) <= settle(&rule) && settle(&linear) <= settle(&pulse);
    println!("linear settles fastest: {linear_best} (linear {:.2} s, rule-based {:.2} s, pulse {:.2} s)", settle(&linear), settle(&rule), settle(&pulse));
    assert!(linear_best);
    // 2. Pulse has the least wear of the three — does NOT reproduce here (printed).
    println!("pulse least wear: {} (pulse {:.0} J, rule-based {:.0} J, linear {:.0} J)",
        pulse.clutch_work_j < rule.clutch_work_j && pulse.clutch_work_j < linear.clutch_work_j, pulse.clutch_work_j, rule.clutch_work_j, linear.clutch_work_j);
    // 3. Fig. 20: larger K gives more overshoot but less slip (ends of the paper's range).
    let low = run("linear", &["controller.gain=200"]);
    let high = run("linear", &["controller.gain=1200"]);
    println!("K=200: overshoot {:.1} %, slip {:.1} rad; K=1200: overshoot {:.1} %, slip {:.1} rad",
        low.accel_overshoot_pct.unwrap(), low.clutch_slip_rad, high.accel_overshoot_pct.unwrap(), high.clutch_slip_rad);
    assert!(high.accel_overshoot_pct.unwrap() > low.accel_overshoot_pct.unwrap());
    assert!(high.clutch_slip_rad < low.clutch_slip_rad);
    // 4. The gain schedule reduces the wear of constant K at similar
    //    oscillation (asserted); the paper's "by half" does not reproduce
    //    here (the factor is printed and documented).
    let (gs_p2p, lin_p2p) = (gs.accel_p2p_first_mps2.unwrap(), linear.accel_p2p_first_mps2.unwrap());
    println!("gain schedule: wear {:.0} J vs linear {:.0} J (factor {:.2}; paper: ~0.5), p2p {gs_p2p:.3} vs {lin_p2p:.3}",
        gs.clutch_work_j, linear.clutch_work_j, gs.clutch_work_j / linear.clutch_work_j);
    assert!(gs.clutch_work_j < linear.clutch_work_j);
    assert!((gs_p2p - lin_p2p).abs() <= 0.25 * lin_p2p);
}

#[test]
fn compare_and_sweep_are_deterministic() {
    let a = rigs::inprocess::run(&RunSpec::resolve("tip-in", Some("gain-scheduled"), &[]).unwrap(), 1).unwrap();
    let b = rigs::inprocess::run(&RunSpec::resolve("tip-in", Some("gain-scheduled"), &[]).unwrap(), 1).unwrap();
    assert_eq!(a.plant.len(), b.plant.len());
    for (x, y) in a.plant.iter().zip(&b.plant) {
        assert_eq!(x.vehicle_accel_mps2.to_bits(), y.vehicle_accel_mps2.to_bits());
        assert_eq!(x.clutch_work_j.to_bits(), y.clutch_work_j.to_bits());
    }
    // The CLI outputs, twice.
    let rig = env!("CARGO_BIN_EXE_rig");
    let dir = tempfile::tempdir().unwrap();
    let mut outputs = Vec::new();
    for i in 0..2 {
        let out = dir.path().join(format!("sweep{i}"));
        let st = std::process::Command::new(rig)
            .args(["sweep", "tip-in", "--controller", "linear", "--param", "controller.gain=400:800:200", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
        outputs.push(std::fs::read_to_string(out.join("sweep.json")).unwrap());
        let cmp = dir.path().join(format!("cmp{i}"));
        let st = std::process::Command::new(rig)
            .args(["compare", "tip-in", "--controllers", "none,rule-based,linear", "--out"])
            .arg(&cmp)
            .output()
            .unwrap();
        assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
        outputs.push(std::fs::read_to_string(cmp.join("compare.json")).unwrap());
        assert!(cmp.join("compare.md").exists() && cmp.join("compare.png").exists());
    }
    assert_eq!(outputs[0], outputs[2], "sweep.json differs between runs");
    assert_eq!(outputs[1], outputs[3], "compare.json differs between runs");
}

#[test]
fn model_json_has_the_spec_keys_and_the_paper_values() {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_rig")).args(["model", "--gear", "2", "--json"]).output().unwrap();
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
        .args(["run", "tip-in", "--mode", "inprocess", "--csv", "--plots", "--quiet", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(st.status.success(), "{}", String::from_utf8_lossy(&st.stderr));
    let plant = std::fs::read_to_string(out.join("plant_1khz.csv")).unwrap();
    assert_eq!(plant.lines().count(), 10_001, "header + one row per plant tick");
    assert!(plant.lines().next().unwrap().contains("vehicle_accel [m/s^2]"));
    let ctrl = std::fs::read_to_string(out.join("controller_100hz.csv")).unwrap();
    assert_eq!(ctrl.lines().count(), 1_001);
    let png = std::fs::read(out.join("figure.png")).unwrap();
    assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n");
    let summary: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["mode"], "inprocess");
    assert_eq!(summary["trace"]["samples"], 10_000);
}

/// The hand-back to N_0 must not cause a second shunt: the lock-up bump
/// stays well under the first overshoot of the uncontrolled tip-in.
#[test]
fn hand_back_causes_no_second_shunt() {
    let spec = RunSpec::resolve("tip-in", Some("none"), &[]).unwrap();
    let none = rigs::inprocess::run(&spec, 1).unwrap();
    let fin = |a: &[f64]| a[a.len() - 500..].iter().sum::<f64>() / 500.0;
    let accel = |t: &rigs::inprocess::RunTrace| t.plant.iter().map(|p| p.vehicle_accel_mps2).collect::<Vec<_>>();
    let a_none = accel(&none);
    let shunt = a_none[6000..].iter().cloned().fold(f64::MIN, f64::max) - fin(&a_none);
    for name in ["rule-based", "pulse", "linear", "gain-scheduled", "input-shaping"] {
        let spec = RunSpec::resolve("tip-in", Some(name), &[]).unwrap();
        let t = rigs::inprocess::run(&spec, 1).unwrap();
        let a = accel(&t);
        let start = t.controller.iter().find(|c| c.mode == 2).map(|c| c.header.tick as usize).expect("a hand-back happens");
        let ended = t.controller.iter().rev().find(|c| c.mode == 2).map(|c| c.header.tick as usize).unwrap();
        let bump = a[start..].iter().cloned().fold(f64::MIN, f64::max) - fin(&a);
        println!("{name:<15} hand-back {:.2}–{:.2} s, bump {bump:.3} m/s² (uncontrolled shunt {shunt:.3})", start as f64 * 1e-3, ended as f64 * 1e-3);
        assert!(bump < 0.5 * shunt, "{name}: hand-back bump {bump} vs shunt {shunt}");
        assert_eq!(t.commands.last().unwrap().clamp_force_cmd_n, 4000.0, "{name} hands back to N_0");
    }
}
