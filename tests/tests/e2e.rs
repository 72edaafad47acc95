//! End-to-end tests: the real `rig`, `plant-rt`, `actuator-model`,
//! `controller-rt` and `viewer` binaries over real iceoryx2 shared memory.
//!
//! Build the binaries first (this package does not depend on them):
//! `cargo build --release --workspace --bins`, then
//! `cargo test --release -p clutch-hil-tests`.
//!
//! Every run gets its own temporary folder and iceoryx2 instance id, so the
//! tests run in parallel. They check behaviour, never speed: the only
//! wall-clock-dependent checks are loose plausibility bounds.

use std::time::Duration;

use clutch_hil_tests::{bin, require_binaries, run_binary, RigOutput, RigRun};
use hil_core::signals;
use serde_json::Value;
use viewer::rrd::{read_trace, Trace};

/// Entities written from the plant, actuator and controller messages, from
/// the signal schema (the `/timing/*` entities exist only in
/// realtime/lockstep and are not signals).
fn plant_side() -> Vec<&'static str> {
    signals::fixed_groups().iter().map(|g| g.entity()).collect()
}
/// The 1 kHz entities: one row per plant tick.
fn per_tick() -> Vec<&'static str> {
    signals::PLANT
        .iter()
        .map(|g| g.entity)
        .chain([signals::SENSORS.entity, signals::ACTUATOR.entity])
        .collect()
}
/// The 100 Hz entities: one row per controller step (every 10th tick).
const PER_CONTROLLER_STEP: [&str; 2] = [signals::CONTROLLER.entity, signals::COMMAND.entity];

/// Shortened tip-in (event at 6 s, 1 s after it) for the lockstep tests.
const SHORT: &str = "drive.duration_s=7";
const SHORT_TICKS: usize = 7000;

fn lockstep(controller: &str) -> RigRun {
    RigRun::new("tip-in", "lockstep")
        .controller(controller)
        .set(SHORT)
}

fn inprocess(controller: &str) -> RigRun {
    RigRun::new("tip-in", "inprocess")
        .controller(controller)
        .set(SHORT)
}

fn read(run: &RigOutput) -> Trace {
    read_trace(run.trace_path()).unwrap_or_else(|e| panic!("{}: {e:#}", run.trace_path().display()))
}

/// The raw text of a flat JSON object `"key": { … }` of a pretty-printed
/// file, without whitespace: two files whose floats are bit-identical print
/// them identically (shortest round-trip representation), and this does not
/// depend on how precisely serde_json parses them back.
fn raw_flat_object(text: &str, key: &str) -> String {
    let needle = format!("\"{key}\": {{");
    let start = text
        .find(&needle)
        .unwrap_or_else(|| panic!("no \"{key}\" object in:\n{text}"));
    let rest = &text[start..];
    let end = rest.find('}').expect("object end");
    rest[..=end]
        .chars()
        .filter(|c| !c.is_whitespace())
        .collect()
}

fn summary_text(run: &RigOutput) -> String {
    std::fs::read_to_string(run.out.join("summary.json")).expect("summary.json")
}

/// summary.json metrics of two runs: equal as JSON values and as text.
fn assert_same_metrics(what: &str, a: &RigOutput, b: &RigOutput) {
    assert_eq!(
        a.metrics(),
        b.metrics(),
        "{what}: metrics differ\n{}{}",
        context(a),
        context(b)
    );
    assert_eq!(
        raw_flat_object(&summary_text(a), "metrics"),
        raw_flat_object(&summary_text(b), "metrics"),
        "{what}: metrics text differs\n{}{}",
        context(a),
        context(b)
    );
}

/// What to look at when two runs differ: faults, warnings and process logs.
fn context(run: &RigOutput) -> String {
    let s = run.summary();
    format!(
        "--- run {:?}\nfaults: {}\nwarnings: {}\ntrace: {}\n{}\n",
        run.args,
        s["faults"],
        s["rt"]["warnings"],
        s["trace"],
        clutch_hil_tests::logs_of(&run.out)
    )
}

