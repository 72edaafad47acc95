//! An ECU in C in the loop: `examples/c-ecu/ecu.c` on the workspace's C
//! client library (`bus/client`, header `bus/include/clutch_hil_client.h`),
//! compiled here with the system C compiler against
//! `target/<profile>/libclutch_hil_client.a` (built with the workspace: this
//! crate depends on it), attached with `rig run --external controller`.
//!
//! Checks: lockstep, commands only (no `controller/state`): exactly one
//! command per ECU tick, the shuffle damped, every drivability and wear
//! metric from the plant and actuator, the ECU-side figures said missing,
//! the run named `external` with the ECU's node, ABI and rates, and `rig
//! replay` bit-exact (the C ECU's commands fed back) or with a built-in
//! controller in its place; a C ECU of another ABI version is refused
//! (exit 1, outcome `refused`, one line with the counts); one realtime run.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use clutch_hil_tests::{bin, logs_of, rig, RigOutput, RigRun, RunningRig};
use serde_json::Value;

fn c_ecu() -> &'static Path {
    clutch_hil_tests::c_ecu()
}

/// Starts the C ECU against the run of `rig` once its connect.json exists.
fn start_ecu(rig: &mut RunningRig, extra: &[&str]) -> (Child, PathBuf) {
    let exe = c_ecu();
    let connect = rig
        .wait_for_file("connect.json", Duration::from_secs(60))
        .expect("the rig wrote no connect.json");
    let log = rig.out().join("c-ecu.stderr");
    let child = Command::new(exe)
        .arg("--connect")
        .arg(&connect)
        .args(extra)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .expect("starting the C ECU");
    (child, log)
}

fn finish(mut ecu: Child, log: &Path, rig: RunningRig) -> (RigOutput, String) {
    let out = rig.wait();
    let t0 = Instant::now();
    while ecu.try_wait().unwrap().is_none() && t0.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = ecu.kill();
    let _ = ecu.wait();
    (out, std::fs::read_to_string(log).unwrap_or_default())
}

fn external_run(mode: &str, sets: &[&str], ecu_args: &[&str]) -> (RigOutput, String) {
    let mut r = RigRun::new("tip-in", mode)
        .arg("--external")
        .arg("controller")
        .arg("--connect-timeout")
        .arg("60");
    for s in sets {
        r = r.set(s);
    }
    let mut rig = r.spawn();
    let (ecu, log) = start_ecu(&mut rig, ecu_args);
    finish(ecu, &log, rig)
}

fn p2p(s: &Value) -> f64 {
    s["metrics"]["accel_p2p_first_mps2"]
        .as_f64()
        .unwrap_or_else(|| panic!("no first shuffle p2p: {}", s["metrics"]))
}

fn none_p2p(duration: &str) -> f64 {
    let none = RigRun::new("tip-in", "inprocess")
        .controller("none")
        .set(duration)
        .run();
    none.assert_completed();
    p2p(none.summary())
}

