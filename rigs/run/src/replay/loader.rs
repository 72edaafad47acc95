//! Reading a recording for replay: the recorded messages of a `trace.rrd`
//! with their bus bookkeeping (seq, stamps, the consumption map).

use hil_core::msg::HasHeader;

use crate::trace::RunTrace;

/// Sets the bus bookkeeping of `group` (seq, stamps, the consumption map)
/// on `msgs` (already read from the signal groups, on the same rows),
/// straight from the bookkeeping entity's columns. `Ok(false)` when the
/// recording has no bookkeeping (older runs).
fn merge_bus<T: HasHeader>(
    t: &viewer::rrd::Trace,
    group: &'static hil_core::signals::Group<T>,
    msgs: &mut Vec<T>,
) -> anyhow::Result<bool> {
    let Some(e) = t.entity(group.entity) else {
        return Ok(false);
    };
    let mut columns = Vec::with_capacity(group.signals.len());
    for s in group.signals {
        let (_, v) = e.series(s.series).ok_or_else(|| {
            anyhow::anyhow!(
                "{}: {}: series {} missing",
                t.path.display(),
                group.entity,
                s.series
            )
        })?;
        columns.push((s.set, v));
    }
    // A writer stopped mid-run flushed the bookkeeping and the signals of
    // the same message separately: the message ends where the shorter of
    // the two ends (and where a bookkeeping column ends).
    let rows = columns
        .iter()
        .map(|(_, v)| v.len())
        .fold(e.len(), usize::min);
    if !t.finished {
        msgs.truncate(rows.min(msgs.len()));
    }
    let n = msgs.len();
    let whole = if t.finished {
        e.len() == n && rows == n
    } else {
        rows >= n
    };
    anyhow::ensure!(
        whole
            && e.tick[..n]
                .iter()
                .zip(msgs.iter())
                .all(|(&tick, m)| tick as u64 == m.header().tick),
        "{}: {}: {} rows, not on the rows of its signals ({})",
        t.path.display(),
        group.entity,
        e.len(),
        n
    );
    for (set, v) in columns {
        for (m, &x) in msgs.iter_mut().zip(v) {
            set(m, x);
        }
    }
    Ok(true)
}

/// The recorded messages of a `trace.rrd`, with their bus bookkeeping.
/// `Ok((trace, false))` when the recording predates the bookkeeping.
pub fn load_recording(t: &viewer::rrd::Trace) -> anyhow::Result<(RunTrace, bool)> {
    let mut rec = crate::trace::trace_from_loaded(t)?;
    let all = add_bookkeeping(t, &mut rec)?;
    Ok((rec, all))
}

/// Sets the bus bookkeeping of `t` on its messages `rec` (as
/// [`crate::trace::trace_from_loaded`] read them); `Ok(false)` when the
/// recording predates it.
pub fn add_bookkeeping(t: &viewer::rrd::Trace, rec: &mut RunTrace) -> anyhow::Result<bool> {
    use hil_core::signals;
    let mut all = true;
    all &= merge_bus(t, &signals::PLANT_BUS, &mut rec.plant)?;
    all &= merge_bus(t, &signals::SENSORS_BUS, &mut rec.sensors)?;
    all &= merge_bus(t, &signals::ACTUATOR_BUS, &mut rec.actuator)?;
    // The plant publishes its state and its sensors every tick; a file cut
    // mid-write may hold fewer of the latter: the run's record ends there.
    if !t.finished && rec.sensors.len() < rec.plant.len() {
        let written = rec.sensors.len();
        rec.plant.truncate(written);
    }
    // A controller that sent nothing has neither entity.
    if !rec.command.is_empty() {
        all &= merge_bus(t, &signals::COMMAND_BUS, &mut rec.command)?;
    }
    if !rec.controller.is_empty() {
        all &= merge_bus(t, &signals::CONTROLLER_BUS, &mut rec.controller)?;
    }
    Ok(all)
}
