//! The system's topology, written once: its tasks and their periods, the
//! topics they publish, every receiving link with its lag and fault section,
//! and the tick order compiled from it.
//!
//! Every driver — in-process, lockstep (leader and followers), realtime, the
//! test simulators — runs [`crate::system::System::step_tick`], which walks
//! [`Topology::schedule`]; none of them spells the order or the links again.
//!
//! The order of one tick is not written down either: it is the topological
//! order of the zero-lag links. A link of lag 0 means "the receiver sees the
//! producer's message of tick k at tick k", so the producer must run first
//! within the tick; a link of lag ≥ 1 constrains nothing. Ties go to the
//! earlier stage of [`STAGES`]. With the standard links this gives the
//! documented order: plant sample → actuator → plant step → controller.
//! A zero-lag cycle is refused ([`Topology::schedule`]).

use crate::error::FieldError;
use crate::link::{LinkFaults, Links};

pub use crate::tasks::TaskId;

/// One stage of a tick: a task's sample (published before it takes any
/// input: the plant's sensors) or its step.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Stage {
    Sample(TaskId),
    Step(TaskId),
}

impl Stage {
    pub fn task(self) -> TaskId {
        match self {
            Stage::Sample(t) | Stage::Step(t) => t,
        }
    }
}

/// Every stage, in declaration order (the tie-break of the schedule).
pub const STAGES: [Stage; 4] = [
    Stage::Sample(TaskId::Plant),
    Stage::Step(TaskId::Plant),
    Stage::Step(TaskId::Actuator),
    Stage::Step(TaskId::Controller),
];

/// A data topic: one producer stage, any number of receiving links.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Topic {
    Sensors,
    PlantState,
    ActuatorState,
    Command,
    ControllerState,
}

impl Topic {
    pub const ALL: [Topic; 5] = [
        Topic::Sensors,
        Topic::PlantState,
        Topic::ActuatorState,
        Topic::Command,
        Topic::ControllerState,
    ];

    /// Its position in [`Topic::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// The stage that publishes it.
    pub fn producer(self) -> Stage {
        match self {
            Topic::Sensors => Stage::Sample(TaskId::Plant),
            Topic::PlantState => Stage::Step(TaskId::Plant),
            Topic::ActuatorState => Stage::Step(TaskId::Actuator),
            Topic::Command | Topic::ControllerState => Stage::Step(TaskId::Controller),
        }
    }
}

/// A receiving end, named `<producer>_<receiver>` as its `[links.*]` section.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum LinkId {
    /// Plant sensors → ECU (faults: `[links.sensors_controller]`).
    SensorsController,
    /// Plant sensors → actuator: only the header (which sample the force
    /// answers), no faults.
    SensorsActuator,
    /// Actuator clamp force → plant.
    ActuatorPlant,
    /// ECU clamp-force command → actuator.
    ControllerActuator,
    /// ECU engine-torque limit → plant.
    ControllerPlant,
}

/// One receiving link.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkSpec {
    pub id: LinkId,
    pub topic: Topic,
    pub to: TaskId,
    /// Ticks between the producer's tick and the first tick the receiver
    /// may see the message (before the link's own delay).
    pub lag_ticks: u64,
    /// Its `[links.<name>]` fault section (`None`: the receiver reads only
    /// the header, nothing to corrupt).
    pub faults: Option<&'static str>,
}

impl LinkSpec {
    /// This link's faults in the run spec's `[links]` (none for a
    /// header-only link); a section `Links` does not have is an error, never
    /// a fault-free link.
    pub fn faults_in(self, links: &Links) -> Result<LinkFaults, FieldError> {
        let Some(name) = self.faults else {
            return Ok(LinkFaults::default());
        };
        links
            .iter()
            .into_iter()
            .find(|(n, _)| *n == name)
            .map(|(_, f)| f.clone())
            .ok_or_else(|| FieldError::new(format!("links.{name}"), "no such fault section"))
    }
}

/// The links of the system as the paper's loop has them.
pub const STANDARD_LINKS: [LinkSpec; 5] = [
    LinkSpec {
        id: LinkId::SensorsController,
        topic: Topic::Sensors,
        to: TaskId::Controller,
        lag_ticks: 0,
        faults: Some("sensors_controller"),
    },
    LinkSpec {
        id: LinkId::SensorsActuator,
        topic: Topic::Sensors,
        to: TaskId::Actuator,
        lag_ticks: 0,
        faults: None,
    },
    LinkSpec {
        id: LinkId::ActuatorPlant,
        topic: Topic::ActuatorState,
        to: TaskId::Plant,
        lag_ticks: 0,
        faults: Some("actuator_plant"),
    },
    // The ECU runs after the actuator and the plant within a tick: its
    // command of tick k acts from tick k + 1 (as in realtime, where it is
    // computed while the plant integrates tick k).
    LinkSpec {
        id: LinkId::ControllerActuator,
        topic: Topic::Command,
        to: TaskId::Actuator,
        lag_ticks: 1,
        faults: Some("controller_actuator"),
    },
    LinkSpec {
        id: LinkId::ControllerPlant,
        topic: Topic::Command,
        to: TaskId::Plant,
        lag_ticks: 1,
        faults: Some("controller_plant"),
    },
];

/// Tasks, periods and links of one run.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Topology {
    pub links: [LinkSpec; 5],
    /// The ECU's period in plant ticks; plant and actuator run every tick.
    pub controller_period_ticks: u64,
}

/// The order of one tick's stages.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Schedule {
    pub stages: [Stage; 4],
}

