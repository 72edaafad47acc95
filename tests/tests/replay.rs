//! `rig replay` end to end: a realtime run over real iceoryx2 (with link
//! faults, with a killed and restarted controller) replayed in one thread
//! from its recording must give the same trace, bit for bit; a damaged
//! recording is refused with one line and exit 2.
//!
//! Behaviour only: whatever the machine's timing did to the realtime run,
//! the replay follows the recorded consumption map, so the diff is empty.

use std::path::Path;

use clutch_hil_tests::{rig, RigOutput, RigRun};
use serde_json::Value;

/// Tip-in to 1 s after the event (6 s).
const SHORT: &str = "drive.duration_s=7";

/// `rig replay RUN --out RUN/replay`, then `rig inspect` of both traces with
/// `--diff`: both must exit 0. Returns replay.json.
fn replay_and_diff(run: &RigOutput) -> Value {
    let dir = run.out.display().to_string();
    let out = run.out.join("replay");
    let (code, stdout, stderr) = rig(&["replay", &dir, "--out", &out.display().to_string()]);
    assert_eq!(code, 0, "rig replay {dir}: {stdout}\n{stderr}");
    let (code, diff, stderr) = rig(&[
        "inspect",
        &run.trace_path().display().to_string(),
        "--diff",
        &out.join("trace.rrd").display().to_string(),
    ]);
    assert_eq!(
        code, 0,
        "the replay differs from the recording:\n{diff}\n{stderr}"
    );
    assert!(
        diff.contains(" 0 differ, 0 only in A, 0 only in B"),
        "{diff}"
    );
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("replay.json")).unwrap()).unwrap();
    assert_eq!(report["bit_exact"], true, "{report}");
    assert_eq!(report["complete"], true, "{report}");
    report
}

fn links_of(s: &Value, link: &str) -> Value {
    s["timing"]["links"][link].clone()
}

/// Delay, jitter, drops and noise on every link.
#[test]
fn a_realtime_tip_in_with_link_jitter_and_drops_replays_bit_for_bit() {
    let run = RigRun::new("tip-in", "realtime")
        .set(SHORT)
        .set("links.sensors_controller.jitter_ms=3")
        .set("links.sensors_controller.noise_std=0.05")
        .set("links.controller_actuator.noise_std=20")
        .set("links.actuator_plant.noise_std=5")
        .set("links.controller_actuator.delay_ms=2")
        .set("links.controller_actuator.jitter_ms=4")
        .set("links.controller_actuator.drop_prob=0.1")
        .set("links.actuator_plant.jitter_ms=2")
        .set("links.actuator_plant.drop_prob=0.02")
        .run();
    run.assert_completed();
    let s = run.summary();
    // The consumption map is in the recording: every link was used, and the
    // delayed command link holds each sample longer than the ECU period.
    for link in [
        "sensors_controller",
        "controller_actuator",
        "actuator_plant",
    ] {
        let l = links_of(s, link);
        assert!(l["uses"].as_u64().unwrap_or(0) > 0, "{link}: {l}");
        assert!(l["age_us"]["p50"].is_number(), "{link}: {l}");
        assert_eq!(l["unknown"], 0, "{link}: every consumed sample is recorded");
    }
    let report = replay_and_diff(&run);
    assert_eq!(
        report["steps"]["plant"].as_u64(),
        s["trace"]["samples"].as_u64(),
        "every plant tick replayed"
    );
}

#[test]
fn a_realtime_run_with_a_killed_and_restarted_controller_replays_bit_for_bit() {
    let run = RigRun::new("tip-in", "realtime")
        .set(SHORT)
        .set("links.controller_actuator.delay_ms=3")
        // Noise into and out of the restarted ECU: its new links draw for
        // each message what the old ones would have.
        .set("links.sensors_controller.noise_std=0.05")
        .set("links.controller_actuator.noise_std=20")
        .arg("--kill")
        .arg("controller@6.1")
        .arg("--restart-after")
        .arg("0.3")
        .run();
    let s = run.summary();
    let kinds: Vec<&str> = s["faults"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|f| f["kind"].as_str())
        .collect();
    assert!(kinds.contains(&"killed"), "{kinds:?}");
    let report = replay_and_diff(&run);
    assert!(report["steps"]["controller"].as_u64().unwrap() > 0);
}

/// A small in-process run: a valid recording to damage.
fn recording() -> RigOutput {
    let run = RigRun::new("tip-in", "inprocess")
        .set("drive.duration_s=1")
        .run();
    run.assert_completed();
    run
}

fn assert_refused(dir: &Path, what: &str) {
    let (code, out, err) = rig(&["replay", &dir.display().to_string(), "--quiet"]);
    assert_eq!(code, 2, "{what}: exit code; stdout {out}; stderr {err}");
    assert_eq!(err.trim().lines().count(), 1, "{what}: one line: {err}");
    assert!(!err.contains("panicked"), "{what}: {err}");
}

