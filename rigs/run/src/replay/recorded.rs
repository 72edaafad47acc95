//! Reading a recording as replay needs it: each topic in send order, a
//! sender's lives, the topics' names.

use hil_bus::services::{topic, Topic as _};
use hil_core::msg::Header;
use hil_core::system::Message;
use hil_core::topology::Topic;

use super::error::{bad, BadRecording};
use crate::trace::RunTrace;

/// The bus name of `t` (what the user sees in `summary.trace.topics`).
pub(super) fn topic_name(t: Topic) -> &'static str {
    match t {
        Topic::Sensors => topic::PlantSensors::SPEC.name,
        Topic::PlantState => topic::PlantState::SPEC.name,
        Topic::ActuatorState => topic::ActuatorState::SPEC.name,
        Topic::Command => topic::ControllerCommand::SPEC.name,
        Topic::ControllerState => topic::ControllerState::SPEC.name,
    }
}

/// `v` in send order: by the sender's clock, then its count (an unstamped,
/// in-process recording is already in send order).
pub(super) fn in_send_order<T: Copy>(v: &[T], header: impl Fn(&T) -> &Header) -> Vec<T> {
    let mut v = v.to_vec();
    if v.iter().all(|m| header(m).sent_ns > 0) {
        v.sort_by_key(|m| (header(m).sent_ns, header(m).seq));
    }
    v
}

/// The recorded messages of `t`, in send order.
pub(super) fn messages(rec: &RunTrace, t: Topic) -> Vec<Message> {
    let v: Vec<Message> = rec.messages().filter(|m| m.topic() == t).collect();
    in_send_order(&v, Message::header)
}

/// A sender's lives, told as its messages come in send order: a new one
/// starts where `seq` steps back (a restart). Inside one life `seq` must
/// count up by one: a gap is a lost sample.
#[derive(Debug, Default)]
pub(super) struct Lives {
    /// Messages told so far.
    len: usize,
    /// Where the current life began.
    start: usize,
    prev: Option<u32>,
}

impl Lives {
    /// Tells the next message's `seq` (of topic `t`); `Ok(true)` when it
    /// begins a new life after the first.
    pub(super) fn next(&mut self, t: Topic, seq: u32) -> Result<bool, BadRecording> {
        let i = self.len;
        let restart = i > self.start && self.prev.is_some_and(|p| seq <= p);
        if restart {
            self.start = i;
        }
        let expected = (i - self.start) as u32;
        if seq != expected {
            return Err(bad(format!(
                "{}: sample seq {seq} where {expected} was due: the recording lost samples (see summary.trace.topics), it cannot be replayed",
                topic_name(t)
            )));
        }
        self.prev = Some(seq);
        self.len += 1;
        Ok(restart)
    }
}
