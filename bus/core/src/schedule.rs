//! The tick schedule, written once: the task trait, the typed inputs each
//! task consumes per step, and the visibility rule of every link.
//!
//! The order of one tick is compiled from the topology's zero-lag links
//! ([`crate::topology::Topology::schedule`]); with the standard links, tick
//! k (t_k = k · plant tick) runs:
//! 1. the plant samples its sensors S_k ([`Task::sample`]);
//! 2. the actuator takes the commands visible at k and steps → A_k;
//! 3. the plant takes A_k's clamp force and any engine-torque limit visible
//!    at k, records its state and integrates x_k → x_{k+1};
//! 4. if k is a multiple of the controller period (in ticks) the controller
//!    steps on the newest sensor sample visible at k → C_k.
//!
//! Visibility ([`Arrival`], [`Inbound`]): a message produced at tick j is
//! visible from tick j + the link's lag (topology: 0 for a producer that
//! runs before its receiver within the tick, 1 for every controller
//! command) + the link's delay. In realtime mode the receiver's own tick
//! when the message was drained takes the place of j + lag: the wall clock
//! already ordered it.
//!
//! Every mode (in-process, lockstep, realtime) drives the same [`Task`]s
//! through these types and one [`crate::system::System::step_tick`].
//!
//! Replay: everything a task consumes in one step is its `Inputs` value
//! ([`PlantIn`], [`ActuatorIn`], [`ControllerIn`]) — plain `Copy` data naming
//! the producer sample (header tick) it came from, so it can be recorded and
//! fed back without the bus.

use crate::error::FieldError;
use std::fmt::Debug;

use crate::link::{
    Corruptible, Delivery, Link, LinkFaults, LinkStats, Links, ACTUATOR_LINK_CAPACITY,
    COMMAND_LINK_CAPACITY, SENSOR_LINK_CAPACITY,
};
use crate::msg::{
    ActuatorState, ClutchCommand, ControllerState, HasHeader, Header, PlantState, Sensors,
};
use crate::topology::TaskId;
use crate::topology::{LinkId, Topology};

/// One periodic task (plant, actuator, ECU): what every runner drives.
/// Implementations do no I/O and read no clock; stamps come in as arguments.
pub trait Task {
    /// What the task publishes at the start of a tick, before it takes its
    /// inputs (the plant's sensor sample); `()` for the others.
    type Sample: Copy + Debug;
    /// Everything the task consumes in one step (recordable for replay).
    type Inputs: Copy + Debug;
    /// Everything one step produces.
    type Outputs: Copy + Debug;

    /// Which process runs this task (names its timing report).
    const KIND: TaskId;

    /// Start of tick `tick`, before any input of that tick is taken.
    fn sample(&mut self, tick: u64, stamp_ns: u64) -> Self::Sample;
    /// One step at plant tick `tick` on `inputs`; `stamp_ns` is the
    /// CLOCK_MONOTONIC time to stamp the outputs with (0 in-process).
    /// Real-time safe in every implementation (no allocation, lock or I/O).
    fn step(&mut self, tick: u64, inputs: &Self::Inputs, stamp_ns: u64) -> Self::Outputs;
    /// True when the task has nothing left to do (the plant's scenario ended).
    fn done(&self) -> bool {
        false
    }
    /// Why the task stopped before its end, if it did (a plant model that
    /// could not step): the run ends there, as a fault.
    fn failure(&self) -> Option<String> {
        None
    }
}

/// Typed inputs of one plant step: what arrived at this tick, if anything.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlantIn {
    /// Newest actuator state delivered at this tick (its clamp force applies from now).
    pub actuator: Option<Delivery<ActuatorState>>,
    /// Newest ECU command delivered at this tick (its engine-torque limit applies from now).
    pub command: Option<Delivery<ClutchCommand>>,
}

/// The plant's outputs of one step: its full state over the tick.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlantOut {
    pub state: PlantState,
}

/// Typed inputs of one actuator step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ActuatorIn {
    /// Newest command delivered at this tick.
    pub command: Option<Delivery<ClutchCommand>>,
    /// Header of the newest sensor sample seen (the force answers it); the
    /// session id only while `sensors_seen` is false.
    pub sensors: Header,
    /// A sensor sample has been seen.
    pub sensors_seen: bool,
}

/// Typed inputs of one ECU step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControllerIn {
    /// Newest sensor sample the ECU holds (`None` until the first arrives:
    /// then it holds N_0).
    pub sensors: Option<Delivery<Sensors>>,
    /// Header of the newest sensor sample seen (stamps the hold command).
    pub now: Header,
}

/// The ECU's outputs of one step: the command, and its internals when it
/// really stepped (none for a hold command).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ControllerOut {
    pub command: ClutchCommand,
    pub state: Option<ControllerState>,
}

