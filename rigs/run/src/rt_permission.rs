//! RT priority by default where it is permitted, as ros2_control's
//! controller manager does: a realtime run asks for the rate-monotonic
//! SCHED_FIFO layout (and `mlockall`) when the user may have it — root or
//! CAP_SYS_NICE (the rig's own, or file capabilities on the loop binaries),
//! or an RLIMIT_RTPRIO that allows it — and otherwise runs as before and says
//! in one line what was refused and how to allow it. `--no-rt` or
//! `[timing] rt = "off"` turns it off; an explicit `rt_priority` is always
//! used as given. The decision goes to `summary.rt.default`; what each
//! process was granted is `summary.rt.obtained`.

use std::ffi::CString;
use std::path::Path;

use serde::Serialize;

use crate::spec::RunSpec;
use crate::summary::RtDecision;

/// The plant's priority in the default layout (actuator 79, ECU 70), as
/// `rig bench --rt-priority 80` and cyclictest's usual `-p 80`.
pub const DEFAULT_TOP_PRIORITY: i32 = 80;

const CAP_IPC_LOCK: u32 = 14;
const CAP_SYS_NICE: u32 = 23;

/// What this user may have, as probed before a run.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Permission {
    /// Highest SCHED_FIFO priority permitted (None: none).
    pub max_priority: Option<i32>,
    /// Why: "root", "CAP_SYS_NICE", "file capabilities", "RLIMIT_RTPRIO 50", or
    /// why not ("not root, no CAP_SYS_NICE, RLIMIT_RTPRIO 0").
    pub priority_because: String,
    /// `mlockall` will be granted (CAP_IPC_LOCK or RLIMIT_MEMLOCK unlimited).
    pub mlock: bool,
    pub mlock_because: String,
    /// `/dev/cpu_dma_latency` is writable (PM QoS).
    pub cpu_dma_latency: bool,
}

/// The effective capability set of this process (`/proc/self/status` CapEff).
fn effective_caps() -> u64 {
    std::fs::read_to_string("/proc/self/status")
        .ok()
        .and_then(|s| {
            s.lines()
                .find_map(|l| l.strip_prefix("CapEff:"))
                .and_then(|v| u64::from_str_radix(v.trim(), 16).ok())
        })
        .unwrap_or(0)
}

/// The soft limit of `resource` (`u64::MAX`: unlimited).
fn soft_limit(resource: libc::__rlimit_resource_t) -> u64 {
    let mut r = libc::rlimit {
        rlim_cur: 0,
        rlim_max: 0,
    };
    // SAFETY: `r` is a valid, writable rlimit that outlives the call.
    let rc = unsafe { libc::getrlimit(resource, &mut r) };
    if rc != 0 {
        return 0;
    }
    if r.rlim_cur == libc::RLIM_INFINITY {
        u64::MAX
    } else {
        r.rlim_cur
    }
}

/// Capabilities a binary's file grants (+ep) when run: `security.capability`
/// (struct vfs_cap_data: magic_etc with the effective flag, then the
/// permitted and inheritable words of caps 0..31).
fn file_caps(path: &Path) -> u64 {
    let Ok(c_path) = CString::new(path.as_os_str().as_encoded_bytes()) else {
        return 0;
    };
    let name = c"security.capability";
    let mut buf = [0u8; 24];
    // SAFETY: both strings are NUL-terminated and outlive the call; `buf`
    // is writable for its full length, which is what we pass.
    let n = unsafe {
        libc::getxattr(
            c_path.as_ptr(),
            name.as_ptr(),
            buf.as_mut_ptr().cast(),
            buf.len(),
        )
    };
    if n < 12 {
        return 0;
    }
    let word = |i: usize| u32::from_le_bytes([buf[i], buf[i + 1], buf[i + 2], buf[i + 3]]);
    let effective = word(0) & 1 == 1;
    let permitted_low = word(4);
    let permitted_high = if n >= 20 { word(12) } else { 0 };
    if effective {
        u64::from(permitted_low) | (u64::from(permitted_high) << 32)
    } else {
        0
    }
}

