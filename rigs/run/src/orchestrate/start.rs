//! Phase 1: from nothing to the common start time — the instance slot, a
//! clean namespace, the children, every port connected, the start message.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use hil_bus::process::ProcessStatus;
use hil_bus::rt::now_ns;
use hil_bus::services::{self, topic, Bus};
use hil_core::msg::RigControl;
use iceoryx2::port::update_connections::UpdateConnections as _;
use iceoryx2::service::port_factory::PortFactory as _;

use super::procs::{describe, lock_instance, Proc};
use super::{Rig, RunOptions};
use crate::error::bad;
use crate::external;
use crate::spec::RunSpec;
use crate::summary::Process;

/// How far ahead of "now" the common start time is set: every loop must
/// have read it before its tick 0.
const START_LEAD_NS: u64 = 300_000_000;

/// The start falls on a whole millisecond of CLOCK_MONOTONIC: every loop's
/// releases are then at its phase past each whole millisecond, so a loop
/// that measures beside the rig (`rig bench`'s floor) can keep clear of
/// them.
pub const START_GRID_NS: u64 = 1_000_000;

/// Spawns the processes, waits for their ports and publishes the start.
pub(super) fn start(spec: &RunSpec, dir: &Path, opts: &RunOptions) -> anyhow::Result<Rig> {
    let _ = hil_bus::shutdown::install();
    let lock = lock_instance(opts.instance.as_deref())?;
    let instance = lock.id.clone();
    let controller_every_ticks = spec
        .controller_params
        .period_ticks(spec.params.sim.tick_s)
        .map_err(|e| bad(e.to_string()))?;
    let ext = &opts.external;
    let cfg = services::instance_config(&instance).map_err(|e| anyhow::anyhow!("{e}"))?;
    let _ = services::cleanup_stale(&cfg);
    // Held for the whole run (PM QoS: idle CPUs wake fast); see hil_bus::rt.
    let dma_latency = spec
        .timing
        .cpu_dma_latency()
        .map(hil_bus::rt::request_cpu_dma_latency);
    let spec_path = spec.write_run_json(dir)?;
    // Status files of an earlier run in the same folder must not be read as this run's.
    for p in hil_core::tasks::names() {
        let _ = std::fs::remove_file(ProcessStatus::path(dir, p));
    }
    let session = new_session_id();
    let RigPorts {
        bus,
        control_pub,
        timing_sub,
        progress_sub,
    } = open_ports(&instance)?;
    // Announce the session before anyone starts (start time 0 = not yet):
    // an external process learns it here (history 1).
    control_pub
        .send_copy(RigControl::new(session, 0, false))
        .map_err(|e| anyhow::anyhow!("rig/control: cannot announce the session: {e:?}"))?;
    let observer = external::Observer::new(&bus, session, ext)?;
    let ecu_period_ns =
        controller_every_ticks * hil_core::run_file::tick_ns(spec.params.sim.tick_s);
    let connect_json = announce_external(
        &cfg,
        &instance,
        session,
        &spec_path,
        opts,
        ecu_period_ns,
        dir,
    )?;
    let remote = match &opts.remote {
        None => None,
        Some(r) => Some(serve_remote(
            r,
            &instance,
            session,
            opts,
            spec,
            &spec_path,
            ecu_period_ns,
        )?),
    };

    let viewer_args = viewer_args(spec, dir, &instance, session, opts, controller_every_ticks);
    let loop_args = loop_args(&instance, session, opts.mode.name(), &spec_path);
    let mut procs = spawn_all(dir, ext, &viewer_args, &loop_args)?;
    let viewer_obtained = apply_viewer_knobs(spec, &procs);
    let wall0 = Instant::now();
    wait_ready(
        &bus,
        &control_pub,
        &mut procs,
        opts,
        connect_json.as_deref(),
    )?;
    let mut observer = observer;
    observer.mark_connected(&bus, wall0.elapsed());
    let start_mono_ns = send_start(&control_pub, session, &mut procs)?;
    if let Some(n) = &opts.start_notice {
        n.store(start_mono_ns, std::sync::atomic::Ordering::Release);
    }
    Ok(Rig {
        lock,
        cfg,
        instance,
        session,
        mode: opts.mode,
        _bus: bus,
        control_pub,
        timing_sub,
        progress_sub,
        observer,
        remote,
        procs,
        dma_latency,
        viewer_obtained,
        wall0,
        start_mono_ns,
        reports: BTreeMap::new(),
        rejected_reports: 0,
        control_failures: Vec::new(),
    })
}

/// The command line of a loop process (plant, actuator, ECU).
fn loop_args(instance: &str, session: u64, mode: &str, spec_path: &Path) -> Vec<String> {
    vec![
        "--instance".to_string(),
        instance.to_string(),
        "--session".into(),
        session.to_string(),
        "--mode".into(),
        mode.into(),
        "--spec".into(),
        spec_path.display().to_string(),
    ]
}

