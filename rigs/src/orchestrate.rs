//! Modes `realtime` and `lockstep`: the real processes over iceoryx2.
//!
//! The rig gives the run its own namespace (instance id), removes stale
//! resources of dead earlier runs, spawns plant-rt, actuator-model,
//! controller-rt and viewer (its sibling binaries), waits until every port is
//! connected, publishes the common start time, watches the children (a death
//! is noticed within one 10 ms poll), stops everything at the end, reaps its
//! children and assembles `summary.json`. It knows processes and files only.

use std::collections::BTreeMap;
use std::fs::File;
use std::os::unix::process::{CommandExt, ExitStatusExt};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::time::{Duration, Instant};

use hil_bus::msg::{ProcessKind, RigControl, TimingReport, Validate};
use hil_bus::process::ProcessStatus;
use hil_bus::rt::now_ns;
use hil_bus::services::{self, topic, Bus};
use hil_bus::timing::TimingSummary;
use iceoryx2::port::update_connections::UpdateConnections as _;
use iceoryx2::service::port_factory::PortFactory as _;
use indicatif::ProgressBar;

use crate::cli::RunArgs;
use crate::error::bad;
use crate::spec::Mode;
use crate::ui::progress_bar;
use crate::spec::RunSpec;
use crate::summary::{Fault, Summary, TimingBlock, TraceInfo};

pub const PROCESSES: [&str; 4] = ["plant-rt", "actuator-model", "controller-rt", "viewer"];

/// The directory holding the rig's sibling binaries.
pub fn sibling(name: &str) -> anyhow::Result<PathBuf> {
    let exe = std::env::current_exe()?;
    let mut dirs = vec![];
    if let Some(d) = exe.parent() {
        dirs.push(d.to_path_buf());
        // Test binaries live in target/<profile>/deps.
        if let Some(p) = d.parent() {
            dirs.push(p.to_path_buf());
        }
    }
    for d in &dirs {
        let p = d.join(name);
        if p.is_file() {
            return Ok(p);
        }
    }
    // Started by `cargo run` on a fresh clone: build the siblings once, so
    // the README's single command is enough.
    if let (Ok(cargo), Ok(manifest_dir)) =
        (std::env::var("CARGO"), std::env::var("CARGO_MANIFEST_DIR"))
    {
        static BUILT: std::sync::Once = std::sync::Once::new();
        let mut ok = false;
        BUILT.call_once(|| {
            eprintln!("rig: building the sibling binaries (plant-rt, actuator-model, controller-rt, viewer) ...");
            let release = exe.parent().is_some_and(|d| d.ends_with("release"));
            let mut cmd = Command::new(&cargo);
            cmd.args(["build", "--workspace", "--bins", "--manifest-path"]).arg(Path::new(&manifest_dir).join("../Cargo.toml"));
            if release {
                cmd.arg("--release");
            }
            ok = cmd.status().map(|s| s.success()).unwrap_or(false);
        });
        if ok {
            for d in &dirs {
                let p = d.join(name);
                if p.is_file() {
                    return Ok(p);
                }
            }
        }
    }
    anyhow::bail!("cannot find the `{name}` binary next to {} (build the workspace: cargo build --release --workspace)", exe.display())
}

/// Holds an instance-id slot (rig0, rig1, …) for the run: ids are reused
/// (iceoryx2 leaves one tiny file per prefix) and two rigs never share one.
pub struct InstanceLock {
    pub id: String,
    _file: File,
}

