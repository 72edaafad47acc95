//! The timing-validity verdict of a realtime test: did the run's own timing
//! stay within what the test assumes (`[test.timing]`)? A run that broke it
//! is INVALID — its signals were not produced under the test's conditions,
//! so neither PASS nor FAIL means anything.
//!
//! ```toml
//! [test.timing]                  # every key optional; defaults from the rates
//! max_miss_ratio = 0.01          # deadline misses / cycles, each loop (1 %: 100 per 10 s at 1 kHz)
//! max_stall_ms = 5.0             # longest run of consecutive misses, each loop
//! max_link_age_ms = 2.0          # age of a sample at its first use, each link
//! max_wake_late_us = 1000.0      # p99 wake-up lateness, each loop
//! require_rt_priority = false    # SCHED_FIFO granted to every loop
//! ```
//!
//! The defaults are derived from what can change the result:
//! - **Misses** come as host stalls, and what a miss can change is the
//!   stall it belongs to: a skipped cycle holds the loop's last output one
//!   period longer and shifts its phase against the others by a period,
//!   which the links' sample ages (below) already judge where a consumer
//!   could tell. So the length of a stall is the budget that matters
//!   ([`DEFAULT_STALL_MS`], 5 ms: 5 cycles at 1 kHz, half an ECU period;
//!   a longer one is INVALID whatever the count), and the count only says
//!   the host was healthy: 1 % of the cycles, at least one stall's worth
//!   however short the run. (0.1 %, the first default, called 2 of 50
//!   quiet 3 s runs INVALID for 7 misses each, with every stall and sample
//!   age within budget: PERFORMANCE.md, "Realtime verdicts".)
//! - **A link's sample age** may exceed the schedule's worst case (the
//!   link's configured delay and jitter, the faster of its two periods, a
//!   tick of slack) by what the loop cannot tell: a quarter of the link's
//!   slower period ([`DEFAULT_AGE_FRACTION`]), the time each of its samples
//!   is held for. The 100 Hz ECU holds a sensor sample for its 10 ms period,
//!   and the actuator holds each ECU command for those 10 ms: on both links
//!   a sample may be 2.5 ms older than the tick (3.5 ms), still one from the
//!   first quarter of the interval it stands for, while one 5 ms late is
//!   half an ECU period off and INVALID. The 1 kHz actuator → plant link
//!   keeps the worst case (2 ms). The age is taken at the consuming step's
//!   release (its age at use less the step's own lateness,
//!   `fresh_release_age_us`): a host stall that stops both ends makes the
//!   consumer take the sample from before it, as on time, late, and the
//!   stall is the misses' to judge. (Taken at use, it called 14 of 50
//!   quiet runs INVALID with both 1 kHz loops on one vCPU: PERFORMANCE.md.)
//! - **Wake-up lateness** p99 within each loop's period (1 ms at 1 kHz,
//!   10 ms for the ECU). A late wake-up that does not overrun changes
//!   nothing the run records unless a consumer then takes an older sample
//!   (the links' ages) or the cycle is lost (the misses and stalls), each
//!   judged above; a p99 of a whole period means the loop has lost its
//!   schedule. (20 % of the period, the first default, called 2 of 50 quiet
//!   runs INVALID at p99 239 and 553 µs with every sample age and stall
//!   inside its budget: PERFORMANCE.md.)
//!
//! Lockstep and in-process runs are valid by construction: every step
//! waits for its inputs, so timing cannot change the signals.

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::spec::{Mode, RunSpec, SpecError};

/// `[test.timing]`, as written (`None`: the default from the rates).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimingBudget {
    #[serde(default)]
    pub max_miss_ratio: Option<f64>,
    #[serde(default)]
    pub max_stall_ms: Option<f64>,
    #[serde(default)]
    pub max_link_age_ms: Option<f64>,
    #[serde(default)]
    pub max_wake_late_us: Option<f64>,
    #[serde(default)]
    pub require_rt_priority: bool,
}

/// Default deadline-miss budget: a fraction of each loop's cycles.
pub const DEFAULT_MISS_RATIO: f64 = 1e-2;
/// Default p99 wake-up lateness budget: this fraction of the loop's period.
pub const DEFAULT_WAKE_FRACTION: f64 = 1.0;
/// Default longest stall a loop may lose (consecutive misses) [ms]; the
/// miss count may always reach one such stall.
pub const DEFAULT_STALL_MS: f64 = 5.0;
/// Default lateness of a sample beyond the schedule's worst case: this
/// fraction of the consuming loop's period.
pub const DEFAULT_AGE_FRACTION: f64 = 0.25;

