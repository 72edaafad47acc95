//! ARCHITECTURE.md is read by people who cannot read the code: every file
//! or folder it names exists, every `Type::function` its how-to sections
//! name is defined, and the crate layering it states holds.

use std::path::{Path, PathBuf};

fn root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

fn doc() -> String {
    std::fs::read_to_string(root().join("ARCHITECTURE.md")).unwrap()
}

/// The `…` spans of `text`.
fn code_spans(text: &str) -> Vec<&str> {
    text.split('`').skip(1).step_by(2).collect()
}

const TOP: [&str; 10] = [
    "bus/",
    "plant-rt/",
    "actuator-model/",
    "controller-rt/",
    "viewer/",
    "rigs/",
    "tests/",
    "docs/",
    "examples/",
    "scripts/",
];

#[test]
fn every_path_it_names_exists() {
    let doc = doc();
    let missing: Vec<&str> = code_spans(&doc)
        .into_iter()
        .filter(|s| TOP.iter().any(|t| s.starts_with(t)) && !s.contains(' '))
        .filter(|s| !root().join(s).exists())
        .collect();
    assert!(
        missing.is_empty(),
        "ARCHITECTURE.md names missing paths: {missing:?}"
    );
}

fn sources(dir: &Path, out: &mut String) {
    for e in std::fs::read_dir(dir).unwrap().flatten() {
        let p = e.path();
        let name = p.file_name().unwrap().to_string_lossy().into_owned();
        if p.is_dir() && name != "target" && !name.starts_with('.') {
            sources(&p, out);
        } else if name.ends_with(".rs") {
            out.push_str(&std::fs::read_to_string(&p).unwrap());
        }
    }
}

#[test]
fn every_function_the_how_to_sections_name_is_defined() {
    let doc = doc();
    let how_to = &doc[doc.find("## How to add").expect("a how-to section")..];
    let mut src = String::new();
    for d in [
        "bus",
        "plant-rt",
        "actuator-model",
        "controller-rt",
        "rigs",
        "viewer",
    ] {
        sources(&root().join(d), &mut src);
    }
    let mut checked = 0;
    for span in code_spans(how_to) {
        let Some((ty, f)) = span.split_once("::") else {
            continue;
        };
        if !ty.chars().next().is_some_and(|c| c.is_ascii_uppercase())
            || !f.chars().all(|c| c.is_ascii_lowercase() || c == '_')
            || f.is_empty()
        {
            continue;
        }
        checked += 1;
        assert!(
            src.contains(&format!("fn {f}(")) || src.contains(&format!("fn {f}<")),
            "ARCHITECTURE.md names `{span}`, but no `fn {f}` exists"
        );
    }
    assert!(checked >= 4, "only {checked} functions checked");
}

/// The model crates and the ECU library build without the transport.
#[test]
fn the_model_crates_do_not_depend_on_the_transport() {
    for krate in [
        "bus/core",
        "plant-rt/driveline",
        "plant-rt",
        "actuator-model",
        "controller-rt",
    ] {
        let manifest = std::fs::read_to_string(root().join(krate).join("Cargo.toml")).unwrap();
        let deps = manifest
            .split("\n[")
            .filter(|sec| sec.starts_with("dependencies]"))
            .collect::<String>();
        for forbidden in ["hil-bus", "iceoryx2 ", "iceoryx2.", "iceoryx2 =", "rerun"] {
            assert!(
                !deps.lines().any(|l| l.trim_start().starts_with(forbidden)),
                "{krate} depends on {forbidden}: {deps}"
            );
        }
    }
}

/// `cargo test --workspace` builds a package's binaries only for that
/// package's own integration tests; the end-to-end tests spawn every binary
/// from the target dir, so each binary needs one such test or CI tests a stale
/// build (it did, once: the plant binary after it moved into its own package).
/// Every binary of the workspace: (member folder, binary name).
fn binaries() -> Vec<(String, String)> {
    let workspace = std::fs::read_to_string(root().join("Cargo.toml")).unwrap();
    let members = workspace
        .lines()
        .find(|l| l.starts_with("members"))
        .unwrap()
        .to_string();
    let mut out = Vec::new();
    for member in members.split('"').skip(1).step_by(2) {
        let dir = root().join(member);
        let manifest = std::fs::read_to_string(dir.join("Cargo.toml")).unwrap();
        let package = manifest
            .lines()
            .find_map(|l| l.strip_prefix("name = \""))
            .unwrap()
            .trim_end_matches('"');
        let mut names: Vec<&str> = manifest
            .split("[[bin]]")
            .skip(1)
            .filter_map(|sec| sec.lines().find_map(|l| l.strip_prefix("name = \"")))
            .map(|n| n.trim_end_matches('"'))
            .collect();
        if names.is_empty() && dir.join("src/main.rs").is_file() {
            names.push(package);
        }
        out.extend(
            names
                .into_iter()
                .map(|n| (member.to_string(), n.to_string())),
        );
    }
    out
}

#[test]
fn every_binary_is_built_by_its_packages_tests() {
    let all = binaries();
    for (member, name) in &all {
        let dir = root().join(member);
        let mut tests = String::new();
        if dir.join("tests").is_dir() {
            sources(&dir.join("tests"), &mut tests);
        }
        assert!(
            tests.contains(&format!("CARGO_BIN_EXE_{name}")),
            "{member}: no integration test under {member}/tests/ runs the `{name}` binary \
             (env!(\"CARGO_BIN_EXE_{name}\")), so `cargo test --workspace` does not build it"
        );
    }
    assert_eq!(all.len(), 5, "the rig has five binaries");
}

/// Each row of the task table names a binary a process package builds, and
/// "How to add a task" starts from the row.
#[test]
fn every_task_row_names_a_binary_of_the_workspace() {
    let all = binaries();
    for t in hil_core::tasks::TASKS {
        assert!(
            all.iter().any(|(_, name)| name == t.binary),
            "TASKS row {}: no package builds the binary `{}`",
            t.name,
            t.binary
        );
    }
    let doc = doc();
    let how_to = &doc[doc.find("### How to add a task").unwrap()..];
    let how_to = &how_to[..how_to[4..].find("\n### ").map_or(how_to.len(), |i| i + 4)];
    for named in ["`TASKS`", "`bus/core/src/tasks.rs`"] {
        assert!(how_to.contains(named), "How to add a task: no {named}");
    }
}
