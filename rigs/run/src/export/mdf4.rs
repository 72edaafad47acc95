//! ASAM MDF 4 export of a recording (`trace.mf4`), for the measurement tools
//! calibration and powertrain engineers use (CANape, INCA, asammdf, MATLAB's
//! `mdfRead`). Written with the `mdf4-rs` crate.
//!
//! Layout:
//! - one channel group (each in its own data group, as sorted MDF files
//!   have it) per process and rate: `plant
//!   1 kHz` (`/engine`, `/clutch`, `/driveline`, `/vehicle`, `/plant`,
//!   `/sensors`), `actuator 1 kHz`, `controller 100 Hz ECU internals`
//!   (`/controller`), `controller 100 Hz command` (`/command`: the hold
//!   commands before the first sensor sample make it longer than the
//!   internals) and `<process> timing ~1 Hz` (`/timing/<process>`);
//! - each group's master channel `sim_time` [s] (the samples' simulated
//!   time) and, where the recording has the sender's stamps (realtime and
//!   lockstep), `<process>_clock` [s]: that process's CLOCK_MONOTONIC stamp
//!   of each sample since the plant's first sample;
//! - every signal of the schema (`hil_core::signals`) as a 64-bit float
//!   channel named `<entity>.<signal>` (e.g. `vehicle.vehicle_accel`; the
//!   entity keeps the plant truth and the ECU's sensors apart), with its unit
//!   and a comment naming the message field; flags and the controller mode
//!   carry value-to-text conversions (`0 idle`, `1 active`, …);
//! - the file header's comment: the recording name and, from the run's
//!   `run.json`, scenario, controller, mode and every parameter (JSON).
//!
//! Values are the recording's f64 samples unchanged, so a reader gets back
//! exactly what `rig inspect` reads from the `.rrd`.
//!
//! `rig export` streams ([`super::mdf4_spool`]): its memory does not grow
//! with the run. [`write_mdf4`] writes a recording already decoded.

use std::path::Path;

use anyhow::Context;
use hil_core::signals::{self, timeline, Group, Kind};
use hil_core::topology::TaskId;
use mdf4_rs::blocks::{FileHistoryBlock, MetadataBlock};
use mdf4_rs::{DataType, DecodedValue, MdfWriter};

use super::mdf4_rows::{Decoded, Source};
use super::mdf4_spool::Spool;

/// One signal as the export needs it (the schema's row without its type).
#[derive(Debug, Clone)]
pub struct Channel {
    /// `<entity>.<name>`, e.g. `vehicle.vehicle_accel`.
    pub name: String,
    /// Entity and series in the recording.
    pub entity: String,
    pub series: &'static str,
    pub unit: &'static str,
    pub comment: String,
    /// Value-to-text pairs (flags, the controller mode); empty for none.
    pub texts: Vec<(i64, String)>,
}

/// One channel group: a process at one rate.
#[derive(Debug, Clone)]
pub struct ChannelGroupSpec {
    pub name: String,
    pub comment: String,
    /// The bookkeeping entity whose `sent [ns]` is the process's clock.
    pub clock_entity: Option<&'static str>,
    pub clock_name: &'static str,
    pub channels: Vec<Channel>,
}

fn entity_stem(entity: &str) -> String {
    entity.trim_start_matches('/').replace('/', ".")
}

/// `"0 idle|1 active"` → `[(0, "0 idle"), (1, "1 active")]`.
fn parse_texts(unit: &str) -> Vec<(i64, String)> {
    unit.split('|')
        .filter_map(|part| {
            let (n, _) = part.trim().split_once(' ')?;
            Some((n.parse().ok()?, part.trim().to_string()))
        })
        .collect()
}

fn channels_of<T>(g: &Group<T>, entity: &str, what: &str) -> Vec<Channel> {
    g.signals
        .iter()
        .map(|s| {
            let (unit, texts) = match s.kind {
                Kind::Flag => ("", vec![(0, "0 false".into()), (1, "1 true".into())]),
                Kind::Count if s.unit.contains('|') => ("", parse_texts(s.unit)),
                _ => (s.unit, Vec::new()),
            };
            Channel {
                name: format!("{}.{}", entity_stem(entity), s.name),
                entity: entity.to_string(),
                series: s.series,
                unit,
                comment: format!(
                    "{what}: field {} of the bus message, recorded under {entity} as \"{}\"",
                    s.field, s.series
                ),
                texts,
            }
        })
        .collect()
}

