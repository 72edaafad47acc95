//! Behaviour of the `rig bench` measurements (not their speed: the machine is
//! a shared 2-core VM). The pong child of the round trip is this test binary
//! itself: `pong_child_entry` runs `pong_main` when started with
//! `CLUTCH_HIL_PONG=event|spin` (the `rig __bench-pong` subcommand does the
//! same in the real binary).

use std::process::Command;
use std::sync::Mutex;
use std::time::{Duration, Instant};

use hil_bus::rt::RtKnobs;
use hil_bus::services::{instance_config, list_nodes, NodeLiveness};
use hil_core::msg::Percentiles;
use rig_tools::bench::{self, BenchReport, LockstepBench, RoundTripMode, RoundTrips};

const ENV_MODE: &str = "CLUTCH_HIL_PONG";
const ENV_INSTANCE: &str = "CLUTCH_HIL_PONG_INSTANCE";
const ENV_IDLE_MS: &str = "CLUTCH_HIL_PONG_IDLE_MS";
const ENV_FAKE_PARENT: &str = "CLUTCH_HIL_FAKE_PARENT";

/// The IPC tests spin or time processes; run them one at a time so they do
/// not starve each other on 2 cores.
static IPC: Mutex<()> = Mutex::new(());

fn ipc_lock() -> std::sync::MutexGuard<'static, ()> {
    IPC.lock().unwrap_or_else(|e| e.into_inner())
}

/// The one instance guard of the workspace's tests (`tests/src/lib.rs`).
type TestId = clutch_hil_tests::InstanceId;

/// Helper process, not a test: the pong child of the round-trip tests
/// ([`pong_cmd`] starts this binary with `--ignored --exact pong_child_entry`).
#[test]
#[ignore = "helper process started by the round-trip tests"]
fn pong_child_entry() {
    let mode = std::env::var(ENV_MODE).unwrap_or_else(|_| {
        panic!("pong_child_entry is the pong process of the round-trip tests; they set {ENV_MODE}")
    });
    let mode: RoundTripMode = mode.parse().unwrap();
    let id = std::env::var(ENV_INSTANCE).unwrap();
    let idle = std::env::var(ENV_IDLE_MS)
        .ok()
        .map(|ms| Duration::from_millis(ms.parse().unwrap()));
    let r = bench::pong_main_with(&id, mode, idle.unwrap_or(bench::PONG_IDLE_TIMEOUT));
    // Exit here so the harness adds nothing; the code tells the parent how it went.
    match r {
        Ok(()) => std::process::exit(0),
        Err(e) => {
            eprintln!("pong: {e:#}");
            std::process::exit(3)
        }
    }
}

fn pong_cmd(id: &str, mode: RoundTripMode) -> Command {
    let mut cmd = Command::new(std::env::current_exe().unwrap());
    cmd.args([
        "--ignored",
        "--exact",
        "pong_child_entry",
        "--nocapture",
        "--test-threads=1",
    ])
    .env(ENV_MODE, mode.as_str())
    .env(ENV_INSTANCE, id);
    cmd
}

fn assert_ordered(p: &Percentiles, what: &str) {
    assert!(p.min > 0.0, "{what}: {p:?}");
    assert!(
        p.min <= p.p50 && p.p50 <= p.p99 && p.p99 <= p.p999 && p.p999 <= p.max,
        "{what}: percentiles out of order: {p:?}"
    );
}

/// Whether process `pid` is gone entirely (reaped), not just a zombie.
fn reaped(pid: u32) -> bool {
    // SAFETY: signal 0 only checks existence.
    let rc = unsafe { libc::kill(pid as libc::pid_t, 0) };
    rc == -1 && std::io::Error::last_os_error().raw_os_error() == Some(libc::ESRCH)
}

