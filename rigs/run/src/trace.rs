//! A run's signals in memory ([`RunTrace`]) and in its `trace.rrd`: writing
//! an in-process run, reading any run back through the signal schema.

use std::path::Path;

use hil_core::per_topic::{PerTopic, Samples, TopicPayload, WithSlot};
use hil_core::system::Message;

/// Everything one run produced, one entry per sample: each topic's
/// samples ([`PerTopic`] of [`Samples`]; `trace.plant`, `trace.command`, …).
#[derive(Debug, Clone, Default)]
pub struct RunTrace(pub PerTopic<Samples>);

impl std::ops::Deref for RunTrace {
    type Target = PerTopic<Samples>;
    fn deref(&self) -> &Self::Target {
        &self.0
    }
}

impl std::ops::DerefMut for RunTrace {
    fn deref_mut(&mut self) -> &mut Self::Target {
        &mut self.0
    }
}

impl RunTrace {
    /// Whether a file of this run gets Rerun's footer: as the logger
    /// decides for a run this long ([`viewer::trace::footer_for`]), so every
    /// writer of a run (in process, replay) writes the same kind of file.
    pub fn footer(&self) -> bool {
        let simulated_s = self
            .plant
            .last()
            .map_or(0.0, |p| p.header.sim_time_ns as f64 * 1e-9);
        viewer::trace::footer_for(simulated_s)
    }

    /// Append `msg` to its topic's samples.
    pub fn push(&mut self, mut msg: Message) {
        /// Appends the message to its topic's samples.
        struct Append;
        impl WithSlot<Samples> for Append {
            type Out = ();
            fn apply<T: TopicPayload>(self, samples: &mut Vec<T>, m: &mut T) {
                samples.push(*m);
            }
        }
        self.0.with_message(&mut msg, Append);
    }

    /// Every message, topic by topic (the order the logger writes a batch
    /// in: plant state, sensors, actuator, command, controller).
    pub fn messages(&self) -> impl Iterator<Item = Message> + '_ {
        fn each<T: TopicPayload>(v: &[T]) -> impl Iterator<Item = Message> + '_ {
            v.iter().map(|m| m.into_message())
        }
        each(&self.plant)
            .chain(each(&self.sensors))
            .chain(each(&self.actuator))
            .chain(each(&self.command))
            .chain(each(&self.controller))
    }
}

/// Write the in-memory trace of an inprocess run to `.rrd`, named `name`
/// in the viewer ([`viewer::trace::recording_name`]), and, with `live` (a
/// gRPC URL), stream it to that Rerun viewer too: the plant rows written and
/// what the viewer got. `figure_copies`: `[trace] figure_copies`.
pub fn write_rrd(
    trace: &RunTrace,
    path: &Path,
    recording_id: &str,
    name: &str,
    live: Option<&str>,
    figure_copies: bool,
) -> anyhow::Result<(u64, Option<viewer::live::LiveStats>)> {
    let name = name.to_owned();
    let mut w = viewer::trace::TraceWriter::with_options(
        path,
        recording_id,
        viewer::trace::TraceOptions {
            recording_name: Some(name),
            live: live.map(str::to_owned),
            footer: trace.footer(),
            figure_copies,
            ..Default::default()
        },
    )?;
    let live = w.take_live();
    let (mut c, mut m) = (0, 0);
    for (k, p) in trace.plant.iter().enumerate() {
        w.message(&Message::PlantState(*p))?;
        w.message(&Message::Sensors(trace.sensors[k]))?;
        w.message(&Message::ActuatorState(trace.actuator[k]))?;
        while c < trace.controller.len() && trace.controller[c].header.tick <= p.header.tick {
            w.message(&Message::ControllerState(trace.controller[c]))?;
            c += 1;
        }
        // Commands include the hold commands sent before the first sample.
        while m < trace.command.len() && trace.command[m].header.tick <= p.header.tick {
            w.message(&Message::Command(trace.command[m]))?;
            m += 1;
        }
    }
    let samples = w.finish()?.plant;
    Ok((
        samples,
        live.map(|h| h.finish(viewer::live::FINISH_TIMEOUT)),
    ))
}

/// Rebuild the in-memory trace from a recording (for CSV/plots of IPC runs).
pub fn trace_from_rrd(path: &Path) -> anyhow::Result<RunTrace> {
    trace_from_loaded(&viewer::rrd::read_trace(path)?)
}

/// Rebuild the in-memory trace from a loaded recording, through the signal
/// schema ([`hil_core::signals`]): each entity on its own rows (the ECU's
/// `/command` has rows of its own: hold commands precede the first
/// `/controller` sample, and an external ECU may send no `/controller` at
/// all); a missing series is an error, never 0.
pub fn trace_from_loaded(t: &viewer::rrd::Trace) -> anyhow::Result<RunTrace> {
    use hil_core::signals;
    let need = |what: &str| anyhow::anyhow!("{}: no {what} data", t.path.display());
    let plant_entities: Vec<&str> = signals::PLANT.iter().map(|g| g.entity).collect();
    let controller = t.messages(&[&signals::CONTROLLER], |m| &mut m.header)?;
    let commands = t.messages(&[&signals::COMMAND], |m| &mut m.header)?;
    // An ECU that sent nothing (killed at once) leaves neither entity; an
    // external ECU need not publish its internals (`controller/state`), so
    // commands alone are a whole recording (the metrics that need the ECU's
    // state are then null and say so). State without commands is damaged.
    if let (Some(_), None) = (&controller, &commands) {
        return Err(need(signals::COMMAND.entity));
    }
    Ok(RunTrace(PerTopic {
        plant: t
            .messages(&signals::PLANT, |m| &mut m.header)?
            .ok_or_else(|| need(&plant_entities.join(", ")))?,
        sensors: t
            .messages(&[&signals::SENSORS], |m| &mut m.header)?
            .ok_or_else(|| need("/sensors"))?,
        actuator: t
            .messages(&[&signals::ACTUATOR], |m| &mut m.header)?
            .ok_or_else(|| need("/actuator"))?,
        command: commands.unwrap_or_default(),
        controller: controller.unwrap_or_default(),
    }))
}
