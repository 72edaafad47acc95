//! The runners: drive any [`Task`] over iceoryx2, in realtime (absolute
//! deadlines, newest-message links, statistics, overrun policy) or lockstep
//! (plant tick events). The tick schedule and the visibility rule live in
//! [`hil_core::schedule`]; this module only moves messages between the bus and
//! the task's typed inputs and outputs ([`Ports`]).
//!
//! A process `main` parses its arguments, builds its task and calls
//! [`run_process`].

use std::time::{Duration, Instant};

use iceoryx2::port::update_connections::UpdateConnections as _;
use iceoryx2::prelude::{EventId, PortFactory as _, ZeroCopySend};

use crate::config::{Links, LockstepWait, TimingSpec};
use crate::error::ProcessError;
use crate::process::{
    Control, ExitCode, LockstepStats, ProcessArgs, ProcessOutcome, ProcessStatus, RtLoop, RunMode,
};
use crate::rt::now_ns;
use crate::services::{
    self, drain_each, events, tick_event_id, topic, Bus, EventListener, EventNotifier, EventSpec,
    TopicPublisher, TopicSubscriber, EVENT_ID_STOP, VIEWER_ACK_EVERY_TICKS,
};
use crate::timing::{IoCounters, OverrunAction};
use hil_core::alloc_count;
use hil_core::msg::{
    ActuatorState, ClutchCommand, ControllerState, HasHeader, Header, PlantState, ProcessKind,
    Sensors, Validate,
};
use hil_core::schedule::{
    ActuatorIn, ActuatorInbound, Arrival, ControllerIn, ControllerInbound, ControllerOut, PlantIn,
    PlantInbound, PlantOut, Task,
};

/// How long a process waits for the rig's start time.
const START_TIMEOUT: Duration = Duration::from_secs(60);
/// How long a lockstep follower waits for its next plant tick.
const FOLLOWER_TICK_TIMEOUT: Duration = Duration::from_secs(30);
/// How long the lockstep plant waits for the actuator's state of a tick.
const ACTUATOR_TIMEOUT: Duration = Duration::from_secs(10);
/// How long the lockstep plant waits for the ECU before going on without it.
const CONTROLLER_TIMEOUT: Duration = Duration::from_secs(2);

/// What a runner needs besides the task: the run's timing and periods.
#[derive(Debug, Clone)]
pub struct RunConfig {
    pub args: ProcessArgs,
    pub links: Links,
    pub timing: TimingSpec,
    /// Plant tick [s] (every period below is in these ticks).
    pub tick_s: f64,
    /// This task's period in plant ticks (plant 1, actuator 1, ECU 10 by default).
    pub period_ticks: u64,
    /// The ECU's period in plant ticks (the lockstep leader waits for it).
    pub controller_period_ticks: u64,
}

impl RunConfig {
    pub fn tick_ns(&self) -> u64 {
        (self.tick_s * 1e9).round() as u64
    }
    /// Test hook for the overrun policy: the plant busy-waits in one chosen cycle.
    fn slow_cycle_hook(&self, kind: ProcessKind, tick: u64) {
        let t = &self.timing;
        if kind == ProcessKind::Plant && t.slow_cycle_us > 0 && tick == t.slow_cycle {
            let until = now_ns() + t.slow_cycle_us * 1000;
            while now_ns() < until {
                std::hint::spin_loop();
            }
        }
    }
}

/// How a run ended (mapped to the process exit code).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Finish {
    /// The scenario ended or the rig asked to stop.
    Done,
    /// The overrun policy stopped the run at this cycle / plant tick.
    OverrunHalt { cycle: u64, tick: u64 },
}

/// The bus side of one task: its publishers, subscribers and inbound links.
pub trait Ports: Sized {
    type Sample: Copy;
    type Inputs: Copy;
    type Outputs: Copy;
    const KIND: ProcessKind;
    /// Lockstep: the event this process acknowledges a tick on (none for the leader).
    const DONE_EVENT: Option<EventSpec>;
    /// Lockstep followers: the event the plant wakes this process with.
    const TICK_EVENT: EventSpec = events::PLANT_TICK;

