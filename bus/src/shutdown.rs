//! Ctrl-C / SIGTERM handling: a flag the loops poll once per cycle.
//!
//! iceoryx2 nodes are created with `SignalHandlingMode::Disabled` (see
//! [`crate::services`]), because their own handler is only seen by loops that
//! call `node.wait()`, which ours do not (they sleep on absolute deadlines).
//! The handler only stores to atomics, which is async-signal-safe; the loop
//! then ends, flushes its trace and writes its summary.

use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};

static REQUESTED: AtomicBool = AtomicBool::new(false);
static SIGNAL: AtomicI32 = AtomicI32::new(0);

extern "C" fn on_signal(sig: libc::c_int) {
    SIGNAL.store(sig, Ordering::Relaxed);
    REQUESTED.store(true, Ordering::Release);
}

/// Installs the SIGINT and SIGTERM handler. Idempotent. SA_RESTART keeps
/// ordinary I/O (e.g. trace writes) from failing with EINTR; sleeps are
/// unaffected since [`crate::rt::sleep_until_ns`] wakes on its deadline anyway.
pub fn install() -> std::io::Result<()> {
    for sig in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: a zeroed sigaction is valid; we set handler, mask and flags.
        let mut sa: libc::sigaction = unsafe { std::mem::zeroed() };
        sa.sa_sigaction = on_signal as extern "C" fn(libc::c_int) as libc::sighandler_t;
        sa.sa_flags = libc::SA_RESTART;
        // SAFETY: `sa.sa_mask` is a valid, writable sigset_t.
        unsafe { libc::sigemptyset(&mut sa.sa_mask) };
        // SAFETY: `sa` is fully initialised and its handler only touches
        // atomics (async-signal-safe); a null old-action pointer is allowed.
        if unsafe { libc::sigaction(sig, &sa, std::ptr::null_mut()) } != 0 {
            return Err(std::io::Error::last_os_error());
        }
    }
    Ok(())
}

/// Whether a shutdown was requested (by a signal or [`request`]). Real-time safe.
#[inline]
pub fn requested() -> bool {
    REQUESTED.load(Ordering::Acquire)
}

/// Requests a shutdown from code (e.g. on a rig "stop" message).
pub fn request() {
    REQUESTED.store(true, Ordering::Release);
}

/// The last signal that requested the shutdown, if any (SIGINT = 2, SIGTERM = 15).
pub fn signal() -> Option<i32> {
    match SIGNAL.load(Ordering::Relaxed) {
        0 => None,
        s => Some(s),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// One test only: the flag is process-global, and raising SIGTERM without
    /// the handler installed would kill the test binary.
    #[test]
    fn sigterm_sets_the_flag() {
        install().unwrap();
        install().unwrap(); // idempotent
        assert!(!requested());
        // SAFETY: the handler is installed, so SIGTERM only sets the flag.
        unsafe { libc::raise(libc::SIGTERM) };
        assert!(requested());
        assert_eq!(signal(), Some(libc::SIGTERM));
    }
}
