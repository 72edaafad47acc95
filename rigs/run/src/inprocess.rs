//! Mode `inprocess`: plant (1 kHz), actuator (1 kHz) and controller (every
//! `controller_period_ticks`, 100 Hz by default) stepped in one thread with
//! no IPC. The tasks, their typed inputs and the links (with the visibility
//! rule) are the ones the processes use (`hil_core::schedule`); only the
//! transport differs, so a lockstep run over iceoryx2 gives bit-identical
//! signals. The tick order is documented in `hil_core::schedule`.

use actuator_model::task::ActuatorTask;
use controller_rt::task::ControllerTask;
use hil_core::msg::HasHeader;
use hil_core::per_topic::{PerTopic, Same, TopicPayload, WithSlot};
use hil_core::schedule::Arrival;
use hil_core::system::{Message, System, Transport};
use hil_core::topology::{TaskId, Topology};
use plant_fmu::import::FmuSource;
/// The plant model of a run's system (the rig's driveline or an FMU).
pub use plant_fmu::AnyPlant;
use plant_rt::PlantTask;

use crate::spec::RunSpec;
use crate::trace::RunTrace;

/// The three tasks of a run, built from its spec.
pub type RunSystem = System<PlantTask<AnyPlant>, ActuatorTask, ControllerTask>;

/// The system of `spec` with every task in this process, on `topology`
/// (`None`: the standard links with the spec's ECU period).
pub fn system(
    spec: &RunSpec,
    session_id: u64,
    topology: Option<Topology>,
) -> anyhow::Result<RunSystem> {
    let controller = controller_task(spec)?;
    let topology = match topology {
        Some(t) => t,
        None => spec
            .topology(spec.params.sim.tick_s)
            .map_err(anyhow::Error::msg)?,
    };
    System::new(
        topology,
        &spec.links,
        spec.params.sim.tick_s,
        session_id,
        Some(plant_task(spec, session_id)?),
        Some(actuator_task(spec)?),
        Some(controller),
    )
    .map_err(anyhow::Error::msg)
}

/// The system of a process that runs only `task` of `spec`, on `topology`
/// (the other slots empty: only its inbound links take messages).
pub fn process_system(
    spec: &RunSpec,
    session_id: u64,
    topology: Topology,
    task: TaskId,
) -> anyhow::Result<RunSystem> {
    let only = |t: TaskId| task == t;
    System::new(
        topology,
        &spec.links,
        spec.params.sim.tick_s,
        session_id,
        only(TaskId::Plant)
            .then(|| plant_task(spec, session_id))
            .transpose()?,
        only(TaskId::Actuator)
            .then(|| actuator_task(spec))
            .transpose()?,
        only(TaskId::Controller)
            .then(|| controller_task(spec))
            .transpose()?,
    )
    .map_err(anyhow::Error::msg)
}

/// The run's plant: the rig's driveline, or the FMU its `[plant]` names
/// (already checked when the spec was resolved).
fn plant_task(spec: &RunSpec, session_id: u64) -> anyhow::Result<PlantTask<AnyPlant>> {
    let fmu = FmuSource::of(&spec.plant);
    let (task, _warnings) =
        plant_fmu::plant_task(&spec.params, &spec.drive, fmu.as_ref(), session_id)?;
    Ok(task)
}

fn actuator_task(spec: &RunSpec) -> anyhow::Result<ActuatorTask> {
    ActuatorTask::new(&spec.actuator, spec.params.clutch.nominal_clamp_force_n)
        .map_err(anyhow::Error::msg)
}

fn controller_task(spec: &RunSpec) -> anyhow::Result<ControllerTask> {
    ControllerTask::new(
        spec.kind(),
        &spec.controller_params,
        &spec.params,
        spec.drive.gear,
    )
    .map_err(anyhow::Error::msg)
}

/// Run the scenario in one thread. Deterministic: the same spec gives the
/// same trace, bit for bit.
pub fn run(spec: &RunSpec, session_id: u64) -> anyhow::Result<RunTrace> {
    run_on(spec, session_id, None)
}

/// [`run`] on another topology (a test's changed link lags). A plant
/// model that could not step is an error here ([`run_recorded`] keeps the
/// trace up to it).
pub fn run_on(
    spec: &RunSpec,
    session_id: u64,
    topology: Option<Topology>,
) -> anyhow::Result<RunTrace> {
    match run_recorded(spec, session_id, topology)? {
        (trace, None) => Ok(trace),
        (_, Some(failure)) => Err(anyhow::anyhow!(failure)),
    }
}

