//! Faults and bad input (SPEC §10–11), through the real `rig` binary and its
//! real processes: a killed (and restarted) controller, a rig killed with all
//! its children and re-run on the same instance, the overrun policies on a
//! deliberately slowed plant cycle, deterministic link delay / jitter / drops
//! in lockstep, and one-line exit-2 errors for bad input.
//!
//! Every run gets its own temp folder (`--out`) and its own `--instance`
//! id; the rig-running tests take a lock so they run one at a time (the
//! machine has 2 cores and realtime runs would disturb each other). The tests
//! check behaviour, never speed: bounds in simulated time have margins for
//! the rig's 10 ms watch loop and for a loaded machine.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::sync::Mutex;
use std::time::{Duration, Instant};

use rig_run::summary::{Fault, Summary};
use viewer::rrd::Trace;

/// Nominal clamp force N_0 [N] and actuator watchdog timeout [s] (defaults).
const N0: f64 = 4000.0;
const WATCHDOG_S: f64 = 0.03;
/// Full engagement stroke 0 → N_0 [s] (paper §3.7).
const STROKE_S: f64 = 0.1;

static RIG: Mutex<()> = Mutex::new(());

fn rig_lock() -> std::sync::MutexGuard<'static, ()> {
    RIG.lock().unwrap_or_else(|e| e.into_inner())
}

/// The one instance guard of the workspace's tests (`tests/src/lib.rs`):
/// unique per test process and tag, cleaned up when dropped.
type Instance = clutch_hil_tests::InstanceId;

fn rig() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_rig"));
    c.stdin(Stdio::null());
    c
}

/// One finished `rig run`: exit code, stderr, and its folder.
struct Run {
    code: i32,
    stderr: String,
    dir: PathBuf,
}

impl Run {
    fn summary(&self) -> Summary {
        let text = std::fs::read_to_string(self.dir.join("summary.json")).unwrap_or_else(|e| {
            panic!(
                "{}: no summary.json ({e}); stderr: {}",
                self.dir.display(),
                self.stderr
            )
        });
        serde_json::from_str(&text).unwrap_or_else(|e| panic!("summary.json unreadable: {e}"))
    }
    fn trace(&self) -> Trace {
        viewer::rrd::read_trace(self.dir.join("trace.rrd"))
            .unwrap_or_else(|e| panic!("trace.rrd unreadable: {e:#}"))
    }
}

/// `rig run <args> --out <tmp>/<tag> --instance <id> --quiet`.
fn run_rig(tmp: &Path, tag: &str, inst: &Instance, args: &[&str]) -> Run {
    let dir = tmp.join(tag);
    let t0 = Instant::now();
    let out = rig()
        .arg("run")
        .args(args)
        .args([
            "--out",
            dir.to_str().unwrap(),
            "--instance",
            inst.as_str(),
            "--quiet",
        ])
        .output()
        .expect("spawn rig");
    let run = Run {
        code: out.status.code().unwrap_or(-1),
        stderr: String::from_utf8_lossy(&out.stderr).into_owned(),
        dir,
    };
    eprintln!(
        "[{tag}] rig run {} -> exit {} in {:.2} s",
        args.join(" "),
        run.code,
        t0.elapsed().as_secs_f64()
    );
    run
}

fn faults_of<'a>(s: &'a Summary, process: &str, kind: &str) -> Vec<&'a Fault> {
    s.faults
        .iter()
        .filter(|f| f.process == process && f.kind == kind)
        .collect()
}

fn fault<'a>(s: &'a Summary, process: &str, kind: &str) -> &'a Fault {
    faults_of(s, process, kind)
        .into_iter()
        .next()
        .unwrap_or_else(|| {
            panic!(
                "no {{process: {process}, kind: {kind}}} fault in {:#?}",
                s.faults
            )
        })
}

/// `(sim time [s], values)` of a series.
fn series(t: &Trace, entity: &str, name: &str) -> (Vec<f64>, Vec<f64>) {
    let (time, v) = t
        .series(entity, name)
        .unwrap_or_else(|| panic!("no series {entity} {name}"));
    (
        time.iter().map(|&ns| ns as f64 * 1e-9).collect(),
        v.to_vec(),
    )
}

/// Values of a series by tick (lockstep: exactly one row per tick).
fn by_tick(t: &Trace, entity: &str, name: &str) -> BTreeMap<i64, f64> {
    let e = t
        .entity(entity)
        .unwrap_or_else(|| panic!("no entity {entity}"));
    let i = e
        .index_of(name)
        .unwrap_or_else(|| panic!("no series {entity} {name}"));
    let mut m = BTreeMap::new();
    for (k, v) in e.tick.iter().zip(&e.values[i]) {
        assert!(
            m.insert(*k, *v).is_none(),
            "{entity} {name}: tick {k} logged twice"
        );
    }
    m
}

fn last_time(t: &Trace, entity: &str) -> f64 {
    t.entity(entity)
        .and_then(|e| e.sim_time_ns.last())
        .map_or(0.0, |&ns| ns as f64 * 1e-9)
}

// ---------------------------------------------------------------------------
// 1. A killed controller: fail-safe, and the run completes
// ---------------------------------------------------------------------------

const KILL_AT_S: f64 = 6.05;

