//! The recording spooled for the MDF 4 export: one streaming pass over the
//! `.rrd` ([`viewer::rrd::scan()`]) writes each exported entity's rows to a
//! file of its own (tick, sim_time, values, little-endian), in a temporary
//! folder beside the output; each channel group is then written from its
//! entities' files read side by side. Memory holds one block and one record
//! per entity, however long the run (an hour's trace spools ≈ 2 GB to disk,
//! removed afterwards).
//!
//! MDF 4 groups are written one after another (sorted files), but the
//! `.rrd` interleaves every entity second by second: hence the spool.
//!
//! Rows are taken in file order. The trace writer writes each entity in
//! time order; should a recording not be (rows going back in
//! (`sim_time`, `tick`)), [`Spool::in_time_order`] says so and the export
//! reads the decoded trace instead, which sorts.

use std::collections::{BTreeMap, BTreeSet};
use std::fs::File;
use std::io::{BufReader, BufWriter, Read as _, Write as _};
use std::path::{Path, PathBuf};

use super::mdf4::ChannelGroupSpec;
use super::mdf4_rows::{GroupRows, Source, CLOCK_SERIES, ORIGIN_ENTITY};

/// One entity's spool file while scanning, and what is known about it.
struct Spooled {
    names: Option<Vec<String>>,
    width: usize,
    rows: u64,
    file: PathBuf,
    out: Option<BufWriter<File>>,
    last: Option<(i64, i64)>,
    in_order: bool,
}

/// The exported entities of a recording, each in its spool file.
pub struct Spool {
    path: PathBuf,
    dir: tempfile::TempDir,
    wanted: BTreeSet<String>,
    entities: BTreeMap<String, Spooled>,
    /// The first write error (the scan cannot be stopped from the sink).
    error: Option<std::io::Error>,
}

impl viewer::rrd::RowSink for Spool {
    fn wants(&self, entity: &str) -> bool {
        self.wanted.contains(entity)
    }

    fn names(&mut self, entity: &str, names: Vec<String>) {
        if let Some(e) = self.entity(entity) {
            e.names = Some(names);
        }
    }

    fn rows(&mut self, entity: &str, rows: viewer::rrd::Rows<'_>) {
        if self.error.is_some() {
            return;
        }
        let Some(e) = self.entity(entity) else {
            return;
        };
        e.width = rows.width;
        let result = (|| -> std::io::Result<()> {
            if e.out.is_none() {
                e.out = Some(BufWriter::with_capacity(1 << 20, File::create(&e.file)?));
            }
            let out = e.out.as_mut().expect("opened above");
            for i in 0..rows.len() {
                let key = (rows.sim_time_ns[i], rows.tick[i]);
                e.in_order &= e.last.is_none_or(|last| last <= key);
                e.last = Some(key);
                out.write_all(&rows.tick[i].to_le_bytes())?;
                out.write_all(&rows.sim_time_ns[i].to_le_bytes())?;
                for v in rows.row(i) {
                    out.write_all(&v.to_le_bytes())?;
                }
            }
            e.rows += rows.len() as u64;
            Ok(())
        })();
        if let Err(err) = result {
            self.error = Some(err);
        }
    }
}

impl Spool {
    /// Scans `rrd` into a spool beside `out` (the MDF file to write): the
    /// entities of every group of the export's layout and their clocks.
    /// Returns the recording's own fields (no entities) and the spool.
    pub fn scan(rrd: &Path, out: &Path) -> anyhow::Result<(viewer::rrd::Trace, Spool)> {
        let beside = out
            .parent()
            .filter(|d| !d.as_os_str().is_empty())
            .unwrap_or(Path::new("."));
        let layout = super::mdf4::layout(&hil_core::tasks::names().collect::<Vec<_>>());
        let mut spool = Spool::new(rrd, beside, &layout)?;
        let trace = viewer::rrd::scan(rrd, &mut spool).map_err(|e| {
            crate::error::bad(format!("{}: not a readable .rrd: {e}", rrd.display()))
        })?;
        spool.flush()?;
        Ok((trace, spool))
    }

