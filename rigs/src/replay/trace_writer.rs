//! A replayed run written as the logger writes a recorded one (the logger's
//! order: each topic on its own rows, overruns marked).

use crate::trace::RunTrace;

/// Write a replayed trace as the logger writes a recorded one.
pub fn write_trace(
    trace: &RunTrace,
    path: &std::path::Path,
    recording_id: &str,
    name: &str,
) -> anyhow::Result<u64> {
    use hil_core::msg::ProcessKind;
    let mut w = viewer::trace::TraceWriter::with_options(
        path,
        recording_id,
        viewer::trace::TraceOptions {
            recording_name: Some(name.to_string()),
            ..Default::default()
        },
    )?;
    for p in &trace.plant {
        w.plant_state(p)?;
        if p.overrun == 1 {
            w.mark_overrun(ProcessKind::Plant, p.header.tick, p.header.sim_time_ns)?;
        }
    }
    for s in &trace.sensors {
        w.sensors(s)?;
    }
    for a in &trace.actuator {
        w.actuator(a)?;
        if a.overrun == 1 {
            w.mark_overrun(ProcessKind::Actuator, a.header.tick, a.header.sim_time_ns)?;
        }
    }
    for c in &trace.commands {
        w.command(c)?;
    }
    for c in &trace.controller {
        w.controller(c)?;
        if c.overrun == 1 {
            w.mark_overrun(ProcessKind::Controller, c.header.tick, c.header.sim_time_ns)?;
        }
    }
    Ok(w.finish()?.plant)
}
