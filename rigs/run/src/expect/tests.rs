//! The expectation parser and checker: bounds, keys against the summary
//! schema, errors naming the key, checks against summaries, `[test]`.

use std::path::Path;

use serde_json::Value;

use super::*;
use crate::spec::{Mode, SpecError};

fn parse(text: &str) -> Result<Expectations, SpecError> {
    let t: toml::Table = toml::from_str(text).unwrap();
    Expectations::parse("t.toml", Path::new("."), &t, true)
}

#[test]
fn margins_are_signed_distances_to_the_bound() {
    let m = |b: &str, x: f64| Bound::parse(b).unwrap().margin(x);
    assert_eq!(m("< 0.2", 0.15), 0.2 - 0.15);
    assert_eq!(m("< 0.2", 0.3), 0.2 - 0.3);
    assert_eq!(m(">= 5", 7.0), 2.0);
    assert_eq!(m("1..3", 1.5), 0.5);
    assert_eq!(m("1..3", 3.5), -0.5);
    assert_eq!(m("2 +- 0.5", 2.25), 0.25);
    assert_eq!(m("== 4", 4.0), 0.0);
    assert_eq!(m("== 4", 5.0), -1.0);
    assert_eq!(m("!= 4", 5.0), 1.0);
    // The sign agrees with `holds` away from the edges.
    for (b, x) in [
        ("< 0.2", 0.1),
        ("< 0.2", 0.25),
        ("1..3", 0.0),
        ("2 +- 0.5", 3.0),
    ] {
        let bound = Bound::parse(b).unwrap();
        assert_eq!(bound.margin(x) > 0.0, bound.holds(x), "{b} at {x}");
    }
    assert_eq!(Bound::parse("<= 10").unwrap().scale(), 10.0);
    assert_eq!(Bound::parse("<= 0").unwrap().scale(), 1.0);
    assert_eq!(Bound::parse("1..3").unwrap().scale(), 1.0);
}

#[test]
fn bounds_parse_and_hold() {
    let cases = [
        ("< 0.2", 0.1, true),
        ("< 0.2", 0.2, false),
        ("<= 10", 10.0, true),
        ("> 1", 1.0, false),
        (">=1", 1.0, true),
        ("== 0", 0.0, true),
        ("!= 0", 0.0, false),
        ("0.1..0.3", 0.3, true),
        ("0.1..0.3", 0.31, false),
        ("1.2 +- 0.1", 1.29, true),
        ("1.2 ± 0.1", 1.31, false),
        ("3", 3.0, true),
        ("-1e-3 .. 2e-3", 0.0, true),
        ("in 1..2", 1.5, true),
    ];
    for (text, x, want) in cases {
        let b = Bound::parse(text).unwrap_or_else(|e| panic!("{text}: {e}"));
        assert_eq!(b.holds(x), want, "{text} with {x}");
        assert_eq!(
            Bound::parse(&b.to_string()).map(|b2| b2.holds(x)),
            Ok(want),
            "Display of {text} parses back"
        );
    }
    for bad in ["", "<", "< abc", "~ 3", "3..1", "1 +- -1", "< inf", "<< 2"] {
        assert!(Bound::parse(bad).is_err(), "{bad:?} should be malformed");
    }
}

#[test]
fn keys_resolve_against_the_summary_schema() {
    let e = parse(
        r#"
        accel_p2p_first_mps2 = "< 0.2"
        "timing.plant.deadline_misses" = "<= 10"
        "timing.e2e_latency_us.p99" = "< 5000"
        timing.controller.cycles = ">= 1"
        "trace.dropped" = 0
        lockup_time_s = "< 1.5"
        final_slip_rad_s = "< 1"
        engine_flare_rad_s = "< 50"
        faults = ["failsafe"]
        warnings = []
    "#,
    )
    .unwrap();
    let paths: Vec<&str> = e.bounds.iter().map(|b| b.path.as_str()).collect();
    assert_eq!(
        paths,
        [
            "metrics.accel_p2p_first_mps2",
            "metrics.engine_flare_rad_s",
            "metrics.final_slip_rad_s",
            "metrics.lockup_time_s",
            "timing.controller.cycles",
            "timing.e2e_latency_us.p99",
            "timing.plant.deadline_misses",
            "trace.dropped",
        ]
    );
    assert_eq!(e.faults, ["failsafe"]);
    assert_eq!(e.warnings, WarningRule::Exactly(vec![]));
    assert_eq!(e.outcome, "completed");
}

