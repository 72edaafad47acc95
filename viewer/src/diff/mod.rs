//! Signal-by-signal comparison of two traces (`rig inspect A.rrd --diff B.rrd`).
//!
//! Samples are paired by `sim_time` (merge join over the sorted columns), so a
//! trace that is shorter, or that misses a few samples, is compared where
//! both have data and the rest is counted, not shifted against each other.
//! Two values agree when `|a − b| ≤ abs_tol + rel_tol · max(|a|, |b|)`; NaN
//! agrees only with NaN. With both tolerances 0 this is exact equality, the
//! check for "lockstep over IPC is bit-identical to in-process".

use std::fmt;

use crate::rrd::{EntityTrace, Trace};

/// The largest difference found in one series.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct Worst {
    /// Where [ns].
    pub sim_time_ns: i64,
    pub a: f64,
    pub b: f64,
}

/// Comparison of one series present in both traces.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SeriesDiff {
    pub entity: String,
    pub series: String,
    pub len_a: usize,
    pub len_b: usize,
    /// Samples paired by equal `sim_time`.
    pub compared: usize,
    /// Samples whose `sim_time` only one of the traces has.
    pub only_in_a: usize,
    pub only_in_b: usize,
    /// Paired samples outside the tolerance.
    pub out_of_tolerance: usize,
    /// Largest |a − b| over paired samples (infinite if one side is NaN).
    pub max_abs_diff: f64,
    /// Where the largest difference is (`None` if no sample differs at all).
    pub worst: Option<Worst>,
}

impl SeriesDiff {
    /// Same length, same timestamps, every value within tolerance.
    pub fn is_equal(&self) -> bool {
        self.len_a == self.len_b
            && self.only_in_a == 0
            && self.only_in_b == 0
            && self.out_of_tolerance == 0
    }
}

/// Result of [`diff`].
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct DiffReport {
    pub rel_tol: f64,
    pub abs_tol: f64,
    /// `entity: series` present in A only.
    pub missing_in_b: Vec<String>,
    /// `entity: series` present in B only.
    pub missing_in_a: Vec<String>,
    /// Every series present in both, in entity then column order.
    pub series: Vec<SeriesDiff>,
    /// Timing entities only one side has at all (see [`diff`]).
    #[serde(default)]
    pub not_compared: Vec<String>,
}

impl DiffReport {
    /// No missing series and every series equal within tolerance.
    pub fn is_equal(&self) -> bool {
        self.missing_in_a.is_empty()
            && self.missing_in_b.is_empty()
            && self.series.iter().all(SeriesDiff::is_equal)
    }

    /// The series that differ.
    pub fn differing(&self) -> impl Iterator<Item = &SeriesDiff> {
        self.series.iter().filter(|s| !s.is_equal())
    }
}

mod files;
mod join;

pub use files::{diff_files, diff_files_windowed};
use join::Join;

/// Compares every series of `a` with the same-named series of `b`.
pub fn diff(a: &Trace, b: &Trace, rel_tol: f64, abs_tol: f64) -> DiffReport {
    let mut joins = Joins::new(rel_tol, abs_tol);
    for (path, ea) in &a.entities {
        joins.feed(path, Side::A, ea);
    }
    for (path, eb) in &b.entities {
        joins.feed(path, Side::B, eb);
    }
    joins.report()
}

/// Which trace rows come from.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Side {
    A,
    B,
}

/// Every entity's [`Join`], fed rows of either side in any pieces.
struct Joins {
    rel_tol: f64,
    abs_tol: f64,
    entities: std::collections::BTreeMap<String, Join>,
}

impl Joins {
    fn new(rel_tol: f64, abs_tol: f64) -> Self {
        Joins {
            rel_tol,
            abs_tol,
            entities: Default::default(),
        }
    }

    fn feed(&mut self, path: &str, side: Side, rows: &EntityTrace) {
        if !self.entities.contains_key(path) {
            let join = Join::new(path, self.rel_tol, self.abs_tol);
            self.entities.insert(path.to_string(), join);
        }
        let join = self.entities.get_mut(path).expect("inserted above");
        join.feed(side, rows);
    }