pub fn lock_instance(requested: Option<&str>) -> anyhow::Result<InstanceLock> {
    // Per user (bus::services::runtime_dir): another user's rigs neither
    // block nor see ours.
    let dir = services::runtime_subdir("locks").map_err(|e| anyhow::anyhow!("{e}"))?;
    let try_lock = |id: &str| -> anyhow::Result<Option<InstanceLock>> {
        let path = dir.join(format!("{id}.lock"));
        let f = File::create(&path).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        // An exclusive advisory lock (flock), released when the file closes,
        // also when the rig is killed.
        match f.try_lock() {
            Ok(()) => Ok(Some(InstanceLock {
                id: id.to_string(),
                _file: f,
            })),
            Err(std::fs::TryLockError::WouldBlock) => Ok(None),
            Err(std::fs::TryLockError::Error(e)) => {
                Err(anyhow::anyhow!("{}: cannot lock: {e}", path.display()))
            }
        }
    };
    if let Some(id) = requested {
        services::validate_instance_id(id).map_err(|e| bad(format!("--instance: {e}")))?;
        return try_lock(id)?.ok_or_else(|| {
            bad(format!(
                "--instance {id}: another rig is running with this instance id"
            ))
        });
    }
    for n in 0..64 {
        if let Some(l) = try_lock(&format!("rig{n}"))? {
            return Ok(l);
        }
    }
    anyhow::bail!("no free rig instance slot (64 rigs running?)")
}

struct Proc {
    name: &'static str,
    child: Option<Child>,
    exit: Option<ExitStatus>,
    args: Vec<String>,
    log: PathBuf,
}

impl Proc {
    fn spawn(name: &'static str, args: Vec<String>, dir: &Path) -> anyhow::Result<Proc> {
        let log = dir.join(format!("{name}.log"));
        let mut p = Proc {
            name,
            child: None,
            exit: None,
            args,
            log,
        };
        p.start()?;
        Ok(p)
    }

