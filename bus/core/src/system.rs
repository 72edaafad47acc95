//! The system, built once: the tasks of one process (all three in-process,
//! one per process over the bus) with their inbound links, stepped by one
//! [`System::step_tick`] that walks the topology's schedule
//! ([`crate::topology`]) over a small [`Transport`].
//!
//! A transport is what differs between the modes: how a published message
//! reaches the other processes, how this process waits for a peer's stage
//! (lockstep), and whether arrivals are timed by the message's own tick
//! (in-process, lockstep) or by the tick they were drained at (realtime).
//! Everything else — which stage runs when, which link a message enters,
//! which tick a task steps at — is here, once.

use crate::error::FieldError;
use crate::link::Links;
use crate::msg::{ActuatorState, ClutchCommand, ControllerState, Header, PlantState, Sensors};
use crate::schedule::{
    ActuatorIn, ActuatorInbound, Arrival, ControllerIn, ControllerInbound, ControllerOut, PlantIn,
    PlantInbound, PlantOut, Task,
};
use crate::topology::{LinkId, Schedule, Stage, TaskId, Topic, Topology};

/// One message on one topic (every topic's payload is `Copy`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Message {
    Sensors(Sensors),
    PlantState(PlantState),
    ActuatorState(ActuatorState),
    Command(ClutchCommand),
    ControllerState(ControllerState),
}

impl Message {
    pub fn topic(&self) -> Topic {
        match self {
            Message::Sensors(_) => Topic::Sensors,
            Message::PlantState(_) => Topic::PlantState,
            Message::ActuatorState(_) => Topic::ActuatorState,
            Message::Command(_) => Topic::Command,
            Message::ControllerState(_) => Topic::ControllerState,
        }
    }
    pub fn header(&self) -> &Header {
        use crate::msg::HasHeader as _;
        match self {
            Message::Sensors(m) => m.header(),
            Message::PlantState(m) => m.header(),
            Message::ActuatorState(m) => m.header(),
            Message::Command(m) => m.header(),
            Message::ControllerState(m) => m.header(),
        }
    }
    pub fn header_mut(&mut self) -> &mut Header {
        use crate::msg::HasHeader as _;
        match self {
            Message::Sensors(m) => m.header_mut(),
            Message::PlantState(m) => m.header_mut(),
            Message::ActuatorState(m) => m.header_mut(),
            Message::Command(m) => m.header_mut(),
            Message::ControllerState(m) => m.header_mut(),
        }
    }
    /// The trace's overrun marker (`overrun = 1`: the producer's previous
    /// cycle missed its deadline), for the messages that carry one.
    pub fn set_overrun(&mut self, missed: bool) {
        match self {
            Message::PlantState(m) => m.overrun = missed as u32,
            Message::ActuatorState(m) => m.overrun = missed as u32,
            Message::ControllerState(m) => m.overrun = missed as u32,
            Message::Sensors(_) | Message::Command(_) => {}
        }
    }
}

/// What waiting for a peer's stage gave.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Wait {
    /// Its outputs of the tick have been published.
    Ready,
    /// The run is over (the rig asked to stop, or the leader ended it).
    Stop,
    /// The peer stopped answering: go on without waiting for it again.
    Gone,
}

/// How messages move between this process's tasks and the others'.
/// Every method is real-time safe in every implementation.
pub trait Transport {
    /// How this tick's arrivals are timed.
    fn arrival(&self, k: u64) -> Arrival;
    /// The CLOCK_MONOTONIC stamp [ns] of a stage's outputs (0 in-process).
    fn stamp_ns(&mut self) -> u64;
    /// A local stage published `msg`: number it (`header.seq`, the sender's
    /// own count), mark it, send it to the other processes.
    fn publish(&mut self, msg: &mut Message);
    /// A local stage of tick `k` has published everything it publishes.
    fn stage_done(&mut self, _stage: Stage, _k: u64) {}
    /// Wait until the remote `stage` of tick `k` has published (lockstep);
    /// whatever arrives meanwhile goes to `sink`.
    fn wait_for(&mut self, _stage: Stage, _k: u64, _sink: &mut dyn FnMut(Message)) -> Wait {
        Wait::Ready
    }
    /// Hand every message that reached this process since the last call to `sink`.
    fn receive(&mut self, _sink: &mut dyn FnMut(Message)) {}
}

