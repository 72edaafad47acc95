//! Kernel activity on this host that delays the real-time loops and that the
//! rig cannot remove by itself, found so a run can say so.
//!
//! Measured (PERFORMANCE.md, "The plant's once-a-second late wake"): DAMON's
//! kernel thread (`kdamond.N`, here proactive reclaim: operations `paddr`,
//! scheme `pageout`) ran for 0.2–0.4 ms at a time on the plant's CPU; on a
//! kernel without preemption (`PREEMPT_NONE`) a SCHED_FIFO loop that wakes
//! then waits until it yields. It is the once-a-second late wake of issue 30:
//! with DAMON off the plant's p99.9 wake-up lateness fell from 67–175 µs to
//! 36–51 µs.

use std::path::Path;

/// One line per running DAMON kernel thread under `sys` (normally `/sys`),
/// naming it, what it does and how to turn it off.
pub fn warnings(sys: &Path) -> Vec<String> {
    let dir = sys.join("kernel/mm/damon/admin/kdamonds");
    let Ok(entries) = std::fs::read_dir(&dir) else {
        return vec![];
    };
    let mut ids: Vec<String> = entries
        .flatten()
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.chars().all(|c| c.is_ascii_digit()))
        .collect();
    ids.sort();
    let read = |p: &Path| {
        std::fs::read_to_string(p)
            .map(|s| s.trim().to_string())
            .unwrap_or_default()
    };
    ids.into_iter()
        .filter(|id| read(&dir.join(id).join("state")) == "on")
        .map(|id| {
            let ctx = dir.join(&id).join("contexts/0");
            let ops = read(&ctx.join("operations"));
            let action = read(&ctx.join("schemes/0/action"));
            let what = match (ops.is_empty(), action.is_empty()) {
                (false, false) => format!(" (operations {ops}, scheme {action})"),
                (false, true) => format!(" (operations {ops})"),
                _ => String::new(),
            };
            format!(
                "kdamond.{id}{what} is on: the kernel's DAMON thread holds a CPU for 0.2-0.4 ms at a time, \
                 a loop on that CPU wakes that late about once a second (PERFORMANCE.md); \
                 `echo off > {}` (root) turns it off",
                dir.join(&id).join("state").display()
            )
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_running_kdamond_is_named_with_what_it_does() {
        let sys = tempfile::tempdir().unwrap();
        let k = sys.path().join("kernel/mm/damon/admin/kdamonds");
        for (id, state) in [("0", "on\n"), ("1", "off\n")] {
            std::fs::create_dir_all(k.join(id).join("contexts/0/schemes/0")).unwrap();
            std::fs::write(k.join(id).join("state"), state).unwrap();
            std::fs::write(k.join(id).join("contexts/0/operations"), "paddr\n").unwrap();
            std::fs::write(k.join(id).join("contexts/0/schemes/0/action"), "pageout\n").unwrap();
        }
        std::fs::write(k.join("nr_kdamonds"), "2\n").unwrap();
        let w = warnings(sys.path());
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(
            w[0].starts_with("kdamond.0 (operations paddr, scheme pageout) is on"),
            "{}",
            w[0]
        );
        assert!(w[0].contains("kdamonds/0/state"), "{}", w[0]);
    }

    #[test]
    fn no_damon_no_warning() {
        let sys = tempfile::tempdir().unwrap();
        assert!(warnings(sys.path()).is_empty());
    }
}