#[test]
fn an_in_process_recording_replays_and_damaged_ones_are_refused_with_one_line() {
    let run = recording();
    replay_and_diff(&run);
    let trace = std::fs::read(run.trace_path()).unwrap();

    // Truncated at several points: refused (or, where the cut leaves whole
    // messages only, still never a panic).
    for frac in [0.0, 0.1, 0.5, 0.9] {
        let cut = (trace.len() as f64 * frac) as usize;
        let dir = run.tmp.path().join(format!("cut-{cut}"));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::copy(run.out.join("run.json"), dir.join("run.json")).unwrap();
        std::fs::copy(run.out.join("summary.json"), dir.join("summary.json")).unwrap();
        std::fs::write(dir.join("trace.rrd"), &trace[..cut]).unwrap();
        assert_refused(
            &dir,
            &format!("trace.rrd cut at {cut} of {} bytes", trace.len()),
        );
    }

    // A damaged summary.json is bad input naming it (not an unknown outcome).
    let dir = run.tmp.path().join("bad-summary");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(run.out.join("run.json"), dir.join("run.json")).unwrap();
    std::fs::copy(run.trace_path(), dir.join("trace.rrd")).unwrap();
    std::fs::write(dir.join("summary.json"), "{\"outcome\": 3}").unwrap();
    assert_refused(&dir, "bad summary.json");
    let (_, _, err) = rig(&["replay", &dir.display().to_string(), "--quiet"]);
    assert!(
        err.contains("summary.json") && err.contains("not a run summary"),
        "{err}"
    );

    // A recording without an actuator topic.
    let dir = run.tmp.path().join("no-actuator");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(run.out.join("run.json"), dir.join("run.json")).unwrap();
    {
        let full = viewer::rrd::read_trace(run.trace_path()).unwrap();
        let mut w = viewer::trace::TraceWriter::create(dir.join("trace.rrd"), "fuzz").unwrap();
        let plant = full
            .messages(&hil_core::signals::PLANT, |m| &mut m.header)
            .unwrap()
            .unwrap();
        for p in &plant {
            w.plant_state(p).unwrap();
        }
        w.finish().unwrap();
    }
    assert_refused(&dir, "no actuator topic");

    // No run.json; a run.json that is not a run spec; no such folder.
    let dir = run.tmp.path().join("no-spec");
    std::fs::create_dir_all(&dir).unwrap();
    std::fs::copy(run.trace_path(), dir.join("trace.rrd")).unwrap();
    assert_refused(&dir, "no run.json");
    std::fs::write(dir.join("run.json"), "{\"scenario\": 3}").unwrap();
    assert_refused(&dir, "bad run.json");
    assert_refused(&run.tmp.path().join("nowhere"), "no such folder");

    // --set of anything but a controller parameter.
    let (code, _, err) = rig(&[
        "replay",
        &run.out.display().to_string(),
        "--set",
        "drive.duration_s=2",
    ]);
    assert_eq!((code, err.trim().lines().count()), (2, 1), "{err}");
}

#[test]
fn a_changed_controller_parameter_replays_as_a_what_if_and_says_so() {
    let run = recording();
    let out = run.out.join("what-if");
    let (code, stdout, err) = rig(&[
        "replay",
        &run.out.display().to_string(),
        "--out",
        &out.display().to_string(),
        "--set",
        "controller.gain=300",
    ]);
    assert_eq!(code, 0, "{stdout}\n{err}");
    assert!(stdout.contains("NOT bit-exact"), "{stdout}");
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("replay.json")).unwrap()).unwrap();
    assert_eq!(report["bit_exact"], false);
}

/// A recording many read windows long (40 s: ~6 windows of the file): the
/// replay, the check against the recording and `rig inspect` all read it a
/// window at a time and give what a short one gives: bit-exact, complete,
/// and the metrics of the run's own summary.
#[test]
fn a_recording_many_windows_long_replays_bit_for_bit_and_reads_back() {
    let run = RigRun::new("tip-in", "inprocess")
        .set("drive.duration_s=40")
        .run();
    run.assert_completed();
    let report = replay_and_diff(&run);
    assert_eq!(report["steps"]["plant"], 40_000, "{report}");
    let (code, stdout, stderr) =
        rig(&["inspect", &run.trace_path().display().to_string(), "--json"]);
    assert_eq!(code, 0, "{stdout}\n{stderr}");
    let inspected: Value = serde_json::from_str(&stdout).unwrap();
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(run.out.join("summary.json")).unwrap())
            .unwrap();
    assert_eq!(inspected["metrics"], summary["metrics"], "{stdout}");
}
