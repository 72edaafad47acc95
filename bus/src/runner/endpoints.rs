//! The bus side of one process, opened from the topology: a counted
//! publisher for every topic its task produces, a subscriber for every topic
//! one of its links receives, each a slot of a [`PerTopic`]. Nothing here is
//! per task or per topic: a link is a row in `hil_core::topology`, a topic
//! its slot in `hil_core::per_topic` (ARCHITECTURE.md, "How to add a topic").

use super::*;
use hil_core::per_topic::{EachSlot, MakeSlot, PerTopic, Slots, TopicPayload, WithSlot};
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

/// A counted publisher where this process's task produces the topic.
pub struct Publishers;
impl Slots for Publishers {
    type Slot<T: TopicPayload> = Option<CountedPublisher<T>>;
}

/// A subscriber where one of this process's links receives the topic.
pub struct Subscribers;
impl Slots for Subscribers {
    type Slot<T: TopicPayload> = Option<TopicSubscriber<T>>;
}

/// One process's publishers and subscribers.
pub struct Endpoints {
    session: u64,
    publishers: PerTopic<Publishers>,
    subscribers: PerTopic<Subscribers>,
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
        Ok(Endpoints {
            session,
            publishers: PerTopic::try_new(OpenPublishers { bus, task })?,
            subscribers: PerTopic::try_new(OpenSubscribers {
                bus,
                topology,
                task,
            })?,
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
        self.publishers.for_each(&mut ConnectPublisher);
        self.subscribers.for_each(&mut ConnectSubscriber);
    }

    /// Number `msg`, mark its overrun bit, send it. Real-time safe.
    pub fn publish(&mut self, msg: &mut Message, missed: bool, io: &mut IoCounters) {
        msg.set_overrun(missed);
        self.publishers.with_message(msg, Send { io });
        // Timing reports are stamped with the newest output, not the sample.
        if !matches!(msg, Message::Sensors(_)) {
            self.header = *msg.header();
        }
    }

    /// Drain every subscriber, validated, into `sink`. Real-time safe.
    pub fn receive(&mut self, io: &mut IoCounters, sink: &mut dyn FnMut(Message)) {
        self.subscribers.for_each(&mut Drain {
            session: self.session,
            io,
            newest: &mut self.newest,
            sink,
        });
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
    pub fn sent(&mut self) -> Vec<(&'static str, u64)> {
        /// Collects each publisher's count.
        struct Sent(Vec<(&'static str, u64)>);
        impl EachSlot<Publishers> for Sent {
            fn slot<T: TopicPayload>(&mut self, p: &mut Option<CountedPublisher<T>>) {
                self.0.extend(p.as_ref().map(|p| p.sent()));
            }
        }
        let mut sent = Sent(Vec::new());
        self.publishers.for_each(&mut sent);
        sent.0
    }
}

/// Opens the publishers of the topics `task` produces.
struct OpenPublishers<'a> {
    bus: &'a Bus,
    task: TaskId,
}
impl MakeSlot<Publishers> for OpenPublishers<'_> {
    type Error = ProcessError;
    fn make<T: TopicPayload>(&mut self) -> Result<Option<CountedPublisher<T>>, ProcessError> {
        (T::TOPIC.producer().task() == self.task)
            .then(|| CountedPublisher::new::<Data<T>>(self.bus))
            .transpose()
    }
}

/// Opens a subscriber for each topic one of `task`'s links receives.
struct OpenSubscribers<'a> {
    bus: &'a Bus,
    topology: &'a Topology,
    task: TaskId,
}
impl MakeSlot<Subscribers> for OpenSubscribers<'_> {
    type Error = ProcessError;
    fn make<T: TopicPayload>(&mut self) -> Result<Option<TopicSubscriber<T>>, ProcessError> {
        let receives = self
            .topology
            .links
            .iter()
            .any(|l| l.topic == T::TOPIC && l.to == self.task);
        Ok(receives
            .then(|| self.bus.subscriber::<Data<T>>())
            .transpose()?)
    }
}

struct ConnectPublisher;
impl EachSlot<Publishers> for ConnectPublisher {
    fn slot<T: TopicPayload>(&mut self, p: &mut Option<CountedPublisher<T>>) {
        if let Some(p) = p {
            p.update_connections();
        }
    }
}

struct ConnectSubscriber;
impl EachSlot<Subscribers> for ConnectSubscriber {
    fn slot<T: TopicPayload>(&mut self, s: &mut Option<TopicSubscriber<T>>) {
        if let Some(s) = s {
            let _ = s.update_connections();
        }
    }
}

/// Sends a message on its topic's publisher. Real-time safe.
struct Send<'a> {
    io: &'a mut IoCounters,
}
impl WithSlot<Publishers> for Send<'_> {
    type Out = ();
    #[inline]
    fn apply<T: TopicPayload>(self, p: &mut Option<CountedPublisher<T>>, m: &mut T) {
        match p {
            Some(p) => p.send(m, self.io),
            // A task publishing a topic the topology gives another producer.
            None => self.io.send_failures += 1,
        }
    }
}

/// Drains each subscriber, validated, into `sink`. Real-time safe.
struct Drain<'a> {
    session: u64,
    io: &'a mut IoCounters,
    newest: &'a mut [Option<u64>; 5],
    sink: &'a mut dyn FnMut(Message),
}
impl EachSlot<Subscribers> for Drain<'_> {
    #[inline]
    fn slot<T: TopicPayload>(&mut self, s: &mut Option<TopicSubscriber<T>>) {
        let Some(s) = s else { return };
        let (newest, sink) = (&mut *self.newest, &mut *self.sink);
        drain(s, self.session, self.io, |m: T| {
            newest[T::TOPIC.index()] = Some(m.header().tick);
            sink(m.into_message())
        });
    }
}
