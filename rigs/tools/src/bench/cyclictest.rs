//! The real `cyclictest` (rt-tests), when installed, at the bench's knobs.

use std::path::Path;
use std::process::{Command, Stdio};

use anyhow::{anyhow, bail, Context as _};
use hil_bus::rt::RtKnobs;
use hil_core::msg::Percentiles;
use serde::Serialize;

use super::bare_loop::{
    histogram_percentiles, seconds_to_cycles, HistogramUs, BARE_LOOP_PERIOD_NS,
};

/// Largest latency cyclictest's histogram tracks in the bench [µs] (`-h`).
pub const CYCLICTEST_HIST_MAX_US: u64 = 100_000;

/// The real `cyclictest` run by `rig bench` next to [`bare_loop`], with the
/// same interval (1 ms), priority and CPUs, for as many loops.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CyclictestResult {
    /// The exact command line.
    pub command: String,
    pub cycles: u64,
    /// min/max as cyclictest reports them; p50/p99/p99.9 from its 1 µs histogram [µs].
    pub wake_late_us: Percentiles,
    /// cyclictest's own mean [µs].
    pub avg_us: f64,
    /// Wake-ups one whole period (1 ms) or more late: the cycles our loops
    /// would count as missed deadlines. cyclictest does not skip releases, so
    /// one late wake is one count here.
    pub late_by_a_period: u64,
    /// Samples beyond the histogram's range ([`CYCLICTEST_HIST_MAX_US`]).
    pub histogram_overflows: u64,
    pub histogram_us: HistogramUs,
}

/// Runs `program` (normally `"cyclictest"`) for `seconds` at 1 ms with the
/// priority and CPUs of `knobs` (`-p`, `-a`; no `-p` means SCHED_OTHER, as the
/// bare loop), writing its JSON to `json_path`. `Ok(None)` when the program is
/// not installed; an error when it ran but failed or its output is unreadable.
///
/// `dma_latency_us`: the PM QoS limit the rest of the bench runs under;
/// cyclictest requests it too (`--latency`), and with `None` it is told not
/// to tune the system at all (`--default-system`; by default it would hold
/// `/dev/cpu_dma_latency` at 0 and measure a better-tuned machine than the
/// rig's).
pub fn cyclictest(
    program: &str,
    seconds: f64,
    knobs: &RtKnobs,
    dma_latency_us: Option<i32>,
    json_path: &Path,
) -> anyhow::Result<Option<CyclictestResult>> {
    let loops = seconds_to_cycles(seconds).max(1);
    let mut args: Vec<String> = vec![
        "-q".into(),
        "-i".into(),
        "1000".into(),
        "-l".into(),
        loops.to_string(),
    ];
    match dma_latency_us {
        Some(v) => args.push(format!("--latency={v}")),
        None => args.push("--default-system".into()),
    }
    args.push("-h".into());
    args.push(CYCLICTEST_HIST_MAX_US.to_string());
    args.push("--histfile=/dev/null".into());
    if let Some(p) = knobs.rt_priority {
        args.push("-p".into());
        args.push(p.to_string());
    }
    if knobs.mlockall {
        args.push("-m".into());
    }
    if let Some(cpus) = &knobs.cpus {
        args.push("-a".into());
        args.push(
            cpus.iter()
                .map(|c| c.to_string())
                .collect::<Vec<_>>()
                .join(","),
        );
    }
    args.push(format!("--json={}", json_path.display()));
    let command = std::iter::once(program.to_string())
        .chain(args.iter().cloned())
        .collect::<Vec<_>>()
        .join(" ");
    let out = match Command::new(program)
        .args(&args)
        .stdin(Stdio::null())
        .output()
    {
        Ok(o) => o,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(anyhow!("{program}: {e}")),
    };
    if !out.status.success() {
        bail!(
            "`{command}` failed ({}): {}",
            out.status,
            plant_rt::params::one_line(&String::from_utf8_lossy(&out.stderr))
        );
    }
    let text = std::fs::read_to_string(json_path)
        .with_context(|| format!("reading {}", json_path.display()))?;
    parse_cyclictest_json(&text, command).map(Some)
}

/// Reads cyclictest's `--json` output (thread 0): cycles, min, avg, max and
/// the 1 µs histogram.
pub fn parse_cyclictest_json(text: &str, command: String) -> anyhow::Result<CyclictestResult> {
    let v: serde_json::Value = serde_json::from_str(text).context("cyclictest JSON")?;
    let t = v
        .pointer("/thread/0")
        .ok_or_else(|| anyhow!("cyclictest JSON: no thread 0"))?;
    let num = |k: &str| {
        t.get(k)
            .and_then(|x| x.as_f64())
            .ok_or_else(|| anyhow!("cyclictest JSON: thread 0 has no {k}"))
    };
    let cycles = num("cycles")? as u64;
    let mut hist: HistogramUs = t
        .get("histogram")
        .and_then(|h| h.as_object())
        .map(|h| {
            h.iter()
                .filter_map(|(k, n)| Some([k.parse().ok()?, n.as_u64()?]))
                .filter(|b| b[1] > 0)
                .collect()
        })
        .unwrap_or_default();
    hist.sort_unstable();
    let in_hist: u64 = hist.iter().map(|b| b[1]).sum();
    let overflows = cycles.saturating_sub(in_hist);
    let max = num("max")?;
    let mut p = histogram_percentiles(&hist, overflows, max);
    p.min = num("min")?;
    p.max = max;
    let period_us = BARE_LOOP_PERIOD_NS / 1000;
    let late_by_a_period = hist
        .iter()
        .filter(|b| b[0] >= period_us)
        .map(|b| b[1])
        .sum::<u64>()
        + overflows;
    Ok(CyclictestResult {
        command,
        cycles,
        wake_late_us: p,
        avg_us: num("avg")?,
        late_by_a_period,
        histogram_overflows: overflows,
        histogram_us: hist,
    })
}
