//! Writes synthetic traces with `TraceWriter` and reads them back with
//! `read_trace`: entity set, one sample per plant tick, exact values, and what
//! a killed writer leaves behind.

mod common;

use std::collections::BTreeSet;
use std::io::{BufRead as _, BufReader};
use std::process::{Command, Stdio};
use std::time::Duration;

use common::*;
use hil_core::signals::{self, AnyGroup as _};
use viewer::{read_trace, summary, TraceOptions, TraceWriter};

const EXPECTED_ENTITIES: [&str; 18] = [
    "/actuator",
    "/bus/actuator",
    "/bus/command",
    "/bus/controller",
    "/bus/plant",
    "/bus/sensors",
    "/clutch",
    "/command",
    "/controller",
    "/driveline",
    "/engine",
    "/plant",
    "/sensors",
    "/timing/actuator",
    "/timing/controller",
    "/timing/overruns/plant",
    "/timing/plant",
    "/vehicle",
];

/// 2000 plant ticks (+ sensors and actuator at 1 kHz) and 200 controller
/// samples: the file has exactly our entities, one sample per plant tick,
/// the names and units of every series, and every value bit for bit.
#[test]
fn finished_trace_reads_back_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("trace.rrd");
    let counts = write_finished(&path, 2000);
    assert_eq!(counts.plant, 2000);
    assert_eq!(counts.sensors, 2000);
    assert_eq!(counts.actuator, 2000);
    assert_eq!(counts.controller, 200);
    assert_eq!(counts.command, 200);
    assert_eq!(counts.timing, 2 * 3);
    assert_eq!(counts.overruns, 2); // ticks 500 and 1497

    let trace = read_trace(&path).unwrap();
    let entities: BTreeSet<&str> = trace.entities.keys().map(String::as_str).collect();
    assert_eq!(entities, EXPECTED_ENTITIES.into_iter().collect());
    assert!(trace.has_footer, "finish() writes the footer");
    assert_eq!(trace.stopped_early, None);
    assert_eq!(trace.skipped_chunks, 0);
    assert!(trace.blueprint_chunks > 0, "default blueprint embedded");
    assert_eq!(trace.application_id.as_deref(), Some("clutch-hil"));
    assert_eq!(trace.recording_id.as_deref(), Some("test-session-42"));

    // Series names (with units) exactly as the schema has them.
    for g in signals::fixed_groups() {
        assert_eq!(
            trace.entity(g.entity()).unwrap().series_names,
            g.series_names(),
            "{}",
            g.entity()
        );
    }
    assert_eq!(
        trace.entity("/timing/plant").unwrap().series_names,
        signals::TIMING.series_names()
    );
    assert_eq!(
        trace.entity("/timing/overruns/plant").unwrap().series_names,
        [signals::OVERRUN_MARKER]
    );

    // One sample per plant tick in every 1 kHz group; ticks 0..2000.
    for path in [
        "/engine",
        "/clutch",
        "/driveline",
        "/vehicle",
        "/plant",
        "/sensors",
        "/actuator",
    ] {
        let e = trace.entity(path).unwrap();
        assert_eq!(e.len(), 2000, "{path}");
        assert!(e.tick.iter().copied().eq(0..2000), "{path}: ticks");
        assert!(e.values.iter().all(|c| c.len() == 2000), "{path}: columns");
    }
    assert_holds_ticks(&trace, 2000);

    // Names are found with and without unit.
    let with_unit = trace.series("/vehicle", "vehicle_accel [m/s²]").unwrap();
    assert_eq!(
        with_unit,
        trace.series("/vehicle", "vehicle_accel").unwrap()
    );
    assert!(trace.series("/vehicle", "no_such_series").is_none());
    assert!(trace.series("/nowhere", "vehicle_accel").is_none());

    let s = summary(&trace);
    assert_eq!(s.entities.len(), EXPECTED_ENTITIES.len());
    // Signals: 7 entities at 1 kHz, 2 at 100 Hz; the bus bookkeeping on the
    // same rows (3 at 1 kHz, 2 at 100 Hz); timing reports; overrun markers.
    assert_eq!(
        s.total_samples,
        7 * 2000 + 2 * 200 + 3 * 2000 + 2 * 200 + 3 * 2 + 2
    );
    assert_eq!((s.first_ns, s.last_ns), (Some(0), Some(1_999_000_000)));
    assert!((s.span_s() - 1.999).abs() < 1e-12);
    let text = s.to_string();
    assert!(
        text.contains("/vehicle") && text.contains("vehicle_accel [m/s²]"),
        "{text}"
    );
    let json = serde_json::to_value(&s).unwrap();
    assert_eq!(
        json["entities"].as_array().unwrap().len(),
        EXPECTED_ENTITIES.len()
    );
}

