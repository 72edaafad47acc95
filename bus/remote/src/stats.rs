//! What each side of the bridge counted: items taken from its bus and sent,
//! items received and put on its bus, per topic or event, so the two sides'
//! counts can be added up (what the rig sent = what the ECU host delivered
//! + what the network lost).

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicU64, Ordering::Relaxed};
use std::sync::Mutex;

use serde::{Deserialize, Serialize};

use crate::hello::ClockOffset;
use crate::wire::{Event, Item};

/// The names items are counted under (bus service names).
pub const NAMES: [&str; 8] = [
    "rig/control",
    "plant/sensors",
    "controller/command",
    "controller/state",
    "timing/report",
    "lockstep/plant_tick",
    "lockstep/controller_tick",
    "lockstep/controller_done",
];

fn slot(item: &Item) -> Option<usize> {
    Some(match item {
        Item::Control(_) => 0,
        Item::Sensors(_) => 1,
        Item::Command(_) => 2,
        Item::ControllerState(_) => 3,
        Item::TimingReport(_) => 4,
        Item::Event(Event::PlantTick, _) => 5,
        Item::Event(Event::ControllerTick, _) => 6,
        Item::Event(Event::ControllerDone, _) => 7,
        Item::Attach(_) | Item::Stats(_) => return None,
    })
}

/// One side's counts, as summary.json's `remote.rig` / `remote.ecu_host` writes them.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct SideStats {
    /// Items taken from this host's bus and sent, per service.
    pub sent: BTreeMap<String, u64>,
    /// Items received from the other host and put on this host's bus, per service.
    pub delivered: BTreeMap<String, u64>,
    /// zenoh messages (batches) sent and received.
    pub batches_sent: u64,
    pub batches_received: u64,
    /// Batches dropped whole: another session or ABI version, or damaged.
    pub refused_batches: u64,
    /// The first reasons of those (at most 4).
    pub refused_reasons: Vec<String>,
    /// Items that could not be put on this host's bus (a full or missing port).
    pub publish_failures: u64,
    /// CPU time of this side's bridge threads [s].
    pub cpu_s: f64,
    /// CPU time of this process's zenoh runtime threads (its TCP, its
    /// tasks) [s]: the rest of what the bridge costs.
    #[serde(default)]
    pub zenoh_cpu_s: f64,
    /// ECU host only: its clock offset estimate (`local − rig`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub clock: Option<ClockOffset>,
    /// SCHED_FIFO priority of this side's bridge path (its threads and
    /// zenoh's), when asked for and granted.
    #[serde(default)]
    pub rt_priority: Option<i32>,
    /// ECU host only: how many times its bridge started for this run.
    #[serde(default)]
    pub bridge_life: u32,
}

/// Counters the bridge threads bump (no lock on the data path).
#[derive(Debug, Default)]
pub struct Counters {
    sent: [AtomicU64; 8],
    delivered: [AtomicU64; 8],
    batches_sent: AtomicU64,
    batches_received: AtomicU64,
    refused_batches: AtomicU64,
    publish_failures: AtomicU64,
    cpu_ns: AtomicU64,
    reasons: Mutex<Vec<String>>,
}