/// The channel groups of a recording, from the signal schema.
/// `timing_processes`: the processes with a `/timing/<process>` entity.
pub fn layout(timing_processes: &[&str]) -> Vec<ChannelGroupSpec> {
    let mut plant = Vec::new();
    for g in signals::PLANT {
        plant.extend(channels_of(g, g.entity, "plant truth (PlantState)"));
    }
    plant.extend(channels_of(
        &signals::SENSORS,
        signals::SENSORS.entity,
        "what the ECU sees (Sensors)",
    ));
    let mut out = vec![
        ChannelGroupSpec {
            name: "plant 1 kHz".into(),
            comment: "plant-rt: the driveline's state and the sensors it publishes, one sample per plant tick".into(),
            clock_entity: Some(signals::PLANT_BUS.entity),
            clock_name: timeline::clock(TaskId::Plant),
            channels: plant,
        },
        ChannelGroupSpec {
            name: "actuator 1 kHz".into(),
            comment: "actuator-model: clamp force and watchdog, one sample per actuator cycle (on its own tick)".into(),
            clock_entity: Some(signals::ACTUATOR_BUS.entity),
            clock_name: timeline::clock(TaskId::Actuator),
            channels: channels_of(&signals::ACTUATOR, signals::ACTUATOR.entity, "actuator (ActuatorState)"),
        },
        ChannelGroupSpec {
            name: "controller 100 Hz ECU internals".into(),
            comment: "controller-rt: the ECU's internals, one sample per controller step".into(),
            clock_entity: Some(signals::CONTROLLER_BUS.entity),
            clock_name: timeline::clock(TaskId::Controller),
            channels: channels_of(&signals::CONTROLLER, signals::CONTROLLER.entity, "ECU internals (ControllerState)"),
        },
        ChannelGroupSpec {
            name: "controller 100 Hz command".into(),
            comment: "controller-rt: the command sent on the bus (hold commands before the first sensor sample included)".into(),
            clock_entity: Some(signals::COMMAND_BUS.entity),
            clock_name: timeline::clock(TaskId::Controller),
            channels: channels_of(&signals::COMMAND, signals::COMMAND.entity, "ECU command (ClutchCommand)"),
        },
    ];
    for p in timing_processes {
        let entity = signals::timing_entity(p);
        out.push(ChannelGroupSpec {
            name: format!("{p} timing ~1 Hz"),
            comment: format!("{p}: its timing report (cumulative counts, µs statistics), about once a second; no sender clock is recorded for it"),
            clock_entity: None,
            clock_name: "",
            channels: channels_of(&signals::TIMING, &entity, "timing report (TimingReport)"),
        });
    }
    out
}

/// What goes into the file header besides the channels.
#[derive(Debug, Clone, Default)]
pub struct Header {
    pub recording_name: String,
    /// The run's `run.json`, when known.
    pub run_spec: Option<serde_json::Value>,
    /// The run's mode (from summary.json), when known.
    pub mode: Option<String>,
}

fn xml(text: &str) -> String {
    quick_xml::escape::escape(text).into_owned()
}

fn header_xml(h: &Header) -> String {
    let mut props = vec![("recording".to_string(), h.recording_name.clone())];
    if let Some(spec) = &h.run_spec {
        for key in ["scenario", "controller", "description", "source"] {
            if let Some(v) = spec.get(key).and_then(|v| v.as_str()) {
                props.push((key.into(), v.into()));
            }
        }
        props.push(("parameters".into(), spec.to_string()));
    }
    if let Some(m) = &h.mode {
        props.push(("mode".into(), m.clone()));
    }
    let mut s = format!(
        "<HDcomment><TX>{}</TX><common_properties>",
        xml(&h.recording_name)
    );
    for (k, v) in props {
        s += &format!("<e name=\"{}\">{}</e>", xml(&k), xml(&v));
    }
    s + "</common_properties></HDcomment>"
}

fn mdf(e: mdf4_rs::Error) -> anyhow::Error {
    anyhow::anyhow!("MDF4 writer: {e}")
}

/// The groups of a recording (timing reports for the processes that sent any).
fn layout_of(source: &dyn Source) -> Vec<ChannelGroupSpec> {
    let timing: Vec<&str> = hil_core::tasks::names()
        .filter(|p| source.has_entity(&signals::timing_entity(p)))
        .collect();
    layout(&timing)
}

