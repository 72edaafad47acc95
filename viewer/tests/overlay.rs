//! The overlay recording of a baseline comparison (`compare.rrd`): written
//! from two recordings, read back with the Rerun SDK's decoder, it holds
//! both runs sample for sample, the tolerance band and the violations, and
//! carries a blueprint that opens on `sim_time`.

mod common;

use common::*;
use viewer::overlay::{write_overlay, ComparedSignal, BAND, BASELINE, RUN, VIOLATION};

#[test]
fn overlay_holds_both_runs_and_the_band() {
    let dir = tempfile::tempdir().unwrap();
    let (a, b) = (dir.path().join("a.rrd"), dir.path().join("b.rrd"));
    write_finished(&a, 1500);
    write_finished(&b, 1200);
    let (ta, tb) = (
        viewer::read_trace(&a).unwrap(),
        viewer::read_trace(&b).unwrap(),
    );
    let e = ta.entity("/vehicle").unwrap();
    let col = e.index_of("vehicle_accel").unwrap();
    let n = e.len();
    let compared = ComparedSignal {
        entity: "/vehicle",
        series: e.series_names[col].clone(),
        sim_time_ns: e.sim_time_ns.clone(),
        tick: e.tick.clone(),
        lower: (0..n).map(|i| e.values[col][i] - 0.5).collect(),
        upper: (0..n).map(|i| e.values[col][i] + 0.5).collect(),
        violations: vec![(e.sim_time_ns[7], e.tick[7], e.values[col][7])],
    };
    let out = dir.path().join("compare.rrd");
    write_overlay(&out, "a vs b", &ta, &tb, &[compared]).unwrap();

    let o = viewer::read_trace(&out).unwrap();
    assert!(
        o.has_footer && o.blueprint_chunks > 0,
        "{:?}",
        o.blueprint_chunks
    );
    assert_eq!(
        o.blueprint_timeline.as_deref(),
        Some(hil_core::signals::timeline::SIM_TIME)
    );
    assert_eq!(o.recording_name.as_deref(), Some("a vs b"));
    // Both runs, every signal group, sample for sample.
    for (prefix, t) in [(RUN, &ta), (BASELINE, &tb)] {
        for (entity, src) in t.entities.iter().filter(|(p, _)| {
            hil_core::signals::fixed_groups()
                .iter()
                .any(|g| g.entity() == p.as_str())
        }) {
            let got = o
                .entity(&format!("{prefix}{entity}"))
                .unwrap_or_else(|| panic!("no {prefix}{entity} in the overlay"));
            assert_eq!(got.series_names, src.series_names, "{prefix}{entity}");
            assert_eq!(got.sim_time_ns, src.sim_time_ns, "{prefix}{entity}");
            assert_eq!(got.values, src.values, "{prefix}{entity}");
        }
    }
    assert_eq!(o.entity("/run/vehicle").unwrap().len(), 1500);
    assert_eq!(o.entity("/baseline/vehicle").unwrap().len(), 1200);
    // Timing reports and bus bookkeeping are not copied.
    assert!(o
        .entities
        .keys()
        .all(|k| !k.contains("/timing") && !k.contains("/bus")));
    // The band of the compared signal, and the one violation.
    let band = o.entity(&format!("{BAND}/vehicle/vehicle_accel")).unwrap();
    assert_eq!(band.series_names, viewer::overlay::BAND_NAMES);
    assert_eq!(band.len(), n);
    assert!((band.values[1][3] - band.values[0][3] - 1.0).abs() < 1e-12);
    let viol = o
        .entity(&format!("{VIOLATION}/vehicle/vehicle_accel"))
        .unwrap();
    assert_eq!(viol.len(), 1);
    assert_eq!(viol.values[0][0], e.values[col][7]);
}