/// When a received message was sent, as the receiver's link sees it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Arrival {
    /// Event-driven modes (in-process, lockstep): from the message's own tick
    /// plus the link's lag.
    Stamped,
    /// Realtime: drained at the receiver's tick `wall_tick`.
    Drained { wall_tick: u64 },
}

/// One receiving end: the fault-injecting link plus its lag. The only place
/// the visibility rule is applied.
#[derive(Debug, Clone)]
pub struct Inbound<T: Corruptible + HasHeader + Copy, const CAP: usize> {
    link: Link<T, CAP>,
    lag_ticks: u64,
}

impl<T: Corruptible + HasHeader + Copy, const CAP: usize> Inbound<T, CAP> {
    pub fn new(faults: &LinkFaults, tick_s: f64, lag_ticks: u64) -> Result<Self, FieldError> {
        Ok(Inbound {
            link: Link::new(faults, tick_s)?,
            lag_ticks,
        })
    }
    /// A message reached the receiver. Real-time safe.
    #[inline]
    pub fn accept(&mut self, arrival: Arrival, msg: T) {
        let send_tick = match arrival {
            Arrival::Stamped => msg.header().tick + self.lag_ticks,
            Arrival::Drained { wall_tick } => wall_tick,
        };
        let h = msg.header();
        let key = crate::link::draw_key(h.tick, h.seq);
        self.link.send_keyed(send_tick, key, msg);
    }
    /// What is new at tick `tick`. Real-time safe.
    #[inline]
    pub fn receive(&mut self, tick: u64) -> Option<Delivery<T>> {
        self.link.receive(tick)
    }
    /// New at `tick`, else the newest held.
    #[inline]
    pub fn newest(&mut self, tick: u64) -> Option<Delivery<T>> {
        self.link.receive(tick).or_else(|| self.link.latest())
    }
    pub fn stats(&self) -> LinkStats {
        self.link.stats()
    }
}

/// The plant's receiving side: actuator → plant and ECU → plant links.
#[derive(Debug, Clone)]
pub struct PlantInbound {
    pub actuator: Inbound<ActuatorState, ACTUATOR_LINK_CAPACITY>,
    pub command: Inbound<ClutchCommand, COMMAND_LINK_CAPACITY>,
}

/// The inbound end of topology link `id`: its faults and its lag. Errors
/// name the `links.<section>` key.
fn inbound<T: Corruptible + HasHeader + Copy, const CAP: usize>(
    topology: &Topology,
    links: &Links,
    tick_s: f64,
    id: LinkId,
) -> Result<Inbound<T, CAP>, FieldError> {
    let l = topology.link(id);
    Inbound::new(&l.faults_in(links)?, tick_s, l.lag_ticks)
        .map_err(|e| e.under(&format!("links.{}", l.faults.unwrap_or("?"))))
}

impl PlantInbound {
    pub fn new(topology: &Topology, links: &Links, tick_s: f64) -> Result<Self, FieldError> {
        Ok(PlantInbound {
            actuator: inbound(topology, links, tick_s, LinkId::ActuatorPlant)?,
            command: inbound(topology, links, tick_s, LinkId::ControllerPlant)?,
        })
    }
    #[inline]
    pub fn inputs(&mut self, tick: u64) -> PlantIn {
        PlantIn {
            actuator: self.actuator.receive(tick),
            command: self.command.receive(tick),
        }
    }
}

/// The actuator's receiving side: ECU → actuator link and the tick's sensor header.
#[derive(Debug, Clone)]
pub struct ActuatorInbound {
    pub command: Inbound<ClutchCommand, COMMAND_LINK_CAPACITY>,
    /// Header of the newest sensor sample seen (set by [`Self::see_sensors`]).
    pub sensors: Header,
    pub sensors_seen: bool,
}

impl ActuatorInbound {
    pub fn new(
        topology: &Topology,
        links: &Links,
        tick_s: f64,
        session_id: u64,
    ) -> Result<Self, FieldError> {
        Ok(ActuatorInbound {
            command: inbound(topology, links, tick_s, LinkId::ControllerActuator)?,
            sensors: Header {
                session_id,
                ..Default::default()
            },
            sensors_seen: false,
        })
    }
    /// A sensor sample was seen (its header names the plant tick the next
    /// step answers). Real-time safe.
    #[inline]
    pub fn see_sensors(&mut self, header: Header) {
        self.sensors = header;
        self.sensors_seen = true;
    }
    #[inline]
    pub fn inputs(&mut self, tick: u64) -> ActuatorIn {
        ActuatorIn {
            command: self.command.receive(tick),
            sensors: self.sensors,
            sensors_seen: self.sensors_seen,
        }
    }
}

