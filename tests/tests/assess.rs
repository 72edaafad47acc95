//! Signal assessments, the timing-validity verdict and baselines through
//! the real `rig` binary: one evaluation for `rig test`, `rig run`,
//! `rig inspect --assess` and `rig replay`; INVALID from an impossible
//! timing budget (retried, JUnit error); a lead/lag tolerance that accepts a
//! run one tick late and rejects one later than the tolerance, with the
//! overlay recording.
//!
//! Build the binaries first: `cargo build --release --workspace --bins`.

use std::path::{Path, PathBuf};
use std::process::ExitStatus;
use std::time::Duration;

use clutch_hil_tests::{bin, run_binary};
use serde_json::Value;

const TIMEOUT: Duration = Duration::from_secs(600);

fn rig(args: &[&str]) -> (ExitStatus, String, String) {
    run_binary(&bin("rig"), args, TIMEOUT)
}

fn s(p: &Path) -> String {
    p.display().to_string()
}

fn json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

/// A 3 s tip-in (step at `step_s`, 0.1 s ramp) in process, plus `extra`.
fn scenario(dir: &Path, name: &str, controller: &str, step_s: f64, extra: &str) -> PathBuf {
    let p = dir.join(format!("{name}.toml"));
    std::fs::write(
        &p,
        format!(
            "name = \"{name}\"\n[drive]\ngear = 2\nduration_s = 3.0\nengine_torque = [[{step_s}, 10.0], [{}, 90.0]]\n\
             [controller]\nname = \"{controller}\"\n{extra}\n",
            step_s + 0.1
        ),
    )
    .unwrap();
    p
}

const ASSESSMENTS: &str = r#"
[test]
mode = "inprocess"
[expect]
[[expect.signal]]
name = "locks up again"
when = "|clutch_slip_speed| > 1 rad/s"
then = "clutch_stuck == 1"
within = "1.5 s"
[[expect.signal]]
name = "clamp force floor"
never = "/actuator/clamp_force < 3000 N"
from = "event"
[[expect.signal]]
name = "rev limit"
never = "/engine/engine_speed > 6300 rpm"
"#;