    /// The report, once every row of both sides has been fed.
    fn report(self) -> DiffReport {
        let mut report = DiffReport {
            rel_tol: self.rel_tol,
            abs_tol: self.abs_tol,
            missing_in_b: Vec::new(),
            missing_in_a: Vec::new(),
            series: Vec::new(),
            not_compared: Vec::new(),
        };
        let joins: Vec<(String, Join)> = self.entities.into_iter().collect();
        // A run's timing reports (`/timing/<process>`) exist only where real
        // loops ran: an entity of them that only one side has is listed as not
        // compared, not as a difference (a replay or an in-process run against a
        // realtime recording). Deadline-miss markers come from the messages'
        // flags and are compared like signals.
        for (path, join) in &joins {
            let Some(names_a) = join.names(Side::A) else {
                continue;
            };
            let names_b = join.names(Side::B);
            if is_timing(path) && names_b.is_none() {
                report.not_compared.push(path.clone());
                continue;
            }
            for (name, d) in names_a.iter().zip(join.diffs()) {
                match d {
                    Some(d) => report.series.push(d),
                    None => report.missing_in_b.push(format!("{path}: {name}")),
                }
            }
        }
        for (path, join) in &joins {
            let Some(names_b) = join.names(Side::B) else {
                continue;
            };
            let names_a = join.names(Side::A);
            if is_timing(path) && names_a.is_none() {
                report.not_compared.push(path.clone());
                continue;
            }
            for name in names_b {
                if !names_a.is_some_and(|n| n.contains(name)) {
                    report.missing_in_a.push(format!("{path}: {name}"));
                }
            }
        }
        report
    }
}

/// Timing measurements of the loops, not signals of the run.
fn is_timing(entity: &str) -> bool {
    entity == hil_core::signals::TIMING.entity
        || entity.starts_with(&format!("{}/", hil_core::signals::TIMING.entity))
}

/// |a − b| with NaN == NaN; infinite when only one side is NaN.
fn abs_diff(a: f64, b: f64) -> f64 {
    if a == b || (a.is_nan() && b.is_nan()) {
        0.0
    } else {
        let d = (a - b).abs();
        if d.is_nan() {
            f64::INFINITY
        } else {
            d
        }
    }
}

impl fmt::Display for DiffReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let differing = self.differing().count();
        writeln!(
            f,
            "{} series compared (rel_tol {:e}, abs_tol {:e}): {} differ, {} only in A, {} only in B",
            self.series.len(),
            self.rel_tol,
            self.abs_tol,
            differing,
            self.missing_in_b.len(),
            self.missing_in_a.len(),
        )?;
        if !self.not_compared.is_empty() {
            writeln!(
                f,
                "  not compared (timing measurements on one side only): {}",
                self.not_compared.join(", ")
            )?;
        }
        for s in self.differing() {
            write!(
                f,
                "  DIFF {}: {}: {} vs {} samples",
                s.entity, s.series, s.len_a, s.len_b
            )?;
            if s.only_in_a + s.only_in_b > 0 {
                write!(
                    f,
                    " ({} times only in A, {} only in B)",
                    s.only_in_a, s.only_in_b
                )?;
            }
            if s.out_of_tolerance > 0 {
                write!(
                    f,
                    ", {} of {} beyond tolerance",
                    s.out_of_tolerance, s.compared
                )?;
            }
            if let Some(w) = s.worst {
                write!(
                    f,
                    ", max |Δ| {:e} at {:.6} s (A {}, B {})",
                    s.max_abs_diff,
                    w.sim_time_ns as f64 * 1e-9,
                    w.a,
                    w.b
                )?;
            }
            writeln!(f)?;
        }
        for m in &self.missing_in_b {
            writeln!(f, "  ONLY IN A {m}")?;
        }
        for m in &self.missing_in_a {
            writeln!(f, "  ONLY IN B {m}")?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::abs_diff;

    #[test]
    fn nan_agrees_only_with_nan() {
        assert_eq!(abs_diff(f64::NAN, f64::NAN), 0.0);
        assert_eq!(abs_diff(f64::NAN, 1.0), f64::INFINITY);
        assert_eq!(abs_diff(1.0, f64::NAN), f64::INFINITY);
        assert_eq!(abs_diff(f64::INFINITY, f64::INFINITY), 0.0);
        assert_eq!(abs_diff(f64::INFINITY, f64::NEG_INFINITY), f64::INFINITY);
        assert_eq!(abs_diff(0.0, -0.0), 0.0);
        assert_eq!(abs_diff(1.5, -0.5), 2.0);
    }
}