/// Every series of the plant-side entities of `a` and `b`: same names, same
/// `tick` and `sim_time` stamps, and every value bit-identical
/// (`f64::to_bits`, so 0.0 ≠ −0.0 and NaN payloads count). Also checked
/// with `viewer::diff::diff` at zero tolerance, the `rig inspect --diff` path.
fn assert_bit_identical(what: &str, a: &Trace, b: &Trace, ctx: &str) {
    let only = |t: &Trace| {
        let mut t = t.clone();
        t.entities.retain(|k, _| plant_side().contains(&k.as_str()));
        t
    };
    let (pa, pb) = (only(a), only(b));
    for e in plant_side() {
        for (side, t) in [("A", &pa), ("B", &pb)] {
            let ent = t.entity(e).unwrap_or_else(|| {
                panic!(
                    "{what}: trace {side} ({}) has no entity {e}",
                    t.path.display()
                )
            });
            assert!(
                !ent.is_empty() && !ent.series_names.is_empty(),
                "{what}: trace {side}: {e} is empty"
            );
        }
    }
    let report = viewer::diff::diff(&pa, &pb, 0.0, 0.0);
    assert!(
        report.is_equal(),
        "{what}: traces differ (A = {}, B = {}):\n{report}\n{ctx}",
        pa.path.display(),
        pb.path.display()
    );

    let mut problems = Vec::new();
    let mut compared = 0usize;
    for e in plant_side() {
        let (ea, eb) = (pa.entity(e).unwrap(), pb.entity(e).unwrap());
        if ea.series_names != eb.series_names {
            problems.push(format!(
                "{e}: series {:?} vs {:?}",
                ea.series_names, eb.series_names
            ));
            continue;
        }
        if ea.tick != eb.tick || ea.sim_time_ns != eb.sim_time_ns {
            problems.push(format!(
                "{e}: stamps differ ({} vs {} rows)",
                ea.len(),
                eb.len()
            ));
            continue;
        }
        for (c, name) in ea.series_names.iter().enumerate() {
            let (va, vb) = (&ea.values[c], &eb.values[c]);
            let bad: Vec<usize> = (0..va.len())
                .filter(|&i| va[i].to_bits() != vb[i].to_bits())
                .collect();
            compared += va.len();
            if let Some(&i) = bad.first() {
                problems.push(format!(
                    "{e}: {name}: {} of {} values differ, first at tick {}: {:e} vs {:e}",
                    bad.len(),
                    va.len(),
                    ea.tick[i],
                    va[i],
                    vb[i]
                ));
            }
        }
    }
    assert!(
        problems.is_empty(),
        "{what}: not bit-identical:\n  {}\n{ctx}",
        problems.join("\n  ")
    );
    println!(
        "{what}: {} series, {compared} values bit-identical",
        report.series.len()
    );
}

fn faults(run: &RigOutput) -> &Vec<Value> {
    run.summary()["faults"]
        .as_array()
        .expect("faults is an array")
}

fn assert_no_faults(what: &str, run: &RigOutput) {
    assert!(
        faults(run).is_empty(),
        "{what}: a clean run reported faults: {}",
        run.summary()["faults"]
    );
}

fn num(v: &Value, path: &str) -> f64 {
    v.pointer(path)
        .and_then(Value::as_f64)
        .unwrap_or_else(|| panic!("{path}: not a number in summary: {v}"))
}

/// `controller.period_ms` over IPC (issue 10): a 5 ms ECU in lockstep is the
/// in-process run of the same spec, bit for bit, with twice the ECU steps.
#[test]
fn a_5_ms_ecu_in_lockstep_equals_inprocess_bit_for_bit() {
    let period = "controller.period_ms=5";
    let ls = lockstep("gain-scheduled").set(period).spawn();
    let ip = inprocess("gain-scheduled").set(period).run();
    let ls = ls.wait();
    ls.assert_completed();
    ip.assert_completed();
    let what = "tip-in/gain-scheduled, 5 ms ECU, lockstep vs inprocess";
    assert_no_faults(what, &ls);
    assert_topics_add_up(what, ls.summary());
    let steps = ls.summary()["trace"]["topics"]["controller/state"]["logged"]
        .as_u64()
        .unwrap();
    assert_eq!(
        steps as usize,
        SHORT_TICKS / 5,
        "{what}: one ECU step per 5 ticks"
    );
    assert_bit_identical(what, &read(&ls), &read(&ip), &context(&ls));
    assert_same_metrics(what, &ls, &ip);
}

