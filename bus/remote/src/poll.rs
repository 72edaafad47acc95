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
