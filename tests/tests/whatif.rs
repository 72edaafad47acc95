//! `rig replay RUN --set controller.K=V` answers the what-if: the recorded
//! and the what-if metrics side by side with the change in %, the what-if's
//! own summary.json, and the scenario's `[expect]` checked on it (exit 1 when
//! a bound fails). One realtime recording (the mode users run) and one
//! in-process recording of a shipped suite scenario with `[expect]`.

use std::path::Path;

use clutch_hil_tests::{rig, RigRun};
use serde_json::Value;

fn json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

/// Replays `run_dir` with `controller.gain=300` into `run_dir/what-if`.
fn what_if(run_dir: &Path) -> (i32, String, String, std::path::PathBuf) {
    let out = run_dir.join("what-if");
    let (code, stdout, stderr) = rig(&[
        "replay",
        &run_dir.display().to_string(),
        "--out",
        &out.display().to_string(),
        "--set",
        "controller.gain=300",
    ]);
    (code, stdout, stderr, out)
}

/// The table row of `metric`: its cells after the name.
fn row<'a>(stdout: &'a str, metric: &str) -> Vec<&'a str> {
    stdout
        .lines()
        .find(|l| l.split_whitespace().next() == Some(metric))
        .unwrap_or_else(|| panic!("no row {metric}:\n{stdout}"))
        .split_whitespace()
        .skip(1)
        .collect()
}

#[test]
fn a_what_if_on_a_realtime_recording_prints_both_sides_and_writes_its_summary() {
    let run = RigRun::new("tip-in", "realtime")
        .set("drive.duration_s=7.5")
        .run();
    run.assert_completed();
    let (code, stdout, stderr, out) = what_if(&run.out);
    println!("{stdout}");
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    assert!(
        stdout.contains("metric") && stdout.contains("what-if"),
        "{stdout}"
    );
    assert!(
        stdout.contains("[expect]: the scenario has none"),
        "{stdout}"
    );

    let recorded = run.summary();
    let s = json(&out.join("summary.json"));
    let report = json(&out.join("whatif.json"));
    assert_eq!(s["mode"], "inprocess");
    assert_eq!(s["what_if"]["recorded_mode"], "realtime");
    assert_eq!(s["what_if"]["sets"][0], "controller.gain=300");
    assert_eq!(s["parameters"]["controller_params"]["gain"], 300.0, "{s}");
    assert_eq!(s["outcome"], recorded["outcome"]);
    // The recorded side is the run's own summary (same code, same signals).
    for m in [
        "clutch_work_j",
        "accel_p2p_first_mps2",
        "max_slip_speed_rad_s",
    ] {
        let a = recorded["metrics"][m].as_f64().unwrap();
        let r = &report["metrics"][m];
        assert!(
            (r["recorded"].as_f64().unwrap() - a).abs() <= 1e-9 * a.abs().max(1.0),
            "{m}: {r} vs the run's {a}"
        );
        assert_eq!(r["what_if"], s["metrics"][m], "{m}");
    }
    // A lower gain lets the clutch slip longer: more work, and said in %.
    let w = &report["metrics"]["clutch_work_j"];
    let (a, b) = (
        w["recorded"].as_f64().unwrap(),
        w["what_if"].as_f64().unwrap(),
    );
    assert!(b > a * 1.5, "{w}");
    let pct = w["change_pct"].as_f64().unwrap();
    assert!((pct - 100.0 * (b - a) / a).abs() < 1e-9, "{w}");
    let cells = row(&stdout, "clutch_work_j");
    assert_eq!(cells.last().copied(), Some("%"), "{cells:?}");
    assert_eq!(cells[2], format!("{pct:+.1}"), "{cells:?}");
    // The what-if's summary carries the replayed schedule's link ages.
    assert!(
        s["timing"]["links"]["sensors_controller"]["uses"]
            .as_u64()
            .unwrap()
            > 0,
        "{s}"
    );
}

#[test]
fn a_what_if_is_checked_against_the_scenarios_expect() {
    let scenario = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../rigs/hil/tip-in-gain-scheduled.toml")
        .canonicalize()
        .unwrap();
    let run = RigRun::new(&scenario.display().to_string(), "inprocess").run();
    run.assert_completed();
    let (code, stdout, stderr, out) = what_if(&run.out);
    println!("{stdout}");
    // Its `clutch_work_j < 400` (219 J as written) fails at gain 300.
    assert_eq!(code, 1, "{stdout}\n{stderr}");
    assert!(
        stdout.contains("FAIL metrics.clutch_work_j < 400: measured"),
        "{stdout}"
    );
    assert!(stdout.contains("PASS outcome == completed"), "{stdout}");
    // Timing bounds do not apply to a what-if (no real-time loops).
    assert!(
        stdout.contains("SKIP timing.plant.deadline_misses <= 10"),
        "{stdout}"
    );
    let report = json(&out.join("whatif.json"));
    let failed: Vec<&str> = report["checks"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|c| c["status"] == "fail")
        .map(|c| c["expectation"].as_str().unwrap())
        .collect();
    assert!(
        failed.contains(&"metrics.clutch_work_j < 400"),
        "{failed:?}"
    );
    assert!(out.join("summary.json").exists());

    // The recording replayed as recorded is not a what-if: no table, exit 0.
    let (code, stdout, _) = rig(&["replay", &run.out.display().to_string()]);
    assert_eq!(code, 0, "{stdout}");
    assert!(!stdout.contains("what-if"), "{stdout}");
}