fn has(caps: u64, cap: u32) -> bool {
    caps & (1u64 << cap) != 0
}

/// Probes what the processes the rig spawns may have. `loop_binaries`: their
/// paths (file capabilities count when every loop binary has them).
pub fn probe(loop_binaries: &[std::path::PathBuf]) -> Permission {
    // SAFETY: geteuid has no arguments and cannot fail.
    let root = unsafe { libc::geteuid() } == 0;
    let own = effective_caps();
    let files = if loop_binaries.is_empty() {
        0
    } else {
        loop_binaries
            .iter()
            .map(|p| file_caps(p))
            .fold(u64::MAX, |a, c| a & c)
    };
    let rtprio = soft_limit(libc::RLIMIT_RTPRIO);
    let (max_priority, priority_because) = if has(own, CAP_SYS_NICE) {
        (
            Some(99),
            if root { "root" } else { "CAP_SYS_NICE" }.to_string(),
        )
    } else if has(files, CAP_SYS_NICE) {
        (Some(99), "file capabilities (cap_sys_nice)".to_string())
    } else if rtprio > 0 {
        (
            Some(rtprio.min(99) as i32),
            format!("RLIMIT_RTPRIO {}", rtprio.min(99)),
        )
    } else {
        (
            None,
            format!(
                "{}, no CAP_SYS_NICE, RLIMIT_RTPRIO 0",
                if root {
                    "root without CAP_SYS_NICE"
                } else {
                    "not root"
                }
            ),
        )
    };
    let memlock = soft_limit(libc::RLIMIT_MEMLOCK);
    let (mlock, mlock_because) = if has(own, CAP_IPC_LOCK) || has(files, CAP_IPC_LOCK) {
        (true, "CAP_IPC_LOCK".to_string())
    } else if memlock == u64::MAX {
        (true, "RLIMIT_MEMLOCK unlimited".to_string())
    } else {
        (false, format!("RLIMIT_MEMLOCK {} KiB", memlock / 1024))
    };
    let dev = c"/dev/cpu_dma_latency";
    // SAFETY: a NUL-terminated path that outlives the call.
    let cpu_dma_latency = unsafe { libc::access(dev.as_ptr(), libc::W_OK) } == 0;
    Permission {
        max_priority,
        priority_because,
        mlock,
        mlock_because,
        cpu_dma_latency,
    }
}

/// How to allow what was refused (limits.d for a group or user, or file
/// capabilities on the loop binaries).
pub fn how_to_allow() -> String {
    format!(
        "allow it with `@<group> - rtprio 99` and `@<group> - memlock unlimited` in /etc/security/limits.d/99-clutch-hil.conf (then log in again), or `sudo setcap cap_sys_nice,cap_ipc_lock+ep` on target/release/{{{}}}; --no-rt or [timing] rt = \"off\" silences this",
        hil_core::tasks::binaries().collect::<Vec<_>>().join(",")
    )
}

