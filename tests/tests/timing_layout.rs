//! Issue 13 end to end, over real processes and shared memory: lockstep with
//! `lockstep_wait = "spin"` is bit-identical to in-process; a realtime run
//! records the per-process layout (requested vs obtained, phases, the
//! logger's knobs) and the wake logs; bad timing sections are exit-2 errors
//! naming the field, before anything runs. Behaviour only, never speed.

use std::time::Duration;

use clutch_hil_tests::{bin, require_binaries, run_binary, RigRun};
use hil_core::signals;
use viewer::rrd::read_trace;

/// The 1 kHz and 100 Hz entities the plant, actuator and controller write
/// (the signal schema's).
fn plant_side() -> Vec<&'static str> {
    signals::fixed_groups().iter().map(|g| g.entity()).collect()
}

#[test]
fn spin_lockstep_is_bit_identical_to_inprocess() {
    assert_spin_lockstep_equals_inprocess(&[]);
}

/// Spin followers read the data as soon as it is in shared memory (not at
/// the tick event): delayed, jittered and dropped messages and an ECU on
/// another period must still land on the same ticks as in-process.
#[test]
fn spin_lockstep_with_link_faults_and_a_5_ms_ecu_is_bit_identical_to_inprocess() {
    assert_spin_lockstep_equals_inprocess(&[
        "controller.period_ms=5",
        "links.sensors_controller.delay_ms=2",
        "links.sensors_controller.jitter_ms=2",
        "links.controller_actuator.delay_ms=1",
        "links.controller_actuator.drop_prob=0.1",
        "links.actuator_plant.jitter_ms=1",
    ]);
}

fn assert_spin_lockstep_equals_inprocess(sets: &[&str]) {
    let short = "drive.duration_s=7";
    let mut ls = RigRun::new("tip-in", "lockstep")
        .controller("gain-scheduled")
        .set(short)
        .set("timing.lockstep_wait=\"spin\"");
    let mut ip = RigRun::new("tip-in", "inprocess")
        .controller("gain-scheduled")
        .set(short);
    for s in sets {
        ls = ls.set(s);
        ip = ip.set(s);
    }
    let ls = ls.spawn();
    let ip = ip.run();
    let ls = ls.wait();
    ls.assert_completed();
    ip.assert_completed();
    let s = ls.summary();
    assert_eq!(s["rt"]["lockstep_wait"], "spin", "{}", s["rt"]);
    assert_eq!(s["trace"]["samples"], 7000);
    assert_eq!(s["trace"]["dropped"], 0);
    assert!(
        s["faults"].as_array().unwrap().is_empty(),
        "{}",
        s["faults"]
    );
    for p in ["plant", "actuator", "controller"] {
        assert_eq!(
            s["timing"][p]["cycle_allocations"], 0,
            "spin lockstep: {p} allocated inside its ticks"
        );
    }
    let (a, b) = (
        read_trace(ls.trace_path()).unwrap(),
        read_trace(ip.trace_path()).unwrap(),
    );
    let mut compared = 0usize;
    for e in plant_side() {
        let (ea, eb) = (
            a.entity(e)
                .unwrap_or_else(|| panic!("lockstep trace has no {e}")),
            b.entity(e)
                .unwrap_or_else(|| panic!("inprocess trace has no {e}")),
        );
        assert!(!ea.is_empty(), "{e} is empty");
        assert_eq!(ea.series_names, eb.series_names, "{e}: series");
        assert_eq!(ea.tick, eb.tick, "{e}: tick stamps");
        assert_eq!(ea.sim_time_ns, eb.sim_time_ns, "{e}: sim_time stamps");
        for (c, name) in ea.series_names.iter().enumerate() {
            let (va, vb) = (&ea.values[c], &eb.values[c]);
            assert_eq!(va.len(), vb.len(), "{e}/{name}: lengths");
            if let Some(i) = (0..va.len()).find(|&i| va[i].to_bits() != vb[i].to_bits()) {
                panic!(
                    "{e}/{name}: spin lockstep differs from inprocess at tick {}: {:e} vs {:e}",
                    ea.tick[i], va[i], vb[i]
                );
            }
            compared += va.len();
        }
    }
    for k in ["accel_p2p_first_mps2", "clutch_work_j", "settling_time_s"] {
        assert_eq!(ls.metrics()[k], ip.metrics()[k], "metric {k}");
    }
    println!(
        "spin lockstep vs inprocess {sets:?}: {compared} values bit-identical; loop wall {} s",
        s["loop_wall_s"]
    );
}

