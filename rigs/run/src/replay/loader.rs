//! Reading a recording for replay: the recorded messages of a `trace.rrd`
//! with their bus bookkeeping (seq, stamps, the consumption map).

use hil_core::msg::{HasHeader, Header};

use crate::trace::RunTrace;

/// Copies the bus bookkeeping of `group` (seq, stamps, consumption map) from
/// the recording into `msgs` (already read from the signal groups, on the
/// same rows). `Ok(false)` when the recording has no bookkeeping (older runs).
fn merge_bus<T: Default + HasHeader>(
    t: &viewer::rrd::Trace,
    group: &'static hil_core::signals::Group<T>,
    msgs: &mut Vec<T>,
    copy: fn(&mut T, &T),
) -> anyhow::Result<bool> {
    fn hdr<T: HasHeader>(m: &mut T) -> &mut Header {
        m.header_mut()
    }
    let Some(mut bus) = t.messages(&[group], hdr::<T>)? else {
        return Ok(false);
    };
    if !t.finished {
        // A writer stopped mid-run flushed the bookkeeping and the signals
        // of the same message separately: the message ends where the
        // shorter of the two ends.
        let n = bus.len().min(msgs.len());
        bus.truncate(n);
        msgs.truncate(n);
    }
    anyhow::ensure!(
        bus.len() == msgs.len()
            && bus
                .iter()
                .zip(msgs.iter())
                .all(|(b, m)| b.header().tick == m.header().tick),
        "{}: {}: {} rows, not on the rows of its signals ({})",
        t.path.display(),
        group.entity,
        bus.len(),
        msgs.len()
    );
    for (m, b) in msgs.iter_mut().zip(&bus) {
        let h = *b.header();
        m.header_mut().seq = h.seq;
        m.header_mut().sent_ns = h.sent_ns;
        copy(m, b);
    }
    Ok(true)
}

/// The recorded messages of a `trace.rrd`, with their bus bookkeeping.
/// `Ok((trace, false))` when the recording predates the bookkeeping.
pub fn load_recording(t: &viewer::rrd::Trace) -> anyhow::Result<(RunTrace, bool)> {
    use hil_core::signals;
    let mut rec = crate::trace::trace_from_loaded(t)?;
    let mut all = true;
    all &= merge_bus(t, &signals::PLANT_BUS, &mut rec.plant, |m, b| {
        m.actuator_used = b.actuator_used;
        m.command_used = b.command_used;
    })?;
    all &= merge_bus(t, &signals::SENSORS_BUS, &mut rec.sensors, |_, _| {})?;
    all &= merge_bus(t, &signals::ACTUATOR_BUS, &mut rec.actuator, |m, b| {
        m.sensors_used = b.sensors_used;
        m.command_used = b.command_used;
    })?;
    // The plant publishes its state and its sensors every tick; a file cut
    // mid-write may hold fewer of the latter: the run's record ends there.
    if !t.finished && rec.sensors.len() < rec.plant.len() {
        let written = rec.sensors.len();
        rec.plant.truncate(written);
    }
    // A controller that sent nothing has neither entity.
    if !rec.command.is_empty() {
        all &= merge_bus(t, &signals::COMMAND_BUS, &mut rec.command, |m, b| {
            m.sensors_used = b.sensors_used;
        })?;
    }
    if !rec.controller.is_empty() {
        all &= merge_bus(t, &signals::CONTROLLER_BUS, &mut rec.controller, |_, _| {})?;
    }
    Ok((rec, all))
}
