//! The sink that keeps everything: each entity's rows in one column per
//! series ([`super::EntityTrace`]), sorted by time at the end.
//!
//! Each block goes straight into its entity's columns: the decoded trace
//! is held once, never a second row-major copy of it. (The columns grow by
//! reallocation, which for buffers this large moves pages, not values, and
//! leaves the unused capacity untouched: not resident.)

use std::collections::BTreeMap;

use super::scan::{RowSink, Rows};
use super::EntityTrace;

/// One entity while scanning.
#[derive(Default)]
pub(super) struct Acc {
    pub(super) names: Option<Vec<String>>,
    width: usize,
    sim_time_ns: Vec<i64>,
    tick: Vec<i64>,
    /// One column per value of a row, filled block by block.
    columns: Vec<Vec<f64>>,
}

impl Acc {
    /// Appends a block's rows.
    pub(super) fn push(&mut self, rows: Rows<'_>) {
        self.width = rows.width;
        self.columns.resize_with(rows.width, Vec::new);
        self.sim_time_ns.extend_from_slice(rows.sim_time_ns);
        self.tick.extend_from_slice(rows.tick);
        for (c, column) in self.columns.iter_mut().enumerate() {
            column.extend(rows.values.iter().skip(c).step_by(rows.width));
        }
    }

    /// The rows at or before `(sim_time, tick)`, for rows in that order.
    pub(super) fn rows_upto(&self, key: (i64, i64)) -> usize {
        let (s, t) = (&self.sim_time_ns, &self.tick);
        (0..s.len()).take_while(|&i| (s[i], t[i]) <= key).count()
    }

    /// The first `n` rows, removed from `self` (names and width kept).
    pub(super) fn take_front(&mut self, n: usize) -> Acc {
        Acc {
            names: self.names.clone(),
            width: self.width,
            sim_time_ns: self.sim_time_ns.drain(..n).collect(),
            tick: self.tick.drain(..n).collect(),
            columns: self
                .columns
                .iter_mut()
                .map(|c| c.drain(..n).collect())
                .collect(),
        }
    }
}

/// Every entity's rows, kept until [`Columns::finish`].
#[derive(Default)]
pub(super) struct Columns {
    accs: BTreeMap<String, Acc>,
}

impl RowSink for Columns {
    fn names(&mut self, entity: &str, names: Vec<String>) {
        self.acc(entity).names = Some(names);
    }

    fn rows(&mut self, entity: &str, rows: Rows<'_>) {
        self.acc(entity).push(rows);
    }
}

impl Columns {
    fn acc(&mut self, entity: &str) -> &mut Acc {
        if !self.accs.contains_key(entity) {
            self.accs.insert(entity.to_string(), Acc::default());
        }
        self.accs.get_mut(entity).expect("inserted above")
    }

    /// The entities, each sorted by (`sim_time`, `tick`) and in columns.
    pub(super) fn finish(self) -> BTreeMap<String, EntityTrace> {
        self.accs
            .into_iter()
            .map(|(path, acc)| (path, finish_entity(acc)))
            .collect()
    }
}

/// Sorts the rows by (`sim_time`, `tick`) — stable, so equal stamps keep
/// file order — and names the columns.
pub(super) fn finish_entity(mut acc: Acc) -> EntityTrace {
    let width = acc.width;
    let rows = acc.sim_time_ns.len();
    let key = |i: usize| (acc.sim_time_ns[i], acc.tick[i]);
    if !(1..rows).all(|i| key(i - 1) <= key(i)) {
        let mut order: Vec<usize> = (0..rows).collect();
        order.sort_by_key(|&i| key(i));
        let permute = |v: &mut Vec<f64>| *v = order.iter().map(|&i| v[i]).collect();
        acc.columns.iter_mut().for_each(permute);
        acc.sim_time_ns = order.iter().map(|&i| acc.sim_time_ns[i]).collect();
        acc.tick = order.iter().map(|&i| acc.tick[i]).collect();
    }
    let mut series_names = acc.names.take().unwrap_or_default();
    // Unnamed (or short-named) columns get their index as name.
    for c in series_names.len()..width {
        series_names.push(c.to_string());
    }
    // One column per name, always: an entity whose names were written but
    // none of its rows (a file cut early) has empty columns, and names
    // without a value (a malformed file) read as NaN.
    let mut values = acc.columns;
    values.resize_with(series_names.len(), || vec![f64::NAN; rows]);
    EntityTrace {
        series_names,
        sim_time_ns: acc.sim_time_ns,
        tick: acc.tick,
        values,
    }
}
