//! README's summary.json keys name every metric the rig writes (a document
//! is an interface: a metric added to `Metrics` must be documented).

#[test]
fn readme_lists_every_metric_key() {
    let readme = include_str!("../../README.md");
    let start = readme.find("## summary.json keys").expect("README section");
    let section = &readme[start..];
    let v = serde_json::to_value(rigs::metrics::Metrics::default()).unwrap();
    let missing: Vec<&String> = v
        .as_object()
        .unwrap()
        .keys()
        .filter(|k| !section.contains(k.as_str()))
        .collect();
    assert!(missing.is_empty(), "README lacks metrics {missing:?}");
}
