//! [`super::diff`] of two `.rrd` files without holding either: each file is
//! read in windows of simulated time on its own thread
//! ([`crate::rrd::scan_windows_keeping`]) and the windows are joined as they
//! come, so memory holds a few windows of each (the files' windows are cut
//! at about the same instants: the same run's rows). The entities too
//! sparse to cut windows at (timing reports, markers) are kept whole, as
//! they are small. A file whose rows are not in time order (never written
//! by the rig) cannot be windowed: both are then read whole.

use std::path::Path;
use std::sync::mpsc;

use super::{DiffReport, Joins, Side};
use crate::error::ReadError;
use crate::rrd::{read_trace, scan_windows_keeping, Trace, Windowed};

/// Rows (all windowed entities together) a window holds.
const WINDOW_ROWS: usize = 100_000;

/// The entities read in windows: the messages' signal groups and their bus
/// bookkeeping, a row per message.
fn windowed(entity: &str) -> bool {
    use hil_core::signals;
    signals::fixed_groups()
        .iter()
        .chain(signals::bus_groups().iter())
        .any(|g| g.entity() == entity)
}

/// [`super::diff`] of the files at `a` and `b`, in bounded memory.
pub fn diff_files(a: &Path, b: &Path, rel_tol: f64, abs_tol: f64) -> Result<DiffReport, ReadError> {
    diff_files_windowed(a, b, rel_tol, abs_tol, WINDOW_ROWS)
}

/// [`diff_files`] with windows of about `window_rows` rows (the tests cut
/// small files into many).
pub fn diff_files_windowed(
    a: &Path,
    b: &Path,
    rel_tol: f64,
    abs_tol: f64,
    window_rows: usize,
) -> Result<DiffReport, ReadError> {
    let mut joins = Joins::new(rel_tol, abs_tol);
    let (ra, rb) = std::thread::scope(|s| {
        let (ta, rxa) = mpsc::sync_channel::<Trace>(1);
        let (tb, rxb) = mpsc::sync_channel::<Trace>(1);
        let ha = s.spawn(move || scan_scoped(a, ta, window_rows));
        let hb = s.spawn(move || scan_scoped(b, tb, window_rows));
        // Take a window of each in turn: the files advance together.
        let (mut a_open, mut b_open) = (true, true);
        while a_open || b_open {
            if a_open {
                match rxa.recv() {
                    Ok(w) => feed(&mut joins, Side::A, &w),
                    Err(_) => a_open = false,
                }
            }
            if b_open {
                match rxb.recv() {
                    Ok(w) => feed(&mut joins, Side::B, &w),
                    Err(_) => b_open = false,
                }
            }
        }
        (
            ha.join().expect("scan thread"),
            hb.join().expect("scan thread"),
        )
    });
    let (wa, wb) = (ra?, rb?);
    if wa.out_of_order || wb.out_of_order {
        return Ok(super::diff(&read_trace(a)?, &read_trace(b)?, rel_tol, abs_tol));
    }
    // The entities kept whole, after the windows: each is fed whole.
    for (path, e) in &wa.trace.entities {
        joins.feed(path, Side::A, e);
    }
    for (path, e) in &wb.trace.entities {
        joins.feed(path, Side::B, e);
    }
    Ok(joins.report())
}

fn scan_scoped(path: &Path, tx: mpsc::SyncSender<Trace>, window_rows: usize) -> Result<Windowed, ReadError> {
    scan_windows_keeping(path, &windowed, &|e| !windowed(e), window_rows, &mut |w| {
        // A closed receiver (the other side failed) just ends the join.
        _ = tx.send(w.clone());
    })
}

fn feed(joins: &mut Joins, side: Side, w: &Trace) {
    for (path, e) in &w.entities {
        joins.feed(path, side, e);
    }
}