/// Checks common to both kill runs; returns (kill time, fail-safe time) [s].
fn check_failsafe_after_kill(run: &Run) -> (f64, f64) {
    assert_eq!(run.code, 0, "stderr: {}", run.stderr);
    let s = run.summary();
    assert_eq!(s.outcome, "completed", "{:#?}", s.faults);
    let kill_t = fault(&s, "controller", "killed").t_s;
    // Every fail-safe episode is a fault; on a loaded machine a stalled
    // controller may cause short ones before the kill. The one that counts
    // is the first at or after the kill.
    let episodes = faults_of(&s, "actuator", "failsafe");
    let before = episodes.iter().filter(|f| f.t_s < kill_t).count();
    let fs_t = episodes
        .iter()
        .map(|f| f.t_s)
        .find(|&t| t >= kill_t)
        .unwrap_or_else(|| panic!("no fail-safe after the kill: {:#?}", s.faults));
    // The rig injects the kill on its 10 ms watch loop once the plant's sim
    // time passes 6.05 s.
    assert!(
        (KILL_AT_S..=KILL_AT_S + 0.025).contains(&kill_t),
        "kill injected at {kill_t} s"
    );
    // The watchdog fires after the death, and within its timeout of the
    // kill (+1 tick; the trace's clock is the plant's sim time, which runs at
    // most as fast as the wall clock, slower when the plant misses cycles).
    assert!(fs_t > KILL_AT_S, "failsafe at {fs_t} s");
    assert!(
        fs_t <= kill_t + WATCHDOG_S + 0.005,
        "failsafe at {fs_t} s: too late (kill at {kill_t}, watchdog {WATCHDOG_S})"
    );
    assert!(
        fs_t <= KILL_AT_S + WATCHDOG_S + 0.030,
        "failsafe at {fs_t} s"
    );

    let t = run.trace();
    let (_, force) = series(&t, "/actuator", "clamp_force");
    let (_, failsafe) = series(&t, "/actuator", "failsafe");
    // The actuator runs on its own tick; the summary puts its fail-safe on
    // the plant's clock: the plant tick its row answered (consumption map).
    let (_, answered) = series(&t, "/bus/actuator", "sensors_used_tick");
    let ftime: Vec<f64> = answered.iter().map(|k| k * 1e-3).collect();
    let time = ftime.clone();
    // The trace covers the whole 10 s run, and the kill did not stop the logger.
    assert!(
        last_time(&t, "/vehicle") >= 9.99,
        "/vehicle ends at {} s",
        last_time(&t, "/vehicle")
    );
    assert!(
        last_time(&t, "/actuator") >= 9.99,
        "/actuator ends at {} s",
        last_time(&t, "/actuator")
    );
    assert_eq!(s.trace.samples, 10_000, "{:?}", s.trace);
    // The trace flags the fail-safe at the time the summary reports.
    let k = ftime.iter().position(|&x| x >= kill_t).unwrap();
    let first_fs = ftime[k + failsafe[k..]
        .iter()
        .position(|&v| v > 0.5)
        .expect("failsafe flagged in the trace")];
    assert!(
        (first_fs - fs_t).abs() < 1e-9,
        "trace {first_fs} vs summary {fs_t}"
    );
    if failsafe[k] > 0.5 {
        panic!("already in fail-safe at the kill (a controller stall): nothing to show");
    }
    // At the kill the controller was holding the clutch open (the tip-in
    // transient), so the fail-safe has real work to do...
    let at_kill = force[time.iter().position(|&x| x >= kill_t).unwrap()];
    assert!(
        at_kill < 0.9 * N0,
        "clamp force at the kill {at_kill} N: nothing to show"
    );
    // ...and it reaches full engagement within watchdog + one stroke.
    let i98 = (0..time.len())
        .find(|&i| time[i] > kill_t && force[i] >= 0.98 * N0)
        .expect("clamp force never reached 98 % of N_0");
    let dt = time[i98] - kill_t;
    eprintln!(
        "kill at {kill_t:.3} s, failsafe at {fs_t:.3} s (+{:.3} s), clamp force {at_kill:.0} N at the kill -> 98 % of N_0 after {dt:.3} s; {before} fail-safe episode(s) before the kill",
        fs_t - kill_t
    );
    assert!(
        dt <= WATCHDOG_S + STROKE_S + 0.005,
        "98 % of N_0 only {dt:.3} s after the kill"
    );
    (kill_t, fs_t)
}

#[test]
fn killed_controller_fails_safe_and_run_completes() {
    let _g = rig_lock();
    let tmp = tempfile::tempdir().unwrap();
    let inst = Instance::tagged("kill");
    let run = run_rig(
        tmp.path(),
        "kill",
        &inst,
        &["tip-in", "--kill", "controller@6.05"],
    );
    let (kill_t, _) = check_failsafe_after_kill(&run);
    let s = run.summary();
    assert!(faults_of(&s, "controller", "restarted").is_empty());
    // Nobody else died; the plant and actuator kept running to the end.
    for f in &s.faults {
        assert!(
            f.process == "controller" || (f.process == "actuator" && f.kind == "failsafe"),
            "unexpected fault {f:?}"
        );
    }
    let tm = s.timing.as_ref().expect("timing");
    assert_eq!(tm.plant.as_ref().unwrap().cycles, 10_000);
    assert!(tm.actuator.is_some());
    // Without a controller the actuator stays in fail-safe, fully engaged.
    let t = run.trace();
    let (_, force) = series(&t, "/actuator", "clamp_force");
    let (_, failsafe) = series(&t, "/actuator", "failsafe");
    // On the plant's clock, like kill_t (see check_failsafe_after_kill).
    let (_, answered) = series(&t, "/bus/actuator", "sensors_used_tick");
    let time: Vec<f64> = answered.iter().map(|k| k * 1e-3).collect();
    let i = (0..time.len())
        .find(|&i| time[i] > kill_t && force[i] >= 0.98 * N0)
        .unwrap();
    assert!(
        force[i..].iter().all(|&f| f >= 0.98 * N0),
        "clamp force dropped again after the fail-safe"
    );
    assert_eq!(
        *failsafe.last().unwrap(),
        1.0,
        "fail-safe must hold while the controller is dead"
    );
    // No controller output after the kill.
    let last_cmd = last_time(&t, "/command");
    assert!(
        last_cmd <= kill_t + 0.011,
        "commands logged until {last_cmd} s, after the kill at {kill_t}"
    );
}

