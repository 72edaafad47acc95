//! The controller names a reader sees are the registry's: README's
//! Controllers table lists exactly the registered laws, in registry order
//! (`rig list`'s order), and names every variant; the example law of
//! ARCHITECTURE.md is not registered outside the unit tests.

use controller_rt::{ControllerKind, VARIANTS};

fn readme() -> String {
    std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/../README.md")).unwrap()
}

/// README's "## Controllers" section.
fn controllers_section(readme: &str) -> &str {
    let s = &readme[readme
        .find("\n## Controllers\n")
        .expect("README: ## Controllers")..];
    let end = s[1..].find("\n## ").map_or(s.len(), |i| i + 1);
    &s[..end]
}

#[test]
fn readmes_controller_table_is_the_registry() {
    let text = readme();
    let section = controllers_section(&text);
    let table: Vec<&str> = section
        .lines()
        .filter_map(|l| l.strip_prefix("| `"))
        .map(|l| &l[..l.find('`').unwrap()])
        .collect();
    let registered: Vec<&str> = ControllerKind::ALL.iter().map(|k| k.name()).collect();
    assert_eq!(
        table, registered,
        "README's Controllers table vs controller_rt::laws::REGISTRY"
    );
    for v in VARIANTS {
        assert!(
            section.contains(&format!("`{}`", v.name)),
            "README's Controllers section does not name the variant {}",
            v.name
        );
    }
}

#[test]
fn the_architecture_example_is_registered_for_the_unit_tests_only() {
    assert!(ControllerKind::parse("feed-forward").is_none());
}
