//! Every assessment kind on synthetic recordings: passes, fails and is
//! inconclusive; margins right in sign and size; where it was decided.

use super::eval::{evaluate_one, Verdict};
use super::*;

const DT: f64 = 1e-3;

/// `f(t)` sampled at 1 kHz on [0, until_s).
fn samples(until_s: f64, f: impl Fn(f64) -> f64) -> Samples {
    let n = (until_s / DT).round() as usize;
    let t_s: Vec<f64> = (0..n).map(|k| k as f64 * DT).collect();
    let v = t_s.iter().map(|&t| f(t)).collect();
    Samples { t_s, v }
}

/// A 10 s run cut at `until_s`: torque step at 2 s, an acceleration that
/// rings (decaying 4 Hz, amplitude 1 m/s² at the step) around 1.5 m/s²;
/// the clutch slips from 2.0 to 2.8 s; the clamp force sits at 2000 N
/// except a dip to 400 N at 5 s.
fn run(until_s: f64) -> Recorded {
    let mut r = Recorded {
        duration_s: 10.0,
        ..Default::default()
    };
    r.insert(
        "/sensors",
        "engine_torque_demand",
        samples(until_s, |t| if t < 2.0005 { 10.0 } else { 90.0 }),
    );
    r.insert(
        "/vehicle",
        "vehicle_accel",
        samples(until_s, |t| {
            if t < 2.0 {
                0.2
            } else {
                1.5 - (-(t - 2.0) * 1.5).exp()
                    * (2.0 * std::f64::consts::PI * 4.0 * (t - 2.0)).cos()
            }
        }),
    );
    r.insert(
        "/clutch",
        "clutch_slip_speed",
        samples(until_s, |t| if (2.0..2.8).contains(&t) { 5.0 } else { 0.0 }),
    );
    r.insert(
        "/clutch",
        "clutch_stuck",
        samples(until_s, |t| if (2.0..2.8).contains(&t) { 0.0 } else { 1.0 }),
    );
    r.insert(
        "/actuator",
        "clamp_force",
        samples(until_s, |t| {
            if (5.0..5.1).contains(&t) {
                400.0
            } else {
                2000.0
            }
        }),
    );
    r
}

fn one(toml_text: &str) -> Assessment {
    let v: toml::Value = toml::from_str(toml_text).unwrap();
    let list = parse_list("t.toml", &v["expect"]["signal"]).unwrap();
    assert_eq!(list.len(), 1);
    list.into_iter().next().unwrap()
}

fn close(a: Option<f64>, b: f64, tol: f64) -> bool {
    a.is_some_and(|a| (a - b).abs() <= tol)
}

fn eval(rec: &Recorded, text: &str) -> Outcome {
    evaluate_one(rec, &one(&format!("[[expect.signal]]\n{text}")))
}

#[test]
fn bounds_over_a_window_pass_fail_and_are_inconclusive() {
    // The ringing decays as exp(-1.5 (t - 2)): from event + 2 s on it is
    // below exp(-3) = 0.0498, so |a - 1.5| < 0.1 holds with margin ≈ 0.05.
    let damped =
        "always = \"|vehicle_accel - 1.5 m/s²| < 0.1 m/s²\"\nfrom = \"event + 2 s\"\nto = \"end\"";
    let o = eval(&run(10.0), damped);
    assert_eq!(o.verdict, Verdict::Pass, "{o:?}");
    // The worst sample is the first one of the window (2.0 + 2.0 s), where
    // the envelope is exp(-3) and cos(2π·4·2) = 1.
    assert!(close(o.margin, 0.1 - (-3.0f64).exp(), 1e-3), "{o:?}");
    assert!(close(o.at_s, 4.0, 2e-3), "{o:?}");
    assert_eq!(o.unit, "m/s²");
    assert_eq!(o.window_s, Some([4.0, 10.0]));
    // Too early a window fails, at the first overshoot, by how far it went out.
    let early = "always = \"|vehicle_accel - 1.5 m/s²| < 0.1 m/s²\"\nfrom = \"event + 0.2 s\"\nto = \"end\"";
    let o = eval(&run(10.0), early);
    assert_eq!(o.verdict, Verdict::Fail, "{o:?}");
    let worst = (-0.25f64 * 1.5).exp(); // the peak at 2.25 s: cos = 1
    assert!(close(o.margin, 0.1 - worst, 2e-3), "{o:?}");
    assert!(close(o.at_s, 2.25, 2e-3), "{o:?}");
    assert!(o.reason.contains("first violated"), "{o:?}");
    // A run cut at 6 s did not reach the window's end: never a pass ...
    let o = eval(&run(6.0), damped);
    assert_eq!(o.verdict, Verdict::Inconclusive, "{o:?}");
    assert!(o.reason.contains("before the window's end"), "{o:?}");
    assert!(o.margin.is_some_and(|m| m > 0.0), "{o:?}");
    // ... but a violation it did record is a fail.
    assert_eq!(eval(&run(6.0), early).verdict, Verdict::Fail);
    // A window it never entered is inconclusive too.
    let late = "always = \"clamp_force > 500 N\"\nfrom = \"7 s\"\nto = \"8 s\"";
    let o = eval(
        &run(6.0),
        &late.replace("clamp_force", "/actuator/clamp_force"),
    );
    assert_eq!(o.verdict, Verdict::Inconclusive, "{o:?}");
}

