//! One value per data topic, typed by the topic's payload: the map every
//! layer that keeps something per topic uses (the bus endpoints' publishers
//! and subscribers, the in-process numbering, a run's samples, the logger's
//! subscriptions), so a topic is listed here and in [`Message`], not again
//! in each of them.
//!
//! A [`PerTopic<S>`] holds `S::Slot<T>` for each payload `T`: `Vec<T>` for
//! a run's samples ([`Samples`]), the same `Seq` for every topic
//! ([`Same`]), `Option<Publisher<T>>` in the bus. What is done with every
//! slot, or with a message and its topic's slot, is a small generic visitor
//! ([`EachSlot`], [`WithSlot`]), because a Rust closure cannot be generic
//! over the payload type. The one `match` from a [`Message`] to its slot is
//! [`PerTopic::with_message`].
//!
//! Adding a data topic: its payload's row in [`TopicPayload`]'s impls
//! (below), a field here, a variant of [`Message`] and of
//! [`crate::topology::Topic`].

use std::fmt::Debug;

use crate::msg::{ActuatorState, ClutchCommand, ControllerState, HasHeader, PlantState, Sensors};
use crate::system::Message;
use crate::topology::Topic;
use crate::validate::Validate;

/// iceoryx2's zero-copy marker where the transport is built in (the
/// `zero-copy` feature, turned on by hil-bus), nothing otherwise: so code
/// generic over [`TopicPayload`] can open a bus service for it.
#[cfg(feature = "zero-copy")]
pub trait ZeroCopyMarker: iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend {}
#[cfg(feature = "zero-copy")]
impl<T: iceoryx2_bb_elementary_traits::zero_copy_send::ZeroCopySend> ZeroCopyMarker for T {}
/// iceoryx2's zero-copy marker where the transport is built in (the
/// `zero-copy` feature, turned on by hil-bus), nothing otherwise.
#[cfg(not(feature = "zero-copy"))]
pub trait ZeroCopyMarker {}
#[cfg(not(feature = "zero-copy"))]
impl<T> ZeroCopyMarker for T {}

/// The payload of a data topic: which topic it is, its message, its slot.
pub trait TopicPayload:
    Copy + Debug + PartialEq + HasHeader + Validate + ZeroCopyMarker + 'static
{
    const TOPIC: Topic;
    /// It as a [`Message`].
    fn into_message(self) -> Message;
    /// Its topic's slot in `map`.
    fn slot<S: Slots>(map: &PerTopic<S>) -> &S::Slot<Self>;
    /// Its topic's slot in `map`, to change.
    fn slot_mut<S: Slots>(map: &mut PerTopic<S>) -> &mut S::Slot<Self>;
}

/// What a [`PerTopic`] holds for the topic of payload `T`.
pub trait Slots {
    type Slot<T: TopicPayload>;
}

/// One slot per data topic. The fields are in the order a batch is logged
/// (plant state first: it is the trace's clock); [`PerTopic::for_each`]
/// visits them in that order.
pub struct PerTopic<S: Slots> {
    pub plant: S::Slot<PlantState>,
    pub sensors: S::Slot<Sensors>,
    pub actuator: S::Slot<ActuatorState>,
    pub command: S::Slot<ClutchCommand>,
    pub controller: S::Slot<ControllerState>,
}

/// Every topic's samples, in arrival order (a run's trace).
#[derive(Debug, Clone, Copy, Default)]
pub struct Samples;
impl Slots for Samples {
    type Slot<T: TopicPayload> = Vec<T>;
}

/// The same type of value for every topic (a counter, a tick).
#[derive(Debug, Clone, Copy, Default)]
pub struct Same<V>(std::marker::PhantomData<V>);
impl<V> Slots for Same<V> {
    type Slot<T: TopicPayload> = V;
}

/// Done to every slot, whatever its payload.
pub trait EachSlot<S: Slots> {
    fn slot<T: TopicPayload>(&mut self, slot: &mut S::Slot<T>);
}