impl Counters {
    pub fn sent(&self, item: &Item) {
        if let Some(i) = slot(item) {
            self.sent[i].fetch_add(1, Relaxed);
        }
    }
    pub fn delivered(&self, item: &Item) {
        if let Some(i) = slot(item) {
            self.delivered[i].fetch_add(1, Relaxed);
        }
    }
    pub fn batch_sent(&self) {
        self.batches_sent.fetch_add(1, Relaxed);
    }
    pub fn batch_received(&self) {
        self.batches_received.fetch_add(1, Relaxed);
    }
    pub fn publish_failed(&self) {
        self.publish_failures.fetch_add(1, Relaxed);
    }
    /// A batch dropped whole; the first few reasons are kept.
    pub fn refused(&self, reason: String) {
        self.refused_batches.fetch_add(1, Relaxed);
        let mut r = self.reasons.lock().unwrap_or_else(|e| e.into_inner());
        if r.len() < 4 && !r.contains(&reason) {
            r.push(reason);
        }
    }
    /// Adds the calling thread's CPU time; called once as a bridge thread ends.
    pub fn add_thread_cpu(&self) {
        self.cpu_ns.fetch_add(thread_cpu_ns(), Relaxed);
    }
    pub fn snapshot(&self) -> SideStats {
        let map = |a: &[AtomicU64; 8]| {
            NAMES
                .iter()
                .zip(a)
                .map(|(n, v)| (n.to_string(), v.load(Relaxed)))
                .filter(|(_, v)| *v > 0)
                .collect()
        };
        SideStats {
            sent: map(&self.sent),
            delivered: map(&self.delivered),
            batches_sent: self.batches_sent.load(Relaxed),
            batches_received: self.batches_received.load(Relaxed),
            refused_batches: self.refused_batches.load(Relaxed),
            refused_reasons: self
                .reasons
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .clone(),
            publish_failures: self.publish_failures.load(Relaxed),
            cpu_s: self.cpu_ns.load(Relaxed) as f64 * 1e-9,
            zenoh_cpu_s: zenoh_threads_cpu_s(),
            clock: None,
            rt_priority: None,
            bridge_life: 0,
        }
    }
}

/// CPU time of this process's zenoh runtime threads (zenoh names them
/// `app-N`, `acc-N`, `tx-N`, `rx-N`, `net-N`) [s], from /proc (10 ms steps).
pub fn zenoh_threads_cpu_s() -> f64 {
    // SAFETY: sysconf takes a constant and only returns a number.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return 0.0;
    };
    let mut ticks = 0u64;
    for t in tasks.flatten() {
        let name = std::fs::read_to_string(t.path().join("comm")).unwrap_or_default();
        if !is_zenoh_thread(name.trim()) {
            continue;
        }
        // Fields 14 and 15 (utime, stime) after the parenthesised name.
        let stat = std::fs::read_to_string(t.path().join("stat")).unwrap_or_default();
        let Some((_, rest)) = stat.rsplit_once(')') else {
            continue;
        };
        let f: Vec<&str> = rest.split_whitespace().collect();
        let get = |i: usize| f.get(i).and_then(|v| v.parse::<u64>().ok()).unwrap_or(0);
        ticks += get(11) + get(12);
    }
    if hz > 0 {
        ticks as f64 / hz as f64
    } else {
        0.0
    }
}

/// Whether a thread of this name is one of zenoh's runtime threads.
pub fn is_zenoh_thread(name: &str) -> bool {
    name.split_once('-').is_some_and(|(rt, n)| {
        ["app", "acc", "tx", "rx", "net"].contains(&rt) && n.parse::<u32>().is_ok()
    })
}

/// CPU time the calling thread has used [ns].
pub fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes one timespec we own; the clock id is valid on Linux.
    let rc = unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    if rc != 0 {
        return 0;
    }
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

#[cfg(test)]
mod tests {
    use super::*;
    use hil_core::msg::{ClutchCommand, Sensors};

    #[test]
    fn counts_are_kept_per_service_and_reasons_once() {
        let c = Counters::default();
        c.sent(&Item::Sensors(Sensors::default()));
        c.sent(&Item::Sensors(Sensors::default()));
        c.delivered(&Item::Command(ClutchCommand::default()));
        c.delivered(&Item::Event(Event::ControllerDone, 3));
        c.sent(&Item::Attach(vec![]));
        c.refused("x".into());
        c.refused("x".into());
        let s = c.snapshot();
        assert_eq!(s.sent.get("plant/sensors"), Some(&2));
        assert_eq!(s.sent.len(), 1, "bridge messages are not bus items");
        assert_eq!(s.delivered.get("controller/command"), Some(&1));
        assert_eq!(s.delivered.get("lockstep/controller_done"), Some(&1));
        assert_eq!((s.refused_batches, s.refused_reasons.len()), (2, 1));
        let spin = std::time::Instant::now();
        while spin.elapsed().as_millis() < 5 {}
        assert!(thread_cpu_ns() > 0);
    }
}
