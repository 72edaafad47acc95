//! Watching a run live (`--live`) and a recording in the web viewer
//! (`rig view --web`), with the real Rerun viewer (the pinned rerun-sdk's
//! binary, scripts/rerun-cli.sh) and Debian's Chromium. Everything listens
//! on loopback; the browser test runs in a network namespace of its own that
//! has nothing but loopback.

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use clutch_hil_tests::{
    bin, coloured_pixels, free_port, processes_with, repo, require_binaries, rerun_binary,
    rig_within, LoopbackOnly, RerunServer, RigRun,
};
use serde_json::Value;

const SHORT: &str = "drive.duration_s=7";
const SHORT_TICKS: u64 = 7000;

fn live_of(summary: &Value) -> &Value {
    &summary["trace"]["live"]
}

/// The done-when of issue 31: a realtime run streamed live to a headless
/// viewer that saves what it gets; `rig inspect --diff` finds the live file
/// and trace.rrd equal, signal by signal, exactly.
#[test]
fn a_live_realtime_run_streams_exactly_what_the_file_has() {
    let tmp = tempfile::tempdir().unwrap();
    let live_rrd = tmp.path().join("live.rrd");
    let server = RerunServer::start(&live_rrd);
    let out = RigRun::new("tip-in", "realtime")
        .set(SHORT)
        .arg("--live")
        .arg(&server.url())
        .run();
    out.assert_completed();
    let live = live_of(out.summary());
    assert_eq!(live["end"], "connected", "{live}");
    assert_eq!(live["flushed"], true, "{live}");
    assert_eq!(live["dropped"], 0, "{live}");
    assert_eq!(live["undelivered"], 0, "{live}");
    assert!(live["sent"].as_u64().unwrap() > 100, "{live}");
    assert_eq!(out.summary()["trace"]["samples"], SHORT_TICKS);
    server.stop();
    let (code, stdout, stderr) = rig_within(
        &[
            "inspect",
            &live_rrd.display().to_string(),
            "--diff",
            &out.trace_path().display().to_string(),
        ],
        Duration::from_secs(120),
    );
    assert_eq!(code, 0, "{stdout}{stderr}");
    assert!(
        stdout.contains(" 0 differ, 0 only in A, 0 only in B"),
        "{stdout}"
    );
}

/// A viewer killed half-way through costs the run nothing: it completes on
/// time with its full trace, and what the viewer did not get is counted.
#[test]
fn a_viewer_killed_half_way_costs_the_run_nothing() {
    let tmp = tempfile::tempdir().unwrap();
    let server = RerunServer::start(&tmp.path().join("live.rrd"));
    let rig = RigRun::new("tip-in", "realtime")
        .set(SHORT)
        .arg("--live")
        .arg(&format!("127.0.0.1:{}", server.port))
        .spawn();
    std::thread::sleep(Duration::from_secs(4));
    server.kill();
    let out = rig.wait();
    out.assert_completed();
    let s = out.summary();
    assert_eq!(s["trace"]["samples"], SHORT_TICKS);
    assert_eq!(s["trace"]["dropped"], 0);
    let live = live_of(s);
    assert_eq!(live["connected"], true, "{live}");
    assert_eq!(live["flushed"], false, "{live}");
    let not_sent = live["dropped"].as_u64().unwrap() + live["undelivered"].as_u64().unwrap();
    assert!(
        not_sent > 0,
        "the messages after the kill are counted: {live}"
    );
    // The whole trace is readable.
    let t = viewer::rrd::read_trace(out.trace_path()).unwrap();
    assert_eq!(t.entity("/vehicle").unwrap().len() as u64, SHORT_TICKS);
}

/// No viewer at the address: the run does not wait for one (in-process
/// here, the other writer path), and says so.
#[test]
fn no_viewer_at_the_address_is_counted_not_waited_for() {
    let port = free_port(); // nothing listens on it
    let t0 = Instant::now();
    let out = RigRun::new("tip-in", "inprocess")
        .arg("--live")
        .arg(&format!("127.0.0.1:{port}"))
        .run();
    out.assert_completed();
    assert!(t0.elapsed() < Duration::from_secs(30), "{:?}", t0.elapsed());
    let live = live_of(out.summary());
    assert_eq!(live["connected"], false, "{live}");
    assert_eq!(live["end"], "never connected", "{live}");
    assert!(live["dropped"].as_u64().unwrap() > 0, "{live}");
}

#[test]
fn a_live_address_that_is_not_one_is_refused_before_anything_runs() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let (code, _, stderr) = rig_within(
        &[
            "run",
            "tip-in",
            "--live",
            "http://",
            "--out",
            &out.display().to_string(),
        ],
        Duration::from_secs(30),
    );
    assert_eq!(code, 2, "{stderr}");
    assert_eq!(stderr.trim().lines().count(), 1, "{stderr}");
    assert!(stderr.contains("--live"), "{stderr}");
    assert!(!out.exists(), "nothing was written");
}