/// The ECU's receiving side: sensors → ECU link.
#[derive(Debug, Clone)]
pub struct ControllerInbound {
    pub sensors: Inbound<Sensors, SENSOR_LINK_CAPACITY>,
    /// Header of the newest sensor sample seen (before the link's faults).
    pub now: Header,
}

impl ControllerInbound {
    pub fn new(
        topology: &Topology,
        links: &Links,
        tick_s: f64,
        session_id: u64,
    ) -> Result<Self, FieldError> {
        Ok(ControllerInbound {
            sensors: inbound(topology, links, tick_s, LinkId::SensorsController)?,
            now: Header {
                session_id,
                ..Default::default()
            },
        })
    }
    #[inline]
    pub fn accept(&mut self, arrival: Arrival, s: Sensors) {
        self.now = s.header;
        self.sensors.accept(arrival, s);
    }
    #[inline]
    pub fn inputs(&mut self, tick: u64) -> ControllerIn {
        ControllerIn {
            sensors: self.sensors.newest(tick),
            now: self.now,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::alloc_count::thread_allocations;

    const STD: Topology = Topology {
        links: crate::topology::STANDARD_LINKS,
        controller_period_ticks: 10,
    };

    fn cmd(tick: u64, force: f64) -> ClutchCommand {
        ClutchCommand {
            header: Header {
                tick,
                ..Default::default()
            },
            clamp_force_cmd_n: force,
            ..Default::default()
        }
    }

    #[test]
    fn a_command_issued_at_tick_k_is_visible_from_k_plus_1_in_event_modes() {
        let mut a = ActuatorInbound::new(&STD, &Links::default(), 0.001, 1).unwrap();
        a.command.accept(Arrival::Stamped, cmd(10, 5.0));
        assert_eq!(a.inputs(10).command, None, "not at the tick it was issued");
        let d = a.inputs(11).command.expect("visible one tick later");
        assert_eq!(
            (d.value.clamp_force_cmd_n, d.send_tick, d.arrival_tick),
            (5.0, 11, 11)
        );
        assert_eq!(a.inputs(12).command, None, "delivered once");
    }

    #[test]
    fn delay_adds_to_the_lag_and_realtime_uses_the_drain_tick() {
        let links = Links {
            controller_plant: LinkFaults {
                delay_ms: Some(3.0),
                ..Default::default()
            },
            ..Default::default()
        };
        let mut p = PlantInbound::new(&STD, &links, 0.001).unwrap();
        p.command.accept(Arrival::Stamped, cmd(10, 1.0));
        assert!((11..14).all(|k| p.inputs(k).command.is_none()));
        assert_eq!(p.inputs(14).command.map(|d| d.send_tick), Some(11));
        // Realtime: the header's tick is irrelevant, the drain tick counts.
        p.command
            .accept(Arrival::Drained { wall_tick: 20 }, cmd(3, 2.0));
        assert!(p.inputs(22).command.is_none());
        assert_eq!(
            p.inputs(23).command.map(|d| d.value.clamp_force_cmd_n),
            Some(2.0)
        );
    }

    #[test]
    fn sensors_and_actuator_states_are_visible_in_their_own_tick() {
        let mut c = ControllerInbound::new(&STD, &Links::default(), 0.001, 1).unwrap();
        assert_eq!(c.inputs(0).sensors, None, "nothing yet: the ECU holds");
        let s = Sensors {
            header: Header {
                tick: 10,
                ..Default::default()
            },
            wheel_speed_rad_s: 7.0,
            ..Default::default()
        };
        c.accept(Arrival::Stamped, s);
        let d = c.inputs(10).sensors.expect("same tick");
        assert_eq!(d.value.wheel_speed_rad_s, 7.0);
        assert_eq!(c.inputs(20).sensors, Some(d), "the newest sample is kept");
        assert_eq!(c.now.tick, 10);

        let mut p = PlantInbound::new(&STD, &Links::default(), 0.001).unwrap();
        let a = ActuatorState {
            header: Header {
                tick: 4,
                ..Default::default()
            },
            clamp_force_n: 9.0,
            ..Default::default()
        };
        p.actuator.accept(Arrival::Stamped, a);
        assert_eq!(
            p.inputs(4).actuator.map(|d| d.value.clamp_force_n),
            Some(9.0)
        );
    }

    #[test]
    fn inbound_links_are_allocation_free_after_construction() {
        let mut p = PlantInbound::new(&STD, &Links::default(), 0.001).unwrap();
        let before = thread_allocations();
        for k in 0..1000 {
            p.command.accept(Arrival::Stamped, cmd(k, k as f64));
            let _ = p.inputs(k);
        }
        assert_eq!(thread_allocations() - before, 0);
    }
}
