//! A replayed run written as the logger writes a recorded one (the logger's
//! order: each topic on its own rows, overruns marked).

use crate::trace::RunTrace;

/// Write a replayed trace as the logger writes a recorded one (with the
/// figure copies if the run had them, `[trace] figure_copies`).
pub fn write_trace(
    trace: &RunTrace,
    path: &std::path::Path,
    recording_id: &str,
    name: &str,
    figure_copies: bool,
) -> anyhow::Result<u64> {
    let mut w = viewer::trace::TraceWriter::with_options(
        path,
        recording_id,
        viewer::trace::TraceOptions {
            recording_name: Some(name.to_string()),
            footer: trace.footer(),
            figure_copies,
            ..Default::default()
        },
    )?;
    let m = trace.messages();
    for msg in m {
        w.message(&msg)?;
    }
    Ok(w.finish()?.plant)
}
