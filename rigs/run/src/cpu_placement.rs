//! `[timing] placement = "quiet-cpu"`: a realtime run's loops on the CPU
//! that takes the fewest device interrupts, with the logger on the others.
//! It is the field's usual layout for RT loops (keep them off the CPUs the
//! devices interrupt; housekeeping elsewhere), decided from
//! `/proc/interrupts`.
//!
//! Not the default, measured (PERFORMANCE.md, "CPU placement and the
//! verdicts"): with every loop on one vCPU, a stall of that vCPU (the
//! hypervisor's) stops them all. Interleaved in one sitting, 2 of 60 quiet
//! realtime tests were INVALID pinned (6 ms actuator stalls) against 0 of
//! 60 unpinned; before link ages were taken at the step's release, 5 of 60.
//! Unpinned, the loops do not all stall together.
//!
//! Measured (PERFORMANCE.md, "The plant's once-a-second late wake"): on
//! this VM every device interrupt that keeps arriving during a run is on
//! CPU 1 (the guest agent's vsock, `virtio3-tx`; the balloon's statistics,
//! `virtio0-stats`; the disk). What still delays the loops on CPU 0, ~2 ms
//! stalls and a ~1.05 s late wake, hits a bare loop there as well, even
//! with every other task and interrupt moved off the CPU: the hypervisor's,
//! which no placement inside the guest removes.
//!
//! Only where the counts are lopsided (the quietest CPU takes at most a
//! quarter of what each other CPU takes on average): a machine whose
//! interrupts are spread (irqbalance) keeps the loops unpinned, where the
//! scheduler can move a loop away from a stalled vCPU.

use serde::{Deserialize, Serialize};

/// What the default placed where, and why (`summary.rt.default.cpus`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Placement {
    /// The CPU of the plant, actuator and ECU loops.
    pub loops: Vec<usize>,
    /// The logger's CPUs (every other CPU).
    pub logger: Vec<usize>,
    /// Device interrupts taken per CPU since boot (`/proc/interrupts`).
    pub device_interrupts: Vec<u64>,
    /// One line: where, and the interrupts that decided it.
    pub because: String,
}

/// Per CPU: the device interrupts taken since boot, summed over the
/// numbered lines of `/proc/interrupts` (the named ones, `LOC`, `RES`, …,
/// are the kernel's own and every CPU takes them). Also the busiest
/// device lines per CPU, for the reason.
pub fn device_interrupts(text: &str) -> (Vec<u64>, Vec<Vec<(u64, String)>>) {
    let mut lines = text.lines();
    let cpus = lines
        .next()
        .map(|h| {
            h.split_whitespace()
                .filter(|c| c.starts_with("CPU"))
                .count()
        })
        .unwrap_or(0);
    let mut totals = vec![0u64; cpus];
    let mut named: Vec<Vec<(u64, String)>> = vec![Vec::new(); cpus];
    for line in lines {
        let Some((irq, rest)) = line.trim_start().split_once(':') else {
            continue;
        };
        if irq.is_empty() || !irq.chars().all(|c| c.is_ascii_digit()) {
            continue;
        }
        let mut fields = rest.split_whitespace();
        let counts: Vec<u64> = fields
            .by_ref()
            .take(cpus)
            .map_while(|f| f.parse().ok())
            .collect();
        if counts.len() != cpus {
            continue;
        }
        let name = fields.last().unwrap_or(irq).to_string();
        for (c, &n) in counts.iter().enumerate() {
            totals[c] += n;
            if n > 0 {
                named[c].push((n, name.clone()));
            }
        }
    }
    for v in &mut named {
        v.sort_by(|a, b| b.0.cmp(&a.0).then_with(|| a.1.cmp(&b.1)));
    }
    (totals, named)
}

/// The placement for these counts, or `None` (one CPU, or interrupts not
/// lopsided). `allowed`: the CPUs this process may use.
pub fn choose(
    totals: &[u64],
    named: &[Vec<(u64, String)>],
    allowed: &[usize],
) -> Option<Placement> {
    let usable: Vec<usize> = allowed
        .iter()
        .copied()
        .filter(|&c| c < totals.len())
        .collect();
    if usable.len() < 2 {
        return None;
    }
    let quiet = *usable.iter().min_by_key(|&&c| (totals[c], c))?;
    let others: Vec<usize> = usable.iter().copied().filter(|&c| c != quiet).collect();
    let others_mean = others.iter().map(|&c| totals[c]).sum::<u64>() / others.len() as u64;
    // Lopsided: the quiet CPU takes at most a quarter of the others' mean.
    if totals[quiet].saturating_mul(4) > others_mean || others_mean == 0 {
        return None;
    }
    let busiest: Vec<String> = others
        .iter()
        .flat_map(|&c| {
            named[c]
                .iter()
                .take(3)
                .map(move |(n, s)| format!("{s} {n} on CPU {c}"))
        })
        .collect();
    let list = |v: &[usize]| {
        v.iter()
            .map(|c| c.to_string())
            .collect::<Vec<_>>()
            .join(",")
    };
    Some(Placement {
        because: format!(
            "loops on CPU {quiet}, logger on CPU {}: CPU {quiet} takes {} device interrupts, the others {} on average ({}); `--set timing.cpus=[{}]` runs unpinned",
            list(&others),
            totals[quiet],
            others_mean,
            busiest.join(", "),
            list(&usable),
        ),
        loops: vec![quiet],
        logger: others,
        device_interrupts: totals.to_vec(),
    })
}

