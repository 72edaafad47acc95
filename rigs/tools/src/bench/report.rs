//! The `rig bench --json` document, its ratios and the side-by-side table.

use std::fmt::Write as _;

use hil_core::msg::Percentiles;
use serde::{Deserialize, Serialize};

use super::bare_loop::{BareLoopResult, HistogramUs, BARE_LOOP_PERIOD_NS};
use super::cyclictest::CyclictestResult;
use super::ipc::RoundTripResult;

/// Both IPC round trips, `"ipc_roundtrip_us": {"event": {..}, "spin": {..}}`;
/// `null` for one that was not measured.
#[derive(Debug, Clone, PartialEq, Default, Serialize)]
pub struct IpcRoundTrips {
    pub event: Option<RoundTripResult>,
    pub spin: Option<RoundTripResult>,
}

/// `"rig_lockstep"` / `"rig_lockstep_spin"` of the bench report.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LockstepBench {
    /// Plant ticks of the lockstep run.
    pub ticks: u64,
    /// Wall time of those ticks [s].
    pub wall_s: f64,
    /// `wall_s / ticks` [µs].
    pub per_tick_us: f64,
    /// `ticks / wall_s`.
    #[serde(default)]
    pub ticks_per_s: f64,
    /// Simulated time over wall time (1 tick = 1 ms simulated).
    #[serde(default)]
    pub realtime_factor: f64,
    /// `per_tick_us / ` the *mean* event-driven round trip of the same run
    /// (SPEC §12 target ≤ 1.3); `null` if the round trip was not measured.
    pub ratio_to_event_roundtrip: Option<f64>,
    /// `per_tick_us / ` the mean busy-polling round trip of the same run.
    #[serde(default)]
    pub ratio_to_spin_roundtrip: Option<f64>,
}

impl LockstepBench {
    /// Computes `per_tick_us` and the ratio to `event`'s mean round trip.
    pub fn new(ticks: u64, wall_s: f64, event: Option<&RoundTripResult>) -> Self {
        let per_tick_us = if ticks == 0 {
            0.0
        } else {
            wall_s * 1e6 / ticks as f64
        };
        let ratio_to_event_roundtrip = event.and_then(|e| ratio(per_tick_us, e.mean));
        let ticks_per_s = if wall_s > 0.0 {
            ticks as f64 / wall_s
        } else {
            0.0
        };
        Self {
            ticks,
            wall_s,
            per_tick_us,
            ticks_per_s,
            realtime_factor: ticks_per_s * BARE_LOOP_PERIOD_NS as f64 * 1e-9,
            ratio_to_event_roundtrip,
            ratio_to_spin_roundtrip: None,
        }
    }

    /// Adds the ratio to `spin`'s mean round trip.
    pub fn with_spin(mut self, spin: Option<&RoundTripResult>) -> Self {
        self.ratio_to_spin_roundtrip = spin
            .filter(|s| s.round_trips > 0)
            .and_then(|s| ratio(self.per_tick_us, s.mean));
        self
    }
}