/// The same verdicts, with margins, from `rig test`, `rig run`,
/// `rig inspect --assess` and `rig replay`; a recording shorter than the
/// scenario's windows is INCONCLUSIVE, never PASS.
#[test]
fn one_evaluation_everywhere() {
    let tmp = tempfile::tempdir().unwrap();
    let p = scenario(tmp.path(), "a", "gain-scheduled-capped", 1.0, ASSESSMENTS);
    let rep = tmp.path().join("r.json");
    let runs = tmp.path().join("runs");
    let (st, stdout, stderr) = rig(&["test", &s(&p), "--json", &s(&rep), "--out", &s(&runs)]);
    assert_eq!(st.code(), Some(1), "{stdout}\n{stderr}");
    let t = &json(&rep)["tests"][0];
    assert_eq!(t["status"], "fail", "{t:#}");
    let by_name = |checks: &Value, name: &str| -> Value {
        checks
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["expectation"].as_str().unwrap().starts_with(name))
            .unwrap_or_else(|| panic!("no check {name}: {checks:#}"))
            .clone()
    };
    let lock = by_name(&t["checks"], "locks up again");
    assert_eq!(lock["status"], "pass", "{lock:#}");
    let floor = by_name(&t["checks"], "clamp force floor");
    assert_eq!(floor["status"], "fail", "{floor:#}");
    // The margin in newtons, below zero: the controller opens the clutch.
    let m = floor["measured"].as_f64().unwrap();
    assert!(m < 0.0, "{floor:#}");
    assert!(
        floor["message"].as_str().unwrap().contains(" N at "),
        "{floor:#}"
    );
    let rev = by_name(&t["checks"], "rev limit");
    assert_eq!(rev["status"], "pass");
    // In process: valid by construction, and said so.
    let timing = by_name(&t["checks"], "timing valid");
    assert_eq!(timing["status"], "pass");
    assert!(
        timing["message"]
            .as_str()
            .unwrap()
            .contains("valid by construction"),
        "{timing:#}"
    );
    assert!(stdout.contains("clamp force floor"), "{stdout}");

    // `rig run` judged the same on its own recording (assess.json).
    let run_dir = PathBuf::from(t["run_dir"].as_str().unwrap());
    let a = json(&run_dir.join("assess.json"));
    let margin = |a: &Value, name: &str| -> (String, f64) {
        let o = a["signals"]
            .as_array()
            .unwrap()
            .iter()
            .find(|o| o["assessment"].as_str().unwrap().starts_with(name))
            .unwrap()
            .clone();
        (
            o["verdict"].as_str().unwrap().to_string(),
            o["margin"].as_f64().unwrap(),
        )
    };
    assert_eq!(margin(&a, "clamp force floor"), ("fail".into(), m));

    // Offline on the recording: the same numbers.
    let trace = run_dir.join("trace.rrd");
    let (st, stdout, _) = rig(&["inspect", &s(&trace), "--assess", &s(&p), "--json"]);
    assert_eq!(st.code(), Some(1), "{stdout}");
    let v: Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(margin(&v, "clamp force floor"), ("fail".into(), m));
    assert_eq!(margin(&v, "locks up again").0, "pass");

    // The replay is judged by the recorded scenario's assessments.
    let out = tmp.path().join("replay");
    let (st, stdout, stderr) = rig(&["replay", &s(&run_dir), "--out", &s(&out), "--quiet"]);
    assert!(st.success(), "{stdout}\n{stderr}");
    assert_eq!(
        margin(&json(&out.join("assess.json")), "clamp force floor"),
        ("fail".into(), m)
    );

    // A recording that ends before the windows do (a run cut short):
    // the assessments it cannot decide are INCONCLUSIVE, never PASS.
    let short = scenario(tmp.path(), "short", "gain-scheduled-capped", 1.0, "");
    let (st, _, stderr) = rig(&[
        "run",
        &s(&short),
        "--mode",
        "inprocess",
        "--set",
        "drive.duration_s=1.2",
        "--out",
        &s(&tmp.path().join("short-run")),
        "--quiet",
    ]);
    assert!(st.success(), "{stderr}");
    let (st, stdout, _) = rig(&[
        "inspect",
        &s(&tmp.path().join("short-run/trace.rrd")),
        "--assess",
        &s(&p),
        "--json",
    ]);
    assert_eq!(st.code(), Some(1), "{stdout}");
    let v: Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(margin(&v, "rev limit").0, "inconclusive", "{v:#}");
}

/// A realtime run under an impossible timing budget is INVALID (not PASS,
/// not FAIL), retried by `--retries`, an error in JUnit with the reason.
#[test]
fn impossible_timing_budget_is_invalid() {
    let tmp = tempfile::tempdir().unwrap();
    let p = tmp.path().join("rt.toml");
    std::fs::write(
        &p,
        "name = \"rt\"\n[drive]\ngear = 2\nduration_s = 0.5\nengine_torque = [[0.0, 10.0]]\n\
         [test]\nmode = \"realtime\"\n[test.timing]\nmax_link_age_ms = 0.0\nmax_wake_late_us = 0.0\n\
         [expect]\nfaults = []\n",
    )
    .unwrap();
    let (xml, rep) = (tmp.path().join("j.xml"), tmp.path().join("r.json"));
    let (st, stdout, stderr) = rig(&[
        "test",
        &s(&p),
        "--retries",
        "1",
        "--junit",
        &s(&xml),
        "--json",
        &s(&rep),
        "--out",
        &s(&tmp.path().join("runs")),
    ]);
    // Exit 3: the rig's timing broke the test (not 1, a violated requirement).
    assert_eq!(st.code(), Some(3), "{stdout}\n{stderr}");
    let r = json(&rep);
    let t = &r["tests"][0];
    assert_eq!(t["status"], "invalid", "{t:#}");
    assert_eq!(r["counts"]["invalid"], 1, "{r:#}");
    let attempts = t["attempts"].as_array().unwrap();
    assert_eq!(attempts.len(), 2, "INVALID is retried: {t:#}");
    assert!(attempts.iter().all(|a| a["status"] == "invalid"), "{t:#}");
    let reason = t["failures"][0].as_str().unwrap();
    assert!(
        reason.starts_with("INVALID") && reason.contains("budget"),
        "{reason}"
    );
    assert!(stdout.contains("INVALID"), "{stdout}");
    let xml = std::fs::read_to_string(&xml).unwrap();
    assert!(
        xml.contains("<error message=\"INVALID") && xml.contains("type=\"invalid\""),
        "{xml}"
    );
}

