//! The OS real-time knobs of a loop process: SCHED_FIFO priority, CPU
//! affinity, mlockall, timer slack, spin tail, and the PM QoS request on
//! `/dev/cpu_dma_latency`. A refused knob is a warning, never a failure.

use serde::{Deserialize, Serialize};

use crate::files::FileError;
use hil_core::error::FieldError;

/// Requested OS real-time settings, from the scenario's timing section or flags.
/// Every field is optional; the default asks for nothing special.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RtKnobs {
    /// SCHED_FIFO priority (1..=99) for the calling thread.
    pub rt_priority: Option<i32>,
    /// CPU affinity of the calling thread (CPU indices).
    pub cpus: Option<Vec<usize>>,
    /// Lock all current and future pages (`mlockall(MCL_CURRENT|MCL_FUTURE)`),
    /// and pre-fault some stack. Call [`apply`] after creating the iceoryx2
    /// ports, so their shared memory is locked too.
    pub mlockall: bool,
    /// Timer slack of the calling thread [ns] (default is 50 µs for normal
    /// threads; 1 is the smallest, 0 would mean "reset to default").
    pub timer_slack_ns: Option<u64>,
    /// Busy-spin tail before each deadline [µs] (0 = sleep only).
    pub spin_us: u64,
}

impl RtKnobs {
    /// The spin tail in ns, for [`PeriodicTimer::set_spin_ns`].
    pub fn spin_ns(&self) -> u64 {
        self.spin_us.saturating_mul(1000)
    }

    /// Checks the values before anything is applied; the error names the field.
    pub fn validate(&self) -> Result<(), FieldError> {
        if let Some(p) = self.rt_priority {
            if !(1..=99).contains(&p) {
                return Err(FieldError::new(
                    "rt_priority",
                    format!("must be in 1..=99, got {p}"),
                ));
            }
        }
        if let Some(cpus) = &self.cpus {
            if cpus.is_empty() {
                return Err(FieldError::new("cpus", "must list at least one CPU"));
            }
            if let Some(c) = cpus.iter().find(|&&c| c >= CpuSet::CAPACITY) {
                return Err(FieldError::new(
                    "cpus",
                    format!("CPU index {c} is out of range (< {})", CpuSet::CAPACITY),
                ));
            }
        }
        if let Some(s) = self.timer_slack_ns {
            if s == 0 || s > 1_000_000_000 {
                return Err(FieldError::new(
                    "timer_slack_ns",
                    format!("must be in 1..=1000000000, got {s}"),
                ));
            }
        }
        if self.spin_us > 100_000 {
            return Err(FieldError::new(
                "spin_us",
                format!("must be at most 100000 (0.1 s), got {}", self.spin_us),
            ));
        }
        Ok(())
    }
}

/// What the OS actually gave, to go next to the request in summary.json.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct RtObtained {
    /// Scheduling policy of the calling thread after `apply` ("SCHED_FIFO", "SCHED_OTHER", ...).
    pub sched_policy: String,
    /// Real-time priority obtained (None unless SCHED_FIFO/SCHED_RR).
    pub rt_priority: Option<i32>,
    /// CPUs the calling thread may run on after `apply`.
    pub cpus: Vec<usize>,
    /// Whether mlockall succeeded (false if not requested).
    pub mlockall: bool,
    /// Timer slack of the calling thread after `apply` [ns].
    pub timer_slack_ns: u64,
    /// Spin tail in use [µs] (always as requested; needs no permission).
    pub spin_us: u64,
    /// One line per refused or adjusted request.
    pub warnings: Vec<String>,
}

fn os_error() -> String {
    std::io::Error::last_os_error().to_string()
}