impl TimingBudget {
    /// Ranges (the keys themselves are checked by serde, as `[test]`'s).
    pub fn validate(&self, file: &str) -> Result<(), SpecError> {
        let err = |key: &str, reason: String| SpecError {
            file: file.to_string(),
            key: format!("test.timing.{key}"),
            reason,
        };
        let b = self;
        for (k, x) in [
            ("max_miss_ratio", b.max_miss_ratio),
            ("max_stall_ms", b.max_stall_ms),
            ("max_link_age_ms", b.max_link_age_ms),
            ("max_wake_late_us", b.max_wake_late_us),
        ] {
            if let Some(x) = x {
                if !(x.is_finite() && x >= 0.0) {
                    return Err(err(k, format!("must be a finite number >= 0, got {x}")));
                }
            }
        }
        if b.max_miss_ratio.is_some_and(|r| r > 1.0) {
            return Err(err(
                "max_miss_ratio",
                "a fraction of the cycles: 0 .. 1 (0.001 = 0.1 %)".into(),
            ));
        }
        Ok(())
    }
}

/// The verdict.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Validity {
    Valid,
    Invalid,
    /// Lockstep and in-process: no timing can change the signals.
    ValidByConstruction,
}

/// One timing assumption, checked: `measured` against the `budget` it may
/// not exceed (`measured`/`budget` absent for a yes/no assumption).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TimingCheck {
    /// What was checked, e.g. `plant: deadline misses`.
    pub check: String,
    pub measured: Option<f64>,
    pub budget: Option<f64>,
    /// Unit of `measured` and `budget`.
    pub unit: String,
    pub ok: bool,
    /// The measurement in words, e.g. `14 in 10000 cycles (budget 10: 0.1 % of the cycles)`.
    pub detail: String,
}

impl TimingCheck {
    /// `plant: deadline misses 14 in 10000 cycles (budget 10: 0.1 % of the cycles)`.
    pub fn describe(&self) -> String {
        format!("{} {}", self.check, self.detail)
    }

    /// Signed margin: the budget left (> 0) or overrun (< 0), in `unit`,
    /// with the budget as its scale (1 for a zero budget).
    pub fn robustness(&self) -> Option<super::Robustness> {
        let (m, b) = (self.measured?, self.budget?);
        Some(super::Robustness {
            margin: b - m,
            scale: if b > 0.0 { b } else { 1.0 },
        })
    }
}

/// The timing-validity verdict of one run, with what was checked.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TimingVerdict {
    pub validity: Validity,
    /// Why INVALID (one line per broken assumption).
    pub reasons: Vec<String>,
    /// Every assumption checked, with the measured value.
    pub checked: Vec<TimingCheck>,
    /// Why nothing was checked (lockstep, in-process), or what was not.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub notes: Vec<String>,
}

/// `measured` and `budget` printed with the fewest decimals (at least
/// `min`) that tell them apart when they differ, and that never print a
/// non-zero budget as 0: a reader must see the violation ("max 2.01 ms
/// (budget 2.00 ms)", not "2.00 ms (budget 2.00 ms)"; "budget 0.5 µs", not
/// "budget 0 µs").
fn shown_apart(measured: f64, budget: f64, min: usize) -> (String, String) {
    for d in min..=6 {
        let (m, b) = (format!("{measured:.d$}"), format!("{budget:.d$}"));
        let budget_lost = budget != 0.0
            && b.trim_matches(|c| c == '0' || c == '.' || c == '-')
                .is_empty();
        if (m != b || measured == budget) && !budget_lost {
            return (m, b);
        }
    }
    (measured.to_string(), budget.to_string())
}

/// The loops' periods and the links' default age budgets of `spec` [s].
fn periods(spec: &RunSpec) -> (f64, f64) {
    let tick = spec.params.sim.tick_s;
    let ecu = spec
        .controller_params
        .period_ticks(tick)
        .map_or(10.0 * tick, |n| n as f64 * tick);
    (tick, ecu)
}

fn period_of(spec: &RunSpec, process: &str) -> f64 {
    let (tick, ecu) = periods(spec);
    if process == "controller" {
        ecu
    } else {
        tick
    }
}