/// Applies the default to a realtime run's spec: the RT layout when
/// permitted (`rt_priority`, `mlockall` when that is permitted too, PM QoS
/// only where it can be held), nothing otherwise.
pub fn apply(spec: &mut RunSpec, no_rt: bool, p: &Permission) -> RtDecision {
    let t = &mut spec.timing;
    if t.rt_priority.is_some() {
        return RtDecision {
            rt: "explicit".into(),
            rt_priority: t.rt_priority,
            mlockall: t.mlockall,
            because: "timing.rt_priority is set".into(),
            refused: None,
            cpus: None,
        };
    }
    if no_rt || t.rt == hil_bus::config::RtDefault::Off {
        return RtDecision {
            rt: "off".into(),
            rt_priority: None,
            mlockall: t.mlockall,
            because: if no_rt {
                "--no-rt"
            } else {
                "timing.rt = \"off\""
            }
            .into(),
            refused: None,
            cpus: None,
        };
    }
    let Some(max) = p.max_priority else {
        return RtDecision {
            rt: "refused".into(),
            rt_priority: None,
            mlockall: t.mlockall,
            because: p.priority_because.clone(),
            refused: Some(format!(
                "rig: SCHED_FIFO not permitted ({}): running without RT priority, timing will be noisier; {}",
                p.priority_because,
                how_to_allow()
            )),
            cpus: None,
        };
    };
    let top = DEFAULT_TOP_PRIORITY.min(max);
    t.rt_priority = Some(top);
    let mut refused = None;
    if p.mlock {
        t.mlockall = true;
    } else if !t.mlockall {
        refused = Some(format!(
            "rig: SCHED_FIFO {top} granted ({}), mlockall not permitted ({}): pages may fault; {}",
            p.priority_because,
            p.mlock_because,
            how_to_allow()
        ));
    }
    // The layout's PM QoS request (0 µs) only where it can be held.
    if t.cpu_dma_latency_us.is_none() && !p.cpu_dma_latency {
        t.cpu_dma_latency_us = Some(-1);
    }
    RtDecision {
        rt: "granted".into(),
        rt_priority: Some(top),
        mlockall: t.mlockall,
        because: format!("{}; mlockall: {}", p.priority_because, p.mlock_because),
        refused,
        cpus: None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn spec() -> RunSpec {
        RunSpec::resolve("tip-in", None, &[]).unwrap()
    }

    fn permitted(max: Option<i32>, mlock: bool) -> Permission {
        Permission {
            max_priority: max,
            priority_because: if max.is_some() {
                "RLIMIT_RTPRIO 50"
            } else {
                "not root"
            }
            .into(),
            mlock,
            mlock_because: if mlock {
                "CAP_IPC_LOCK"
            } else {
                "RLIMIT_MEMLOCK 8192 KiB"
            }
            .into(),
            cpu_dma_latency: false,
        }
    }

    #[test]
    fn permitted_runs_get_the_rate_monotonic_layout_capped_at_the_limit() {
        let mut s = spec();
        let d = apply(&mut s, false, &permitted(Some(99), true));
        assert_eq!(
            (d.rt.as_str(), d.rt_priority, d.refused.clone()),
            ("granted", Some(80), None)
        );
        assert!(s.timing.mlockall);
        assert_eq!(s.timing.cpu_dma_latency_us, Some(-1));
        let mut s = spec();
        let d = apply(&mut s, false, &permitted(Some(50), false));
        assert_eq!(d.rt_priority, Some(50));
        assert!(!s.timing.mlockall);
        assert!(d.refused.unwrap().contains("mlockall not permitted"));
        let prio = |p| s.timing.for_process(p).knobs.rt_priority;
        use hil_bus::config::TimedProcess::*;
        assert_eq!(
            (prio(Plant), prio(Actuator), prio(Controller), prio(Viewer)),
            (Some(50), Some(49), Some(40), None)
        );
    }

    #[test]
    fn refused_off_and_explicit_leave_the_spec_alone() {
        let before = spec();
        let mut s = spec();
        let d = apply(&mut s, false, &permitted(None, false));
        assert_eq!(d.rt, "refused");
        let line = d.refused.unwrap();
        assert!(
            line.contains("limits.d") && line.contains("setcap"),
            "{line}"
        );
        assert_eq!(line.lines().count(), 1);
        assert_eq!(s, before);
        let d = apply(&mut s, true, &permitted(Some(99), true));
        assert_eq!((d.rt.as_str(), d.refused), ("off", None));
        assert_eq!(s, before);
        s.timing.rt = hil_bus::config::RtDefault::Off;
        assert_eq!(apply(&mut s, false, &permitted(Some(99), true)).rt, "off");
        let mut s = spec();
        s.timing.rt_priority = Some(30);
        let d = apply(&mut s, false, &permitted(None, false));
        assert_eq!((d.rt.as_str(), d.rt_priority), ("explicit", Some(30)));
    }
}
