//! `rig test … --html report.html` (also `rig test merge` and `rig search`):
//! the campaign as one self-contained HTML page: no script, no network, so
//! it opens from a CI artifact. The counts, a table of every test (status,
//! mode, duration, the worst margin and its assessment, a link to the run's
//! trace.rrd), and for every FAIL, ERROR, INVALID or INCONCLUSIVE test the
//! reasons and a figure of what decided it ([`figure`]).
//!
//! Every number is also in a `data-*` attribute, written as the JSON report
//! writes it, so a test can hold the page to the JSON.

pub mod figure;

use std::fmt::Write as _;
use std::path::{Component, Path, PathBuf};

use super::report::{Status, SuiteReport, TestResult};
use rig_run::expect::{Check, CheckStatus};

/// A number as the JSON report writes it (serde_json's shortest form).
fn json_num(x: f64) -> String {
    serde_json::to_string(&x).unwrap_or_else(|_| "null".into())
}

fn esc(s: &str) -> String {
    s.replace('&', "&amp;")
        .replace('<', "&lt;")
        .replace('>', "&gt;")
        .replace('"', "&quot;")
}

/// `to` relative to the folder `from` (both made absolute first), for links
/// that still work when the report and the run folders move together.
fn relative(from: &Path, to: &Path) -> PathBuf {
    let abs = |p: &Path| -> Vec<std::ffi::OsString> {
        std::path::absolute(p)
            .unwrap_or_else(|_| p.to_path_buf())
            .components()
            .filter(|c| !matches!(c, Component::CurDir))
            .map(|c| c.as_os_str().to_owned())
            .collect()
    };
    let (f, t) = (abs(from), abs(to));
    let common = f.iter().zip(&t).take_while(|(a, b)| a == b).count();
    let mut out = PathBuf::new();
    for _ in common..f.len() {
        out.push("..");
    }
    for c in &t[common..] {
        out.push(c);
    }
    out
}

const STYLE: &str = "body{font-family:system-ui,-apple-system,'Segoe UI',sans-serif;margin:24px;color:#222;max-width:1200px}\
h1{font-size:22px;margin:0 0 4px}h2{font-size:17px;margin:28px 0 8px}h3{font-size:15px;margin:20px 0 6px}\
.meta{color:#666;font-size:13px}.counts{display:flex;gap:10px;margin:14px 0}\
.count{border:1px solid #ddd;border-radius:6px;padding:6px 12px;font-size:13px}.count b{font-size:18px;display:block}\
table{border-collapse:collapse;font-size:13px;width:100%}th,td{border-bottom:1px solid #eee;padding:5px 8px;text-align:left;vertical-align:top}\
th{background:#f6f6f6}td.num{text-align:right;font-variant-numeric:tabular-nums}\
.st{font-weight:600;border-radius:4px;padding:1px 6px;font-size:12px}\
.pass,.flaky{background:#e3f4e3;color:#1a6b1a}.fail,.error{background:#fde2e2;color:#a11}\
.invalid{background:#fff1d6;color:#8a5a00}.inconclusive{background:#e8e8f8;color:#3a3a8a}.skip{background:#eee;color:#555}\
.failure{border-left:4px solid #d62728;padding:4px 12px;margin:12px 0}.failure ul{margin:4px 0 8px;padding-left:20px;font-size:13px}\
.figure{max-width:100%;height:auto;border:1px solid #eee;margin:4px 0}code{font-size:12px}";