    fn open(bus: &Bus, cfg: &RunConfig) -> Result<Self, ProcessError>;
    /// Connect to every peer now, outside the measured loop (the first
    /// receive/send would otherwise open shared memory inside cycle 0).
    fn connect(&mut self);
    /// Drain every subscriber into its inbound link. Real-time safe.
    fn receive(&mut self, arrival: Arrival, io: &mut IoCounters);
    /// The inputs visible at `tick`. Real-time safe.
    fn inputs(&mut self, tick: u64) -> Self::Inputs;
    fn publish_sample(&mut self, sample: &Self::Sample, io: &mut IoCounters);
    /// `missed`: the previous cycle missed its deadline (trace marker).
    fn publish(&mut self, out: &Self::Outputs, missed: bool, io: &mut IoCounters);
    /// Header of the newest message published (stamps timing reports).
    fn header(&self) -> Header;
    /// Messages sent so far per data topic (the sender's own count).
    fn sent(&self) -> Vec<(&'static str, u64)>;
    /// Realtime: the tick (in the plant's time base) the task steps at, once
    /// its inputs are taken. The plant counts its own ticks (after a skipped
    /// cycle it lags the wall clock); the ECU stamps its step with the tick
    /// of the sample it answers, so its outputs line up with the plant's
    /// time even when the plant lags. Default: the wall tick.
    fn task_tick(&self, wall_tick: u64) -> u64 {
        wall_tick
    }
    /// Lockstep followers: the tick of the newest sensor sample received
    /// (the plant's clock), `None` before the first.
    fn newest_tick(&self) -> Option<u64> {
        None
    }
    /// Lockstep followers: how this process waits for its ticks, given
    /// `[timing] lockstep_wait`. Default: as configured.
    fn lockstep_wait(configured: LockstepWait) -> LockstepWait {
        configured
    }
    /// Sensor-to-actuation latency these inputs complete [ns] (the plant's).
    fn e2e_latency_ns(&mut self, _inputs: &Self::Inputs, _now_ns: u64) -> Option<u64> {
        None
    }
    /// Lockstep role: followers wait for plant ticks; the plant overrides this.
    fn run_lockstep<T>(
        &mut self,
        bus: &Bus,
        task: &mut T,
        cfg: &RunConfig,
        control: &mut Control,
        warnings: &mut Vec<String>,
    ) -> Result<Finish, ProcessError>
    where
        T: Task<Sample = Self::Sample, Inputs = Self::Inputs, Outputs = Self::Outputs>,
    {
        let _ = warnings;
        lockstep_follower(self, bus, task, cfg, control)
    }
}

/// Run a process: open the bus and ports, run the task in the requested
/// mode, write `status-<process>.json` next to the run spec (how it ended,
/// warnings: the rig reads this, not the log) and exit with the documented
/// code ([`ExitCode`]). Never returns.
pub fn run_process<P, T>(name: &str, node_name: &str, task: T, cfg: RunConfig) -> !
where
    P: Ports,
    T: Task<Sample = P::Sample, Inputs = P::Inputs, Outputs = P::Outputs>,
{
    let mut task = task;
    let mut warnings = Vec::new();
    let mut sent = Vec::new();
    let result = run_ports::<P, T>(node_name, &mut task, &cfg, &mut warnings, &mut sent);
    let (status, code) = match &result {
        Ok(Finish::Done) => (ProcessOutcome::Done, ExitCode::Ok),
        Ok(Finish::OverrunHalt { .. }) => (ProcessOutcome::OverrunHalt, ExitCode::OverrunHalt),
        Err(_) => (ProcessOutcome::Failed, ExitCode::Failure),
    };
    let detail = match &result {
        Ok(Finish::Done) => String::new(),
        Ok(Finish::OverrunHalt { cycle, tick }) => {
            format!(
                "overrun policy \"{}\" halted the run at cycle {cycle} (tick {tick})",
                cfg.timing
                    .overrun_for(crate::config::TimedProcess::from(P::KIND))
            )
        }
        Err(e) => e.to_string(),
    };
    for w in &warnings {
        eprintln!("{name}: warning: {w}");
    }
    if let Err(e) = cfg.args.write_status(
        P::KIND.name(),
        &ProcessStatus {
            outcome: status,
            detail: detail.clone(),
            warnings,
            sent: sent.into_iter().map(|(t, n)| (t.to_string(), n)).collect(),
        },
    ) {
        eprintln!("{name}: warning: {e}");
    }
    if code != ExitCode::Ok {
        eprintln!("{name}: {detail}");
    }
    std::process::exit(code as i32)
}

fn run_ports<P, T>(
    node_name: &str,
    task: &mut T,
    cfg: &RunConfig,
    warnings: &mut Vec<String>,
    sent: &mut Vec<(&'static str, u64)>,
) -> Result<Finish, ProcessError>
where
    P: Ports,
    T: Task<Sample = P::Sample, Inputs = P::Inputs, Outputs = P::Outputs>,
{
    let bus = Bus::open(&cfg.args.instance, node_name)?;
    let mut ports = P::open(&bus, cfg)?;
    let mut control = Control::new(&bus, cfg.args.session)?;
    let finish = match cfg.args.mode {
        RunMode::Realtime => realtime(&mut ports, &bus, task, cfg, &mut control),
        RunMode::Lockstep => ports.run_lockstep(&bus, task, cfg, &mut control, warnings),
        RunMode::Inprocess => unreachable!("ProcessArgs::parse_from refuses --mode inprocess"),
    };
    *sent = ports.sent();
    finish
}

mod lockstep;
mod ports;
mod realtime;

pub use lockstep::{lockstep_follower, lockstep_leader, wait_for_tick, TickWait};
use ports::notify;
pub use ports::{send, ActuatorPorts, ControllerPorts, CountedPublisher, PlantPorts};
pub use realtime::realtime;