fn check_round_trip(mode: RoundTripMode, count: u64) -> bench::RoundTripResult {
    let id = TestId::tagged(mode.as_str());
    let r = bench::ipc_roundtrip_with(
        RoundTrips::Count(count),
        mode,
        id.as_str(),
        pong_cmd(id.as_str(), mode),
    )
    .unwrap();
    assert_eq!(r.mode, mode);
    assert_eq!(
        r.round_trips, count,
        "every requested round trip completed and was recorded"
    );
    assert_eq!(r.warmup, bench::IPC_WARMUP_ROUND_TRIPS);
    assert_eq!(r.stray_samples, 0);
    assert_ordered(&r.latency, mode.as_str());
    assert!(r.latency.min <= r.mean && r.mean <= r.latency.max, "{r:?}");
    assert_eq!(
        r.pong_exit_code,
        Some(0),
        "the child ended on the stop message"
    );
    assert!(reaped(r.pong_pid), "child {} not reaped", r.pong_pid);
    // Nothing of the instance is left alive.
    let nodes = list_nodes(&instance_config(id.as_str()).unwrap()).unwrap();
    assert!(
        nodes.iter().all(|n| n.liveness != NodeLiveness::Alive),
        "{nodes:?}"
    );
    let json = serde_json::to_value(&r).unwrap();
    for k in [
        "mode",
        "round_trips",
        "warmup",
        "mean",
        "min",
        "p50",
        "p99",
        "p999",
        "max",
    ] {
        assert!(json.get(k).is_some(), "missing {k} in {json}");
    }
    eprintln!("{mode}: {}", json);
    r
}

#[test]
fn event_round_trips_complete() {
    let _g = ipc_lock();
    check_round_trip(RoundTripMode::Event, 1000);
}

#[test]
fn spin_round_trips_complete() {
    let _g = ipc_lock();
    check_round_trip(RoundTripMode::Spin, 5000);
}

#[test]
fn round_trips_for_a_duration() {
    let _g = ipc_lock();
    let id = TestId::tagged("secs");
    let t0 = Instant::now();
    let r = bench::ipc_roundtrip_with(
        RoundTrips::Seconds(0.2),
        RoundTripMode::Event,
        id.as_str(),
        pong_cmd(id.as_str(), RoundTripMode::Event),
    )
    .unwrap();
    assert!(r.round_trips > 0);
    assert!(t0.elapsed() < Duration::from_secs(30));
    assert_ordered(&r.latency, "event, 0.2 s");
    assert!(reaped(r.pong_pid));
}

#[test]
fn a_pong_that_cannot_start_is_an_error_not_a_hang() {
    let _g = ipc_lock();
    let id = TestId::tagged("nostart");
    // The child exits at once: wrong mode string makes pong_child_entry panic.
    let mut cmd = pong_cmd(id.as_str(), RoundTripMode::Event);
    cmd.env(ENV_MODE, "bogus")
        .stderr(std::process::Stdio::null());
    let t0 = Instant::now();
    let e = bench::ipc_roundtrip_with(
        RoundTrips::Count(10),
        RoundTripMode::Event,
        id.as_str(),
        cmd,
    )
    .unwrap_err();
    assert!(e.to_string().contains("exited early"), "{e:#}");
    assert!(t0.elapsed() < Duration::from_secs(10));
}

#[test]
fn pong_gives_up_when_nobody_connects() {
    let _g = ipc_lock();
    let id = TestId::tagged("idle");
    let t0 = Instant::now();
    let status = pong_cmd(id.as_str(), RoundTripMode::Spin)
        .env(ENV_IDLE_MS, "300")
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .status()
        .unwrap();
    assert_eq!(
        status.code(),
        Some(3),
        "pong must fail after its idle timeout"
    );
    assert!(t0.elapsed() < Duration::from_secs(10));
}