/// A task that fits the system's plant slot (what every driver's bounds
/// say once, instead of restating the three associated types).
pub trait PlantSlot: Task<Sample = Sensors, Inputs = PlantIn, Outputs = PlantOut> {}
impl<T: Task<Sample = Sensors, Inputs = PlantIn, Outputs = PlantOut>> PlantSlot for T {}
/// A task that fits the actuator slot.
pub trait ActuatorSlot: Task<Sample = (), Inputs = ActuatorIn, Outputs = ActuatorState> {}
impl<T: Task<Sample = (), Inputs = ActuatorIn, Outputs = ActuatorState>> ActuatorSlot for T {}
/// A task that fits the ECU slot.
pub trait ControllerSlot:
    Task<Sample = (), Inputs = ControllerIn, Outputs = ControllerOut>
{
}
impl<T: Task<Sample = (), Inputs = ControllerIn, Outputs = ControllerOut>> ControllerSlot for T {}

/// What one tick did.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TickReport {
    /// Sensor-to-actuation latency completed this tick [ns]: the plant
    /// applied a clamp force answering a new command (stamped modes only).
    pub e2e_latency_ns: Option<u64>,
    /// A local task stepped.
    pub stepped: bool,
    /// A peer stopped answering this tick (`Wait::Gone`).
    pub gone: Option<TaskId>,
}

/// The tasks of this process, their inbound links, the schedule.
pub struct System<P, A, C> {
    topology: Topology,
    schedule: Schedule,
    pub plant: Option<P>,
    pub actuator: Option<A>,
    pub controller: Option<C>,
    plant_in: PlantInbound,
    actuator_in: ActuatorInbound,
    controller_in: ControllerInbound,
    /// Remote tasks no longer waited for.
    gone: [bool; 3],
    /// The tick the plant steps at (its own count: its last sample's).
    plant_tick: u64,
    /// Plant samples taken (the plant's next tick: it counts from 0).
    plant_samples: u64,
    last_command_stamp_ns: u64,
}