/// Applies `placement = "quiet-cpu"` to a realtime spec with the RT layout:
/// the loops on the quiet CPU, the logger on the others, unless the spec
/// places any process itself (`cpus` in `[timing]` or a process's section).
pub fn apply(
    timing: &mut hil_bus::config::TimingSpec,
    proc_interrupts: &str,
    allowed: &[usize],
) -> Option<Placement> {
    use hil_bus::config::TimedProcess;
    let placed = timing.cpus.is_some()
        || TimedProcess::ALL
            .iter()
            .any(|&p| timing.section(p).cpus.is_some());
    let asked = timing.placement == hil_bus::config::LoopPlacement::QuietCpu;
    if placed || !asked || timing.rt_priority.is_none() {
        return None;
    }
    let (totals, named) = device_interrupts(proc_interrupts);
    let p = choose(&totals, &named, allowed)?;
    timing.plant.cpus = Some(p.loops.clone());
    timing.actuator.cpus = Some(p.loops.clone());
    timing.controller.cpus = Some(p.loops.clone());
    timing.viewer.cpus = Some(p.logger.clone());
    Some(p)
}

/// This machine's `/proc/interrupts` and the CPUs this process may use.
pub fn probe() -> (String, Vec<usize>) {
    let text = std::fs::read_to_string("/proc/interrupts").unwrap_or_default();
    (text, hil_bus::rt::current_cpus())
}

#[cfg(test)]
mod tests {
    use super::*;

    /// This VM's `/proc/interrupts` (2026-12-24), abridged.
    const LOPSIDED: &str = "           CPU0       CPU1       \n\
 24:          1          0  IO-APIC   5-edge      ACPI:Ged\n\
 31:          0      11961 PCI-MSIX-0000:00:01.0   3-edge      virtio0-stats\n\
 32:       4853          0 PCI-MSIX-0000:00:01.0   4-edge      virtio0-reporting_vq\n\
 36:          0    4208369 PCI-MSIX-0000:00:02.0   1-edge      virtio1-req.0\n\
 39:      40151          0 PCI-MSIX-0000:00:03.0   2-edge      virtio2-output.0\n\
 42:          0      69431 PCI-MSIX-0000:00:04.0   2-edge      virtio3-tx\n\
NMI:          0          0   Non-maskable interrupts\n\
LOC:   71719525   71737700   Local timer interrupts\n\
RES:    2656693    2271541   Rescheduling interrupts\n\
ERR:          0\n";

    #[test]
    fn only_numbered_lines_are_device_interrupts() {
        let (totals, named) = device_interrupts(LOPSIDED);
        assert_eq!(totals, vec![1 + 4853 + 40151, 11961 + 4208369 + 69431]);
        assert_eq!(named[1][0], (4208369, "virtio1-req.0".to_string()));
        assert_eq!(named[1][1].1, "virtio3-tx");
    }

    #[test]
    fn loops_go_to_the_quiet_cpu_and_the_logger_to_the_others() {
        let mut t = hil_bus::config::TimingSpec {
            rt_priority: Some(80),
            ..Default::default()
        };
        assert_eq!(
            apply(&mut t, LOPSIDED, &[0, 1]),
            None,
            "unpinned by default"
        );
        t.placement = hil_bus::config::LoopPlacement::QuietCpu;
        let p = apply(&mut t, LOPSIDED, &[0, 1]).expect("lopsided: placed");
        assert_eq!((p.loops.clone(), p.logger.clone()), (vec![0], vec![1]));
        assert!(
            p.because.contains("virtio1-req.0") && p.because.contains("timing.cpus=[0,1]"),
            "{}",
            p.because
        );
        use hil_bus::config::TimedProcess::*;
        for proc in [Plant, Actuator, Controller] {
            assert_eq!(t.for_process(proc).knobs.cpus, Some(vec![0]), "{proc:?}");
        }
        assert_eq!(t.for_process(Viewer).knobs.cpus, Some(vec![1]));
    }

    #[test]
    fn spread_interrupts_one_cpu_no_rt_or_a_placed_spec_stay_unpinned() {
        let spread =
            "  CPU0 CPU1\n 30: 1000 900 PCI-MSIX x-edge a\n 31: 100 300 PCI-MSIX x-edge b\n";
        let rt = || hil_bus::config::TimingSpec {
            rt_priority: Some(80),
            placement: hil_bus::config::LoopPlacement::QuietCpu,
            ..Default::default()
        };
        let mut t = rt();
        assert_eq!(apply(&mut t, spread, &[0, 1]), None);
        assert_eq!(t, rt());
        assert_eq!(apply(&mut t, LOPSIDED, &[0]), None, "one CPU allowed");
        let mut no_rt = hil_bus::config::TimingSpec {
            placement: hil_bus::config::LoopPlacement::QuietCpu,
            ..Default::default()
        };
        assert_eq!(apply(&mut no_rt, LOPSIDED, &[0, 1]), None, "no RT layout");
        let mut placed = rt();
        placed.viewer.cpus = Some(vec![0]);
        assert_eq!(
            apply(&mut placed, LOPSIDED, &[0, 1]),
            None,
            "the user placed a process"
        );
        assert_eq!(placed.plant.cpus, None);
        let mut unpinned = rt();
        unpinned.cpus = Some(vec![0, 1]);
        assert_eq!(apply(&mut unpinned, LOPSIDED, &[0, 1]), None);
    }

    #[test]
    fn the_quiet_cpu_must_be_one_the_process_may_use() {
        let three = "  CPU0 CPU1 CPU2\n 30: 10 5000 6000 PCI-MSIX x-edge a\n";
        let (totals, named) = device_interrupts(three);
        let p = choose(&totals, &named, &[1, 2]);
        assert_eq!(p, None, "CPU 0 not allowed; 1 and 2 alike");
        let p = choose(&totals, &named, &[0, 1, 2]).unwrap();
        assert_eq!((p.loops, p.logger), (vec![0], vec![1, 2]));
    }
}