#[test]
fn bad_expectations_name_the_key() {
    let cases = [
        (
            "accel_p2p_frist_mps2 = \"< 0.2\"",
            "expect.accel_p2p_frist_mps2",
            "did you mean metrics.accel_p2p_first_mps2",
        ),
        (
            "\"timing.plant.misses\" = \"< 1\"",
            "expect.timing.plant.misses",
            "unknown key",
        ),
        (
            "\"timing.e2e_latency_us\" = \"< 1\"",
            "expect.timing.e2e_latency_us",
            "timing.e2e_latency_us.p99",
        ),
        ("scenario = \"< 1\"", "expect.scenario", "not a number"),
        (
            "accel_p2p_first_mps2 = \"about 3\"",
            "expect.accel_p2p_first_mps2",
            "malformed bound",
        ),
        (
            "accel_p2p_first_mps2 = true",
            "expect.accel_p2p_first_mps2",
            "expected a bound",
        ),
        ("outcome = \"fine\"", "expect.outcome", "completed"),
        ("faults = \"failsafe\"", "expect.faults", "array of strings"),
        (
            "faults = [\"failsaf\"]",
            "expect.faults",
            "unknown fault kind \"failsaf\"",
        ),
        (
            "allow_faults = [\"kill\"]",
            "expect.allow_faults",
            "known: died, killed",
        ),
        (
            "warnings = []\nallow_warnings = []",
            "expect.allow_warnings",
            "not both",
        ),
        (
            "golden = \"nope/missing.rrd\"",
            "expect.golden",
            "no such file",
        ),
        (
            "golden = { path = \"x.rrd\", tol = 1 }",
            "expect.golden.tol",
            "unknown key",
        ),
        (
            "allow_warnings = [\"limit-cycles\"]",
            "expect.allow_warnings",
            "unknown warning kind",
        ),
    ];
    for (text, key, reason) in cases {
        let e = parse(text).expect_err(text);
        assert_eq!(e.file, "t.toml");
        assert_eq!(e.key, key, "{text}: {e}");
        assert!(e.reason.contains(reason), "{text}: {e}");
        assert!(!e.to_string().contains('\n'));
    }
}

fn summary(mode: &str) -> Value {
    serde_json::json!({
        "outcome": "completed", "mode": mode,
        "metrics": { "accel_p2p_first_mps2": 0.15, "shuffle_freq_hz": null },
        "timing": if mode == "inprocess" { Value::Null } else { serde_json::json!({"plant": {"deadline_misses": 12}}) },
        "faults": [ {"kind": "killed"}, {"kind": "failsafe"}, {"kind": "failsafe"} ],
        "warnings": [ {"kind": "limit-cycle", "detail": "x"} ],
    })
}

fn statuses(e: &Expectations, s: &Value) -> Vec<(String, CheckStatus)> {
    e.check(s)
        .into_iter()
        .map(|c| (c.expectation, c.status))
        .collect()
}

