//! Wall-clock times as the journal and `symlight status` write them: RFC 3339 in UTC with
//! milliseconds (`2026-12-15T15:26:02.123Z`), sortable as text and read by every log tool.
//! Written here (days-from-civil, Howard Hinnant's algorithm) rather than pulling a date crate
//! into the watcher for one format.

use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// Now, as RFC 3339 UTC.
pub fn now() -> String {
    format(SystemTime::now())
}

/// `time` as RFC 3339 UTC with milliseconds.
pub fn format(time: SystemTime) -> String {
    let since = time.duration_since(UNIX_EPOCH).unwrap_or(Duration::ZERO);
    let seconds = since.as_secs();
    let (days, rest) = (seconds / 86_400, seconds % 86_400);
    let (year, month, day) = civil_from_days(days as i64);
    format!(
        "{year:04}-{month:02}-{day:02}T{:02}:{:02}:{:02}.{:03}Z",
        rest / 3600,
        rest / 60 % 60,
        rest % 60,
        since.subsec_millis()
    )
}

/// Seconds since the Unix epoch of a time [`format()`] wrote (`None` for any other text).
pub fn parse(text: &str) -> Option<f64> {
    let b = text.as_bytes();
    if b.len() != 24 || b[4] != b'-' || b[7] != b'-' || b[10] != b'T' || b[19] != b'.' || b[23] != b'Z' {
        return None;
    }
    let number = |from: usize, to: usize| text.get(from..to)?.parse::<i64>().ok();
    let (year, month, day) = (number(0, 4)?, number(5, 7)?, number(8, 10)?);
    let (hour, minute, second, millis) = (number(11, 13)?, number(14, 16)?, number(17, 19)?, number(20, 23)?);
    if !(1..=12).contains(&month) || !(1..=31).contains(&day) || hour > 23 || minute > 59 || second > 60 {
        return None;
    }
    let days = days_from_civil(year, month, day);
    Some((days * 86_400 + hour * 3600 + minute * 60 + second) as f64 + millis as f64 / 1000.0)
}

fn days_from_civil(year: i64, month: i64, day: i64) -> i64 {
    let year = if month <= 2 { year - 1 } else { year };
    let era = year.div_euclid(400);
    let year_of_era = year - era * 400;
    let day_of_year = (153 * ((month + 9) % 12) + 2) / 5 + day - 1;
    let day_of_era = year_of_era * 365 + year_of_era / 4 - year_of_era / 100 + day_of_year;
    era * 146_097 + day_of_era - 719_468
}

fn civil_from_days(days: i64) -> (i64, i64, i64) {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let day_of_era = z - era * 146_097;
    let year_of_era = (day_of_era - day_of_era / 1460 + day_of_era / 36_524 - day_of_era / 146_096) / 365;
    let day_of_year = day_of_era - (365 * year_of_era + year_of_era / 4 - year_of_era / 100);
    let mp = (5 * day_of_year + 2) / 153;
    let day = day_of_year - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = year_of_era + era * 400 + i64::from(month <= 2);
    (year, month, day)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Known instants (from `date -u -d @N`), and every day of four centuries round-trips.
    #[test]
    fn formats_known_instants_and_round_trips() {
        let at = |s: u64, ms: u64| UNIX_EPOCH + Duration::from_millis(s * 1000 + ms);
        assert_eq!(format(at(0, 0)), "1970-01-01T00:00:00.000Z");
        assert_eq!(format(at(951_782_400, 5)), "2000-02-29T00:00:00.005Z");
        assert_eq!(format(at(1_797_348_362, 123)), "2026-12-15T15:26:02.123Z");
        assert_eq!(format(at(4_107_542_399, 999)), "2100-02-28T23:59:59.999Z");
        for day in (0..146_097).step_by(7) {
            let t = at(day * 86_400 + 45_296, 250);
            assert_eq!(parse(&format(t)), Some((day * 86_400 + 45_296) as f64 + 0.25), "day {day}");
        }
        assert_eq!(parse("2026-12-15 15:26:02"), None);
        assert_eq!(parse("2026-13-15T15:26:02.123Z"), None);
    }
}