impl<P, A, C> System<P, A, C>
where
    P: PlantSlot,
    A: ActuatorSlot,
    C: ControllerSlot,
{
    /// The system with the tasks given (`None`: that task runs in another
    /// process) and every inbound link from `links`' faults and the
    /// topology's lags. Errors name the `links.*` key.
    pub fn new(
        topology: Topology,
        links: &Links,
        tick_s: f64,
        session_id: u64,
        plant: Option<P>,
        actuator: Option<A>,
        controller: Option<C>,
    ) -> Result<Self, FieldError> {
        Ok(System {
            schedule: topology.schedule()?,
            plant_in: PlantInbound::new(&topology, links, tick_s)?,
            actuator_in: ActuatorInbound::new(&topology, links, tick_s, session_id)?,
            controller_in: ControllerInbound::new(&topology, links, tick_s, session_id)?,
            topology,
            plant,
            actuator,
            controller,
            gone: [false; 3],
            plant_tick: 0,
            plant_samples: 0,
            last_command_stamp_ns: 0,
        })
    }

    /// The plant's own tick at its next step (it lags the wall clock in
    /// realtime after a skipped cycle).
    pub fn next_plant_tick(&self) -> u64 {
        self.plant_samples
    }

    pub fn topology(&self) -> &Topology {
        &self.topology
    }
    pub fn schedule(&self) -> &Schedule {
        &self.schedule
    }

    /// The task runs in this process.
    pub fn is_local(&self, task: TaskId) -> bool {
        match task {
            TaskId::Plant => self.plant.is_some(),
            TaskId::Actuator => self.actuator.is_some(),
            TaskId::Controller => self.controller.is_some(),
        }
    }

    /// This process runs the tick's first stage: it sets the pace (lockstep
    /// leader) and waits, at the end of each tick, for every peer due.
    pub fn leads(&self) -> bool {
        self.is_local(self.schedule.stages[0].task())
    }

    /// Why a local task stopped early ([`Task::failure`]), if one did.
    pub fn failure(&self) -> Option<String> {
        self.plant.as_ref().and_then(|p| p.failure())
    }

    /// A local task has nothing left to do (the plant's scenario ended).
    pub fn done(&self) -> bool {
        self.plant.as_ref().is_some_and(|p| p.done())
            || self.actuator.as_ref().is_some_and(|a| a.done())
            || self.controller.as_ref().is_some_and(|c| c.done())
    }

    /// A message reached this process: into every local link on its topic.
    /// Real-time safe.
    pub fn accept(&mut self, arrival: Arrival, msg: &Message) {
        let topic = msg.topic();
        for i in 0..self.topology.links.len() {
            let l = &self.topology.links[i];
            if l.topic != topic || !self.is_local(l.to) {
                continue;
            }
            match (l.id, msg) {
                (LinkId::SensorsController, Message::Sensors(s)) => {
                    self.controller_in.accept(arrival, *s)
                }
                (LinkId::SensorsActuator, Message::Sensors(s)) => {
                    self.actuator_in.see_sensors(s.header)
                }
                (LinkId::ActuatorPlant, Message::ActuatorState(a)) => {
                    self.plant_in.actuator.accept(arrival, *a)
                }
                (LinkId::ControllerActuator, Message::Command(c)) => {
                    self.actuator_in.command.accept(arrival, *c)
                }
                (LinkId::ControllerPlant, Message::Command(c)) => {
                    self.plant_in.command.accept(arrival, *c)
                }
                // A link whose topic has no receiving end of that type.
                _ => {}
            }
        }
    }

    /// One plant tick `k`: every local stage due at `k`, in the schedule's
    /// order, each after the remote stages it reads at lag 0 (and, leading,
    /// every remote stage due at `k` before returning). `None`: the run is
    /// over (a wait said stop). Real-time safe.
    pub fn step_tick<T: Transport>(&mut self, k: u64, t: &mut T) -> Option<TickReport> {
        let arrival = t.arrival(k);
        let topology = self.topology;
        let mut report = TickReport::default();
        let mut awaited = [false; 4];
        for (i, stage) in self.schedule.stages.into_iter().enumerate() {
            let task = stage.task();
            if !topology.due(task, k) || !self.is_local(task) {
                continue;
            }
            if let Stage::Step(_) = stage {
                for p in topology.zero_lag_producers(stage) {
                    let j = self.stage_index(p);
                    if !self.is_local(p.task()) && !awaited[j] {
                        awaited[j] = true;
                        self.await_stage(p, k, arrival, t, &mut report)?;
                    }
                }
                t.receive(&mut |m| self.accept(arrival, &m));
            }
            self.run_stage(stage, k, arrival, t, &mut report);
            t.stage_done(stage, k);
            awaited[i] = true;
        }
        if self.leads() {
            for (j, stage) in self.schedule.stages.into_iter().enumerate() {
                if !awaited[j] && !self.is_local(stage.task()) {
                    self.await_stage(stage, k, arrival, t, &mut report)?;
                }
            }
        }
        Some(report)
    }

    fn stage_index(&self, s: Stage) -> usize {
        self.schedule
            .stages
            .iter()
            .position(|x| *x == s)
            .unwrap_or(0)
    }

    fn await_stage<T: Transport>(
        &mut self,
        stage: Stage,
        k: u64,
        arrival: Arrival,
        t: &mut T,
        report: &mut TickReport,
    ) -> Option<()> {
        let task = stage.task();
        if self.gone[task.index()] || !self.topology.due(task, k) {
            return Some(());
        }
        match t.wait_for(stage, k, &mut |m| self.accept(arrival, &m)) {
            Wait::Ready => Some(()),
            Wait::Stop => None,
            Wait::Gone => {
                self.gone[task.index()] = true;
                report.gone = Some(task);
                Some(())
            }
        }
    }

    fn run_stage<T: Transport>(
        &mut self,
        stage: Stage,
        k: u64,
        arrival: Arrival,
        t: &mut T,
        report: &mut TickReport,
    ) {
        match stage {
            Stage::Sample(TaskId::Plant) => {
                let Some(plant) = self.plant.as_mut() else {
                    return;
                };
                let s = plant.sample(k, t.stamp_ns());
                self.plant_tick = s.header.tick;
                self.plant_samples += 1;
                self.publish(arrival, t, Message::Sensors(s));
            }
            Stage::Sample(_) => {}
            Stage::Step(TaskId::Plant) => {
                let inputs = self.plant_in.inputs(k);
                let now = t.stamp_ns();
                report.e2e_latency_ns = self.e2e_latency_ns(&inputs, now);
                let Some(plant) = self.plant.as_mut() else {
                    return;
                };
                // The plant integrates one tick per step, on its own count.
                let out = plant.step(self.plant_tick, &inputs, now);
                report.stepped = true;
                self.publish(arrival, t, Message::PlantState(out.state));
            }
            Stage::Step(TaskId::Actuator) => {
                let inputs = self.actuator_in.inputs(k);
                let now = t.stamp_ns();
                let Some(actuator) = self.actuator.as_mut() else {
                    return;
                };
                let out = actuator.step(k, &inputs, now);
                report.stepped = true;
                self.publish(arrival, t, Message::ActuatorState(out));
            }
            Stage::Step(TaskId::Controller) => {
                let inputs = self.controller_in.inputs(k);
                // Realtime: the ECU stamps its step with the tick of the
                // sample it answers, so its outputs line up with the plant's
                // time even when the plant lags the wall clock.
                let tick = match arrival {
                    Arrival::Drained { .. } => inputs.sensors.map_or(k, |d| d.value.header.tick),
                    Arrival::Stamped => k,
                };
                let now = t.stamp_ns();
                let Some(controller) = self.controller.as_mut() else {
                    return;
                };
                let out = controller.step(tick, &inputs, now);
                report.stepped = true;
                self.publish(arrival, t, Message::Command(out.command));
                if let Some(state) = out.state {
                    self.publish(arrival, t, Message::ControllerState(state));
                }
            }
        }
    }

    /// Out through the transport (which numbers it), then into the local links.
    fn publish<T: Transport>(&mut self, arrival: Arrival, t: &mut T, mut msg: Message) {
        t.publish(&mut msg);
        self.accept(arrival, &msg);
    }

    /// Plant sample → the clamp force answering it applied: once per new command.
    fn e2e_latency_ns(&mut self, inputs: &PlantIn, now_ns: u64) -> Option<u64> {
        let stamp = inputs.actuator?.value.command_stamp_ns;
        if stamp == 0 || stamp == self.last_command_stamp_ns || now_ns == 0 {
            return None;
        }
        self.last_command_stamp_ns = stamp;
        Some(now_ns.saturating_sub(stamp))
    }
}

