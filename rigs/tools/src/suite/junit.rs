//! JUnit XML for CI tools (GitLab, Jenkins, GitHub test reporters, Azure):
//! one `<testsuite>`, one `<testcase>` per scenario, `<failure message=…>`
//! with the failed bounds, `<error>` for a run that could not be checked,
//! `<skipped>`, properties with the metrics and the run folder in
//! `<system-out>`. Retries follow Maven Surefire (as nextest does): a flaky
//! test passes with one `<flakyFailure>` per failed try, a test that failed
//! every try has `<failure>` plus one `<rerunFailure>` per earlier try.
//!
//! Written by hand (every text and attribute escaped), read back with
//! quick-xml for `rig test merge`.

use std::fmt::Write as _;

use quick_xml::events::{BytesStart, Event};
use quick_xml::Reader;
use serde_json::Value;

use super::partition::Partition;
use super::report::{Attempt, Counts, Status, SuiteReport, TestResult, FORMAT};

/// Escape for XML text and attribute values; characters XML 1.0 cannot
/// carry at all (most control characters) become U+FFFD.
pub fn escape(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    for c in s.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&apos;"),
            '\n' => out.push_str("&#10;"),
            '\r' => out.push_str("&#13;"),
            '\t' => out.push_str("&#9;"),
            c if (c as u32) < 0x20 || c == '\u{FFFE}' || c == '\u{FFFF}' => out.push('\u{FFFD}'),
            c => out.push(c),
        }
    }
    out
}

/// Text content: newlines kept as they are (readable in CI logs).
fn escape_text(s: &str) -> String {
    escape(s).replace("&#10;", "\n")
}

fn classname(id: &str) -> String {
    match id.rsplit_once('/') {
        Some((dir, _)) => dir.trim_start_matches("./").replace('/', "."),
        None => "rig-test".into(),
    }
}

fn property(s: &mut String, indent: &str, name: &str, value: &str) {
    let _ = writeln!(
        s,
        "{indent}<property name=\"{}\" value=\"{}\"/>",
        escape(name),
        escape(value)
    );
}

