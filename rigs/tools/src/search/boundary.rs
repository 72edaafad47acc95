//! `rig search --boundary A[,B]`: the tolerance boundary of one or two knobs
//! (every other knob at the scenario's own value) — the largest value at
//! which the expectations still hold, found by bisection along the axis from
//! the knob's nominal value, plus a grid of the pass/fail map (which also
//! shows where the verdict is not monotone in the knob, so a bisection
//! alone would mislead).

use serde::{Deserialize, Serialize};

use super::eval::Target;
use super::explore::{evaluate_all, Point};
use super::space::quantise;
use super::space::{Domain, Knob, KnobValue};

/// Grid points per axis of the map (default; `--grid` sets it).
pub const GRID_1D: usize = 41;
pub const GRID_2D: usize = 11;

/// One cell of the map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cell {
    pub x: f64,
    /// The second knob's value (2-D maps only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub y: Option<f64>,
    pub margin: f64,
    pub fails: bool,
    /// The expectation the margin stands on.
    pub decided_by: String,
}

/// Along one axis (for 2-D maps: at one value of the first knob).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Edge {
    /// The first knob's value (2-D maps only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub at: Option<f64>,
    /// Largest value found to pass (bisection resolution: the knob's step).
    pub last_pass: Option<f64>,
    /// Smallest value found to fail, if any in range.
    pub first_fail: Option<f64>,
}

/// A boundary study.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Boundary {
    /// The knobs: `[A]` or `[A, B]`; B is bisected at each grid value of A.
    pub knobs: Vec<String>,
    pub cells: Vec<Cell>,
    pub edges: Vec<Edge>,
    /// 2-D only: the first knob bisected with the second at its nominal
    /// value (finer than the grid of the first knob).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub along_first: Option<Edge>,
    /// Grid values that pass beyond a failing one along the bisected axis.
    pub non_monotone: usize,
    pub runs: usize,
}

fn float_range(k: &Knob) -> Result<(f64, f64, f64, f64), String> {
    match (&k.domain, &k.nominal) {
        (Domain::Float { lo, hi, step }, KnobValue::Float(n)) => Ok((*lo, *hi, *step, *n)),
        _ => Err(format!(
            "--boundary {}: a boundary needs a numeric range (not a seed or a choice)",
            k.key
        )),
    }
}

/// The grid of a knob: `n` values from its nominal to the far end.
fn grid(k: &Knob, n: usize) -> Result<Vec<f64>, String> {
    let (lo, hi, step, nominal) = float_range(k)?;
    let far = if (hi - nominal).abs() >= (nominal - lo).abs() {
        hi
    } else {
        lo
    };
    let mut v: Vec<f64> = (0..n)
        .map(|i| {
            quantise(
                nominal + (far - nominal) * i as f64 / (n - 1) as f64,
                lo,
                hi,
                step,
            )
        })
        .collect();
    v.dedup();
    Ok(v)
}

/// Bisects, for each base point, the knob `axis` between its nominal and
/// its far end: all columns step together (one parallel batch per step).
fn bisect(
    target: &Target,
    knobs: &[Knob],
    axis: usize,
    bases: &[Point],
    jobs: usize,
    runs: &mut usize,
) -> Vec<Edge> {
    let (lo, hi, step, nominal) = float_range(&knobs[axis]).expect("checked by the caller");
    let far = if (hi - nominal).abs() >= (nominal - lo).abs() {
        hi
    } else {
        lo
    };
    let at = |b: &Point, x: f64| b.with(axis, Some(KnobValue::Float(x)));
    // First the two ends of every column.
    let ends: Vec<Point> = bases
        .iter()
        .flat_map(|b| [at(b, nominal), at(b, far)])
        .collect();
    let e = evaluate_all(target, knobs, &ends, jobs);
    *runs += ends.len();
    let mut state: Vec<(Option<f64>, Option<f64>)> = e
        .chunks(2)
        .map(|pair| match (pair[0].fails, pair[1].fails) {
            (true, _) => (None, Some(nominal)),
            (false, false) => (Some(far), None),
            (false, true) => (Some(nominal), Some(far)),
        })
        .collect();
    loop {
        let open: Vec<(usize, f64)> = state
            .iter()
            .enumerate()
            .filter_map(|(i, s)| match *s {
                (Some(p), Some(f)) if (f - p).abs() > step * (1.0 + 1e-9) => {
                    let mid = quantise(0.5 * (p + f), lo, hi, step);
                    (mid != p && mid != f).then_some((i, mid))
                }
                _ => None,
            })
            .collect();
        if open.is_empty() {
            break;
        }
        let points: Vec<Point> = open.iter().map(|(i, x)| at(&bases[*i], *x)).collect();
        let e = evaluate_all(target, knobs, &points, jobs);
        *runs += points.len();
        for ((i, x), ev) in open.iter().zip(e) {
            if ev.fails {
                state[*i].1 = Some(*x);
            } else {
                state[*i].0 = Some(*x);
            }
        }
    }
    state
        .into_iter()
        .map(|(last_pass, first_fail)| Edge {
            at: None,
            last_pass,
            first_fail,
        })
        .collect()
}