/// The `rig bench --json` document (SPEC §13, issue 13):
///
/// ```json
/// {"bare_loop": {"cycles":..,"deadline_misses":..,"max_consecutive_misses":..,
///                "wake_late_us":{..},"rt":{..},"histogram_us":[[µs,n],..]},
///  "cyclictest": {"command":..,"cycles":..,"wake_late_us":{..},"histogram_us":[..],..} | null,
///  "cyclictest_note": "not installed (...)" | null,
///  "ipc_roundtrip_us": {"event":{..},"spin":{..}},
///  "rig_realtime": { the "timing" object of summary.json } | null,
///  "rig_realtime_rt": { the "rt" object of summary.json: requested vs obtained per process } | null,
///  "histograms_us": {"plant":[[µs,n],..],"actuator":..,"controller":..},
///  "rig_lockstep": {"ticks":..,"wall_s":..,"per_tick_us":..,"ticks_per_s":..,
///                   "ratio_to_event_roundtrip":..,..} | null,
///  "rig_lockstep_spin": { same, lockstep_wait = "spin" } | null,
///  "ratios": {..}}
/// ```
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BenchReport {
    /// The OS floor: [`bare_loop`] (a superset of SPEC's `{cycles,
    /// deadline_misses, wake_late_us}`).
    pub bare_loop: BareLoopResult,
    /// The real cyclictest at the same priority, when installed.
    pub cyclictest: Option<CyclictestResult>,
    /// Why `cyclictest` is null.
    pub cyclictest_note: Option<String>,
    /// The raw iceoryx2 round trips ([`ipc_roundtrip`]).
    pub ipc_roundtrip_us: IpcRoundTrips,
    /// Filled by the caller from a full realtime rig run: the `"timing"` object
    /// of that run's summary.json (`{"plant":{..},"actuator":{..},
    /// "controller":{..},"e2e_latency_us":{..}}`), kept as JSON so this module
    /// does not depend on the summary types. `null` when not run.
    pub rig_realtime: Option<serde_json::Value>,
    /// The `"rt"` object of that run's summary.json (layout requested and
    /// obtained per process).
    pub rig_realtime_rt: Option<serde_json::Value>,
    /// Wake-up lateness of each realtime rig process in 1 µs buckets (from
    /// its per-cycle wake log).
    pub histograms_us: std::collections::BTreeMap<String, HistogramUs>,
    /// Filled by the caller from a full lockstep rig run ([`LockstepBench::new`]).
    /// `null` when not run.
    pub rig_lockstep: Option<LockstepBench>,
    /// The same with `lockstep_wait = "spin"`.
    pub rig_lockstep_spin: Option<LockstepBench>,
    /// `--remote`: the bridge's round trip to an ECU host, beside the
    /// iceoryx2 ones (`null` without `--remote`).
    #[serde(default)]
    pub remote_roundtrip_us: Option<super::remote::RemoteRoundTrip>,
    /// Bare loops run during the rig's realtime run, one on each CPU the
    /// loops may run on (its `rt.cpus`), one priority above the plant
    /// ([`super::bare_loop_beside`]): the floor of the same seconds, per CPU
    /// as `cyclictest -S` gives it (empty without RT priority).
    #[serde(default)]
    pub bare_loop_beside: Vec<BareLoopResult>,
}

impl BenchReport {
    /// A report with the measurements of this module; the rig parts empty.
    pub fn new(
        bare_loop: BareLoopResult,
        event: Option<RoundTripResult>,
        spin: Option<RoundTripResult>,
    ) -> Self {
        Self {
            bare_loop,
            cyclictest: None,
            cyclictest_note: None,
            ipc_roundtrip_us: IpcRoundTrips { event, spin },
            rig_realtime: None,
            rig_realtime_rt: None,
            histograms_us: Default::default(),
            rig_lockstep: None,
            rig_lockstep_spin: None,
            remote_roundtrip_us: None,
            bare_loop_beside: Vec::new(),
        }
    }

    /// The report as JSON, with `"ratios"` added.
    pub fn to_json(&self) -> serde_json::Result<String> {
        let mut v = serde_json::to_value(self)?;
        v["ratios"] = serde_json::to_value(self.ratios())?;
        serde_json::to_string_pretty(&v)
    }

    /// Wake-up lateness of one process of `rig_realtime` (`"plant"`, ...).
    pub fn realtime_wake_late_us(&self, process: &str) -> Option<Percentiles> {
        let v = self
            .rig_realtime
            .as_ref()?
            .get(process)?
            .get("wake_late_us")?;
        serde_json::from_value(v.clone()).ok()
    }

    /// Deadline misses per 10 000 deadlines of one realtime rig process.
    pub fn realtime_misses_per_10k(&self, process: &str) -> Option<f64> {
        let p = self.rig_realtime.as_ref()?.get(process)?;
        let cycles = p.get("cycles")?.as_f64()?;
        let misses = p.get("deadline_misses")?.as_f64()?;
        (cycles + misses > 0.0).then(|| misses * 10_000.0 / (cycles + misses))
    }