#[test]
fn lockstep_equals_inprocess_bit_for_bit() {
    for controller in ["gain-scheduled", "none"] {
        // Both at once: they share nothing (lockstep has its own instance id).
        let ls = lockstep(controller).spawn();
        let ip = inprocess(controller).run();
        let ls = ls.wait();
        ls.assert_completed();
        ip.assert_completed();
        let what = format!("tip-in/{controller} lockstep vs inprocess");
        assert_eq!(ls.summary()["mode"], "lockstep");
        assert_eq!(ip.summary()["mode"], "inprocess");
        assert_eq!(ls.summary()["controller"], controller);
        assert_no_faults(&what, &ls);
        assert_eq!(
            ls.summary()["trace"]["samples"],
            SHORT_TICKS,
            "{what}: lockstep trace samples"
        );
        assert_eq!(
            ls.summary()["trace"]["dropped"],
            0,
            "{what}: lockstep must not drop samples"
        );
        assert_topics_add_up(&what, ls.summary());
        assert_eq!(
            ip.summary()["trace"]["samples"],
            SHORT_TICKS,
            "{what}: inprocess trace samples"
        );
        let (ls_trace, ip_trace) = (read(&ls), read(&ip));
        // Both named the same way in the viewer's recordings list.
        for (t, mode) in [(&ls_trace, "lockstep"), (&ip_trace, "inprocess")] {
            let name = t.recording_name.as_deref().unwrap_or_default();
            assert!(
                name.starts_with(&format!("tip-in / {controller} / {mode} / ")),
                "{what}: recording name {name:?}"
            );
        }
        assert_bit_identical(&what, &ls_trace, &ip_trace, &context(&ls));
        assert_same_metrics(&what, &ls, &ip);
        println!(
            "{what}: accel_p2p_first {} m/s², clutch_work {} J",
            ls.metrics()["accel_p2p_first_mps2"],
            ls.metrics()["clutch_work_j"]
        );
    }
}

fn assert_ordered_percentiles(what: &str, p: &Value) {
    let get = |k: &str| {
        p[k].as_f64()
            .unwrap_or_else(|| panic!("{what}.{k}: not a number: {p}"))
    };
    let v = [get("min"), get("p50"), get("p99"), get("p999"), get("max")];
    assert!(
        v.windows(2).all(|w| w[0] <= w[1]),
        "{what}: percentiles not ordered min ≤ p50 ≤ p99 ≤ p999 ≤ max: {p}"
    );
    assert!(v[0] >= 0.0, "{what}: negative time: {p}");
}

/// Every key of the summary.json spec, with the right type.
fn assert_summary_shape(s: &Value) {
    for k in ["scenario", "controller", "mode", "outcome"] {
        assert!(s[k].is_string(), "summary.{k} missing or not a string: {s}");
    }
    assert!(s["duration_s"].is_number(), "summary.duration_s");
    let m = &s["metrics"];
    for k in [
        "accel_p2p_first_mps2",
        "accel_overshoot_pct",
        "jerk_max_mps3",
        "shuffle_freq_hz",
        "settling_time_s",
        "response_delay_s",
    ] {
        assert!(
            m.get(k).is_some_and(|v| v.is_number() || v.is_null()),
            "summary.metrics.{k} missing: {m}"
        );
    }
    for k in ["clutch_work_j", "clutch_slip_rad", "max_slip_speed_rad_s"] {
        assert!(
            m[k].is_number(),
            "summary.metrics.{k} missing or not a number: {m}"
        );
    }
    let t = &s["timing"];
    for p in ["plant", "actuator", "controller"] {
        let pt = &t[p];
        for k in [
            "cycles",
            "deadline_misses",
            "max_consecutive_misses",
            "cycle_allocations",
        ] {
            assert!(
                pt[k].is_u64(),
                "summary.timing.{p}.{k} missing or not a count: {pt}"
            );
        }
        for h in ["wake_late_us", "exec_us"] {
            for q in ["min", "p50", "p99", "p999", "max"] {
                assert!(
                    pt[h][q].is_number(),
                    "summary.timing.{p}.{h}.{q} missing: {pt}"
                );
            }
        }
    }
    assert!(
        t.get("e2e_latency_us").is_some(),
        "summary.timing.e2e_latency_us missing"
    );
    let tr = &s["trace"];
    assert!(
        tr["path"].is_string() && tr["samples"].is_u64() && tr["dropped"].is_u64(),
        "summary.trace: {tr}"
    );
    assert!(s["faults"].is_array(), "summary.faults: {}", s["faults"]);
}

