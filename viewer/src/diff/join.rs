//! One entity of trace A against the same entity of trace B: a merge join
//! by `sim_time` over each side's rows as they come, so the rows may be
//! fed in any pieces (a window of each file at a time, [`super::diff_files`],
//! or each side whole, [`super::diff`]) and the pairing, counts and worst
//! difference are the same: each step looks only at the two rows in front.

use super::{abs_diff, SeriesDiff, Side, Worst};
use crate::rrd::EntityTrace;

/// One side's rows not yet paired.
#[derive(Default)]
struct Pending {
    names: Option<Vec<String>>,
    /// Rows fed so far.
    len: usize,
    sim_time_ns: Vec<i64>,
    /// One column per series.
    values: Vec<Vec<f64>>,
    /// The first row not yet paired.
    at: usize,
}

impl Pending {
    fn push(&mut self, rows: &EntityTrace) {
        if self.names.is_none() {
            self.names = Some(rows.series_names.clone());
            self.values = vec![Vec::new(); rows.series_names.len()];
        }
        self.len += rows.len();
        self.sim_time_ns.extend_from_slice(&rows.sim_time_ns);
        for (column, v) in self.values.iter_mut().zip(&rows.values) {
            column.extend_from_slice(v);
        }
    }

    fn left(&self) -> usize {
        self.sim_time_ns.len() - self.at
    }

    /// Drops the rows already paired (once they are half the buffer).
    fn compact(&mut self) {
        if self.at > 0 && self.at * 2 >= self.sim_time_ns.len() {
            self.sim_time_ns.drain(..self.at);
            for v in &mut self.values {
                v.drain(..self.at);
            }
            self.at = 0;
        }
    }
}

/// The comparison of one entity, fed row by row.
pub(super) struct Join {
    entity: String,
    rel_tol: f64,
    abs_tol: f64,
    a: Pending,
    b: Pending,
    /// Per column of A: its column in B and its comparison so far (`None`:
    /// B has no series of that name). Set once both sides' names are known.
    pairs: Option<Vec<Option<(usize, SeriesDiff)>>>,
}

impl Join {
    pub(super) fn new(entity: &str, rel_tol: f64, abs_tol: f64) -> Self {
        Join {
            entity: entity.to_string(),
            rel_tol,
            abs_tol,
            a: Pending::default(),
            b: Pending::default(),
            pairs: None,
        }
    }

    /// The series names of `side`'s entity (`None`: it has none).
    pub(super) fn names(&self, side: Side) -> Option<&[String]> {
        match side {
            Side::A => self.a.names.as_deref(),
            Side::B => self.b.names.as_deref(),
        }
    }

    /// Appends `rows` to `side`'s and pairs what can be paired.
    pub(super) fn feed(&mut self, side: Side, rows: &EntityTrace) {
        match side {
            Side::A => self.a.push(rows),
            Side::B => self.b.push(rows),
        }
        if self.pairs.is_none() {
            if let (Some(na), Some(nb)) = (&self.a.names, &self.b.names) {
                self.pairs = Some(
                    na.iter()
                        .map(|name| {
                            let col_b = nb.iter().position(|n| n == name)?;
                            Some((col_b, self.series(name)))
                        })
                        .collect(),
                );
            }
        }
        self.pair();
    }

    fn series(&self, name: &str) -> SeriesDiff {
        SeriesDiff {
            entity: self.entity.clone(),
            series: name.to_owned(),
            len_a: 0,
            len_b: 0,
            compared: 0,
            only_in_a: 0,
            only_in_b: 0,
            out_of_tolerance: 0,
            max_abs_diff: 0.0,
            worst: None,
        }
    }

    /// The merge join over the rows both sides have in front: a row of
    /// one side earlier than the other's front row has no partner.
    fn pair(&mut self) {
        let Some(pairs) = &mut self.pairs else {
            return;
        };
        let (a, b) = (&mut self.a, &mut self.b);
        while a.at < a.sim_time_ns.len() && b.at < b.sim_time_ns.len() {
            let (i, j) = (a.at, b.at);
            match a.sim_time_ns[i].cmp(&b.sim_time_ns[j]) {
                std::cmp::Ordering::Less => {
                    each(pairs, |d| d.only_in_a += 1);
                    a.at += 1;
                }
                std::cmp::Ordering::Greater => {
                    each(pairs, |d| d.only_in_b += 1);
                    b.at += 1;
                }
                std::cmp::Ordering::Equal => {
                    for (col_a, p) in pairs.iter_mut().enumerate() {
                        let Some((col_b, d)) = p else { continue };
                        let (x, y) = (a.values[col_a][i], b.values[*col_b][j]);
                        let delta = abs_diff(x, y);
                        d.compared += 1;
                        if delta > self.abs_tol + self.rel_tol * x.abs().max(y.abs()) {
                            d.out_of_tolerance += 1;
                        }
                        if delta > d.max_abs_diff {
                            d.max_abs_diff = delta;
                            d.worst = Some(Worst {
                                sim_time_ns: a.sim_time_ns[i],
                                a: x,
                                b: y,
                            });
                        }
                    }
                    a.at += 1;
                    b.at += 1;
                }
            }
        }
        a.compact();
        b.compact();
    }

    /// Per column of A, its comparison with B's same-named series (`None`:
    /// B has none), once every row of both sides has been fed: the rows
    /// left over have no partner.
    pub(super) fn diffs(&self) -> Vec<Option<SeriesDiff>> {
        let Some(pairs) = &self.pairs else {
            return vec![None; self.a.names.as_ref().map_or(0, Vec::len)];
        };
        pairs
            .iter()
            .map(|p| {
                p.as_ref().map(|(_, d)| {
                    let mut d = d.clone();
                    d.len_a = self.a.len;
                    d.len_b = self.b.len;
                    d.only_in_a += self.a.left();
                    d.only_in_b += self.b.left();
                    d
                })
            })
            .collect()
    }
}

fn each(pairs: &mut [Option<(usize, SeriesDiff)>], f: impl Fn(&mut SeriesDiff)) {
    pairs.iter_mut().flatten().for_each(|(_, d)| f(d));
}