/// Default age budget of a link [ms]: its configured delay and jitter, one
/// tick of slack, and the larger of the schedule's worst case (the faster
/// of its two periods) and what the loops cannot tell (a quarter of the
/// slower period: how long each sample is held).
pub fn default_link_age_ms(spec: &RunSpec, link: &str) -> f64 {
    let (tick, ecu) = periods(spec);
    let (faults, producer, consumer) = match link {
        "sensors_controller" => (&spec.links.sensors_controller, tick, ecu),
        "controller_actuator" => (&spec.links.controller_actuator, ecu, tick),
        _ => (&spec.links.actuator_plant, tick, tick),
    };
    let unseen = producer
        .min(consumer)
        .max(DEFAULT_AGE_FRACTION * producer.max(consumer));
    faults.delay_ms.unwrap_or(0.0) + faults.jitter_ms.unwrap_or(0.0) + 1e3 * (unseen + tick)
}

/// The cycles a stall of `stall_ms` takes from a loop of `period_s` (at
/// least one).
fn stall_cycles(stall_ms: f64, period_s: f64) -> f64 {
    (stall_ms * 1e-3 / period_s - 1e-9).ceil().max(1.0)
}

/// Judges a finished run (`summary` is its summary.json) against `budget`.
pub fn judge(budget: &TimingBudget, spec: &RunSpec, mode: Mode, summary: &Value) -> TimingVerdict {
    if mode != Mode::Realtime {
        return TimingVerdict {
            validity: Validity::ValidByConstruction,
            reasons: vec![],
            checked: vec![],
            notes: vec![format!(
                "{}: valid by construction (every step waits for its inputs, timing cannot change the signals)",
                mode.name()
            )],
        };
    }
    let (mut checked, mut notes) = (Vec::new(), Vec::new());
    let timing = &summary["timing"];
    for p in hil_core::tasks::names() {
        let t = &timing[p];
        if t.is_null() {
            notes.push(format!(
                "{p}: no timing report (external or not run): not checked"
            ));
            continue;
        }
        checked.extend(loop_checks(budget, spec, p, t));
    }
    checked.extend(link_checks(budget, spec, timing));
    if budget.require_rt_priority {
        checked.extend(hil_core::tasks::names().map(|p| {
            let policy = summary["rt"]["obtained"][p]["sched_policy"]
                .as_str()
                .unwrap_or("unknown");
            TimingCheck {
                check: format!("{p}: scheduling"),
                measured: None,
                budget: None,
                unit: String::new(),
                ok: policy == "SCHED_FIFO",
                detail: format!("{policy} (SCHED_FIFO required: require_rt_priority)"),
            }
        }));
    }
    let reasons: Vec<String> = checked
        .iter()
        .filter(|c| !c.ok)
        .map(TimingCheck::describe)
        .collect();
    TimingVerdict {
        validity: if reasons.is_empty() {
            Validity::Valid
        } else {
            Validity::Invalid
        },
        reasons,
        checked,
        notes,
    }
}

/// A measured figure within its budget (`measured ≤ budget`).
fn within(check: String, measured: f64, budget: f64, unit: &str, detail: String) -> TimingCheck {
    TimingCheck {
        check,
        measured: Some(measured),
        budget: Some(budget),
        unit: unit.into(),
        ok: measured <= budget,
        detail,
    }
}

/// One loop's misses, its longest stall and its wake-up lateness against
/// their budgets (`t`: the loop's `summary.timing.<p>`).
fn loop_checks(budget: &TimingBudget, spec: &RunSpec, p: &str, t: &Value) -> Vec<TimingCheck> {
    let mut out = Vec::new();
    let cycles = t["cycles"].as_f64().unwrap_or(0.0);
    let misses = t["deadline_misses"].as_f64().unwrap_or(0.0);
    let ratio = budget.max_miss_ratio.unwrap_or(DEFAULT_MISS_RATIO);
    let stall_ms = budget.max_stall_ms.unwrap_or(DEFAULT_STALL_MS);
    let stall = stall_cycles(stall_ms, period_of(spec, p));
    // An explicit ratio is the budget as written; the default always
    // allows one stall's worth, however short the run.
    let allowed = match budget.max_miss_ratio {
        Some(_) => (ratio * cycles).floor(),
        None => (ratio * cycles).floor().max(stall),
    };
    out.push(within(
        format!("{p}: deadline misses"),
        misses,
        allowed,
        "misses",
        format!(
            "{misses} in {cycles} cycles (budget {allowed}: {} % of the cycles{})",
            ratio * 100.0,
            if budget.max_miss_ratio.is_none() && allowed == stall {
                format!(", at least one {stall_ms} ms stall")
            } else {
                String::new()
            }
        ),
    ));
    if let Some(run) = t["max_consecutive_misses"].as_f64() {
        out.push(within(
            format!("{p}: longest stall (consecutive misses)"),
            run,
            stall,
            "misses",
            format!("{run} in a row (budget {stall}: {stall_ms} ms)"),
        ));
    }
    if let Some(late) = t["wake_late_us"]["p99"].as_f64() {
        let wake_budget = budget
            .max_wake_late_us
            .unwrap_or(DEFAULT_WAKE_FRACTION * period_of(spec, p) * 1e6);
        let (m, b) = shown_apart(late, wake_budget, 0);
        out.push(within(
            format!("{p}: wake-up lateness p99"),
            late,
            wake_budget,
            "µs",
            format!("{m} µs (budget {b} µs)"),
        ));
    }
    out
}