/// `summary.trace.topics`: every bus topic is there, nothing was lost
/// (sent = logged, dropped 0), and `trace.dropped` is their sum.
fn assert_topics_add_up(what: &str, s: &Value) {
    let topics = s["trace"]["topics"]
        .as_object()
        .unwrap_or_else(|| panic!("{what}: no summary.trace.topics: {}", s["trace"]));
    for t in [
        "plant/state",
        "plant/sensors",
        "actuator/state",
        "controller/command",
        "controller/state",
        "timing/report",
    ] {
        let c = &topics
            .get(t)
            .unwrap_or_else(|| panic!("{what}: no summary.trace.topics.{t}"));
        let (sent, logged, dropped) = (num(c, "/sent"), num(c, "/logged"), num(c, "/dropped"));
        assert!(sent > 0.0, "{what}: {t}: nothing sent: {c}");
        assert_eq!(
            sent - logged,
            dropped,
            "{what}: {t}: sent − logged ≠ dropped: {c}"
        );
        assert_eq!(dropped, 0.0, "{what}: {t} lost samples: {c}");
    }
    let total: u64 = topics
        .values()
        .map(|c| c["dropped"].as_u64().unwrap())
        .sum();
    assert_eq!(
        s["trace"]["dropped"].as_u64(),
        Some(total),
        "{what}: trace.dropped is not the sum over topics"
    );
}

