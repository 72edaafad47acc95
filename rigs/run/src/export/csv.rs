//! CSV: one file per rate group, columns from the signal schema.

use std::fs::File;
use std::io::{BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::Context;
use hil_core::msg::HasHeader;
use hil_core::msg::{ActuatorState, ClutchCommand, ControllerState, Header, PlantState, Sensors};
use hil_core::signals::{self, Group, Kind, Signal};

use crate::trace::RunTrace;

/// File name of the 1 kHz group (plant truth + sensors + actuator).
pub const PLANT_CSV: &str = "plant_1khz.csv";
/// File name of the 100 Hz group (controller state + command).
pub const CONTROLLER_CSV: &str = "controller_100hz.csv";

/// The two leading columns of every file.
pub(super) const TIME_COLUMN: &str = "time [s]";
pub(super) const TICK_COLUMN: &str = "tick [-]";

/// One message stream of a rate group: its schema groups ([`signals`]),
/// in column order, and a prefix for its header cells.
pub(super) struct Part<'a, T: 'static> {
    prefix: &'static str,
    groups: &'a [&'static Group<T>],
    items: &'a [T],
}

impl<T> Part<'_, T> {
    fn columns(&self) -> impl Iterator<Item = &'static Signal<T>> + '_ {
        self.groups.iter().flat_map(|g| g.signals.iter())
    }
}

/// A cell: reals in Rust's shortest round-trip form (parsing gives back the
/// exact f64), counts and flags as integers.
pub(super) fn cell(out: &mut dyn Write, s: &Signal<impl Sized>, value: f64) -> std::io::Result<()> {
    match s.kind {
        Kind::Real => write!(out, ",{value}"),
        Kind::Count | Kind::Flag => write!(out, ",{}", value as u64),
    }
}

/// Object-safe view of a [`Part`], so one group can mix message types.
pub(super) trait GroupPart {
    fn len(&self) -> usize;
    fn header_at(&self, i: usize) -> &Header;
    fn write_header(&self, out: &mut dyn Write) -> std::io::Result<()>;
    /// Writes `,cell` per column; empty cells when `i` is `None`.
    fn write_cells(&self, i: Option<usize>, out: &mut dyn Write) -> std::io::Result<()>;
}

impl<T: HasHeader + Copy + 'static> GroupPart for Part<'_, T> {
    fn len(&self) -> usize {
        self.items.len()
    }
    fn header_at(&self, i: usize) -> &Header {
        self.items[i].header()
    }
    fn write_header(&self, out: &mut dyn Write) -> std::io::Result<()> {
        for c in self.columns() {
            write!(out, ",{}{}", self.prefix, c.series)?;
        }
        Ok(())
    }
    fn write_cells(&self, i: Option<usize>, out: &mut dyn Write) -> std::io::Result<()> {
        match i {
            Some(i) => {
                let item = &self.items[i];
                for c in self.columns() {
                    cell(out, c, (c.get)(item))?;
                }
            }
            None => {
                for _ in self.columns() {
                    out.write_all(b",")?;
                }
            }
        }
        Ok(())
    }
}

/// Header cells of a group, in file order (for tests and documentation).
pub(super) fn group_header(parts: &[&dyn GroupPart]) -> String {
    let mut buf = Vec::new();
    write!(buf, "{TIME_COLUMN},{TICK_COLUMN}").unwrap();
    for p in parts {
        p.write_header(&mut buf).unwrap();
    }
    String::from_utf8(buf).unwrap()
}

/// Writes one rate group: rows are the union of the parts' ticks (each part
/// sorted by tick, as recorded); a part without a sample at a tick leaves
/// its cells empty, so every row has the same number of columns.
pub(super) fn write_group(path: &Path, parts: &[&dyn GroupPart]) -> anyhow::Result<()> {
    let mut ticks: Vec<(u64, u64)> = Vec::new();
    for p in parts {
        ticks.extend((0..p.len()).map(|i| {
            let h = p.header_at(i);
            (h.tick, h.sim_time_ns)
        }));
    }
    ticks.sort_unstable_by_key(|&(tick, _)| tick);
    ticks.dedup_by_key(|&mut (tick, _)| tick);

    let file = File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut out = BufWriter::with_capacity(1 << 20, file);
    writeln!(out, "{}", group_header(parts))?;
    let mut cursors = vec![0usize; parts.len()];
    for &(tick, sim_time_ns) in &ticks {
        // Division by an exact power of ten is correctly rounded: 1 ms → "0.001".
        write!(out, "{},{}", sim_time_ns as f64 / 1e9, tick)?;
        for (p, c) in parts.iter().zip(cursors.iter_mut()) {
            while *c < p.len() && p.header_at(*c).tick < tick {
                *c += 1;
            }
            let hit = (*c < p.len() && p.header_at(*c).tick == tick).then_some(*c);
            if hit.is_some() {
                *c += 1;
            }
            p.write_cells(hit, &mut out)?;
        }
        out.write_all(b"\n")?;
    }
    out.flush()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

/// Header row of `plant_1khz.csv`.
pub fn plant_csv_header() -> String {
    let t = RunTrace::default();
    let (p, s, a) = plant_group(&t);
    group_header(&[&p, &s, &a])
}

/// Header row of `controller_100hz.csv`.
pub fn controller_csv_header() -> String {
    let t = RunTrace::default();
    let (c, m) = controller_group(&t);
    group_header(&[&c, &m])
}

pub(super) fn plant_group(
    trace: &RunTrace,
) -> (
    Part<'_, PlantState>,
    Part<'_, Sensors>,
    Part<'_, ActuatorState>,
) {
    (
        Part {
            prefix: "",
            groups: &signals::PLANT,
            items: &trace.plant,
        },
        Part {
            prefix: "sensor_",
            groups: &[&signals::SENSORS],
            items: &trace.sensors,
        },
        Part {
            prefix: "actuator_",
            groups: &[&signals::ACTUATOR],
            items: &trace.actuator,
        },
    )
}

pub(super) fn controller_group(
    trace: &RunTrace,
) -> (Part<'_, ControllerState>, Part<'_, ClutchCommand>) {
    (
        Part {
            prefix: "",
            groups: &[&signals::CONTROLLER],
            items: &trace.controller,
        },
        Part {
            prefix: "cmd_",
            groups: &[&signals::COMMAND],
            items: &trace.command,
        },
    )
}

/// Writes `plant_1khz.csv` and `controller_100hz.csv` into `dir` (created
/// if missing) and returns their paths.
///
/// Each file starts with `time [s],tick [-]`, then one column per field,
/// named `name [unit]` (sensor columns prefixed `sensor_`, actuator columns
/// `actuator_`, command columns `cmd_`). One row per tick present in any of
/// the group's streams.
pub fn write_csv(trace: &RunTrace, dir: &Path) -> anyhow::Result<Vec<PathBuf>> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let plant_path = dir.join(PLANT_CSV);
    let (p, s, a) = plant_group(trace);
    write_group(&plant_path, &[&p, &s, &a])?;
    let ctrl_path = dir.join(CONTROLLER_CSV);
    let (c, m) = controller_group(trace);
    write_group(&ctrl_path, &[&c, &m])?;
    Ok(vec![plant_path, ctrl_path])
}
