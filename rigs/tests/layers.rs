//! The rig's crates and, inside them, modules form layers (ARCHITECTURE.md).
//! Cargo enforces the crates: `rig` (the command line, `rigs/src/cli`) over
//! rig-tools (`rigs/tools`) over rig-run (`rigs/run`). Inside each library
//! crate a module uses only modules of its own or a lower layer, never one
//! above it, so there is no cycle such as orchestrate ↔ report. Read from
//! the sources: a `crate::<module>` path (or `use crate::{…}`) in a file is a
//! dependency of its module.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// rig-run's layers, lowest first. Modules of one layer may use each other
/// only if listed in `RUN_SAME_LAYER_EDGES`.
const RUN_LAYERS: &[&[&str]] = &[
    &["utc", "host_noise", "cpu_placement"],
    &["ui"],
    &["spec"],
    &["error", "trace"],
    &["envelope", "rerun_viewer"],
    &["metrics", "links"],
    &["summary", "assess"],
    &[
        "expect",
        "claims",
        "inprocess",
        "external",
        "replay",
        "whatif",
    ],
    &["read_back"],
    &["orchestrate", "export"],
    &["report", "rt_permission"],
    &["pipeline"],
    &["replay_command"],
];

/// Allowed uses inside one layer of rig-run (user → used).
const RUN_SAME_LAYER_EDGES: &[(&str, &str)] = &[
    ("claims", "inprocess"),
    ("replay", "inprocess"),
    ("replay", "expect"),
    ("replay", "whatif"),
    ("whatif", "expect"),
    ("report", "claims"),
];

/// rig-tools' layers (every one may use all of rig-run).
const TOOLS_LAYERS: &[&[&str]] = &[&["bench", "suite", "paper"], &["bench_figures", "search"]];

fn crate_src(dir: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join(dir).join("src")
}

fn module_of(rel: &Path) -> String {
    let first = rel
        .components()
        .next()
        .unwrap()
        .as_os_str()
        .to_string_lossy();
    first.trim_end_matches(".rs").to_string()
}

fn uses(text: &str) -> Vec<String> {
    let mut out = Vec::new();
    let code: String = text
        .lines()
        .filter(|l| !l.trim_start().starts_with("//"))
        .collect::<Vec<_>>()
        .join("\n");
    for (i, _) in code.match_indices("crate::") {
        // `rig_run::…` ends in `crate::` too only as a word: skip `$crate::`
        // and identifiers ending in "crate".
        if code[..i]
            .chars()
            .next_back()
            .is_some_and(|c| c.is_alphanumeric() || c == '_' || c == '$')
        {
            continue;
        }
        let rest = &code[i + "crate::".len()..];
        if let Some(inner) = rest.strip_prefix('{') {
            // use crate::{a::X, b};
            let end = inner.find('}').unwrap_or(inner.len());
            for part in inner[..end].split(',') {
                let name: String = part
                    .trim()
                    .chars()
                    .take_while(|c| c.is_alphanumeric() || *c == '_')
                    .collect();
                if !name.is_empty() {
                    out.push(name);
                }
            }
        } else {
            let name: String = rest
                .chars()
                .take_while(|c| c.is_alphanumeric() || *c == '_')
                .collect();
            out.push(name);
        }
    }
    out
}

/// The code of a file without its `//` comments.
fn code_of(text: &str) -> String {
    text.lines()
        .map(|l| l.split_once("//").map_or(l, |(code, _)| code))
        .collect::<Vec<_>>()
        .join("\n")
}

/// Whether `code` names `clap` (as a path or in `use`), as a whole word.
fn names_clap(code: &str) -> bool {
    let word = |c: char| c.is_alphanumeric() || c == '_';
    code.match_indices("clap").any(|(i, _)| {
        !code[..i].chars().next_back().is_some_and(word)
            && !code[i + 4..].chars().next().is_some_and(word)
    })
}

