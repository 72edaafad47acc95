//! The logger's subscriptions: one [`Stream`] per topic it records (the
//! data topics as a [`PerTopic`] of them, timing reports, rig control),
//! each with its receive counters and the batch of valid samples of the
//! last drain, in tick order.

use hil_bus::services::{topic, Bus, Data, Topic, TopicSubscriber};
use hil_core::msg::{self, HasHeader, RejectReason, TimingReport, Validate};
use hil_core::per_topic::{PerTopic, Slots, TopicPayload};

use crate::counting::{SeqCount, TickGaps, TopicCount};

/// Most samples taken from one subscriber per drain; the rest wait for the
/// next round (a publisher can never keep the loop in one drain forever).
pub(crate) const MAX_DRAIN: usize = 4096;
/// A drain this large means the viewer is behind: do not sleep.
pub(crate) const BEHIND: usize = 256;

/// Receive counters of one topic.
#[derive(Debug, Clone, Copy)]
pub(crate) struct TopicStats {
    pub(crate) received: u64,
    pub(crate) rejected: u64,
    pub(crate) last_reject: Option<RejectReason>,
    /// Plant ticks seen (first/last tick, late samples); not the drop count.
    pub(crate) gaps: Option<TickGaps>,
    /// Sender's numbering, one per sender: index = `TaskId` for
    /// `timing/report` (three senders on one topic), 0 otherwise.
    pub(crate) seq: [SeqCount; 3],
}

impl TopicStats {
    pub(crate) fn new(stride: Option<u64>) -> Self {
        Self {
            received: 0,
            rejected: 0,
            last_reject: None,
            gaps: stride.map(TickGaps::new),
            seq: [SeqCount::default(); 3],
        }
    }

    pub(crate) fn count(&self) -> TopicCount {
        let mut c = TopicCount::default();
        for s in &self.seq {
            c.sent_seen += s.sent();
            c.logged += s.logged();
            c.dropped += s.missing();
            c.restarts += s.restarts();
        }
        c
    }
}

/// Which sender of a topic a sample is from (see [`TopicStats::seq`]):
/// the reporting process on `timing/report`, 0 on the data topics.
pub(crate) fn timing_sender(r: &TimingReport) -> usize {
    (r.process as usize).min(2)
}

/// One subscribed topic: subscriber, counters and the batch of valid samples
/// of the last drain, in tick order.
pub(crate) struct Stream<T: Topic> {
    pub(crate) sub: TopicSubscriber<T::Payload>,
    /// Which sender a sample is from (see [`TopicStats::seq`]).
    pub(crate) sender: fn(&T::Payload) -> usize,
    pub(crate) stats: TopicStats,
    pub(crate) batch: Vec<T::Payload>,
    /// Newest tick of a rejected sample of this session (flow control only).
    pub(crate) rejected_own_tick: Option<u64>,
}

impl<T: Topic> Stream<T>
where
    T::Payload: Validate + HasHeader,
{
    /// A data topic's stream (one sender); `stride`: ticks between samples.
    pub(crate) fn new(bus: &Bus, stride: Option<u64>) -> anyhow::Result<Self> {
        Self::with_senders(bus, stride, |_| 0)
    }

    pub(crate) fn with_senders(
        bus: &Bus,
        stride: Option<u64>,
        sender: fn(&T::Payload) -> usize,
    ) -> anyhow::Result<Self> {
        let sub = bus.subscriber::<T>()?;
        Ok(Self {
            sub,
            sender,
            stats: TopicStats::new(stride),
            batch: Vec::with_capacity(T::SPEC.subscriber_max_buffer_size),
            rejected_own_tick: None,
        })
    }

    /// Receives what is pending into `batch` (valid samples only, sorted by
    /// tick) and updates the counters. Returns the number received.
    pub(crate) fn drain(&mut self, session: u64) -> anyhow::Result<usize> {
        self.batch.clear();
        let mut received = 0;
        while received < MAX_DRAIN {
            let sample = match self.sub.receive() {
                Ok(Some(s)) => s,
                Ok(None) => break,
                Err(e) => anyhow::bail!("receiving from \"{}\": {e:?}", T::SPEC.name),
            };
            let v: T::Payload = *sample.payload();
            drop(sample);
            received += 1;
            match v.validate(session) {
                Ok(()) => {
                    // In receive order: one sender's samples arrive in its send order.
                    self.stats.seq[(self.sender)(&v)].observe(u64::from(v.header().seq));
                    self.batch.push(v);
                }
                Err(reason) => {
                    self.stats.rejected += 1;
                    self.stats.last_reject = Some(reason);
                    if !matches!(reason, RejectReason::WrongSession { .. }) {
                        let t = v.header().tick;
                        self.rejected_own_tick =
                            Some(self.rejected_own_tick.map_or(t, |o| o.max(t)));
                    }
                }
            }
        }
        self.stats.received += received as u64;
        if !self.batch.is_sorted_by_key(|v| v.header().tick) {
            self.batch.sort_by_key(|v| v.header().tick); // stable
        }
        if let Some(gaps) = &mut self.stats.gaps {
            for v in &self.batch {
                gaps.observe(v.header().tick);
            }
        }
        Ok(received)
    }
}

/// A data topic's stream.
pub(crate) struct DataStreams;
impl Slots for DataStreams {
    type Slot<T: TopicPayload> = Stream<Data<T>>;
}

/// All subscriptions of the viewer.
pub(crate) struct Streams {
    pub(crate) data: PerTopic<DataStreams>,
    pub(crate) timing: Stream<topic::TimingReport>,
    pub(crate) control: TopicSubscriber<msg::RigControl>,
    pub(crate) control_stats: TopicStats,
}