/// Every link's oldest sample at first use against its age budget: its age
/// at the consuming step's release (`fresh_release_age_us`; a summary
/// from before that figure: its age at use).
fn link_checks(budget: &TimingBudget, spec: &RunSpec, timing: &Value) -> Vec<TimingCheck> {
    let mut out = Vec::new();
    for link in crate::links::LINKS {
        let l = &timing["links"][link];
        let at_use = l["fresh_age_us"]["max"].as_f64();
        let (age, at_s) = match l["fresh_release_age_us"]["max"].as_f64() {
            Some(a) => (a, l["fresh_release_max_at_s"].as_f64()),
            None => match at_use {
                Some(a) => (a, l["fresh_max_at_s"].as_f64()),
                None => continue,
            },
        };
        let limit = budget
            .max_link_age_ms
            .unwrap_or_else(|| default_link_age_ms(spec, link));
        let (m, b) = shown_apart(age * 1e-3, limit, 2);
        let at = at_s.map_or(String::new(), |t| format!(" at {t:.3} s"));
        // Where a late step made the sample older at use, say so: the
        // stall itself is the misses' to judge.
        let late = match at_use {
            Some(u) if u > age + 1.0 => {
                format!("; at use, max {}", shown_apart(u * 1e-3, limit, 2).0)
                    + " ms, the step itself late"
            }
            _ => String::new(),
        };
        out.push(within(
            format!("link {link}: sample age at first use, at the step's release, max"),
            age * 1e-3,
            limit,
            "ms",
            format!("{m} ms{at} (budget {b} ms){late}"),
        ));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn tip_in() -> RunSpec {
        RunSpec::resolve("tip-in", None, &[]).unwrap()
    }

    /// A realtime summary: every loop on time over 3 s, link ages as given [µs].
    fn summary(sensor_age_us: f64, plant_misses: (f64, f64)) -> Value {
        let lp = |cycles: f64, misses: f64, run: f64| {
            serde_json::json!({"cycles": cycles, "deadline_misses": misses,
                "max_consecutive_misses": run, "wake_late_us": {"p99": 20.0}})
        };
        serde_json::json!({"timing": {
            "plant": lp(3000.0, plant_misses.0, plant_misses.1),
            "actuator": lp(3000.0, 0.0, 0.0),
            "controller": lp(300.0, 0.0, 0.0),
            "links": {
                "sensors_controller": {"fresh_age_us": {"max": sensor_age_us}},
                "controller_actuator": {"fresh_age_us": {"max": 1000.0}},
                "actuator_plant": {"fresh_age_us": {"max": 50.0}},
            }
        }})
    }

    fn verdict(s: &Value) -> TimingVerdict {
        judge(&TimingBudget::default(), &tip_in(), Mode::Realtime, s)
    }

    #[test]
    fn default_link_budgets_follow_the_links_slower_period() {
        let spec = tip_in();
        // The 100 Hz ECU: a quarter of its 10 ms period beyond the tick.
        assert!((default_link_age_ms(&spec, "sensors_controller") - 3.5).abs() < 1e-9);
        // The actuator holds each 10 ms command: the same quarter.
        assert!((default_link_age_ms(&spec, "controller_actuator") - 3.5).abs() < 1e-9);
        // 1 kHz both ends: the schedule's worst case (the faster period + a tick).
        assert!((default_link_age_ms(&spec, "actuator_plant") - 2.0).abs() < 1e-9);
        // A configured delay and jitter add to it.
        let mut slow = spec.clone();
        slow.links.sensors_controller.delay_ms = Some(4.0);
        slow.links.sensors_controller.jitter_ms = Some(1.0);
        assert!((default_link_age_ms(&slow, "sensors_controller") - 8.5).abs() < 1e-9);
        // A stall of 5 ms: 5 plant cycles, one ECU period.
        assert_eq!(stall_cycles(DEFAULT_STALL_MS, 1e-3), 5.0);
        assert_eq!(stall_cycles(DEFAULT_STALL_MS, 10e-3), 1.0);
    }

    #[test]
    fn a_sample_60_us_late_is_valid_and_one_5_ms_late_is_invalid() {
        // The ECU's nominal sample is ~0.3 ms old (its phase after the plant).
        let nominal = 300.0 + 1000.0;
        assert_eq!(
            verdict(&summary(nominal + 60.0, (0.0, 0.0))).validity,
            Validity::Valid
        );
        let late = verdict(&summary(nominal + 5000.0, (0.0, 0.0)));
        assert_eq!(late.validity, Validity::Invalid);
        assert!(
            late.reasons.iter().any(|r| r.contains("sensors_controller") && r.contains("6.30 ms (budget 3.50 ms)")),
            "{:?}",
            late.reasons
        );
    }

    #[test]
    fn a_link_is_judged_at_the_consuming_steps_release() {
        // Plant and actuator stalled together 2 ms: the plant took the
        // actuator's sample from before the stall, 2.45 ms old at use, as on
        // time (0.45 ms at its step's release): valid, said.
        let mut s = summary(1300.0, (2.0, 2.0));
        s["timing"]["links"]["actuator_plant"] = serde_json::json!({
            "fresh_age_us": {"max": 2450.0}, "fresh_max_at_s": 1.2,
            "fresh_release_age_us": {"max": 450.0}, "fresh_release_max_at_s": 0.7});
        let v = verdict(&s);
        assert_eq!(v.validity, Validity::Valid, "{:?}", v.reasons);
        let c = v
            .checked
            .iter()
            .find(|c| c.check.contains("actuator_plant"))
            .unwrap();
        assert_eq!(c.measured, Some(0.45));
        assert!(c.detail.contains("the step itself late"), "{}", c.detail);
        // Old at release too: INVALID.
        s["timing"]["links"]["actuator_plant"]["fresh_release_age_us"]["max"] = 2450.0.into();
        let v = verdict(&s);
        assert_eq!(v.validity, Validity::Invalid);
        assert!(
            v.reasons
                .iter()
                .any(|r| r.contains("2.45 ms at 0.700 s (budget 2.00 ms)")),
            "{:?}",
            v.reasons
        );
    }

    #[test]
    fn misses_are_budgeted_as_stalls() {
        // One host stall of 4 ms in a 3 s run (the measured false INVALID): valid.
        assert_eq!(
            verdict(&summary(500.0, (4.0, 4.0))).validity,
            Validity::Valid
        );
        // A 12 ms stall (an ECU period lost at once): INVALID, whatever the count.
        let long = verdict(&summary(500.0, (12.0, 12.0)));
        assert_eq!(long.validity, Validity::Invalid);
        assert!(
            long.reasons.iter().any(|r| r.contains("longest stall")),
            "{:?}",
            long.reasons
        );
        // Eight isolated misses (the measured false INVALID of the 0.1 %
        // default): each only held an output one tick longer: valid.
        assert_eq!(
            verdict(&summary(500.0, (8.0, 1.0))).validity,
            Validity::Valid
        );
        // 31 in 3000 cycles, each alone: more than 1 % (30), the host is not
        // healthy.
        let many = verdict(&summary(500.0, (31.0, 1.0)));
        assert_eq!(many.validity, Validity::Invalid);
        assert!(
            many.reasons.iter().any(|r| r.contains(
                "plant: deadline misses 31 in 3000 cycles (budget 30: 1 % of the cycles)"
            )),
            "{:?}",
            many.reasons
        );
    }

    #[test]
    fn a_violation_is_printed_with_the_digits_that_show_it() {
        let p = |m, b, d| {
            let (m, b) = shown_apart(m, b, d);
            format!("{m} / {b}")
        };
        assert_eq!(p(2.06, 2.0, 2), "2.06 / 2.00");
        // The issue's case: a 2.004 ms sample against 2.00 ms.
        assert_eq!(p(2.004, 2.0, 2), "2.004 / 2.000");
        assert_eq!(p(0.4, 0.5, 0), "0.4 / 0.5", "never 'budget 0' for 0.5");
        assert_eq!(p(87.5, 200.0, 0), "88 / 200");
        assert_eq!(p(3.0, 3.0, 2), "3.00 / 3.00", "equal stays equal");
        assert_eq!(p(0.0, 0.0, 0), "0 / 0");
    }
}