/// Stand-ins for the tasks another process runs: a [`System`] of one
/// process holds `None` of them, so none is ever constructed or stepped.
pub mod remote {
    use super::*;

    macro_rules! remote_task {
        ($name:ident, $kind:ident, $sample:ty, $inputs:ty, $outputs:ty) => {
            #[doc = concat!("The ", stringify!($kind), " task when it runs in another process.")]
            #[derive(Debug)]
            pub enum $name {}
            impl Task for $name {
                type Sample = $sample;
                type Inputs = $inputs;
                type Outputs = $outputs;
                const KIND: TaskId = TaskId::$kind;
                fn sample(&mut self, _: u64, _: u64) -> $sample {
                    match *self {}
                }
                fn step(&mut self, _: u64, _: &$inputs, _: u64) -> $outputs {
                    match *self {}
                }
            }
        };
    }
    remote_task!(Plant, Plant, Sensors, PlantIn, PlantOut);
    remote_task!(Actuator, Actuator, (), ActuatorIn, ActuatorState);
    remote_task!(Controller, Controller, (), ControllerIn, ControllerOut);
}

/// The system of a process that runs only the plant.
pub type PlantProcess<P> = System<P, remote::Actuator, remote::Controller>;
/// The system of a process that runs only the actuator.
pub type ActuatorProcess<A> = System<remote::Plant, A, remote::Controller>;
/// The system of a process that runs only the ECU.
pub type ControllerProcess<C> = System<remote::Plant, remote::Actuator, C>;

