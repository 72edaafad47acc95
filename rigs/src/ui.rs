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
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    utc_timestamp(secs)
}

/// `secs` since the Unix epoch as `YYYYMMDD-HHMMSS` (UTC), by the
/// days-to-civil algorithm (H. Hinnant), so no libc call is needed.
pub fn utc_timestamp(secs: u64) -> String {
    let days = (secs / 86_400) as i64;
    let rem = secs % 86_400;
    let (h, m, s) = (rem / 3600, rem % 3600 / 60, rem % 60);
    // Shift the epoch to 0000-03-01 so leap days end each 400-year era.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097); // day of era [0, 146096]
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365; // [0, 399]
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100); // [0, 365]
    let mp = (5 * doy + 2) / 153; // month from March [0, 11]
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!("{year:04}{month:02}{day:02}-{h:02}{m:02}{s:02}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn utc_timestamps_match_known_dates() {
        assert_eq!(utc_timestamp(0), "19700101-000000");
        // 2000-02-29 (a leap day of a century year) 12:34:56.
        assert_eq!(utc_timestamp(951_827_696), "20000229-123456");
        // 2026-12-15 03:27:32, and the last second of 2024 (a leap year).
        assert_eq!(utc_timestamp(1_797_305_252), "20261215-032732");
        assert_eq!(utc_timestamp(1_735_689_599), "20241231-235959");
        assert_eq!(utc_timestamp(1_709_164_800), "20240229-000000");
    }
}
