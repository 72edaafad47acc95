//! The ECU on another host: `rig run --remote-listen` on a rig host and
//! `rig remote --connect` on an ECU host, two hosts built by the test
//! (`scripts/netns-ecu.sh`: a network namespace each, a veth pair, and the
//! ECU host's own mount namespace with a private /dev/shm and /tmp, so none
//! of the rig's shared memory can be reached from it). Traffic goes only to
//! the two addresses inside those namespaces. Needs root (CI is).
//!
//! Checks: lockstep across the hosts gives the in-process metrics bit for
//! bit, the counts of both sides add up; a realtime run closes the loop and
//! replays bit-exact; the cable pulled for 200 ms mid-run: fail-safe,
//! `external-silent`, the ECU back when the link is, nothing lost; a peer of
//! another session or ABI version is refused and both sides say why; no rig
//! at the address is one line naming it, exit 1; the Python and the C
//! example ECUs close the loop from the ECU host.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use clutch_hil_tests::{bin, logs_of, RigOutput, RigRun, RunningRig, TwoHosts};
use serde_json::Value;

const PORT: u16 = 7447;

/// One test at a time: two realtime rigs, or a realtime rig beside a
/// lockstep one, on 2 cores would measure each other.
fn one_at_a_time() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());
    LOCK.lock().unwrap_or_else(|e| e.into_inner())
}

/// `rig run tip-in` on the rig host, serving the ECU's bus on the pair.
fn remote_rig(hosts: &TwoHosts, scenario: &str, mode: &str, timeout_s: &str) -> RigRun {
    RigRun::new(scenario, mode)
        .wrapped(hosts.on_rig())
        .arg("--remote-listen")
        .arg(&hosts.endpoint(PORT))
        .arg("--connect-timeout")
        .arg(timeout_s)
}

/// The run's session id, from the rig's connect.json.
fn session_of(rig: &mut RunningRig) -> String {
    let c = rig
        .wait_for_file("connect.json", Duration::from_secs(60))
        .expect("the rig wrote no connect.json");
    let v: Value = serde_json::from_str(&std::fs::read_to_string(c).unwrap()).unwrap();
    v["session_id"].as_u64().expect("session_id").to_string()
}

/// `rig remote` (and what else runs) on the ECU host.
struct EcuHost {
    child: Child,
    log: PathBuf,
}

/// `rig remote --connect <the rig host> --session S --out DIR
/// --connect-timeout T` on the ECU host.
fn rig_remote(hosts: &TwoHosts, dir: &Path, session: &str, timeout_s: &str) -> Command {
    let mut c = hosts.on_ecu(&bin("rig"));
    c.args(["remote", "--connect", &hosts.endpoint(PORT)])
        .args(["--session", session, "--connect-timeout", timeout_s])
        .arg("--out")
        .arg(dir);
    c
}

impl EcuHost {
    fn start(hosts: &TwoHosts, dir: &Path, session: &str, extra: &[&str]) -> EcuHost {
        static N: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let log = dir.join(format!("rig-remote-{n}.stderr"));
        let child = rig_remote(hosts, dir, session, "30")
            .args(extra)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .expect("starting rig remote on the ECU host");
        EcuHost { child, log }
    }

    fn log(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }

    /// Waits until its stderr says `what` (or it exits).
    fn wait_for(&mut self, what: &str, timeout: Duration) -> bool {
        let t0 = Instant::now();
        while t0.elapsed() < timeout {
            if self.log().contains(what) {
                return true;
            }
            if self.child.try_wait().ok().flatten().is_some() {
                return self.log().contains(what);
            }
            std::thread::sleep(Duration::from_millis(10));
        }
        false
    }

    fn finish(mut self, timeout: Duration) -> (ExitStatus, String) {
        let t0 = Instant::now();
        let st = loop {
            if let Some(st) = self.child.try_wait().unwrap() {
                break st;
            }
            if t0.elapsed() > timeout {
                let _ = self.child.kill();
                break self.child.wait().unwrap();
            }
            std::thread::sleep(Duration::from_millis(20));
        };
        (st, self.log())
    }
}