/// Dropping the writer without `finish` still sends what was buffered and
/// writes the footer (an early return in the viewer loses nothing).
#[test]
fn dropped_writer_still_completes_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("trace.rrd");
    {
        let mut w = TraceWriter::create(&path, "dropped").unwrap();
        feed(&mut w, 0..1234, None);
        assert_eq!(w.samples(), 1234);
    }
    let trace = read_trace(&path).unwrap();
    assert!(trace.has_footer);
    assert_holds_ticks(&trace, 1234);
}

/// Rows before the block size is reached are not in the file until a flush.
#[test]
fn flush_makes_buffered_rows_durable_and_blocks_are_sent_when_full() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("trace.rrd");
    let mut w = TraceWriter::create(&path, "flush").unwrap();
    feed(&mut w, 0..100, None);
    w.flush().unwrap();
    let trace = read_trace(&path).unwrap();
    assert!(!trace.has_footer);
    assert_holds_ticks(&trace, 100);
    feed(&mut w, 100..300, None);
    w.finish().unwrap();
    assert_holds_ticks(&read_trace(&path).unwrap(), 300);
}

/// A named recording with the default blueprint: the viewer lists it by
/// its name (not `<unknown>`) and opens it on `sim_time`, following, so the
/// whole run is in view rather than an empty plot at tick 0.
#[test]
fn recording_is_named_and_opens_on_sim_time() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("trace.rrd");
    let name = viewer::trace::recording_name("tip-in", "paper-pi", "realtime", "2026-12-15 06:00");
    let options = TraceOptions {
        recording_name: Some(name.clone()),
        ..Default::default()
    };
    let mut w = TraceWriter::with_options(&path, "named", options).unwrap();
    feed(&mut w, 0..100, None);
    w.finish().unwrap();
    let trace = read_trace(&path).unwrap();
    assert_eq!(trace.recording_name.as_deref(), Some(name.as_str()));
    assert_eq!(name, "tip-in / paper-pi / realtime / 2026-12-15 06:00");
    assert_eq!(
        trace.blueprint_timeline.as_deref(),
        Some(signals::timeline::SIM_TIME)
    );
    assert_eq!(trace.blueprint_play_state.as_deref(), Some("Following"));
    // The properties chunk is not a signal entity.
    assert_eq!(trace.skipped_chunks, 0);
    assert!(!trace.entities.keys().any(|e| e.contains("__properties")));
    let shown = summary(&trace).to_string();
    assert!(shown.contains(&format!("name: {name}")), "{shown}");
    assert!(shown.contains("opens on: sim_time (Following)"), "{shown}");
}

/// Without the blueprint the file holds the recording only; a small block
/// size gives many chunks, which are concatenated in order.
#[test]
fn no_blueprint_and_small_blocks() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("trace.rrd");
    let options = TraceOptions {
        block_rows: 7,
        blueprint: false,
        ..Default::default()
    };
    let mut w = TraceWriter::with_options(&path, "small-blocks", options).unwrap();
    feed(&mut w, 0..500, Some(123));
    w.finish().unwrap();
    let trace = read_trace(&path).unwrap();
    assert_eq!(trace.blueprint_chunks, 0);
    assert_eq!(trace.blueprint_timeline, None);
    assert_eq!(trace.recording_name, None, "unnamed unless asked");
    assert!(trace.chunks > 500 / 7 * 6, "{} chunks", trace.chunks);
    assert_holds_ticks(&trace, 500);
}

/// Helper process, not a test: the writer that
/// `killed_writer_leaves_everything_up_to_the_last_flush` kills.
#[test]
#[ignore = "helper process started by killed_writer_leaves_everything_up_to_the_last_flush"]
fn killed_writer_helper() {
    let path = std::env::var(CHILD_ENV).unwrap_or_else(|_| {
        panic!("killed_writer_helper is a helper process; its test sets {CHILD_ENV}")
    });
    let mut w = TraceWriter::create(&path, "killed").unwrap();
    feed(&mut w, 0..1000, Some(500));
    feed(&mut w, 1000..1100, None); // not flushed: lost by the kill
    println!("{FLUSHED_MARKER}");
    // Never returns, so `w` is never dropped: only the kill ends it.
    loop {
        std::thread::sleep(Duration::from_secs(1));
    }
}

/// Env var that turns the test binary into the writer that gets killed.
const CHILD_ENV: &str = "VIEWER_TEST_KILLED_WRITER_PATH";
/// What the child prints once it has flushed.
const FLUSHED_MARKER: &str = "VIEWER-TEST-CHILD-FLUSHED";