/// Writes the decoded recording `t` as MDF 4 to `out`. Returns the channel
/// groups written (a group whose entities the recording lacks, e.g. a
/// controller that never sent, is left out).
pub fn write_mdf4(
    t: &viewer::rrd::Trace,
    header: &Header,
    out: &Path,
) -> anyhow::Result<Vec<String>> {
    write_from(&mut Decoded(t), header, out)
}

/// Writes the recording `source` gives as MDF 4 to `out` (see [`write_mdf4`]).
fn write_from(source: &mut dyn Source, header: &Header, out: &Path) -> anyhow::Result<Vec<String>> {
    let origin_ns = source.clock_origin_ns()?;
    let path = out.to_str().context("MDF4 output path is not UTF-8")?;
    let mut w = MdfWriter::new(path).map_err(mdf)?;
    w.init_mdf_file().map_err(mdf)?;
    let md = MetadataBlock::new(&header_xml(header))
        .to_bytes()
        .map_err(mdf)?;
    w.write_block_with_id(&md, "md_header").map_err(mdf)?;
    w.update_block_link("hd_block", 64, "md_header")
        .map_err(mdf)?;
    let fh = FileHistoryBlock::now().to_bytes().map_err(mdf)?;
    w.write_block_with_id(&fh, "fh_0").map_err(mdf)?;
    w.update_block_link("hd_block", 32, "fh_0").map_err(mdf)?;
    let fh_comment = format!(
        "<FHcomment><TX>exported from {}</TX><tool_id>rig export</tool_id><tool_vendor>clutch-hil</tool_vendor><tool_version>{}</tool_version></FHcomment>",
        xml(&source.path().display().to_string()),
        env!("CARGO_PKG_VERSION")
    );
    let md = MetadataBlock::new(&fh_comment).to_bytes().map_err(mdf)?;
    w.write_block_with_id(&md, "md_fh_0").map_err(mdf)?;
    w.update_block_link("fh_0", 32, "md_fh_0").map_err(mdf)?;

    let mut written = Vec::new();
    for g in layout_of(source) {
        let present = g.channels.iter().all(|c| source.has_entity(&c.entity));
        if !present {
            continue;
        }
        let Some(mut r) = source.rows(&g, origin_ns)? else {
            continue;
        };
        let cg = w.add_channel_group(None, |_| {}).map_err(mdf)?;
        w.set_channel_group_name(&cg, &g.name).map_err(mdf)?;
        w.set_channel_group_comment(&cg, &g.comment).map_err(mdf)?;
        let f64_channel = |ch: &mut mdf4_rs::blocks::ChannelBlock, name: &str| {
            ch.name = Some(name.to_string());
            ch.data_type = DataType::FloatLE;
            ch.bit_count = 64;
        };
        let master = w
            .add_channel(&cg, None, |ch| f64_channel(ch, timeline::SIM_TIME))
            .map_err(mdf)?;
        w.set_time_channel(&master).map_err(mdf)?;
        w.set_channel_unit(&master, "s").map_err(mdf)?;
        w.set_channel_comment(&master, "simulated time of each sample (its header's sim_time_ns), the recording's sim_time timeline").map_err(mdf)?;
        let mut prev = master;
        if r.has_clock() {
            let cn = w
                .add_channel(&cg, Some(&prev), |ch| f64_channel(ch, g.clock_name))
                .map_err(mdf)?;
            w.set_channel_unit(&cn, "s").map_err(mdf)?;
            w.set_channel_comment(&cn, "the sending process's own CLOCK_MONOTONIC stamp of each sample (header.sent_ns), since the plant's first sample").map_err(mdf)?;
            prev = cn;
        }
        for c in &g.channels {
            let cn = w
                .add_channel(&cg, Some(&prev), |ch| f64_channel(ch, &c.name))
                .map_err(mdf)?;
            w.set_channel_unit(&cn, c.unit).map_err(mdf)?;
            w.set_channel_comment(&cn, &c.comment).map_err(mdf)?;
            if !c.texts.is_empty() {
                let pairs: Vec<(i64, &str)> =
                    c.texts.iter().map(|(v, s)| (*v, s.as_str())).collect();
                w.add_value_to_text_conversion(&pairs, "", Some(&cn))
                    .map_err(mdf)?;
            }
            prev = cn;
        }
        w.start_data_block_for_cg(&cg, 0).map_err(mdf)?;
        let mut values = Vec::with_capacity(g.channels.len() + 2);
        let mut record = Vec::with_capacity(g.channels.len() + 2);
        while r.next(&mut values)? {
            record.clear();
            record.extend(values.iter().map(|&v| DecodedValue::Float(v)));
            w.write_record(&cg, &record).map_err(mdf)?;
        }
        w.finish_data_block(&cg).map_err(mdf)?;
        written.push(g.name.clone());
    }
    w.finalize().map_err(mdf)?;
    Ok(written)
}

