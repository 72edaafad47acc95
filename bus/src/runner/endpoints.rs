//! The bus side of one process, opened from the topology: a counted
//! publisher for every topic its task produces, a subscriber for every topic
//! one of its links receives. Nothing here is per task: adding a topic or a
//! link is a row in `hil_core::topology` plus its line in the two matches.

use super::*;
use hil_core::system::Message;
use hil_core::topology::{TaskId, Topic, Topology};

/// A publisher that numbers what it sends: `header.seq` is the count of
/// messages sent before (the sender's own count, `summary.trace.topics.*.sent`).
/// A failed send is counted in `io.send_failures` and takes no number, so a
/// gap in `seq` on the receiving side is always a lost sample.
pub struct CountedPublisher<T: std::fmt::Debug + Copy + ZeroCopySend + 'static> {
    publisher: TopicPublisher<T>,
    topic: &'static str,
    sent: u64,
}

impl<T: std::fmt::Debug + Copy + ZeroCopySend + HasHeader + 'static> CountedPublisher<T> {
    pub fn new<Tp: services::Topic<Payload = T>>(bus: &Bus) -> Result<Self, ProcessError> {
        Ok(CountedPublisher {
            publisher: bus.publisher::<Tp>()?,
            topic: Tp::SPEC.name,
            sent: 0,
        })
    }
    /// Number `v`, send it. Real-time safe.
    #[inline]
    pub fn send(&mut self, v: &mut T, io: &mut IoCounters) {
        v.header_mut().seq = self.sent as u32; // wraps after 2^32 messages (50 days at 1 kHz)
        if alloc_count::excluded(|| self.publisher.send_copy(*v)).is_ok() {
            self.sent += 1;
        } else {
            io.send_failures += 1;
        }
    }
    fn update_connections(&self) {
        let _ = self.publisher.update_connections();
    }
    /// (topic name, messages sent).
    pub fn sent(&self) -> (&'static str, u64) {
        (self.topic, self.sent)
    }
}

/// Send a payload; a failed send is counted, never dropped silently.
/// iceoryx2's internal per-send allocation is kept out of our per-cycle
/// allocation count (see `hil_core::alloc_count`). Real-time safe.
#[inline]
pub fn send<T: std::fmt::Debug + Copy + ZeroCopySend + 'static>(
    p: &TopicPublisher<T>,
    v: T,
    io: &mut IoCounters,
) {
    if alloc_count::excluded(|| p.send_copy(v)).is_err() {
        io.send_failures += 1;
    }
}

#[inline]
pub(super) fn notify(n: &EventNotifier, id: EventId, io: &mut IoCounters) {
    if n.notify_with_custom_event_id(id).is_err() {
        io.send_failures += 1;
    }
}

/// Drain `sub` through [`drain_each`], counting rejects and receive failures.
#[inline]
fn drain<T>(sub: &TopicSubscriber<T>, session_id: u64, io: &mut IoCounters, f: impl FnMut(T))
where
    T: std::fmt::Debug + ZeroCopySend + Copy + Validate + 'static,
{
    match drain_each(sub, session_id, f) {
        Ok(d) => io.rejected += d.rejected,
        Err(_) => io.receive_failures += 1,
    }
}

/// One process's publishers and subscribers.
pub struct Endpoints {
    session: u64,
    sensors_pub: Option<CountedPublisher<Sensors>>,
    plant_pub: Option<CountedPublisher<PlantState>>,
    actuator_pub: Option<CountedPublisher<ActuatorState>>,
    command_pub: Option<CountedPublisher<ClutchCommand>>,
    controller_pub: Option<CountedPublisher<ControllerState>>,
    sensors_sub: Option<TopicSubscriber<Sensors>>,
    actuator_sub: Option<TopicSubscriber<ActuatorState>>,
    command_sub: Option<TopicSubscriber<ClutchCommand>>,
    /// Tick of the newest message received per topic (before any link fault).
    newest: [Option<u64>; 5],
    /// Header of the newest message published (stamps timing reports).
    header: Header,
}