#[test]
fn a_c_ecu_without_controller_state_runs_lockstep_is_named_and_replays_bit_exact() {
    let (out, ecu_log) = external_run("lockstep", &["drive.duration_s=7"], &[]);
    let ctx = format!(
        "c-ecu: {ecu_log}\nstderr: {}\nlogs:\n{}",
        out.stderr,
        logs_of(&out.out)
    );
    assert!(out.status.success(), "{ctx}");
    out.assert_completed();
    let s = out.summary();
    let e = &s["external"][0];
    // Lockstep: exactly one command per ECU tick (7 s at 100 Hz), none lost or refused.
    assert_eq!(e["accepted"], 700, "{e}\n{ctx}");
    assert_eq!(e["rejected"], 0, "{e}");
    assert_eq!(e["timing_report"], true, "{e}");
    assert!(
        s["faults"].as_array().unwrap().is_empty(),
        "{}\n{ctx}",
        s["faults"]
    );
    // Named after what it is, with what the rig knows of it.
    assert_eq!(s["controller"], "external", "{}", s["controller"]);
    assert!(
        e["node"]["name"].as_str().unwrap().starts_with("c-ecu-"),
        "{e}"
    );
    assert!(e["node"]["pid"].as_i64().unwrap() > 0, "{e}");
    assert_eq!(e["abi_version"], 2, "{e}");
    assert_eq!(e["period_ms"], 10.0, "{e}");
    let rate = e["rate_hz"].as_f64().unwrap();
    assert!((rate - 100.0).abs() < 1.0, "{e}");
    let run_json: Value =
        serde_json::from_str(&std::fs::read_to_string(out.out.join("run.json")).unwrap()).unwrap();
    assert_eq!(run_json["controller"], "external");
    assert_eq!(
        run_json["external"][0]["role"], "controller",
        "{}",
        run_json["external"]
    );
    assert_eq!(run_json["external"][0]["period_ns"], 10_000_000u64);
    assert_eq!(s["parameters"]["controller"], "external");

    // Every drivability and wear metric from the plant and the actuator alone ...
    let m = &s["metrics"];
    for k in [
        "accel_p2p_first_mps2",
        "settling_time_s",
        "jerk_max_mps3",
        "time_to_90pct_s",
        "lockup_time_s",
        "final_slip_rad_s",
        "engine_flare_rad_s",
        "residual_p2p_mps2",
    ] {
        assert!(m[k].is_number(), "{k}: {m}");
    }
    assert!(m["clutch_work_j"].as_f64().unwrap() > 0.0, "{m}");
    // ... the ECU-side ones null and said so, by name.
    let missing = s["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .find(|w| w["kind"] == "ecu-state-missing")
        .unwrap_or_else(|| panic!("no ecu-state-missing warning: {}", s["warnings"]));
    for k in [
        "clutch_work_active_j",
        "stick_slip_per_s",
        "ecu_repeated_samples",
    ] {
        assert!(m[k].is_null(), "{k}: {m}");
        assert!(missing["detail"].as_str().unwrap().contains(k), "{missing}");
    }
    assert!(
        !s["warnings"].to_string().contains("trace-incomplete"),
        "{}",
        s["warnings"]
    );
    // It damps the shuffle (the same law as the Python example).
    let (c, base) = (p2p(s), none_p2p("drive.duration_s=7"));
    assert!(
        c < 0.7 * base,
        "first shuffle p2p: C ECU {c:.3} vs none {base:.3}\n{ctx}"
    );
    eprintln!("first shuffle p2p: C ECU {c:.3} m/s², none {base:.3} m/s²");

    // `rig inspect` computes the metrics from the recording too.
    let (code, text, err) = rig(&["inspect", &out.trace_path().display().to_string()]);
    assert_eq!(code, 0, "{err}");
    assert!(
        text.contains("metrics (recomputed from the recording)"),
        "{text}"
    );

    // Replay: the C ECU's recorded commands are the opaque controller's
    // outputs; plant and actuator re-execute; bit-exact.
    let dir = out.out.display().to_string();
    let replay = out.out.join("replay");
    let (code, text, err) = rig(&["replay", &dir, "--out", &replay.display().to_string()]);
    assert_eq!(code, 0, "rig replay: {text}\n{err}");
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(replay.join("replay.json")).unwrap())
            .unwrap();
    assert_eq!(report["bit_exact"], true, "{report}");
    assert_eq!(report["complete"], true, "{report}");
    assert_eq!(
        report["steps"]["controller"],
        700 + hold_commands(&out),
        "{report}"
    );
    // What would our ECU have done against the same timing?
    let whatif = out.out.join("whatif");
    let (code, text, err) = rig(&[
        "replay",
        &dir,
        "--out",
        &whatif.display().to_string(),
        "--set",
        "controller=gain-scheduled",
    ]);
    assert_eq!(
        code, 0,
        "rig replay --set controller=gain-scheduled: {text}\n{err}"
    );
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(whatif.join("replay.json")).unwrap())
            .unwrap();
    assert_eq!(report["bit_exact"], false, "{report}");
    assert!(
        report["not_exact"]
            .to_string()
            .contains("replaced by gain-scheduled"),
        "{report}"
    );
    assert_eq!(report["complete"], true, "{report}");
    // Changing a parameter of an opaque controller is refused with one line.
    let (code, _, err) = rig(&["replay", &dir, "--set", "controller.gain=300"]);
    assert_eq!(code, 2, "{err}");
    assert!(err.contains("the recorded controller is external"), "{err}");
}

/// Hold commands the ECU sent before its first sensor sample (tick 0, no sensors_used).
fn hold_commands(out: &RigOutput) -> u64 {
    let t = viewer::rrd::read_trace(out.trace_path()).unwrap();
    let (_, used) = t.series("/bus/command", "sensors_used_valid").unwrap();
    used.iter().filter(|&&v| v == 0.0).count() as u64
}

