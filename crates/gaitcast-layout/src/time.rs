//! Just enough calendar arithmetic to write timestamps as RFC 3339 text in UTC, without a date
//! crate: the registry stamps `added_at` and `published_at`, and turns DuckDB's timestamps into
//! text for the registry's query values.

use std::time::{SystemTime, UNIX_EPOCH};

/// Now, as RFC 3339 in UTC with microseconds (`2024-05-01T10:00:00.123456Z`).
pub fn now_rfc3339() -> String {
    let micros = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |elapsed| {
            i64::try_from(elapsed.as_micros()).unwrap_or(i64::MAX)
        });
    format_micros(micros, true)
}

/// Microseconds since the Unix epoch as `YYYY-MM-DDTHH:MM:SS[.ffffff]`, with a trailing `Z`
/// when `zoned` (the value is an instant in UTC) and a space instead of `T` when not (a naive
/// timestamp, as DuckDB prints it).
pub fn format_micros(micros: i64, zoned: bool) -> String {
    let seconds = micros.div_euclid(1_000_000);
    let fraction = micros.rem_euclid(1_000_000);
    let days = seconds.div_euclid(86_400);
    let of_day = seconds.rem_euclid(86_400);
    let (hour, minute, second) = (of_day / 3600, of_day % 3600 / 60, of_day % 60);
    let mut text = format!(
        "{}{}{hour:02}:{minute:02}:{second:02}",
        format_date(days),
        if zoned { 'T' } else { ' ' }
    );
    if fraction != 0 {
        let digits = format!("{fraction:06}");
        text.push('.');
        text.push_str(digits.trim_end_matches('0'));
    }
    if zoned {
        text.push('Z');
    }
    text
}

/// Days since the Unix epoch as `YYYY-MM-DD` (proleptic Gregorian; H. Hinnant's algorithm).
pub fn format_date(days: i64) -> String {
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let day_of_era = z.rem_euclid(146_097);
    let year_of_era =
        (day_of_era - day_of_era / 1460 + day_of_era / 36_524 - day_of_era / 146_096) / 365;
    let day_of_year = day_of_era - (365 * year_of_era + year_of_era / 4 - year_of_era / 100);
    let shifted_month = (5 * day_of_year + 2) / 153;
    let day = day_of_year - (153 * shifted_month + 2) / 5 + 1;
    let month = if shifted_month < 10 {
        shifted_month + 3
    } else {
        shifted_month - 9
    };
    let year = year_of_era + era * 400 + i64::from(month <= 2);
    format!("{year:04}-{month:02}-{day:02}")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formats_known_instants() {
        assert_eq!(format_micros(0, true), "1970-01-01T00:00:00Z");
        assert_eq!(
            format_micros(1_714_557_600_000_000, true),
            "2024-05-01T10:00:00Z"
        );
        assert_eq!(
            format_micros(951_825_600_250_000, false),
            "2000-02-29 12:00:00.25"
        );
        assert_eq!(format_micros(-1, true), "1969-12-31T23:59:59.999999Z");
        assert_eq!(format_date(19_782), "2024-02-29");
    }
}