#[test]
fn realtime_tip_in_completes_with_plausible_statistics() {
    // The controlled run and the uncontrolled baseline, concurrently (two
    // instance ids): 10 s of wall time instead of 20.
    let ctl = RigRun::new("tip-in", "realtime").spawn();
    let base = RigRun::new("tip-in", "realtime").controller("none").spawn();
    let (ctl, base) = (ctl.wait(), base.wait());

    for (what, run) in [
        ("realtime tip-in (default controller)", &ctl),
        ("realtime tip-in (none)", &base),
    ] {
        run.assert_completed();
        let s = run.summary();
        assert_summary_shape(s);
        assert_eq!(s["scenario"], "tip-in");
        assert_eq!(s["mode"], "realtime");
        assert_eq!(s["duration_s"], 10.0);
        let t = &s["timing"];
        println!(
            "{what}: wall {:.2} s; cycles plant {} actuator {} controller {}; misses plant {} actuator {} controller {}; \
             wake-late p99 plant {} µs; e2e p50 {} µs p99 {} µs; trace {} samples, {} dropped; faults {}",
            run.wall.as_secs_f64(),
            t["plant"]["cycles"], t["actuator"]["cycles"], t["controller"]["cycles"],
            t["plant"]["deadline_misses"], t["actuator"]["deadline_misses"], t["controller"]["deadline_misses"],
            t["plant"]["wake_late_us"]["p99"], t["e2e_latency_us"]["p50"], t["e2e_latency_us"]["p99"],
            s["trace"]["samples"], s["trace"]["dropped"], s["faults"]
        );
        // The plant runs exactly duration / tick ticks, late or not.
        assert_eq!(t["plant"]["cycles"], 10_000, "{what}: plant cycles");
        // The other loops: every release from the common start until the
        // rig's stop either ran or was counted as a missed deadline (skipped),
        // however loaded the machine is. The run spans 10 s of releases; the
        // margins are the start and stop hand-shakes, not the load.
        for (p, releases) in [("actuator", 10_000.0), ("controller", 1_000.0)] {
            let ran = num(t, &format!("/{p}/cycles"));
            let missed = num(t, &format!("/{p}/deadline_misses"));
            assert!(ran > 0.0, "{what}: {p} never ran");
            assert!(
                ran + missed >= 0.99 * releases && ran + missed <= 1.2 * releases,
                "{what}: {p}: {ran} cycles + {missed} misses do not account for {releases} releases"
            );
        }
        for p in ["plant", "actuator", "controller"] {
            for h in ["wake_late_us", "exec_us", "period_jitter_us"] {
                assert_ordered_percentiles(&format!("{what}: timing.{p}.{h}"), &t[p][h]);
            }
            // Steady-state cycles allocate nothing (iceoryx2's own per-send
            // allocation is excluded by hil_bus::runner::send).
            assert_eq!(
                t[p]["cycle_allocations"], 0,
                "{what}: {p} allocated inside steady-state cycles"
            );
            assert!(
                t[p]["max_consecutive_misses"].as_u64() <= t[p]["deadline_misses"].as_u64(),
                "{what}: {p}: max_consecutive_misses > deadline_misses"
            );
        }
        // Sensor sample → clamp force applied: one plant tick, up to one
        // 10 ms controller period, the actuator tick. Plausibility only.
        let e2e = &t["e2e_latency_us"];
        assert!(e2e.is_object(), "{what}: no e2e latency recorded: {e2e}");
        assert_ordered_percentiles(&format!("{what}: timing.e2e_latency_us"), e2e);
        assert_eq!(
            e2e, &t["plant"]["e2e_latency_us"],
            "{what}: timing.e2e_latency_us is the plant's"
        );
        // Its size depends on the machine (PERFORMANCE.md, `rig bench`); a
        // test only checks that it was measured: a positive, causal latency.
        assert!(
            num(e2e, "/min") > 0.0,
            "{what}: e2e latency must be positive: {e2e}"
        );
        // The logger got every plant tick, and every sample of every topic:
        // the sender's own count equals what was logged (the realtime
        // actuator stamps several cycles with one plant tick; none of them
        // may be lost or counted as lost).
        assert_eq!(s["trace"]["samples"], 10_000, "{what}: trace samples");
        assert_topics_add_up(what, s);
        let trace = read(run);
        let v = trace.entity("/vehicle").expect("/vehicle in trace.rrd");
        assert_eq!(v.len(), 10_000, "{what}: /vehicle rows in trace.rrd");
        // Listed by name in the viewer (not `<unknown>`), opening on
        // `sim_time` with the whole run in view.
        let name = trace.recording_name.as_deref().unwrap_or_default();
        let prefix = format!(
            "tip-in / {} / realtime / ",
            s["controller"].as_str().unwrap()
        );
        assert!(name.starts_with(&prefix), "{what}: recording name {name:?}");
        assert_eq!(
            trace.blueprint_timeline.as_deref(),
            Some(signals::timeline::SIM_TIME),
            "{what}"
        );
        assert_eq!(
            trace.blueprint_play_state.as_deref(),
            Some("Following"),
            "{what}"
        );
        assert!(
            v.tick.iter().enumerate().all(|(i, &k)| k == i as i64),
            "{what}: /vehicle ticks are not 0..10000"
        );
        // No process died or halted in a completed run.
        for f in faults(run) {
            let kind = f["kind"].as_str().unwrap_or("");
            assert!(
                !matches!(
                    kind,
                    "died" | "killed" | "overrun-halt" | "trace-unreadable"
                ),
                "{what}: fault {f}"
            );
        }
    }
    assert_eq!(
        ctl.summary()["controller"],
        "gain-scheduled",
        "the tip-in scenario's default controller"
    );
    assert_eq!(base.summary()["controller"], "none");
    let p2p_ctl = num(ctl.metrics(), "/accel_p2p_first_mps2");
    let p2p_none = num(base.metrics(), "/accel_p2p_first_mps2");
    println!("first shuffle peak-to-peak: gain-scheduled {p2p_ctl:.4} m/s², none {p2p_none:.4} m/s² ({:.0} % less)", 100.0 * (1.0 - p2p_ctl / p2p_none));
    assert!(
        p2p_ctl < p2p_none,
        "the controller did not reduce the shuffle: {p2p_ctl} vs {p2p_none} m/s²"
    );
}

