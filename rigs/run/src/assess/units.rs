//! Units in assessments: a value written with a unit (`"0.1 m/s²"`,
//! `"6300 rpm"`, `"300 ms"`) becomes a number in the signal's own unit (the
//! schema's, `bus/core/src/signals.rs`), or is refused when the units do not fit.

/// `(written, schema unit, factor)`: a value in `written` times `factor` is
/// in the schema unit. The schema's own spelling (factor 1) is always accepted.
const CONVERSIONS: &[(&str, &str, f64)] = &[
    ("m/s^2", "m/s²", 1.0),
    ("m/s2", "m/s²", 1.0),
    ("rpm", "rad/s", std::f64::consts::PI / 30.0),
    ("km/h", "m/s", 1.0 / 3.6),
    ("kN", "N", 1e3),
    ("N·m", "Nm", 1.0),
    ("N*m", "Nm", 1.0),
    ("kJ", "J", 1e3),
    ("deg", "rad", std::f64::consts::PI / 180.0),
    ("ms", "s", 1e-3),
    ("us", "µs", 1.0),
    ("ms", "µs", 1e3),
    ("s", "µs", 1e6),
];

/// Whether a schema unit is a dimension (needs a unit on every bound) or a
/// count, a flag or an enumeration (`-`, `0/1`, `0 idle|1 active|…`).
pub fn has_dimension(unit: &str) -> bool {
    !(unit == "-" || unit == "0/1" || unit.contains('|'))
}

/// The factor from `written` to the schema unit `unit`, if they fit.
pub fn factor(written: &str, unit: &str) -> Option<f64> {
    if written == unit {
        return Some(1.0);
    }
    CONVERSIONS
        .iter()
        .find(|(w, u, _)| *w == written && *u == unit)
        .map(|(_, _, f)| *f)
}

/// The units accepted for a schema unit, for error messages.
pub fn accepted(unit: &str) -> String {
    let mut v = vec![unit.to_string()];
    v.extend(
        CONVERSIONS
            .iter()
            .filter(|(_, u, _)| *u == unit)
            .map(|(w, _, _)| w.to_string()),
    );
    v.join(", ")
}

/// Splits `"0.1 m/s²"` into the number text and the unit text (empty when
/// none). The number is everything up to the first character that cannot
/// belong to a float.
pub fn split_number(text: &str) -> (&str, &str) {
    let t = text.trim();
    let mut end = 0;
    let b = t.as_bytes();
    while end < b.len() {
        let c = b[end] as char;
        let exp_sign = (c == '-' || c == '+') && end > 0 && matches!(b[end - 1], b'e' | b'E');
        if c.is_ascii_digit()
            || c == '.'
            || ((c == '-' || c == '+') && end == 0)
            || exp_sign
            || ((c == 'e' || c == 'E')
                && end > 0
                && b[..end].iter().any(u8::is_ascii_digit)
                && b.get(end + 1)
                    .is_some_and(|n| n.is_ascii_digit() || *n == b'-' || *n == b'+'))
        {
            end += 1;
        } else {
            break;
        }
    }
    (t[..end].trim(), t[end..].trim())
}

/// A number with a unit (`"0.1 m/s²"`) in the schema unit `unit`. Errors
/// (one phrase): not a number, no unit where the signal has one, a unit
/// that does not fit.
pub fn value_in(text: &str, unit: &str) -> Result<f64, String> {
    let (num, written) = split_number(text);
    let v: f64 = num
        .parse()
        .map_err(|_| format!("\"{text}\": not a number with a unit"))?;
    if !v.is_finite() {
        return Err(format!("\"{text}\": must be finite"));
    }
    if written.is_empty() {
        if has_dimension(unit) {
            return Err(format!(
                "\"{text}\" has no unit; the signal is in {unit}: write e.g. \"{num} {unit}\""
            ));
        }
        return Ok(v);
    }
    match factor(written, unit) {
        Some(f) => Ok(v * f),
        None if !has_dimension(unit) => Err(format!(
            "\"{text}\": unit {written} on a signal without a unit ({unit}): write the bare number"
        )),
        None => Err(format!(
            "\"{text}\": unit {written} does not fit the signal's unit {unit} (accepted: {})",
            accepted(unit)
        )),
    }
}

/// A duration (`"300 ms"`, `"1.5 s"`) in seconds; a unit is required.
pub fn seconds(text: &str) -> Result<f64, String> {
    let (num, written) = split_number(text);
    if written.is_empty() {
        return Err(format!(
            "\"{text}\" has no unit: write a duration such as \"{} s\" or \"{} ms\"",
            if num.is_empty() { "1.5" } else { num },
            if num.is_empty() { "300" } else { num }
        ));
    }
    value_in(text, "s")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_convert_into_the_schema_unit() {
        assert_eq!(value_in("0.1 m/s²", "m/s²"), Ok(0.1));
        assert_eq!(value_in("0.1m/s^2", "m/s²"), Ok(0.1));
        assert!((value_in("6300 rpm", "rad/s").unwrap() - 659.734).abs() < 1e-3);
        assert_eq!(value_in("4 kN", "N"), Ok(4000.0));
        assert_eq!(value_in("-1.5e-3 N", "N"), Ok(-1.5e-3));
        assert_eq!(value_in("1", "0/1"), Ok(1.0));
        assert_eq!(seconds("300 ms"), Ok(0.3));
        assert_eq!(seconds("1.5 s"), Ok(1.5));
    }

    #[test]
    fn unfit_units_are_refused_with_the_accepted_ones() {
        let e = value_in("0.1", "m/s²").unwrap_err();
        assert!(e.contains("no unit") && e.contains("0.1 m/s²"), "{e}");
        let e = value_in("0.1 N", "m/s²").unwrap_err();
        assert!(e.contains("does not fit") && e.contains("m/s^2"), "{e}");
        assert!(value_in("1 N", "0/1").is_err());
        assert!(value_in("abc N", "N").is_err());
        assert!(seconds("2").unwrap_err().contains("no unit"));
        assert!(seconds("2 Nm").is_err());
    }
}
