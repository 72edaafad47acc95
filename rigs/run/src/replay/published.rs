//! What the replay has published, topic by topic, found the way a
//! consumer's map names a sample: by its header's (seq, tick). Only the
//! samples a step may still use are held: a replay in windows of the
//! recording keeps memory bounded by the window, not the run. Everything
//! published also goes to the outbox, which the caller drains (to the
//! replay's trace file, or to a trace in memory).

use std::collections::{HashMap, VecDeque};

use hil_core::system::Message;
use hil_core::topology::Topic;

/// A sample's name in the consumption map: its header's (seq, tick).
pub(super) type SampleKey = (u32, u64);

/// Samples of each topic kept behind the oldest one a link still holds,
/// for a step of a restarted life that has not used one yet (a restart
/// uses the newest samples; 5 s at 1 kHz is far more than any restart's
/// gap). What a step uses beyond them makes the replay read the recording
/// whole ([`Found::Dropped`]).
pub(super) const KEPT: usize = 5_000;

/// One topic's samples still held, by their index among all it published.
#[derive(Debug, Default)]
struct Held {
    msgs: VecDeque<Message>,
    /// The index of `msgs[0]` among all samples of the topic.
    base: usize,
    at: HashMap<SampleKey, usize>,
    /// The latest tick of a sample no longer held.
    dropped_upto_tick: Option<u64>,
}

/// The replayed messages of every topic still held, and those not yet
/// handed on.
#[derive(Debug, Default)]
pub(super) struct Published {
    topics: [Held; Topic::ALL.len()],
    outbox: Vec<Message>,
}

/// Where a sample is: replayed at this index, not yet, or no longer held.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) enum Found {
    At(usize),
    NotYet,
    Dropped,
}

impl Published {
    /// Appends `msg` to its topic; false when a message of that topic
    /// already had its (seq, tick) (it now names the newer one).
    pub(super) fn push(&mut self, msg: Message) -> bool {
        let h = &mut self.topics[msg.topic().index()];
        let key = (msg.header().seq, msg.header().tick);
        let fresh = h.at.insert(key, h.base + h.msgs.len()).is_none();
        h.msgs.push_back(msg);
        self.outbox.push(msg);
        fresh
    }
    /// Where the sample named `key` is in `t`.
    pub(super) fn find(&self, t: Topic, key: SampleKey) -> Found {
        let h = &self.topics[t.index()];
        match h.at.get(&key) {
            Some(&i) => Found::At(i),
            None if h.dropped_upto_tick.is_some_and(|d| key.1 <= d) => Found::Dropped,
            None => Found::NotYet,
        }
    }
    pub(super) fn get(&self, t: Topic, i: usize) -> &Message {
        let h = &self.topics[t.index()];
        &h.msgs[i - h.base]
    }
    /// Stops holding the samples of `t` before index `oldest_used` (the
    /// oldest a link still holds; `None`: none does) and `kept` behind the
    /// newest ([`KEPT`] for a topic a link reads, else none).
    pub(super) fn release(&mut self, t: Topic, oldest_used: Option<usize>, kept: usize) {
        let h = &mut self.topics[t.index()];
        let newest = h.base + h.msgs.len();
        let keep_from = newest
            .saturating_sub(kept)
            .min(oldest_used.unwrap_or(usize::MAX));
        while h.base < keep_from {
            let Some(m) = h.msgs.pop_front() else { break };
            let key = (m.header().seq, m.header().tick);
            if h.at.get(&key) == Some(&h.base) {
                h.at.remove(&key);
            }
            h.dropped_upto_tick = Some(h.dropped_upto_tick.map_or(key.1, |d| d.max(key.1)));
            h.base += 1;
        }
    }
    /// Samples held, over all topics.
    pub(super) fn held(&self) -> usize {
        self.topics.iter().map(|h| h.msgs.len()).sum()
    }
    /// Everything published since the last call, in the order published.
    pub(super) fn take_outbox(&mut self) -> Vec<Message> {
        std::mem::take(&mut self.outbox)
    }
}
