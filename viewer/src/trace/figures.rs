//! The paper figures' copies of their series (`/figures/<figure>/<group>`:
//! why, [`crate::blueprint`]) and each figure's extent over time, where its
//! legend can go without covering a curve ([`blueprint::place`]).

use super::*;

/// The copy of one part of a paper figure ([`crate::blueprint`]): some
/// columns of a signal group, at its rows.
pub(super) struct FigurePart {
    /// Entity of the source group, e.g. `/clutch`.
    pub(super) source: &'static str,
    pub(super) columns: Vec<usize>,
    /// Index of its figure in [`blueprint::paper_figures`].
    pub(super) figure: usize,
    pub(super) block: Block,
}

/// Width of an [`Extent`] bin at first [ns], and the most bins it keeps
/// (then it halves its resolution): bounded memory for any run length.
const EXTENT_BIN_NS: i64 = 20_000_000;
const EXTENT_MAX_BINS: usize = 4096;

/// The range of a figure's values over time, in bins: where its legend
/// can go without covering a curve ([`blueprint::place`]).
pub(super) struct Extent {
    bin_ns: i64,
    bins: Vec<(f64, f64)>,
}

impl Extent {
    pub(super) fn new() -> Self {
        Self {
            bin_ns: EXTENT_BIN_NS,
            bins: Vec::new(),
        }
    }

    pub(super) fn add(&mut self, t_ns: i64, v: f64) {
        if !v.is_finite() || t_ns < 0 {
            return;
        }
        while (t_ns / self.bin_ns) as usize >= EXTENT_MAX_BINS && self.bin_ns < i64::MAX / 4 {
            self.bins = self
                .bins
                .chunks(2)
                .map(|c| {
                    c.iter()
                        .fold(EMPTY_BIN, |a, b| (a.0.min(b.0), a.1.max(b.1)))
                })
                .collect();
            self.bin_ns *= 2;
        }
        let i = ((t_ns / self.bin_ns) as usize).min(EXTENT_MAX_BINS - 1);
        if self.bins.len() <= i {
            self.bins.resize(i + 1, EMPTY_BIN);
        }
        let b = &mut self.bins[i];
        *b = (b.0.min(v), b.1.max(v));
    }

    pub(super) fn spans(&self) -> Vec<Span> {
        (0_i64..)
            .zip(&self.bins)
            .filter(|(_, b)| b.0 <= b.1)
            .map(|(i, b)| Span {
                t0_ns: i * self.bin_ns,
                t1_ns: (i + 1) * self.bin_ns,
                lo: b.0,
                hi: b.1,
            })
            .collect()
    }
}

const EMPTY_BIN: (f64, f64) = (f64::INFINITY, f64::NEG_INFINITY);

/// Copies `cells` (a row of the group at `source`) into the figure parts
/// that plot some of its columns.
pub(super) fn copy_to_figures(
    rec: &RecordingStream,
    parts: &mut [FigurePart],
    extents: &mut [Extent],
    source: &str,
    header: &Header,
    cells: &[f64],
) -> Result<(), TraceError> {
    let t = i64::try_from(header.sim_time_ns).unwrap_or(i64::MAX);
    for part in parts.iter_mut().filter(|p| p.source == source) {
        let mut row = [0.0; MAX_SIGNALS];
        for (cell, &c) in row.iter_mut().zip(&part.columns) {
            *cell = cells[c];
            extents[part.figure].add(t, *cell);
        }
        let width = part.columns.len();
        part.block
            .push_at(rec, header.tick, header.sim_time_ns, &row[..width], None)?;
    }
    Ok(())
}

/// Distinct line colours of a figure's series (matplotlib's "tab10").
pub(super) const FIGURE_COLOURS: [(u8, u8, u8); 6] = [
    (31, 119, 180),
    (214, 39, 40),
    (44, 160, 44),
    (255, 127, 14),
    (148, 103, 189),
    (140, 86, 75),
];
