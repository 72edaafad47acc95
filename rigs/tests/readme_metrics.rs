//! README's summary.json keys name every metric the rig writes (a document
//! is an interface: a metric added to `Metrics` must be documented).

#[test]
fn readme_lists_every_metric_key() {
    let readme = include_str!("../../README.md");
    let start = readme.find("## summary.json keys").expect("README section");
    let section = &readme[start..];
    let v = serde_json::to_value(rig_run::metrics::Metrics::default()).unwrap();
    let missing: Vec<&String> = v
        .as_object()
        .unwrap()
        .keys()
        .filter(|k| !section.contains(k.as_str()))
        .collect();
    assert!(missing.is_empty(), "README lacks metrics {missing:?}");
}

/// README documents every key of `trace.live` (`--live`) and of a test's
/// `worst_margin` (the JSON report the HTML page is held to).
#[test]
fn readme_lists_the_live_and_worst_margin_keys() {
    let readme = include_str!("../../README.md");
    let live = viewer::live::LiveStats {
        url: String::new(),
        connected: false,
        sent: 0,
        dropped: 0,
        undelivered: 0,
        flushed: false,
        end: String::new(),
    };
    let worst = rig_tools::suite::report::WorstMargin {
        check: String::new(),
        margin: 0.0,
        unit: String::new(),
        normalised: 0.0,
    };
    for (what, v, anchor) in [
        (
            "trace.live",
            serde_json::to_value(&live).unwrap(),
            "live: { url",
        ),
        (
            "tests[].worst_margin",
            serde_json::to_value(&worst).unwrap(),
            "worst_margin:",
        ),
    ] {
        assert_readme_lists(readme, what, &v, anchor);
    }
}

/// README's text from `anchor` to the next `}` names every key of `v`.
fn assert_readme_lists(readme: &str, what: &str, v: &serde_json::Value, anchor: &str) {
    let at = readme
        .find(anchor)
        .unwrap_or_else(|| panic!("README has no {anchor}"));
    let line = &readme[at..at + readme[at..].find('}').unwrap()];
    for k in v.as_object().unwrap().keys() {
        assert!(
            line.contains(k.as_str()),
            "README's {what} lacks {k}: {line}"
        );
    }
}

/// README's `rt.default` (the RT decision of a realtime run) names every key
/// it can have, the CPU placement's included.
#[test]
fn readme_lists_the_rt_default_and_cpu_placement_keys() {
    let readme = include_str!("../../README.md");
    let placement = rig_run::cpu_placement::Placement {
        loops: vec![0],
        logger: vec![1],
        device_interrupts: vec![1, 100],
        because: String::new(),
    };
    let decision = rig_run::summary::RtDecision {
        rt: "granted".into(),
        rt_priority: Some(80),
        mlockall: true,
        because: String::new(),
        refused: Some(String::new()),
        cpus: Some(placement.clone()),
    };
    for (what, v, anchor) in [
        (
            "rt.default",
            serde_json::to_value(&decision).unwrap(),
            "default: {rt:",
        ),
        (
            "rt.default.cpus",
            serde_json::to_value(&placement).unwrap(),
            "cpus?: {",
        ),
    ] {
        assert_readme_lists(readme, what, &v, anchor);
    }
}