    /// An empty spool in a temporary folder under `beside` for the
    /// entities of `layout`'s groups and their clocks.
    fn new(rrd: &Path, beside: &Path, layout: &[ChannelGroupSpec]) -> anyhow::Result<Spool> {
        let dir = tempfile::Builder::new()
            .prefix(".mdf4-spool-")
            .tempdir_in(beside)
            .map_err(|e| {
                anyhow::anyhow!("{}: cannot make the export's spool: {e}", beside.display())
            })?;
        let mut wanted: BTreeSet<String> = layout
            .iter()
            .flat_map(|g| g.channels.iter().map(|c| c.entity.clone()))
            .collect();
        wanted.extend(
            layout
                .iter()
                .filter_map(|g| g.clock_entity.map(str::to_string)),
        );
        wanted.insert(ORIGIN_ENTITY.to_string());
        Ok(Spool {
            path: rrd.to_path_buf(),
            dir,
            wanted,
            entities: BTreeMap::new(),
            error: None,
        })
    }

    /// Every spool file written out (after the scan).
    fn flush(&mut self) -> anyhow::Result<()> {
        if let Some(err) = self.error.take() {
            anyhow::bail!(
                "{}: writing the export's spool: {err}",
                self.dir.path().display()
            );
        }
        for e in self.entities.values_mut() {
            if let Some(mut w) = e.out.take() {
                w.flush()?;
            }
        }
        Ok(())
    }

    /// Every spooled entity's rows were in (`sim_time`, `tick`) order.
    pub fn in_time_order(&self) -> bool {
        self.entities.values().all(|e| e.in_order)
    }

    fn entity(&mut self, entity: &str) -> Option<&mut Spooled> {
        if !self.wanted.contains(entity) {
            return None;
        }
        if !self.entities.contains_key(entity) {
            let file = self
                .dir
                .path()
                .join(format!("{}.rows", self.entities.len()));
            self.entities.insert(
                entity.to_string(),
                Spooled {
                    names: None,
                    width: 0,
                    rows: 0,
                    file,
                    out: None,
                    last: None,
                    in_order: true,
                },
            );
        }
        self.entities.get_mut(entity)
    }

    /// `entity` and the column of `series` in its rows (a named series
    /// without a value in them, in a malformed file, reads as NaN, as in
    /// the decoded trace).
    fn column(&self, entity: &str, series: &str) -> Option<(&Spooled, usize)> {
        let e = self.entities.get(entity)?;
        let c = viewer::rrd::series_index(e.names.as_deref().unwrap_or(&[]), series)?;
        Some((e, c))
    }

    /// `entity`'s clock column over its first `n` rows, when every one is
    /// stamped (`> 0`).
    fn stamped(&self, entity: &str, n: u64) -> anyhow::Result<Option<usize>> {
        let Some((e, c)) = self.column(entity, CLOCK_SERIES) else {
            return Ok(None);
        };
        if e.rows < n {
            return Ok(None);
        }
        let mut r = RowReader::open(e)?;
        let mut row = vec![0.0; e.width];
        for _ in 0..n {
            r.next(&mut row)?;
            // NaN is not a stamp either.
            if value(&row, c).partial_cmp(&0.0) != Some(std::cmp::Ordering::Greater) {
                return Ok(None);
            }
        }
        Ok(Some(c))
    }
}

impl Source for Spool {
    fn path(&self) -> &Path {
        &self.path
    }

    fn has_entity(&self, entity: &str) -> bool {
        self.entities.contains_key(entity)
    }

    fn clock_origin_ns(&mut self) -> anyhow::Result<Option<f64>> {
        let Some((e, c)) = self.column(ORIGIN_ENTITY, CLOCK_SERIES) else {
            return Ok(None);
        };
        if e.rows == 0 {
            return Ok(None);
        }
        let mut row = vec![0.0; e.width];
        RowReader::open(e)?.next(&mut row)?;
        Ok(Some(value(&row, c)).filter(|&x| x > 0.0))
    }