#[test]
fn a_c_ecu_of_another_abi_version_makes_the_run_refused_in_lockstep() {
    let (out, ecu_log) = external_run("lockstep", &["drive.duration_s=2"], &["--abi-version", "9"]);
    let ctx = format!("c-ecu: {ecu_log}\nstderr: {}", out.stderr);
    assert_eq!(out.status.code(), Some(1), "{ctx}");
    let s = out.summary();
    assert_eq!(s["outcome"], "refused", "{ctx}");
    let e = &s["external"][0];
    assert_eq!(e["accepted"], 0, "{e}");
    assert_eq!(e["abi_version"], 9, "{e}");
    let rejected = e["rejected_abi_version"].as_u64().unwrap();
    assert_eq!(rejected, 200, "{e}");
    // One line, last, naming the counts.
    let last = out.stderr.lines().last().unwrap_or("");
    assert!(
        last.starts_with("rig: run refused: the external controller connected but none of its")
            && last.contains("200 rejected (200 bus ABI version, 0 session, 0 invalid)"),
        "{ctx}"
    );
    assert_eq!(
        s["outcome_reason"].as_str().unwrap(),
        last.trim_start_matches("rig: run refused: ")
    );
    let kinds: Vec<&str> = s["faults"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| f["kind"].as_str().unwrap())
        .collect();
    assert!(
        kinds.contains(&"external-refused") && kinds.contains(&"failsafe"),
        "{kinds:?}"
    );
    // The fail-safe has one time: the fault's equals the warning's.
    let fault_t = s["faults"]
        .as_array()
        .unwrap()
        .iter()
        .find(|f| f["kind"] == "failsafe")
        .unwrap()["t_s"]
        .as_f64()
        .unwrap();
    let warning = s["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .find(|w| w["kind"] == "failsafe")
        .unwrap_or_else(|| panic!("{}", s["warnings"]));
    assert!(
        warning["detail"]
            .as_str()
            .unwrap()
            .contains(&format!("from t = {fault_t:.3} s")),
        "fault at {fault_t}: {warning}"
    );
}

#[test]
fn a_c_ecu_runs_the_realtime_tip_in() {
    let (out, ecu_log) = external_run("realtime", &[], &["--with-state"]);
    let ctx = format!(
        "c-ecu: {ecu_log}\nstderr: {}\nlogs:\n{}",
        out.stderr,
        logs_of(&out.out)
    );
    assert!(out.status.success(), "{ctx}");
    out.assert_completed();
    let s = out.summary();
    let e = &s["external"][0];
    assert!(e["accepted"].as_u64().unwrap() > 900, "{e}\n{ctx}");
    assert_eq!(e["rejected"], 0, "{e}");
    assert!(e["sample_age_us"]["p50"].as_f64().unwrap() > 0.0, "{e}");
    assert_eq!(e["timing_report"], true, "{e}");
    assert!(
        s["timing"]["controller"]["cycles"].as_u64().unwrap() > 900,
        "{}",
        s["timing"]["controller"]
    );
    // With controller/state, the ECU-side figures are there.
    assert!(
        s["metrics"]["clutch_work_active_j"].is_number(),
        "{}",
        s["metrics"]
    );
    assert!(
        !s["warnings"].to_string().contains("ecu-state-missing"),
        "{}",
        s["warnings"]
    );
    let (c, base) = (p2p(s), none_p2p("drive.duration_s=10"));
    assert!(
        c < 0.7 * base,
        "first shuffle p2p: C ECU {c:.3} vs none {base:.3}\n{ctx}"
    );
    eprintln!("realtime: first shuffle p2p C ECU {c:.3} m/s², none {base:.3} m/s²");
}

/// The default run folder of an external run is named after it.
#[test]
fn an_external_run_is_named_external() {
    let tmp = tempfile::tempdir().unwrap();
    let instance = clutch_hil_tests::InstanceId::new();
    let out = Command::new(bin("rig"))
        .args([
            "run",
            "tip-in",
            "--external",
            "controller",
            "--connect-timeout",
            "1",
            "--quiet",
            "--instance",
        ])
        .arg(instance.as_str())
        .env_remove("CARGO")
        .env_remove("CARGO_MANIFEST_DIR")
        .current_dir(tmp.path())
        .output()
        .unwrap();
    assert_eq!(
        out.status.code(),
        Some(1),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let runs: Vec<String> = std::fs::read_dir(tmp.path().join("runs"))
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .collect();
    assert!(
        runs.len() == 1 && runs[0].starts_with("tip-in-external-"),
        "{runs:?}"
    );
    let connect: Value = serde_json::from_str(
        &std::fs::read_to_string(tmp.path().join("runs").join(&runs[0]).join("connect.json"))
            .unwrap(),
    )
    .unwrap();
    assert_eq!(
        connect["events"][1]["name"], "lockstep/controller_tick",
        "{connect}"
    );
    assert_eq!(connect["events"][1]["max_listeners"], 8, "{connect}");
}
