//! How a bridge thread waits on its bus: blocked in a lockstep event
//! listener when the ECU's side of the run has one (lockstep), else a short
//! absolute sleep (realtime: iceoryx2 publish-subscribe has no wake-up of
//! its own, and the rig's loops notify nothing in realtime).

use std::time::Duration;

use hil_bus::services::{EventListener, EVENT_ID_STOP};

use crate::wire::Event;

/// Waits up to `slice` on the first listener (or sleeps `slice` without
/// one) and collects every pending tick event (ids up to the stop id;
/// iceoryx2's own notifier events are not forwarded).
pub fn wait(listeners: &[(Event, EventListener)], slice: Duration, events: &mut Vec<(Event, u16)>) {
    let keep = |e: Event, id: usize, events: &mut Vec<(Event, u16)>| {
        if id <= EVENT_ID_STOP {
            events.push((e, id as u16));
        }
    };
    match listeners.split_first() {
        Some(((e, l), rest)) => {
            let _ = l.timed_wait(|a| keep(*e, a.id.as_value(), events), slice);
            for (e, l) in rest {
                let _ = l.try_wait(|a| keep(*e, a.id.as_value(), events));
            }
        }
        None => hil_bus::rt::sleep_until_ns(hil_bus::rt::now_ns() + slice.as_nanos() as u64),
    }
}

/// Timer slack of 1 µs for the calling thread, so a 50 µs poll sleeps
/// 50 µs and not the default slack's 50 µs more.
pub fn tight_timer_slack() {
    // SAFETY: PR_SET_TIMERSLACK takes one integer argument and affects only
    // the calling thread; a failure leaves the default slack.
    unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1000 as libc::c_ulong, 0, 0, 0) };
}

/// When a realtime bridge looks at its bus next. The samples it forwards
/// come on the sender's schedule — a sensor sample every plant tick, a
/// command every ECU period — at a steady phase after their tick, and each
/// carries its tick: the pacer learns the earliest phase seen and sleeps
/// until just before the next sample is due, then looks every `fine`
/// until it is there (or has not come for `give_up`: then every `coarse`).
/// That is a few wake-ups per sample instead of one every `fine`, with the
/// latency of `fine`.
#[derive(Debug, Clone)]
pub struct Pacer {
    tick_ns: u64,
    every_ticks: u64,
    fine_ns: u64,
    coarse_ns: u64,
    /// (tick, arrival) of the first sample: the phase's origin.
    origin: Option<(u64, u64)>,
    /// Earliest arrival seen, relative to the origin's schedule [ns].
    phase_ns: i64,
    next_tick: Option<u64>,
    last_tick: Option<u64>,
}

/// How long after a sample was due the pacer keeps looking every `fine`.
const GIVE_UP_NS: u64 = 2_000_000;

impl Pacer {
    pub fn new(tick_ns: u64, every_ticks: u64, fine: Duration, coarse: Duration) -> Self {
        Pacer {
            tick_ns,
            every_ticks: every_ticks.max(1),
            fine_ns: fine.as_nanos() as u64,
            coarse_ns: coarse.as_nanos() as u64,
            origin: None,
            phase_ns: 0,
            next_tick: None,
            last_tick: None,
        }
    }

    /// A sample of `tick` arrived at `t_ns`.
    pub fn arrived(&mut self, tick: u64, t_ns: u64) {
        let (k0, t0) = match self.origin {
            // A restarted sender numbers again from an earlier tick: start over.
            Some((k0, t0)) if tick >= k0 => (k0, t0),
            _ => {
                self.origin = Some((tick, t_ns));
                self.phase_ns = 0;
                self.next_tick = None;
                self.last_tick = None;
                (tick, t_ns)
            }
        };
        let newer = self.last_tick.is_none_or(|l| tick > l);
        // A sender faster than declared (an echo answers every tick): the
        // smallest step seen is the period.
        if let Some(last) = self.last_tick.filter(|&l| tick > l) {
            self.every_ticks = self.every_ticks.min(tick - last);
        }
        let on_schedule = t0 + (tick - k0) * self.tick_ns;
        let rel = t_ns as i64 - on_schedule as i64;
        // More than a period off the schedule: the origin was not on it (an
        // ECU's hold commands before its first sample all carry tick 0).
        let period = (self.every_ticks * self.tick_ns) as i64;
        if newer && rel.abs() > period {
            self.origin = Some((tick, t_ns));
            self.phase_ns = 0;
        } else {
            self.phase_ns = self.phase_ns.min(rel);
        }
        // An older sample (out of order) leaves the next one due as it was.
        if newer {
            self.last_tick = Some(tick);
            self.next_tick = Some(tick + self.every_ticks);
        }
    }

