//! The sink that keeps everything: each entity's blocks as they come, then
//! sorted into one column per series ([`super::EntityTrace`]).
//!
//! The blocks are kept as decoded (one allocation each, no growing buffer
//! to copy) and split into columns one entity at a time, its blocks freed
//! as soon as its columns are out: the peak is the decoded trace plus one
//! entity's copy, not two copies of the trace.

use std::collections::BTreeMap;

use super::scan::{RowSink, Rows};
use super::EntityTrace;

/// One entity while scanning.
#[derive(Default)]
struct Acc {
    names: Option<Vec<String>>,
    width: usize,
    sim_time_ns: Vec<i64>,
    tick: Vec<i64>,
    /// The blocks' values, row-major, `width` per row.
    blocks: Vec<Box<[f64]>>,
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
        let acc = self.acc(entity);
        acc.width = rows.width;
        acc.sim_time_ns.extend_from_slice(rows.sim_time_ns);
        acc.tick.extend_from_slice(rows.tick);
        acc.blocks.push(rows.values.into());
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
/// file order — and splits them into columns.
fn finish_entity(mut acc: Acc) -> EntityTrace {
    let width = acc.width;
    let rows = acc.sim_time_ns.len();
    let key = |i: usize| (acc.sim_time_ns[i], acc.tick[i]);
    let order: Option<Vec<usize>> = (!(1..rows).all(|i| key(i - 1) <= key(i))).then(|| {
        let mut order: Vec<usize> = (0..rows).collect();
        order.sort_by_key(|&i| key(i));
        order
    });
    let mut series_names = acc.names.take().unwrap_or_default();
    // Unnamed (or short-named) columns get their index as name.
    for c in series_names.len()..width {
        series_names.push(c.to_string());
    }
    // One column per name, always: an entity whose names were written but
    // none of its rows (a file cut early) has empty columns, and names
    // without a value (a malformed file) read as NaN.
    let mut values = Vec::with_capacity(series_names.len());
    for c in 0..series_names.len() {
        let mut column = Vec::with_capacity(rows);
        if c < width {
            for block in &acc.blocks {
                column.extend(block.iter().skip(c).step_by(width));
            }
        } else {
            column.resize(rows, f64::NAN);
        }
        if let Some(order) = &order {
            column = order.iter().map(|&i| column[i]).collect();
        }
        values.push(column);
        // The last series out of the blocks: they are no longer needed.
        if c + 1 == width {
            acc.blocks = Vec::new();
        }
    }
    let (sim_time_ns, tick) = match &order {
        Some(order) => (
            order.iter().map(|&i| acc.sim_time_ns[i]).collect(),
            order.iter().map(|&i| acc.tick[i]).collect(),
        ),
        None => {
            acc.sim_time_ns.shrink_to_fit();
            acc.tick.shrink_to_fit();
            (acc.sim_time_ns, acc.tick)
        }
    };
    EntityTrace {
        series_names,
        sim_time_ns,
        tick,
        values,
    }
}
