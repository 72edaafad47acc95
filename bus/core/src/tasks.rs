//! The system's tasks, written once as rows beside
//! [`crate::topology::STANDARD_LINKS`]: what each is called, the binary that
//! runs it, how often it steps, how lockstep wakes it and whether the run
//! may go on without it, where realtime places its deadlines and its
//! priority, and whether an external program may take it over.
//!
//! Every layer that names a task reads these rows — timing reports, the
//! run's `[timing.<process>]` sections, the orchestrator's spawn list,
//! summaries and faults, `--external` — so none spells the three tasks, or
//! their binaries, again. Adding a task is a row here, its `Task` and
//! inbound impls, and a process package (ARCHITECTURE.md, "How to add a
//! task").

/// A task of the system (one process in the IPC modes); its row, names and
/// binary are in [`TASKS`]. The number is the wire's
/// (`TimingReport.process`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u32)]
pub enum TaskId {
    Plant = 0,
    Actuator = 1,
    Controller = 2,
}

impl TaskId {
    pub const ALL: [TaskId; 3] = [TaskId::Plant, TaskId::Actuator, TaskId::Controller];

    pub fn index(self) -> usize {
        self as usize
    }
}

/// How often a task steps, in plant ticks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rate {
    /// Every plant tick (the plant and the actuator, 1 kHz).
    EveryTick,
    /// Every ECU period (`[controller] period_ms`, 100 Hz by default).
    EcuPeriod,
}

/// What wakes a task for its tick in lockstep.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LockstepWake {
    /// It leads: it starts every tick (the time master).
    Leads,
    /// The leader's `plant_tick` event, every tick.
    PlantTick,
    /// The leader's `controller_tick` event, only on the ticks it is due.
    ControllerTick,
}

/// How a lockstep run orders the task.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LockstepRole {
    pub wake: LockstepWake,
    /// How long the leader waits for the task's stage of one tick [ms].
    pub timeout_ms: u64,
    /// A task silent for that long is left behind (the run goes on without
    /// its newer outputs, as a real bus would) rather than failing the run.
    pub may_be_left_behind: bool,
}

/// Where realtime places the task's deadlines.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RealtimeSlot {
    /// Default phase of the deadlines after `start + k·period` [µs]: the
    /// order the tasks wake in within one plant period, which must be the
    /// schedule's (tested below).
    pub phase_us: u64,
    /// SCHED_FIFO priority below `[timing] rt_priority` (rate-monotonic:
    /// the 1 kHz loops above the 100 Hz ECU, the time master on top).
    pub priority_below_top: i32,
}

/// One task of the system.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TaskSpec {
    pub id: TaskId,
    /// Short name: timing reports, `[timing.<name>]`, faults,
    /// `status-<name>.json`, summary keys, `--kill`.
    pub name: &'static str,
    /// The binary the rig spawns for it.
    pub binary: &'static str,
    pub rate: Rate,
    pub lockstep: LockstepRole,
    pub realtime: RealtimeSlot,
    /// `Some(aliases)`: an external program may take it over
    /// (`--external <name|binary|alias>`); `None`: only the rig runs it.
    pub external: Option<&'static [&'static str]>,
}

/// The tasks, in [`TaskId`] order (the wire's `TimingReport.process`).
pub const TASKS: [TaskSpec; 3] = [
    TaskSpec {
        id: TaskId::Plant,
        name: "plant",
        binary: "plant-rt",
        rate: Rate::EveryTick,
        lockstep: LockstepRole {
            wake: LockstepWake::Leads,
            timeout_ms: 10_000,
            may_be_left_behind: false,
        },
        realtime: RealtimeSlot {
            phase_us: 0,
            priority_below_top: 0,
        },
        external: None,
    },
    TaskSpec {
        id: TaskId::Actuator,
        name: "actuator",
        binary: "actuator-model",
        rate: Rate::EveryTick,
        // The plant integrates with the actuator's force of the same tick:
        // without it the run cannot go on.
        lockstep: LockstepRole {
            wake: LockstepWake::PlantTick,
            timeout_ms: 10_000,
            may_be_left_behind: false,
        },
        // After the ECU's step (p99 ≈ 250 µs late without RT priority on
        // this kind of VM), early enough for the plant's next tick to see
        // the new clamp force.
        realtime: RealtimeSlot {
            phase_us: 600,
            priority_below_top: 1,
        },
        external: Some(&[]),
    },
    TaskSpec {
        id: TaskId::Controller,
        name: "controller",
        binary: "controller-rt",
        rate: Rate::EcuPeriod,
        // A silent ECU is what a HIL test is for: the plant goes on with the
        // last command it got.
        lockstep: LockstepRole {
            wake: LockstepWake::ControllerTick,
            timeout_ms: 2_000,
            may_be_left_behind: true,
        },
        // After the plant's wake-up (p99 ≈ 330 µs late without RT priority)
        // and its 15–100 µs step.
        realtime: RealtimeSlot {
            phase_us: 300,
            priority_below_top: 10,
        },
        external: Some(&["ecu"]),
    },
];

impl TaskId {
    /// Its row of [`TASKS`].
    pub fn spec(self) -> &'static TaskSpec {
        &TASKS[self.index()]
    }

    /// Its short name ([`TaskSpec::name`]).
    pub fn name(self) -> &'static str {
        self.spec().name
    }

    /// The binary the rig spawns for it.
    pub fn binary(self) -> &'static str {
        self.spec().binary
    }

    /// By short or binary name.
    pub fn parse(s: &str) -> Option<TaskId> {
        TASKS
            .iter()
            .find(|t| t.name == s || t.binary == s)
            .map(|t| t.id)
    }

    /// From its wire number (`TimingReport.process`).
    pub fn from_u32(v: u32) -> Option<TaskId> {
        TASKS.iter().map(|t| t.id).find(|t| *t as u32 == v)
    }

    /// The task an external program may take over by this name (its short
    /// name, binary or an alias); `None` for any other name.
    pub fn external_by_name(s: &str) -> Option<TaskId> {
        TASKS
            .iter()
            .find(|t| {
                t.external
                    .is_some_and(|aliases| t.name == s || t.binary == s || aliases.contains(&s))
            })
            .map(|t| t.id)
    }
}