fn context(out: &RigOutput, ecu_log: &str, ecu_dir: &Path) -> String {
    format!(
        "rig stderr: {}\nrig logs:\n{}\nECU host: {ecu_log}\nECU host logs:\n{}",
        out.stderr,
        logs_of(&out.out),
        logs_of(ecu_dir)
    )
}

/// Both sides' counts add up: nothing the one sent went missing.
fn assert_nothing_lost(s: &Value, ctx: &str) {
    let r = &s["remote"];
    let lost = r["lost"]
        .as_object()
        .unwrap_or_else(|| panic!("no remote.lost: {r}\n{ctx}"));
    assert!(!lost.is_empty(), "{r}");
    for (k, v) in lost {
        assert_eq!(v, 0, "{k} lost on the network: {r}");
    }
    for (dir_from, dir_to) in [("rig", "ecu_host"), ("ecu_host", "rig")] {
        for (k, sent) in r[dir_from]["sent"].as_object().unwrap() {
            assert_eq!(&r[dir_to]["delivered"][k], sent, "{k}: {r}");
        }
    }
    assert_eq!(r["rig"]["refused_batches"], 0, "{r}");
    assert_eq!(r["ecu_host"]["refused_batches"], 0, "{r}");
    assert_eq!(s["trace"]["dropped"], 0, "{}", s["trace"]);
}

fn assert_named_remote(s: &Value, hosts: &TwoHosts) {
    let r = &s["remote"];
    assert_eq!(r["listen"], hosts.endpoint(PORT), "{r}");
    assert_eq!(r["transport"], "zenoh 1.10.0 tcp", "{r}");
    assert_eq!(
        r["links"],
        serde_json::json!(["sensors_controller", "controller_actuator"]),
        "{r}"
    );
    assert_eq!(r["attaches"], 1, "{r}");
    assert!(
        r["ecu_host"]["clock"]["rtt_ns"].as_u64().unwrap() > 0,
        "{r}"
    );
}

/// The ECU host's bus is its own: none of its instance's files are in the
/// rig host's /dev/shm.
fn assert_ecu_bus_not_here() {
    let prefix = hil_bus::services::instance_prefix("remote");
    let here: Vec<String> = std::fs::read_dir("/dev/shm")
        .unwrap()
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.starts_with(&prefix))
        .collect();
    assert!(
        here.is_empty(),
        "the ECU host's bus is visible on the rig host: {here:?}"
    );
}

/// A realtime tip-in on the rig host with the built-in ECU on the ECU host,
/// attached: (the rig, the session, the ECU host).
fn realtime_with_remote_ecu(
    hosts: &TwoHosts,
    scenario: &str,
    dir: &Path,
) -> (RunningRig, String, EcuHost) {
    let mut rig = remote_rig(hosts, scenario, "realtime", "60").spawn();
    let session = session_of(&mut rig);
    let mut ecu = EcuHost::start(hosts, dir, &session, &["--ecu"]);
    assert!(
        ecu.wait_for("accepted session", Duration::from_secs(30)),
        "{}",
        ecu.log()
    );
    (rig, session, ecu)
}

/// Both sides ended well and the run completed; the failure context.
fn both_completed(out: &RigOutput, ecu: EcuHost, dir: &Path) -> String {
    let (st, log) = ecu.finish(Duration::from_secs(20));
    let ctx = context(out, &log, dir);
    assert!(out.status.success(), "{ctx}");
    assert!(st.success(), "rig remote: {st}\n{ctx}");
    out.assert_completed();
    ctx
}

fn fault_kinds(s: &Value) -> Vec<String> {
    s["faults"]
        .as_array()
        .unwrap()
        .iter()
        .filter_map(|f| f["kind"].as_str().map(String::from))
        .collect()
}

/// The ECU went silent and came back.
fn assert_silent_and_back(s: &Value, ctx: &str) -> Vec<String> {
    let kinds = fault_kinds(s);
    for k in ["external-silent", "external-resumed"] {
        assert!(kinds.iter().any(|x| x == k), "{k}: {kinds:?}\n{ctx}");
    }
    kinds
}