impl<P, A, C> System<P, A, C>
where
    P: PlantSlot,
    A: ActuatorSlot,
    C: ControllerSlot,
{
    /// What the plant's inbound links hold for a step at `k` (`rig replay`
    /// steps each task itself, at its recorded tick). Real-time safe.
    pub fn plant_inputs(&mut self, k: u64) -> PlantIn {
        self.plant_in.inputs(k)
    }
    /// What the actuator's inbound links hold for a step at `k`.
    pub fn actuator_inputs(&mut self, k: u64) -> ActuatorIn {
        self.actuator_in.inputs(k)
    }
    /// What the ECU's inbound links hold for a step at `k`.
    pub fn controller_inputs(&mut self, k: u64) -> ControllerIn {
        self.controller_in.inputs(k)
    }

    /// The one task this process runs (a process runs exactly one).
    pub fn local_task(&self) -> Option<TaskId> {
        let mut local = TaskId::ALL.into_iter().filter(|t| self.is_local(*t));
        match (local.next(), local.next()) {
            (Some(t), None) => Some(t),
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::link::LinkFaults;

    /// A plant whose state is its tick and the inputs it saw.
    struct Counter {
        tick: u64,
        end: u64,
        seen_command: Vec<Option<u64>>,
    }
    impl Task for Counter {
        type Sample = Sensors;
        type Inputs = PlantIn;
        type Outputs = PlantOut;
        const KIND: crate::topology::TaskId = crate::topology::TaskId::Plant;
        fn sample(&mut self, _: u64, stamp_ns: u64) -> Sensors {
            let mut s = Sensors::default();
            s.header.tick = self.tick;
            s.header.sent_ns = stamp_ns;
            s
        }
        fn step(&mut self, tick: u64, inputs: &PlantIn, _: u64) -> PlantOut {
            self.seen_command
                .push(inputs.command.map(|d| d.value.header.tick));
            let mut out = PlantOut::default();
            out.state.header.tick = tick;
            self.tick += 1;
            out
        }
        fn done(&self) -> bool {
            self.tick >= self.end
        }
    }
    /// An ECU answering every sample it holds with a command of its tick.
    struct Echo;
    impl Task for Echo {
        type Sample = ();
        type Inputs = ControllerIn;
        type Outputs = ControllerOut;
        const KIND: crate::topology::TaskId = crate::topology::TaskId::Controller;
        fn sample(&mut self, _: u64, _: u64) {}
        fn step(&mut self, tick: u64, _: &ControllerIn, _: u64) -> ControllerOut {
            let mut out = ControllerOut::default();
            out.command.header.tick = tick;
            out
        }
    }
    struct Recorder(Vec<(Topic, u64)>);
    impl Transport for Recorder {
        fn arrival(&self, _: u64) -> Arrival {
            Arrival::Stamped
        }
        fn stamp_ns(&mut self) -> u64 {
            0
        }
        fn publish(&mut self, msg: &mut Message) {
            self.0.push((msg.topic(), msg.header().tick));
        }
    }

    fn run(topology: Topology) -> (Vec<Option<u64>>, Vec<(Topic, u64)>) {
        let plant = Counter {
            tick: 0,
            end: 25,
            seen_command: Vec::new(),
        };
        let mut s = System::new(
            topology,
            &Links::default(),
            0.001,
            1,
            Some(plant),
            None::<remote::Actuator>,
            Some(Echo),
        )
        .unwrap();
        let mut t = Recorder(Vec::new());
        let mut k = 0;
        while !s.done() {
            s.step_tick(k, &mut t).unwrap();
            k += 1;
        }
        (s.plant.unwrap().seen_command, t.0)
    }

    #[test]
    fn the_lag_of_a_link_is_the_topologys() {
        // Standard: the command of tick 10 reaches the plant at tick 11.
        let (seen, published) = run(Topology::standard(10));
        assert_eq!(seen[10], None);
        assert_eq!(seen[11], Some(10));
        // Published in the documented order within a tick.
        let tick10: Vec<_> = published.iter().filter(|(_, k)| *k == 10).collect();
        assert_eq!(
            tick10.iter().map(|(t, _)| *t).collect::<Vec<_>>(),
            [Topic::Sensors, Topic::PlantState, Topic::Command]
        );
        // Zero lag: the ECU runs first and the plant sees it in the same tick.
        let (seen, published) = run(Topology::standard(10).with_lag(LinkId::ControllerPlant, 0));
        assert_eq!(seen[10], Some(10));
        assert_eq!(seen[11], None);
        let tick10: Vec<_> = published.iter().filter(|(_, k)| *k == 10).collect();
        assert_eq!(
            tick10.iter().map(|(t, _)| *t).collect::<Vec<_>>(),
            [Topic::Sensors, Topic::Command, Topic::PlantState]
        );
    }

    #[test]
    fn a_link_fault_section_is_named_in_its_error() {
        let links = Links {
            controller_plant: LinkFaults {
                delay_ms: Some(-1.0),
                ..Default::default()
            },
            ..Default::default()
        };
        let e = System::new(
            Topology::standard(10),
            &links,
            0.001,
            1,
            None::<remote::Plant>,
            None::<remote::Actuator>,
            Some(Echo),
        )
        .err()
        .unwrap();
        assert!(e.key.starts_with("links.controller_plant"), "{e}");
    }
}
