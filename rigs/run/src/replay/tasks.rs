//! What replay must know of each task slot, once per slot: where its
//! recorded steps are, which recorded field names the sample each inbound
//! link delivered, and how one step runs on what the `System`'s links hold.
//! Everything else — the links themselves (from the topology), lives,
//! causal order, numbering — is the one loop of [`super::task_replay`].

use std::collections::HashMap;

use hil_core::msg::{ActuatorState, ClutchCommand, Consumed, HasHeader, PlantState};
use hil_core::schedule::{ControllerIn, Task};
use hil_core::system::Message;
use hil_core::topology::{LinkId, TaskId, Topic};

use super::error::{bad, BadRecording};
use crate::inprocess::RunSystem;
use crate::spec::RunSpec;
use crate::trace::RunTrace;

/// Reads the recorded field of a step that names the sample one link delivered.
pub(super) type ConsumedField<S> = fn(&S) -> Consumed;

/// One task slot as replay re-executes it.
pub(super) trait ReplayedTask {
    /// The message each step publishes once (its step is named by it).
    type Step: HasHeader + Copy + Default;
    const TASK: TaskId;
    /// The topic of [`Self::Step`].
    const STEPS: Topic;
    /// A restarted process is a new life (false: replay refuses a restart).
    const RESTARTS: bool;
    /// Its step tick is the wall tick its links were read at, so a link's
    /// `stuck_from_s` freeze replays at the same tick it happened.
    const STEPS_AT_WALL_TICK: bool;

    fn recorded(rec: &RunTrace) -> &[Self::Step];
    fn message(step: Self::Step) -> Message;
    /// The field of a step that names the sample inbound link `link`
    /// delivered (`None`: the step records none, it cannot be replayed).
    fn consumed(link: LinkId) -> Option<ConsumedField<Self::Step>>;
    /// Its recorded outputs are fed back as they were (an external process).
    fn opaque(spec: &RunSpec) -> bool {
        spec.external.iter().any(|e| e.role == Self::TASK.name())
    }
    /// The tick a recorded step runs at: the one it recorded.
    fn tick(_system: &RunSystem, recorded: &Self::Step) -> u64 {
        recorded.header().tick
    }
    /// Takes what it keeps of a window of the recording besides its steps.
    fn window(&mut self, _rec: &RunTrace) {}
    /// The sample taken before each step, stamped `stamp_ns` (a task with a
    /// `Stage::Sample`).
    fn sample(_system: &mut RunSystem, _stamp_ns: u64) -> Option<Message> {
        None
    }
    /// Step `recorded` again at tick `k` on what `system`'s inbound links
    /// hold now; its step message (overrun as recorded), anything else it
    /// publishes into `also`.
    fn step(
        &mut self,
        system: &mut RunSystem,
        k: u64,
        recorded: &Self::Step,
        also: &mut dyn FnMut(Message),
    ) -> Option<Self::Step>;
}

/// The plant: one life (its scenario cannot restart mid-run), sampling its
/// sensors before each step, integrating one tick per step on its own count.
pub(super) struct PlantReplay;

impl ReplayedTask for PlantReplay {
    type Step = PlantState;
    const TASK: TaskId = TaskId::Plant;
    const STEPS: Topic = Topic::PlantState;
    const RESTARTS: bool = false;
    const STEPS_AT_WALL_TICK: bool = false;