/// Scheduling policy and (for SCHED_FIFO/RR) priority of thread `tid`
/// (0 = the calling thread).
fn policy_of(tid: libc::pid_t) -> (String, Option<i32>) {
    // SAFETY: sched_getscheduler takes only an id and reads no memory of ours.
    let policy = unsafe { libc::sched_getscheduler(tid) };
    let mut param = libc::sched_param { sched_priority: 0 };
    // SAFETY: `param` is a valid, writable sched_param that outlives the call.
    let rc = unsafe { libc::sched_getparam(tid, &mut param) };
    let prio = (rc == 0 && matches!(policy, libc::SCHED_FIFO | libc::SCHED_RR))
        .then_some(param.sched_priority);
    (policy_name(policy).to_string(), prio)
}

fn policy_name(policy: i32) -> &'static str {
    match policy {
        libc::SCHED_OTHER => "SCHED_OTHER",
        libc::SCHED_FIFO => "SCHED_FIFO",
        libc::SCHED_RR => "SCHED_RR",
        libc::SCHED_BATCH => "SCHED_BATCH",
        libc::SCHED_IDLE => "SCHED_IDLE",
        _ => "unknown",
    }
}

/// Number of CPUs configured on this machine (at least 1).
fn configured_cpus() -> usize {
    // SAFETY: sysconf only reads a system value; no pointers involved.
    let n = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_CONF) };
    n.max(1) as usize
}

/// A `cpu_set_t` behind a safe interface: the only place in this module that
/// touches the raw affinity API.
struct CpuSet(libc::cpu_set_t);

impl CpuSet {
    /// Highest CPU index a set can hold, plus one.
    const CAPACITY: usize = libc::CPU_SETSIZE as usize;

    fn empty() -> Self {
        // SAFETY: cpu_set_t is a plain bit array; all zeroes is the empty set.
        CpuSet(unsafe { std::mem::zeroed() })
    }

    /// Adds CPU `c`; indices at or above [`Self::CAPACITY`] are ignored.
    fn insert(&mut self, c: usize) {
        if c < Self::CAPACITY {
            // SAFETY: `c` is in range and CPU_SET only writes inside the set.
            unsafe { libc::CPU_SET(c, &mut self.0) };
        }
    }

    fn cpus(&self) -> Vec<usize> {
        (0..Self::CAPACITY)
            // SAFETY: `c` is in range and CPU_ISSET only reads the set.
            .filter(|&c| unsafe { libc::CPU_ISSET(c, &self.0) })
            .collect()
    }

    /// The affinity of thread `tid` (0 = the calling thread).
    fn of_thread(tid: libc::pid_t) -> std::io::Result<Self> {
        let mut set = Self::empty();
        // SAFETY: the size passed is the size of the set the kernel writes to.
        let rc = unsafe {
            libc::sched_getaffinity(tid, std::mem::size_of::<libc::cpu_set_t>(), &mut set.0)
        };
        if rc == 0 {
            Ok(set)
        } else {
            Err(std::io::Error::last_os_error())
        }
    }

    /// Pins thread `tid` (0 = the calling thread) to this set.
    fn apply_to_thread(&self, tid: libc::pid_t) -> std::io::Result<()> {
        // SAFETY: the size passed is the size of the set the kernel reads.
        let rc = unsafe {
            libc::sched_setaffinity(tid, std::mem::size_of::<libc::cpu_set_t>(), &self.0)
        };
        if rc == 0 {
            Ok(())
        } else {
            Err(std::io::Error::last_os_error())
        }
    }
}

/// The CPUs the calling thread may run on (its affinity).
pub fn current_cpus() -> Vec<usize> {
    CpuSet::of_thread(0).map(|s| s.cpus()).unwrap_or_default()
}

fn current_timer_slack_ns() -> u64 {
    // SAFETY: PR_GET_TIMERSLACK takes no pointer and returns the slack.
    let r = unsafe { libc::prctl(libc::PR_GET_TIMERSLACK, 0, 0, 0, 0) };
    r.max(0) as u64
}

/// Touch this much stack once after mlockall, so the first deep call in the
/// loop does not page-fault. Small enough for a 2 MiB thread stack.
const STACK_PREFAULT_BYTES: usize = 256 * 1024;