fn metric_text(v: &Value) -> String {
    match v {
        Value::Null => "null".into(),
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// The `type` of a test's `<error>`/`<failure>` (and of its earlier tries).
fn error_type(s: Status) -> &'static str {
    match s {
        Status::Error => "run",
        Status::Invalid => "invalid",
        Status::Inconclusive => "inconclusive",
        _ => "expectation",
    }
}

/// The status an `<error>` (or a retry's) `type` stands for.
fn status_of_type(t: Option<&str>, default: Status) -> Status {
    match t {
        Some("run") => Status::Error,
        Some("invalid") => Status::Invalid,
        Some("inconclusive") => Status::Inconclusive,
        _ => default,
    }
}

/// The report as JUnit XML.
pub fn write(r: &SuiteReport) -> String {
    let c = &r.counts;
    let mut s = String::from("<?xml version=\"1.0\" encoding=\"UTF-8\"?>\n");
    let suite_attrs = format!(
        "name=\"rig test\" tests=\"{}\" failures=\"{}\" errors=\"{}\" skipped=\"{}\" time=\"{:.3}\"",
        c.total,
        c.failed,
        c.errors + c.invalid + c.inconclusive,
        c.skipped,
        r.duration_s
    );
    let _ = writeln!(s, "<testsuites {suite_attrs}>");
    let _ = writeln!(
        s,
        "  <testsuite {suite_attrs} timestamp=\"{}\">",
        escape(&r.started_utc)
    );
    s += "    <properties>\n";
    property(&mut s, "      ", "format", FORMAT);
    property(&mut s, "      ", "suite_size", &r.suite_size.to_string());
    if let Some(p) = r.partition {
        property(&mut s, "      ", "partition", &p.to_string());
    }
    for p in &r.merged_partitions {
        property(&mut s, "      ", "merged_partition", &p.to_string());
    }
    if let Some(m) = &r.mode_override {
        property(&mut s, "      ", "mode_override", m);
    }
    s += "    </properties>\n";
    for t in &r.tests {
        test_case_xml(&mut s, t);
    }
    s += "  </testsuite>\n</testsuites>\n";
    s
}

/// One `<testcase>`: its properties, its verdict element, its earlier
/// tries and its `<system-out>`.
fn test_case_xml(s: &mut String, t: &TestResult) {
    let name =
        t.id.rsplit('/')
            .next()
            .unwrap_or(&t.id)
            .trim_end_matches(".toml");
    let _ = writeln!(
        s,
        "    <testcase name=\"{}\" classname=\"{}\" file=\"{}\" time=\"{:.3}\">",
        escape(name),
        escape(&classname(&t.id)),
        escape(&t.id),
        t.duration_s
    );
    test_properties(s, t);
    let message = t.failures.join("; ");
    let body = t.failures.join("\n");
    match t.status {
        Status::Fail => {
            let _ = writeln!(
                s,
                "      <failure message=\"{}\" type=\"expectation\">{}</failure>",
                escape(&message),
                escape_text(&body)
            );
        }
        Status::Error | Status::Invalid | Status::Inconclusive => {
            // INVALID and INCONCLUSIVE are errors (no verdict), told
            // apart by their type.
            let _ = writeln!(
                s,
                "      <error message=\"{}\" type=\"{}\">{}</error>",
                escape(&message),
                error_type(t.status),
                escape_text(&body)
            );
        }
        Status::Skip => {
            let _ = writeln!(s, "      <skipped message=\"{}\"/>", escape(&message));
        }
        Status::Pass | Status::Flaky => {}
    }
    earlier_tries(s, t);
    let mut out = format!("run folder: {}\n", t.run_dir.as_deref().unwrap_or("-"));
    for chk in &t.checks {
        let _ = writeln!(out, "{} {}", chk.status.label(), chk.describe());
    }
    let _ = writeln!(s, "      <system-out>{}</system-out>", escape_text(&out));
    *s += "    </testcase>\n";
}

/// A test case's `<properties>`: where it ran, its metrics and, with
/// `--against`, each check's margin both ways.
fn test_properties(s: &mut String, t: &TestResult) {
    *s += "      <properties>\n";
    for (k, v) in [
        ("index", t.index.to_string()),
        ("scenario", t.scenario.clone()),
        ("controller", t.controller.clone()),
        ("mode", t.mode.clone()),
    ] {
        property(s, "        ", k, &v);
    }
    if let Some(d) = &t.run_dir {
        property(s, "        ", "run_dir", d);
    }
    for (k, v) in t.metrics.as_object().into_iter().flatten() {
        property(s, "        ", &format!("metrics.{k}"), &metric_text(v));
    }
    // `--against`: each check's margin both ways and their difference.
    if let Some(a) = &t.against {
        property(s, "        ", "against.mode", &a.mode);
        for m in &a.margins {
            for (what, v) in [
                (t.mode.as_str(), m.margin),
                (a.mode.as_str(), m.against),
                ("difference", m.difference),
            ] {
                property(
                    s,
                    "        ",
                    &format!("margin.{what}.{}", m.check),
                    &v.to_string(),
                );
            }
            if m.timing_sensitive {
                property(
                    s,
                    "        ",
                    &format!("timing_sensitive.{}", m.check),
                    &format!("{:.3}", m.share),
                );
            }
        }
    }
    *s += "      </properties>\n";
}

/// Earlier tries: flaky (passed later) or reruns of a failed test.
fn earlier_tries(s: &mut String, t: &TestResult) {
    let last = t.attempts.len().saturating_sub(1);
    let tag = if t.status == Status::Flaky {
        "flakyFailure"
    } else {
        "rerunFailure"
    };
    for a in t
        .attempts
        .iter()
        .take(last)
        .filter(|a| a.status != Status::Pass)
    {
        let _ = write!(
            s,
            "      <{tag} message=\"{}\" type=\"{}\" time=\"{:.3}\">",
            escape(&a.failures.join("; ")),
            error_type(a.status),
            a.duration_s
        );
        let _ = write!(
            s,
            "<system-out>{}</system-out>",
            escape_text(&format!(
                "run folder: {}",
                a.run_dir.as_deref().unwrap_or("-")
            ))
        );
        let _ = writeln!(
            s,
            "<stackTrace>{}</stackTrace></{tag}>",
            escape_text(&a.failures.join("\n"))
        );
    }
}

fn attr(e: &BytesStart, name: &str) -> Result<Option<String>, String> {
    for a in e.attributes() {
        let a = a.map_err(|e| e.to_string())?;
        if a.key.as_ref() == name.as_bytes() {
            return Ok(Some(
                a.unescape_value().map_err(|e| e.to_string())?.into_owned(),
            ));
        }
    }
    Ok(None)
}

fn num_attr(e: &BytesStart, name: &str) -> Result<f64, String> {
    Ok(attr(e, name)?.and_then(|t| t.parse().ok()).unwrap_or(0.0))
}

/// Read a JUnit report written by [`write`] back (for `rig test merge`).
/// Expectation details beyond the failure lines (`checks`) are not in the
/// XML and come back empty.
pub fn parse(xml: &str) -> Result<SuiteReport, String> {
    let mut reader = Reader::from_str(xml);
    let mut p = JunitReader::new();
    loop {
        let ev = reader
            .read_event()
            .map_err(|e| format!("at byte {}: {e}", reader.buffer_position()))?;
        match ev {
            Event::Start(ref e) => p.start(e, false)?,
            Event::Empty(ref e) => p.start(e, true)?,
            Event::Text(t) if p.text_of.is_some() => {
                p.text += &t.unescape().map_err(|e| e.to_string())?;
            }
            Event::End(ref e) => p.end(&String::from_utf8_lossy(e.name().as_ref())),
            Event::Eof => break,
            _ => {}
        }
    }
    p.finish()
}

/// The state of [`parse`] between two XML events.
struct JunitReader {
    report: SuiteReport,
    suites: usize,
    /// The `<testcase>` being read.
    case: Option<TestResult>,
    /// The element whose text is being read, and its text so far.
    text_of: Option<String>,
    text: String,
    /// A `<flakyFailure>` / `<rerunFailure>` being read: an earlier try.
    pending: Option<(String, Attempt)>,
    /// Inside the current testcase's `<properties>`.
    in_case_props: bool,
}

impl JunitReader {
    fn new() -> Self {
        JunitReader {
            report: SuiteReport {
                format: FORMAT.into(),
                partition: None,
                merged_partitions: vec![],
                suite_size: 0,
                mode_override: None,
                started_utc: String::new(),
                duration_s: 0.0,
                counts: Counts::default(),
                tests: vec![],
            },
            suites: 0,
            case: None,
            text_of: None,
            text: String::new(),
            pending: None,
            in_case_props: false,
        }
    }

    /// An opening (or empty) element.
    fn start(&mut self, e: &BytesStart, empty: bool) -> Result<(), String> {
        let tag = String::from_utf8_lossy(e.name().as_ref()).into_owned();
        match tag.as_str() {
            "testsuite" => {
                self.suites += 1;
                self.report.duration_s += num_attr(e, "time")?;
                if self.report.started_utc.is_empty() {
                    self.report.started_utc = attr(e, "timestamp")?.unwrap_or_default();
                }
            }
            "testcase" => {
                self.case = Some(test_case(e)?);
                if empty {
                    self.report.tests.extend(self.case.take());
                }
            }
            "properties" if self.case.is_some() => self.in_case_props = true,
            "property" => self.property(
                attr(e, "name")?.unwrap_or_default(),
                attr(e, "value")?.unwrap_or_default(),
            ),
            "failure" | "error" | "skipped" => {
                if let Some(t) = &mut self.case {
                    t.status = match tag.as_str() {
                        "failure" => Status::Fail,
                        "error" => status_of_type(attr(e, "type")?.as_deref(), Status::Error),
                        _ => Status::Skip,
                    };
                    if tag == "skipped" {
                        t.failures = attr(e, "message")?
                            .into_iter()
                            .filter(|m| !m.is_empty())
                            .collect();
                    }
                }
                if !empty && tag != "skipped" {
                    self.read_text_of(tag);
                }
            }
            "flakyFailure" | "rerunFailure" => {
                if let Some(t) = &mut self.case {
                    if tag == "flakyFailure" {
                        t.status = Status::Flaky;
                    }
                }
                let status = status_of_type(attr(e, "type")?.as_deref(), Status::Fail);
                let failures = attr(e, "message")?
                    .map(|m| m.split("; ").map(String::from).collect())
                    .unwrap_or_default();
                self.pending = Some((
                    tag,
                    Attempt {
                        status,
                        duration_s: num_attr(e, "time")?,
                        run_dir: None,
                        failures,
                    },
                ));
            }
            "system-out" | "stackTrace" => self.read_text_of(tag),
            _ => {}
        }
        Ok(())
    }

    fn read_text_of(&mut self, tag: String) {
        self.text_of = Some(tag);
        self.text.clear();
    }

    /// The text read, one entry per non-empty line.
    fn lines(&self) -> Vec<String> {
        self.text
            .lines()
            .map(String::from)
            .filter(|l| !l.is_empty())
            .collect()
    }

    /// A `<property>`: the test's (inside its `<properties>`) or the suite's.
    fn property(&mut self, name: String, value: String) {
        let report = &mut self.report;
        match (&mut self.case, self.in_case_props) {
            (Some(t), true) => match name.as_str() {
                "index" => t.index = value.parse().unwrap_or(0),
                "scenario" => t.scenario = value,
                "controller" => t.controller = value,
                "mode" => t.mode = value,
                "run_dir" => t.run_dir = Some(value),
                m if m.starts_with("metrics.") => {
                    let v = serde_json::from_str::<Value>(&value).unwrap_or(Value::String(value));
                    if let Value::Object(o) = &mut t.metrics {
                        o.insert(m["metrics.".len()..].to_string(), v);
                    }
                }
                _ => {}
            },
            _ => match name.as_str() {
                "suite_size" => report.suite_size += value.parse::<usize>().unwrap_or(0),
                "partition" | "merged_partition" => report
                    .merged_partitions
                    .extend(value.parse::<Partition>().ok()),
                "mode_override" => report.mode_override = Some(value),
                _ => {}
            },
        }
    }

    /// A closing element.
    fn end(&mut self, tag: &str) {
        match tag {
            "properties" => self.in_case_props = false,
            "failure" | "error" => {
                let lines = self.lines();
                if let Some(t) = &mut self.case {
                    t.failures = lines;
                }
                self.text_of = None;
            }
            "system-out" => {
                let dir = self
                    .text
                    .lines()
                    .find_map(|l| l.strip_prefix("run folder: "))
                    .filter(|d| *d != "-")
                    .map(String::from);
                match (&mut self.pending, &mut self.case) {
                    (Some((_, a)), _) => a.run_dir = dir,
                    (None, Some(t)) => t.run_dir = t.run_dir.take().or(dir),
                    _ => {}
                }
                self.text_of = None;
            }
            "stackTrace" => {
                let lines = self.lines();
                if let Some((_, a)) = &mut self.pending {
                    a.failures = lines;
                }
                self.text_of = None;
            }
            "flakyFailure" | "rerunFailure" => {
                if let (Some((_, a)), Some(t)) = (self.pending.take(), &mut self.case) {
                    t.attempts.push(a);
                }
            }
            "testcase" => {
                if let Some(mut t) = self.case.take() {
                    // The last try is the testcase itself.
                    if t.status != Status::Skip {
                        let last_status = if t.status == Status::Flaky {
                            Status::Pass
                        } else {
                            t.status
                        };
                        t.attempts.push(Attempt {
                            status: last_status,
                            duration_s: 0.0,
                            run_dir: t.run_dir.clone(),
                            failures: t.failures.clone(),
                        });
                    }
                    self.report.tests.push(t);
                }
            }
            _ => {}
        }
    }

    fn finish(mut self) -> Result<SuiteReport, String> {
        if self.suites == 0 {
            return Err("no <testsuite> element".into());
        }
        let report = &mut self.report;
        if report.merged_partitions.len() == 1 && self.suites == 1 {
            report.partition = report.merged_partitions.pop();
        }
        report.counts = Counts::of(&report.tests);
        Ok(self.report)
    }
}

/// A `<testcase>`'s own attributes; the rest comes from its children.
fn test_case(e: &BytesStart) -> Result<TestResult, String> {
    let id = match attr(e, "file")? {
        Some(f) => f,
        None => format!(
            "{}.{}",
            attr(e, "classname")?.unwrap_or_default(),
            attr(e, "name")?.unwrap_or_default()
        ),
    };
    Ok(TestResult {
        id,
        index: 0,
        scenario: attr(e, "name")?.unwrap_or_default(),
        controller: String::new(),
        mode: String::new(),
        status: Status::Pass,
        duration_s: num_attr(e, "time")?,
        run_dir: None,
        failures: vec![],
        checks: vec![],
        metrics: Value::Object(Default::default()),
        attempts: vec![],
        worst_margin: None,
        margins: vec![],
        against: None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rig_run::expect::{Check, CheckStatus};

    fn result(id: &str, status: Status, failures: &[&str]) -> TestResult {
        TestResult {
            id: id.into(),
            index: 3,
            scenario: "tip-in".into(),
            controller: "linear".into(),
            mode: "lockstep".into(),
            status,
            duration_s: 1.25,
            run_dir: Some(format!("runs/t/{id}")),
            failures: failures.iter().map(|s| s.to_string()).collect(),
            checks: vec![Check {
                expectation: "metrics.x < 1".into(),
                measured: Value::from(2.0),
                status: CheckStatus::Fail,
                message: "measured 2".into(),
            }],
            metrics: serde_json::json!({"accel_p2p_first_mps2": 0.125, "shuffle_freq_hz": null}),
            attempts: if status == Status::Skip {
                vec![]
            } else {
                vec![Attempt {
                    status,
                    duration_s: 1.25,
                    run_dir: Some(format!("runs/t/{id}")),
                    failures: failures.iter().map(|s| s.to_string()).collect(),
                }]
            },
            worst_margin: None,
            margins: vec![],
            against: None,
        }
    }

    fn report(tests: Vec<TestResult>) -> SuiteReport {
        SuiteReport {
            format: FORMAT.into(),
            partition: Some(Partition { k: 2, n: 3 }),
            merged_partitions: vec![],
            suite_size: 9,
            mode_override: Some("lockstep".into()),
            started_utc: "2026-12-15T00:00:00Z".into(),
            duration_s: 4.5,
            counts: Counts::of(&tests),
            tests,
        }
    }

    #[test]
    fn escapes_markup_and_control_characters() {
        assert_eq!(
            escape("a<b & \"c\" 'd'>"),
            "a&lt;b &amp; &quot;c&quot; &apos;d&apos;&gt;"
        );
        assert_eq!(escape("x\u{1}y\nz"), "x\u{FFFD}y&#10;z");
    }

    #[test]
    fn round_trips_through_xml() {
        let mut flaky = result("rigs/hil/b <&> \"q\".toml", Status::Flaky, &[]);
        flaky.attempts = vec![
            Attempt {
                status: Status::Fail,
                duration_s: 1.0,
                run_dir: Some("runs/b-1".into()),
                failures: vec![
                    "timing.plant.deadline_misses <= 10: measured 12".into(),
                    "faults == []: measured [\"x\"] (missing \"a\"; unexpected \"x\")".into(),
                ],
            },
            Attempt {
                status: Status::Pass,
                duration_s: 0.0,
                run_dir: flaky.run_dir.clone(),
                failures: vec![],
            },
        ];
        let r = report(vec![
            result(
                "rigs/hil/a.toml",
                Status::Fail,
                &[
                    "metrics.accel_p2p_first_mps2 < 0.2: measured 0.31",
                    "faults == []: measured [\"failsafe\"] (unexpected \"failsafe\")",
                ],
            ),
            flaky,
            result(
                "c.toml",
                Status::Error,
                &["the rig did not come up: <plant-rt> exited"],
            ),
            result(
                "d.toml",
                Status::Skip,
                &["--kill needs realtime or lockstep"],
            ),
            result("e.toml", Status::Pass, &[]),
        ]);
        let xml = write(&r);
        let back = parse(&xml).unwrap_or_else(|e| panic!("{e}\n{xml}"));
        assert_eq!(back.counts, r.counts);
        assert_eq!(back.partition, r.partition);
        assert_eq!(back.suite_size, 9);
        assert_eq!(back.tests.len(), r.tests.len());
        for (a, b) in r.tests.iter().zip(&back.tests) {
            assert_eq!(
                (&a.id, a.status, &a.failures, &a.run_dir),
                (&b.id, b.status, &b.failures, &b.run_dir),
                "{xml}"
            );
            assert_eq!(
                (&a.scenario, &a.controller, &a.mode, a.index),
                (&b.scenario, &b.controller, &b.mode, b.index)
            );
            assert_eq!(a.metrics, b.metrics);
            assert_eq!(a.attempts.len(), b.attempts.len());
            for (x, y) in a.attempts.iter().zip(&b.attempts) {
                assert_eq!(
                    (x.status, &x.failures, &x.run_dir),
                    (y.status, &y.failures, &y.run_dir)
                );
            }
        }
        assert!(xml.contains(
            "<failure message=\"metrics.accel_p2p_first_mps2 &lt; 0.2: measured 0.31; faults"
        ));
    }

    #[test]
    fn rejects_what_is_not_junit() {
        assert!(parse("<html></html>").is_err());
        assert!(parse("<testsuite><testcase></testsuite>").is_err());
    }
}
