//! What the rig computes from a recording — the trace's summary, the
//! metrics and warnings, the link ages — in one pass over the file that
//! keeps only what it computes from: the metric inputs (about 80 bytes per
//! plant tick) and the link ages ([`crate::links::LinkInputs`]: about 40).
//! The decoded trace and its messages (about 1.4 kB per tick) are only
//! ever held a window at a time
//! ([`viewer::rrd::scan_windows`]). The same code computes them from a
//! whole trace ([`crate::metrics::of_recording`], [`crate::links::from_trace`]);
//! tests hold the two equal.

use std::collections::BTreeMap;
use std::path::Path;

use crate::links::{LinkAges, LinkInputs};
use crate::metrics::{Analysis, Recorded, Signals};
use crate::spec::RunSpec;

/// Rows (all wanted entities together) a window holds: about 7 s of an
/// ordinary run, a few MB.
pub(crate) const WINDOW_ROWS: usize = 100_000;

/// What [`read`] gives.
#[derive(Debug)]
pub struct ReadBack {
    /// The recording's own fields (no entities).
    pub trace: viewer::rrd::Trace,
    pub summary: viewer::rrd::Summary,
    /// The metrics and warnings, or why they could not be computed.
    pub analysis: anyhow::Result<Analysis>,
    /// The link ages: `Ok(None)` for a recording without the consumption
    /// map (before bus ABI 2), `Err` where it could not be read.
    pub links: anyhow::Result<Option<BTreeMap<String, LinkAges>>>,
    /// Where each fail-safe episode of the actuator began.
    pub failsafe_onsets: Vec<FailsafeOnset>,
}

/// The first step of an actuator fail-safe episode.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FailsafeOnset {
    /// The actuator's own simulated time of that step [s].
    pub own_s: f64,
    /// The plant tick the actuator had seen then (the consumption map;
    /// `None` where the recording has none, or before any).
    pub plant_tick_seen: Option<u64>,
}

/// The fail-safe onsets among `actuator` steps, the one before them in
/// fail-safe or not (`was`).
fn onsets(actuator: &[hil_core::msg::ActuatorState], was: &mut bool, out: &mut Vec<FailsafeOnset>) {
    for a in actuator {
        let now = a.failsafe != 0;
        if now && !*was {
            out.push(FailsafeOnset {
                own_s: a.header.sim_time_ns as f64 * 1e-9,
                plant_tick_seen: (a.sensors_used.valid != 0).then_some(a.sensors_used.tick),
            });
        }
        *was = now;
    }
}

/// What the windows have given so far.
struct Gather<'s> {
    spec: &'s RunSpec,
    signals: Option<Signals>,
    shape: Recorded,
    metrics_error: Option<anyhow::Error>,
    links: LinkInputs,
    /// `Some(false)`: a window without the consumption map.
    bookkept: Option<bool>,
    links_error: Option<anyhow::Error>,
    failsafe: Vec<FailsafeOnset>,
    in_failsafe: bool,
}

impl Gather<'_> {
    fn window(&mut self, w: &viewer::rrd::Trace) {
        if self.metrics_error.is_some() {
            return;
        }
        let mut rec = match crate::trace::trace_from_loaded(w) {
            Ok(rec) => rec,
            Err(e) => {
                // The links are read from the same messages.
                if self.links_error.is_none() {
                    self.links_error = Some(anyhow::anyhow!("{e}"));
                }
                self.metrics_error = Some(e);
                return;
            }
        };
        let part = rec.signals(self.spec.params.sim.tick_s);
        match &mut self.signals {
            Some(s) => append(s, part),
            None => self.signals = Some(part),
        }
        self.shape.controller_state |= !rec.controller.is_empty();
        self.shape.commands |= !rec.command.is_empty();
        if self.links_error.is_none() && self.bookkept != Some(false) {
            match crate::replay::add_bookkeeping(w, &mut rec) {
                Ok(true) => {
                    self.bookkept = Some(true);
                    self.links.add(&rec);
                }
                Ok(false) => self.bookkept = Some(false),
                Err(e) => self.links_error = Some(e),
            }
        }
        onsets(&rec.actuator, &mut self.in_failsafe, &mut self.failsafe);
    }
}

