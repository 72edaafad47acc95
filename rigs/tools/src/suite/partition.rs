//! `--partition K/N`: a deterministic slice of a suite for one of N machines.
//!
//! As nextest's `count:K/N`: the tests are sorted, and test i (0-based) goes
//! to slice `i mod N + 1`. The N slices are disjoint and together the whole
//! suite, and each slice gets every N-th test, so slow tests that sit next to
//! each other in sorted order are spread over the machines.

use std::fmt;
use std::str::FromStr;

#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Partition {
    /// 1-based slice number.
    pub k: usize,
    pub n: usize,
}

impl FromStr for Partition {
    type Err = String;

    fn from_str(s: &str) -> Result<Partition, String> {
        let t = s.trim().strip_prefix("count:").unwrap_or(s.trim());
        let (k, n) = t
            .split_once('/')
            .ok_or_else(|| format!("expected K/N (e.g. 2/4), got \"{s}\""))?;
        let (k, n): (usize, usize) = match (k.trim().parse(), n.trim().parse()) {
            (Ok(k), Ok(n)) => (k, n),
            _ => {
                return Err(format!(
                    "expected K/N with whole numbers (e.g. 2/4), got \"{s}\""
                ))
            }
        };
        if n == 0 || k == 0 || k > n {
            return Err(format!("need 1 <= K <= N, got \"{s}\""));
        }
        Ok(Partition { k, n })
    }
}

impl fmt::Display for Partition {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}/{}", self.k, self.n)
    }
}

impl Partition {
    /// Whether the test at `index` of the sorted suite is in this slice.
    pub fn contains(&self, index: usize) -> bool {
        index % self.n == self.k - 1
    }

    /// This slice of `items` (already in suite order).
    pub fn select<T: Clone>(&self, items: &[T]) -> Vec<T> {
        items
            .iter()
            .enumerate()
            .filter(|(i, _)| self.contains(*i))
            .map(|(_, t)| t.clone())
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn parses() {
        assert_eq!("2/4".parse(), Ok(Partition { k: 2, n: 4 }));
        assert_eq!("count:1/1".parse(), Ok(Partition { k: 1, n: 1 }));
        for bad in ["0/3", "4/3", "1/0", "1", "a/b", "1/2/3", "-1/2"] {
            assert!(bad.parse::<Partition>().is_err(), "{bad}");
        }
        assert_eq!(Partition { k: 3, n: 7 }.to_string(), "3/7");
    }

    #[test]
    fn round_robin_by_index() {
        let p = Partition { k: 2, n: 3 };
        assert_eq!(
            p.select(&["a", "b", "c", "d", "e", "f", "g"]),
            vec!["b", "e"]
        );
    }

    proptest! {
        /// The N slices are disjoint, cover the suite, keep its order and
        /// differ in size by at most one.
        #[test]
        fn slices_are_disjoint_and_cover(len in 0usize..200, n in 1usize..20) {
            let suite: Vec<usize> = (0..len).collect();
            let slices: Vec<Vec<usize>> = (1..=n).map(|k| Partition { k, n }.select(&suite)).collect();
            let mut all: Vec<usize> = slices.iter().flatten().copied().collect();
            prop_assert_eq!(all.len(), len, "disjoint: no test in two slices");
            all.sort();
            prop_assert_eq!(&all, &suite, "covering: every test in some slice");
            for s in &slices {
                prop_assert!(s.windows(2).all(|w| w[0] < w[1]));
                prop_assert!(s.len() == len / n || s.len() == len / n + 1);
            }
        }
    }
}