    /// The ratios of SPEC §12 and issue 13, computed from what is present.
    pub fn ratios(&self) -> BenchRatios {
        let bare_p99 = (self.bare_loop.cycles > 0).then_some(self.bare_loop.wake_late_us.p99);
        let ct_p99 = self
            .cyclictest
            .as_ref()
            .filter(|c| c.cycles > 0)
            .map(|c| c.wake_late_us.p99);
        let p99 = |p: &str| self.realtime_wake_late_us(p).map(|x| x.p99);
        let event = self
            .ipc_roundtrip_us
            .event
            .as_ref()
            .filter(|e| e.round_trips > 0);
        let per_tick = self
            .rig_lockstep
            .filter(|l| l.ticks > 0)
            .map(|l| l.per_tick_us);
        let bare_misses = {
            let n = self.bare_loop.cycles + self.bare_loop.deadline_misses;
            (n > 0).then(|| self.bare_loop.deadline_misses as f64 * 10_000.0 / n as f64)
        };
        let div = |a: Option<f64>, b: Option<f64>| a.zip(b).and_then(|(a, b)| ratio(a, b));
        let spin = self.rig_lockstep_spin.filter(|l| l.ticks > 0);
        let plant = self.realtime_wake_late_us("plant");
        let bare = (self.bare_loop.cycles > 0).then_some(self.bare_loop.wake_late_us);
        let of = |p: Option<Percentiles>, f: fn(&Percentiles) -> f64| p.as_ref().map(f);
        // The floor of the worst CPU the plant may have run on (a loop that
        // may move is as late as the CPU it is on; the machine's figure, as
        // cyclictest's worst thread): per statistic, the largest.
        let beside_of = |f: fn(&Percentiles) -> f64| {
            self.bare_loop_beside
                .iter()
                .filter(|b| b.cycles > 0)
                .map(|b| f(&b.wake_late_us))
                .reduce(f64::max)
        };
        BenchRatios {
            realtime_plant_wake_p999_to_bare_p999: div(of(plant, |p| p.p999), of(bare, |p| p.p999)),
            realtime_plant_wake_max_to_bare_max: div(of(plant, |p| p.max), of(bare, |p| p.max)),
            realtime_plant_wake_p999_to_beside_p999: div(
                of(plant, |p| p.p999),
                beside_of(|p| p.p999),
            ),
            realtime_plant_wake_max_to_beside_max: div(of(plant, |p| p.max), beside_of(|p| p.max)),
            realtime_plant_wake_p99_to_bare_p99: div(p99("plant"), bare_p99),
            realtime_actuator_wake_p99_to_bare_p99: div(p99("actuator"), bare_p99),
            realtime_controller_wake_p99_to_bare_p99: div(p99("controller"), bare_p99),
            realtime_plant_wake_p99_to_cyclictest_p99: div(p99("plant"), ct_p99),
            bare_wake_p99_to_cyclictest_p99: div(bare_p99, ct_p99),
            lockstep_per_tick_to_event_mean: per_tick
                .zip(event)
                .and_then(|(t, e)| ratio(t, e.mean)),
            lockstep_per_tick_to_event_p50: per_tick
                .zip(event)
                .and_then(|(t, e)| ratio(t, e.latency.p50)),
            realtime_plant_misses_per_10k: self.realtime_misses_per_10k("plant"),
            realtime_actuator_misses_per_10k: self.realtime_misses_per_10k("actuator"),
            realtime_controller_misses_per_10k: self.realtime_misses_per_10k("controller"),
            bare_loop_misses_per_10k: bare_misses,
            realtime_plant_misses_to_bare: div(self.realtime_misses_per_10k("plant"), bare_misses),
            realtime_actuator_misses_to_bare: div(
                self.realtime_misses_per_10k("actuator"),
                bare_misses,
            ),
            realtime_controller_misses_to_bare: div(
                self.realtime_misses_per_10k("controller"),
                bare_misses,
            ),
            e2e_latency_p50_us: self
                .rig_realtime
                .as_ref()
                .and_then(|v| v.get("e2e_latency_us")?.get("p50")?.as_f64()),
            lockstep_spin_per_tick_to_spin_roundtrip_mean: spin
                .and_then(|l| l.ratio_to_spin_roundtrip),
            lockstep_spin_speedup_over_event: spin
                .zip(per_tick)
                .and_then(|(s, e)| ratio(e, s.per_tick_us)),
            lockstep_spin_realtime_factor: spin.map(|l| l.realtime_factor),
            remote_roundtrip_p50_to_event_p50: self
                .remote_roundtrip_us
                .as_ref()
                .filter(|r| r.round_trips > 0)
                .zip(event)
                .and_then(|(r, e)| ratio(r.latency.p50, e.latency.p50)),
        }
    }
}

