//! What the logger counts on each stream: the ticks missing from it
//! ([`TickGaps`]), the senders' own numbering ([`SeqCount`], `viewer.json`'s
//! [`TopicCount`]), and its acks of the lockstep flow control
//! ([`AckCounter`]). Pure bookkeeping, unit-tested in `process.rs`.

// ---------------------------------------------------------------------------
// Drop counting
// ---------------------------------------------------------------------------

/// Counts ticks missing from a stream that should carry one sample every
/// `stride` ticks (1 for the 1 kHz topics, 10 for the 100 Hz ones), from
/// tick 0 to the newest tick seen.
///
/// Ticks at or below the newest one seen (duplicates, late samples, e.g. of
/// a restarted controller) are counted in [`TickGaps::late`] and do not
/// change the gap count.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TickGaps {
    stride: u64,
    first: Option<u64>,
    last: u64,
    missing: u64,
    late: u64,
}

impl TickGaps {
    pub fn new(stride: u64) -> Self {
        assert!(stride > 0, "stride must be positive");
        Self {
            stride,
            first: None,
            last: 0,
            missing: 0,
            late: 0,
        }
    }

    /// Records a received tick.
    pub fn observe(&mut self, tick: u64) {
        match self.first {
            None => {
                // lost at the start: the samples of ticks 0, stride, … < tick
                self.missing += tick / self.stride;
                self.first = Some(tick);
                self.last = tick;
            }
            Some(_) if tick > self.last => {
                self.missing += ((tick - self.last) / self.stride).saturating_sub(1);
                self.last = tick;
            }
            Some(_) => self.late += 1,
        }
    }

    /// Samples missing between tick 0 and [`TickGaps::last`].
    pub fn missing(&self) -> u64 {
        self.missing
    }

    /// First tick received.
    pub fn first(&self) -> Option<u64> {
        self.first
    }

    /// Newest tick received.
    pub fn last(&self) -> Option<u64> {
        self.first.map(|_| self.last)
    }

    /// Samples whose tick was not newer than the newest seen.
    pub fn late(&self) -> u64 {
        self.late
    }
}

/// Counts one sender's samples by their `header.seq` (the sender's own
/// message count): `sent` is what the sender numbered up to the newest
/// sample seen, `logged` what arrived valid, so `sent − logged` is exactly
/// what was lost — whatever plant tick the samples carry (a realtime
/// actuator stamps several cycles with the same plant tick).
///
/// A sample whose `seq` is not above the previous one starts a new epoch: a
/// restarted sender counts from 0 again (one publisher never reorders).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SeqCount {
    /// Messages numbered by the sender in finished epochs.
    sent_before: u64,
    /// Newest `seq` of the current epoch.
    last: Option<u64>,
    logged: u64,
    restarts: u64,
}

impl SeqCount {
    pub fn observe(&mut self, seq: u64) {
        match self.last {
            Some(l) if seq <= l => {
                self.sent_before += l + 1;
                self.restarts += 1;
            }
            _ => {}
        }
        self.last = Some(seq);
        self.logged += 1;
    }
    /// Messages the sender numbered up to the newest one seen.
    pub fn sent(&self) -> u64 {
        self.sent_before + self.last.map_or(0, |l| l + 1)
    }
    pub fn logged(&self) -> u64 {
        self.logged
    }
    /// Numbered but never received (lost, or rejected by validation).
    pub fn missing(&self) -> u64 {
        self.sent().saturating_sub(self.logged)
    }
    /// Times the numbering started again (a restarted sender).
    pub fn restarts(&self) -> u64 {
        self.restarts
    }
}

/// Per-topic accounting of `viewer.json` (`topics.<topic>`).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct TopicCount {
    /// Numbered by the sender(s) up to the newest sample seen (`header.seq`).
    pub sent_seen: u64,
    /// Valid samples received and written to the trace.
    pub logged: u64,
    /// `sent_seen − logged`.
    pub dropped: u64,
    /// Sender restarts seen (numbering started again).
    pub restarts: u64,
}

// ---------------------------------------------------------------------------
// Flow control
// ---------------------------------------------------------------------------

/// The viewer's side of the lockstep flow control: one ack per positive
/// multiple of `every` (= [`hil_bus::services::VIEWER_ACK_EVERY_TICKS`]) that the viewer has
/// got through.
///
/// [`AckCounter::advance`] returns the ticks to acknowledge now, in order.
/// Normally that is exactly "the sample just logged, if its tick is a
/// positive multiple of `every`". If a multiple never arrived (lost or
/// rejected), the first later tick acknowledges it too, so the plant — which
/// needs `n − 1` acks before tick `n·every` — never waits for an ack that
/// cannot come; a late-starting viewer catches up the same way.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct AckCounter {
    every: u64,
    sent: u64,
}

impl AckCounter {
    pub fn new(every: u64) -> Self {
        assert!(every > 0, "ack interval must be positive");
        Self { every, sent: 0 }
    }

    /// The viewer has got through `tick`: ticks whose ack is now due.
    pub fn advance(&mut self, tick: u64) -> impl Iterator<Item = u64> {
        let due = tick / self.every;
        let from = self.sent + 1;
        self.sent = self.sent.max(due);
        let every = self.every;
        (from..=due).map(move |n| n * every)
    }

    /// Acks due so far.
    pub fn sent(&self) -> u64 {
        self.sent
    }
}