#[test]
fn final_is_the_runs_own_end_value() {
    let o = eval(
        &run(10.0),
        "always = \"|vehicle_accel - final| < 0.1 m/s²\"\nfrom = \"event + 2 s\"",
    );
    assert_eq!(o.verdict, Verdict::Pass, "{o:?}");
    // Without the end of the run there is no final value.
    let o = eval(
        &run(9.0),
        "always = \"|vehicle_accel - final| < 0.1 m/s²\"\nfrom = \"event + 2 s\"",
    );
    assert_eq!(o.verdict, Verdict::Inconclusive, "{o:?}");
    assert!(o.reason.contains("final value"), "{o:?}");
}

#[test]
fn never_and_eventually() {
    // The clamp force dips to 400 N for 0.1 s at 5 s.
    let never = "never = \"/actuator/clamp_force < 500 N\"";
    let o = eval(&run(10.0), never);
    assert_eq!(o.verdict, Verdict::Fail, "{o:?}");
    // −(largest margin of "< 500 N") = −(500 − 400) N.
    assert!(close(o.margin, -100.0, 1e-9), "{o:?}");
    assert!(close(o.at_s, 5.0, 2e-3), "{o:?}");
    let o = eval(&run(10.0), "never = \"/actuator/clamp_force < 300 N\"");
    assert_eq!(o.verdict, Verdict::Pass, "{o:?}");
    assert!(close(o.margin, 100.0, 1e-9), "{o:?}");
    assert_eq!(
        eval(&run(4.0), "never = \"/actuator/clamp_force < 300 N\"").verdict,
        Verdict::Inconclusive
    );

    let o = eval(
        &run(10.0),
        "eventually = \"clutch_stuck == 0\"\nfrom = \"event\"",
    );
    assert_eq!(o.verdict, Verdict::Pass, "{o:?}");
    assert!(close(o.at_s, 2.0, 2e-3), "{o:?}");
    // Never satisfied: by how far it stayed away, where it came closest.
    let o = eval(&run(10.0), "eventually = \"clutch_slip_speed > 6 rad/s\"");
    assert_eq!(o.verdict, Verdict::Fail, "{o:?}");
    assert!(close(o.margin, -1.0, 1e-9), "{o:?}");
    assert_eq!(
        eval(&run(1.5), "eventually = \"clutch_slip_speed > 6 rad/s\"").verdict,
        Verdict::Inconclusive
    );
}

#[test]
fn trigger_response_passes_fails_and_is_inconclusive() {
    // Slip (> 1 rad/s) starts at 2.0 s; stuck again at 2.8 s and stays.
    let ok = "when = \"|clutch_slip_speed| > 1 rad/s\"\nthen = \"clutch_stuck == 1\"\nwithin = \"1.5 s\"\nfor = \"1 s\"";
    let o = eval(&run(10.0), ok);
    assert_eq!(o.verdict, Verdict::Pass, "{o:?}");
    assert_eq!(o.triggers, Some(1));
    // The margin is on the delay, in seconds: stuck at 2.8 s, 0.8 s after
    // the trigger, 0.7 s before the deadline.
    assert_eq!(o.unit, "s");
    assert!(close(o.margin, 0.7, 1e-9), "{o:?}");
    assert!(close(o.at_s, 2.8, 2e-3), "{o:?}");
    assert!(close(
        o.robustness().map(|r| r.normalised()),
        0.7 / 1.5,
        1e-9
    ));
    // Within 0.5 s it is still slipping: 0.3 s late, decided at the deadline.
    let o = eval(&run(10.0), &ok.replace("1.5 s", "0.5 s"));
    assert_eq!(o.verdict, Verdict::Fail, "{o:?}");
    assert!(close(o.margin, -0.3, 1e-9), "{o:?}");
    assert!(close(o.at_s, 2.5, 1e-9), "{o:?}");
    // Cut at 2.5 s: the response was not yet due.
    let o = eval(&run(2.5), ok);
    assert_eq!(o.verdict, Verdict::Inconclusive, "{o:?}");
    // Cut at 2.7 s with a 0.5 s deadline: late by at least 0.2 s, a fail.
    let o = eval(
        &run(2.7),
        &ok.replace("1.5 s", "0.5 s").replace("1 s", "0 s"),
    );
    assert_eq!(o.verdict, Verdict::Fail, "{o:?}");
    assert!(close(o.margin, -0.2, 1e-9), "{o:?}");
    // A response on a value: the slip back below 0.5 rad/s within 1 s.
    let o = eval(
        &run(10.0),
        "when = \"clutch_slip_speed > 1 rad/s\"\nthen = \"clutch_slip_speed < 0.5 rad/s\"\nwithin = \"1 s\"",
    );
    assert_eq!(o.verdict, Verdict::Pass, "{o:?}");
    assert!(close(o.margin, 0.2, 1e-9), "{o:?}");
    // Never triggered: vacuously true, said so.
    let o = eval(
        &run(10.0),
        "when = \"clutch_slip_speed > 10 rad/s\"\nthen = \"clutch_stuck == 1\"\nwithin = \"1 s\"",
    );
    assert_eq!((o.verdict, o.triggers), (Verdict::Pass, Some(0)));
    assert!(o.reason.contains("never triggered"), "{o:?}");
}

