//! Where the MDF 4 export's records come from, behind one trait: the
//! decoded trace ([`Decoded`], a recording already in memory) or the
//! recording spooled to disk in one streaming pass
//! ([`super::mdf4_spool::Spool`], memory bounded however long the run).
//! Either gives each channel group's records in the same order with the
//! same values; the writer does not know which it has.

use std::path::Path;

use hil_core::signals;

use super::mdf4::ChannelGroupSpec;

/// A recording as the export reads it.
pub trait Source {
    /// The recording's file (for messages and the file history).
    fn path(&self) -> &Path;
    /// The recording has this entity (its names or rows).
    fn has_entity(&self, entity: &str) -> bool;
    /// The plant's first `sent [ns]` stamp, the origin of the processes'
    /// clock channels; `None` where the recording has no stamps.
    fn clock_origin_ns(&mut self) -> anyhow::Result<Option<f64>>;
    /// Group `g`'s records, or `None` when it has no rows.
    fn rows<'a>(
        &'a mut self,
        g: &ChannelGroupSpec,
        origin_ns: Option<f64>,
    ) -> anyhow::Result<Option<Box<dyn GroupRows + 'a>>>;
}

/// One channel group's records, in time order.
pub trait GroupRows {
    /// The records carry the sending process's clock after `sim_time`.
    fn has_clock(&self) -> bool;
    /// The next record into `record`: `sim_time` [s], the clock [s] when
    /// [`has_clock`](Self::has_clock), then one value per channel. False
    /// after the last.
    fn next(&mut self, record: &mut Vec<f64>) -> anyhow::Result<bool>;
}

/// The entity whose first `sent [ns]` is the clocks' origin.
pub const ORIGIN_ENTITY: &str = signals::PLANT_BUS.entity;
/// The series of a bookkeeping entity that is its process's clock.
pub const CLOCK_SERIES: &str = "sent [ns]";

/// A recording read whole ([`viewer::rrd::read_trace`]).
pub struct Decoded<'t>(pub &'t viewer::rrd::Trace);

impl Source for Decoded<'_> {
    fn path(&self) -> &Path {
        &self.0.path
    }

    fn has_entity(&self, entity: &str) -> bool {
        self.0.entity(entity).is_some()
    }

    fn clock_origin_ns(&mut self) -> anyhow::Result<Option<f64>> {
        Ok(self
            .0
            .series(ORIGIN_ENTITY, CLOCK_SERIES)
            .and_then(|(_, v)| v.first().copied())
            .filter(|&x| x > 0.0))
    }

    fn rows<'a>(
        &'a mut self,
        g: &ChannelGroupSpec,
        origin_ns: Option<f64>,
    ) -> anyhow::Result<Option<Box<dyn GroupRows + 'a>>> {
        Ok(decoded_rows(self.0, g, origin_ns)?.map(|r| Box::new(r) as Box<dyn GroupRows>))
    }
}

/// A group's rows in the decoded trace: its channels' columns, cut to the
/// shortest, and the clock when every one of those rows is stamped.
struct DecodedRows<'t> {
    times: &'t [i64],
    clock: Option<(&'t [f64], f64)>,
    columns: Vec<&'t [f64]>,
    k: usize,
}

impl GroupRows for DecodedRows<'_> {
    fn has_clock(&self) -> bool {
        self.clock.is_some()
    }

    fn next(&mut self, record: &mut Vec<f64>) -> anyhow::Result<bool> {
        let k = self.k;
        if k >= self.times.len() {
            return Ok(false);
        }
        record.clear();
        record.push(self.times[k] as f64 * 1e-9);
        if let Some((clock, origin)) = self.clock {
            record.push((clock[k] - origin) * 1e-9);
        }
        record.extend(self.columns.iter().map(|c| c[k]));
        self.k += 1;
        Ok(true)
    }
}

fn decoded_rows<'t>(
    t: &'t viewer::rrd::Trace,
    g: &ChannelGroupSpec,
    origin_ns: Option<f64>,
) -> anyhow::Result<Option<DecodedRows<'t>>> {
    let mut series = Vec::new();
    for c in &g.channels {
        let Some(s) = t.series(&c.entity, c.series) else {
            anyhow::bail!(
                "{}: {} \"{}\" is not in the recording",
                t.path.display(),
                c.entity,
                c.series
            );
        };
        series.push(s);
    }
    // A file cut mid-write may hold one entity's last block and not the next.
    let Some(n) = series.iter().map(|(ts, _)| ts.len()).min() else {
        return Ok(None);
    };
    let times = &series[0].0[..n];
    for (c, (ts, _)) in g.channels.iter().zip(&series) {
        if ts[..n] != *times {
            anyhow::bail!(
                "{}: {} is not sampled like the rest of group {}",
                t.path.display(),
                c.entity,
                g.name
            );
        }
    }
    let clock = match (g.clock_entity, origin_ns) {
        (Some(e), Some(origin)) => t
            .series(e, CLOCK_SERIES)
            .filter(|(_, v)| v.len() >= n && v[..n].iter().all(|&x| x > 0.0))
            .map(|(_, v)| (&v[..n], origin)),
        _ => None,
    };
    Ok(Some(DecodedRows {
        times,
        clock,
        columns: series.iter().map(|(_, vs)| &vs[..n]).collect(),
        k: 0,
    }))
}