/// The page for `report`, to be written at `html` (links are relative to
/// its folder), with `intro` lines (e.g. a search's outcome) above the counts.
pub fn render(report: &SuiteReport, html: &Path, intro: &[String]) -> String {
    let folder = html.parent().unwrap_or(Path::new("."));
    let c = &report.counts;
    let mut s = String::new();
    let _ = write!(
        s,
        "<!doctype html>\n<html lang=\"en\"><head><meta charset=\"utf-8\"><title>clutch-hil test report</title><style>{STYLE}</style></head><body>\n"
    );
    let scope = match (&report.partition, report.merged_partitions.is_empty()) {
        (Some(p), _) => format!("partition {p} of a suite of {}", report.suite_size),
        (None, false) => format!("{} partitions merged", report.merged_partitions.len()),
        (None, true) => format!("suite of {}", report.suite_size),
    };
    let _ = writeln!(
        s,
        "<h1>clutch-hil test report</h1><div class=\"meta\">started {} · <span data-duration-s=\"{}\">{:.1} s</span> · {}{}</div>",
        esc(&report.started_utc),
        json_num(report.duration_s),
        report.duration_s,
        esc(&scope),
        report
            .mode_override
            .as_ref()
            .map(|m| format!(" · --mode {}", esc(m)))
            .unwrap_or_default()
    );
    for line in intro {
        let _ = write!(s, "<p class=\"intro\">{}</p>", esc(line));
    }
    s += "<div class=\"counts\">";
    for (key, label, n) in [
        ("total", "tests", c.total),
        ("passed", "passed", c.passed),
        ("flaky", "flaky", c.flaky),
        ("failed", "failed", c.failed),
        ("errors", "errors", c.errors),
        ("skipped", "skipped", c.skipped),
        ("invalid", "invalid", c.invalid),
        ("inconclusive", "inconclusive", c.inconclusive),
    ] {
        let _ = write!(
            s,
            "<div class=\"count\"><b data-count=\"{key}\">{n}</b>{label}</div>"
        );
    }
    s += "</div>\n<table><thead><tr><th>status</th><th>test</th><th>mode</th><th>duration</th><th>worst margin</th><th>of</th><th>run</th></tr></thead><tbody>\n";
    for t in &report.tests {
        table_row(&mut s, t, folder);
    }
    s += "</tbody></table>\n";
    let bad: Vec<&TestResult> = report.tests.iter().filter(|t| t.status.is_bad()).collect();
    if !bad.is_empty() {
        s += "<h2>Failing, invalid and inconclusive tests</h2>\n";
    }
    for t in bad {
        failure_section(&mut s, t, folder);
    }
    s += "</body></html>\n";
    s
}

fn table_row(s: &mut String, t: &TestResult, folder: &Path) {
    let status = t.status.label().to_lowercase();
    let (margin, of, data) = match &t.worst_margin {
        Some(w) => (
            format!("{:.4} {} ({:+.3})", w.margin, esc(&w.unit), w.normalised),
            esc(&w.check),
            format!(
                " data-margin=\"{}\" data-normalised=\"{}\"",
                json_num(w.margin),
                json_num(w.normalised)
            ),
        ),
        None => ("–".into(), String::new(), String::new()),
    };
    let run = match &t.run_dir {
        Some(d) => {
            let rel = relative(folder, &Path::new(d).join("trace.rrd"));
            format!(
                "<a href=\"{}\">trace.rrd</a>",
                esc(&rel.display().to_string())
            )
        }
        None => "–".into(),
    };
    let _ = writeln!(
        s,
        "<tr data-test=\"{id}\" data-status=\"{status}\" data-duration-s=\"{dur_json}\"{data}><td><span class=\"st {status}\">{label}</span></td><td><a href=\"#{anchor}\">{id}</a></td><td>{mode}</td><td class=\"num\">{dur:.2} s</td><td class=\"num\">{margin}</td><td><code>{of}</code></td><td>{run}</td></tr>",
        id = esc(&t.id),
        anchor = anchor(&t.id),
        label = t.status.label(),
        mode = esc(&t.mode),
        dur = t.duration_s,
        dur_json = json_num(t.duration_s),
    );
}

fn anchor(id: &str) -> String {
    id.chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '-' })
        .collect()
}

