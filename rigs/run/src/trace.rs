//! A run's signals in memory ([`RunTrace`]) and in its `trace.rrd`: writing
//! an in-process run, reading any run back through the signal schema.

use std::path::Path;

use hil_core::msg::{ActuatorState, ClutchCommand, ControllerState, PlantState, Sensors};

/// Everything one run produced, one entry per sample.
#[derive(Debug, Clone, Default)]
pub struct RunTrace {
    pub sensors: Vec<Sensors>,
    pub plant: Vec<PlantState>,
    pub actuator: Vec<ActuatorState>,
    pub controller: Vec<ControllerState>,
    pub commands: Vec<ClutchCommand>,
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
    pub fn push(&mut self, msg: hil_core::system::Message) {
        use hil_core::system::Message;
        match msg {
            Message::Sensors(m) => self.sensors.push(m),
            Message::PlantState(m) => self.plant.push(m),
            Message::ActuatorState(m) => self.actuator.push(m),
            Message::Command(m) => self.commands.push(m),
            Message::ControllerState(m) => self.controller.push(m),
        }
    }

    /// Every message, topic by topic (the order the logger writes a batch
    /// in: plant state, sensors, actuator, command, controller).
    pub fn messages(&self) -> impl Iterator<Item = hil_core::system::Message> + '_ {
        use hil_core::system::Message;
        self.plant
            .iter()
            .map(|m| Message::PlantState(*m))
            .chain(self.sensors.iter().map(|m| Message::Sensors(*m)))
            .chain(self.actuator.iter().map(|m| Message::ActuatorState(*m)))
            .chain(self.commands.iter().map(|m| Message::Command(*m)))
            .chain(self.controller.iter().map(|m| Message::ControllerState(*m)))
    }
}

/// Write the in-memory trace of an inprocess run to `.rrd`, named `name`
/// in the viewer ([`viewer::trace::recording_name`]), and, with `live` (a
/// gRPC URL), stream it to that Rerun viewer too: the plant rows written and
/// what the viewer got.
pub fn write_rrd(
    trace: &RunTrace,
    path: &Path,
    recording_id: &str,
    name: &str,
    live: Option<&str>,
) -> anyhow::Result<(u64, Option<viewer::live::LiveStats>)> {
    let name = name.to_owned();
    let mut w = viewer::trace::TraceWriter::with_options(
        path,
        recording_id,
        viewer::trace::TraceOptions {
            recording_name: Some(name),
            live: live.map(str::to_owned),
            footer: trace.footer(),
            ..Default::default()
        },
    )?;
    let live = w.take_live();
    use hil_core::system::Message;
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
        while m < trace.commands.len() && trace.commands[m].header.tick <= p.header.tick {
            w.message(&Message::Command(trace.commands[m]))?;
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
    Ok(RunTrace {
        plant: t
            .messages(&signals::PLANT, |m| &mut m.header)?
            .ok_or_else(|| need(&plant_entities.join(", ")))?,
        sensors: t
            .messages(&[&signals::SENSORS], |m| &mut m.header)?
            .ok_or_else(|| need("/sensors"))?,
        actuator: t
            .messages(&[&signals::ACTUATOR], |m| &mut m.header)?
            .ok_or_else(|| need("/actuator"))?,
        controller: controller.unwrap_or_default(),
        commands: commands.unwrap_or_default(),
    })
}