#[test]
fn realtime_run_records_the_layout_per_process() {
    let run = RigRun::new("tip-in", "realtime")
        .controller("gain-scheduled")
        .set("drive.duration_s=2")
        .set("timing.wake_log=true")
        .set("timing.controller.phase_us=450")
        .set("timing.viewer.cpus=[0]")
        .run();
    run.assert_completed();
    let rt = &run.summary()["rt"];
    let req = &rt["requested"];
    // default layout: plant 0, actuator 600; the ECU's own section wins
    assert_eq!(req["plant"]["phase_us"], 0, "{rt}");
    assert_eq!(req["actuator"]["phase_us"], 600, "{rt}");
    assert_eq!(req["controller"]["phase_us"], 450, "{rt}");
    assert_eq!(req["viewer"]["cpus"], serde_json::json!([0]), "{rt}");
    assert!(req["viewer"]["rt_priority"].is_null(), "{rt}");
    for p in ["plant", "actuator", "controller", "viewer"] {
        let got = &rt["obtained"][p];
        assert!(got["sched_policy"].is_string(), "obtained.{p}: {rt}");
    }
    assert_eq!(
        rt["obtained"]["viewer"]["cpus"],
        serde_json::json!([0]),
        "the rig pins the logger: {rt}"
    );
    assert_eq!(rt["obtained"]["viewer"]["sched_policy"], "SCHED_OTHER");
    // RT priority by default where permitted (root here, as in CI): the
    // rate-monotonic SCHED_FIFO layout and mlockall, granted per process.
    if clutch_hil_tests::is_root() {
        assert_eq!(rt["default"]["rt"], "granted", "{rt}");
        assert_eq!(rt["default"]["rt_priority"], 80, "{rt}");
        for (p, prio) in [("plant", 80), ("actuator", 79), ("controller", 70)] {
            let got = &rt["obtained"][p];
            assert_eq!(got["sched_policy"], "SCHED_FIFO", "obtained.{p}: {rt}");
            assert_eq!(got["rt_priority"], prio, "obtained.{p}: {rt}");
            assert_eq!(got["mlockall"], true, "obtained.{p}: {rt}");
        }
    }
    // the wake logs: one entry per executed cycle, as many as the summary counts
    for (p, period_ns, phase_ns) in [
        ("plant", 1_000_000, 0),
        ("actuator", 1_000_000, 600_000),
        ("controller", 10_000_000, 450_000),
    ] {
        let text = std::fs::read_to_string(run.out.join(format!("wake-{p}.json")))
            .unwrap_or_else(|e| panic!("wake-{p}.json: {e}"));
        let doc: serde_json::Value = serde_json::from_str(&text).unwrap();
        assert_eq!(doc["period_ns"], period_ns, "{p}");
        assert_eq!(doc["phase_ns"], phase_ns, "{p}");
        let n = doc["log"]["cycle"].as_array().unwrap().len() as u64;
        let cycles = run.summary()["timing"][p]["cycles"].as_u64().unwrap();
        assert!(
            n > 0 && n == cycles,
            "{p}: wake log has {n} cycles, summary counts {cycles}"
        );
        let missed: u64 = doc["log"]["missed"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| m.as_u64().unwrap())
            .sum();
        let misses = run.summary()["timing"][p]["deadline_misses"]
            .as_u64()
            .unwrap();
        assert!(missed >= misses, "{p}: the log's misses ({missed}) include the summary's ({misses}; the summary leaves out the start-up grace)");
    }
    // without the flag nothing is written
    let plain = RigRun::new("tip-in", "realtime")
        .set("drive.duration_s=1")
        .run();
    plain.assert_completed();
    assert!(!plain.out.join("wake-plant.json").exists());
}

#[test]
fn bad_timing_sections_are_one_line_exit_2_before_anything_runs() {
    require_binaries();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("out");
    let out = out.to_str().unwrap();
    for (set, key) in [
        ("timing.viewer.rt_priority=50", "timing.viewer.rt_priority"),
        ("timing.viewer.spin_us=100", "timing.viewer.spin_us"),
        ("timing.actuator.phase_us=1000", "timing.actuator.phase_us"),
        (
            "timing.controller.phase_us=20000",
            "timing.controller.phase_us",
        ),
        ("timing.plant.rt_priority=0", "timing.plant.rt_priority"),
        ("timing.lockstep_wait=\"poll\"", "timing.lockstep_wait"),
        ("timing.ecu.rt_priority=10", "ecu"),
    ] {
        let args = [
            "run", "tip-in", "--mode", "realtime", "--out", out, "--quiet", "--set", set,
        ];
        let (st, stdout, stderr) = run_binary(&bin("rig"), &args, Duration::from_secs(60));
        assert_eq!(st.code(), Some(2), "--set {set}: {st}: {stderr}");
        assert!(!stderr.contains("panicked"), "--set {set}: {stderr}");
        assert_eq!(
            stderr.trim().lines().count(),
            1,
            "--set {set}: expected one line: {stderr:?}"
        );
        assert!(
            stderr.contains(key),
            "--set {set}: the error must name {key}: {stderr:?}"
        );
        assert!(stdout.trim().is_empty(), "--set {set}: {stdout:?}");
        assert!(
            !std::path::Path::new(out).join("summary.json").exists(),
            "--set {set}: something ran"
        );
    }
}

/// `--no-rt`: the RT layout is not requested even where permitted, and the
/// summary says why.
#[test]
fn no_rt_runs_without_rt_priority() {
    let run = RigRun::new("tip-in", "realtime")
        .set("drive.duration_s=1")
        .arg("--no-rt")
        .run();
    run.assert_completed();
    let rt = &run.summary()["rt"];
    assert_eq!(rt["default"]["rt"], "off", "{rt}");
    assert_eq!(rt["default"]["because"], "--no-rt", "{rt}");
    for p in ["plant", "actuator", "controller"] {
        assert_eq!(
            rt["obtained"][p]["sched_policy"], "SCHED_OTHER",
            "{p}: {rt}"
        );
        assert!(rt["requested"][p]["rt_priority"].is_null(), "{p}: {rt}");
    }
}