#[test]
fn lockstep_across_two_hosts_gives_the_in_process_metrics_bit_for_bit() {
    let _one = one_at_a_time();
    let hosts = TwoHosts::new("rls");
    let dir = hosts.shared_dir("ecu");
    let inproc = RigRun::new("tip-in", "inprocess")
        .set("drive.duration_s=7")
        .run();
    inproc.assert_completed();
    let mut rig = remote_rig(&hosts, "tip-in", "lockstep", "60")
        .set("drive.duration_s=7")
        .spawn();
    let session = session_of(&mut rig);
    let mut ecu = EcuHost::start(&hosts, &dir, &session, &["--ecu"]);
    assert!(
        ecu.wait_for("accepted session", Duration::from_secs(30)),
        "{}",
        ecu.log()
    );
    assert_ecu_bus_not_here();
    let out = rig.wait();
    let (st, log) = ecu.finish(Duration::from_secs(20));
    let ctx = context(&out, &log, &dir);
    assert!(out.status.success(), "{ctx}");
    assert!(st.success(), "rig remote: {st}\n{ctx}");
    out.assert_completed();
    let s = out.summary();
    assert_eq!(s["metrics"], inproc.summary()["metrics"], "{ctx}");
    assert_named_remote(s, &hosts);
    assert_nothing_lost(s, &ctx);
    // Lockstep: one tick event per ECU tick down, one done event per command up.
    let r = &s["remote"];
    assert_eq!(
        r["rig"]["sent"]["lockstep/controller_tick"]
            .as_u64()
            .unwrap(),
        700 + 1,
        "700 ECU ticks and the end: {r}"
    );
    assert_eq!(s["external"][0]["rejected"], 0, "{}", s["external"]);
    // The ECU host's own files: its connect.json names its own bus.
    let c: Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("connect.json")).unwrap()).unwrap();
    assert_eq!(c["instance"], "remote", "{c}");
    assert_eq!(c["session_id"].to_string(), session);
    assert!(dir.join("ecu-run.json").is_file());
}

#[test]
fn a_realtime_remote_ecu_closes_the_loop_and_its_run_replays_bit_exact() {
    let _one = one_at_a_time();
    let hosts = TwoHosts::new("rrt");
    let dir = hosts.shared_dir("ecu");
    let none = RigRun::new("tip-in", "inprocess").controller("none").run();
    // The tip-in with a timing budget no link can keep (0.1 ms): `[test.timing]`
    // judges the links that crossed the network like any other.
    let tip_in =
        std::fs::read_to_string(clutch_hil_tests::repo().join("rigs/scenarios/tip-in.toml"))
            .unwrap();
    let scenario = dir.join("tip-in-budget.toml");
    std::fs::write(
        &scenario,
        format!("{tip_in}\n[test]\nmode = \"realtime\"\n\n[test.timing]\nmax_link_age_ms = 0.1\n\n[expect]\nfaults = []\n"),
    )
    .unwrap();
    let (rig, _, ecu) = realtime_with_remote_ecu(&hosts, scenario.to_str().unwrap(), &dir);
    let out = rig.wait();
    let ctx = both_completed(&out, ecu, &dir);
    let s = out.summary();
    assert_named_remote(s, &hosts);
    assert_nothing_lost(s, &ctx);
    let kinds = fault_kinds(s);
    assert!(
        !kinds.iter().any(|k| k == "external-silent"),
        "{kinds:?}\n{ctx}"
    );
    // The loop closed across the network: the shuffle is damped.
    let p2p = |v: &Value| v["metrics"]["accel_p2p_first_mps2"].as_f64().unwrap();
    assert!(
        p2p(s) < 0.8 * p2p(none.summary()),
        "{} vs none {}",
        p2p(s),
        p2p(none.summary())
    );
    // The links that crossed are measured like every other.
    for l in ["sensors_controller", "controller_actuator"] {
        let a = &s["timing"]["links"][l];
        assert!(a["age_us"]["p50"].as_f64().unwrap() > 0.0, "{l}: {a}");
    }
    let assess: Value =
        serde_json::from_str(&std::fs::read_to_string(out.out.join("assess.json")).unwrap())
            .unwrap();
    let timing = &assess["timing"];
    assert_eq!(timing["validity"], "invalid", "{timing}");
    let reasons = timing["reasons"].to_string();
    assert!(
        reasons.contains("sensors_controller") && reasons.contains("controller_actuator"),
        "{reasons}"
    );
    // A realtime run with a remote ECU replays bit for bit.
    let run = out.out.display().to_string();
    let replay = out.out.join("replay");
    let (code, text, err) =
        clutch_hil_tests::rig(&["replay", &run, "--out", &replay.display().to_string()]);
    assert_eq!(code, 0, "rig replay: {text}\n{err}");
    let report: Value =
        serde_json::from_str(&std::fs::read_to_string(replay.join("replay.json")).unwrap())
            .unwrap();
    assert_eq!(report["bit_exact"], true, "{report}");
    assert_eq!(report["complete"], true, "{report}");
}