/// With external processes: `connect.json` written and announced.
fn announce_external(
    cfg: &iceoryx2::config::Config,
    instance: &str,
    session: u64,
    spec_path: &Path,
    opts: &RunOptions,
    ecu_period_ns: u64,
    dir: &Path,
) -> anyhow::Result<Option<std::path::PathBuf>> {
    if opts.external.is_empty() {
        return Ok(None);
    }
    let tasks: Vec<_> = opts.external.iter().map(|r| r.task()).collect();
    let info = hil_bus::connect::connect_info(
        cfg,
        instance,
        session,
        opts.mode.name(),
        spec_path,
        &tasks,
        opts.connect_timeout_s,
        ecu_period_ns,
    );
    Ok(Some(external::announce(dir, &info, opts.quiet)?))
}

/// The common start time, published; without it the loops would only time
/// out, so a failed send stops them now.
fn send_start(
    control_pub: &services::TopicPublisher<RigControl>,
    session: u64,
    procs: &mut [Proc],
) -> anyhow::Result<u64> {
    let start_mono_ns = (now_ns() + START_LEAD_NS).next_multiple_of(START_GRID_NS);
    if let Err(e) = control_pub.send_copy(RigControl::new(session, start_mono_ns, false)) {
        for p in procs.iter_mut() {
            p.signal(libc::SIGTERM);
            p.finish(Duration::from_millis(500));
        }
        anyhow::bail!("rig/control: cannot send the start time: {e:?}");
    }
    Ok(start_mono_ns)
}

/// Every process the rig spawns (in spawn order), but the external ones.
fn spawn_all(
    dir: &Path,
    ext: &[crate::external::Role],
    viewer_args: &[String],
    loop_args: &[String],
) -> anyhow::Result<Vec<Proc>> {
    let mut procs = Vec::new();
    for p in Process::SPAWNED {
        if external::spawns(p.binary(), ext) {
            let args = if p == Process::Viewer {
                viewer_args
            } else {
                loop_args
            };
            procs.push(Proc::spawn(p, args.to_vec(), dir)?);
        }
    }
    Ok(procs)
}

/// The rig's node and ports: control out, timing reports and progress in.
struct RigPorts {
    bus: Bus,
    control_pub: services::TopicPublisher<RigControl>,
    timing_sub: services::TopicSubscriber<hil_core::msg::TimingReport>,
    progress_sub: services::TopicSubscriber<hil_core::msg::PlantState>,
}

fn open_ports(instance: &str) -> anyhow::Result<RigPorts> {
    let e = |e: services::BusError| anyhow::anyhow!("{e}");
    let bus = Bus::open(instance, "rig").map_err(e)?;
    Ok(RigPorts {
        control_pub: bus.publisher::<topic::RigControl>().map_err(e)?,
        timing_sub: bus.subscriber::<topic::TimingReport>().map_err(e)?,
        progress_sub: bus.subscriber::<topic::PlantState>().map_err(e)?,
        bus,
    })
}

/// The logger runs no loop of ours: its knobs (cpus, timer slack) are
/// applied from here, once it is spawned.
fn apply_viewer_knobs(spec: &RunSpec, procs: &[Proc]) -> Option<hil_bus::rt::RtObtained> {
    let viewer = procs
        .iter()
        .find(|p| p.process == Process::Viewer)
        .and_then(|p| p.child.as_ref())?;
    Some(hil_bus::rt::apply_to_process(
        viewer.id(),
        &spec
            .timing
            .for_process(hil_bus::config::TimedProcess::Viewer)
            .knobs,
    ))
}

/// The logger's command line.
fn viewer_args(
    spec: &RunSpec,
    dir: &Path,
    instance: &str,
    session: u64,
    opts: &RunOptions,
    controller_every_ticks: u64,
) -> Vec<String> {
    let mode = opts.mode.name();
    let mut args = vec![
        "--instance".into(),
        instance.to_string(),
        "--session".into(),
        session.to_string(),
        "--mode".into(),
        mode.into(),
        "--out".into(),
        dir.join("trace.rrd").display().to_string(),
        "--status".into(),
        dir.join("viewer.json").display().to_string(),
        "--controller-every-ticks".into(),
        controller_every_ticks.to_string(),
        "--recording-name".into(),
        viewer::trace::recording_name(
            &spec.scenario,
            &spec.controller,
            mode,
            &crate::ui::timestamp(),
        ),
    ];
    if let Some(url) = &opts.live {
        args.extend(["--live".into(), url.clone()]);
    }
    if !viewer::trace::footer_for(spec.drive.duration_s) {
        args.push("--no-footer".into());
    }
    if !spec.trace.figure_copies {
        args.push("--no-figure-copies".into());
    }
    args
}