/// The ratios [`render_table`] prints (`None` where a part is missing or a
/// denominator is 0). Wake ratios compare p99 wake-up lateness; miss ratios
/// compare misses per 10 000 deadlines, with the bare loop's as the floor.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct BenchRatios {
    /// Realtime plant wake-up lateness p99 / bare loop p99 (issue 13 goal ≤ 1.2).
    pub realtime_plant_wake_p99_to_bare_p99: Option<f64>,
    pub realtime_actuator_wake_p99_to_bare_p99: Option<f64>,
    pub realtime_controller_wake_p99_to_bare_p99: Option<f64>,
    /// Realtime plant wake-up lateness p99.9 and max / the bare loop's
    /// (issue 30: within 1.5x, host stalls that hit the bare loop too excepted).
    pub realtime_plant_wake_p999_to_bare_p999: Option<f64>,
    pub realtime_plant_wake_max_to_bare_max: Option<f64>,
    /// The same against the floors beside the rig (the same seconds), the
    /// largest over the CPUs the loops may run on.
    pub realtime_plant_wake_p999_to_beside_p999: Option<f64>,
    pub realtime_plant_wake_max_to_beside_max: Option<f64>,
    /// Realtime plant wake p99 / cyclictest p99 at the same priority.
    pub realtime_plant_wake_p99_to_cyclictest_p99: Option<f64>,
    /// Our bare loop's p99 / cyclictest's: is the floor loop itself as good as cyclictest?
    pub bare_wake_p99_to_cyclictest_p99: Option<f64>,
    /// Lockstep cost per tick / mean event round trip (target ≤ 1.3).
    pub lockstep_per_tick_to_event_mean: Option<f64>,
    /// Lockstep cost per tick / median event round trip.
    pub lockstep_per_tick_to_event_p50: Option<f64>,
    /// Realtime plant deadline misses per 10 000 deadlines.
    pub realtime_plant_misses_per_10k: Option<f64>,
    pub realtime_actuator_misses_per_10k: Option<f64>,
    pub realtime_controller_misses_per_10k: Option<f64>,
    /// Bare loop deadline misses per 10 000 deadlines (the floor).
    pub bare_loop_misses_per_10k: Option<f64>,
    /// Plant misses per 10k / the bare loop's (issue 13 goal ≤ 1.2).
    pub realtime_plant_misses_to_bare: Option<f64>,
    pub realtime_actuator_misses_to_bare: Option<f64>,
    pub realtime_controller_misses_to_bare: Option<f64>,
    /// Sensor → actuation latency p50 of the realtime rig [µs] (goal ≤ 1200).
    pub e2e_latency_p50_us: Option<f64>,
    /// Spin lockstep per tick / mean busy-polling round trip.
    pub lockstep_spin_per_tick_to_spin_roundtrip_mean: Option<f64>,
    /// The bridge's round trip p50 over the network / the iceoryx2 event round trip p50.
    pub remote_roundtrip_p50_to_event_p50: Option<f64>,
    /// Event lockstep per tick / spin lockstep per tick.
    pub lockstep_spin_speedup_over_event: Option<f64>,
    /// Spin lockstep: simulated / wall time (goal ≥ 50).
    pub lockstep_spin_realtime_factor: Option<f64>,
}