#[test]
fn the_cable_pulled_for_200_ms_fails_safe_is_recorded_and_the_ecu_comes_back() {
    let _one = one_at_a_time();
    let hosts = TwoHosts::new("rdr");
    let dir = hosts.shared_dir("ecu");
    let (rig, _, ecu) = realtime_with_remote_ecu(&hosts, "tip-in", &dir);
    // The run starts within about a second of the attach; the tip-in at 6 s.
    std::thread::sleep(Duration::from_secs(4));
    hosts.link(false);
    std::thread::sleep(Duration::from_millis(200));
    hosts.link(true);
    let out = rig.wait();
    let ctx = both_completed(&out, ecu, &dir);
    let s = out.summary();
    let kinds = assert_silent_and_back(s, &ctx);
    let warnings = s["warnings"].to_string();
    assert!(
        kinds.iter().any(|k| k == "failsafe") || warnings.contains("failsafe"),
        "the actuator fails safe within its watchdog: {kinds:?} {warnings}"
    );
    // TCP held what the cable did not carry: late, not lost.
    assert_nothing_lost(s, &ctx);
    assert_eq!(
        s["remote"]["attaches"], 1,
        "the same bridge: {}",
        s["remote"]
    );
}

#[test]
fn a_killed_ecu_host_bridge_started_again_reattaches_and_the_run_completes() {
    let _one = one_at_a_time();
    let hosts = TwoHosts::new("rkl");
    let dir = hosts.shared_dir("ecu");
    let (rig, session, mut first) = realtime_with_remote_ecu(&hosts, "tip-in", &dir);
    std::thread::sleep(Duration::from_secs(4));
    // The ECU host's bridge dies (its controller-rt with it) …
    let _ = first.child.kill();
    let _ = first.child.wait();
    std::thread::sleep(Duration::from_millis(500));
    // … and is started again with the same arguments.
    let mut second = EcuHost::start(&hosts, &dir, &session, &["--ecu"]);
    assert!(
        second.wait_for("bridge life 2", Duration::from_secs(30)),
        "{}",
        second.log()
    );
    let out = rig.wait();
    let ctx = both_completed(&out, second, &dir);
    let s = out.summary();
    assert_silent_and_back(s, &ctx);
    let r = &s["remote"];
    assert_eq!(r["attaches"], 2, "{r}");
    assert_eq!(r["ecu_host"]["bridge_life"], 2, "{r}");
    // Its ECU ran to the end: the last command answered the last seconds.
    let last = s["external"][0]["last_accepted_t_s"].as_f64().unwrap();
    assert!(last > 9.5, "{}", s["external"]);
    assert_eq!(s["trace"]["dropped"], 0, "{}", s["trace"]);
}