/// Done to a message and its topic's slot ([`PerTopic::with_message`]).
pub trait WithSlot<S: Slots> {
    type Out;
    fn apply<T: TopicPayload>(self, slot: &mut S::Slot<T>, msg: &mut T) -> Self::Out;
}

/// Makes each topic's slot (a constructor that may fail, e.g. opening a
/// bus service).
pub trait MakeSlot<S: Slots> {
    type Error;
    fn make<T: TopicPayload>(&mut self) -> Result<S::Slot<T>, Self::Error>;
}

impl<S: Slots> PerTopic<S> {
    /// A map with each slot made by `make`, in field order.
    pub fn try_new<M: MakeSlot<S>>(mut make: M) -> Result<Self, M::Error> {
        Ok(PerTopic {
            plant: make.make::<PlantState>()?,
            sensors: make.make::<Sensors>()?,
            actuator: make.make::<ActuatorState>()?,
            command: make.make::<ClutchCommand>()?,
            controller: make.make::<ControllerState>()?,
        })
    }

    /// `f` on every slot, in field order.
    pub fn for_each<F: EachSlot<S>>(&mut self, f: &mut F) {
        f.slot::<PlantState>(&mut self.plant);
        f.slot::<Sensors>(&mut self.sensors);
        f.slot::<ActuatorState>(&mut self.actuator);
        f.slot::<ClutchCommand>(&mut self.command);
        f.slot::<ControllerState>(&mut self.controller);
    }

    /// `f` on `msg`'s payload and its topic's slot: the one match from a
    /// message to its slot.
    #[inline]
    pub fn with_message<F: WithSlot<S>>(&mut self, msg: &mut Message, f: F) -> F::Out {
        match msg {
            Message::PlantState(m) => f.apply(&mut self.plant, m),
            Message::Sensors(m) => f.apply(&mut self.sensors, m),
            Message::ActuatorState(m) => f.apply(&mut self.actuator, m),
            Message::Command(m) => f.apply(&mut self.command, m),
            Message::ControllerState(m) => f.apply(&mut self.controller, m),
        }
    }

    /// The slot of payload `T`'s topic.
    pub fn get<T: TopicPayload>(&self) -> &S::Slot<T> {
        T::slot(self)
    }

    /// The slot of payload `T`'s topic, to change.
    pub fn get_mut<T: TopicPayload>(&mut self) -> &mut S::Slot<T> {
        T::slot_mut(self)
    }
}

/// `Default`, `Clone` and `Debug` where every slot has them (a derive would
/// ask it of `S` instead).
macro_rules! per_topic_impls {
    ($($t:ty),*) => {
        impl<S: Slots> Default for PerTopic<S>
        where $(S::Slot<$t>: Default),*
        {
            fn default() -> Self {
                PerTopic {
                    plant: Default::default(),
                    sensors: Default::default(),
                    actuator: Default::default(),
                    command: Default::default(),
                    controller: Default::default(),
                }
            }
        }
        impl<S: Slots> Clone for PerTopic<S>
        where $(S::Slot<$t>: Clone),*
        {
            fn clone(&self) -> Self {
                PerTopic {
                    plant: self.plant.clone(),
                    sensors: self.sensors.clone(),
                    actuator: self.actuator.clone(),
                    command: self.command.clone(),
                    controller: self.controller.clone(),
                }
            }
        }
        impl<S: Slots> Copy for PerTopic<S> where $(S::Slot<$t>: Copy),* {}
        impl<S: Slots> Debug for PerTopic<S>
        where $(S::Slot<$t>: Debug),*
        {
            fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
                f.debug_struct("PerTopic")
                    .field("plant", &self.plant)
                    .field("sensors", &self.sensors)
                    .field("actuator", &self.actuator)
                    .field("command", &self.command)
                    .field("controller", &self.controller)
                    .finish()
            }
        }
    };
}
per_topic_impls!(
    PlantState,
    Sensors,
    ActuatorState,
    ClutchCommand,
    ControllerState
);