#[inline(never)]
fn prefault_stack() {
    let buf = [0u8; STACK_PREFAULT_BYTES];
    std::hint::black_box(&buf);
}

/// Applies the knobs to the calling thread (priority, affinity, timer slack)
/// and process (mlockall). Never fails: each refusal becomes one warning line
/// in [`RtObtained::warnings`] and the loop runs with what it got. Invalid
/// values (see [`RtKnobs::validate`]) are reported as warnings too, so call
/// `validate` up front to reject them as bad input instead.
///
/// Not real-time safe (syscalls, allocation): call once before the loop.
pub fn apply(knobs: &RtKnobs) -> RtObtained {
    let mut warnings = Vec::new();
    let mut mlocked = false;

    if let Some(cpus) = &knobs.cpus {
        let online = configured_cpus();
        let mut set = CpuSet::empty();
        let mut any = false;
        for &c in cpus {
            if c >= online || c >= CpuSet::CAPACITY {
                warnings.push(format!(
                    "cpus: CPU {c} does not exist (this machine has {online}); ignored"
                ));
            } else {
                set.insert(c);
                any = true;
            }
        }
        if any {
            if let Err(e) = set.apply_to_thread(0) {
                warnings.push(format!(
                    "cpus: sched_setaffinity({cpus:?}) refused: {e}; running unpinned"
                ));
            }
        } else {
            warnings.push("cpus: no usable CPU in the list; running unpinned".into());
        }
    }

    if knobs.mlockall {
        // SAFETY: mlockall takes only flags and touches no memory of ours.
        let rc = unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) };
        if rc == 0 {
            mlocked = true;
            prefault_stack();
        } else {
            warnings.push(format!("mlockall: refused: {} (needs CAP_IPC_LOCK or a higher RLIMIT_MEMLOCK); pages may fault", os_error()));
        }
    }

    if let Some(slack) = knobs.timer_slack_ns {
        // 0 would reset to the default slack, not "no slack": use 1 instead.
        let slack = slack.max(1);
        // SAFETY: PR_SET_TIMERSLACK takes a value, no pointer.
        let rc = unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, slack as libc::c_ulong, 0, 0, 0) };
        if rc != 0 {
            warnings.push(format!(
                "timer_slack_ns: prctl(PR_SET_TIMERSLACK, {slack}) refused: {}",
                os_error()
            ));
        }
    }

    // Priority last, so the set-up above still runs at normal priority.
    if let Some(prio) = knobs.rt_priority {
        // SAFETY: both calls take only a policy constant.
        let (lo, hi) = unsafe {
            (
                libc::sched_get_priority_min(libc::SCHED_FIFO),
                libc::sched_get_priority_max(libc::SCHED_FIFO),
            )
        };
        if prio < lo || prio > hi {
            warnings.push(format!(
                "rt_priority: {prio} is outside {lo}..={hi}; staying at normal priority"
            ));
        } else {
            let param = libc::sched_param {
                sched_priority: prio,
            };
            // SAFETY: `param` is a valid sched_param that outlives the call.
            let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
            if rc != 0 {
                warnings.push(format!(
                    "rt_priority: SCHED_FIFO {prio} refused: {} (needs root/CAP_SYS_NICE or RLIMIT_RTPRIO); staying at normal priority",
                    os_error()
                ));
            }
        }
    }

    let (sched_policy, rt_priority) = policy_of(0);
    if knobs.rt_priority.is_some() && rt_priority.is_some() && knobs.spin_us > 0 {
        warnings.push(format!(
            "spin_us: spinning {} µs per cycle at SCHED_FIFO can starve other processes on a 2-core machine",
            knobs.spin_us
        ));
    }
    RtObtained {
        sched_policy,
        rt_priority,
        cpus: current_cpus(),
        mlockall: mlocked,
        timer_slack_ns: current_timer_slack_ns(),
        spin_us: knobs.spin_us,
        warnings,
    }
}