#[test]
fn two_rigs_at_once_do_not_interfere() {
    // Both lockstep rigs at once, each on its own instance id, plus the
    // in-process references (lockstep == inprocess, bit for bit).
    let a = lockstep("none").spawn();
    let b = lockstep("linear").spawn();
    let ref_a = inprocess("none").run();
    let ref_b = inprocess("linear").run();
    let (a, b) = (a.wait(), b.wait());
    for (name, run, reference) in [("none", &a, &ref_a), ("linear", &b, &ref_b)] {
        run.assert_completed();
        reference.assert_completed();
        let what = format!("concurrent lockstep tip-in/{name}");
        assert_eq!(run.summary()["controller"], name, "{what}: controller");
        assert_eq!(
            run.summary()["rt"]["instance"],
            run.instance.as_str(),
            "{what}: the rig used another instance id"
        );
        assert_no_faults(&what, run);
        assert_eq!(
            run.summary()["trace"]["samples"],
            SHORT_TICKS,
            "{what}: samples"
        );
        assert_eq!(run.summary()["trace"]["dropped"], 0, "{what}: dropped");
        assert_eq!(
            run.summary()["timing"]["plant"]["rejected_messages"],
            0,
            "{what}: the plant saw another rig's messages"
        );
        assert_same_metrics(&what, run, reference);
        assert_bit_identical(&what, &read(run), &read(reference), &context(run));
    }
    assert_ne!(
        a.metrics(),
        b.metrics(),
        "different controllers must give different runs"
    );
    println!(
        "accel_p2p_first: none {} m/s², linear {} m/s²",
        a.metrics()["accel_p2p_first_mps2"],
        b.metrics()["accel_p2p_first_mps2"]
    );
}

#[test]
fn rrd_has_one_sample_per_plant_tick_and_inspect_matches_summary() {
    let run = lockstep("gain-scheduled").run();
    run.assert_completed();
    let s = run.summary();
    assert_no_faults("lockstep tip-in", &run);
    let tick_s = num(s, "/parameters/params/sim/tick_s");
    let ticks = (num(s, "/duration_s") / tick_s).round() as usize;
    assert_eq!(ticks, SHORT_TICKS);
    assert_eq!(s["timing"]["plant"]["cycles"], ticks, "plant cycles");
    assert_eq!(s["trace"]["samples"], ticks, "summary trace.samples");
    assert_eq!(s["trace"]["dropped"], 0, "summary trace.dropped");
    // Lockstep counts allocations per tick too: none after start-up.
    for p in ["plant", "actuator", "controller"] {
        assert_eq!(
            s["timing"][p]["cycle_allocations"], 0,
            "lockstep: {p} allocated inside its ticks"
        );
        assert_eq!(
            s["timing"][p]["rejected_messages"], 0,
            "lockstep: {p} rejected messages"
        );
    }
    assert_eq!(
        s["timing"]["controller"]["cycles"],
        ticks / 10,
        "controller steps"
    );

    // `rig inspect --json` recomputes the metrics from the recording.
    let trace_path = run.trace_path();
    let (st, stdout, stderr) = run_binary(
        &bin("rig"),
        &["inspect", trace_path.to_str().unwrap(), "--json"],
        Duration::from_secs(120),
    );
    assert!(st.success(), "rig inspect: {st}: {stderr}");
    let inspect: Value = serde_json::from_str(&stdout)
        .unwrap_or_else(|e| panic!("rig inspect --json: {e}: {stdout}"));
    assert_eq!(
        inspect["metrics"], s["metrics"],
        "rig inspect metrics != summary.json metrics"
    );
    assert_eq!(
        inspect["summary"]["has_footer"], true,
        "the viewer finished the file"
    );
    assert!(
        inspect["summary"]["stopped_early"].is_null(),
        "{}",
        inspect["summary"]["stopped_early"]
    );

    // One row per plant tick, ticks 0..N contiguous, sim_time = tick · dt.
    let trace = read(&run);
    let tick_ns = (tick_s * 1e9).round() as i64;
    for e in per_tick() {
        let ent = trace.entity(e).unwrap_or_else(|| panic!("no {e}"));
        assert_eq!(ent.len(), ticks, "{e}: rows");
        let bad = ent.tick.iter().enumerate().find(|&(i, &k)| k != i as i64);
        assert!(
            bad.is_none(),
            "{e}: ticks not contiguous 0..{ticks}: first mismatch {bad:?}"
        );
        let bad = ent
            .sim_time_ns
            .iter()
            .enumerate()
            .find(|&(i, &t)| t != i as i64 * tick_ns);
        assert!(
            bad.is_none(),
            "{e}: sim_time != tick · {tick_ns} ns: {bad:?}"
        );
    }
    for e in PER_CONTROLLER_STEP {
        let ent = trace.entity(e).unwrap_or_else(|| panic!("no {e}"));
        assert_eq!(
            ent.len(),
            ticks / 10,
            "{e}: rows (one per 10 ms controller step)"
        );
        let bad = ent
            .tick
            .iter()
            .enumerate()
            .find(|&(i, &k)| k != 10 * i as i64);
        assert!(
            bad.is_none(),
            "{e}: controller steps not at ticks 0, 10, 20, …: {bad:?}"
        );
    }
    // The inspect summary counts the same rows.
    for ent in inspect["summary"]["entities"].as_array().expect("entities") {
        let name = ent["entity"].as_str().unwrap();
        if let Some(e) = trace.entity(name) {
            assert_eq!(ent["samples"], e.len(), "rig inspect: {name} samples");
        }
    }
    println!("lockstep tip-in: {ticks} plant ticks, {} entities, metrics identical in summary.json and rig inspect", trace.entities.len());
}