    fn rows<'a>(
        &'a mut self,
        g: &ChannelGroupSpec,
        origin_ns: Option<f64>,
    ) -> anyhow::Result<Option<Box<dyn GroupRows + 'a>>> {
        let mut members: Vec<&str> = Vec::new();
        let mut channels = Vec::with_capacity(g.channels.len());
        for ch in &g.channels {
            if self.column(&ch.entity, ch.series).is_none() {
                anyhow::bail!(
                    "{}: {} \"{}\" is not in the recording",
                    self.path.display(),
                    ch.entity,
                    ch.series
                );
            }
            let m = match members.iter().position(|&m| m == ch.entity) {
                Some(m) => m,
                None => {
                    members.push(&ch.entity);
                    members.len() - 1
                }
            };
            channels.push((m, self.column(&ch.entity, ch.series).expect("checked").1));
        }
        // A file cut mid-write may hold one entity's last block and not the next.
        let Some(n) = members.iter().map(|m| self.entities[*m].rows).min() else {
            return Ok(None);
        };
        let clock = match (g.clock_entity, origin_ns) {
            (Some(e), Some(origin)) => self.stamped(e, n)?.map(|c| (e, c, origin)),
            _ => None,
        };
        let mut readers = Vec::with_capacity(members.len() + 1);
        for m in &members {
            readers.push(RowReader::open(&self.entities[*m])?);
        }
        let clock = match clock {
            Some((e, c, origin)) => {
                let r = RowReader::open(&self.entities[e])?;
                let row = vec![0.0; r.width];
                Some((r, row, c, origin))
            }
            None => None,
        };
        Ok(Some(Box::new(SpoolRows {
            path: &self.path,
            group: g.name.clone(),
            members: members.iter().map(|m| m.to_string()).collect(),
            rows: readers.iter().map(|r| vec![0.0; r.width]).collect(),
            readers,
            channels,
            clock,
            n,
            k: 0,
        })))
    }
}

/// Column `c` of a spooled row (NaN past its end: a named series without
/// a value).
fn value(row: &[f64], c: usize) -> f64 {
    row.get(c).copied().unwrap_or(f64::NAN)
}

/// One entity's spool file, row by row.
struct RowReader {
    input: Box<dyn std::io::Read>,
    width: usize,
    bytes: Vec<u8>,
}

impl RowReader {
    fn open(e: &Spooled) -> anyhow::Result<RowReader> {
        let input: Box<dyn std::io::Read> = if e.rows == 0 {
            // Names only: no rows were written, none are read.
            Box::new(std::io::empty())
        } else {
            Box::new(BufReader::with_capacity(1 << 20, File::open(&e.file)?))
        };
        Ok(RowReader {
            input,
            width: e.width,
            bytes: vec![0; 8 * (2 + e.width)],
        })
    }

    /// The next row's values into `row`; its (`tick`, `sim_time` [ns]).
    fn next(&mut self, row: &mut [f64]) -> anyhow::Result<(i64, i64)> {
        self.input.read_exact(&mut self.bytes)?;
        let word = |i: usize| {
            let mut b = [0u8; 8];
            b.copy_from_slice(&self.bytes[8 * i..8 * i + 8]);
            b
        };
        for (c, v) in row.iter_mut().enumerate() {
            *v = f64::from_le_bytes(word(2 + c));
        }
        Ok((i64::from_le_bytes(word(0)), i64::from_le_bytes(word(1))))
    }
}

/// A group's records from its entities' spool files.
struct SpoolRows<'a> {
    path: &'a Path,
    group: String,
    members: Vec<String>,
    readers: Vec<RowReader>,
    /// The current row of each member.
    rows: Vec<Vec<f64>>,
    /// Per channel: (member, column).
    channels: Vec<(usize, usize)>,
    /// The clock's reader, its current row, its column and origin [ns].
    clock: Option<(RowReader, Vec<f64>, usize, f64)>,
    n: u64,
    k: u64,
}

