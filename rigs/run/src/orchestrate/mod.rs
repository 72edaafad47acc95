//! Modes `realtime` and `lockstep`: the real processes over iceoryx2.
//!
//! The rig gives the run its own namespace (instance id), removes stale
//! resources of dead earlier runs, spawns plant-rt, actuator-model,
//! controller-rt and viewer (its sibling binaries), waits until every port is
//! connected, publishes the common start time, watches the children (a death
//! is noticed within one 10 ms poll), stops everything at the end, reaps its
//! children and assembles `summary.json`. It knows processes and files only.
//!
//! [`run`] is three phases: [`start`] (up to the common start time),
//! [`watch`] (the run, fault injection, the end) and [`collect`] (the
//! summary from the processes' files and the recording).

mod collect;
mod options;
mod procs;
mod start;
mod watch;

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Instant;

use hil_bus::services::{Bus, TopicPublisher, TopicSubscriber};
use hil_core::msg::TimingReport;

pub use options::{Kill, OnDeath, RemoteListen, RunOptions};
pub use procs::{describe, Proc};
pub use procs::{lock_instance, sibling, InstanceLock};
pub use start::{new_session_id, START_GRID_NS};

use crate::spec::RunSpec;
use crate::summary::{Fault, Outcome, Summary};

/// Exit code of a process loop that stopped on its overrun policy.
const OVERRUN_HALT: i32 = hil_bus::process::ExitCode::OverrunHalt as i32;
const MODEL_FAILED: i32 = hil_bus::process::ExitCode::ModelFailed as i32;

/// Run the rig. Returns the summary (already complete; the caller writes it).
pub fn run(spec: &RunSpec, dir: &Path, opts: &RunOptions) -> anyhow::Result<Summary> {
    let opts = opts.clone().validated()?;
    let mut rig = start::start(spec, dir, &opts)?;
    let watched = watch::watch(&mut rig, spec, dir, &opts)?;
    watch::stop(&mut rig);
    Ok(collect::collect(rig, watched, spec, dir))
}

/// A started rig: its lock, bus ports and children.
struct Rig {
    /// Held for the whole run; dropped last.
    lock: InstanceLock,
    cfg: iceoryx2::config::Config,
    instance: String,
    session: u64,
    mode: crate::spec::Mode,
    /// The rig's node; its ports live as long as it.
    _bus: Bus,
    control_pub: TopicPublisher<hil_core::msg::RigControl>,
    timing_sub: TopicSubscriber<TimingReport>,
    progress_sub: TopicSubscriber<hil_core::msg::PlantState>,
    observer: crate::external::Observer,
    /// `--remote-listen`: the bridge serving the ECU's services.
    remote: Option<hil_remote::rig_side::RigBridge>,
    procs: Vec<procs::Proc>,
    /// PM QoS request held for the run (see `hil_bus::rt`).
    dma_latency: Option<Result<hil_bus::rt::CpuDmaLatency, hil_bus::rt::CpuDmaLatencyError>>,
    viewer_obtained: Option<hil_bus::rt::RtObtained>,
    /// When the ports were connected.
    wall0: Instant,
    start_mono_ns: u64,
    /// Timing reports of this session, the newest per process.
    reports: BTreeMap<u32, TimingReport>,
    rejected_reports: u64,
    /// Control messages (stop) the rig could not send.
    control_failures: Vec<String>,
}

/// What [`watch::watch`] saw.
struct Watched {
    outcome: Outcome,
    faults: Vec<Fault>,
    interrupted: bool,
    sim_tick: u64,
    /// Wall time from the start until the plant exited [s].
    loop_wall_s: Option<f64>,
}
