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
    let mut w = viewer::trace::TraceWriter::with_options(
        path,
        recording_id,
        viewer::trace::TraceOptions {
            recording_name: Some(name.to_string()),
            footer: trace.footer(),
            ..Default::default()
        },
    )?;
    let m = trace.messages();
    for msg in m {
        w.message(&msg)?;
    }
    Ok(w.finish()?.plant)
}