    fn recorded(rec: &RunTrace) -> &[PlantState] {
        &rec.plant
    }
    fn message(step: PlantState) -> Message {
        Message::PlantState(step)
    }
    fn consumed(link: LinkId) -> Option<ConsumedField<PlantState>> {
        match link {
            LinkId::ActuatorPlant => Some(|s| s.actuator_used),
            LinkId::ControllerPlant => Some(|s| s.command_used),
            _ => None,
        }
    }
    fn tick(system: &RunSystem, _recorded: &PlantState) -> u64 {
        system.plant.as_ref().map_or(0, |p| p.tick())
    }
    fn sample(system: &mut RunSystem, stamp_ns: u64) -> Option<Message> {
        let plant = system.plant.as_mut()?;
        Some(Message::Sensors(plant.sample(plant.tick(), stamp_ns)))
    }
    fn step(
        &mut self,
        system: &mut RunSystem,
        k: u64,
        recorded: &PlantState,
        _also: &mut dyn FnMut(Message),
    ) -> Option<PlantState> {
        let inputs = system.plant_inputs(k);
        let mut state = system
            .plant
            .as_mut()?
            .step(k, &inputs, recorded.header.sent_ns)
            .state;
        state.overrun = recorded.overrun;
        Some(state)
    }
}

/// The actuator: a new life per restart, stepping at its own recorded tick.
pub(super) struct ActuatorReplay;

impl ReplayedTask for ActuatorReplay {
    type Step = ActuatorState;
    const TASK: TaskId = TaskId::Actuator;
    const STEPS: Topic = Topic::ActuatorState;
    const RESTARTS: bool = true;
    const STEPS_AT_WALL_TICK: bool = true;

    fn recorded(rec: &RunTrace) -> &[ActuatorState] {
        &rec.actuator
    }
    fn message(step: ActuatorState) -> Message {
        Message::ActuatorState(step)
    }
    fn consumed(link: LinkId) -> Option<ConsumedField<ActuatorState>> {
        match link {
            LinkId::ControllerActuator => Some(|s| s.command_used),
            LinkId::SensorsActuator => Some(|s| s.sensors_used),
            _ => None,
        }
    }
    fn step(
        &mut self,
        system: &mut RunSystem,
        k: u64,
        recorded: &ActuatorState,
        _also: &mut dyn FnMut(Message),
    ) -> Option<ActuatorState> {
        let inputs = system.actuator_inputs(k);
        let mut state = system
            .actuator
            .as_mut()?
            .step(k, &inputs, recorded.header.sent_ns);
        state.overrun = recorded.overrun;
        Some(state)
    }
}

/// The ECU: a new life per restart, stepping at the tick it recorded (that
/// of the sensor sample it answered). Its internals (`ControllerState`) are
/// recorded at some steps only; the replay has them where the recording did.
pub(super) struct ControllerReplay {
    /// Overrun flag of each recorded `ControllerState` not yet replayed, by
    /// its step (tick, sent_ns): command and state share the header (and
    /// so the window of the recording).
    internals: HashMap<(u64, u64), u32>,
    /// A built-in ECU in a recorded external one's place: it records all
    /// its internals (the external one may have sent none).
    replaces_external: bool,
}

impl ControllerReplay {
    /// Says so when a built-in ECU replaces an external one.
    pub(super) fn new(spec: &RunSpec, not_exact: &mut Vec<String>) -> Self {
        let replaces_external = Self::replaces_external(spec);
        if replaces_external {
            not_exact.push(format!(
                "the recorded external controller is replaced by {}: what it would have done on the same sensor samples at the same times",
                spec.controller
            ));
        }
        ControllerReplay {
            internals: HashMap::new(),
            replaces_external,
        }
    }

    /// A built-in ECU in a recorded external one's place.
    pub(super) fn replaces_external(spec: &RunSpec) -> bool {
        !Self::opaque(spec) && spec.external.iter().any(|e| e.role == Self::TASK.name())
    }
}

/// Refuses a recording whose commands do not say which sensor sample they
/// used (a replayed ECU must get the samples the recorded one got), told
/// the commands a window at a time.
#[derive(Debug, Default)]
pub(super) struct CommandsNamed {
    /// The recording has the ECU's internals (a replayable built-in ECU).
    internals: bool,
    named: bool,
}

impl CommandsNamed {
    pub(super) fn window(&mut self, rec: &RunTrace) {
        self.internals |= !rec.controller.is_empty();
        self.named |= rec.command.iter().any(|c| c.sensors_used.valid != 0);
    }