fn ratio(a: f64, b: f64) -> Option<f64> {
    (a.is_finite() && b.is_finite() && b > 0.0).then(|| a / b)
}

fn fmt_num(x: f64) -> String {
    if !x.is_finite() {
        "—".into()
    } else if x.abs() < 10.0 {
        format!("{x:.2}")
    } else if x.abs() < 1000.0 {
        format!("{x:.1}")
    } else {
        format!("{x:.0}")
    }
}

fn fmt_opt(x: Option<f64>) -> String {
    x.map(fmt_num).unwrap_or_else(|| "—".into())
}

/// The side-by-side table of `rig bench` (plain text, fixed-width columns),
/// followed by the ratios against the SPEC §12 / issue 13 goals. Missing
/// parts show "—".
pub fn render_table(r: &BenchReport) -> String {
    let mut rows = host_rows(r);
    rows.extend(rig_rows(r));
    let mut out = String::new();
    write_rows(&mut out, &rows);
    out.push('\n');
    write_ratios(&mut out, r);
    for w in &r.bare_loop.rt.warnings {
        let _ = writeln!(out, "warning (bare loop): {w}");
    }
    out
}

/// One line of the measurement table [µs].
struct Row {
    label: String,
    n: Option<u64>,
    p: Option<Percentiles>,
    mean: Option<f64>,
    misses: Option<u64>,
}

impl Row {
    /// A measurement that was not taken, with why in its label.
    fn absent(label: String) -> Row {
        Row {
            label,
            n: None,
            p: None,
            mean: None,
            misses: None,
        }
    }
}

/// Which CPU a floor beside the rig ran on ("CPU 1"; "CPUs 0,1" where it
/// was not pinned to one).
pub fn beside_label(b: &BareLoopResult) -> String {
    match b.rt.cpus.as_slice() {
        [c] => format!("CPU {c}"),
        cs => format!(
            "CPUs {}",
            cs.iter()
                .map(|c| c.to_string())
                .collect::<Vec<_>>()
                .join(",")
        ),
    }
}

/// What the host gives without the rig: the bare loop, cyclictest, the
/// iceoryx2 and network round trips.
fn host_rows(r: &BenchReport) -> Vec<Row> {
    let mut rows = Vec::new();
    let b = &r.bare_loop;
    rows.push(Row {
        label: "bare loop 1 kHz, wake-up lateness".into(),
        n: Some(b.cycles),
        p: (b.cycles > 0).then_some(b.wake_late_us),
        mean: None,
        misses: Some(b.deadline_misses),
    });
    for b in &r.bare_loop_beside {
        rows.push(Row {
            label: format!("bare loop beside the rig, {}", beside_label(b)),
            n: Some(b.cycles),
            p: (b.cycles > 0).then_some(b.wake_late_us),
            mean: None,
            misses: Some(b.deadline_misses),
        });
    }
    rows.push(match &r.cyclictest {
        Some(c) => Row {
            label: "cyclictest 1 kHz (misses: ≥ 1 ms late)".into(),
            n: Some(c.cycles),
            p: Some(c.wake_late_us),
            mean: Some(c.avg_us),
            misses: Some(c.late_by_a_period),
        },
        None => Row::absent(format!(
            "cyclictest ({})",
            r.cyclictest_note.as_deref().unwrap_or("not run")
        )),
    });
    for (label, rt) in [
        ("iceoryx2 round trip, event", &r.ipc_roundtrip_us.event),
        ("iceoryx2 round trip, spin", &r.ipc_roundtrip_us.spin),
    ] {
        rows.push(Row {
            label: label.into(),
            n: rt.as_ref().map(|x| x.round_trips),
            p: rt.as_ref().filter(|x| x.round_trips > 0).map(|x| x.latency),
            mean: rt.as_ref().filter(|x| x.round_trips > 0).map(|x| x.mean),
            misses: None,
        });
    }
    if let Some(x) = &r.remote_roundtrip_us {
        rows.push(Row {
            label: format!("bridge round trip over {} (zenoh)", x.endpoint),
            n: Some(x.round_trips),
            p: (x.round_trips > 0).then_some(x.latency),
            mean: (x.round_trips > 0).then_some(x.mean),
            misses: Some(x.pings.saturating_sub(x.round_trips)),
        });
    }
    rows
}

