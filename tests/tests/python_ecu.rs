//! An ECU outside Rust in the loop: `examples/python-ecu/ecu.py` on the
//! `iceoryx2` PyPI package (installed into `<repo>/.venv-iceoryx2` by
//! `scripts/iceoryx2-python.sh`, which `.ci/run` calls) attached to a real
//! realtime rig with `rig run --external controller`.
//!
//! Checks: the run completes with the Python ECU's commands used; it damps
//! the shuffle compared with `none`; killing it mid-run makes the actuator
//! fail safe (recorded in the summary); an ECU of another session or ABI
//! version is refused and counted; nothing connecting is a clear error.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use clutch_hil_tests::{logs_of, RigOutput, RigRun, RunningRig};
use serde_json::Value;

fn repo() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn python() -> &'static Path {
    clutch_hil_tests::iceoryx2_python()
}

/// Starts the Python ECU against the run of `rig` once its connect.json exists.
fn start_ecu(rig: &mut RunningRig, extra: &[&str]) -> (Child, PathBuf) {
    let connect = rig
        .wait_for_file("connect.json", Duration::from_secs(60))
        .expect("the rig wrote no connect.json");
    let log = rig.out().join("python-ecu.stderr");
    let child = Command::new(python())
        .arg(repo().join("examples/python-ecu/ecu.py"))
        .arg("--connect")
        .arg(&connect)
        .args(extra)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .expect("starting the Python ECU");
    (child, log)
}