impl GroupRows for SpoolRows<'_> {
    fn has_clock(&self) -> bool {
        self.clock.is_some()
    }

    fn next(&mut self, record: &mut Vec<f64>) -> anyhow::Result<bool> {
        if self.k >= self.n {
            return Ok(false);
        }
        let mut time = None;
        for (m, (r, row)) in self.readers.iter_mut().zip(&mut self.rows).enumerate() {
            let (_, t) = r.next(row)?;
            match time {
                None => time = Some(t),
                Some(t0) if t0 != t => anyhow::bail!(
                    "{}: {} is not sampled like the rest of group {}",
                    self.path.display(),
                    self.members[m],
                    self.group
                ),
                Some(_) => {}
            }
        }
        record.clear();
        record.push(time.unwrap_or_default() as f64 * 1e-9);
        if let Some((r, row, c, origin)) = &mut self.clock {
            r.next(row)?;
            record.push((value(row, *c) - *origin) * 1e-9);
        }
        record.extend(self.channels.iter().map(|&(m, c)| value(&self.rows[m], c)));
        self.k += 1;
        Ok(true)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use viewer::rrd::{RowSink as _, Rows};

    fn group() -> ChannelGroupSpec {
        let channel = |entity: &str, series: &'static str| super::super::mdf4::Channel {
            name: format!("{entity}.{series}"),
            entity: entity.into(),
            series,
            unit: "",
            comment: String::new(),
            texts: Vec::new(),
        };
        ChannelGroupSpec {
            name: "g".into(),
            comment: String::new(),
            clock_entity: Some(ORIGIN_ENTITY),
            clock_name: "plant_clock",
            channels: vec![channel("/a", "x"), channel("/b", "z"), channel("/a", "y")],
        }
    }

    fn feed(s: &mut Spool, entity: &str, ticks: &[i64], width: usize, values: &[f64]) {
        let times: Vec<i64> = ticks.iter().map(|t| t * 1_000_000).collect();
        viewer::rrd::RowSink::rows(
            s,
            entity,
            Rows {
                sim_time_ns: &times,
                tick: ticks,
                width,
                values,
            },
        );
    }

    fn records(s: &mut Spool) -> anyhow::Result<Vec<Vec<f64>>> {
        let origin = s.clock_origin_ns()?;
        let mut rows = Source::rows(s, &group(), origin)?.expect("rows");
        let mut out = Vec::new();
        let mut r = Vec::new();
        while rows.next(&mut r)? {
            out.push(r.clone());
        }
        Ok(out)
    }

    #[test]
    fn a_group_is_merged_from_its_entities_blocks_with_its_clock() {
        let dir = tempfile::tempdir().unwrap();
        let mut s = Spool::new(Path::new("t.rrd"), dir.path(), &[group()]).unwrap();
        s.names("/a", vec!["x [m]".into(), "y [-]".into()]);
        s.names("/b", vec!["z".into()]);
        s.names(ORIGIN_ENTITY, vec!["seq [-]".into(), "sent [ns]".into()]);
        feed(&mut s, "/a", &[0, 1], 2, &[1.0, 10.0, 2.0, 20.0]);
        feed(&mut s, "/b", &[0], 1, &[100.0]);
        feed(
            &mut s,
            ORIGIN_ENTITY,
            &[0, 1, 2],
            2,
            &[0.0, 5e9, 1.0, 5.001e9, 2.0, 5.002e9],
        );
        feed(&mut s, "/a", &[2], 2, &[3.0, 30.0]);
        feed(&mut s, "/b", &[1, 2], 1, &[200.0, 300.0]);
        s.flush().unwrap();
        assert!(s.in_time_order());
        assert!(!s.wants("/elsewhere") && s.wants("/a"));
        let rows = records(&mut s).unwrap();
        assert_eq!(rows.len(), 3);
        // sim_time [s], the plant's clock since its first stamp [s], x, z, y.
        assert_eq!(
            rows[1],
            vec![1e-3, (5.001e9 - 5e9) * 1e-9, 2.0, 200.0, 20.0]
        );
        assert_eq!(rows[2][2..], [3.0, 300.0, 30.0]);
    }

    #[test]
    fn rows_off_the_group_are_an_error_and_rows_going_back_are_noticed() {
        let dir = tempfile::tempdir().unwrap();
        let mut s = Spool::new(Path::new("t.rrd"), dir.path(), &[group()]).unwrap();
        s.names("/a", vec!["x".into(), "y".into()]);
        s.names("/b", vec!["z".into()]);
        feed(&mut s, "/a", &[0, 1], 2, &[1.0, 1.0, 2.0, 2.0]);
        feed(&mut s, "/b", &[0, 2], 1, &[1.0, 2.0]);
        s.flush().unwrap();
        assert!(s.in_time_order());
        let err = records(&mut s).unwrap_err().to_string();
        assert!(
            err.contains("/b is not sampled like the rest of group g"),
            "{err}"
        );
        feed(&mut s, "/a", &[0], 2, &[0.0, 0.0]);
        assert!(!s.in_time_order(), "tick 0 after tick 1");
    }
}
