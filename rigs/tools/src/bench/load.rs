//! CPU load for `rig bench --load N`.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;

/// Background CPU load started by [`spawn_cpu_load`]; stops and joins its
/// threads when dropped.
#[derive(Debug)]
pub struct LoadGuard {
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
}

impl LoadGuard {
    /// Number of busy threads running.
    pub fn threads(&self) -> usize {
        self.threads.len()
    }
}

impl Drop for LoadGuard {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// Starts `n` threads that burn CPU (a tight integer loop, no memory traffic
/// to speak of, no syscalls) until the returned guard is dropped — the
/// `--load N` of `rig bench`, to measure under load (SPEC §10, "CPU load").
///
/// The threads run at normal priority (SCHED_OTHER, not pinned, inheriting
/// nothing from [`rt::apply`], which changes only the thread that calls
/// it): an ordinary competing workload, like `stress-ng --cpu N`, so a loop
/// with SCHED_FIFO priority preempts them and one without competes with them
/// for the 2 cores. `n == 0` starts nothing. Threads that cannot be started
/// (resource limits) are skipped; [`LoadGuard::threads`] tells how many run.
///
/// ```ignore
/// let _load = spawn_cpu_load(2);
/// let bare = bare_loop(10.0, &knobs); // measured under load
/// // load stops here
/// ```
pub fn spawn_cpu_load(n: usize) -> LoadGuard {
    let stop = Arc::new(AtomicBool::new(false));
    let threads = (0..n)
        .filter_map(|i| {
            let stop = Arc::clone(&stop);
            std::thread::Builder::new()
                .name(format!("bench-load-{i}"))
                .spawn(move || {
                    let mut x: u64 = 0x9e37_79b9_7f4a_7c15 ^ i as u64;
                    while !stop.load(Ordering::Relaxed) {
                        for _ in 0..1024 {
                            // xorshift: cheap, and the optimiser cannot drop it
                            x ^= x << 13;
                            x ^= x >> 7;
                            x ^= x << 17;
                        }
                        std::hint::black_box(x);
                    }
                })
                .ok()
        })
        .collect();
    LoadGuard { stop, threads }
}