#[test]
fn rig_bench_measures_the_bridge_round_trip_beside_the_shared_memory_one() {
    let _one = one_at_a_time();
    let hosts = TwoHosts::new("rbn");
    let dir = hosts.shared_dir("ecu");
    let bench_dir = hosts.shared_dir("bench");
    let json = bench_dir.join("bench.json");
    let mut bench = hosts
        .on_rig()
        .split_first()
        .map(|(first, rest)| {
            let mut c = std::process::Command::new(first);
            c.args(rest);
            c
        })
        .unwrap();
    let bench_log = bench_dir.join("bench.stderr");
    let mut bench = bench
        .arg(bin("rig"))
        .args(["bench", "--seconds", "1", "--remote", &hosts.endpoint(PORT)])
        .arg("--json")
        .arg(&json)
        .arg("--out")
        .arg(&bench_dir)
        .env_remove("CARGO")
        .env_remove("CARGO_MANIFEST_DIR")
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&bench_log).unwrap())
        .spawn()
        .unwrap();
    // The bench prints the session for the ECU host.
    let t0 = Instant::now();
    let session = loop {
        let text = std::fs::read_to_string(&bench_log).unwrap_or_default();
        if let Some(s) = text
            .split("--session ")
            .nth(1)
            .and_then(|r| r.split_whitespace().next())
        {
            break s.to_string();
        }
        assert!(t0.elapsed() < Duration::from_secs(120), "{text}");
        std::thread::sleep(Duration::from_millis(50));
    };
    let echo = EcuHost::start(&hosts, &dir, &session, &["--echo"]);
    let t0 = Instant::now();
    let st = loop {
        if let Some(st) = bench.try_wait().unwrap() {
            break st;
        }
        assert!(t0.elapsed() < Duration::from_secs(240), "rig bench hangs");
        std::thread::sleep(Duration::from_millis(50));
    };
    let (est, log) = echo.finish(Duration::from_secs(20));
    let bench_err = std::fs::read_to_string(&bench_log).unwrap_or_default();
    assert!(st.success(), "rig bench: {bench_err}\nECU host: {log}");
    assert!(est.success(), "rig remote --echo: {log}");
    let r: Value = serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let remote = &r["remote_roundtrip_us"];
    // A second of pings, one per ms: (nearly) all answered, over the network.
    assert!(remote["round_trips"].as_u64().unwrap() >= 900, "{remote}");
    let p50 = remote["p50"].as_f64().unwrap();
    let shm = r["ipc_roundtrip_us"]["event"]["p50"].as_f64().unwrap();
    assert!(p50 > 0.0 && shm > 0.0, "{remote} / {shm}");
    assert!(
        r["ratios"]["remote_roundtrip_p50_to_event_p50"]
            .as_f64()
            .unwrap()
            > 0.0
    );
    assert_eq!(remote["endpoint"], hosts.endpoint(PORT));
    assert_eq!(remote["bridge"]["attaches"], 1, "{remote}");
}

