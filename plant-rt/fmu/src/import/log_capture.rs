//! The FMU's own messages: the `fmi` crate hands what an FMU logs to the
//! `log` facade (target: the instance name); this logger keeps the last few
//! per instance, so a failed call's error names the FMU's reason. It runs
//! only when an FMU logs (an error path), never in a healthy tick.

use std::collections::HashMap;
use std::sync::{Mutex, Once};

static MESSAGES: Mutex<Option<HashMap<String, Vec<String>>>> = Mutex::new(None);
const KEEP: usize = 4;

struct Capture;

impl log::Log for Capture {
    fn enabled(&self, m: &log::Metadata) -> bool {
        m.level() <= log::Level::Warn
    }
    fn log(&self, record: &log::Record) {
        if !self.enabled(record.metadata()) || record.module_path() != Some("logger") {
            return;
        }
        if let Ok(mut guard) = MESSAGES.lock() {
            let list = guard
                .get_or_insert_with(HashMap::new)
                .entry(record.target().to_string())
                .or_default();
            if list.len() == KEEP {
                list.remove(0);
            }
            list.push(record.args().to_string());
        }
    }
    fn flush(&self) {}
}

static CAPTURE: Capture = Capture;

/// Installs the capture (once; a process that has its own logger keeps it,
/// and the messages then go there).
pub fn install() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        if log::set_logger(&CAPTURE).is_ok() {
            log::set_max_level(log::LevelFilter::Warn);
        }
    });
}

/// The messages instance `name` logged since the last call, joined.
pub fn take(name: &str) -> String {
    MESSAGES
        .lock()
        .ok()
        .and_then(|mut g| g.as_mut().and_then(|m| m.remove(name)))
        .map(|v| v.join("; "))
        .unwrap_or_default()
}