    /// `replaces_external`: a built-in ECU is to replay an external one's.
    pub(super) fn check(&self, replaces_external: bool) -> Result<(), BadRecording> {
        if (self.internals || replaces_external) && !self.named {
            return Err(bad("controller/command: no command names the sensor sample it used (sensors_used, docs/bus.md): which sample each step saw is unknown, so no controller can be replayed on this schedule"));
        }
        Ok(())
    }
}

impl ReplayedTask for ControllerReplay {
    type Step = ClutchCommand;
    const TASK: TaskId = TaskId::Controller;
    const STEPS: Topic = Topic::Command;
    const RESTARTS: bool = true;
    const STEPS_AT_WALL_TICK: bool = false;

    fn recorded(rec: &RunTrace) -> &[ClutchCommand] {
        &rec.command
    }
    fn message(step: ClutchCommand) -> Message {
        Message::Command(step)
    }
    fn consumed(link: LinkId) -> Option<ConsumedField<ClutchCommand>> {
        match link {
            LinkId::SensorsController => Some(|c| c.sensors_used),
            _ => None,
        }
    }
    /// An external ECU is opaque; one replaced by a built-in re-executes.
    fn opaque(spec: &RunSpec) -> bool {
        spec.has_external_controller()
    }
    fn window(&mut self, rec: &RunTrace) {
        self.internals.extend(
            rec.controller
                .iter()
                .map(|c| ((c.header.tick, c.header.sent_ns), c.overrun)),
        );
    }
    fn step(
        &mut self,
        system: &mut RunSystem,
        k: u64,
        recorded: &ClutchCommand,
        also: &mut dyn FnMut(Message),
    ) -> Option<ClutchCommand> {
        let held = system.controller_inputs(k);
        let inputs = ControllerIn {
            // A step that names no sample held one (an external ECU's
            // command may name none even after it had samples).
            sensors: held
                .sensors
                .filter(|_| recorded.sensors_used.key().is_some()),
            // A hold command carries the newest sensor header the ECU had
            // drained, which the map does not name (it may never have
            // passed the link): the recorded command has it.
            now: recorded.header,
        };
        let out = system
            .controller
            .as_mut()?
            .step(k, &inputs, recorded.header.sent_ns);
        let key = (recorded.header.tick, recorded.header.sent_ns);
        let recorded_internals = self.internals.remove(&key);
        if let Some(mut state) = out
            .state
            .filter(|_| self.replaces_external || recorded_internals.is_some())
        {
            state.overrun = recorded_internals.unwrap_or(0);
            also(Message::ControllerState(state));
        }
        Some(out.command)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use hil_core::topology::STANDARD_LINKS;

    fn has_field<R: ReplayedTask>(link: LinkId) -> bool {
        R::consumed(link).is_some()
    }

    /// Every link into a task names its sample in the task's recorded
    /// steps: a link added to the topology without its `Consumed` field
    /// fails here, not in a user's replay.
    #[test]
    fn every_standard_link_is_named_in_its_receivers_steps() {
        for l in STANDARD_LINKS {
            let named = match l.to {
                TaskId::Plant => has_field::<PlantReplay>(l.id),
                TaskId::Actuator => has_field::<ActuatorReplay>(l.id),
                TaskId::Controller => has_field::<ControllerReplay>(l.id),
            };
            assert!(named, "{:?}", l.id);
        }
    }

    #[test]
    fn each_slot_is_its_task_and_steps_on_a_topic_it_produces() {
        fn check<R: ReplayedTask>() {
            assert_eq!(
                R::STEPS.producer(),
                hil_core::topology::Stage::Step(R::TASK)
            );
            assert_eq!(R::message(Default::default()).topic(), R::STEPS);
        }
        check::<PlantReplay>();
        check::<ActuatorReplay>();
        check::<ControllerReplay>();
    }
}