#[test]
fn killed_controller_restarted_reattaches_and_actuator_leaves_failsafe() {
    let _g = rig_lock();
    let tmp = tempfile::tempdir().unwrap();
    let inst = Instance::tagged("restart");
    let run = run_rig(
        tmp.path(),
        "restart",
        &inst,
        &[
            "tip-in",
            "--kill",
            "controller@6.05",
            "--restart-after",
            "0.5",
        ],
    );
    let (kill_t, fs_t) = check_failsafe_after_kill(&run);
    let s = run.summary();
    let restart_t = fault(&s, "controller", "restarted").t_s;
    assert!(
        restart_t >= kill_t + 0.45 && restart_t <= kill_t + 0.7,
        "restarted at {restart_t} s (kill at {kill_t})"
    );
    // The restarted controller re-attached: commands again, after the restart.
    let t = run.trace();
    let (ctime, _) = series(&t, "/command", "clamp_force_cmd");
    let resumed = ctime
        .iter()
        .copied()
        .find(|&x| x > kill_t + 0.011)
        .expect("no command after the restart");
    assert!(
        resumed >= restart_t - 0.01,
        "a command at {resumed} s, before the restart at {restart_t}"
    );
    assert!(
        *ctime.last().unwrap() >= 9.9,
        "commands stop at {} s",
        ctime.last().unwrap()
    );
    // ...and the actuator left the fail-safe: the flag goes back to 0. (On a
    // loaded machine the restarted controller, an ordinary process, can
    // stall for longer than the 30 ms watchdog; the actuator then rightly
    // fails safe again for a moment. It must be the exception.)
    let (_, failsafe) = series(&t, "/actuator", "failsafe");
    // On the plant's clock, as the summary's fault times (see above).
    let (_, answered) = series(&t, "/bus/actuator", "sensors_used_tick");
    let ftime: Vec<f64> = answered.iter().map(|k| k * 1e-3).collect();
    let on = (0..failsafe.len())
        .find(|&i| ftime[i] >= fs_t && failsafe[i] > 0.5)
        .unwrap();
    let off = (on..failsafe.len())
        .find(|&i| failsafe[i] < 0.5)
        .expect("actuator never left the fail-safe");
    assert!(
        ftime[off] >= restart_t - 0.01,
        "left fail-safe at {} s, before the restart",
        ftime[off]
    );
    assert!(
        ftime[off] <= restart_t + 0.5,
        "left fail-safe only at {} s (restart {restart_t})",
        ftime[off]
    );
    let after = &failsafe[off..];
    let again = after.iter().filter(|&&v| v > 0.5).count();
    let episodes = after
        .windows(2)
        .filter(|w| w[0] < 0.5 && w[1] > 0.5)
        .count();
    assert!(
        again * 10 <= after.len(),
        "in fail-safe for {again} of {} ticks after the restart",
        after.len()
    );
    eprintln!("after the restart: fail-safe again in {episodes} short episode(s), {again} of {} ticks (controller stalls)", after.len());
    let ctl = s
        .timing
        .as_ref()
        .unwrap()
        .controller
        .as_ref()
        .expect("controller timing of the restarted process");
    assert!(
        ctl.cycles >= 300,
        "restarted controller ran {} cycles",
        ctl.cycles
    );
    eprintln!("failsafe {fs_t:.3} s, restart {restart_t:.3} s, commands resume {resumed:.3} s, failsafe off {:.3} s", ftime[off]);
}

// ---------------------------------------------------------------------------
// 2. The rig and all its children SIGKILLed, then a re-run on the same instance
// ---------------------------------------------------------------------------

/// Live (not zombie) processes of a process group, from /proc/*/stat.
fn group_members(pgid: i32) -> Vec<(i32, String)> {
    let mut v = vec![];
    for e in std::fs::read_dir("/proc").unwrap().flatten() {
        let Ok(pid) = e.file_name().to_string_lossy().parse::<i32>() else {
            continue;
        };
        let Ok(stat) = std::fs::read_to_string(e.path().join("stat")) else {
            continue;
        };
        // pid (comm) state ppid pgrp ...; comm may contain spaces.
        let Some(close) = stat.rfind(')') else {
            continue;
        };
        let comm = stat[stat.find('(').unwrap() + 1..close].to_string();
        let rest: Vec<&str> = stat[close + 1..].split_whitespace().collect();
        if rest.len() > 2 && rest[2].parse::<i32>() == Ok(pgid) && rest[0] != "Z" && rest[0] != "X"
        {
            v.push((pid, comm));
        }
    }
    v
}

