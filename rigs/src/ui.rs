//! What the user sees while the rig works: progress bars and the time
//! stamps of default output folders.

use indicatif::{ProgressBar, ProgressStyle};

/// A progress bar `"{what} [####   ] pos/len msg"`.
pub fn progress_bar(len: u64, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template("{prefix} [{bar:40}] {pos}/{len} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    pb.set_prefix(what.to_string());
    pb
}

/// UTC timestamp for folder names, e.g. `20261214-161603`.
pub fn timestamp() -> String {
    crate::utc::now_timestamp()
}