/// Helper process, not a test: the parent that crashes, for
/// `pong_dies_with_its_parent`. Starts a long round trip in a thread and,
/// once the pong child is connected and pinged, `_exit`s (like a crash).
#[test]
#[ignore = "helper process started by pong_dies_with_its_parent"]
fn fake_parent_entry() {
    let id = std::env::var(ENV_FAKE_PARENT).unwrap_or_else(|_| {
        panic!("fake_parent_entry is a helper of pong_dies_with_its_parent, which sets {ENV_FAKE_PARENT}")
    });
    let pong_id = id.clone();
    std::thread::spawn(move || {
        let _ = bench::ipc_roundtrip_with(
            RoundTrips::Seconds(60.0),
            RoundTripMode::Event,
            &pong_id,
            pong_cmd(&pong_id, RoundTripMode::Event),
        );
    });
    let cfg = instance_config(&id).unwrap();
    let t0 = Instant::now();
    while !list_nodes(&cfg)
        .unwrap()
        .iter()
        .any(|n| n.name.as_deref() == Some("bench-pong") && n.liveness == NodeLiveness::Alive)
    {
        if t0.elapsed() > Duration::from_secs(20) {
            std::process::exit(1);
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    std::thread::sleep(Duration::from_millis(300));
    // SAFETY: ends the process at once, no destructors: like a crash.
    unsafe { libc::_exit(0) };
}

#[test]
fn pong_dies_with_its_parent() {
    let _g = ipc_lock();
    let id = TestId::tagged("orphan");
    // Orphans are re-parented to us, so we can reap the pong and see how it died.
    // SAFETY: PR_SET_CHILD_SUBREAPER takes a value, no pointer.
    let rc = unsafe { libc::prctl(libc::PR_SET_CHILD_SUBREAPER, 1, 0, 0, 0) };
    assert_eq!(rc, 0);
    let status = Command::new(std::env::current_exe().unwrap())
        .args([
            "--ignored",
            "--exact",
            "fake_parent_entry",
            "--nocapture",
            "--test-threads=1",
        ])
        .env(ENV_FAKE_PARENT, id.as_str())
        .stdout(std::process::Stdio::null())
        .status()
        .unwrap();
    assert!(
        status.success(),
        "fake parent: the pong never came up ({status})"
    );
    // The pong's node (alive as a zombie, or dead) names its pid.
    let cfg = instance_config(id.as_str()).unwrap();
    let pong_pid = list_nodes(&cfg)
        .unwrap()
        .into_iter()
        .find(|n| n.name.as_deref() == Some("bench-pong"))
        .and_then(|n| n.pid)
        .expect("pong node");
    // It must die promptly (PR_SET_PDEATHSIG = SIGKILL).
    let t1 = Instant::now();
    let mut wstatus = 0;
    loop {
        // SAFETY: waits only for that pid, which is now our child (subreaper).
        let rc = unsafe { libc::waitpid(pong_pid, &mut wstatus, libc::WNOHANG) };
        if rc == pong_pid {
            break;
        }
        assert!(
            rc == 0,
            "waitpid({pong_pid}) = {rc}: {}",
            std::io::Error::last_os_error()
        );
        assert!(
            t1.elapsed() < Duration::from_secs(5),
            "pong {pong_pid} still running after its parent died"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    assert!(
        libc::WIFSIGNALED(wstatus) && libc::WTERMSIG(wstatus) == libc::SIGKILL,
        "pong ended with status {wstatus:#x}"
    );
    // Both nodes are dead now and can be cleaned.
    let r = hil_bus::services::cleanup_stale(&cfg).unwrap();
    assert_eq!(r.failed, 0);
    assert!(list_nodes(&cfg).unwrap().is_empty());
}

#[test]
fn bare_loop_counts_cycles_and_orders_percentiles() {
    let t0 = Instant::now();
    let r = bench::bare_loop(0.2, &RtKnobs::default());
    // ~200 cycles: exactly 200 deadlines, each either run or missed (under
    // heavy load many are missed; idle, 0..3 are).
    assert_eq!(
        r.cycles + r.deadline_misses,
        200,
        "every deadline is either run or missed: {r:?}"
    );
    assert!(r.cycles > 0, "{r:?}");
    assert!(
        t0.elapsed() >= Duration::from_millis(199),
        "absolute deadlines span the whole 0.2 s"
    );
    assert!(r.max_consecutive_misses <= r.deadline_misses);
    let p = r.wake_late_us;
    assert!(
        p.min <= p.p50 && p.p50 <= p.p99 && p.p99 <= p.p999 && p.p999 <= p.max,
        "{p:?}"
    );
    assert!(p.max > 0.0);
    assert_eq!(r.rt.sched_policy, "SCHED_OTHER");
    assert!(r.rt.warnings.is_empty());
    let v = serde_json::to_value(&r).unwrap();
    for k in [
        "cycles",
        "deadline_misses",
        "max_consecutive_misses",
        "wake_late_us",
        "rt",
    ] {
        assert!(v.get(k).is_some(), "missing {k}");
    }
    // The caller's thread is untouched by the knobs; and nothing is measured for 0 s.
    let z = bench::bare_loop(
        0.0,
        &RtKnobs {
            spin_us: 100,
            ..Default::default()
        },
    );
    assert_eq!((z.cycles, z.deadline_misses), (0, 0));
    assert_eq!(z.rt.spin_us, 100);
}

#[test]
fn bare_loop_with_spin_tail_and_load() {
    let load = bench::spawn_cpu_load(1);
    assert_eq!(load.threads(), 1);
    let r = bench::bare_loop(
        0.1,
        &RtKnobs {
            spin_us: 200,
            timer_slack_ns: Some(1),
            ..Default::default()
        },
    );
    drop(load);
    assert_eq!(r.cycles + r.deadline_misses, 100, "{r:?}");
    assert_eq!(r.rt.timer_slack_ns, 1);
    assert_eq!(bench::spawn_cpu_load(0).threads(), 0);
}

#[test]
fn report_json_shape_and_table() {
    let bare = bench::bare_loop(0.02, &RtKnobs::default());
    let rt = |mode, mean, p50| bench::RoundTripResult {
        mode,
        round_trips: 1000,
        warmup: 500,
        mean,
        latency: Percentiles {
            min: mean / 2.0,
            p50,
            p99: mean * 2.0,
            p999: mean * 3.0,
            max: mean * 10.0,
        },
        stray_samples: 0,
        pong_pid: 0,
        pong_exit_code: Some(0),
        knobs: None,
        ping_rt: None,
    };
    let event = rt(RoundTripMode::Event, 60.0, 50.0);
    let mut report = BenchReport::new(
        bare.clone(),
        Some(event.clone()),
        Some(rt(RoundTripMode::Spin, 1.5, 1.4)),
    );
    // Before the rig parts are filled in: nulls, and the table says so.
    let v = serde_json::to_value(&report).unwrap();
    assert!(v["rig_realtime"].is_null() && v["rig_lockstep"].is_null());
    let table = bench::render_table(&report);
    assert!(table.contains("not run"), "{table}");

    let plant_p99 = bare.wake_late_us.p99 * 1.5;
    report.rig_realtime = Some(serde_json::json!({
        "plant": {"cycles": 9999, "deadline_misses": 1, "max_consecutive_misses": 1,
                  "wake_late_us": {"min": 1.0, "p50": 2.0, "p99": plant_p99, "p999": 40.0, "max": 900.0},
                  "exec_us": {"min": 1.0, "p50": 2.0, "p99": 3.0, "p999": 4.0, "max": 5.0}},
        "actuator": {"cycles": 10000, "deadline_misses": 0,
                  "wake_late_us": {"min": 1.0, "p50": 2.0, "p99": 3.0, "p999": 4.0, "max": 5.0}},
        "e2e_latency_us": {"min": 10.0, "p50": 20.0, "p99": 30.0, "p999": 40.0, "max": 50.0}
    }));
    report.rig_lockstep = Some(LockstepBench::new(10_000, 0.72, Some(&event)));
    let l = report.rig_lockstep.unwrap();
    assert!((l.per_tick_us - 72.0).abs() < 1e-9);
    assert!((l.ratio_to_event_roundtrip.unwrap() - 1.2).abs() < 1e-9);

    let v = serde_json::to_value(&report).unwrap();
    for k in ["cycles", "deadline_misses", "wake_late_us"] {
        assert!(v["bare_loop"].get(k).is_some(), "bare_loop.{k}");
    }
    for mode in ["event", "spin"] {
        for k in ["min", "p50", "p99", "p999", "max", "mean"] {
            assert!(
                v["ipc_roundtrip_us"][mode][k].is_number(),
                "ipc_roundtrip_us.{mode}.{k}"
            );
        }
    }
    assert_eq!(v["rig_realtime"]["plant"]["cycles"], 9999);
    for k in ["ticks", "wall_s", "per_tick_us", "ratio_to_event_roundtrip"] {
        assert!(v["rig_lockstep"][k].is_number(), "rig_lockstep.{k}");
    }

    let q = report.ratios();
    assert!((q.lockstep_per_tick_to_event_mean.unwrap() - 1.2).abs() < 1e-9);
    assert!((q.lockstep_per_tick_to_event_p50.unwrap() - 72.0 / 50.0).abs() < 1e-9);
    assert!((q.realtime_plant_misses_per_10k.unwrap() - 1.0).abs() < 1e-9);
    if bare.wake_late_us.p99 > 0.0 {
        assert!((q.realtime_plant_wake_p99_to_bare_p99.unwrap() - 1.5).abs() < 1e-6);
    }
    // The issue-30 bound: the plant's p99.9 and max against the floor run
    // before the rig and against the one run beside it.
    if bare.wake_late_us.p999 > 0.0 {
        assert!(
            (q.realtime_plant_wake_p999_to_bare_p999.unwrap() - 40.0 / bare.wake_late_us.p999)
                .abs()
                < 1e-9
        );
    }
    assert_eq!(
        q.realtime_plant_wake_p999_to_beside_p999, None,
        "no beside loop yet"
    );
    // One floor per CPU: the plant against the worst CPU, per statistic
    // (p99.9 from CPU 0's, max from CPU 1's).
    let mut cpu0 = bare.clone();
    cpu0.rt.cpus = vec![0];
    cpu0.wake_late_us.p999 = 20.0;
    cpu0.wake_late_us.max = 400.0;
    let mut cpu1 = cpu0.clone();
    cpu1.rt.cpus = vec![1];
    cpu1.wake_late_us.p999 = 10.0;
    cpu1.wake_late_us.max = 600.0;
    report.bare_loop_beside = vec![cpu0, cpu1];
    let q = report.ratios();
    assert!((q.realtime_plant_wake_p999_to_beside_p999.unwrap() - 2.0).abs() < 1e-9);
    assert!((q.realtime_plant_wake_max_to_beside_max.unwrap() - 1.5).abs() < 1e-9);
    let table = bench::render_table(&report);
    assert!(table.contains("bare loop beside the rig, CPU 0"), "{table}");
    assert!(table.contains("bare loop beside the rig, CPU 1"), "{table}");
    for needle in [
        "bare loop",
        "round trip, event",
        "round trip, spin",
        "plant wake-up",
        "actuator wake-up",
        "end-to-end",
        "lockstep",
        "1.20",
        "1.44",
        "≤ 1.3",
    ] {
        assert!(table.contains(needle), "table lacks {needle:?}:\n{table}");
    }
    eprintln!("{table}");
}

fn children_cpu_s() -> f64 {
    // SAFETY: zeroed rusage is valid; getrusage fills it.
    let mut ru: libc::rusage = unsafe { std::mem::zeroed() };
    // SAFETY: `ru` is a valid, writable rusage for getrusage to fill.
    unsafe { libc::getrusage(libc::RUSAGE_CHILDREN, &mut ru) };
    let tv = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    tv(ru.ru_utime) + tv(ru.ru_stime)
}

/// Not a check: prints real figures for this machine (2 s each, plus CPU
/// time of the pong child per mode). Run with
/// `cargo test --release -p rigs --test bench_ipc -- --ignored --nocapture measure_on_this_machine`
/// (bare-loop knobs from `BENCH_RT_PRIORITY` / `BENCH_SPIN_US`, optional).
#[test]
#[ignore]
fn measure_on_this_machine() {
    let _g = ipc_lock();
    let env = |k: &str| std::env::var(k).ok().map(|v| v.parse().unwrap());
    let knobs = RtKnobs {
        rt_priority: env("BENCH_RT_PRIORITY").map(|p: u64| p as i32),
        spin_us: env("BENCH_SPIN_US").unwrap_or(0),
        ..Default::default()
    };
    let bare = bench::bare_loop(2.0, &knobs);
    let mut rts = Vec::new();
    for mode in [RoundTripMode::Event, RoundTripMode::Spin] {
        let id = TestId::tagged(mode.as_str());
        let (cpu0, t0) = (children_cpu_s(), Instant::now());
        let r = bench::ipc_roundtrip_with(
            RoundTrips::Seconds(2.0),
            mode,
            id.as_str(),
            pong_cmd(id.as_str(), mode),
        )
        .unwrap();
        eprintln!(
            "{mode}: pong child CPU {:.2} s over {:.2} s wall",
            children_cpu_s() - cpu0,
            t0.elapsed().as_secs_f64()
        );
        rts.push(r);
    }
    let spin = rts.pop();
    let event = rts.pop();
    let report = BenchReport::new(bare, event, spin);
    eprintln!("{}", serde_json::to_string(&report).unwrap());
    eprintln!("{}", bench::render_table(&report));
}

#[test]
fn cyclictest_absent_is_none_and_its_json_is_read() {
    let tmp = tempfile::tempdir().unwrap();
    let r = bench::cyclictest(
        "no-such-cyclictest-binary",
        0.01,
        &RtKnobs::default(),
        None,
        &tmp.path().join("ct.json"),
    )
    .unwrap();
    assert!(
        r.is_none(),
        "a missing cyclictest is not an error: the bench runs without it"
    );
    // The shape cyclictest 2.x writes with --json (thread 0, 1 µs histogram).
    let text = r#"{"thread": {"0": {"histogram": {"15": 2, "20": 5, "1200": 1, "0": 0}, "cycles": 10, "min": 15, "max": 250000, "avg": 25010.5}}}"#;
    let c = bench::parse_cyclictest_json(text, "cyclictest -q".into()).unwrap();
    assert_eq!(c.cycles, 10);
    assert_eq!(c.histogram_us, vec![[15, 2], [20, 5], [1200, 1]]);
    assert_eq!(c.histogram_overflows, 2, "10 cycles, 8 in the histogram");
    assert_eq!(
        c.late_by_a_period, 3,
        "the 1200 µs bucket and both overflows"
    );
    assert_eq!(
        (c.wake_late_us.min, c.wake_late_us.p50, c.wake_late_us.max),
        (15.0, 20.0, 250000.0)
    );
    assert_eq!(
        c.wake_late_us.p99, 250000.0,
        "overflows count at cyclictest's max"
    );
    assert!(bench::parse_cyclictest_json("{}", String::new()).is_err());
}

#[test]
fn histograms_in_microsecond_buckets() {
    let h = bench::histogram_from_us([0.2, 0.9, 1.5, 1.7, 30.0, f64::NAN, -3.0]);
    assert_eq!(h, vec![[0, 4], [1, 2], [30, 1]]);
    let p = bench::histogram_percentiles(&h, 0, 0.0);
    assert_eq!((p.min, p.p50, p.p99, p.max), (0.0, 0.0, 30.0, 30.0));
    let mut hdr = hdrhistogram::Histogram::<u64>::new_with_bounds(1, 10_000_000_000, 3).unwrap();
    for ns in [500u64, 1_500, 1_700, 250_000] {
        hdr.record(ns).unwrap();
    }
    let h = bench::histogram_from_hdr(&hdr);
    assert_eq!(h.iter().map(|b| b[1]).sum::<u64>(), 4);
    assert_eq!(h.first().unwrap()[0], 0);
    assert_eq!(h.last().unwrap()[0], 250);
}

#[test]
fn bench_figures_render_from_histograms_and_wake_logs() {
    let tmp = tempfile::tempdir().unwrap();
    let bare = bench::bare_loop(0.05, &RtKnobs::default());
    assert_eq!(
        bare.wake_log.len() as u64,
        bare.cycles,
        "the bare loop logs every executed cycle"
    );
    let other: bench::HistogramUs = vec![[3, 100], [40, 7], [2500, 1]];
    let hist = tmp.path().join("h.png");
    rig_tools::bench_figures::plot_latency_histograms(
        &hist,
        "test",
        &[
            ("bare loop".into(), &bare.histogram_us),
            ("plant".into(), &other),
        ],
    )
    .unwrap();
    let timeline = tmp.path().join("t.png");
    rig_tools::bench_figures::plot_wake_timelines(
        &timeline,
        "test",
        &[(
            "bare loop".into(),
            &bare.wake_log,
            bench::BARE_LOOP_PERIOD_NS,
        )],
    )
    .unwrap();
    for p in [&hist, &timeline] {
        let bytes = std::fs::read(p).unwrap();
        assert!(
            bytes.len() > 1000 && bytes.starts_with(b"\x89PNG"),
            "{}: not a PNG",
            p.display()
        );
    }
    // nothing to draw is an error, not an empty picture
    assert!(rig_tools::bench_figures::plot_latency_histograms(&hist, "x", &[]).is_err());
}

/// The bare loop beside the rig runs until it is told to stop, not for its
/// whole budget, and counts the cycles it ran.
#[test]
fn the_bare_loop_beside_stops_when_told() {
    let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let started = Instant::now();
    let h = bench::bare_loop_beside(30.0, &RtKnobs::default(), stop.clone(), None).unwrap();
    std::thread::sleep(Duration::from_millis(200));
    stop.store(true, std::sync::atomic::Ordering::Relaxed);
    let r = h.join().unwrap();
    assert!(
        started.elapsed() < Duration::from_secs(10),
        "{:?}",
        started.elapsed()
    );
    assert!(
        (50..=400).contains(&(r.cycles + r.deadline_misses)),
        "{} cycles, {} misses in ~0.2 s",
        r.cycles,
        r.deadline_misses
    );
    assert_eq!(r.wake_log.len() as u64, r.cycles);
}
