//! What the replay has published so far, topic by topic, found the way a
//! consumer's map names a sample: by its header's (seq, tick).

use std::collections::HashMap;

use hil_core::system::Message;
use hil_core::topology::Topic;

use crate::trace::RunTrace;

/// A sample's name in the consumption map: its header's (seq, tick).
pub(super) type SampleKey = (u32, u64);

/// The replayed messages of every topic.
#[derive(Debug, Default)]
pub(super) struct Published {
    topics: [Vec<Message>; Topic::ALL.len()],
    at: [HashMap<SampleKey, usize>; Topic::ALL.len()],
}

impl Published {
    /// Appends `msg` to its topic; false when a message of that topic
    /// already had its (seq, tick) (it now names the newer one).
    pub(super) fn push(&mut self, msg: Message) -> bool {
        let t = msg.topic().index();
        let key = (msg.header().seq, msg.header().tick);
        let fresh = self.at[t].insert(key, self.topics[t].len()).is_none();
        self.topics[t].push(msg);
        fresh
    }
    /// Where the sample named `key` is in `t` (`None`: not replayed yet).
    pub(super) fn position(&self, t: Topic, key: SampleKey) -> Option<usize> {
        self.at[t.index()].get(&key).copied()
    }
    pub(super) fn get(&self, t: Topic, i: usize) -> &Message {
        &self.topics[t.index()][i]
    }
    /// Every topic's messages, in the order they were published.
    pub(super) fn into_trace(self) -> RunTrace {
        let mut trace = RunTrace::default();
        for m in self.topics.into_iter().flatten() {
            trace.push(m);
        }
        trace
    }
}