#[test]
fn windows_relative_to_events() {
    let rec = run(10.0);
    assert!(close(rec.anchor(Anchor::Event).ok(), 2.0, 1e-9));
    assert!(close(rec.anchor(Anchor::Lockup).ok(), 2.8, 1e-9));
    // The slip window [event, lockup) holds a slipping clutch only.
    let o = eval(
        &rec,
        "always = \"clutch_slip_speed > 4 rad/s\"\nfrom = \"event + 1 ms\"\nto = \"lockup - 1 ms\"",
    );
    assert_eq!(o.verdict, Verdict::Pass, "{o:?}");
    assert!(close(o.margin, 1.0, 1e-9));
    // No ECU state in this recording: an activation window cannot be placed.
    let o = eval(
        &rec,
        "always = \"clutch_slip_speed > 4 rad/s\"\nfrom = \"activation\"",
    );
    assert_eq!(o.verdict, Verdict::Inconclusive, "{o:?}");
    assert!(o.reason.contains("activation"), "{o:?}");
}

#[test]
fn robustness_is_signed_and_scaled() {
    let o = eval(&run(10.0), "never = \"/actuator/clamp_force < 500 N\"");
    let r = o.robustness().unwrap();
    assert!(
        close(Some(r.margin), -100.0, 1e-9) && r.scale == 500.0,
        "{r:?}"
    );
    assert!(close(Some(r.normalised()), -0.2, 1e-12));
    let o = eval(&run(10.0), "always = \"/actuator/clamp_force in 0..4 kN\"");
    let r = o.robustness().unwrap();
    assert!(
        close(Some(r.margin), 400.0, 1e-9) && r.scale == 2000.0,
        "{r:?}"
    );
}

#[test]
fn bad_assessments_are_refused_with_the_key() {
    let err = |text: &str| {
        let v: toml::Value = toml::from_str(&format!("[[expect.signal]]\n{text}")).unwrap();
        parse_list("t.toml", &v["expect"]["signal"])
            .unwrap_err()
            .to_string()
    };
    let e = err("always = \"vehicle_acel < 1 m/s²\"");
    assert!(
        e.starts_with("t.toml: expect.signal[0].always: unknown signal"),
        "{e}"
    );
    let e = err("never = \"/engine/engine_speed > 6300\"");
    assert!(e.contains("no unit"), "{e}");
    let e = err("always = \"clutch_stuck == 1\"\nwithin = \"1 s\"");
    assert!(e.contains("expect.signal[0].within"), "{e}");
    let e = err("when = \"clutch_stuck == 0\"\nthen = \"clutch_stuck == 1\"\nwithin = \"1\"");
    assert!(e.contains("within") && e.contains("no unit"), "{e}");
    let e = err("always = \"clutch_stuck == 1\"\nfrom = \"tip-in\"");
    assert!(e.contains("expect.signal[0].from"), "{e}");
    let e = err("always = \"clutch_stuck == 1\"\nnever = \"clutch_stuck == 0\"");
    assert!(e.contains("one of"), "{e}");
    // Windows against the scenario (the built-in tip-in: 10 s, step at 6 s).
    let spec = crate::spec::RunSpec::resolve("tip-in", None, &[]).unwrap();
    let list = |text: &str| {
        let v: toml::Value = toml::from_str(&format!("[[expect.signal]]\n{text}")).unwrap();
        parse_list("t.toml", &v["expect"]["signal"]).unwrap()
    };
    let a = list("always = \"clutch_stuck == 1\"\nfrom = \"event + 5 s\"");
    let e = check_windows("t.toml", &a, &spec).unwrap_err().to_string();
    assert!(
        e.contains("expect.signal[0].from") && e.contains("outside the run"),
        "{e}"
    );
    let a = list("always = \"clutch_stuck == 1\"\nfrom = \"8 s\"\nto = \"7 s\"");
    assert!(check_windows("t.toml", &a, &spec).is_err());
    let a = list("always = \"clutch_stuck == 1\"\nfrom = \"event + 0.5 s\"\nto = \"end\"");
    assert!(check_windows("t.toml", &a, &spec).is_ok());
}