/// Every port connected before the start: sensors (actuator, controller,
/// viewer, ...), plant state (viewer, rig), control (all four). External
/// processes (if any) must have their ports too, within --connect-timeout.
/// When they do not, every child is stopped and the error says why (for
/// an external process, what it should have opened: `connect_json`).
fn wait_ready(
    bus: &Bus,
    control_pub: &services::TopicPublisher<RigControl>,
    procs: &mut [Proc],
    opts: &RunOptions,
    connect_json: Option<&Path>,
) -> anyhow::Result<()> {
    let ext = &opts.external;
    let sensor_subs = external::expected_sensor_subscribers(ext);
    let ready_timeout = if ext.is_empty() {
        Duration::from_secs(30)
    } else {
        Duration::from_secs_f64(opts.connect_timeout_s)
    };
    let ready = wait_until(ready_timeout, procs, || {
        let sensors = subscribers_of::<topic::PlantSensors>(bus);
        let state = subscribers_of::<topic::PlantState>(bus);
        let control = subscribers_of::<topic::RigControl>(bus);
        let actuator = subscribers_of::<topic::ActuatorState>(bus);
        let _ = control_pub.update_connections();
        sensors >= sensor_subs
            && state >= 2
            && control >= 4
            && actuator >= 2
            && external::connected(bus, ext)
    });
    let Err(e) = ready else { return Ok(()) };
    for p in procs.iter_mut() {
        p.signal(libc::SIGTERM);
        p.finish(Duration::from_millis(500));
    }
    if let (Some(path), true) = (connect_json, matches!(e, NotReady::Timeout(_))) {
        return Err(external::not_connected_error(
            ext,
            opts.connect_timeout_s,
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

/// A fresh session id: odd, never 0, different for every run and process.
pub fn new_session_id() -> u64 {
    (now_ns() ^ ((std::process::id() as u64) << 32)) | 1
}

/// `--remote-listen`: serves the run's ECU services on the address (before
/// anything is spawned: an address this host cannot listen on is bad input).
fn serve_remote(
    r: &super::RemoteListen,
    instance: &str,
    session: u64,
    opts: &RunOptions,
    spec: &RunSpec,
    spec_path: &Path,
    controller_period_ns: u64,
) -> anyhow::Result<hil_remote::rig_side::RigBridge> {
    use hil_remote::rig_side::{RigBridge, RigServe};
    // Realtime with SCHED_FIFO loops: the bridge's path between the
    // actuator and the ECU (on both hosts).
    let rt_priority = spec
        .timing
        .rt_priority
        .filter(|_| opts.mode == crate::spec::Mode::Realtime)
        .map(hil_remote::rtprio::bridge_priority);
    let run_json = std::fs::read_to_string(spec_path)
        .map_err(|e| anyhow::anyhow!("{}: {e}", spec_path.display()))?;
    let bridge = RigBridge::serve(RigServe {
        endpoint: r.endpoint,
        zenoh_config: r.zenoh_config.clone(),
        instance: instance.into(),
        session,
        lockstep: opts.mode == crate::spec::Mode::Lockstep,
        welcome: hil_remote::hello::Welcome {
            abi_version: hil_core::msg::ABI_VERSION,
            session_id: session,
            mode: opts.mode.name().into(),
            run_json,
            scenario_controller: r.scenario_controller.clone(),
            plant_period_ns: services::PLANT_PERIOD_NS,
            controller_period_ns,
            connect_timeout_s: opts.connect_timeout_s,
            bridge_rt_priority: rt_priority,
        },
        poll: Duration::from_micros(r.poll_us),
        rt_priority,
    })
    .map_err(|e| bad(format!("--remote-listen {}: {e}", r.endpoint)))?;
    // Also under --quiet: someone has to start the other side.
    eprintln!(
        "rig: serving the ECU's bus on {} ({}); on the ECU host run:\n  rig remote --connect {} --session {session} --out DIR [--ecu]",
        r.endpoint,
        hil_remote::TRANSPORT,
        r.endpoint
    );
    Ok(bridge)
}

/// Subscribers now connected to topic `T` (0 while it does not exist).
fn subscribers_of<T: services::Topic>(bus: &Bus) -> usize {
    bus.topic::<T>()
        .map(|t| t.dynamic_config().number_of_subscribers())
        .unwrap_or(0)
}

/// Polls `ready` until it holds; fails when a child exits, on Ctrl-C or after `timeout`.
fn wait_until(
    timeout: Duration,
    procs: &mut [Proc],
    mut ready: impl FnMut() -> bool,
) -> Result<(), NotReady> {
    let t0 = Instant::now();
    loop {
        if ready() {
            return Ok(());
        }
        for p in procs.iter_mut() {
            if let Some(st) = p.poll() {
                return Err(NotReady::Exited {
                    process: p.name.to_string(),
                    how: describe(&st),
                });
            }
        }
        if hil_bus::shutdown::requested() {
            return Err(NotReady::Interrupted);
        }
        if t0.elapsed() > timeout {
            return Err(NotReady::Timeout(timeout.as_secs()));
        }
        std::thread::sleep(Duration::from_millis(5));
    }
}

/// Why the rig did not come up.
#[derive(Debug, thiserror::Error)]
enum NotReady {
    #[error("{process} exited during start-up ({how})")]
    Exited { process: String, how: String },
    #[error("interrupted")]
    Interrupted,
    #[error("ports not connected within {0} s")]
    Timeout(u64),
}
