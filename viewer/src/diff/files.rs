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
use hil_core::signals::is_message_entity;

use crate::rrd::{read_trace, scan_windows_keeping, Trace, Windowed};

/// Rows (all windowed entities together) a window holds.
const WINDOW_ROWS: usize = 100_000;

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
        // Take the next window of the file behind in simulated time: the
        // files advance together (their windows need not cover the same
        // spans: the writers cut their blocks differently).
        let (mut a_at, mut b_at) = (Some(i64::MIN), Some(i64::MIN));
        while a_at.is_some() || b_at.is_some() {
            let take_a = match (a_at, b_at) {
                (Some(a), Some(b)) => a <= b,
                (a, _) => a.is_some(),
            };
            let (rx, at, side) = if take_a {
                (&rxa, &mut a_at, Side::A)
            } else {
                (&rxb, &mut b_at, Side::B)
            };
            match rx.recv() {
                Ok(w) => {
                    let end = reached(&w);
                    *at = Some(at.unwrap_or(i64::MIN).max(end));
                    feed(&mut joins, side, &w);
                }
                Err(_) => *at = None,
            }
        }
        (
            ha.join().expect("scan thread"),
            hb.join().expect("scan thread"),
        )
    });
    let (wa, wb) = (ra?, rb?);
    if wa.out_of_order || wb.out_of_order {
        return Ok(super::diff(
            &read_trace(a)?,
            &read_trace(b)?,
            rel_tol,
            abs_tol,
        ));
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

fn scan_scoped(
    path: &Path,
    tx: mpsc::SyncSender<Trace>,
    window_rows: usize,
) -> Result<Windowed, ReadError> {
    scan_windows_keeping(
        path,
        &is_message_entity,
        &|e| !is_message_entity(e),
        window_rows,
        &mut |w| {
            // A closed receiver (the other side failed) just ends the join.
            _ = tx.send(w.clone());
        },
    )
}

/// The latest `sim_time` of a window's rows.
fn reached(w: &Trace) -> i64 {
    w.entities
        .values()
        .filter_map(|e| e.sim_time_ns.last().copied())
        .max()
        .unwrap_or(i64::MIN)
}

fn feed(joins: &mut Joins, side: Side, w: &Trace) {
    for (path, e) in &w.entities {
        joins.feed(path, side, e);
    }
}