/// A held PM QoS request on `/dev/cpu_dma_latency`: while it is open, no
/// CPU enters an idle state whose exit latency exceeds the value, which is
/// what `cyclictest` does by default (it writes 0). On this kind of VM the
/// guest idle driver (haltpoll) then polls instead of halting, and a timer
/// wake-up no longer pays the exit from halt (tens of µs, sometimes far
/// more). System-wide; released when dropped.
#[derive(Debug)]
pub struct CpuDmaLatency {
    _file: std::fs::File,
    pub latency_us: i32,
}

/// The PM QoS request (`timing.cpu_dma_latency_us`) was refused.
#[derive(Debug, thiserror::Error)]
#[error("cpu_dma_latency_us: {0}")]
pub struct CpuDmaLatencyError(pub FileError);

/// Requests a CPU wake-up latency limit of `latency_us` (0 = never sleep
/// deeper than polling) for as long as the returned guard lives. Needs root
/// (the file is mode 600). Not real-time safe; call before the loops.
pub fn request_cpu_dma_latency(latency_us: i32) -> Result<CpuDmaLatency, CpuDmaLatencyError> {
    use std::io::Write as _;
    let path = std::path::Path::new("/dev/cpu_dma_latency");
    let mut f = std::fs::OpenOptions::new()
        .write(true)
        .open(path)
        .map_err(|e| CpuDmaLatencyError(FileError::new(path, "open", e)))?;
    // The kernel takes a binary s32 (or a hex string); binary is unambiguous.
    f.write_all(&latency_us.to_ne_bytes())
        .map_err(|e| CpuDmaLatencyError(FileError::new(path, "write", e)))?;
    Ok(CpuDmaLatency {
        _file: f,
        latency_us,
    })
}

