//! What the user sees while the rig works: progress bars and the time
//! stamps of default output folders.

use indicatif::{ProgressBar, ProgressStyle};

/// A progress bar `"{what} [####   ] pos/len elapsed, ETA eta  msg"`.
pub fn progress_bar(len: u64, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template("{prefix} [{bar:40}] {pos}/{len} {elapsed}, ETA {eta}  {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    pb.set_prefix(what.to_string());
    pb
}

/// The suite's line: counts so far and what runs now.
pub fn suite_progress(passed: usize, failed: usize, now: &str) -> String {
    format!("{passed} passed, {failed} not passed; {now}")
}

/// A run's line: simulated time reached of the scenario's.
pub fn run_progress(sim_s: f64, total_s: f64) -> String {
    format!("t = {sim_s:.1} / {total_s:.1} s simulated")
}

/// UTC timestamp for folder names, e.g. `20261214-161603`.
pub fn timestamp() -> String {
    crate::utc::now_timestamp()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn progress_lines_say_counts_and_simulated_time() {
        assert_eq!(
            suite_progress(3, 1, "running rt.toml (realtime)"),
            "3 passed, 1 not passed; running rt.toml (realtime)"
        );
        assert_eq!(run_progress(3.25, 3600.0), "t = 3.2 / 3600.0 s simulated");
    }
}