/// A lockstep run ends with the actuator and the controller exiting 0 once
/// the plant signals its last tick. That is the end of the run, not a death:
/// no fault, and `--on-death halt` must not turn it into "failed".
#[test]
fn clean_lockstep_end_is_not_a_process_death() {
    let run = RigRun::new("tip-in", "lockstep")
        .set("drive.duration_s=2")
        .arg("--on-death")
        .arg("halt")
        .run();
    run.assert_completed();
    assert_no_faults("lockstep tip-in with --on-death halt", &run);
    assert_eq!(run.summary()["trace"]["samples"], 2000);
}

fn assert_one_line_usage_error(name: &str, args: &[&str]) {
    let (st, stdout, stderr) = run_binary(&bin(name), args, Duration::from_secs(30));
    let what = format!("{name} {args:?}");
    assert_eq!(
        st.code(),
        Some(2),
        "{what}: exit status {st} (stderr: {stderr})"
    );
    assert!(!stderr.contains("panicked"), "{what}: panicked: {stderr}");
    let lines: Vec<&str> = stderr.lines().filter(|l| !l.trim().is_empty()).collect();
    assert_eq!(
        lines.len(),
        1,
        "{what}: expected one stderr line, got: {stderr:?}"
    );
    assert!(
        lines[0].starts_with(&format!("{name}: ")),
        "{what}: message not prefixed with the process name: {stderr:?}"
    );
    assert!(
        stdout.trim().is_empty(),
        "{what}: printed on stdout: {stdout:?}"
    );
}

#[test]
fn process_binaries_reject_bad_arguments() {
    require_binaries();
    let tmp = tempfile::tempdir().unwrap();
    let bad_json = tmp.path().join("bad.json");
    std::fs::write(&bad_json, "{ not json").unwrap();
    let empty_spec = tmp.path().join("empty.json");
    std::fs::write(&empty_spec, "{}").unwrap();
    let (bad_json, empty_spec) = (bad_json.to_str().unwrap(), empty_spec.to_str().unwrap());
    let missing = tmp.path().join("missing.json");
    let missing = missing.to_str().unwrap();
    let id = clutch_hil_tests::InstanceId::new();
    let id = id.as_str();
    let cases: Vec<Vec<&str>> = vec![
        vec![],
        vec!["--mode", "bogus"],
        vec![
            "--instance",
            id,
            "--session",
            "1",
            "--mode",
            "bogus",
            "--spec",
            missing,
        ],
        vec![
            "--instance",
            id,
            "--session",
            "one",
            "--mode",
            "lockstep",
            "--spec",
            missing,
        ],
        vec![
            "--instance",
            "not an id",
            "--session",
            "1",
            "--mode",
            "lockstep",
            "--spec",
            missing,
        ],
        vec!["--instance", id, "--session", "1", "--mode", "lockstep"],
        vec!["--instance", id, "--session"],
        vec!["--no-such-flag"],
        vec![
            "--instance",
            id,
            "--session",
            "1",
            "--mode",
            "lockstep",
            "--spec",
            missing,
        ],
        vec![
            "--instance",
            id,
            "--session",
            "1",
            "--mode",
            "realtime",
            "--spec",
            bad_json,
        ],
        vec![
            "--instance",
            id,
            "--session",
            "1",
            "--mode",
            "realtime",
            "--spec",
            empty_spec,
        ],
    ];
    for name in ["plant-rt", "actuator-model", "controller-rt"] {
        for args in &cases {
            assert_one_line_usage_error(name, args);
        }
    }
    // The rig itself: bad input is one "error: …" line and exit code 2.
    let out = tmp.path().join("out");
    let out = out.to_str().unwrap();
    for args in [
        vec![
            "run",
            "no-such-scenario",
            "--mode",
            "inprocess",
            "--out",
            out,
            "--quiet",
        ],
        vec![
            "run",
            "tip-in",
            "--mode",
            "inprocess",
            "--out",
            out,
            "--quiet",
            "--set",
            "nosuch.key=1",
        ],
        vec![
            "run",
            "tip-in",
            "--mode",
            "inprocess",
            "--out",
            out,
            "--quiet",
            "--controller",
            "no-such-controller",
        ],
        vec![
            "run",
            "tip-in",
            "--mode",
            "lockstep",
            "--out",
            out,
            "--quiet",
            "--instance",
            "not an id",
        ],
        vec!["inspect", missing],
    ] {
        let (st, _, stderr) = run_binary(&bin("rig"), &args, Duration::from_secs(60));
        assert_eq!(st.code(), Some(2), "rig {args:?}: {st}: {stderr}");
        assert!(!stderr.contains("panicked"), "rig {args:?}: {stderr}");
        assert_eq!(
            stderr.trim().lines().count(),
            1,
            "rig {args:?}: expected one line: {stderr:?}"
        );
        assert!(stderr.starts_with("error: "), "rig {args:?}: {stderr:?}");
    }
}

