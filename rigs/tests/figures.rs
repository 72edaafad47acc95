//! Figures a person can read: the layout `trace.rrd` opens with in the Rerun
//! viewer (read back from the file) and a screenshot of the real viewer.
//!
//! On a real in-process tip-in (10 → 90 Nm at t = 6 s): every paper-figure
//! panel plots copies of schema series, its legend lists exactly the series
//! it plots (same values as the source signals, sample for sample), it opens
//! on the run's event window (1 s before to 2 s after, the event found in the
//! recorded demand) with every value of the window inside its y range, and
//! its legend's corner covers no sample of its curves.

use std::path::{Path, PathBuf};
use std::process::Command;

use viewer::blueprint::{self, Span};
use viewer::event::{event_time_ns, event_window_ns};

/// Runs the built-in tip-in in-process into `dir`; returns its trace.rrd.
fn tip_in(dir: &Path) -> PathBuf {
    let out = Command::new(env!("CARGO_BIN_EXE_rig"))
        .args(["run", "tip-in", "--mode", "inprocess", "--quiet", "--out"])
        .arg(dir)
        .output()
        .expect("running rig");
    assert!(
        out.status.success(),
        "rig run tip-in: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    dir.join("trace.rrd")
}

#[test]
fn paper_figures_open_on_the_event_with_legends_of_what_they_plot() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = tip_in(dir.path());
    let trace = viewer::read_trace(&rrd).unwrap();
    let copies = viewer::read_figures(&rrd).unwrap();
    let views = viewer::layout::read_layout(&rrd).unwrap();

    // The event, found independently of the writer in the recorded demand.
    let (t, demand) = trace
        .series("/sensors", "engine_torque_demand")
        .expect("/sensors engine_torque_demand");
    let event = event_time_ns(t.iter().copied().zip(demand.iter().copied())).expect("an event");
    assert!(
        (event - 6_000_000_000).abs() <= 10_000_000,
        "the tip-in starts at 6 s, found {event} ns"
    );
    let window = event_window_ns(event);

    let paper: Vec<_> = views
        .iter()
        .filter(|v| v.container.as_deref() == Some("Paper figures"))
        .collect();
    let figures = blueprint::paper_figures();
    assert_eq!(paper.len(), figures.len(), "{views:#?}");
    for fig in &figures {
        let title = fig.title();
        let view = paper
            .iter()
            .find(|v| v.name == title)
            .unwrap_or_else(|| panic!("no panel {title}"));
        assert_eq!(view.class, "TimeSeries");
        assert_eq!(view.window_ns, Some(window), "{title}: window");
        let (y0, y1) = view
            .y_range
            .unwrap_or_else(|| panic!("{title}: no y range"));
        let corner = view
            .corner
            .unwrap_or_else(|| panic!("{title}: no legend corner"));

        // The panel shows exactly the figure's copies, one per group part.
        let expected: Vec<String> = fig.parts.iter().map(|(g, _)| fig.entity(*g)).collect();
        assert_eq!(view.contents, expected, "{title}: contents");

        let mut labels = Vec::new();
        let mut spans = Vec::new();
        for (((group, _), columns), names) in fig.parts.iter().zip(fig.columns()).zip(fig.labels())
        {
            let copy = copies
                .entity(&fig.entity(*group))
                .unwrap_or_else(|| panic!("{title}: no {}", fig.entity(*group)));
            // Its legend: the entity's series, one per plotted column.
            assert_eq!(
                copy.series_names,
                names,
                "{title}: legend of {}",
                group.entity()
            );
            assert_eq!(copy.values.len(), columns.len());
            let source = trace.entity(group.entity()).unwrap();
            for ((name, col), values) in names.iter().zip(&columns).zip(&copy.values) {
                let series = &source.series_names[*col];
                // The label is the schema's series name (a group prefix aside) …
                assert!(
                    name.ends_with(series.as_str()),
                    "{title}: {name} vs {series}"
                );
                assert!(group.series_names().contains(&series.as_str()));
                // … in the title's unit …
                assert_eq!(
                    blueprint::unit_of(series),
                    Some(fig.unit()),
                    "{title}: {series}"
                );
                // … and its curve is that signal, sample for sample.
                assert_eq!(
                    copy.sim_time_ns, source.sim_time_ns,
                    "{title}: {series} times"
                );
                assert_eq!(values, &source.values[*col], "{title}: {series} values");
                for (&t, &v) in copy.sim_time_ns.iter().zip(values) {
                    if t >= window.0 && t <= window.1 {
                        assert!(
                            v >= y0 && v <= y1,
                            "{title}: {series} = {v} at {t} ns outside {y0}..{y1}"
                        );
                        spans.push(Span {
                            t0_ns: t,
                            t1_ns: t,
                            lo: v,
                            hi: v,
                        });
                    }
                }
            }
            labels.extend(names);
        }
        // The legend's box covers no sample (lines between samples a 1 ms apart aside).
        let placed = blueprint::Placement {
            window_ns: Some(window),
            y_range: (y0, y1),
            corner,
        };
        assert_eq!(
            blueprint::covered(&placed, window, &labels, &spans),
            0,
            "{title}: the legend at {corner:?} covers a curve"
        );
    }
}