/// The run's trace, and why the plant's model stopped before the end if it
/// did (the trace then ends at that tick).
pub fn run_recorded(
    spec: &RunSpec,
    session_id: u64,
    topology: Option<Topology>,
) -> anyhow::Result<(RunTrace, Option<String>)> {
    let mut system = system(spec, session_id, topology)?;
    let ticks = system.plant.as_ref().map_or(0, |p| p.total_ticks()) as usize;
    let per_ecu = system.topology().controller_period_ticks as usize;
    let mut memory = InMemory {
        trace: RunTrace(PerTopic {
            plant: Vec::with_capacity(ticks),
            sensors: Vec::with_capacity(ticks),
            actuator: Vec::with_capacity(ticks),
            command: Vec::with_capacity(ticks / per_ecu + 1),
            controller: Vec::with_capacity(ticks / per_ecu + 1),
        }),
        seq: Numbering::default(),
    };
    let mut k = 0;
    while !system.done() {
        system.step_tick(k, &mut memory);
        k += 1;
    }
    Ok((memory.trace, system.failure()))
}

/// The in-memory transport: every message is "received" when it is sent,
/// with its own tick (the visibility rule then applies the link's lag), and
/// recorded. Every topic is numbered as the processes' publishers number
/// it, so the consumption map (`Consumed`) is the one a lockstep run records.
struct InMemory {
    trace: RunTrace,
    seq: Numbering,
}

impl Transport for InMemory {
    fn arrival(&self, _k: u64) -> Arrival {
        Arrival::Stamped
    }
    fn stamp_ns(&mut self) -> u64 {
        0
    }
    fn publish(&mut self, msg: &mut Message) {
        self.seq.number(msg);
        self.trace.push(*msg);
    }
}

/// A sender's own count on one topic (what `runner::CountedPublisher`
/// writes into `header.seq`).
#[derive(Debug, Clone, Copy, Default)]
pub struct Seq(u64);

impl Seq {
    /// `v` with the next number in its header.
    pub fn number<T: HasHeader>(&mut self, mut v: T) -> T {
        v.header_mut().seq = self.0 as u32;
        self.0 += 1;
        v
    }
}

/// One [`Seq`] per topic.
#[derive(Debug, Clone, Copy, Default)]
pub struct Numbering(PerTopic<Same<Seq>>);

impl Numbering {
    /// Number `msg` where it is, on its topic's count.
    pub fn number(&mut self, msg: &mut Message) {
        /// Takes the next number of the message's topic.
        struct Next;
        impl WithSlot<Same<Seq>> for Next {
            type Out = ();
            fn apply<T: TopicPayload>(self, seq: &mut Seq, m: &mut T) {
                *m = seq.number(*m);
            }
        }
        self.0.with_message(msg, Next);
    }

    /// Count `T`'s topic from 0 again, as a restarted sender does.
    pub fn restart<T: TopicPayload>(&mut self) {
        *self.0.get_mut::<T>() = Seq::default();
    }
}

/// Metrics and warnings of many in-process runs, spread over the cores
/// (each run is deterministic, so the order they run in does not matter);
/// in the order of `specs`.
pub fn analyse_many(specs: &[RunSpec]) -> anyhow::Result<Vec<crate::metrics::Analysis>> {
    let threads = std::thread::available_parallelism()
        .map_or(1, |n| n.get())
        .min(specs.len().max(1));
    let next = std::sync::atomic::AtomicUsize::new(0);
    let mut done: Vec<(usize, anyhow::Result<crate::metrics::Analysis>)> =
        std::thread::scope(|scope| {
            let workers: Vec<_> = (0..threads)
                .map(|_| {
                    scope.spawn(|| {
                        let mut out = Vec::new();
                        loop {
                            let i = next.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                            let Some(spec) = specs.get(i) else { break };
                            out.push((i, run(spec, 1).map(|t| t.analyse(spec))));
                        }
                        out
                    })
                })
                .collect();
            workers
                .into_iter()
                .flat_map(|w| w.join().expect("a run panicked"))
                .collect()
        });
    done.sort_by_key(|(i, _)| *i);
    done.into_iter().map(|(_, r)| r).collect()
}
