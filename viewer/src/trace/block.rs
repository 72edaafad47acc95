//! Column buffers of one entity ([`Block`]), allocated once, sent as one
//! chunk per `send_columns` call; and the per-process timelines a block's
//! rows carry.

use super::*;

/// The per-process timelines of a block: `(cycle, clock)` names.
pub(super) type Own = Option<(&'static str, &'static str)>;
pub(super) const fn own(p: TaskId) -> Own {
    Some((timeline::cycle(p), timeline::clock(p)))
}
pub(super) const PLANT_OWN: Own = own(TaskId::Plant);
pub(super) const ACTUATOR_OWN: Own = own(TaskId::Actuator);
pub(super) const CONTROLLER_OWN: Own = own(TaskId::Controller);

/// How the series of a block are drawn by default.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(super) enum Style {
    Lines,
    Points,
}

/// Column buffers of one entity, allocated once for `capacity` rows.
pub(super) struct Block {
    pub(super) entity: EntityPath,
    pub(super) names: Vec<String>,
    /// Explicit series colours (the paper figures' copies), else Rerun's.
    pub(super) colors: Option<Vec<Color>>,
    pub(super) style: Style,
    pub(super) capacity: usize,
    pub(super) sim_time_ns: Vec<i64>,
    pub(super) tick: Vec<i64>,
    /// The sender's own timelines (see the module docs), if any.
    pub(super) own: Own,
    pub(super) cycle: Vec<i64>,
    pub(super) sent_ns: Vec<u64>,
    /// Row-major: `names.len()` values per row.
    pub(super) values: Vec<f64>,
    /// Static names logged yet? (Done on the first row, so groups that never
    /// get data do not appear in the file.)
    pub(super) names_logged: bool,
}

impl Block {
    pub(super) fn new<S: Into<String>>(
        entity: impl Into<EntityPath>,
        names: Vec<S>,
        style: Style,
        capacity: usize,
    ) -> Self {
        let names: Vec<String> = names.into_iter().map(Into::into).collect();
        let width = names.len();
        Self {
            entity: entity.into(),
            names,
            colors: None,
            style,
            capacity,
            sim_time_ns: Vec::with_capacity(capacity),
            tick: Vec::with_capacity(capacity),
            own: None,
            cycle: Vec::new(),
            sent_ns: Vec::new(),
            values: Vec::with_capacity(capacity * width),
            names_logged: false,
        }
    }

    /// This block's rows also go on the sender's own timelines.
    pub(super) fn owned_by(mut self, own: Own) -> Self {
        self.own = own;
        self.cycle = Vec::with_capacity(self.capacity);
        self.sent_ns = Vec::with_capacity(self.capacity);
        self
    }

    pub(super) fn push(
        &mut self,
        rec: &RecordingStream,
        header: &Header,
        row: &[f64],
        origin_ns: Option<u64>,
    ) -> Result<(), TraceError> {
        self.push_cycle(rec, header, i64::from(header.seq), row, origin_ns)
    }

    pub(super) fn push_cycle(
        &mut self,
        rec: &RecordingStream,
        header: &Header,
        cycle: i64,
        row: &[f64],
        origin_ns: Option<u64>,
    ) -> Result<(), TraceError> {
        if self.own.is_some() {
            self.cycle.push(cycle);
            self.sent_ns.push(header.sent_ns);
        }
        self.push_at(rec, header.tick, header.sim_time_ns, row, origin_ns)
    }

    /// Appends the signals of `msg` as laid out by `group`.
    pub(super) fn push_msg<T>(
        &mut self,
        rec: &RecordingStream,
        group: &Group<T>,
        header: &Header,
        msg: &T,
        origin_ns: Option<u64>,
    ) -> Result<(), TraceError> {
        let mut row = [0.0; MAX_SIGNALS];
        let cells = group.fill(msg, &mut row);
        self.push(rec, header, cells, origin_ns)
    }

    pub(super) fn push_at(
        &mut self,
        rec: &RecordingStream,
        tick: u64,
        sim_time_ns: u64,
        row: &[f64],
        origin_ns: Option<u64>,
    ) -> Result<(), TraceError> {
        debug_assert_eq!(row.len(), self.names.len(), "row width of {}", self.entity);
        if !self.names_logged {
            self.log_names(rec)?;
        }
        // Timelines are i64; u64 values beyond i64::MAX (292 years) cannot occur.
        self.sim_time_ns
            .push(i64::try_from(sim_time_ns).unwrap_or(i64::MAX));
        self.tick.push(i64::try_from(tick).unwrap_or(i64::MAX));
        self.values.extend_from_slice(row);
        if self.sim_time_ns.len() >= self.capacity {
            self.send(rec, origin_ns)?;
        }
        Ok(())
    }

    pub(super) fn log_names(&mut self, rec: &RecordingStream) -> Result<(), TraceError> {
        match self.style {
            Style::Lines => {
                let mut lines = SeriesLines::new().with_names(self.names.iter().cloned());
                if let Some(c) = &self.colors {
                    lines = lines.with_colors(c.iter().copied());
                }
                rec.log_static(self.entity.clone(), &lines)
            }
            Style::Points => rec.log_static(
                self.entity.clone(),
                &rerun::SeriesPoints::new()
                    .with_names(self.names.iter().cloned())
                    .with_markers([rerun::components::MarkerShape::Cross]),
            ),
        }
        .map_err(|e| TraceError::Log {
            what: "series names",
            entity: self.entity.to_string(),
            reason: e.to_string(),
        })?;
        self.names_logged = true;
        Ok(())
    }

    /// Sends the buffered rows as one chunk and empties the buffers (keeping
    /// their allocation).
    /// `origin_ns`: the common start, for the `<process>_clock` timeline.
    pub(super) fn send(
        &mut self,
        rec: &RecordingStream,
        origin_ns: Option<u64>,
    ) -> Result<(), TraceError> {
        let rows = self.sim_time_ns.len();
        if rows == 0 {
            return Ok(());
        }
        let width = self.names.len();
        let columns = Scalars::new(self.values.iter().copied())
            .columns(std::iter::repeat_n(width, rows))
            .map_err(|e| TraceError::Log {
                what: "serialising a block",
                entity: self.entity.to_string(),
                reason: e.to_string(),
            })?;
        let mut timelines = vec![
            rerun::TimeColumn::new_duration_nanos(SIM_TIME, self.sim_time_ns.iter().copied()),
            rerun::TimeColumn::new_sequence(TICK, self.tick.iter().copied()),
        ];
        if let Some((cycle, clock)) = self.own {
            timelines.push(rerun::TimeColumn::new_sequence(
                cycle,
                self.cycle.iter().copied(),
            ));
            // Only stamped rows after the start are on the clock (a row
            // before it would land at a meaningless negative time).
            if let Some(o) = origin_ns.filter(|&o| self.sent_ns.iter().all(|&t| t >= o && t > 0)) {
                timelines.push(rerun::TimeColumn::new_duration_nanos(
                    clock,
                    self.sent_ns
                        .iter()
                        .map(|&t| i64::try_from(t - o).unwrap_or(i64::MAX)),
                ));
            }
        }
        rec.send_columns(self.entity.clone(), timelines, columns)
            .map_err(|e| TraceError::Log {
                what: "sending a block",
                entity: self.entity.to_string(),
                reason: e.to_string(),
            })?;
        self.sim_time_ns.clear();
        self.tick.clear();
        self.cycle.clear();
        self.sent_ns.clear();
        self.values.clear();
        Ok(())
    }
}
