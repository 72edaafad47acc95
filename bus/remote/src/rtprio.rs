//! Real-time priority for the bridge's path: its own threads and the zenoh
//! runtime threads of the process, SCHED_FIFO just below the loops that do
//! not wait for it (plant, actuator) and above the ECU that does. On a
//! machine whose loops run SCHED_FIFO, a bridge left at SCHED_OTHER waits
//! behind everything else (the logger's flush among it) and its tail
//! latency costs the ECU a plant tick.

/// The bridge's priority in a run whose plant runs at `top`: five below it
/// (actuator `top − 1`, ECU `top − 10` in the rig's default layout).
pub fn bridge_priority(top: i32) -> i32 {
    (top - 5).max(1)
}

/// SCHED_FIFO at `prio` for thread `tid` (0: the calling thread); false if
/// the OS refused (no permission).
pub fn set_fifo(tid: libc::pid_t, prio: i32) -> bool {
    let param = libc::sched_param {
        sched_priority: prio,
    };
    // SAFETY: sched_setscheduler reads one sched_param we own; a bad tid or
    // a refused priority is an error return, nothing else.
    unsafe { libc::sched_setscheduler(tid, libc::SCHED_FIFO, &param) == 0 }
}

/// The thread ids of this process's zenoh runtime threads (`app-N`,
/// `acc-N`, `tx-N`, `rx-N`, `net-N`).
pub fn zenoh_threads() -> Vec<libc::pid_t> {
    let Ok(tasks) = std::fs::read_dir("/proc/self/task") else {
        return Vec::new();
    };
    tasks
        .flatten()
        .filter(|t| {
            let name = std::fs::read_to_string(t.path().join("comm")).unwrap_or_default();
            crate::stats::is_zenoh_thread(name.trim())
        })
        .filter_map(|t| t.file_name().to_str()?.parse().ok())
        .collect()
}

/// Raises every zenoh thread to `prio`; the number the OS refused.
pub fn raise_path_of_zenoh(prio: i32) -> usize {
    zenoh_threads()
        .into_iter()
        .filter(|&tid| !set_fifo(tid, prio))
        .count()
}

/// Raises the calling thread and every zenoh thread to `prio`; the number
/// of threads the OS refused (0: all raised).
pub fn raise_path(prio: i32) -> usize {
    usize::from(!set_fifo(0, prio)) + raise_path_of_zenoh(prio)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_bridge_sits_between_the_actuator_and_the_ecu() {
        assert_eq!(bridge_priority(80), 75);
        assert!(bridge_priority(80) < 79 && bridge_priority(80) > 70);
        assert_eq!(bridge_priority(3), 1);
    }
}