#[test]
fn checks_against_a_summary() {
    let e = parse(
        r#"
        accel_p2p_first_mps2 = "< 0.2"
        shuffle_freq_hz = "< 3"
        "timing.plant.deadline_misses" = "<= 10"
        faults = ["failsafe"]
        allow_faults = ["killed"]
        allow_warnings = ["limit-cycle"]
    "#,
    )
    .unwrap();
    let checks = e.check(&summary("lockstep"));
    let by = |x: &str| {
        checks
            .iter()
            .find(|c| c.expectation.starts_with(x))
            .unwrap_or_else(|| panic!("{x}: {checks:#?}"))
    };
    assert_eq!(by("outcome").status, CheckStatus::Pass);
    assert_eq!(by("faults").status, CheckStatus::Pass, "{:?}", by("faults"));
    assert_eq!(by("warnings").status, CheckStatus::Pass);
    assert_eq!(by("metrics.accel_p2p_first_mps2").status, CheckStatus::Pass);
    let null = by("metrics.shuffle_freq_hz");
    assert_eq!(null.status, CheckStatus::Fail);
    assert!(null.message.contains("is null"), "{null:?}");
    let misses = by("timing.plant.deadline_misses");
    assert_eq!(
        (misses.status, misses.measured.clone()),
        (CheckStatus::Fail, Value::from(12))
    );
    assert_eq!(
        misses.describe(),
        "timing.plant.deadline_misses <= 10: measured 12"
    );
    // Inprocess: no timing, so the timing bound is not applicable.
    let checks = e.check(&summary("inprocess"));
    assert_eq!(
        checks
            .iter()
            .find(|c| c.expectation.starts_with("timing."))
            .unwrap()
            .status,
        CheckStatus::Skip
    );

    let strict = parse("faults = [\"failsafe\"]\nwarnings = []").unwrap();
    let st = statuses(&strict, &summary("lockstep"));
    assert!(
        st.contains(&("faults == [\"failsafe\"]".into(), CheckStatus::Fail)),
        "{st:?}"
    );
    assert!(
        st.contains(&("warnings == []".into(), CheckStatus::Fail)),
        "{st:?}"
    );
    let halted = parse("outcome = \"halted\"").unwrap();
    assert_eq!(
        halted.check(&summary("lockstep"))[0].status,
        CheckStatus::Fail
    );
}

/// A run whose external ECU was refused fails a default `[expect]`
/// (outcome and faults), and can be expected on purpose.
#[test]
fn a_refused_external_run_fails_the_default_expectations() {
    let refused = serde_json::json!({
        "outcome": "refused", "mode": "lockstep", "metrics": {},
        "faults": [ {"kind": "failsafe"}, {"kind": "external-refused"} ],
        "warnings": [],
    });
    let default = parse("accel_p2p_first_mps2 = \"< 9\"").unwrap();
    let st = statuses(&default, &refused);
    assert!(
        st.contains(&("outcome == completed".into(), CheckStatus::Fail)),
        "{st:?}"
    );
    assert!(
        st.iter()
            .any(|(e, s)| e.starts_with("faults") && *s == CheckStatus::Fail),
        "{st:?}"
    );
    let expected = parse(
        "outcome = \"refused\"\nfaults = [\"failsafe\", \"external-refused\"]\nwarnings = []",
    )
    .unwrap();
    let st = statuses(&expected, &refused);
    assert!(st.iter().all(|(_, s)| *s != CheckStatus::Fail), "{st:?}");
}

#[test]
fn test_options_validate() {
    let t = |s: &str| TestOptions::parse("t.toml", Some(&toml::from_str(s).unwrap()));
    assert_eq!(
        t("mode = \"lockstep\"\nkill = \"controller@6.05\"")
            .unwrap()
            .mode(),
        Mode::Lockstep
    );
    assert_eq!(
        TestOptions::parse("t.toml", None).unwrap().mode(),
        Mode::Realtime
    );
    for (text, key) in [
        ("mode = \"fast\"", "test.mode"),
        ("kill = \"ecu@1\"", "test.kill"),
        ("kill = \"controller@-1\"", "test.kill"),
        ("mode = \"inprocess\"\nkill = \"controller@1\"", "test.kill"),
        ("restart_after = 0.5", "test.restart_after"),
        ("on_death = \"panic\"", "test.on_death"),
        ("retries = 3", "test.retries"),
    ] {
        assert_eq!(t(text).expect_err(text).key, key, "{text}");
    }
}