impl Topology {
    pub fn standard(controller_period_ticks: u64) -> Self {
        Topology {
            links: STANDARD_LINKS,
            controller_period_ticks: controller_period_ticks.max(1),
        }
    }

    /// The same topology with one link's lag changed.
    pub fn with_lag(mut self, id: LinkId, lag_ticks: u64) -> Self {
        for l in &mut self.links {
            if l.id == id {
                l.lag_ticks = lag_ticks;
            }
        }
        self
    }

    pub fn link(&self, id: LinkId) -> &LinkSpec {
        self.links
            .iter()
            .find(|l| l.id == id)
            .expect("every LinkId is in the topology")
    }

    /// The task's period in plant ticks.
    pub fn period_ticks(&self, task: TaskId) -> u64 {
        match task.spec().rate {
            crate::tasks::Rate::EveryTick => 1,
            crate::tasks::Rate::EcuPeriod => self.controller_period_ticks,
        }
    }

    /// The task steps at plant tick `k`.
    #[inline]
    pub fn due(&self, task: TaskId, k: u64) -> bool {
        k.is_multiple_of(self.period_ticks(task))
    }

    /// The stages whose output `stage` reads with lag 0 (it must run after them).
    pub fn zero_lag_producers(&self, stage: Stage) -> impl Iterator<Item = Stage> + '_ {
        let own_sample = match stage {
            Stage::Step(t) if t == TaskId::Plant => Some(Stage::Sample(t)),
            _ => None,
        };
        self.links
            .iter()
            .filter(move |l| Stage::Step(l.to) == stage && l.lag_ticks == 0)
            .map(|l| l.topic.producer())
            .chain(own_sample)
    }

    /// The tick order: the topological order of the zero-lag links, ties to
    /// the earlier stage of [`STAGES`]. A zero-lag cycle is refused.
    pub fn schedule(&self) -> Result<Schedule, FieldError> {
        let mut order = [STAGES[0]; 4];
        let mut placed = [false; 4];
        for slot in &mut order {
            let next = STAGES.iter().enumerate().find(|(i, s)| {
                !placed[*i]
                    && self
                        .zero_lag_producers(**s)
                        .all(|p| placed[STAGES.iter().position(|x| *x == p).unwrap_or(0)])
            });
            let Some((i, s)) = next else {
                return Err(FieldError::new(
                    "links",
                    "the zero-lag links form a cycle: no task can run first within a tick (give one link a lag of 1)",
                ));
            };
            placed[i] = true;
            *slot = *s;
        }
        Ok(Schedule { stages: order })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_standard_links_give_the_documented_order() {
        let s = Topology::standard(10).schedule().unwrap();
        assert_eq!(
            s.stages,
            [
                Stage::Sample(TaskId::Plant),
                Stage::Step(TaskId::Actuator),
                Stage::Step(TaskId::Plant),
                Stage::Step(TaskId::Controller),
            ]
        );
    }

    #[test]
    fn a_zero_lag_command_moves_the_controller_before_its_receivers() {
        let t = Topology::standard(10)
            .with_lag(LinkId::ControllerActuator, 0)
            .with_lag(LinkId::ControllerPlant, 0);
        assert_eq!(
            t.schedule().unwrap().stages,
            [
                Stage::Sample(TaskId::Plant),
                Stage::Step(TaskId::Controller),
                Stage::Step(TaskId::Actuator),
                Stage::Step(TaskId::Plant),
            ]
        );
    }

    #[test]
    fn a_zero_lag_cycle_is_refused() {
        // Actuator → plant and plant → … → actuator: the sensors are the
        // plant's sample, so a cycle needs the command into the actuator at
        // lag 0 while the ECU reads the actuator's output at lag 0; here:
        // plant state is not read, so build it from the controller side.
        let mut t = Topology::standard(10).with_lag(LinkId::ControllerActuator, 0);
        // The ECU reading the actuator's state at lag 0 closes the loop.
        t.links[1] = LinkSpec {
            id: LinkId::SensorsActuator,
            topic: Topic::ActuatorState,
            to: TaskId::Controller,
            lag_ticks: 0,
            faults: None,
        };
        let e = t.schedule().unwrap_err();
        assert_eq!(e.key, "links");
        assert!(e.reason.contains("cycle"), "{e}");
    }

    #[test]
    fn a_topics_index_is_its_place_in_all() {
        for (i, t) in Topic::ALL.into_iter().enumerate() {
            assert_eq!(t.index(), i, "{t:?}");
        }
    }

    #[test]
    fn a_fault_section_the_run_spec_lacks_is_an_error() {
        let mut l = STANDARD_LINKS[0];
        l.faults = Some("sensors_nowhere");
        let e = l.faults_in(&Links::default()).unwrap_err();
        assert_eq!(e.key, "links.sensors_nowhere");
        l.faults = None;
        assert_eq!(l.faults_in(&Links::default()), Ok(LinkFaults::default()));
    }

    #[test]
    fn every_fault_section_of_the_run_spec_belongs_to_one_link() {
        let names: Vec<_> = Links::default().iter().iter().map(|(n, _)| *n).collect();
        for n in &names {
            assert_eq!(
                STANDARD_LINKS
                    .iter()
                    .filter(|l| l.faults == Some(*n))
                    .count(),
                1,
                "{n}"
            );
        }
        assert!(STANDARD_LINKS
            .iter()
            .filter_map(|l| l.faults)
            .all(|f| names.contains(&f)));
    }
}