    fn start(&mut self) -> anyhow::Result<()> {
        let exe = sibling(self.name)?;
        let log = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&self.log)?;
        let mut cmd = Command::new(exe);
        cmd.args(&self.args)
            .stdin(Stdio::null())
            .stdout(log.try_clone()?)
            .stderr(log);
        // Children die with the rig (SIGTERM lets them flush).
        // SAFETY: the closure runs between fork and exec and only calls
        // prctl, which is async-signal-safe; it allocates nothing.
        unsafe {
            cmd.pre_exec(|| {
                libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGTERM);
                Ok(())
            });
        }
        self.child = Some(cmd.spawn()?);
        self.exit = None;
        Ok(())
    }

    /// Reap if it exited; returns the status the first time it is seen.
    fn poll(&mut self) -> Option<ExitStatus> {
        let child = self.child.as_mut()?;
        match child.try_wait() {
            Ok(Some(st)) => {
                self.child = None;
                self.exit = Some(st);
                Some(st)
            }
            _ => None,
        }
    }

    fn running(&self) -> bool {
        self.child.is_some()
    }

    fn signal(&self, sig: i32) {
        if let Some(c) = &self.child {
            // SAFETY: kill takes only a pid and a signal number. The child is
            // not reaped yet (`child` is Some), so its pid cannot be reused.
            unsafe { libc::kill(c.id() as i32, sig) };
        }
    }

    /// Wait up to `timeout`, then SIGTERM, then SIGKILL; always reaps.
    fn finish(&mut self, timeout: Duration) {
        let t0 = Instant::now();
        let mut termed = false;
        while self.running() {
            if self.poll().is_some() {
                break;
            }
            if t0.elapsed() > timeout && !termed {
                self.signal(libc::SIGTERM);
                termed = true;
            }
            if t0.elapsed() > timeout * 2 + Duration::from_secs(1) {
                self.signal(libc::SIGKILL);
                if let Some(mut c) = self.child.take() {
                    self.exit = c.wait().ok();
                }
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }

    fn log_text(&self) -> String {
        std::fs::read_to_string(&self.log).unwrap_or_default()
    }
}

fn describe(st: &ExitStatus) -> String {
    match (st.code(), st.signal()) {
        (Some(c), _) => format!("exit code {c}"),
        (None, Some(s)) => format!(
            "killed by signal {s}{}",
            if s == 9 { " (SIGKILL)" } else { "" }
        ),
        _ => "unknown".into(),
    }
}

/// Run the rig. Returns the summary (already complete; the caller writes it).
pub fn run(spec: &RunSpec, mode: Mode, dir: &Path, a: &RunArgs) -> anyhow::Result<Summary> {
    let _ = hil_bus::shutdown::install();
    let lock = lock_instance(a.instance.as_deref())?;
    let instance = lock.id.clone();
    let kill = parse_kill(a.kill.as_deref())?;
    let controller_every_ticks = spec
        .controller_params
        .period_ticks(spec.params.sim.tick_s)
        .map_err(bad)?;
    let external = crate::external::parse(&a.external, a.connect_timeout)?;
    if let Some((name, _)) = kill
        .as_ref()
        .filter(|(n, _)| !crate::external::spawns(n, &external))
    {
        return Err(bad(format!(
            "--kill {name}: that process is external (the rig does not own it)"
        )));
    }
    if !matches!(a.on_death.as_str(), "continue" | "halt") {
        return Err(bad(format!(
            "--on-death: expected continue or halt, got {}",
            a.on_death
        )));
    }
    if let Some(r) = a.restart_after.filter(|r| !(r.is_finite() && *r >= 0.0)) {
        return Err(bad(format!(
            "--restart-after: must be a finite number of seconds >= 0, got {r}"
        )));
    }
    let cfg = services::instance_config(&instance).map_err(|e| anyhow::anyhow!("{e}"))?;
    let _ = services::cleanup_stale(&cfg);
    // Held for the whole run (PM QoS: idle CPUs wake fast); see hil_bus::rt.
    let dma_latency = spec
        .timing
        .cpu_dma_latency()
        .map(hil_bus::rt::request_cpu_dma_latency);
    let spec_path = dir.join("run.json");
    std::fs::write(&spec_path, serde_json::to_string_pretty(spec)?)
        .map_err(|e| anyhow::anyhow!("{}: {e}", spec_path.display()))?;
    // Status files of an earlier run in the same folder must not be read as this run's.
    for p in ["plant", "actuator", "controller"] {
        let _ = std::fs::remove_file(ProcessStatus::path(dir, p));
    }
    let session = (now_ns() ^ ((std::process::id() as u64) << 32)) | 1;
    let mode_s = mode.name();
    let base = |spec_path: &Path| {
        vec![
            "--instance".to_string(),
            instance.clone(),
            "--session".into(),
            session.to_string(),
            "--mode".into(),
            mode_s.into(),
            "--spec".into(),
            spec_path.display().to_string(),
        ]
    };
    let bus = Bus::open(&instance, "rig").map_err(|e| anyhow::anyhow!("{e}"))?;
    let control_pub = bus
        .publisher::<topic::RigControl>()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let timing_sub = bus
        .subscriber::<topic::TimingReport>()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    let progress_sub = bus
        .subscriber::<topic::PlantState>()
        .map_err(|e| anyhow::anyhow!("{e}"))?;
    // Announce the session before anyone starts (start time 0 = not yet):
    // an external process learns it here (history 1).
    let _ = control_pub.send_copy(RigControl::new(session, 0, false));
    let mut observer = crate::external::Observer::new(&bus, session, &external)?;
    let connect_json = if external.is_empty() {
        None
    } else {
        let info = crate::external::connect_info(
            &cfg,
            &instance,
            session,
            mode_s,
            &spec_path,
            &external,
            a.connect_timeout,
            controller_every_ticks * (spec.params.sim.tick_s * 1e9).round() as u64,
        );
        Some(crate::external::announce(dir, &info, a.quiet)?)
    };

    let mut procs: Vec<Proc> = Vec::new();
    let mut spawn = |name: &'static str, args: Vec<String>| -> anyhow::Result<()> {
        if crate::external::spawns(name, &external) {
            procs.push(Proc::spawn(name, args, dir)?);
        }
        Ok(())
    };
    {
        spawn(
            "viewer",
            vec![
                "--instance".into(),
                instance.clone(),
                "--session".into(),
                session.to_string(),
                "--mode".into(),
                mode_s.into(),
                "--out".into(),
                dir.join("trace.rrd").display().to_string(),
                "--status".into(),
                dir.join("viewer.json").display().to_string(),
                "--controller-every-ticks".into(),
                controller_every_ticks.to_string(),
            ],
        )?;
        spawn("actuator-model", base(&spec_path))?;
        spawn("controller-rt", base(&spec_path))?;
        spawn("plant-rt", base(&spec_path))?;
    }
    // The logger runs no loop of ours: its knobs (cpus, timer slack) are applied from here.
    let viewer_obtained = procs
        .iter()
        .find(|p| p.name == "viewer")
        .and_then(|p| p.child.as_ref())
        .map(|c| {
            hil_bus::rt::apply_to_process(
                c.id(),
                &spec
                    .timing
                    .for_process(hil_bus::config::TimedProcess::Viewer)
                    .knobs,
            )
        });
    let wall0 = Instant::now();
    let mut faults: Vec<Fault> = Vec::new();
    let mut outcome = "completed".to_string();

    // Every port connected before the start: sensors (actuator, controller,
    // viewer, ...), plant state (viewer, rig), control (all four).
    // External processes (if any) must have their ports too, within --connect-timeout.
    let sensor_subs = crate::external::expected_sensor_subscribers(&external);
    let ready_timeout = if external.is_empty() {
        Duration::from_secs(30)
    } else {
        Duration::from_secs_f64(a.connect_timeout)
    };
    let ready = wait_until(ready_timeout, &mut procs, || {
        let sensors = bus
            .topic::<topic::PlantSensors>()
            .map(|t| t.dynamic_config().number_of_subscribers())
            .unwrap_or(0);
        let state = bus
            .topic::<topic::PlantState>()
            .map(|t| t.dynamic_config().number_of_subscribers())
            .unwrap_or(0);
        let control = bus
            .topic::<topic::RigControl>()
            .map(|t| t.dynamic_config().number_of_subscribers())
            .unwrap_or(0);
        let actuator = bus
            .topic::<topic::ActuatorState>()
            .map(|t| t.dynamic_config().number_of_subscribers())
            .unwrap_or(0);
        let _ = control_pub.update_connections();
        sensors >= sensor_subs
            && state >= 2
            && control >= 4
            && actuator >= 2
            && crate::external::connected(&bus, &external)
    });
    if let Err(e) = ready {
        for p in procs.iter_mut() {
            p.signal(libc::SIGTERM);
            p.finish(Duration::from_millis(500));
        }
        if let (Some(path), true) = (&connect_json, e.starts_with("ports not connected")) {
            return Err(crate::external::not_connected_error(
                &external,
                a.connect_timeout,
                path,
            ));
        }
        let logs: String = procs
            .iter()
            .map(|p| p.log_text())
            .filter(|l| !l.trim().is_empty())
            .collect::<Vec<_>>()
            .join(" | ");
        anyhow::bail!(
            "the rig did not come up: {e}{}",
            if logs.is_empty() {
                String::new()
            } else {
                format!(": {}", plant_rt::params::one_line(&logs))
            }
        );
    }
    observer.mark_connected(wall0.elapsed());
    let start_mono_ns = now_ns() + 300_000_000;
    let start_msg = RigControl::new(session, start_mono_ns, false);
    let _ = control_pub.send_copy(start_msg);

    let total_ticks = (spec.drive.duration_s / spec.params.sim.tick_s).round() as u64;
    let pb = if a.quiet {
        ProgressBar::hidden()
    } else {
        progress_bar(total_ticks, &format!("{} {}", spec.scenario, mode_s))
    };
    let mut reports: BTreeMap<u32, TimingReport> = BTreeMap::new();
    let mut rejected_reports = 0u64;
    let mut sim_tick = 0u64;
    let mut killed_at: Option<Instant> = None;
    let mut plant_done_at: Option<Instant> = None;
    let mut interrupted = false;
    loop {
        std::thread::sleep(Duration::from_millis(10));
        let _ = control_pub.update_connections();
        drain_progress(&progress_sub, session, &mut sim_tick);
        drain_reports(&timing_sub, session, &mut reports, &mut rejected_reports);
        pb.set_position(sim_tick.min(total_ticks));
        let t_s = sim_tick as f64 * spec.params.sim.tick_s;
        for (process, kind, detail) in observer.poll() {
            faults.push(Fault {
                t_s,
                process,
                kind: kind.into(),
                detail,
            });
        }
        if hil_bus::shutdown::requested() {
            interrupted = true;
            outcome = "interrupted".into();
            break;
        }
        // Fault injection: SIGKILL a process at a simulated time.
        if let Some((name, at_s)) = &kill {
            if killed_at.is_none() && t_s >= *at_s {
                if let Some(p) = procs.iter().find(|p| p.name == name.as_str()) {
                    p.signal(libc::SIGKILL);
                    killed_at = Some(Instant::now());
                    faults.push(Fault {
                        t_s,
                        process: short(p.name).into(),
                        kind: "killed".into(),
                        detail: "SIGKILL injected by --kill".into(),
                    });
                }
            }
            if let (Some(k), Some(after)) = (killed_at, a.restart_after) {
                if let Some(p) = procs.iter_mut().find(|p| p.name == name.as_str()) {
                    if !p.running() && p.exit.is_some() && k.elapsed().as_secs_f64() >= after {
                        p.start()?;
                        faults.push(Fault {
                            t_s,
                            process: short(p.name).into(),
                            kind: "restarted".into(),
                            detail: String::new(),
                        });
                        killed_at = Some(Instant::now() + Duration::from_secs(1_000_000));
                    }
                }
            }
        }
        let mut plant_exit = None;
        for p in procs.iter_mut() {
            if let Some(st) = p.poll() {
                if p.name == "plant-rt" {
                    plant_exit = Some(st);
                } else if st.code() == Some(0)
                    && plant_finished(&progress_sub, session, &mut sim_tick, total_ticks)
                {
                    // Lockstep: the actuator and the controller exit 0 when
                    // the plant signals the end after its last tick. That is
                    // the end of the run, not a death.
                } else if !(kill.as_ref().is_some_and(|(n, _)| n == p.name)
                    && faults
                        .iter()
                        .any(|f| f.kind == "killed" && f.process == short(p.name))
                    && st.signal() == Some(9))
                {
                    faults.push(Fault {
                        t_s,
                        process: short(p.name).into(),
                        kind: "died".into(),
                        detail: describe(&st),
                    });
                    if a.on_death == "halt" {
                        outcome = "failed".into();
                    }
                } else {
                    faults.push(Fault {
                        t_s,
                        process: short(p.name).into(),
                        kind: "died".into(),
                        detail: describe(&st),
                    });
                }
            }
        }
        if let Some(st) = plant_exit {
            plant_done_at = Some(Instant::now());
            match st.code() {
                Some(0) => {}
                Some(OVERRUN_HALT) => {
                    outcome = "halted".into();
                    faults.push(Fault {
                        t_s,
                        process: "plant".into(),
                        kind: "overrun-halt".into(),
                        detail: halt_detail(dir, "plant"),
                    });
                }
                _ => {
                    outcome = "failed".into();
                    faults.push(Fault {
                        t_s,
                        process: "plant".into(),
                        kind: "died".into(),
                        detail: describe(&st),
                    });
                }
            }
            break;
        }
        if outcome != "completed" {
            break;
        }
        // An actuator or controller halting on overrun ends the run too.
        if let Some(p) = procs
            .iter()
            .find(|p| p.exit.and_then(|e| e.code()) == Some(OVERRUN_HALT))
        {
            outcome = "halted".into();
            faults.push(Fault {
                t_s,
                process: short(p.name).into(),
                kind: "overrun-halt".into(),
                detail: halt_detail(dir, short(p.name)),
            });
            break;
        }
    }
    let loop_wall_s = plant_done_at.map(|t| (t - wall0).as_secs_f64());
    // Stop the loops, then the logger (it drains what is left).
    let _ = control_pub.send_copy(RigControl::new(session, start_mono_ns, true));
    for p in procs.iter_mut().filter(|p| p.name != "viewer") {
        p.finish(Duration::from_secs(3));
    }
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_millis(500)
        && reports.values().filter(|r| r.is_final == 1).count() < 3
    {
        drain_reports(&timing_sub, session, &mut reports, &mut rejected_reports);
        std::thread::sleep(Duration::from_millis(10));
    }
    drain_reports(&timing_sub, session, &mut reports, &mut rejected_reports);
    let _ = control_pub.send_copy(RigControl::new(session, start_mono_ns, true));
    if let Some(v) = procs.iter_mut().find(|p| p.name == "viewer") {
        v.finish(Duration::from_secs(15));
    }
    pb.finish_and_clear();
    let _ = services::cleanup_stale(&cfg);

    let mut s = Summary::new(spec, mode_s);
    s.outcome = outcome;
    s.wall_s = wall0.elapsed().as_secs_f64();
    // The plant loop runs from the common start time to its final report.
    s.loop_wall_s = reports
        .get(&(ProcessKind::Plant as u32))
        .filter(|r| r.is_final == 1 && r.header.sent_ns > start_mono_ns)
        .map(|r| (r.header.sent_ns - start_mono_ns) as f64 * 1e-9)
        .or(loop_wall_s);
    s.external = observer.finish(|k| reports.contains_key(&(k as u32)));
    let report_of = |k: ProcessKind| reports.get(&(k as u32)).map(TimingSummary::from);
    let plant = report_of(ProcessKind::Plant);
    s.timing = Some(TimingBlock {
        e2e_latency_us: plant.and_then(|p| p.e2e_latency_us),
        plant,
        actuator: report_of(ProcessKind::Actuator),
        controller: report_of(ProcessKind::Controller),
    });
    // The trace, its counts and the metrics recomputed from it.
    let status: serde_json::Value = std::fs::read_to_string(dir.join("viewer.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_default();
    let topics = trace_topics(dir, &status);
    s.trace = TraceInfo {
        path: "trace.rrd".into(),
        samples: status.get("samples").and_then(|v| v.as_u64()).unwrap_or(0),
        dropped: topics.values().map(|t| t.dropped).sum(),
        topics,
    };
    match viewer::rrd::read_trace(dir.join("trace.rrd")) {
        Ok(t) => {
            if let Ok(a) = crate::metrics::of_recording(&t, spec) {
                s.metrics = a.metrics;
                s.warnings = a.warnings;
            }
            if let Some((time, fs)) = t.series("/actuator", "failsafe") {
                // Every fail-safe episode, not just the first: an early one
                // (a stalled controller) must not hide the one a death causes.
                for i in (0..fs.len()).filter(|&i| fs[i] > 0.5 && (i == 0 || fs[i - 1] <= 0.5)) {
                    s.faults.push(Fault {
                        t_s: time[i] as f64 * 1e-9,
                        process: "actuator".into(),
                        kind: "failsafe".into(),
                        detail: "watchdog: no command within the timeout".into(),
                    });
                }
            }
        }
        Err(e) => s.faults.push(Fault {
            t_s: 0.0,
            process: "viewer".into(),
            kind: "trace-unreadable".into(),
            detail: plant_rt::params::one_line(&format!("{e:#}")),
        }),
    }
    s.faults.extend(faults);
    s.faults.sort_by(|a, b| a.t_s.total_cmp(&b.t_s));
    let mut obtained: serde_json::Map<String, serde_json::Value> =
        ["plant", "actuator", "controller"]
            .iter()
            .filter_map(|p| {
                let text = std::fs::read_to_string(dir.join(format!("rt-{p}.json"))).ok()?;
                Some((p.to_string(), serde_json::from_str(&text).ok()?))
            })
            .collect();
    // Warnings come from files the processes write (the OS refusing an RT
    // knob: rt-<p>.json; a peer that stopped answering: status-<p>.json),
    // never from their logs.
    let mut warnings: Vec<String> = Vec::new();
    for p in ["plant", "actuator", "controller"] {
        if let Some(ws) = obtained
            .get(p)
            .and_then(|o| o.get("warnings"))
            .and_then(|w| w.as_array())
        {
            warnings.extend(
                ws.iter()
                    .filter_map(|w| w.as_str())
                    .map(|w| format!("{p}: warning: {w}")),
            );
        }
        match ProcessStatus::read(dir, p) {
            Ok(Some(st)) => {
                warnings.extend(st.warnings.iter().map(|w| format!("{p}: warning: {w}")))
            }
            Ok(None) => {}
            Err(e) => warnings.push(format!("{p}: warning: unreadable status: {e}")),
        }
    }
    if let Some(v) = viewer_obtained.and_then(|v| serde_json::to_value(v).ok()) {
        obtained.insert("viewer".into(), v);
    }
    let dma = match &dma_latency {
        None => serde_json::json!(null),
        Some(Ok(g)) => serde_json::json!({ "requested": g.latency_us, "held": true }),
        Some(Err(e)) => {
            warnings.push(format!("rig: warning: {e}"));
            serde_json::json!({ "requested": spec.timing.cpu_dma_latency(), "held": false })
        }
    };
    s.rt = serde_json::json!({
        "requested": spec.timing.requested(), "obtained": obtained, "lockstep_wait": spec.timing.lockstep_wait.name(),
        "cpu_dma_latency_us": dma, "warnings": warnings, "instance": instance,
    });
    drop(dma_latency);
    if interrupted {
        s.faults.push(Fault {
            t_s: sim_tick as f64 * spec.params.sim.tick_s,
            process: "rig".into(),
            kind: "interrupted".into(),
            detail: "Ctrl-C".into(),
        });
    }
    drop(lock);
    Ok(s)
}

fn short(name: &str) -> &str {
    match name {
        "plant-rt" => "plant",
        "actuator-model" => "actuator",
        "controller-rt" => "controller",
        other => other,
    }
}

fn parse_kill(s: Option<&str>) -> anyhow::Result<Option<(String, f64)>> {
    let Some(s) = s else { return Ok(None) };
    let (who, at) = s.split_once('@').ok_or_else(|| {
        bad(format!(
            "--kill {s}: expected PROCESS@T_S, e.g. controller@6.05"
        ))
    })?;
    let name = match who {
        "plant" | "plant-rt" => "plant-rt",
        "actuator" | "actuator-model" => "actuator-model",
        "controller" | "controller-rt" => "controller-rt",
        "viewer" => "viewer",
        _ => {
            return Err(bad(format!(
                "--kill {s}: unknown process {who} (plant, actuator, controller, viewer)"
            )))
        }
    };
    let t: f64 = at
        .parse()
        .map_err(|_| bad(format!("--kill {s}: {at} is not a time in seconds")))?;
    if !(t.is_finite() && t >= 0.0) {
        return Err(bad(format!("--kill {s}: time must be >= 0")));
    }
    Ok(Some((name.to_string(), t)))
}

/// Has the plant published its last tick? Drains the progress subscriber
/// first: the plant publishes the state of its last tick before it signals
/// the end, so a process that exited on that signal is seen after it.
fn plant_finished(
    sub: &services::TopicSubscriber<hil_bus::msg::PlantState>,
    session: u64,
    sim_tick: &mut u64,
    total_ticks: u64,
) -> bool {
    drain_progress(sub, session, sim_tick);
    *sim_tick + 1 >= total_ticks
}

/// The plant's newest tick, from its state messages of *this* session
/// (validated like every receive: another run's or a corrupt sample never
/// moves the progress or ends the run).
fn drain_progress(
    sub: &services::TopicSubscriber<hil_bus::msg::PlantState>,
    session: u64,
    sim_tick: &mut u64,
) {
    if let Ok(d) = services::drain_latest(sub, session) {
        if let Some(s) = d.latest {
            *sim_tick = s.header.tick;
        }
    }
}

fn drain_reports(
    sub: &services::TopicSubscriber<TimingReport>,
    session: u64,
    out: &mut BTreeMap<u32, TimingReport>,
    rejected: &mut u64,
) {
    while let Ok(Some(s)) = sub.receive() {
        let r = *s.payload();
        if r.validate(session).is_err() {
            *rejected += 1;
            continue;
        }
        // Keep the newest; a final report is never replaced by a periodic one.
        let keep_old = out
            .get(&r.process)
            .is_some_and(|old| old.is_final == 1 && r.is_final == 0);
        if !keep_old {
            out.insert(r.process, r);
        }
    }
}

fn wait_until(
    timeout: Duration,
    procs: &mut [Proc],
    mut ready: impl FnMut() -> bool,
) -> Result<(), String> {
    let t0 = Instant::now();
    loop {
        if ready() {
            return Ok(());
        }
        for p in procs.iter_mut() {
            if let Some(st) = p.poll() {
                return Err(format!(
                    "{} exited during start-up ({})",
                    p.name,
                    describe(&st)
                ));
            }
        }
        if hil_bus::shutdown::requested() {
            return Err("interrupted".into());
        }
        if t0.elapsed() > timeout {
            return Err(format!(
                "ports not connected within {} s",
                timeout.as_secs()
            ));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Exit code of a loop process halted by its overrun policy.
const OVERRUN_HALT: i32 = hil_bus::process::ExitCode::OverrunHalt as i32;

/// The one-line reason a process gave for its halt (its status file).
fn halt_detail(dir: &Path, process: &str) -> String {
    match ProcessStatus::read(dir, process) {
        Ok(Some(st)) if !st.detail.is_empty() => st.detail,
        Ok(_) => "overrun policy halted the run".into(),
        Err(e) => format!("overrun policy halted the run (status unreadable: {e})"),
    }
}

/// `summary.trace.topics`: per topic, the sender's own count of messages
/// sent (`status-<process>.json`; a killed sender wrote none, then the
/// numbering the logger saw, `viewer.json` `topics.*.sent_seen`), what the
/// logger wrote, and the difference.
fn trace_topics(
    dir: &std::path::Path,
    viewer_status: &serde_json::Value,
) -> std::collections::BTreeMap<String, crate::summary::TopicTrace> {
    let mut sender_counts = std::collections::BTreeMap::<String, u64>::new();
    for p in ["plant", "actuator", "controller"] {
        if let Ok(Some(st)) = ProcessStatus::read(dir, p) {
            sender_counts.extend(st.sent);
        }
    }
    let mut out = std::collections::BTreeMap::new();
    let Some(topics) = viewer_status.get("topics").and_then(|t| t.as_object()) else {
        return out;
    };
    for (name, t) in topics {
        let field = |k: &str| t.get(k).and_then(|v| v.as_u64()).unwrap_or(0);
        let logged = field("logged");
        let restarts = field("restarts");
        // A restarted sender's status file holds only its last life's count.
        let sent = match sender_counts.get(name) {
            Some(&n) if restarts == 0 => n.max(field("sent_seen")),
            _ => field("sent_seen"),
        };
        out.insert(
            name.clone(),
            crate::summary::TopicTrace {
                sent,
                logged,
                dropped: sent.saturating_sub(logged),
            },
        );
    }
    out
}