fn failure_section(s: &mut String, t: &TestResult, folder: &Path) {
    let status = t.status.label().to_lowercase();
    let _ = write!(
        s,
        "<div class=\"failure\" id=\"{}\" data-test=\"{}\"><h3><span class=\"st {status}\">{}</span> {}</h3><ul>",
        anchor(&t.id),
        esc(&t.id),
        t.status.label(),
        esc(&t.id)
    );
    for f in &t.failures {
        let _ = write!(s, "<li>{}</li>", esc(f));
    }
    *s += "</ul>";
    *s += &figure_of(t);
    if let Some(d) = &t.run_dir {
        let dir = relative(folder, Path::new(d));
        let _ = write!(
            s,
            "<div class=\"meta\">run folder <a href=\"{0}\">{0}</a> · <a href=\"{1}\">trace.rrd</a> (open with <code>rig view</code>)</div>",
            esc(&dir.display().to_string()),
            esc(&dir.join("trace.rrd").display().to_string())
        );
    }
    *s += "</div>\n";
}

/// What decided the test, drawn: a signal assessment's series, else the
/// number of the first failing bound; or why there is no figure.
fn figure_of(t: &TestResult) -> String {
    let note = |why: &str| format!("<div class=\"meta\">no figure: {}</div>", esc(why));
    let Some(dir) = t.run_dir.as_deref().map(Path::new) else {
        return note("the test did not run");
    };
    if !dir.is_dir() {
        return note(&format!(
            "the run folder {} is not on this machine",
            dir.display()
        ));
    }
    match figure::signal_figure(dir, Path::new(&t.id)) {
        Ok(Some(svg)) => return svg,
        Ok(None) => {}
        Err(why) => return note(&why),
    }
    if let Some(svg) = t
        .checks
        .iter()
        .filter(|c| {
            matches!(
                c.status,
                CheckStatus::Fail | CheckStatus::Invalid | CheckStatus::Inconclusive
            )
        })
        .find_map(number_figure)
    {
        return svg;
    }
    if let Some(svg) = timing_figure(dir) {
        return svg;
    }
    if t.status == Status::Error {
        return note("the run did not finish (see the reasons)");
    }
    note("no number or signal to draw for these checks")
}

/// A failing `[expect]` bound (`metrics.x < 0.2`, measured 0.31), as a number line.
fn number_figure(c: &Check) -> Option<String> {
    let x = c.measured.as_f64()?;
    let (path, bound) = c.expectation.split_once(' ')?;
    let b = rig_run::expect::Bound::parse(bound).ok()?;
    use rig_run::expect::Bound as B;
    let level = match b {
        B::Lt { value }
        | B::Le { value }
        | B::Gt { value }
        | B::Ge { value }
        | B::Eq { value }
        | B::Ne { value } => value,
        B::Approx { value, .. } => value,
        B::Range { low, high } => {
            if (x - low).abs() < (x - high).abs() {
                low
            } else {
                high
            }
        }
    };
    Some(figure::number_svg(&format!("{path} {bound}"), x, level, ""))
}

/// The first broken timing assumption of an INVALID run (assess.json).
fn timing_figure(dir: &Path) -> Option<String> {
    let text = std::fs::read_to_string(dir.join(rig_run::assess::run::FILE)).ok()?;
    let a: rig_run::assess::run::RunAssessment = serde_json::from_str(&text).ok()?;
    let c = a.timing?.checked.into_iter().find(|c| !c.ok)?;
    Some(figure::number_svg(
        &format!("timing: {}", c.describe()),
        c.measured?,
        c.budget?,
        &c.unit,
    ))
}

/// Writes the page (atomically: a reader never sees half of it).
pub fn write(report: &SuiteReport, html: &Path) -> anyhow::Result<()> {
    write_with(report, html, &[])
}

/// [`write`] with `intro` lines above the counts.
pub fn write_with(report: &SuiteReport, html: &Path, intro: &[String]) -> anyhow::Result<()> {
    let page = render(report, html, intro);
    hil_bus::files::write_atomic(html, page.as_bytes())
        .map_err(|e| anyhow::anyhow!("{}: {e}", html.display()))?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn links_are_relative_to_the_report() {
        assert_eq!(
            relative(Path::new("/a/b"), Path::new("/a/c/d/trace.rrd")),
            PathBuf::from("../c/d/trace.rrd")
        );
        assert_eq!(
            relative(Path::new("/a"), Path::new("/a/t/x")),
            PathBuf::from("t/x")
        );
    }
}