/// The study of `axes` (one or two knob indices).
pub fn study(
    target: &Target,
    knobs: &[Knob],
    axes: &[usize],
    grid_points: Option<usize>,
    jobs: usize,
) -> Result<Boundary, String> {
    for a in axes {
        float_range(&knobs[*a])?;
    }
    let mut runs = 0;
    let mut along_first = None;
    let (cells, edges, non_monotone) = match *axes {
        [a] => {
            let xs = grid(&knobs[a], grid_points.unwrap_or(GRID_1D))?;
            let points: Vec<Point> = xs
                .iter()
                .map(|x| Point::default().with(a, Some(KnobValue::Float(*x))))
                .collect();
            let e = evaluate_all(target, knobs, &points, jobs);
            runs += points.len();
            let cells: Vec<Cell> = xs
                .iter()
                .zip(&e)
                .map(|(x, ev)| Cell {
                    x: *x,
                    y: None,
                    margin: ev.margin,
                    fails: ev.fails,
                    decided_by: ev.decided_by.clone(),
                })
                .collect();
            let edges = bisect(target, knobs, a, &[Point::default()], jobs, &mut runs);
            let nm = non_monotone(&cells.iter().map(|c| c.fails).collect::<Vec<_>>());
            (cells, edges, nm)
        }
        [a, b] => {
            let n = grid_points.unwrap_or(GRID_2D);
            let xs = grid(&knobs[a], n)?;
            let ys = grid(&knobs[b], n)?;
            let points: Vec<Point> = xs
                .iter()
                .flat_map(|x| {
                    ys.iter().map(move |y| {
                        Point::default()
                            .with(a, Some(KnobValue::Float(*x)))
                            .with(b, Some(KnobValue::Float(*y)))
                    })
                })
                .collect();
            let e = evaluate_all(target, knobs, &points, jobs);
            runs += points.len();
            let cells: Vec<Cell> = points
                .iter()
                .zip(&e)
                .map(|(p, ev)| Cell {
                    x: float_of(p.get(a)),
                    y: Some(float_of(p.get(b))),
                    margin: ev.margin,
                    fails: ev.fails,
                    decided_by: ev.decided_by.clone(),
                })
                .collect();
            let bases: Vec<Point> = xs
                .iter()
                .map(|x| Point::default().with(a, Some(KnobValue::Float(*x))))
                .collect();
            let mut edges = bisect(target, knobs, b, &bases, jobs, &mut runs);
            for (edge, x) in edges.iter_mut().zip(&xs) {
                edge.at = Some(*x);
            }
            along_first = bisect(target, knobs, a, &[Point::default()], jobs, &mut runs).pop();
            let nm = cells
                .chunks(ys.len())
                .map(|col| non_monotone(&col.iter().map(|c| c.fails).collect::<Vec<_>>()))
                .sum();
            (cells, edges, nm)
        }
        _ => return Err("--boundary takes one or two knobs".into()),
    };
    Ok(Boundary {
        knobs: axes.iter().map(|a| knobs[*a].key.clone()).collect(),
        cells,
        edges,
        along_first,
        non_monotone,
        runs,
    })
}

fn float_of(v: Option<&KnobValue>) -> f64 {
    match v {
        Some(KnobValue::Float(x)) => *x,
        _ => f64::NAN,
    }
}

/// Passing grid values after the first failing one.
fn non_monotone(fails: &[bool]) -> usize {
    match fails.iter().position(|f| *f) {
        Some(first) => fails[first..].iter().filter(|f| !**f).count(),
        None => 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn passes_after_a_failure_are_counted() {
        assert_eq!(non_monotone(&[false, false, true, true]), 0);
        assert_eq!(non_monotone(&[false, true, false, true, false]), 2);
        assert_eq!(non_monotone(&[false, false]), 0);
    }
}