/// Applies the knobs that can be set from outside to every thread of
/// another process `pid` (the logger, which runs no loop of ours): CPU
/// affinity (`sched_setaffinity` on each `/proc/PID/task/*`) and timer slack
/// (`/proc/PID/timerslack_ns`, needs CAP_SYS_NICE for another process).
/// Priority, spin and mlockall are not applied (the logger is never
/// real-time; `TimingSpec::validate` rejects them for it). Never fails:
/// refusals become warnings. Not real-time safe.
pub fn apply_to_process(pid: u32, knobs: &RtKnobs) -> RtObtained {
    let mut warnings = Vec::new();
    let tids: Vec<i32> = std::fs::read_dir(format!("/proc/{pid}/task"))
        .map(|d| {
            d.filter_map(|e| e.ok()?.file_name().to_str()?.parse().ok())
                .collect()
        })
        .unwrap_or_else(|_| vec![pid as i32]);
    if let Some(cpus) = &knobs.cpus {
        let online = configured_cpus();
        let mut set = CpuSet::empty();
        let usable: Vec<usize> = cpus
            .iter()
            .copied()
            .filter(|&c| c < online && c < CpuSet::CAPACITY)
            .collect();
        for &c in &usable {
            set.insert(c);
        }
        if usable.len() < cpus.len() {
            warnings.push(format!(
                "cpus: some of {cpus:?} do not exist (this machine has {online}); ignored"
            ));
        }
        if usable.is_empty() {
            warnings.push("cpus: no usable CPU in the list; running unpinned".into());
        } else {
            for &tid in &tids {
                if let Err(e) = set.apply_to_thread(tid) {
                    warnings.push(format!(
                        "cpus: sched_setaffinity(thread {tid}, {cpus:?}) refused: {e}"
                    ));
                }
            }
        }
    }
    if let Some(slack) = knobs.timer_slack_ns {
        for &tid in &tids {
            match std::fs::write(
                format!("/proc/{pid}/task/{tid}/timerslack_ns"),
                slack.max(1).to_string(),
            ) {
                // A thread that ended meanwhile needs no slack.
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                    warnings.push(format!("timer_slack_ns: thread {tid}: {e}"));
                    break;
                }
                _ => {}
            }
        }
    }
    // What the main thread has now.
    let cpus = CpuSet::of_thread(pid as libc::pid_t)
        .map(|s| s.cpus())
        .unwrap_or_default();
    let (sched_policy, _) = policy_of(pid as libc::pid_t);
    let timer_slack_ns = std::fs::read_to_string(format!("/proc/{pid}/timerslack_ns"))
        .ok()
        .and_then(|t| t.trim().parse().ok())
        .unwrap_or(0);
    RtObtained {
        sched_policy,
        rt_priority: None,
        cpus,
        mlockall: false,
        timer_slack_ns,
        spin_us: 0,
        warnings,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn knobs_validate_names_the_field() {
        assert!(RtKnobs::default().validate().is_ok());
        let e = RtKnobs {
            rt_priority: Some(150),
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(e.key, "rt_priority", "{e}");
        let e = RtKnobs {
            cpus: Some(vec![]),
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(e.key, "cpus", "{e}");
        let e = RtKnobs {
            timer_slack_ns: Some(0),
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(e.key, "timer_slack_ns", "{e}");
        let e = RtKnobs {
            spin_us: 1_000_000,
            ..Default::default()
        }
        .validate()
        .unwrap_err();
        assert_eq!(e.key, "spin_us", "{e}");
    }

    #[test]
    fn knobs_deserialize_and_reject_unknown_fields() {
        let k: RtKnobs =
            toml::from_str("rt_priority = 80\ncpus = [1]\nmlockall = true\nspin_us = 150").unwrap();
        assert_eq!(k.rt_priority, Some(80));
        assert_eq!(k.cpus, Some(vec![1]));
        assert!(k.mlockall);
        assert_eq!(k.spin_us, 150);
        assert_eq!(k.timer_slack_ns, None);
        assert!(toml::from_str::<RtKnobs>("rt_prio = 80").is_err());
    }

    /// Runs in a child thread so the priority/affinity changes do not leak
    /// into other tests (both are per-thread on Linux).
    #[test]
    fn apply_never_fails_and_reports_what_it_got() {
        std::thread::spawn(|| {
            let before = current_cpus();
            assert!(!before.is_empty());
            // an impossible CPU and a priority out of range: warnings, no panic
            let k = RtKnobs {
                rt_priority: Some(1000),
                cpus: Some(vec![4000]),
                mlockall: false,
                timer_slack_ns: Some(1),
                spin_us: 0,
            };
            let got = apply(&k);
            assert!(
                got.warnings.iter().any(|w| w.starts_with("rt_priority:")),
                "{:?}",
                got.warnings
            );
            assert!(
                got.warnings.iter().any(|w| w.starts_with("cpus:")),
                "{:?}",
                got.warnings
            );
            assert_eq!(
                got.cpus, before,
                "failed pinning must leave affinity unchanged"
            );
            assert_eq!(got.rt_priority, None);
            assert_eq!(got.sched_policy, "SCHED_OTHER");
            assert_eq!(got.timer_slack_ns, 1, "timer slack needs no privilege");

            // pin to the first allowed CPU: always permitted for one's own thread
            let first = before[0];
            let got = apply(&RtKnobs {
                cpus: Some(vec![first]),
                ..Default::default()
            });
            assert!(got.warnings.is_empty(), "{:?}", got.warnings);
            assert_eq!(got.cpus, vec![first]);

            // SCHED_FIFO may or may not be allowed; either way it must be coherent
            let got = apply(&RtKnobs {
                rt_priority: Some(10),
                ..Default::default()
            });
            match got.rt_priority {
                Some(p) => {
                    assert_eq!(p, 10);
                    assert_eq!(got.sched_policy, "SCHED_FIFO");
                    assert!(got.warnings.is_empty());
                }
                None => assert!(got.warnings.iter().any(|w| w.starts_with("rt_priority:"))),
            }
        })
        .join()
        .unwrap();
    }
}