#[test]
fn kill_everything_then_rerun_same_instance() {
    use std::os::unix::process::CommandExt;
    let _g = rig_lock();
    let tmp = tempfile::tempdir().unwrap();
    let inst = Instance::tagged("stale");
    let first = tmp.path().join("killed");
    let mut child = rig()
        .args([
            "run",
            "tip-in",
            "--out",
            first.to_str().unwrap(),
            "--instance",
            inst.as_str(),
            "--quiet",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .process_group(0)
        .spawn()
        .unwrap();
    let pgid = child.id() as i32;
    std::thread::sleep(Duration::from_secs(3));
    let members = group_members(pgid);
    let names: Vec<&str> = members.iter().map(|(_, c)| c.as_str()).collect();
    for p in [
        "rig",
        "plant-rt",
        "actuator-model",
        "controller-rt",
        "viewer",
    ] {
        assert!(names.contains(&p), "{p} not running after 3 s: {members:?}");
    }
    // SAFETY: kill takes only ids; the group is the rig's, started above.
    assert_eq!(unsafe { libc::kill(-pgid, libc::SIGKILL) }, 0);
    let _ = child.wait();
    let t0 = Instant::now();
    while !group_members(pgid).is_empty() {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "processes survived SIGKILL: {:?}",
            group_members(pgid)
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    // The killed run left its shared memory behind.
    let stale: Vec<String> = inst
        .shm_files()
        .into_iter()
        .filter(|f| !f.ends_with("global_mgmt"))
        .collect();
    assert!(!stale.is_empty(), "nothing stale left to clean up?");
    assert!(!first.join("summary.json").exists());
    // ...and its trace is readable up to the kill.
    let t = viewer::rrd::read_trace(first.join("trace.rrd")).expect("trace of the killed run");
    assert!(
        last_time(&t, "/vehicle") > 1.0,
        "killed trace ends at {}",
        last_time(&t, "/vehicle")
    );

    let run = run_rig(
        tmp.path(),
        "rerun",
        &inst,
        &[
            "tip-in",
            "--mode",
            "lockstep",
            "--set",
            "drive.duration_s=3",
        ],
    );
    assert_eq!(run.code, 0, "stderr: {}", run.stderr);
    let s = run.summary();
    assert_eq!(s.outcome, "completed");
    assert_eq!(s.trace.samples, 3000);
    assert_eq!(s.trace.dropped, 0);
    assert!(s.faults.iter().all(|f| f.kind != "died"), "{:#?}", s.faults);
    let left = inst.shm_files();
    let still: Vec<&String> = stale.iter().filter(|f| left.contains(f)).collect();
    assert!(
        still.is_empty(),
        "stale shared memory not cleaned up: {still:?}"
    );
    eprintln!("{} stale shm files after the kill; all removed by the re-run; {} files left (global management)", stale.len(), left.len());
}

// ---------------------------------------------------------------------------
// 3. Overrun policies on a slowed plant cycle
// ---------------------------------------------------------------------------

const SLOW: [&str; 6] = [
    "--set",
    "drive.duration_s=3",
    "--set",
    "timing.slow_cycle=1500",
    "--set",
    "timing.slow_cycle_us=5000",
];

/// One realtime run with the plant's cycle 1500 slowed by 5 ms and `policy`
/// as the *plant's* overrun policy. The actuator and the ECU keep the default
/// `ignore`, so only the injected cycle can decide: no retry is needed when a
/// busy machine starves another process.
fn overrun_run(tmp: &Path, tag: &str, policy: &str, extra: &[&str]) -> Run {
    let pol = format!("timing.plant.overrun={policy}");
    let mut args = vec!["tip-in"];
    args.extend_from_slice(&SLOW);
    args.extend_from_slice(&["--set", "timing.overrun=ignore", "--set", &pol]);
    args.extend_from_slice(extra);
    let inst = Instance::tagged(tag);
    run_rig(tmp, tag, &inst, &args)
}

#[test]
fn overrun_policy_halt_fires_on_a_slowed_cycle() {
    let _g = rig_lock();
    let tmp = tempfile::tempdir().unwrap();

    // halt: the grace period covers the first 1500 cycles, so the slowed
    // cycle (plant tick 1500) is the first one the policy judges, and it halts.
    let run = overrun_run(
        tmp.path(),
        "halt",
        "halt",
        &["--set", "timing.grace_cycles=1500"],
    );
    assert_eq!(run.code, 1, "stderr: {}", run.stderr);
    let s = run.summary();
    assert_eq!(s.outcome, "halted", "{:#?}", s.faults);
    let f = fault(&s, "plant", "overrun-halt");
    eprintln!("halt fault: {f:?}");
    assert!(
        f.detail.contains("halt") && f.detail.contains("cycle"),
        "detail: {}",
        f.detail
    );
    assert!(
        f.detail.contains("(tick 1500)"),
        "detail should name the slowed cycle (tick 1500): {}",
        f.detail
    );
    let cycle: u64 = f
        .detail
        .split("cycle ")
        .nth(1)
        .and_then(|r| r.split(|c: char| !c.is_ascii_digit()).next())
        .and_then(|n| n.parse().ok())
        .unwrap_or_else(|| panic!("no cycle number in {}", f.detail));
    assert!(cycle >= 1500, "cycle {cycle}");
    assert!((1.49..1.6).contains(&f.t_s), "halt noticed at {} s", f.t_s);
    let plant = s.timing.as_ref().unwrap().plant.expect("plant timing");
    assert!(plant.deadline_misses >= 4, "{plant:?}");
    // The trace and summary are still written and readable.
    let t = run.trace();
    let ticks = by_tick(&t, "/vehicle", "vehicle_accel");
    assert_eq!(ticks.keys().next(), Some(&0));
    assert_eq!(
        *ticks.keys().last().unwrap(),
        1500,
        "trace should end with the slowed tick"
    );
    assert_eq!(s.trace.samples, 1501);
    assert!(last_time(&t, "/actuator") >= 1.49);

    // tolerate 50: 5 ms over = about 5 missed deadlines in a row, far below
    // 50 (room for the machine's own stalls of the plant): no halt.
    let run = overrun_run(tmp.path(), "tol", "tolerate 50", &[]);
    assert_eq!(
        run.code,
        0,
        "stderr: {}; faults: {:?}",
        run.stderr,
        std::fs::read_to_string(run.dir.join("summary.json"))
            .ok()
            .and_then(|t| serde_json::from_str::<Summary>(&t).ok())
            .map(|s| s.faults)
    );
    let s = run.summary();
    assert_eq!(s.outcome, "completed", "{:#?}", s.faults);
    assert!(s.faults.is_empty(), "{:#?}", s.faults);
    let plant = s.timing.as_ref().unwrap().plant.expect("plant timing");
    assert!(
        plant.max_consecutive_misses >= 4 && plant.max_consecutive_misses <= 50,
        "{plant:?}"
    );
    assert_eq!(s.trace.samples, 3000);
    eprintln!(
        "tolerate 50: plant misses {} (longest run {})",
        plant.deadline_misses, plant.max_consecutive_misses
    );

    // ignore: counted, never halts; the overrun is marked in the trace.
    let run = overrun_run(tmp.path(), "ign", "ignore", &[]);
    assert_eq!(run.code, 0, "stderr: {}", run.stderr);
    let s = run.summary();
    assert_eq!(s.outcome, "completed");
    assert!(s.faults.is_empty(), "{:#?}", s.faults);
    let plant = s.timing.as_ref().unwrap().plant.expect("plant timing");
    assert!(plant.deadline_misses >= 4, "{plant:?}");
    assert!(plant.max_consecutive_misses >= 4, "{plant:?}");
    assert_eq!(plant.cycles, 3000);
    let t = run.trace();
    let marks = t.entity("/timing/overruns/plant").expect("overrun marks");
    assert!(
        marks.tick.iter().any(|&k| (1500..=1502).contains(&k)),
        "slowed cycle not marked: {:?}",
        marks.tick
    );
    eprintln!(
        "ignore: plant misses {} (longest run {}), marks at ticks {:?}",
        plant.deadline_misses, plant.max_consecutive_misses, marks.tick
    );
}

// ---------------------------------------------------------------------------
// 4. Link delay in lockstep: an exact shift; jitter with a seed: repeatable
// ---------------------------------------------------------------------------

fn lockstep(tmp: &Path, tag: &str, sets: &[&str], extra: &[&str]) -> Trace {
    let inst = Instance::tagged(tag);
    let mut args = vec![
        "tip-in",
        "--mode",
        "lockstep",
        "--set",
        "drive.duration_s=7",
    ];
    for s in sets {
        args.extend_from_slice(&["--set", s]);
    }
    args.extend_from_slice(extra);
    let run = run_rig(tmp, tag, &inst, &args);
    assert_eq!(run.code, 0, "stderr: {}", run.stderr);
    let s = run.summary();
    assert_eq!(s.outcome, "completed");
    assert!(s.faults.iter().all(|f| f.kind != "died"), "{:#?}", s.faults);
    assert_eq!((s.trace.samples, s.trace.dropped), (7000, 0));
    run.trace()
}

fn cmd_series(t: &Trace) -> Vec<f64> {
    let m = by_tick(t, "/actuator", "clamp_force_cmd");
    assert_eq!(
        m.keys().copied().collect::<Vec<_>>(),
        (0..7000).collect::<Vec<_>>(),
        "one actuator row per tick"
    );
    m.into_values().collect()
}

/// Every recorded signal except timing, bit for bit.
#[allow(clippy::type_complexity)] // a test helper's one-off map
fn signals(t: &Trace) -> BTreeMap<String, (Vec<i64>, Vec<i64>, Vec<Vec<u64>>)> {
    t.entities
        .iter()
        // Timing and the bus bookkeeping (own clocks) are not signals.
        .filter(|(p, _)| !p.starts_with("/timing") && !p.starts_with("/bus"))
        .map(|(p, e)| {
            (
                p.clone(),
                (
                    e.sim_time_ns.clone(),
                    e.tick.clone(),
                    e.values
                        .iter()
                        .map(|c| c.iter().map(|v| v.to_bits()).collect())
                        .collect(),
                ),
            )
        })
        .collect()
}

#[test]
#[allow(clippy::needless_range_loop)] // parallel arrays indexed by tick
fn delay_shifts_actuator_trace_by_exactly_d_ticks() {
    let _g = rig_lock();
    let tmp = tempfile::tempdir().unwrap();
    const D: usize = 7;

    // (a) Open loop, whole run: the pulse controller with the plant's road
    // load switched off and a fixed 2.5 s transient commands a pure function
    // of time and the driver's demand, so a 7 ms transport delay must shift
    // the actuator's command by exactly 7 ticks over the whole 7 s.
    let open = [
        "model.resistance=off",
        "drive.initial_speed_mps=10",
        "controller.min_active_s=2.5",
    ];
    let ctl = ["--controller", "pulse"];
    let with = |d: &str| -> Vec<String> {
        open.iter()
            .map(|s| s.to_string())
            .chain([format!("links.controller_actuator.delay_ms={d}")])
            .collect()
    };
    let a0 = with("0");
    let a7 = with("7");
    let u = cmd_series(&lockstep(
        tmp.path(),
        "ol0",
        &a0.iter().map(String::as_str).collect::<Vec<_>>(),
        &ctl,
    ));
    let d = cmd_series(&lockstep(
        tmp.path(),
        "ol7",
        &a7.iter().map(String::as_str).collect::<Vec<_>>(),
        &ctl,
    ));
    let distinct: std::collections::BTreeSet<u64> = u.iter().map(|v| v.to_bits()).collect();
    assert!(
        distinct.len() >= 20,
        "the command barely moves ({} values): nothing to compare",
        distinct.len()
    );
    for k in 0..D {
        assert_eq!(
            d[k].to_bits(),
            u[0].to_bits(),
            "tick {k}: before the first delayed command arrives the actuator holds N_0"
        );
    }
    for k in 0..u.len() - D {
        assert_eq!(
            d[k + D].to_bits(),
            u[k].to_bits(),
            "tick {k}: delayed[{}] = {} but undelayed[{k}] = {}",
            k + D,
            d[k + D],
            u[k]
        );
    }
    let first_move = u.iter().position(|&v| v != u[0]).unwrap();
    eprintln!("open loop: {} distinct commands, first change at tick {first_move} (delayed: {}), shift exact over {} ticks", distinct.len(),
        d.iter().position(|&v| v != d[0]).unwrap(), u.len() - D);
    assert_eq!(d.iter().position(|&v| v != d[0]).unwrap(), first_move + D);

    // (b) Closed loop (default gain-scheduled controller): the shift is
    // exact for every command issued before the delay can have fed back
    // through the plant: up to the controller sample after the first
    // changed command took effect.
    let u = cmd_series(&lockstep(
        tmp.path(),
        "cl0",
        &["links.controller_actuator.delay_ms=0"],
        &[],
    ));
    let d = cmd_series(&lockstep(
        tmp.path(),
        "cl7",
        &["links.controller_actuator.delay_ms=7"],
        &[],
    ));
    let k_div = u
        .iter()
        .position(|&v| v != u[0])
        .expect("the controller never acted");
    let horizon = (k_div / 10 + 1) * 10;
    for k in 0..D {
        assert_eq!(d[k].to_bits(), u[0].to_bits());
    }
    for k in 0..=horizon {
        assert_eq!(d[k + D].to_bits(), u[k].to_bits(), "tick {k}");
    }
    assert_ne!(u[k_div], u[k_div - 1]);
    eprintln!("closed loop: first command change at tick {k_div} ({} -> {} N), exact shift up to tick {horizon}", u[k_div - 1], u[k_div]);

    // (c) Jitter with a seed: two runs are identical, signal for signal; the
    // jitter does change the run, and another seed gives another run.
    let jit = |seed: &str| -> Vec<String> {
        vec![
            "links.controller_actuator.delay_ms=2".into(),
            "links.controller_actuator.jitter_ms=6".into(),
            "links.controller_actuator.jitter_dist=exponential".into(),
            format!("links.controller_actuator.seed={seed}"),
            "links.sensors_controller.jitter_ms=3".into(),
            format!("links.sensors_controller.seed={seed}"),
        ]
    };
    let s42 = jit("42");
    let s42: Vec<&str> = s42.iter().map(String::as_str).collect();
    let s43 = jit("43");
    let s43: Vec<&str> = s43.iter().map(String::as_str).collect();
    let j1 = lockstep(tmp.path(), "j1", &s42, &[]);
    let j2 = lockstep(tmp.path(), "j2", &s42, &[]);
    let j3 = lockstep(tmp.path(), "j3", &s43, &[]);
    let (a, b) = (signals(&j1), signals(&j2));
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    assert!(
        a.contains_key("/actuator") && a.contains_key("/vehicle") && a.contains_key("/controller")
    );
    for (k, v) in &a {
        assert!(
            v == &b[k],
            "{k} differs between two runs with the same seed"
        );
    }
    let cj = cmd_series(&j1);
    assert!(
        cj.iter().zip(&u).any(|(x, y)| x != y),
        "jitter had no effect"
    );
    assert!(
        cmd_series(&j3) != cj,
        "seed 43 gives the same run as seed 42"
    );
    eprintln!(
        "jitter: {} entities identical over two runs with seed 42; seed 43 differs",
        a.len()
    );
}

// ---------------------------------------------------------------------------
// 5. Dropping every command: the watchdog
// ---------------------------------------------------------------------------

#[test]
fn dropping_every_command_triggers_the_watchdog() {
    let _g = rig_lock();
    let tmp = tempfile::tempdir().unwrap();
    let t = lockstep(
        tmp.path(),
        "drop",
        &["links.controller_actuator.drop_prob=1"],
        &[],
    );
    let s: Summary = serde_json::from_str(
        &std::fs::read_to_string(tmp.path().join("drop/summary.json")).unwrap(),
    )
    .unwrap();
    let f = fault(&s, "actuator", "failsafe");
    // Never commanded: fail-safe one watchdog timeout after the start.
    assert!(
        f.t_s > WATCHDOG_S - 1e-9 && f.t_s <= WATCHDOG_S + 0.002,
        "failsafe at {} s",
        f.t_s
    );
    let (time, failsafe) = series(&t, "/actuator", "failsafe");
    let on = failsafe.iter().position(|&v| v > 0.5).unwrap();
    assert!(
        failsafe[on..].iter().all(|&v| v > 0.5),
        "left the fail-safe without any command"
    );
    assert!((time[on] - f.t_s).abs() < 1e-9);
    // The controller's tip-in release never reaches the clutch: fully engaged throughout.
    let (_, force) = series(&t, "/actuator", "clamp_force");
    assert!(
        force.iter().all(|&x| x >= 0.98 * N0),
        "min clamp force {}",
        force.iter().cloned().fold(f64::INFINITY, f64::min)
    );
    let (_, ctl_cmd) = series(&t, "/controller", "clamp_force_cmd");
    assert!(
        ctl_cmd.iter().any(|&x| x < 0.5 * N0),
        "the controller did try to open the clutch"
    );
    eprintln!(
        "drop_prob=1: failsafe at {} s, clamp force held at N_0",
        f.t_s
    );
}

/// A clean lockstep run records no deaths, even under `--on-death halt`:
/// actuator and controller end on the plant's stop event after its last tick.
#[test]
fn lockstep_run_ends_without_spurious_deaths() {
    let _g = rig_lock();
    let tmp = tempfile::tempdir().unwrap();
    for i in 0..3 {
        let inst = Instance::tagged(&format!("clean{i}"));
        let run = run_rig(
            tmp.path(),
            &format!("clean{i}"),
            &inst,
            &[
                "tip-in",
                "--mode",
                "lockstep",
                "--on-death",
                "halt",
                "--set",
                "drive.duration_s=2",
            ],
        );
        let s = run.summary();
        assert!(s.faults.is_empty(), "run {i}: {:#?}", s.faults);
        assert_eq!(s.outcome, "completed");
        assert_eq!(run.code, 0, "stderr: {}", run.stderr);
    }
}

/// The plant dying mid-run ends it: noticed, named with how it died, the run
/// fails (exit 1), and the summary and trace are still written.
#[test]
fn killed_plant_is_reported_and_fails_the_run() {
    let _g = rig_lock();
    let tmp = tempfile::tempdir().unwrap();
    let inst = Instance::tagged("kplant");
    let run = run_rig(
        tmp.path(),
        "kplant",
        &inst,
        &[
            "tip-in",
            "--set",
            "drive.duration_s=4",
            "--kill",
            "plant@1.5",
        ],
    );
    assert_eq!(run.code, 1, "stderr: {}", run.stderr);
    let s = run.summary();
    assert_eq!(s.outcome, "failed", "{:#?}", s.faults);
    let kill = fault(&s, "plant", "killed");
    let died = fault(&s, "plant", "died");
    assert!(died.detail.contains("SIGKILL"), "{died:?}");
    // Noticed within 100 ms (in sim time, which runs at most as fast as the wall clock).
    assert!(
        died.t_s - kill.t_s <= 0.1,
        "kill {} died {}",
        kill.t_s,
        died.t_s
    );
    let t = run.trace();
    assert!(
        (1.45..=1.7).contains(&last_time(&t, "/vehicle")),
        "trace ends at {}",
        last_time(&t, "/vehicle")
    );
}

// ---------------------------------------------------------------------------
// 6. Bad input: exit 2, one line naming the field, never a panic
// ---------------------------------------------------------------------------

#[test]
fn bad_inputs_exit_2_with_a_message_naming_the_field() {
    let tmp = tempfile::tempdir().unwrap();
    let p = |name: &str| tmp.path().join(name).to_str().unwrap().to_string();
    std::fs::write(p("syntax.toml"), "name = \"x\"\n[drive\ngear = 2\n").unwrap();
    let tip_in = rig_run::spec::BUILTIN[0].1;
    std::fs::write(p("extra-key.toml"), format!("colour = \"red\"\n{tip_in}")).unwrap();
    std::fs::write(
        p("gear-type.toml"),
        tip_in.replace("gear = 2", "gear = \"second\""),
    )
    .unwrap();
    std::fs::write(p("not-rrd.rrd"), "this is a text file, not a recording\n").unwrap();
    std::fs::write(p("short.rrd"), b"hello\0\xff").unwrap();
    std::fs::write(p("empty.rrd"), b"").unwrap();
    let out = p("out");
    let inst = Instance::tagged("bad");
    let id = inst.as_str();

    let run = |extra: &[&str]| -> Vec<String> {
        ["run", "tip-in", "--mode", "inprocess", "--out", &out]
            .iter()
            .chain(extra)
            .map(|s| s.to_string())
            .collect()
    };
    let set = |kv: &str| run(&["--set", kv]);
    let ipc = |extra: &[&str]| -> Vec<String> {
        [
            "run",
            "tip-in",
            "--mode",
            "lockstep",
            "--out",
            &out,
            "--instance",
            id,
        ]
        .iter()
        .chain(extra)
        .map(|s| s.to_string())
        .collect()
    };
    let args = |a: &[&str]| -> Vec<String> { a.iter().map(|s| s.to_string()).collect() };

    let cases: Vec<(&str, Vec<String>, String)> = vec![
        (
            "unknown scenario",
            args(&[
                "run",
                "no-such-scenario",
                "--mode",
                "inprocess",
                "--out",
                &out,
            ]),
            "no-such-scenario".into(),
        ),
        (
            "missing file",
            args(&[
                "run",
                &p("missing.toml"),
                "--mode",
                "inprocess",
                "--out",
                &out,
            ]),
            "missing.toml".into(),
        ),
        (
            "TOML syntax error",
            args(&[
                "run",
                &p("syntax.toml"),
                "--mode",
                "inprocess",
                "--out",
                &out,
            ]),
            "syntax.toml".into(),
        ),
        (
            "unknown key in a file",
            args(&[
                "run",
                &p("extra-key.toml"),
                "--mode",
                "inprocess",
                "--out",
                &out,
            ]),
            "colour".into(),
        ),
        (
            "wrong type in a file",
            args(&[
                "run",
                &p("gear-type.toml"),
                "--mode",
                "inprocess",
                "--out",
                &out,
            ]),
            "drive.gear".into(),
        ),
        ("unknown top-level key", set("bogus=1"), "bogus".into()),
        (
            "negative mass",
            set("vehicle.mass_kg=-1"),
            "params.vehicle.mass_kg".into(),
        ),
        ("zero step", set("sim.step_s=0"), "params.sim.step_s".into()),
        (
            "step >= tick",
            set("sim.step_s=0.002"),
            "params.sim.step_s".into(),
        ),
        ("gear 9", set("drive.gear=9"), "drive.gear".into()),
        (
            "unknown controller",
            run(&["--controller", "pid"]),
            "controller.name".into(),
        ),
        (
            "bad --mode",
            args(&["run", "tip-in", "--mode", "warp", "--out", &out]),
            "--mode".into(),
        ),
        (
            "--set without =",
            set("vehicle.mass_kg"),
            "vehicle.mass_kg".into(),
        ),
        (
            "drop_prob 2",
            set("links.controller_actuator.drop_prob=2"),
            "links.controller_actuator.drop_prob".into(),
        ),
        (
            "negative delay",
            set("links.controller_actuator.delay_ms=-1"),
            "links.controller_actuator.delay_ms".into(),
        ),
        (
            "bad jitter_dist",
            set("links.controller_actuator.jitter_dist=gauss"),
            "links.controller_actuator.jitter_dist".into(),
        ),
        (
            "unknown link",
            set("links.bogus_link.delay_ms=1"),
            "bogus_link".into(),
        ),
        (
            "delay longer than the link holds",
            set("links.controller_actuator.delay_ms=100"),
            "links.controller_actuator.delay_ms".into(),
        ),
        (
            "jitter longer than the link holds",
            set("links.sensors_controller.jitter_ms=500"),
            "links.sensors_controller.jitter_ms".into(),
        ),
        (
            "bad overrun policy",
            set("timing.overrun=sometimes"),
            "timing.overrun".into(),
        ),
        (
            "bad tolerate count",
            set("timing.overrun=\"tolerate -3\""),
            "timing.overrun".into(),
        ),
        (
            "rt_priority 150",
            set("timing.rt_priority=150"),
            "timing.rt_priority".into(),
        ),
        (
            "negative gain",
            set("controller.gain=-5"),
            "controller.gain".into(),
        ),
        (
            "zero stroke time",
            set("actuator.stroke_time_s=0"),
            "actuator.stroke_time_s".into(),
        ),
        (
            "zero duration",
            set("drive.duration_s=0"),
            "drive.duration_s".into(),
        ),
        (
            "negative initial speed",
            set("drive.initial_speed_mps=-3"),
            "drive.initial_speed_mps".into(),
        ),
        (
            "torque profile going back in time",
            set("drive.engine_torque=[[6.0, 10.0], [5.0, 90.0]]"),
            "drive.engine_torque".into(),
        ),
        (
            "--kill without @",
            ipc(&["--kill", "controller"]),
            "--kill".into(),
        ),
        (
            "--kill unknown process",
            ipc(&["--kill", "boss@1"]),
            "--kill".into(),
        ),
        (
            "--kill negative time",
            ipc(&["--kill", "controller@-1"]),
            "--kill".into(),
        ),
        (
            "bad --on-death",
            ipc(&["--on-death", "panic"]),
            "--on-death".into(),
        ),
        (
            "negative --restart-after",
            ipc(&["--kill", "controller@1", "--restart-after", "-1"]),
            "--restart-after".into(),
        ),
        (
            "bad --instance",
            args(&[
                "run",
                "tip-in",
                "--mode",
                "lockstep",
                "--out",
                &out,
                "--instance",
                "no spaces!",
            ]),
            "--instance".into(),
        ),
        (
            "sweep FROM > TO",
            args(&[
                "sweep",
                "tip-in",
                "--controller",
                "linear",
                "--param",
                "controller.gain=5:1:1",
                "--out",
                &out,
            ]),
            "--param".into(),
        ),
        (
            "sweep not a number",
            args(&[
                "sweep",
                "tip-in",
                "--controller",
                "linear",
                "--param",
                "controller.gain=a:b:c",
                "--out",
                &out,
            ]),
            "--param".into(),
        ),
        (
            "compare unknown controller",
            args(&[
                "compare",
                "tip-in",
                "--controllers",
                "linear,pid",
                "--out",
                &out,
            ]),
            "--controllers".into(),
        ),
        (
            "model gear 7",
            args(&["model", "--gear", "7"]),
            "--gear".into(),
        ),
        (
            "model bad --set",
            args(&["model", "--set", "vehicle.mass_kg=-1"]),
            "vehicle.mass_kg".into(),
        ),
        (
            "inspect missing",
            args(&["inspect", &p("missing.rrd")]),
            "missing.rrd".into(),
        ),
        (
            "inspect a text file",
            args(&["inspect", &p("not-rrd.rrd")]),
            "not-rrd.rrd".into(),
        ),
        (
            "inspect a short garbage file",
            args(&["inspect", &p("short.rrd")]),
            "short.rrd".into(),
        ),
        (
            "inspect an empty file",
            args(&["inspect", &p("empty.rrd")]),
            "empty.rrd".into(),
        ),
        (
            "bench negative seconds",
            args(&["bench", "--seconds", "-1"]),
            "--seconds".into(),
        ),
        (
            "bench negative seconds (=)",
            args(&["bench", "--seconds=-1"]),
            "--seconds".into(),
        ),
    ];
    assert!(cases.len() >= 20);
    let mut failures = vec![];
    for (what, argv, want) in &cases {
        let o: Output = rig()
            .args(argv)
            .env("RUST_BACKTRACE", "1")
            .output()
            .unwrap();
        let stderr = String::from_utf8_lossy(&o.stderr);
        let body = stderr.strip_suffix('\n').unwrap_or(&stderr);
        let code = o.status.code();
        let mut why = vec![];
        if code != Some(2) {
            why.push(format!("exit {code:?}"));
        }
        if body.is_empty() || body.contains('\n') {
            why.push(format!("{} stderr lines", body.lines().count()));
        }
        if !body.contains(want.as_str()) {
            why.push(format!("does not name {want:?}"));
        }
        if body.contains("panicked")
            || body.contains("RUST_BACKTRACE")
            || body.contains("stack backtrace")
        {
            why.push("panic".into());
        }
        eprintln!("{what:<36} exit {code:?}: {body}");
        if !why.is_empty() {
            failures.push(format!(
                "{what} ({}): {}\n    stderr: {stderr:?}",
                argv.join(" "),
                why.join(", ")
            ));
        }
    }
    assert!(
        failures.is_empty(),
        "{} of {} cases failed:\n{}",
        failures.len(),
        cases.len(),
        failures.join("\n")
    );
}

/// Ctrl-C (SIGINT to the whole process group, as a terminal sends it) ends
/// every process, flushes the trace and still writes the summary.
#[test]
fn ctrl_c_stops_everything_and_keeps_trace_and_summary() {
    use std::os::unix::process::CommandExt;
    let _g = rig_lock();
    let tmp = tempfile::tempdir().unwrap();
    let inst = Instance::tagged("ctrlc");
    let dir = tmp.path().join("interrupted");
    let mut child = rig()
        .args([
            "run",
            "tip-in",
            "--out",
            dir.to_str().unwrap(),
            "--instance",
            inst.as_str(),
            "--quiet",
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .process_group(0)
        .spawn()
        .unwrap();
    let pgid = child.id() as i32;
    std::thread::sleep(Duration::from_secs(3));
    // SAFETY: kill takes only ids; the group is the rig's, started above.
    assert_eq!(unsafe { libc::kill(-pgid, libc::SIGINT) }, 0);
    let t0 = Instant::now();
    let status = loop {
        if let Some(st) = child.try_wait().unwrap() {
            break st;
        }
        assert!(
            t0.elapsed() < Duration::from_secs(30),
            "rig did not stop on SIGINT"
        );
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(
        status.code(),
        Some(1),
        "an interrupted run is not a success"
    );
    let t0 = Instant::now();
    while !group_members(pgid).is_empty() {
        assert!(
            t0.elapsed() < Duration::from_secs(10),
            "processes survived Ctrl-C: {:?}",
            group_members(pgid)
        );
        std::thread::sleep(Duration::from_millis(20));
    }
    let run = Run {
        code: 1,
        stderr: String::new(),
        dir,
    };
    let s = run.summary();
    assert_eq!(s.outcome, "interrupted");
    let t = run.trace();
    assert!(t.has_footer, "the logger finished the file on SIGINT");
    let samples = t.entity("/vehicle").map_or(0, |e| e.len());
    println!(
        "interrupted after {samples} plant ticks; summary says {}",
        s.trace.samples
    );
    assert!(samples > 500 && samples < 10_000, "{samples}");
    assert_eq!(samples as u64, s.trace.samples);

    // The interrupted run replays (up to its last complete tick: after a
    // clean Ctrl-C every recorded tick is complete) and every replayed row
    // equals the recorded one bit for bit.
    let replay_dir = run.dir.join("replay");
    let out = rig()
        .args([
            "replay",
            run.dir.to_str().unwrap(),
            "--out",
            replay_dir.to_str().unwrap(),
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert_eq!(
        out.status.code(),
        Some(0),
        "{stdout}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        stdout.contains(&format!("replayed {samples} plant ticks")),
        "{stdout}"
    );
    let report: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(replay_dir.join("replay.json")).unwrap())
            .unwrap();
    assert_eq!(report["bit_exact"], true, "{report}");
    // The criterion: `rig inspect A --diff B` exits 0.
    let diff = rig()
        .args([
            "inspect",
            run.dir.join("trace.rrd").to_str().unwrap(),
            "--diff",
            replay_dir.join("trace.rrd").to_str().unwrap(),
        ])
        .output()
        .unwrap();
    assert_eq!(
        diff.status.code(),
        Some(0),
        "the replay of the interrupted run differs:\n{}",
        String::from_utf8_lossy(&diff.stdout)
    );

    // The same run with its recording cut (a logger stopped mid-write: no
    // footer, the last ticks incomplete) replays up to its last complete
    // tick and says so; what it replays still equals the recording. Several
    // cut points: where a cut falls decides which entity ends first (CI once
    // cut between a message's signals and its bus bookkeeping).
    let bytes = std::fs::read(run.dir.join("trace.rrd")).unwrap();
    let mut shortest = usize::MAX;
    for tenths in [4, 5, 6, 7, 8, 9] {
        let cut_dir = tmp.path().join(format!("cut-{tenths}"));
        std::fs::create_dir_all(&cut_dir).unwrap();
        for f in ["run.json", "summary.json", "viewer.json"] {
            std::fs::copy(run.dir.join(f), cut_dir.join(f)).unwrap();
        }
        std::fs::write(
            cut_dir.join("trace.rrd"),
            &bytes[..bytes.len() * tenths / 10],
        )
        .unwrap();
        let cut_replay = cut_dir.join("replay");
        let out = rig()
            .args([
                "replay",
                cut_dir.to_str().unwrap(),
                "--out",
                cut_replay.to_str().unwrap(),
            ])
            .output()
            .unwrap();
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert_eq!(
            out.status.code(),
            Some(0),
            "cut at {tenths}/10: {stdout}{}",
            String::from_utf8_lossy(&out.stderr)
        );
        assert!(stdout.contains("interrupted run"), "{stdout}");
        let report: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(cut_replay.join("replay.json")).unwrap())
                .unwrap();
        assert_eq!(
            report["equals_recording"], true,
            "cut at {tenths}/10: {report}"
        );
        let cut = viewer::rrd::read_trace(cut_replay.join("trace.rrd")).unwrap();
        let (a, b) = (
            t.entity("/vehicle").unwrap(),
            cut.entity("/vehicle").unwrap(),
        );
        // A late cut may fall in the footer or in other entities' last
        // blocks: then every /vehicle row is still there.
        assert!(
            !b.is_empty() && b.len() <= a.len(),
            "cut at {tenths}/10: {} of {} ticks",
            b.len(),
            a.len()
        );
        shortest = shortest.min(b.len());
        for (ca, cb) in a.values.iter().zip(&b.values) {
            for i in 0..b.len() {
                assert_eq!(
                    ca[i].to_bits(),
                    cb[i].to_bits(),
                    "cut at {tenths}/10: /vehicle row {i}"
                );
            }
        }
    }
    assert!(
        shortest < t.entity("/vehicle").unwrap().len(),
        "no cut shortened the recording"
    );
}