/// The rig's own runs: realtime wake-ups and latency, lockstep cost.
fn rig_rows(r: &BenchReport) -> Vec<Row> {
    let mut rows = Vec::new();
    match &r.rig_realtime {
        Some(v) => {
            for process in hil_core::tasks::names() {
                let Some(pv) = v.get(process) else { continue };
                rows.push(Row {
                    label: format!("rig realtime, {process} wake-up lateness"),
                    n: pv.get("cycles").and_then(|x| x.as_u64()),
                    p: r.realtime_wake_late_us(process),
                    mean: None,
                    misses: pv.get("deadline_misses").and_then(|x| x.as_u64()),
                });
            }
            if let Some(e2e) = v
                .get("e2e_latency_us")
                .and_then(|x| serde_json::from_value::<Percentiles>(x.clone()).ok())
            {
                rows.push(Row {
                    p: Some(e2e),
                    ..Row::absent("rig realtime, end-to-end latency".into())
                });
            }
        }
        None => rows.push(Row::absent("rig realtime (not run)".into())),
    }
    for (label, l) in [
        ("rig lockstep, cost per tick", &r.rig_lockstep),
        ("rig lockstep spin, cost per tick", &r.rig_lockstep_spin),
    ] {
        rows.push(match l {
            Some(l) => Row {
                n: Some(l.ticks),
                mean: Some(l.per_tick_us),
                ..Row::absent(label.into())
            },
            None => Row::absent(format!(
                "{} (not run)",
                label.trim_end_matches(", cost per tick")
            )),
        });
    }
    rows
}

fn write_rows(out: &mut String, rows: &[Row]) {
    let w = rows
        .iter()
        .map(|r| r.label.chars().count())
        .max()
        .unwrap_or(0)
        .max(20);
    let _ = writeln!(
        out,
        "{:<w$} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>7}",
        "all times in µs", "n", "min", "p50", "p99", "p99.9", "max", "mean", "misses"
    );
    let _ = writeln!(out, "{}", "-".repeat(w + 1 + 9 * 7 + 1 + 7));
    for row in rows {
        let n = row.n.map(|n| n.to_string()).unwrap_or_else(|| "—".into());
        let p = |f: fn(&Percentiles) -> f64| fmt_opt(row.p.as_ref().map(f));
        let misses = row.misses.map(|m| m.to_string()).unwrap_or_default();
        let _ = writeln!(
            out,
            "{:<w$} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>9} {:>7}",
            row.label,
            n,
            p(|p| p.min),
            p(|p| p.p50),
            p(|p| p.p99),
            p(|p| p.p999),
            p(|p| p.max),
            fmt_opt(row.mean),
            misses
        );
    }
}

/// One line of the ratio table: what, the value, the goal.
type RatioLine = (&'static str, Option<f64>, &'static str);

/// The same-run ratios with their goals.
fn write_ratios(out: &mut String, r: &BenchReport) {
    let q = r.ratios();
    let mut lines = realtime_ratios(&q);
    lines.extend(lockstep_ratios(&q, r.remote_roundtrip_us.is_some()));
    let _ = writeln!(
        out,
        "ratios (same run)                                     value   goal"
    );
    for (label, v, goal) in lines {
        let _ = writeln!(out, "  {label:<50} {:>7}   {goal}", fmt_opt(v));
    }
}