/// `part`'s samples after `s`'s (every field named: a new one must be
/// appended too).
fn append(s: &mut Signals, part: Signals) {
    let Signals {
        dt_s: _,
        vehicle_accel_mps2,
        engine_torque_demand_nm,
        clutch_work_j,
        clutch_slip_angle_rad,
        clutch_slip_speed_rad_s,
        engine_speed_rad_s,
        clutch_stuck,
        actuator_failsafe,
        actuator_tick,
        ecu,
        rev_limit_rad_s: _,
        shuffle_model_hz: _,
    } = part;
    s.vehicle_accel_mps2.extend(vehicle_accel_mps2);
    s.engine_torque_demand_nm.extend(engine_torque_demand_nm);
    s.clutch_work_j.extend(clutch_work_j);
    s.clutch_slip_angle_rad.extend(clutch_slip_angle_rad);
    s.clutch_slip_speed_rad_s.extend(clutch_slip_speed_rad_s);
    s.engine_speed_rad_s.extend(engine_speed_rad_s);
    s.clutch_stuck.extend(clutch_stuck);
    s.actuator_failsafe.extend(actuator_failsafe);
    s.actuator_tick.extend(actuator_tick);
    s.ecu.extend(ecu);
}

/// Reads the recording at `path` once, computing its summary, metrics and
/// link ages with the run's parameters `spec`. A file whose rows are not
/// in time order (no rig writes one) is read whole instead. Fails only
/// where [`viewer::rrd::read_trace`] would.
pub fn read(path: &Path, spec: &RunSpec) -> Result<ReadBack, viewer::error::ReadError> {
    read_in_windows(path, spec, WINDOW_ROWS)
}

fn read_in_windows(
    path: &Path,
    spec: &RunSpec,
    window_rows: usize,
) -> Result<ReadBack, viewer::error::ReadError> {
    let period = spec.controller_params.period_ticks(spec.params.sim.tick_s);
    let external = spec.has_external_controller();
    let mut g = Gather {
        spec,
        signals: None,
        shape: Recorded::default(),
        metrics_error: None,
        // A spec without an ECU period has no link ages (said below).
        links: LinkInputs::new(*period.as_ref().unwrap_or(&1), external),
        bookkept: None,
        links_error: None,
        failsafe: Vec::new(),
        in_failsafe: false,
    };
    let scanned = viewer::rrd::scan_windows(
        path,
        &hil_core::signals::is_message_entity,
        window_rows,
        &mut |w| g.window(w),
    )?;
    if scanned.out_of_order {
        return read_whole(path, spec);
    }
    let analysis = match (g.metrics_error, g.signals) {
        (Some(e), _) => Err(e),
        (None, Some(s)) => Ok(crate::metrics::analyse_recorded(s, g.shape, spec)),
        (None, None) => Err(anyhow::anyhow!("{}: no data", path.display())),
    };
    let links = match (g.links_error, g.bookkept, period) {
        (Some(e), _, _) => Err(e),
        (None, Some(true), Ok(_)) => Ok(Some(g.links.ages())),
        (None, _, Err(e)) => Err(e.into()),
        (None, _, Ok(_)) => Ok(None),
    };
    Ok(ReadBack {
        trace: scanned.trace,
        summary: scanned.summary,
        analysis,
        links,
        failsafe_onsets: g.failsafe,
    })
}

