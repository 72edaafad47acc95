//! A numeric bound (`< x`, `a..b`, `x +- tol`, …) and one bound on one
//! figure of summary.json.

use std::fmt;

use serde::{Deserialize, Serialize};

/// A numeric bound.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "op", rename_all = "snake_case")]
pub enum Bound {
    Lt {
        value: f64,
    },
    Le {
        value: f64,
    },
    Gt {
        value: f64,
    },
    Ge {
        value: f64,
    },
    Eq {
        value: f64,
    },
    Ne {
        value: f64,
    },
    /// Inclusive.
    Range {
        low: f64,
        high: f64,
    },
    Approx {
        value: f64,
        tol: f64,
    },
}

impl Bound {
    pub fn parse(text: &str) -> Result<Bound, String> {
        let t = text.trim();
        let num = |s: &str| -> Result<f64, String> {
            let s = s.trim();
            let v: f64 = s
                .parse()
                .map_err(|_| format!("malformed bound \"{text}\": \"{s}\" is not a number"))?;
            if v.is_finite() {
                Ok(v)
            } else {
                Err(format!("malformed bound \"{text}\": must be finite"))
            }
        };
        for (op, make) in [
            ("<=", (|v| Bound::Le { value: v }) as fn(f64) -> Bound),
            (">=", |v| Bound::Ge { value: v }),
            ("==", |v| Bound::Eq { value: v }),
            ("!=", |v| Bound::Ne { value: v }),
            ("<", |v| Bound::Lt { value: v }),
            (">", |v| Bound::Gt { value: v }),
        ] {
            if let Some(rest) = t.strip_prefix(op) {
                return num(rest).map(make);
            }
        }
        for sep in ["+-", "±"] {
            if let Some((v, tol)) = t.split_once(sep) {
                let (value, tol) = (num(v)?, num(tol)?);
                if tol < 0.0 {
                    return Err(format!("bound \"{text}\": the tolerance must be >= 0"));
                }
                return Ok(Bound::Approx { value, tol });
            }
        }
        if let Some((lo, hi)) = t.strip_prefix("in ").unwrap_or(t).split_once("..") {
            let (low, high) = (num(lo)?, num(hi)?);
            if low > high {
                return Err(format!("bound \"{text}\": empty range"));
            }
            return Ok(Bound::Range { low, high });
        }
        match t.parse::<f64>() {
            Ok(v) if v.is_finite() => Ok(Bound::Eq { value: v }),
            _ => Err(format!("malformed bound \"{text}\" (expected < x, <= x, > x, >= x, == x, != x, a..b or x +- tol)")),
        }
    }

    pub fn holds(&self, x: f64) -> bool {
        match *self {
            Bound::Lt { value } => x < value,
            Bound::Le { value } => x <= value,
            Bound::Gt { value } => x > value,
            Bound::Ge { value } => x >= value,
            Bound::Eq { value } => x == value,
            Bound::Ne { value } => x != value,
            Bound::Range { low, high } => (low..=high).contains(&x),
            Bound::Approx { value, tol } => (x - value).abs() <= tol,
        }
    }

    /// Robustness of `x` against this bound, in the figure's unit: how far
    /// inside (> 0) or outside (< 0) of it `x` lies. A strict bound met with
    /// equality and an equality missed are negative; `==` met is 0 and `!=`
    /// met is the distance. The sign says what [`Bound::holds`] says except
    /// at a strict bound's edge (0 there, and failing).
    pub fn margin(&self, x: f64) -> f64 {
        match *self {
            Bound::Lt { value } | Bound::Le { value } => value - x,
            Bound::Gt { value } | Bound::Ge { value } => x - value,
            Bound::Eq { value } => -(x - value).abs(),
            Bound::Ne { value } => (x - value).abs(),
            Bound::Range { low, high } => (x - low).min(high - x),
            Bound::Approx { value, tol } => tol - (x - value).abs(),
        }
    }

    /// The scale margins of this bound are compared at (so a margin of 0.1
    /// m/s² and one of 3 deadline misses can be ranked): the bound's own
    /// size, or 1 for a bound at 0.
    pub fn scale(&self) -> f64 {
        let s = match *self {
            Bound::Lt { value }
            | Bound::Le { value }
            | Bound::Gt { value }
            | Bound::Ge { value }
            | Bound::Eq { value }
            | Bound::Ne { value } => value.abs(),
            Bound::Range { low, high } => 0.5 * (high - low),
            Bound::Approx { value, tol } => tol.max(value.abs() * 1e-3),
        };
        if s > 0.0 && s.is_finite() {
            s
        } else {
            1.0
        }
    }
}

impl fmt::Display for Bound {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Bound::Lt { value } => write!(f, "< {value}"),
            Bound::Le { value } => write!(f, "<= {value}"),
            Bound::Gt { value } => write!(f, "> {value}"),
            Bound::Ge { value } => write!(f, ">= {value}"),
            Bound::Eq { value } => write!(f, "== {value}"),
            Bound::Ne { value } => write!(f, "!= {value}"),
            Bound::Range { low, high } => write!(f, "in {low}..{high}"),
            Bound::Approx { value, tol } => write!(f, "{value} +- {tol}"),
        }
    }
}

/// One bound on one figure of summary.json.
#[derive(Debug, Clone, PartialEq)]
pub struct FigureBound {
    /// The key as written in the file.
    pub key: String,
    /// The dotted path into summary.json.
    pub path: String,
    pub bound: Bound,
}