/// The real viewer (headless, scripts/viewer-screenshot.sh) shows the paper
/// figures: their curves in the figures' own colours (which Rerun's default
/// layout would not use) cover a good part of the plot area.
#[test]
fn the_real_viewer_draws_the_paper_figures() {
    let dir = tempfile::tempdir().unwrap();
    let rrd = tip_in(dir.path());
    let png_path = dir.path().join("shot.png");
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scripts/viewer-screenshot.sh");
    let out = Command::new("bash")
        .arg(&script)
        .arg(&rrd)
        .arg(&png_path)
        .output()
        .expect("running scripts/viewer-screenshot.sh");
    assert!(
        out.status.success(),
        "viewer-screenshot.sh failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    // Nothing the script started outlives it (the SDK's `rerun` wrapper
    // once left its viewer binary running after every call).
    let left: Vec<String> = std::fs::read_dir("/proc")
        .unwrap()
        .flatten()
        .filter_map(|e| std::fs::read(e.path().join("cmdline")).ok())
        .map(|c| String::from_utf8_lossy(&c).replace('\0', " "))
        .filter(|c| c.contains(rrd.to_str().unwrap()) && c.contains("--headless"))
        .collect();
    assert!(left.is_empty(), "the viewer outlived the script: {left:?}");

    let decoder = png::Decoder::new(std::fs::File::open(&png_path).unwrap());
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size()];
    let info = reader.next_frame(&mut buf).unwrap();
    assert_eq!((info.width, info.height), (1600, 1000), "screenshot size");
    let channels = info.line_size / info.width as usize;
    assert!(channels >= 3, "{:?}", info.color_type);
    // Pixels near each of the first three figure colours (blue, red, green:
    // the first series of every panel, and the second and third of the
    // three- and four-series panels). Measured: about 400 each in this
    // layout; 0 red and green in Rerun's own layout of the same data (its
    // automatic colours), whose selection highlight is near the blue, so
    // the blue is matched more tightly.
    let colours = [
        ((31, 119, 180), 30),
        ((214, 39, 40), 60),
        ((44, 160, 44), 60),
    ];
    let mut counts = [0usize; 3];
    for px in buf[..info.buffer_size()].chunks(channels) {
        for ((c, tol), n) in colours.iter().zip(counts.iter_mut()) {
            let d = (i32::from(px[0]) - c.0).abs()
                + (i32::from(px[1]) - c.1).abs()
                + (i32::from(px[2]) - c.2).abs();
            if d <= *tol {
                *n += 1;
            }
        }
    }
    for ((c, _), n) in colours.iter().zip(counts) {
        assert!(
            n >= 150,
            "colour {c:?}: {n} pixels (the paper figures are not drawn)"
        );
    }
}

/// `[trace] figure_copies = false`: the same signals, no `/figures` copies,
/// the paper panels plot their groups' entities, and the file is smaller.
#[test]
fn without_figure_copies_the_panels_plot_the_groups_and_the_trace_is_smaller() {
    let with = tempfile::tempdir().unwrap();
    let without = tempfile::tempdir().unwrap();
    let full = tip_in(with.path());
    let out = Command::new(env!("CARGO_BIN_EXE_rig"))
        .args(["run", "tip-in", "--mode", "inprocess", "--quiet"])
        .args(["--set", "trace.figure_copies=false", "--out"])
        .arg(without.path())
        .output()
        .expect("running rig");
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let lean = without.path().join("trace.rrd");

    let (a, b) = (
        viewer::read_trace(&full).unwrap(),
        viewer::read_trace(&lean).unwrap(),
    );
    assert_eq!(
        a.entities.keys().collect::<Vec<_>>(),
        b.entities.keys().collect::<Vec<_>>()
    );
    for (name, e) in &a.entities {
        let f = &b.entities[name];
        assert_eq!(e.series_names, f.series_names, "{name}");
        assert_eq!(e.tick, f.tick, "{name}");
        for (x, y) in e.values.iter().zip(&f.values) {
            assert!(
                x.iter().zip(y).all(|(p, q)| p.to_bits() == q.to_bits()),
                "{name}: values differ"
            );
        }
    }
    assert!(viewer::read_figures(&full).unwrap().entities.len() >= 5);
    let copies = viewer::read_figures(&lean).unwrap();
    assert!(
        copies.entities.is_empty(),
        "no copies: {:?}",
        copies.entities.keys()
    );

    let views = viewer::layout::read_layout(&lean).unwrap();
    for fig in blueprint::paper_figures() {
        let view = views
            .iter()
            .find(|v| v.name == fig.title())
            .unwrap_or_else(|| panic!("no panel {}", fig.title()));
        let groups: Vec<String> = fig
            .parts
            .iter()
            .map(|(g, _)| g.entity().to_owned())
            .collect();
        assert_eq!(view.contents, groups, "{}", fig.title());
    }

    let size = |p: &Path| std::fs::metadata(p).unwrap().len() as f64;
    let ratio = size(&lean) / size(&full);
    assert!(ratio < 0.75, "without copies / with: {ratio:.2}");
}