fn rs_files(dir: &Path, out: &mut Vec<PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rs_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

/// Every use of a module of a higher layer (or an unlisted one of the same
/// layer) in the crate at `src`; and how many uses were checked.
fn layer_violations(
    src: &Path,
    layers: &[&[&str]],
    same_layer: &[(&str, &str)],
) -> (usize, Vec<String>) {
    let layer: BTreeMap<&str, usize> = layers
        .iter()
        .enumerate()
        .flat_map(|(i, l)| l.iter().map(move |m| (*m, i)))
        .collect();
    let mut files = Vec::new();
    rs_files(src, &mut files);
    let mut problems = Vec::new();
    let mut checked = 0;
    for f in files {
        let rel = f.strip_prefix(src).unwrap();
        let module = module_of(rel);
        if module == "lib" {
            continue;
        }
        let Some(&mine) = layer.get(module.as_str()) else {
            problems.push(format!("{}: module {module} is in no layer", rel.display()));
            continue;
        };
        let text = std::fs::read_to_string(&f).unwrap();
        for used in uses(&text) {
            if used == module || used.is_empty() {
                continue;
            }
            checked += 1;
            let Some(&theirs) = layer.get(used.as_str()) else {
                problems.push(format!("{}: uses unknown module {used}", rel.display()));
                continue;
            };
            let same_ok = theirs == mine && same_layer.contains(&(module.as_str(), used.as_str()));
            if theirs > mine || (theirs == mine && !same_ok) {
                problems.push(format!(
                    "{}: {module} (layer {mine}) uses {used} (layer {theirs})",
                    rel.display()
                ));
            }
        }
    }
    (checked, problems)
}

#[test]
fn rig_run_modules_only_use_lower_layers() {
    let (checked, problems) = layer_violations(&crate_src("run"), RUN_LAYERS, RUN_SAME_LAYER_EDGES);
    assert!(
        checked > 50,
        "only {checked} uses found: is the scan broken?"
    );
    assert!(
        problems.is_empty(),
        "layer violations:\n{}",
        problems.join("\n")
    );
}

#[test]
fn rig_tools_modules_only_use_lower_layers() {
    let (checked, problems) = layer_violations(
        &crate_src("tools"),
        TOOLS_LAYERS,
        &[("bench_figures", "bench"), ("search", "suite")],
    );
    assert!(
        checked >= 2,
        "only {checked} uses found: is the scan broken?"
    );
    assert!(
        problems.is_empty(),
        "layer violations:\n{}",
        problems.join("\n")
    );
}

#[test]
fn the_scan_sees_both_use_forms() {
    let found = uses(
        "use crate::{spec::Mode, error};\nlet x = crate::trace::write_rrd;\n// crate::cli::run\nlet y = rig_run::spec::Mode;\n",
    );
    assert_eq!(found, ["spec", "error", "trace"]);
}

/// ARCHITECTURE.md: "nothing below `cli` sees a clap type". The command
/// line is parsed in the binary's `cli` and handed down as plain requests:
/// neither library crate depends on clap, nor names it.
#[test]
fn nothing_below_cli_sees_a_clap_type() {
    let mut problems = Vec::new();
    let mut scanned = 0;
    for krate in ["run", "tools"] {
        let manifest = Path::new(env!("CARGO_MANIFEST_DIR"))
            .join(krate)
            .join("Cargo.toml");
        let text = std::fs::read_to_string(&manifest).unwrap();
        if text.lines().any(|l| l.trim_start().starts_with("clap")) {
            problems.push(format!("{}: depends on clap", manifest.display()));
        }
        let src = crate_src(krate);
        let mut files = Vec::new();
        rs_files(&src, &mut files);
        for f in files {
            scanned += 1;
            if names_clap(&code_of(&std::fs::read_to_string(&f).unwrap())) {
                problems.push(format!(
                    "{}: names clap below cli (move the clap type to rigs/src/cli/)",
                    f.display()
                ));
            }
        }
    }
    assert!(
        scanned > 50,
        "only {scanned} files below cli: is the scan broken?"
    );
    assert!(problems.is_empty(), "{}", problems.join("\n"));
}

#[test]
fn the_clap_scan_sees_paths_and_uses_but_not_comments_or_words() {
    assert!(names_clap(&code_of("#[derive(clap::Args)]\nstruct A;")));
    assert!(names_clap(&code_of("use clap::{Args, Subcommand};")));
    assert!(!names_clap(&code_of("// clap's own message\nlet x = 1;")));
    assert!(!names_clap(&code_of(
        "let one_line_clap_error = 1; // clap"
    )));
    assert!(!names_clap(&code_of("let clapper = 2;")));
}
