//! The rig's modules form layers (ARCHITECTURE.md): each uses only modules of
//! its own or a lower layer, never one above it, so there is no cycle such
//! as cli ↔ orchestrate ↔ report. Read from the sources: a `crate::<module>`
//! path (or `use crate::{…}`) in a file is a dependency of its module.

use std::collections::BTreeMap;
use std::path::Path;

/// Lowest first. Modules of one layer may use each other only if listed in
/// `SAME_LAYER_EDGES`.
const LAYERS: &[&[&str]] = &[
    &["utc", "host_noise"],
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
    &["orchestrate", "export"],
    &["bench", "bench_figures", "report", "rt_permission"],
    &["pipeline"],
    &["suite", "paper"],
    &["search"],
    &["cli"],
];

/// Allowed uses inside one layer (user → used).
const SAME_LAYER_EDGES: &[(&str, &str)] = &[
    ("claims", "inprocess"),
    ("replay", "inprocess"),
    ("replay", "expect"),
    ("replay", "whatif"),
    ("whatif", "expect"),
    ("bench_figures", "bench"),
    ("report", "claims"),
];

/// Files below `cli` that still name clap, each with the reason; the test
/// fails when one no longer does (drop it here then). None: the run mode is
/// `hil_core::run_mode::RunMode`, parsed for clap by `cli::mode_arg`.
const CLAP_BELOW_CLI_PENDING: &[&str] = &[];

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

fn rs_files(dir: &Path, out: &mut Vec<std::path::PathBuf>) {
    for e in std::fs::read_dir(dir).unwrap() {
        let p = e.unwrap().path();
        if p.is_dir() {
            rs_files(&p, out);
        } else if p.extension().is_some_and(|x| x == "rs") {
            out.push(p);
        }
    }
}

#[test]
fn rig_modules_only_use_lower_layers() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let layer: BTreeMap<&str, usize> = LAYERS
        .iter()
        .enumerate()
        .flat_map(|(i, l)| l.iter().map(move |m| (*m, i)))
        .collect();
    let mut files = Vec::new();
    rs_files(&src, &mut files);
    let mut problems = Vec::new();
    let mut checked = 0;
    for f in files {
        let rel = f.strip_prefix(&src).unwrap();
        let module = module_of(rel);
        if module == "lib" || module == "main" {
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
            let same_ok =
                theirs == mine && SAME_LAYER_EDGES.contains(&(module.as_str(), used.as_str()));
            if theirs > mine || (theirs == mine && !same_ok) {
                problems.push(format!(
                    "{}: {module} (layer {mine}) uses {used} (layer {theirs})",
                    rel.display()
                ));
            }
        }
    }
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
fn the_scan_sees_both_use_forms() {
    let found = uses(
        "use crate::{spec::Mode, error};\nlet x = crate::trace::write_rrd;\n// crate::cli::run\n",
    );
    assert_eq!(found, ["spec", "error", "trace"]);
}

/// ARCHITECTURE.md: "nothing below `cli` sees a clap type". The command
/// line is parsed in `cli` (and the commands above it) and handed down as
/// plain types.
#[test]
fn nothing_below_cli_sees_a_clap_type() {
    let src = Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
    let cli = LAYERS.iter().position(|l| l.contains(&"cli")).unwrap();
    let below: Vec<&str> = LAYERS[..cli]
        .iter()
        .flat_map(|l| l.iter().copied())
        .collect();
    let mut files = Vec::new();
    rs_files(&src, &mut files);
    let mut problems = Vec::new();
    let mut scanned = 0;
    for f in files {
        let rel = f.strip_prefix(&src).unwrap();
        if !below.contains(&module_of(rel).as_str()) {
            continue;
        }
        scanned += 1;
        let shown = rel.display().to_string();
        let clap = names_clap(&code_of(&std::fs::read_to_string(&f).unwrap()));
        let pending = CLAP_BELOW_CLI_PENDING.contains(&shown.as_str());
        if clap && !pending {
            problems.push(format!(
                "{shown}: names clap below cli (move the clap type to rigs/src/cli/)"
            ));
        }
        if pending && !clap {
            problems.push(format!(
                "{shown}: no longer names clap: drop it from CLAP_BELOW_CLI_PENDING"
            ));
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