/// A baseline with a lagging time tolerance accepts the same run one tick
/// late and rejects it later than the tolerance; the overlay holds both.
#[test]
fn lead_lag_tolerance_and_overlay() {
    let tmp = tempfile::tempdir().unwrap();
    let run = |name: &str, step_s: f64| -> PathBuf {
        let p = scenario(tmp.path(), name, "none", step_s, "");
        let out = tmp.path().join(format!("run-{name}"));
        let (st, _, stderr) = rig(&[
            "run",
            &s(&p),
            "--mode",
            "inprocess",
            "--out",
            &s(&out),
            "--quiet",
        ]);
        assert!(st.success(), "{stderr}");
        out.join("trace.rrd")
    };
    // The plant starts in equilibrium: a later step is the same response later.
    let (base, late1, late5) = (run("base", 1.0), run("late1", 1.001), run("late5", 1.005));
    let diff = |a: &Path, out: &str| {
        let out = tmp.path().join(out);
        let (st, stdout, stderr) = rig(&[
            "inspect",
            &s(a),
            "--diff",
            &s(&base),
            "--lead-ms",
            "0",
            "--lag-ms",
            "2",
            "--abs-tol",
            "1e-6",
            "--rel-tol",
            "1e-6",
            "--out",
            &s(&out),
            "--json",
        ]);
        let v: Value =
            serde_json::from_str(&stdout).unwrap_or_else(|e| panic!("{e}: {stdout}\n{stderr}"));
        (st, v, out)
    };
    let signal = |v: &Value, name: &str| -> Value {
        v["signals"]
            .as_array()
            .unwrap()
            .iter()
            .find(|s| s["signal"] == name)
            .unwrap_or_else(|| panic!("no {name}: {v:#}"))
            .clone()
    };
    // Every signal of the 1 kHz loops one tick late is inside the band.
    // The ECU's own signals (/controller, /command) are not shifted: it
    // samples on its fixed 10 ms grid, so it saw other plant samples.
    let (_, v, out) = diff(&late1, "compare1.rrd");
    for s in v["signals"].as_array().unwrap() {
        let name = s["signal"].as_str().unwrap();
        if !(name.starts_with("/controller/") || name.starts_with("/command/")) {
            assert_eq!(s["pass"], true, "{s:#}");
        }
    }
    for name in [
        "/vehicle/vehicle_accel",
        "/clutch/clutch_slip_speed",
        "/actuator/clamp_force",
    ] {
        let s = signal(&v, name);
        assert!(
            s["margin"].as_f64().unwrap() >= 0.0 && s["compared"] == 3000,
            "{s:#}"
        );
    }
    // Five ticks late is more than the 2 ms lag: rejected, with the first
    // violation and a negative margin.
    let (st, v, _) = diff(&late5, "compare5.rrd");
    assert_eq!(st.code(), Some(1), "{v:#}");
    assert_eq!(v["verdict"], "fail");
    let accel = signal(&v, "/vehicle/vehicle_accel");
    assert_eq!(accel["pass"], false, "{accel:#}");
    assert!(accel["margin"].as_f64().unwrap() < 0.0, "{accel:#}");
    let first = accel["first_violation_s"].as_f64().unwrap();
    assert!((1.0..1.5).contains(&first), "{accel:#}");
    // Without the lag tolerance, one tick late fails too.
    let (st, stdout, _) = rig(&[
        "inspect",
        &s(&late1),
        "--diff",
        &s(&base),
        "--lag-ms",
        "0",
        "--abs-tol",
        "1e-6",
        "--json",
    ]);
    assert_eq!(st.code(), Some(1));
    let v: Value = serde_json::from_str(&stdout).unwrap();
    assert_eq!(signal(&v, "/vehicle/vehicle_accel")["pass"], false);

    // The overlay: both runs and the bands, read back with Rerun's decoder.
    let o = viewer::read_trace(&out).unwrap();
    assert!(o.blueprint_chunks > 0);
    let (r, b) = (
        o.entity("/run/vehicle").unwrap(),
        o.entity("/baseline/vehicle").unwrap(),
    );
    assert_eq!((r.len(), b.len()), (3000, 3000));
    assert!(o.entity("/band/vehicle/vehicle_accel").is_some());
    assert!(o.entity("/band/actuator/clamp_force").is_some());
}
