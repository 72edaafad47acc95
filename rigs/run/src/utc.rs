//! UTC wall-clock time stamps for run folder names, without libc's
//! `gmtime_r` (no `unsafe`, no time-zone database).

use std::time::{SystemTime, UNIX_EPOCH};

/// The current time as `YYYYMMDD-hhmmss` (UTC).
pub fn now_timestamp() -> String {
    let secs = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map(|d| d.as_secs())
        .unwrap_or(0);
    timestamp(secs)
}

/// `YYYYMMDD-hhmmss` of `secs` since the Unix epoch, in UTC (no leap
/// seconds, like POSIX time). The date is Howard Hinnant's `civil_from_days`.
pub fn timestamp(secs: u64) -> String {
    let days = (secs / 86_400) as i64;
    let second_of_day = secs % 86_400;
    let z = days + 719_468; // days since 0000-03-01
    let era = z.div_euclid(146_097);
    let day_of_era = z.rem_euclid(146_097); // 0..=146096
    let year_of_era =
        (day_of_era - day_of_era / 1460 + day_of_era / 36_524 - day_of_era / 146_096) / 365;
    let day_of_year = day_of_era - (365 * year_of_era + year_of_era / 4 - year_of_era / 100);
    let mp = (5 * day_of_year + 2) / 153; // month from March = 0
    let day = day_of_year - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = year_of_era + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}{month:02}{day:02}-{:02}{:02}{:02}",
        second_of_day / 3600,
        second_of_day / 60 % 60,
        second_of_day % 60
    )
}

#[cfg(test)]
mod tests {
    use super::timestamp;

    /// Reference values from Python's `datetime.fromtimestamp(s, UTC)`.
    #[test]
    fn matches_known_utc_dates() {
        for (secs, want) in [
            (0, "19700101-000000"),
            (951_782_400, "20000229-000000"),
            (1_709_208_000, "20240229-120000"),
            (1_765_728_963, "20251214-161603"),
            (4_102_444_799, "20991231-235959"),
        ] {
            assert_eq!(timestamp(secs), want, "{secs}");
        }
    }

    #[test]
    fn now_has_the_folder_name_shape() {
        let t = super::now_timestamp();
        assert_eq!(t.len(), 15, "{t}");
        assert_eq!(&t[8..9], "-");
        assert!(t.starts_with("20"), "{t}");
    }
}