/// Every task's short name, in [`TASKS`] order.
pub fn names() -> impl Iterator<Item = &'static str> {
    TASKS.iter().map(|t| t.name)
}

/// Every task's binary, in [`TASKS`] order.
pub fn binaries() -> impl Iterator<Item = &'static str> {
    TASKS.iter().map(|t| t.binary)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::topology::{Stage, Topology};

    #[test]
    fn every_row_is_at_its_ids_place_and_numbered_as_on_the_wire() {
        for (i, t) in TASKS.iter().enumerate() {
            assert_eq!(t.id.index(), i, "{}", t.name);
            assert_eq!(t.id as u32 as usize, i, "{}", t.name);
            assert_eq!(TaskId::from_u32(i as u32), Some(t.id));
            assert_eq!(TaskId::parse(t.name), Some(t.id));
            assert_eq!(TaskId::parse(t.binary), Some(t.id));
        }
        assert_eq!(TaskId::ALL.map(|t| t.spec().id), TaskId::ALL);
        assert_eq!(TaskId::from_u32(3), None);
        assert_eq!(TaskId::parse("viewer"), None);
    }

    #[test]
    fn names_and_binaries_are_unique() {
        let mut all: Vec<&str> = names().chain(binaries()).collect();
        for t in &TASKS {
            all.extend(t.external.unwrap_or(&[]));
        }
        let n = all.len();
        all.sort_unstable();
        all.dedup();
        assert_eq!(all.len(), n, "a name, binary or alias is used twice");
    }

    #[test]
    fn external_programs_may_take_over_the_actuator_and_the_ecu_only() {
        assert_eq!(TaskId::external_by_name("ecu"), Some(TaskId::Controller));
        assert_eq!(
            TaskId::external_by_name("controller-rt"),
            Some(TaskId::Controller)
        );
        assert_eq!(TaskId::external_by_name("actuator"), Some(TaskId::Actuator));
        assert_eq!(TaskId::external_by_name("plant"), None);
        assert_eq!(TaskId::external_by_name("plant-rt"), None);
    }

    #[test]
    fn exactly_one_task_leads_lockstep_and_it_is_the_realtime_time_master() {
        let leaders: Vec<_> = TASKS
            .iter()
            .filter(|t| t.lockstep.wake == LockstepWake::Leads)
            .collect();
        assert_eq!(leaders.len(), 1);
        let leader = leaders[0];
        assert_eq!(leader.realtime.phase_us, 0);
        assert_eq!(leader.realtime.priority_below_top, 0);
        assert_eq!(leader.rate, Rate::EveryTick);
        assert!(!leader.lockstep.may_be_left_behind);
        // Only a task that is not due every tick waits for its own event.
        for t in &TASKS {
            assert_eq!(
                t.lockstep.wake == LockstepWake::ControllerTick,
                t.rate == Rate::EcuPeriod,
                "{}",
                t.name
            );
        }
    }

    #[test]
    fn priorities_are_rate_monotonic() {
        for a in &TASKS {
            for b in &TASKS {
                if a.rate == Rate::EveryTick && b.rate == Rate::EcuPeriod {
                    assert!(
                        a.realtime.priority_below_top < b.realtime.priority_below_top,
                        "{} must be above {}",
                        a.name,
                        b.name
                    );
                }
            }
        }
    }

    /// Realtime has no tick order, only deadlines: each loop wakes at its
    /// phase after `start + k·period`. The cycle starts with the time
    /// master's step (the plant samples and steps at phase 0); the others
    /// must wake after it in the schedule's order, taken cyclically. With
    /// the standard links the schedule is sample → actuator → plant →
    /// controller, so the phases go plant < controller < actuator: the
    /// actuator's step at 600 µs is the one the plant's next tick reads at
    /// lag 0, and it sees the ECU's command of 300 µs (lag 1), as lockstep.
    #[test]
    fn the_default_realtime_phases_follow_the_schedule() {
        let schedule = Topology::standard(10).schedule().unwrap();
        let steps: Vec<TaskId> = schedule
            .stages
            .iter()
            .filter_map(|s| match s {
                Stage::Step(t) => Some(*t),
                Stage::Sample(_) => None,
            })
            .collect();
        let master = TASKS
            .iter()
            .find(|t| t.lockstep.wake == LockstepWake::Leads)
            .unwrap()
            .id;
        let from = steps.iter().position(|t| *t == master).unwrap();
        let cyclic: Vec<TaskId> = (0..steps.len())
            .map(|i| steps[(from + i) % steps.len()])
            .collect();
        let mut by_phase: Vec<&TaskSpec> = TASKS.iter().collect();
        by_phase.sort_by_key(|t| t.realtime.phase_us);
        assert_eq!(
            by_phase.iter().map(|t| t.id).collect::<Vec<_>>(),
            cyclic,
            "the realtime phases disagree with Topology::schedule"
        );
        // Distinct, and all within one plant period (1 ms).
        for w in by_phase.windows(2) {
            assert!(w[0].realtime.phase_us < w[1].realtime.phase_us);
        }
        assert!(by_phase.iter().all(|t| t.realtime.phase_us < 1000));
    }
}
