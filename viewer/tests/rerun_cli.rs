//! The files are readable by the real `rerun` CLI (PyPI `rerun-sdk` 0.36.3,
//! installed into `<repo>/.venv-rerun` by `scripts/rerun-cli.sh` on first use).

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

use common::*;
use viewer::TraceWriter;

/// Path of the `rerun` executable; installs it when missing (needs pip and PyPI).
fn rerun_cli() -> PathBuf {
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/rerun-cli.sh");
    let out = Command::new("bash")
        .arg(&script)
        .output()
        .expect("running scripts/rerun-cli.sh");
    assert!(
        out.status.success(),
        "scripts/rerun-cli.sh failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let path = PathBuf::from(String::from_utf8(out.stdout).unwrap().trim());
    assert!(path.is_file(), "{} is not a file", path.display());
    path
}

fn rerun(cli: &Path, args: &[&str], file: &Path) -> Output {
    Command::new(cli)
        .args(args)
        .arg(file)
        .env("CI", "1") // no analytics
        .output()
        .expect("running rerun")
}

fn show(out: &Output) -> String {
    format!(
        "status {}\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    )
}

/// `rerun rrd verify` accepts a finished trace; `rerun rrd stats` reads a
/// finished and a footerless (unfinished) one.
#[test]
fn rerun_cli_verifies_and_reads_our_files() {
    let cli = rerun_cli();
    let dir = tempfile::tempdir().unwrap();

    let finished = dir.path().join("finished.rrd");
    write_finished(&finished, 2000);
    let verify = rerun(&cli, &["rrd", "verify"], &finished);
    assert!(verify.status.success(), "rrd verify:\n{}", show(&verify));
    let stats = rerun(&cli, &["rrd", "stats"], &finished);
    assert!(stats.status.success(), "rrd stats:\n{}", show(&stats));
    assert!(
        !stats.stdout.is_empty() || !stats.stderr.is_empty(),
        "rrd stats printed nothing"
    );

    // Rerun's own reader sees the recording's name (what its viewer lists
    // instead of `<unknown>`) and the time panel opening on `sim_time`.
    let named = dir.path().join("named.rrd");
    let name = viewer::trace::recording_name("tip-in", "gain-scheduled", "realtime", "now");
    let options = viewer::TraceOptions {
        recording_name: Some(name.clone()),
        ..Default::default()
    };
    let mut w = TraceWriter::with_options(&named, "named", options).unwrap();
    feed(&mut w, 0..100, None);
    w.finish().unwrap();
    let print = rerun(&cli, &["rrd", "print"], &named);
    assert!(print.status.success(), "rrd print:\n{}", show(&print));
    let text = String::from_utf8_lossy(&print.stdout);
    assert!(
        text.lines()
            .any(|l| l.contains("/__properties") && l.contains("RecordingInfo:name")),
        "no RecordingInfo:name in /__properties:\n{text}"
    );
    let print = rerun(&cli, &["rrd", "print", "-vvv"], &named);
    assert!(print.status.success(), "rrd print -vvv:\n{}", show(&print));
    let text = String::from_utf8_lossy(&print.stdout);
    assert!(
        text.contains(&format!("[{name}]")),
        "the name is not in the file's data"
    );
    assert!(
        text.lines()
            .any(|l| l.contains("TimePanelBlueprint:timeline"))
            && text.contains("[sim_time]"),
        "time panel not on sim_time"
    );

    // Flushed but never finished: no footer, still readable by linear scan.
    let unfinished = dir.path().join("unfinished.rrd");
    let mut w = TraceWriter::create(&unfinished, "unfinished").unwrap();
    feed(&mut w, 0..1000, Some(500));
    // Leak the writer: its threads stay idle until the test process exits,
    // so the file stays as a killed writer would leave it.
    std::mem::forget(w);
    let stats = rerun(&cli, &["rrd", "stats"], &unfinished);
    assert!(
        stats.status.success(),
        "rrd stats (no footer):\n{}",
        show(&stats)
    );
    let t = viewer::read_trace(&unfinished).unwrap();
    assert!(!t.has_footer && !t.finished);

    // Finished without the footer (a run longer than FOOTER_UP_TO_S: the
    // footer's manifest would grow in the writer's memory): Rerun's own
    // tools read it, and the rig's readers know it finished.
    assert!(viewer::trace::footer_for(600.0) && !viewer::trace::footer_for(600.001));
    let long = dir.path().join("long.rrd");
    let mut w = TraceWriter::with_options(
        &long,
        "long",
        viewer::TraceOptions {
            footer: false,
            ..Default::default()
        },
    )
    .unwrap();
    feed(&mut w, 0..1000, Some(500));
    w.finish().unwrap();
    let stats = rerun(&cli, &["rrd", "stats"], &long);
    assert!(
        stats.status.success(),
        "rrd stats (finished, no footer):\n{}",
        show(&stats)
    );
    let t = viewer::read_trace(&long).unwrap();
    assert!(t.finished && !t.has_footer);
    assert!(
        t.entities.keys().all(|k| !k.starts_with("/__properties")),
        "the finish mark is not a signal: {:?}",
        t.entities.keys().collect::<Vec<_>>()
    );
    assert_eq!(t.entity("/vehicle").unwrap().len(), 1000);
}

/// The overlay recording of a baseline comparison (`compare.rrd`: both
/// runs, a band, its blueprint) passes `rerun rrd verify`.
#[test]
fn rerun_cli_verifies_the_overlay_recording() {
    let cli = rerun_cli();
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a.rrd"), dir.path().join("b.rrd"));
    write_finished(&a, 500);
    write_finished(&b, 500);
    let (ta, tb) = (
        viewer::read_trace(&a).unwrap(),
        viewer::read_trace(&b).unwrap(),
    );
    let e = ta.entity("/vehicle").unwrap();
    let col = e.index_of("vehicle_accel").unwrap();
    let band = viewer::overlay::ComparedSignal {
        entity: "/vehicle",
        series: e.series_names[col].clone(),
        sim_time_ns: e.sim_time_ns.clone(),
        tick: e.tick.clone(),
        lower: e.values[col].iter().map(|v| v - 0.1).collect(),
        upper: e.values[col].iter().map(|v| v + 0.1).collect(),
        violations: vec![],
    };
    let out = dir.path().join("compare.rrd");
    viewer::overlay::write_overlay(&out, "a vs b", &ta, &tb, &[band]).unwrap();
    let verify = rerun(&cli, &["rrd", "verify"], &out);
    assert!(verify.status.success(), "rrd verify:\n{}", show(&verify));
}