/// `rig export` / `rig run --mdf4`: `RUN_DIR` (its trace.rrd, run.json and
/// summary.json's mode) or a bare `.rrd` to `out`.
pub fn export_run(input: &Path, out: &Path) -> anyhow::Result<Vec<String>> {
    let (rrd, dir) = if input.is_dir() {
        (input.join("trace.rrd"), Some(input))
    } else {
        (input.to_path_buf(), input.parent())
    };
    // run.json and summary.json belong to this recording only when they sit
    // beside it; there, they are read through their types (a damaged one is
    // bad input naming it, a missing one is simply not in the header).
    let beside = dir.filter(|_| rrd.file_name().is_some_and(|f| f == "trace.rrd"));
    let run_spec = match beside.map(|d| d.join(crate::spec::RUN_JSON)) {
        Some(p) if p.exists() => {
            let spec = crate::spec::RunSpec::read_run_json(&p)
                .map_err(|e| crate::error::bad(e.to_string()))?;
            Some(serde_json::to_value(&spec)?)
        }
        _ => None,
    };
    let summary = match beside {
        Some(d) => crate::summary::Summary::read_if_there(&d.join("summary.json"))
            .map_err(|e| crate::error::bad(e.to_string()))?,
        None => None,
    };
    // One streaming pass (memory bounded however long the run); a
    // recording out of time order is read whole instead, which sorts.
    let (t, mut spool) = Spool::scan(&rrd, out)?;
    let header = Header {
        recording_name: t
            .recording_name
            .clone()
            .unwrap_or_else(|| rrd.display().to_string()),
        run_spec,
        mode: summary.map(|s| s.mode),
    };
    if spool.in_time_order() {
        return write_from(&mut spool, &header, out);
    }
    drop(spool);
    let t = viewer::rrd::read_trace(&rrd)
        .map_err(|e| crate::error::bad(format!("{}: not a readable .rrd: {e}", rrd.display())))?;
    write_mdf4(&t, &header, out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_layout_covers_every_schema_signal_once_per_entity() {
        let l = layout(&hil_core::tasks::names().collect::<Vec<_>>());
        let names: Vec<&str> = l
            .iter()
            .flat_map(|g| g.channels.iter().map(|c| c.name.as_str()))
            .collect();
        let mut unique = names.clone();
        unique.sort_unstable();
        unique.dedup();
        assert_eq!(names.len(), unique.len(), "duplicate channel names");
        let expected: usize = signals::PLANT
            .iter()
            .map(|g| g.signals.len())
            .sum::<usize>()
            + signals::SENSORS.signals.len()
            + signals::ACTUATOR.signals.len()
            + signals::CONTROLLER.signals.len()
            + signals::COMMAND.signals.len()
            + 3 * signals::TIMING.signals.len();
        assert_eq!(names.len(), expected);
        let mode = l[2]
            .channels
            .iter()
            .find(|c| c.name == "controller.mode")
            .unwrap();
        assert_eq!(mode.texts[1], (1, "1 active".to_string()));
        assert_eq!(mode.texts.len(), 4);
        let stuck = l[0]
            .channels
            .iter()
            .find(|c| c.name == "clutch.clutch_stuck")
            .unwrap();
        assert_eq!(stuck.texts.len(), 2);
        let accel = l[0]
            .channels
            .iter()
            .find(|c| c.name == "vehicle.vehicle_accel")
            .unwrap();
        assert_eq!((accel.unit, accel.texts.len()), ("m/s²", 0));
    }

    #[test]
    fn the_header_is_escaped_xml() {
        let h = Header {
            recording_name: "tip-in / a<b".into(),
            run_spec: Some(serde_json::json!({"scenario": "tip-in", "x": "&"})),
            mode: Some("realtime".into()),
        };
        let x = header_xml(&h);
        assert!(x.contains("<TX>tip-in / a&lt;b</TX>"), "{x}");
        assert!(x.contains("<e name=\"scenario\">tip-in</e>"), "{x}");
        assert!(x.contains("&amp;"), "{x}");
    }
}