fn external_rig(extra: &[&str]) -> RigRun {
    let mut r = RigRun::new("tip-in", "realtime")
        .arg("--external")
        .arg("controller")
        .arg("--connect-timeout")
        .arg("60");
    for a in extra {
        r = r.arg(a);
    }
    r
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

/// Like `assert_completed`, with the ECU's own stderr (e.g. why it refused the rig).
fn assert_completed(out: &RigOutput, ecu_log: &str) {
    if !out.status.success() {
        panic!(
            "rig failed ({}); python ECU stderr:\n{ecu_log}\nrig stderr:\n{}",
            out.status, out.stderr
        );
    }
    out.assert_completed();
}

fn external(out: &RigOutput) -> &Value {
    let e = &out.summary()["external"];
    assert_eq!(e[0]["process"], "controller", "summary external: {e}");
    &e[0]
}

fn faults(out: &RigOutput) -> Vec<(String, String, f64)> {
    out.summary()["faults"]
        .as_array()
        .unwrap()
        .iter()
        .map(|f| {
            (
                f["process"].as_str().unwrap().to_string(),
                f["kind"].as_str().unwrap().to_string(),
                f["t_s"].as_f64().unwrap(),
            )
        })
        .collect()
}

fn p2p(out: &RigOutput) -> f64 {
    out.metrics()["accel_p2p_first_mps2"]
        .as_f64()
        .unwrap_or_else(|| panic!("no first shuffle p2p: {}", out.metrics()))
}

#[test]
fn python_ecu_runs_the_tip_in_and_damps_the_shuffle() {
    let mut rig = external_rig(&[]).spawn();
    let (ecu, log) = start_ecu(&mut rig, &[]);
    let (out, ecu_log) = finish(ecu, &log, rig);
    assert_completed(&out, &ecu_log);
    let ctx = format!("python ecu stderr: {ecu_log}\nlogs:\n{}", logs_of(&out.out));
    let e = external(&out);
    // 10 s at 100 Hz: the rig saw (nearly) every command, none rejected.
    let accepted = e["accepted"].as_u64().unwrap();
    assert!(accepted > 900, "accepted {accepted}: {e}\n{ctx}");
    assert_eq!(e["rejected"], 0, "{e}\n{ctx}");
    assert!(e["sample_age_us"]["p50"].as_f64().unwrap() > 0.0, "{e}");
    assert_eq!(
        e["timing_report"], true,
        "the ECU sends a final timing report: {e}\n{ctx}"
    );
    let t = &out.summary()["timing"]["controller"];
    assert!(
        t["cycles"].as_u64().unwrap() > 900,
        "python timing report: {t}"
    );
    // It ran the whole time: never silent. (A Python loop on a loaded
    // 2-core machine can miss the actuator's 30 ms watchdog now and then;
    // a brief failsafe is then recorded, which is the rig working.) A
    // silence is the ECU's unless the host stalled the rig's own SCHED_FIFO
    // plant as long (`rig run`'s 100 ms silence threshold): then nothing
    // ran, the ECU included.
    let f = faults(&out);
    let plant_stall_us = out.summary()["timing"]["plant"]["wake_late_us"]["max"]
        .as_f64()
        .unwrap_or(0.0);
    assert!(
        !f.iter().any(|(_, k, _)| k.starts_with("external-")) || plant_stall_us >= 90_000.0,
        "faults {f:?} (the plant's longest wake-up delay {plant_stall_us} µs: no host stall)\n{ctx}"
    );
    assert!(
        ecu_log.contains("python-ecu:") && ecu_log.contains("cycles"),
        "{ecu_log}"
    );

    let none = RigRun::new("tip-in", "inprocess").controller("none").run();
    none.assert_completed();
    let (py, base) = (p2p(&out), p2p(&none));
    assert!(
        py < 0.7 * base,
        "first shuffle p2p: python ECU {py:.3} m/s² vs none {base:.3} m/s²\n{ctx}"
    );
    eprintln!("first shuffle p2p: python ECU {py:.3} m/s², none {base:.3} m/s²");
}

#[test]
fn killing_the_python_ecu_mid_run_makes_the_actuator_fail_safe() {
    let mut rig = external_rig(&[]).spawn();
    let (mut ecu, log) = start_ecu(&mut rig, &[]);
    // Connect + start take well under a second: this is mid-run (10 s).
    std::thread::sleep(Duration::from_secs(5));
    ecu.kill().unwrap();
    ecu.wait().unwrap();
    let (out, ecu_log) = finish(ecu, &log, rig);
    assert_completed(&out, &ecu_log);
    let f = faults(&out);
    let ctx = format!(
        "faults {f:?}\npython: {ecu_log}\nlogs:\n{}",
        logs_of(&out.out)
    );
    let silent = f
        .iter()
        .find(|(p, k, _)| p == "controller" && k == "external-silent")
        .unwrap_or_else(|| panic!("no external-silent\n{ctx}"));
    // The fail-safe the kill caused: the episode nearest the silence (a
    // Python ECU stalled once at start-up on a loaded machine, and the rig
    // rightly reported that episode too).
    let failsafe = f
        .iter()
        .filter(|(p, k, _)| p == "actuator" && k == "failsafe")
        .min_by(|a, b| (a.2 - silent.2).abs().total_cmp(&(b.2 - silent.2).abs()))
        .unwrap_or_else(|| panic!("no failsafe\n{ctx}"));
    assert!(
        failsafe.2 > 2.0 && failsafe.2 < 9.0,
        "failsafe at {} s\n{ctx}",
        failsafe.2
    );
    assert!(
        (silent.2 - failsafe.2).abs() < 1.0,
        "silence at {} s, failsafe at {} s\n{ctx}",
        silent.2,
        failsafe.2
    );
    let e = external(&out);
    assert!(e["accepted"].as_u64().unwrap() > 100, "{e}");
    // The verdict says from when on the run measured the fail-safe.
    let stopped = out.summary()["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .find(|w| w["kind"] == "external-stopped")
        .unwrap_or_else(|| panic!("no external-stopped warning\n{ctx}"))
        .clone();
    assert!(
        stopped["detail"]
            .as_str()
            .unwrap()
            .contains(&format!("silent from t = {:.3} s", silent.2)),
        "{stopped}\n{ctx}"
    );
}

#[test]
fn an_ecu_of_another_session_or_abi_version_is_refused_and_counted() {
    for (flag, value, counter, line) in [
        ("--session", "12345", "rejected_session", "wrong session"),
        (
            "--abi-version",
            "9",
            "rejected_abi_version",
            "bus ABI version 9, this rig speaks 2",
        ),
    ] {
        let mut rig = external_rig(&[]).set("drive.duration_s=2").spawn();
        let (ecu, log) = start_ecu(&mut rig, &[flag, value]);
        let (out, ecu_log) = finish(ecu, &log, rig);
        let e = external(&out);
        let ctx = format!(
            "{flag} {value}: {e}\nstderr: {}\npython: {ecu_log}",
            out.stderr
        );
        // Connected, nothing accepted: the run is refused (exit 1), the
        // reason on the last line, naming the counts.
        assert_eq!(out.status.code(), Some(1), "{ctx}");
        assert_eq!(out.summary()["outcome"], "refused", "{ctx}");
        let last = out.stderr.lines().last().unwrap_or("");
        assert!(
            last.starts_with("rig: run refused: the external controller connected but none of its")
                && last.contains(&format!("{} rejected", e["rejected"])),
            "{ctx}"
        );
        assert_eq!(e["accepted"], 0, "{ctx}");
        assert!(e[counter].as_u64().unwrap() > 100, "{ctx}");
        assert_eq!(e["rejected"], e[counter], "{ctx}");
        // One line on the rig's stderr, not one per message.
        let refused: Vec<&str> = out
            .stderr
            .lines()
            .filter(|l| l.starts_with("rig: refused controller/command"))
            .collect();
        assert_eq!(refused.len(), 1, "{ctx}");
        assert!(refused[0].contains(line), "{ctx}");
        // Never used: the actuator saw no valid command and failed safe.
        let f = faults(&out);
        assert!(
            f.iter().any(|(p, k, _)| p == "actuator" && k == "failsafe"),
            "{f:?}\n{ctx}"
        );
        let rejected_by_actuator = out.summary()["timing"]["actuator"]["rejected_messages"]
            .as_u64()
            .unwrap();
        assert!(
            rejected_by_actuator > 100,
            "actuator rejected {rejected_by_actuator}\n{ctx}"
        );
    }
}

#[test]
fn nothing_connecting_is_one_clear_line_and_exit_1() {
    let out = RigRun::new("tip-in", "realtime")
        .arg("--external")
        .arg("controller")
        .arg("--connect-timeout")
        .arg("1")
        .run();
    assert_eq!(out.status.code(), Some(1), "stderr: {}", out.stderr);
    let last = out.stderr.lines().last().unwrap_or("");
    assert!(
        last.contains("nothing connected within 1 s") && last.contains("controller/command"),
        "stderr: {}",
        out.stderr
    );
    assert!(out.stderr.contains("connect.json"), "{}", out.stderr);
    // The rig's own processes were stopped: nothing of this run is left running.
    let bad = RigRun::new("tip-in", "realtime")
        .arg("--external")
        .arg("plant")
        .run();
    assert_eq!(bad.status.code(), Some(2), "{}", bad.stderr);
    assert!(
        bad.stderr
            .contains("--external plant: expected actuator or controller"),
        "{}",
        bad.stderr
    );
    let kill = RigRun::new("tip-in", "realtime")
        .arg("--external")
        .arg("controller")
        .arg("--kill")
        .arg("controller@1")
        .run();
    assert_eq!(kill.status.code(), Some(2), "{}", kill.stderr);
}

#[test]
fn python_ecu_follows_the_lockstep_protocol() {
    let mut rig = RigRun::new("tip-in", "lockstep")
        .set("drive.duration_s=7")
        .arg("--external")
        .arg("controller")
        .arg("--connect-timeout")
        .arg("60")
        .spawn();
    let (ecu, log) = start_ecu(&mut rig, &[]);
    let (out, ecu_log) = finish(ecu, &log, rig);
    assert_completed(&out, &ecu_log);
    let ctx = format!("python: {ecu_log}\nlogs:\n{}", logs_of(&out.out));
    let e = external(&out);
    // Lockstep: exactly one command per 10th plant tick, none lost.
    assert_eq!(e["accepted"], 700, "{e}\n{ctx}");
    assert!(faults(&out).is_empty(), "{:?}\n{ctx}", faults(&out));
    let none = RigRun::new("tip-in", "inprocess")
        .controller("none")
        .set("drive.duration_s=7")
        .run();
    let (py, base) = (p2p(&out), p2p(&none));
    assert!(
        py < 0.7 * base,
        "first shuffle p2p: python ECU {py:.3} vs none {base:.3}\n{ctx}"
    );
}

/// `--external actuator`: here the rig's own actuator-model binary, started
/// by hand from what connect.json says, plays the external actuator.
#[test]
fn an_external_actuator_attaches_from_connect_json() {
    let mut rig = RigRun::new("tip-in", "realtime")
        .set("drive.duration_s=3")
        .arg("--external")
        .arg("actuator")
        .arg("--connect-timeout")
        .arg("60")
        .spawn();
    let connect = rig
        .wait_for_file("connect.json", Duration::from_secs(60))
        .expect("connect.json");
    let info: Value = serde_json::from_str(&std::fs::read_to_string(&connect).unwrap()).unwrap();
    let log = rig.out().join("external-actuator.stderr");
    let actuator = Command::new(clutch_hil_tests::bin("actuator-model"))
        .args([
            "--instance",
            info["instance"].as_str().unwrap(),
            "--session",
            &info["session_id"].to_string(),
            "--mode",
            "realtime",
            "--spec",
        ])
        .arg(info["spec"].as_str().unwrap())
        .stdin(Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .unwrap();
    let (out, alog) = finish(actuator, &log, rig);
    out.assert_completed();
    let e = &out.summary()["external"][0];
    assert_eq!(e["process"], "actuator", "{e}");
    assert!(e["accepted"].as_u64().unwrap() > 2500, "{e}\n{alog}");
    assert_eq!(e["timing_report"], true, "{e}");
    assert!(
        out.summary()["timing"]["actuator"]["cycles"]
            .as_u64()
            .unwrap()
            > 2500
    );
}