/// The same from the whole decoded trace (the reference the windows are
/// tested against, and the way to read a file they cannot cut).
pub fn read_whole(path: &Path, spec: &RunSpec) -> Result<ReadBack, viewer::error::ReadError> {
    let t = viewer::rrd::read_trace(path)?;
    let summary = viewer::rrd::summary(&t);
    let analysis = crate::metrics::of_recording(&t, spec);
    let period = spec.controller_params.period_ticks(spec.params.sim.tick_s);
    let loaded = crate::replay::load_recording(&t);
    let mut failsafe_onsets = Vec::new();
    match &loaded {
        Ok((rec, _)) => onsets(&rec.actuator, &mut false, &mut failsafe_onsets),
        Err(_) => {
            if let Ok(rec) = crate::trace::trace_from_loaded(&t) {
                onsets(&rec.actuator, &mut false, &mut failsafe_onsets);
            }
        }
    }
    let links = match (loaded, period) {
        (Ok((rec, true)), Ok(p)) => Ok(Some(crate::links::from_trace(
            &rec,
            p,
            spec.has_external_controller(),
        ))),
        (Ok((_, false)), _) => Ok(None),
        (Err(e), _) => Err(e),
        (_, Err(e)) => Err(e.into()),
    };
    let mut trace = t;
    trace.entities.clear();
    Ok(ReadBack {
        trace,
        summary,
        analysis,
        links,
        failsafe_onsets,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A 3 s tip-in with the ECU's cut-off and a realtime run's stamps: each
    /// step sent after its tick by a varying lateness, a 2 ms stall of the
    /// plant (and its sensors) at 1.5 s, and two fail-safe episodes.
    fn recording(dir: &Path) -> (std::path::PathBuf, RunSpec) {
        let spec = RunSpec::resolve("tip-in", None, &["drive.duration_s=3.0".into()]).unwrap();
        let mut rec = crate::inprocess::run(&spec, 3).unwrap();
        let start = 1_000_000_000_000u64;
        // `stalls`: the step is one the stall holds up.
        let stamp = |h: &mut hil_core::msg::Header, phase_ns: u64, stalls: bool| {
            let late = if stalls && (1500..1502).contains(&h.tick) {
                2_000_000
            } else {
                h.tick * 7919 % 40_000
            };
            h.sent_ns = start + h.sim_time_ns + phase_ns + late;
        };
        // In-process, the plant's tick uses the actuator's step of the same
        // tick: the plant sends after it.
        let all = |v: &mut dyn Iterator<Item = &mut hil_core::msg::Header>, phase, stalls| {
            v.for_each(|h| stamp(h, phase, stalls))
        };
        all(
            &mut rec.plant.iter_mut().map(|m| &mut m.header),
            750_000,
            true,
        );
        all(
            &mut rec.sensors.iter_mut().map(|m| &mut m.header),
            40_000,
            true,
        );
        all(
            &mut rec.actuator.iter_mut().map(|m| &mut m.header),
            300_000,
            false,
        );
        all(
            &mut rec.command.iter_mut().map(|m| &mut m.header),
            200_000,
            false,
        );
        all(
            &mut rec.controller.iter_mut().map(|m| &mut m.header),
            200_000,
            false,
        );
        for (k, a) in rec.actuator.iter_mut().enumerate() {
            a.failsafe = u32::from((1000..1100).contains(&k) || (2500..2510).contains(&k));
        }
        let path = dir.join("trace.rrd");
        crate::trace::write_rrd(&rec, &path, "9", "read back", None, false).unwrap();
        (path, spec)
    }

    #[test]
    fn the_windows_give_what_the_whole_trace_gives() {
        let dir = tempfile::tempdir().unwrap();
        let (path, spec) = recording(dir.path());
        let whole = read_whole(&path, &spec).unwrap();
        assert_eq!(whole.failsafe_onsets.len(), 2);
        let links = whole.links.as_ref().unwrap().as_ref().unwrap();
        let plant = &links["actuator_plant"];
        // The stalled plant steps' samples: ~2.45 ms old at use, ~0.45 ms at
        // the steps' release.
        assert!(plant.fresh_age_us.unwrap().max > 2400.0, "{plant:?}");
        assert!(plant.fresh_release_age_us.unwrap().max < 500.0, "{plant:?}");
        // Windows of 3000 rows cut the 3 s into ~15 parts, 100 000 into one.
        for rows in [3000, 100_000] {
            let w = read_in_windows(&path, &spec, rows).unwrap();
            assert_eq!(w.summary, whole.summary, "{rows}");
            assert_eq!(
                w.analysis.as_ref().unwrap(),
                whole.analysis.as_ref().unwrap(),
                "{rows}"
            );
            assert_eq!(
                w.links.as_ref().unwrap(),
                whole.links.as_ref().unwrap(),
                "{rows}"
            );
            assert_eq!(w.failsafe_onsets, whole.failsafe_onsets, "{rows}");
            assert_eq!(w.trace.finished, whole.trace.finished);
        }
    }

    #[test]
    fn a_file_cut_mid_write_reads_the_same_both_ways() {
        let dir = tempfile::tempdir().unwrap();
        let (path, spec) = recording(dir.path());
        let bytes = std::fs::read(&path).unwrap();
        let cut = dir.path().join("cut.rrd");
        std::fs::write(&cut, &bytes[..bytes.len() * 2 / 3]).unwrap();
        let whole = read_whole(&cut, &spec).unwrap();
        assert!(!whole.trace.finished);
        let w = read_in_windows(&cut, &spec, 3000).unwrap();
        assert_eq!(w.summary, whole.summary);
        assert_eq!(
            w.analysis.as_ref().map_err(|e| e.to_string()),
            whole.analysis.as_ref().map_err(|e| e.to_string())
        );
        assert_eq!(
            w.links.as_ref().map_err(|e| e.to_string()),
            whole.links.as_ref().map_err(|e| e.to_string())
        );
    }
}