#[test]
fn a_peer_of_another_session_or_abi_is_refused_and_no_rig_is_one_line() {
    let _one = one_at_a_time();
    let hosts = TwoHosts::new("rrf");
    let dir = hosts.shared_dir("ecu");
    // Nothing listens yet: the address, within the timeout, exit 1.
    let t0 = Instant::now();
    let out = rig_remote(&hosts, &dir, "1", "1.5").output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    let last = err.lines().last().unwrap_or_default();
    assert!(
        last.contains(&format!(
            "no rig answered at {} within 1.5 s",
            hosts.endpoint(PORT)
        )),
        "{err}"
    );
    assert!(t0.elapsed() < Duration::from_secs(10), "{:?}", t0.elapsed());

    let mut rig = remote_rig(&hosts, "tip-in", "lockstep", "8")
        .set("drive.duration_s=1")
        .spawn();
    let session = session_of(&mut rig);
    let wrong: u64 = session.parse::<u64>().unwrap() ^ 0x10;
    let refused = |extra: &[&str], session: &str| {
        let o = rig_remote(&hosts, &dir, session, "5")
            .args(extra)
            .output()
            .unwrap();
        (
            o.status.code(),
            String::from_utf8_lossy(&o.stderr).into_owned(),
        )
    };
    let (code, err) = refused(&[], &wrong.to_string());
    assert_eq!(code, Some(1), "{err}");
    assert!(
        err.contains("refused this ECU host") && err.contains(&format!("session {wrong} refused")),
        "{err}"
    );
    let (code, err) = refused(&["--present-abi", "99"], &session);
    assert_eq!(code, Some(1), "{err}");
    assert!(err.contains("bus ABI version 99 refused"), "{err}");
    // A right peer with no ECU behind it: the rig gives up, and the ECU
    // host's bridge says so and ends instead of waiting forever.
    let idle = EcuHost::start(&hosts, &dir, &session, &[]);
    // The rig said so too, and nothing attached.
    let out = rig.wait();
    assert_eq!(out.status.code(), Some(1), "{}", out.stderr);
    assert!(
        out.stderr.contains("refused the ECU host rig remote"),
        "{}",
        out.stderr
    );
    assert!(
        out.stderr.contains(&format!("session {wrong} refused")),
        "{}",
        out.stderr
    );
    assert!(
        out.stderr.contains("bus ABI version 99 refused"),
        "{}",
        out.stderr
    );
    assert!(
        out.stderr.contains("nothing connected within 8 s"),
        "{}",
        out.stderr
    );
    let (st, log) = idle.finish(Duration::from_secs(20));
    assert_eq!(st.code(), Some(1), "{log}");
    assert!(log.contains("went away without ending the run"), "{log}");
}

/// Starts an example ECU on the ECU host once `rig remote` wrote connect.json.
fn example_ecu_closes_the_loop(tag: &str, program: &Path, args: &[&str]) {
    let _one = one_at_a_time();
    let hosts = TwoHosts::new(tag);
    let dir = hosts.shared_dir("ecu");
    let mut rig = remote_rig(&hosts, "tip-in", "lockstep", "60")
        .set("drive.duration_s=3")
        .spawn();
    let session = session_of(&mut rig);
    let mut bridge = EcuHost::start(&hosts, &dir, &session, &[]);
    assert!(
        bridge.wait_for("accepted session", Duration::from_secs(30)),
        "{}",
        bridge.log()
    );
    let ecu_log = dir.join("example-ecu.stderr");
    let mut ecu = hosts
        .on_ecu(program)
        .args(args)
        .arg("--connect")
        .arg(dir.join("connect.json"))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(&ecu_log).unwrap())
        .spawn()
        .expect("starting the example ECU on the ECU host");
    let out = rig.wait();
    let (st, log) = bridge.finish(Duration::from_secs(20));
    let t0 = Instant::now();
    while ecu.try_wait().unwrap().is_none() && t0.elapsed() < Duration::from_secs(10) {
        std::thread::sleep(Duration::from_millis(20));
    }
    let _ = ecu.kill();
    let _ = ecu.wait();
    let ctx = format!(
        "{}\nexample ECU: {}",
        context(&out, &log, &dir),
        std::fs::read_to_string(&ecu_log).unwrap_or_default()
    );
    assert!(out.status.success(), "{ctx}");
    assert!(st.success(), "{ctx}");
    out.assert_completed();
    let s = out.summary();
    // Every ECU tick answered (300 ticks in 3 s), nothing refused.
    let e = &s["external"][0];
    assert!(e["accepted"].as_u64().unwrap() >= 300, "{e}\n{ctx}");
    assert_eq!(e["rejected"], 0, "{e}");
    assert_nothing_lost(s, &ctx);
}

#[test]
fn the_python_example_ecu_closes_the_loop_from_the_ecu_host() {
    let python = clutch_hil_tests::iceoryx2_python();
    let ecu = clutch_hil_tests::repo().join("examples/python-ecu/ecu.py");
    example_ecu_closes_the_loop("rpy", python, &[ecu.to_str().unwrap()]);
}

#[test]
fn the_c_example_ecu_closes_the_loop_from_the_ecu_host() {
    example_ecu_closes_the_loop("rc", clutch_hil_tests::c_ecu(), &[]);
}