    /// When the next sample is due, if the pacer has learned the schedule.
    pub fn due_ns(&self) -> Option<u64> {
        let (k0, t0) = self.origin?;
        let k = self.next_tick?;
        Some((t0 + (k - k0) * self.tick_ns).saturating_add_signed(self.phase_ns))
    }

    /// When to look next, seen at `now_ns`.
    pub fn next_look_ns(&self, now_ns: u64) -> u64 {
        match self.due_ns() {
            // Early: sleep until one `fine` before it is due.
            Some(due) if now_ns + self.fine_ns < due => due - self.fine_ns,
            // Due, or late by less than the give-up time: look often.
            Some(due) if now_ns < due + GIVE_UP_NS => now_ns + self.fine_ns,
            _ => now_ns + self.coarse_ns,
        }
    }

    /// Sleeps until [`Pacer::next_look_ns`].
    pub fn wait(&self) {
        let now = hil_bus::rt::now_ns();
        hil_bus::rt::sleep_until_ns(self.next_look_ns(now));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const MS: u64 = 1_000_000;
    const US: u64 = 1_000;

    fn pacer() -> Pacer {
        Pacer::new(MS, 1, Duration::from_micros(20), Duration::from_micros(200))
    }

    #[test]
    fn it_sleeps_until_just_before_the_next_sample_and_then_looks_often() {
        let mut p = pacer();
        assert_eq!(
            p.next_look_ns(5 * MS),
            5 * MS + 200 * US,
            "nothing learned: coarse"
        );
        // Tick 100 arrived 30 µs after its schedule point (the origin).
        p.arrived(100, 100 * MS + 30 * US);
        assert_eq!(p.due_ns(), Some(101 * MS + 30 * US));
        assert_eq!(p.next_look_ns(100 * MS + 40 * US), 101 * MS + 10 * US);
        assert_eq!(p.next_look_ns(101 * MS + 15 * US), 101 * MS + 35 * US);
        // A sample earlier than seen so far moves the phase earlier.
        p.arrived(101, 101 * MS + 20 * US);
        assert_eq!(p.due_ns(), Some(102 * MS + 20 * US));
        // A late one does not move it later (the earliest phase is kept).
        p.arrived(102, 102 * MS + 300 * US);
        assert_eq!(p.due_ns(), Some(103 * MS + 20 * US));
        // Nothing for longer than the give-up time: coarse again.
        assert_eq!(p.next_look_ns(106 * MS), 106 * MS + 200 * US);
    }

    #[test]
    fn a_sample_every_ten_ticks_and_a_restarted_sender() {
        let mut p = Pacer::new(
            MS,
            10,
            Duration::from_micros(20),
            Duration::from_micros(200),
        );
        p.arrived(600, 600 * MS + 350 * US);
        assert_eq!(p.due_ns(), Some(610 * MS + 350 * US));
        // Answers of every tick (faster than declared): the period follows.
        let mut fast = Pacer::new(
            MS,
            10,
            Duration::from_micros(20),
            Duration::from_micros(200),
        );
        fast.arrived(5, 5 * MS + 100 * US);
        fast.arrived(6, 6 * MS + 100 * US);
        assert_eq!(fast.due_ns(), Some(7 * MS + 100 * US));
        // Hold commands (tick 0, every 10 ms) before the first real one: the
        // schedule is taken from the first sample that is on it.
        let mut hold = Pacer::new(
            MS,
            10,
            Duration::from_micros(20),
            Duration::from_micros(200),
        );
        hold.arrived(0, 50 * MS + 300 * US);
        hold.arrived(0, 60 * MS + 300 * US);
        hold.arrived(120, 120 * MS + 330 * US);
        assert_eq!(hold.due_ns(), Some(130 * MS + 330 * US));
        // The sender restarts numbering lower: a new origin.
        p.arrived(10, 900 * MS);
        assert_eq!(p.due_ns(), Some(910 * MS));
    }
}