/// `--live` without an address: the rig starts a viewer (the web viewer,
/// as there is no display here), prints where to look, and ends it when the
/// run is over: no viewer process is left.
#[test]
fn live_without_an_address_starts_a_viewer_and_leaves_none() {
    require_binaries();
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("run");
    let o = Command::new(bin("rig"))
        .args([
            "run", "tip-in", "--mode", "lockstep", "--set", SHORT, "--live", "--quiet", "--out",
        ])
        .arg(&out)
        .env("RIG_RERUN", rerun_binary())
        .env_remove("DISPLAY")
        .env_remove("WAYLAND_DISPLAY")
        .env_remove("CARGO")
        .stdin(Stdio::null())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{stderr}");
    let line = stderr
        .lines()
        .find(|l| l.starts_with("rig: web viewer at http://127.0.0.1:"))
        .unwrap_or_else(|| panic!("no address printed: {stderr}"));
    let grpc_port = line
        .split("%3A")
        .nth(2)
        .and_then(|p| p.split("%2F").next())
        .unwrap_or_else(|| panic!("no gRPC port in {line}"));
    let summary: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("summary.json")).unwrap()).unwrap();
    let live = live_of(&summary);
    assert_eq!(live["end"], "connected", "{live}");
    assert_eq!(live["dropped"], 0, "{live}");
    let left = processes_with(&format!("--port {grpc_port} "));
    assert!(left.is_empty(), "viewer left running: {left:?}");
}

/// `rig view --web` serves the web viewer; headless Chromium opens it and
/// the paper-figures tab shows its six panels with curves in them (not a
/// blank page or an error).
#[test]
fn the_web_viewer_shows_the_paper_figures_in_a_real_browser() {
    require_binaries();
    let tmp = tempfile::tempdir().unwrap();
    let run = tmp.path().join("run");
    let out = RigRun::new("tip-in", "inprocess").out_dir(&run).run();
    out.assert_completed();
    let ns = LoopbackOnly::new("web");
    let log = tmp.path().join("view.log");
    let mut view = ns
        .command(&bin("rig"))
        .args(["view", "--web"])
        .arg(&run)
        .env("RIG_RERUN", rerun_binary())
        .env_remove("DISPLAY")
        .stdin(Stdio::null())
        .stdout(std::fs::File::create(&log).unwrap())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    let url = loop {
        let text = std::fs::read_to_string(&log).unwrap_or_default();
        if let Some(u) = text
            .split_whitespace()
            .find(|w| w.starts_with("http://127.0.0.1:"))
        {
            break u.to_owned();
        }
        assert!(
            view.try_wait().unwrap().is_none(),
            "rig view exited: {text}"
        );
        assert!(
            t0.elapsed() < Duration::from_secs(60),
            "no address printed: {text}"
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    // The page loads the viewer's wasm and then the recording; the script
    // waits (real time) until the screenshot stops changing. Twice, in case
    // it settled on a loading screen.
    let shot = tmp.path().join("web.png");
    let mut cells = vec![];
    for max_s in ["120", "120"] {
        let st = ns
            .command(&repo().join("scripts/chromium-screenshot.sh"))
            .arg(&url)
            .arg(&shot)
            .args(["1600x1000", max_s])
            .status()
            .unwrap();
        assert!(st.success(), "chromium-screenshot.sh failed");
        // The paper-figures tab: a 2 × 3 grid of panels between the side panels.
        cells = coloured_pixels(&shot, (200, 55, 1300, 790), 2, 3);
        if cells.iter().all(|&n| n >= 300) {
            break;
        }
        eprintln!("not drawn in the settled screenshot: {cells:?}");
    }
    // SIGTERM: `rig view` ends its viewer and exits 0.
    // SAFETY: signalling our own child.
    unsafe { libc::kill(view.id() as i32, libc::SIGTERM) };
    let view_status = view.wait().unwrap();
    if let Ok(dir) = std::env::var("CLUTCH_HIL_KEEP_SCREENSHOT") {
        let _ = std::fs::copy(&shot, Path::new(&dir).join("web-viewer.png"));
    }
    assert!(view_status.success(), "rig view: {view_status}");
    assert!(
        cells.iter().all(|&n| n >= 300),
        "every panel has curves: {cells:?}"
    );
    let port = url
        .split(':')
        .nth(2)
        .and_then(|p| p.split('/').next())
        .unwrap();
    let left = processes_with(&format!("--web-viewer-port {port}"));
    assert!(left.is_empty(), "viewer left running: {left:?}");
}
