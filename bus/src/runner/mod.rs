//! The runners: drive a process's [`System`] over iceoryx2, in realtime
//! (absolute deadlines, newest-message links, statistics, overrun policy) or
//! lockstep (tick events or spinning on the data). The tick order lives in
//! [`hil_core::topology`], the visibility rule in [`hil_core::schedule`];
//! this module only moves messages between the bus and the system.
//!
//! Every mode drives the same [`System::step_tick`]; realtime and lockstep
//! are transports over the process's [`Endpoints`]. A process `main` parses
//! its arguments, builds its task's system and calls [`run_process`].

use std::time::{Duration, Instant};

use iceoryx2::port::update_connections::UpdateConnections as _;
use iceoryx2::prelude::{EventId, PortFactory as _, ZeroCopySend};

use crate::config::{Links, LockstepWait, TimingSpec};
use crate::error::ProcessError;
use crate::process::{Control, ExitCode, ProcessArgs, ProcessOutcome, ProcessStatus, RunMode};
use crate::rt::now_ns;
use crate::services::{
    self, drain_each, events, tick_event_id, Bus, Data, EventListener, EventNotifier, EventSpec,
    TopicPublisher, TopicSubscriber, EVENT_ID_STOP, VIEWER_ACK_EVERY_TICKS,
};
use crate::timing::{IoCounters, OverrunAction};
use hil_core::alloc_count;
use hil_core::msg::{HasHeader, Header, Validate};
use hil_core::run_file::{EcuSection, RunFile};
use hil_core::schedule::Arrival;
use hil_core::system::{ActuatorSlot, ControllerSlot, Message, PlantSlot, System, Transport, Wait};
use hil_core::topology::{Stage, TaskId, Topic, Topology, STAGES};

/// How long a process waits for the rig's start time.
const START_TIMEOUT: Duration = Duration::from_secs(60);
/// How long a lockstep follower waits for its next plant tick.
const FOLLOWER_TICK_TIMEOUT: Duration = Duration::from_secs(30);

/// What a runner needs besides the system: the run's timing and periods.
#[derive(Debug, Clone)]
pub struct RunConfig {
    pub args: ProcessArgs,
    /// The task this process runs.
    pub task: TaskId,
    /// The system's tasks, links and periods (the run spec's: the standard
    /// links at its ECU period).
    pub topology: Topology,
    pub links: Links,
    pub timing: TimingSpec,
    /// Plant tick [s] (every period is in these ticks: [`Topology::period_ticks`]).
    pub tick_s: f64,
}

impl RunConfig {
    /// Everything a runner needs from the run spec (`links`, `timing`, the
    /// ECU period) for the process running `task`, on plant ticks of `tick_s`.
    pub fn new<D, P, E: EcuSection, A>(
        args: &ProcessArgs,
        run: RunFile<D, P, E, A, TimingSpec>,
        tick_s: f64,
        task: TaskId,
    ) -> Result<RunConfig, ProcessError> {
        let topology = run.topology(tick_s).map_err(|e| args.spec_error(e))?;
        Ok(RunConfig {
            args: args.clone(),
            task,
            topology,
            links: run.links,
            timing: run.timing,
            tick_s,
        })
    }

    pub fn tick_ns(&self) -> u64 {
        hil_core::run_file::tick_ns(self.tick_s)
    }
    /// This process's system: its task (the others `None`) and its links.
    pub fn system<P, A, C>(
        &self,
        plant: Option<P>,
        actuator: Option<A>,
        controller: Option<C>,
    ) -> Result<System<P, A, C>, ProcessError>
    where
        P: PlantSlot,
        A: ActuatorSlot,
        C: ControllerSlot,
    {
        System::new(
            self.topology,
            &self.links,
            self.tick_s,
            self.args.session,
            plant,
            actuator,
            controller,
        )
        .map_err(|e| self.args.spec_error(e))
    }
    /// Test hook for the overrun policy: the plant busy-waits in one chosen cycle.
    fn slow_cycle_hook(&self, kind: TaskId, tick: u64) {
        let t = &self.timing;
        if kind == TaskId::Plant && t.slow_cycle_us > 0 && tick == t.slow_cycle {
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

/// Run a process: open the bus and the endpoints its task needs, run the
/// system in the requested mode, write `status-<process>.json` next to the
/// run spec (how it ended, warnings: the rig reads this, not the log) and
/// exit with the documented code ([`ExitCode`]). Never returns.
pub fn run_process<P, A, C>(
    name: &str,
    node_name: &str,
    system: System<P, A, C>,
    cfg: RunConfig,
) -> !
where
    P: PlantSlot,
    A: ActuatorSlot,
    C: ControllerSlot,
{
    let mut system = system;
    let mut warnings = Vec::new();
    let mut sent = Vec::new();
    let result = run_system(node_name, &mut system, &cfg, &mut warnings, &mut sent);
    let failure = system.failure();
    let (status, code) = match &result {
        Ok(Finish::Done) if failure.is_some() => {
            (ProcessOutcome::ModelFailed, ExitCode::ModelFailed)
        }
        Ok(Finish::Done) => (ProcessOutcome::Done, ExitCode::Ok),
        Ok(Finish::OverrunHalt { .. }) => (ProcessOutcome::OverrunHalt, ExitCode::OverrunHalt),
        Err(_) => (ProcessOutcome::Failed, ExitCode::Failure),
    };
    let detail = match &result {
        Ok(Finish::Done) => failure.unwrap_or_default(),
        Ok(Finish::OverrunHalt { cycle, tick }) => {
            format!(
                "overrun policy \"{}\" halted the run at cycle {cycle} (tick {tick})",
                cfg.timing
                    .overrun_for(crate::config::TimedProcess::from(cfg.task))
            )
        }
        Err(e) => e.to_string(),
    };
    for w in &warnings {
        eprintln!("{name}: warning: {w}");
    }
    if let Err(e) = cfg.args.write_status(
        cfg.task.name(),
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

fn run_system<P, A, C>(
    node_name: &str,
    system: &mut System<P, A, C>,
    cfg: &RunConfig,
    warnings: &mut Vec<String>,
    sent: &mut Vec<(&'static str, u64)>,
) -> Result<Finish, ProcessError>
where
    P: PlantSlot,
    A: ActuatorSlot,
    C: ControllerSlot,
{
    let bus = Bus::open(&cfg.args.instance, node_name)?;
    let mut ep = Endpoints::open(&bus, system.topology(), cfg.task, cfg.args.session)?;
    let mut control = Control::new(&bus, cfg.args.session)?;
    let finish = match cfg.args.mode {
        RunMode::Realtime => realtime(system, &mut ep, &bus, cfg, &mut control),
        RunMode::Lockstep => lockstep(system, &mut ep, &bus, cfg, &mut control, warnings),
        RunMode::Inprocess => unreachable!("ProcessArgs::parse_from refuses --mode inprocess"),
    };
    *sent = ep.sent();
    finish
}

mod endpoints;
mod lockstep;
mod loops;
mod realtime;

use endpoints::notify;
pub use endpoints::{send, CountedPublisher, Endpoints};
pub use lockstep::{lockstep, wait_for_tick, TickWait};
pub use loops::{LockstepStats, RtLoop, WakeLogFile};
pub use realtime::realtime;