/// Each payload's topic, message variant and field.
macro_rules! topic_payload {
    ($($t:ty => $topic:ident, $variant:ident, $field:ident;)*) => {$(
        impl TopicPayload for $t {
            const TOPIC: Topic = Topic::$topic;
            #[inline]
            fn into_message(self) -> Message {
                Message::$variant(self)
            }
            #[inline]
            fn slot<S: Slots>(map: &PerTopic<S>) -> &S::Slot<Self> {
                &map.$field
            }
            #[inline]
            fn slot_mut<S: Slots>(map: &mut PerTopic<S>) -> &mut S::Slot<Self> {
                &mut map.$field
            }
        }
    )*};
}
topic_payload! {
    PlantState => PlantState, PlantState, plant;
    Sensors => Sensors, Sensors, sensors;
    ActuatorState => ActuatorState, ActuatorState, actuator;
    ClutchCommand => Command, Command, command;
    ControllerState => ControllerState, ControllerState, controller;
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pushes each message into its topic's samples.
    struct Push;
    impl WithSlot<Samples> for Push {
        type Out = Topic;
        fn apply<T: TopicPayload>(self, slot: &mut Vec<T>, msg: &mut T) -> Topic {
            slot.push(*msg);
            T::TOPIC
        }
    }

    /// Records the topics visited, in order.
    struct Visited(Vec<Topic>);
    impl EachSlot<Samples> for Visited {
        fn slot<T: TopicPayload>(&mut self, _: &mut Vec<T>) {
            self.0.push(T::TOPIC);
        }
    }

    fn one_of_each() -> [Message; 5] {
        [
            Message::Sensors(Sensors::default()),
            Message::PlantState(PlantState::default()),
            Message::ActuatorState(ActuatorState::default()),
            Message::Command(ClutchCommand::default()),
            Message::ControllerState(ControllerState::default()),
        ]
    }

    #[test]
    fn a_message_lands_in_its_own_topics_slot() {
        for msg in one_of_each() {
            let mut map = PerTopic::<Samples>::default();
            let mut m = msg;
            assert_eq!(map.with_message(&mut m, Push), msg.topic());
            let mut lens = Vec::new();
            struct Lens<'a>(&'a mut Vec<(Topic, usize)>);
            impl EachSlot<Samples> for Lens<'_> {
                fn slot<T: TopicPayload>(&mut self, s: &mut Vec<T>) {
                    self.0.push((T::TOPIC, s.len()));
                }
            }
            map.for_each(&mut Lens(&mut lens));
            for (topic, len) in lens {
                assert_eq!(
                    len,
                    usize::from(topic == msg.topic()),
                    "{topic:?} after {msg:?}"
                );
            }
        }
    }

    #[test]
    fn every_topic_has_one_slot_and_its_payload_says_which() {
        let mut v = Visited(Vec::new());
        PerTopic::<Samples>::default().for_each(&mut v);
        let mut seen = v.0.clone();
        seen.sort_by_key(|t| t.index());
        assert_eq!(seen, Topic::ALL, "each topic visited once");
        assert_eq!(
            v.0[0],
            Topic::PlantState,
            "plant state first: the trace's clock"
        );
        for msg in one_of_each() {
            let back = match msg {
                Message::Sensors(m) => m.into_message(),
                Message::PlantState(m) => m.into_message(),
                Message::ActuatorState(m) => m.into_message(),
                Message::Command(m) => m.into_message(),
                Message::ControllerState(m) => m.into_message(),
            };
            assert_eq!(back, msg);
        }
    }

    #[test]
    fn get_reaches_the_slot_with_message_fills() {
        let mut map = PerTopic::<Same<u32>>::default();
        struct Count;
        impl WithSlot<Same<u32>> for Count {
            type Out = ();
            fn apply<T: TopicPayload>(self, n: &mut u32, _: &mut T) {
                *n += 1;
            }
        }
        let mut m = Message::Command(ClutchCommand::default());
        map.with_message(&mut m, Count);
        map.with_message(&mut m, Count);
        assert_eq!(*map.get::<ClutchCommand>(), 2);
        assert_eq!(*map.get::<Sensors>(), 0);
        *map.get_mut::<Sensors>() = 7;
        assert_eq!(map.sensors, 7);
    }
}