impl Endpoints {
    /// The endpoints of the process running `task` on `topology`.
    pub fn open(
        bus: &Bus,
        topology: &Topology,
        task: TaskId,
        session: u64,
    ) -> Result<Self, ProcessError> {
        let produces = |t: Topic| t.producer().task() == task;
        let receives = |t: Topic| topology.links.iter().any(|l| l.topic == t && l.to == task);
        Ok(Endpoints {
            session,
            sensors_pub: produces(Topic::Sensors)
                .then(|| CountedPublisher::new::<topic::PlantSensors>(bus))
                .transpose()?,
            plant_pub: produces(Topic::PlantState)
                .then(|| CountedPublisher::new::<topic::PlantState>(bus))
                .transpose()?,
            actuator_pub: produces(Topic::ActuatorState)
                .then(|| CountedPublisher::new::<topic::ActuatorState>(bus))
                .transpose()?,
            command_pub: produces(Topic::Command)
                .then(|| CountedPublisher::new::<topic::ControllerCommand>(bus))
                .transpose()?,
            controller_pub: produces(Topic::ControllerState)
                .then(|| CountedPublisher::new::<topic::ControllerState>(bus))
                .transpose()?,
            sensors_sub: receives(Topic::Sensors)
                .then(|| bus.subscriber::<topic::PlantSensors>())
                .transpose()?,
            actuator_sub: receives(Topic::ActuatorState)
                .then(|| bus.subscriber::<topic::ActuatorState>())
                .transpose()?,
            command_sub: receives(Topic::Command)
                .then(|| bus.subscriber::<topic::ControllerCommand>())
                .transpose()?,
            newest: [None; 5],
            header: Header {
                session_id: session,
                ..Default::default()
            },
        })
    }

    /// Connect to every peer now, outside the measured loop (the first
    /// receive/send would otherwise open shared memory inside cycle 0).
    pub fn connect(&mut self) {
        macro_rules! each {
            ($($p:ident),*) => { $( if let Some(p) = &self.$p { p.update_connections(); } )* };
        }
        each!(
            sensors_pub,
            plant_pub,
            actuator_pub,
            command_pub,
            controller_pub
        );
        macro_rules! subs {
            ($($s:ident),*) => { $( if let Some(s) = &self.$s { let _ = s.update_connections(); } )* };
        }
        subs!(sensors_sub, actuator_sub, command_sub);
    }

    /// Number `msg`, mark its overrun bit, send it. Real-time safe.
    pub fn publish(&mut self, msg: &mut Message, missed: bool, io: &mut IoCounters) {
        msg.set_overrun(missed);
        match msg {
            Message::Sensors(m) => send_on(&mut self.sensors_pub, m, io),
            Message::PlantState(m) => send_on(&mut self.plant_pub, m, io),
            Message::ActuatorState(m) => send_on(&mut self.actuator_pub, m, io),
            Message::Command(m) => send_on(&mut self.command_pub, m, io),
            Message::ControllerState(m) => send_on(&mut self.controller_pub, m, io),
        }
        // Timing reports are stamped with the newest output, not the sample.
        if !matches!(msg, Message::Sensors(_)) {
            self.header = *msg.header();
        }
    }

    /// Drain every subscriber, validated, into `sink`. Real-time safe.
    pub fn receive(&mut self, io: &mut IoCounters, sink: &mut dyn FnMut(Message)) {
        let (session, newest) = (self.session, &mut self.newest);
        if let Some(s) = &self.sensors_sub {
            drain(s, session, io, |m: Sensors| {
                newest[Topic::Sensors.index()] = Some(m.header.tick);
                sink(Message::Sensors(m))
            });
        }
        if let Some(s) = &self.actuator_sub {
            drain(s, session, io, |m: ActuatorState| {
                newest[Topic::ActuatorState.index()] = Some(m.header.tick);
                sink(Message::ActuatorState(m))
            });
        }
        if let Some(s) = &self.command_sub {
            drain(s, session, io, |m: ClutchCommand| {
                newest[Topic::Command.index()] = Some(m.header.tick);
                sink(Message::Command(m))
            });
        }
    }

    /// Tick of the newest message received on `topic`.
    pub fn newest(&self, topic: Topic) -> Option<u64> {
        self.newest[topic.index()]
    }

    /// Header of the newest message published (stamps timing reports).
    pub fn header(&self) -> Header {
        self.header
    }

    /// Messages sent so far per data topic (the sender's own count).
    pub fn sent(&self) -> Vec<(&'static str, u64)> {
        let mut v = Vec::new();
        v.extend(self.sensors_pub.as_ref().map(|p| p.sent()));
        v.extend(self.plant_pub.as_ref().map(|p| p.sent()));
        v.extend(self.actuator_pub.as_ref().map(|p| p.sent()));
        v.extend(self.command_pub.as_ref().map(|p| p.sent()));
        v.extend(self.controller_pub.as_ref().map(|p| p.sent()));
        v
    }
}

#[inline]
fn send_on<T>(p: &mut Option<CountedPublisher<T>>, m: &mut T, io: &mut IoCounters)
where
    T: std::fmt::Debug + Copy + ZeroCopySend + HasHeader + 'static,
{
    match p {
        Some(p) => p.send(m, io),
        // A task publishing a topic the topology gives another producer.
        None => io.send_failures += 1,
    }
}