/// A writer that is SIGKILLed leaves a file that reads back exactly up to
/// its last flush: a child process (this test binary again) writes 1000
/// ticks, flushes, writes 100 more (still in its buffers), reports, and is
/// killed with SIGKILL.
#[test]
fn killed_writer_leaves_everything_up_to_the_last_flush() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("trace.rrd");
    let mut child = Command::new(std::env::current_exe().unwrap())
        .args([
            "--ignored",
            "--exact",
            "killed_writer_helper",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(CHILD_ENV, &path)
        .stdout(Stdio::piped())
        .spawn()
        .unwrap();
    // libtest prints "test NAME ... " without a newline first, so the marker
    // ends a line rather than being one. Read it on a thread to time out.
    let stdout = BufReader::new(child.stdout.take().unwrap());
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::spawn(move || {
        let found = stdout
            .lines()
            .map_while(Result::ok)
            .any(|l| l.ends_with(FLUSHED_MARKER));
        tx.send(found).ok();
    });
    let flushed = rx.recv_timeout(Duration::from_secs(120)).unwrap_or(false);
    if !flushed {
        child.kill().ok();
        panic!("child never reported its flush");
    }
    // Give the SDK's 200 ms batcher tick a chance to write anything it might
    // still hold; nothing may show up beyond the flush anyway.
    std::thread::sleep(Duration::from_millis(400));
    child.kill().unwrap(); // SIGKILL
    let status = child.wait().unwrap();
    assert!(!status.success());

    let trace = read_trace(&path).unwrap();
    assert!(!trace.has_footer, "a killed writer writes no footer");
    assert_eq!(trace.stopped_early, None);
    assert_holds_ticks(&trace, 1000);
    assert_eq!(summary(&trace).last_ns, Some(999_000_000));
}

/// A file cut anywhere (a logger killed mid-write) reads back as far as it
/// goes, with one column per series name on every entity, and compares
/// against the whole file without panicking: only rows it lacks differ.
#[test]
fn a_file_cut_anywhere_reads_and_diffs() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("trace.rrd");
    write_finished(&path, 2000);
    let whole = read_trace(&path).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let cut_path = dir.path().join("cut.rrd");
    for k in 1..40 {
        std::fs::write(&cut_path, &bytes[..bytes.len() * k / 40]).unwrap();
        let Ok(cut) = read_trace(&cut_path) else {
            continue; // cut inside the stream header: not an .rrd at all
        };
        for (name, e) in &cut.entities {
            assert_eq!(e.values.len(), e.series_names.len(), "cut {k}/40: {name}");
            assert!(
                e.values.iter().all(|c| c.len() == e.len()),
                "cut {k}/40: {name}"
            );
        }
        let d = viewer::diff(&whole, &cut, 0.0, 0.0);
        assert!(
            d.series
                .iter()
                .all(|s| s.out_of_tolerance == 0 && s.only_in_b == 0),
            "cut {k}/40: {d}"
        );
    }
}

/// What is not a recording says so, typed and naming the file.
#[test]
fn files_that_are_not_recordings_are_typed_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("missing.rrd");
    match read_trace(&missing) {
        Err(viewer::ReadError::Open { path, .. }) => assert_eq!(path, missing),
        other => panic!("{other:?}"),
    }
    for (name, bytes) in [("empty.rrd", &b""[..]), ("text.rrd", &b"hello, world"[..])] {
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        let e = read_trace(&path).unwrap_err();
        assert!(
            matches!(e, viewer::ReadError::NotRrd { .. }),
            "{name}: {e:?}"
        );
        assert!(e.to_string().contains(name), "{e}");
    }
    let e = TraceWriter::with_options(
        dir.path().join("x.rrd"),
        "x",
        TraceOptions {
            block_rows: 0,
            ..Default::default()
        },
    )
    .err()
    .expect("block_rows 0 is refused");
    assert!(matches!(e, viewer::TraceError::Options(_)), "{e:?}");
}

/// The timelines are named once, in the schema (`signals::timeline`): the
/// file carries exactly those, the blueprint opens on one of them, and the
/// names the reader and the MDF4 export use are among them.
#[test]
fn every_timeline_used_exists_in_the_schema() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("trace.rrd");
    let mut w = TraceWriter::create(&path, "timelines").unwrap();
    // Before every sample's send stamp (common::plant etc.), so every row is on its clock.
    w.set_clock_origin(1);
    feed(&mut w, 0..100, None);
    w.finish().unwrap();
    let trace = read_trace(&path).unwrap();
    let written: BTreeSet<&str> = trace.timelines.iter().map(String::as_str).collect();
    let schema: BTreeSet<&str> = signals::timeline::ALL.into_iter().collect();
    assert_eq!(written, schema, "the file's timelines are the schema's");
    let opens_on = trace.blueprint_timeline.as_deref().unwrap();
    assert!(signals::timeline::exists(opens_on), "{opens_on}");
    for used in [viewer::trace::SIM_TIME, viewer::trace::TICK] {
        assert!(signals::timeline::exists(used), "{used}");
    }
}