/// The realtime loops against the floor: wake-ups, misses, latency.
fn realtime_ratios(q: &BenchRatios) -> Vec<RatioLine> {
    vec![
        (
            "rig realtime plant wake p99 / bare loop p99",
            q.realtime_plant_wake_p99_to_bare_p99,
            "≤ 1.2",
        ),
        (
            "rig realtime actuator wake p99 / bare loop p99",
            q.realtime_actuator_wake_p99_to_bare_p99,
            "≤ 1.2",
        ),
        (
            "rig realtime controller wake p99 / bare loop p99",
            q.realtime_controller_wake_p99_to_bare_p99,
            "≤ 1.2",
        ),
        (
            "rig realtime plant wake p99.9 / bare loop p99.9",
            q.realtime_plant_wake_p999_to_bare_p999,
            "≤ 1.5",
        ),
        (
            "rig realtime plant wake max / bare loop max",
            q.realtime_plant_wake_max_to_bare_max,
            "≤ 1.5",
        ),
        (
            "plant wake p99.9 / worst CPU's floor beside",
            q.realtime_plant_wake_p999_to_beside_p999,
            "≤ 1.5",
        ),
        (
            "plant wake max / worst CPU's floor beside",
            q.realtime_plant_wake_max_to_beside_max,
            "≤ 1.5",
        ),
        (
            "rig realtime plant wake p99 / cyclictest p99",
            q.realtime_plant_wake_p99_to_cyclictest_p99,
            "",
        ),
        (
            "bare loop wake p99 / cyclictest p99",
            q.bare_wake_p99_to_cyclictest_p99,
            "",
        ),
        (
            "rig realtime plant misses per 10 000 deadlines",
            q.realtime_plant_misses_per_10k,
            "",
        ),
        (
            "rig realtime actuator misses per 10 000 deadlines",
            q.realtime_actuator_misses_per_10k,
            "",
        ),
        (
            "rig realtime controller misses per 10 000 deadlines",
            q.realtime_controller_misses_per_10k,
            "",
        ),
        (
            "bare loop misses per 10 000 deadlines (floor)",
            q.bare_loop_misses_per_10k,
            "",
        ),
        (
            "plant misses / bare loop misses",
            q.realtime_plant_misses_to_bare,
            "≤ 1.2",
        ),
        (
            "actuator misses / bare loop misses",
            q.realtime_actuator_misses_to_bare,
            "≤ 1.2",
        ),
        (
            "controller misses / bare loop misses",
            q.realtime_controller_misses_to_bare,
            "≤ 1.2",
        ),
        (
            "sensor → actuation latency p50 [µs]",
            q.e2e_latency_p50_us,
            "≤ 1200",
        ),
    ]
}

/// The network bridge (when measured) and lockstep against the round trips.
fn lockstep_ratios(q: &BenchRatios, remote: bool) -> Vec<RatioLine> {
    let mut lines = Vec::new();
    if remote {
        lines.push((
            "bridge round trip p50 / iceoryx2 event round trip p50",
            q.remote_roundtrip_p50_to_event_p50,
            "",
        ));
    }
    lines.extend([
        (
            "rig lockstep per tick / event round trip mean",
            q.lockstep_per_tick_to_event_mean,
            "≤ 1.3",
        ),
        (
            "rig lockstep per tick / event round trip p50",
            q.lockstep_per_tick_to_event_p50,
            "",
        ),
        (
            "lockstep spin per tick / spin round trip mean",
            q.lockstep_spin_per_tick_to_spin_roundtrip_mean,
            "",
        ),
        (
            "lockstep spin speed-up over event",
            q.lockstep_spin_speedup_over_event,
            "",
        ),
        (
            "lockstep spin, simulated / wall time",
            q.lockstep_spin_realtime_factor,
            "≥ 50",
        ),
    ]);
    lines
}
