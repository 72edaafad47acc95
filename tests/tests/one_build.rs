//! The README's two commands share one build: `cargo test --release
//! --workspace` and then `cargo run --release -p rigs --bin rig -- run tip-in`
//! must not compile any dependency twice. Cargo resolves features per
//! selection (the whole workspace with its test dependencies, or only what
//! the `rig` binary needs), so a test dependency that adds a feature to a
//! crate Rerun also uses (tempfile → rustix "fs", proptest → getrandom "std")
//! made the second command rebuild ~20 Rerun crates. viewer/Cargo.toml names
//! those features; this test fails if any package is resolved differently.

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;
use std::process::Command;

/// `cargo tree` as "name version" → the feature sets it is built with.
fn features(args: &[&str]) -> BTreeMap<String, BTreeSet<String>> {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let out = Command::new(cargo)
        .arg("tree")
        .args(args)
        .args(["--locked", "--prefix", "none", "-f", "{p} {f}"])
        .current_dir(&root)
        .output()
        .expect("running cargo tree");
    assert!(
        out.status.success(),
        "cargo tree {args:?}: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut map: BTreeMap<String, BTreeSet<String>> = BTreeMap::new();
    for line in String::from_utf8(out.stdout).unwrap().lines() {
        let line = line.trim().trim_end_matches(" (*)");
        let mut parts = line.split(' ');
        let (Some(name), Some(version)) = (parts.next(), parts.next()) else {
            continue;
        };
        let feats = parts
            .next()
            .filter(|f| !f.starts_with('('))
            .unwrap_or("")
            .to_string();
        map.entry(format!("{name} {version}"))
            .or_default()
            .insert(feats);
    }
    map
}

#[test]
fn the_rig_binary_resolves_every_dependency_as_the_workspace_tests_do() {
    // What `cargo run -p rigs --bin rig` builds (no test dependencies) ...
    let rig = features(&["-p", "rigs", "-e", "normal,build"]);
    // ... and what `cargo test --workspace` builds.
    let workspace = features(&["--workspace", "-e", "normal,build,dev"]);
    assert!(
        rig.len() > 100,
        "cargo tree listed only {} packages",
        rig.len()
    );
    let differ: Vec<String> = rig
        .iter()
        .filter_map(|(pkg, f)| {
            let w = workspace.get(pkg)?;
            (w != f).then(|| format!("{pkg}: rig {f:?}, workspace {w:?}"))
        })
        .collect();
    assert!(
        differ.is_empty(),
        "these would be compiled twice (align their features in viewer/Cargo.toml):\n{}",
        differ.join("\n")
    );
}

/// The model crates (and hil-core under them) build and test without the transport:
/// no iceoryx2 crate in their dependency tree. hil-core's zero-copy marker
/// is a feature only hil-bus turns on.
#[test]
fn the_model_crates_have_no_iceoryx2_in_their_dependency_tree() {
    let crates = [
        "hil-core",
        "driveline",
        "plant-rt",
        "actuator-model",
        "controller-rt",
        "plant-fmu",
    ];
    for p in crates {
        // Its build and its tests (dev-dependencies too).
        let tree = features(&["-p", p, "-e", "normal,build,dev"]);
        assert!(
            tree.len() > 3,
            "{p}: cargo tree listed only {:?}",
            tree.keys()
        );
        let transport: Vec<&String> = tree
            .keys()
            .filter(|k| k.starts_with("iceoryx2") || k.starts_with("hil-bus "))
            .collect();
        assert!(
            transport.is_empty(),
            "{p} pulls the transport: {transport:?}"
        );
    }
    // ... while the transport does have it (the check above can fail).
    let bus = features(&["-p", "hil-bus", "-e", "normal"]);
    assert!(bus
        .keys()
        .any(|k| k.starts_with("iceoryx2-bb-derive-macros")));
}