/// The run spec is typed once (`hil_core::run_file::RunFile`): each process
/// reads the rig's own `run.json` through its typed view, and a section it
/// lacks — removed or misnamed — is bad input naming the file and the key,
/// before anything runs (exit 2, one line).
#[test]
fn process_binaries_name_the_missing_key_of_the_rigs_run_json() {
    require_binaries();
    let tmp = tempfile::tempdir().unwrap();
    let (st, stdout, stderr) =
        run_binary(&bin("rig"), &["resolve", "tip-in"], Duration::from_secs(30));
    assert!(st.success(), "rig resolve: {stderr}");
    let spec: Value = serde_json::from_str(&stdout).unwrap();
    let keys: Vec<String> = spec.as_object().unwrap().keys().cloned().collect();
    assert!(keys.len() >= 11, "{keys:?}");
    let id = clutch_hil_tests::InstanceId::new();
    let expect_missing = |name: &str, doc: &Value, key: &str| {
        let path = tmp
            .path()
            .join(format!("{name}-{}.json", key.replace('.', "-")));
        std::fs::write(&path, doc.to_string()).unwrap();
        let p = path.to_str().unwrap();
        let args = [
            "--instance",
            id.as_str(),
            "--session",
            "1",
            "--mode",
            "lockstep",
            "--spec",
            p,
        ];
        assert_one_line_usage_error(name, &args);
        let (_, _, stderr) = run_binary(&bin(name), &args, Duration::from_secs(30));
        assert_eq!(
            stderr.trim_end(),
            format!("{name}: {p}: {key}: missing"),
            "{name}"
        );
    };
    for name in ["plant-rt", "actuator-model", "controller-rt"] {
        for key in keys.iter().filter(|k| *k != "external") {
            // Removed, and misnamed (the value under another key).
            let mut doc = spec.clone();
            let value = doc.as_object_mut().unwrap().remove(key).unwrap();
            expect_missing(name, &doc, key);
            doc[format!("{key}_renamed")] = value;
            expect_missing(name, &doc, key);
        }
        // A nested key every process reads: the plant tick.
        let mut doc = spec.clone();
        doc["params"]["sim"]
            .as_object_mut()
            .unwrap()
            .remove("tick_s");
        expect_missing(name, &doc, "params.sim.tick_s");
    }
    // The ECU period, as the processes that are not the ECU read it (the ECU
    // itself takes its documented default for every controller parameter).
    for name in ["plant-rt", "actuator-model"] {
        let mut doc = spec.clone();
        doc["controller_params"]
            .as_object_mut()
            .unwrap()
            .remove("period_ms");
        expect_missing(name, &doc, "controller_params.period_ms");
    }
}
