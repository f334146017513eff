//! Number and text formatting shared by the tables and the plots.

/// Escapes text for XML/HTML content and attribute values (`& < > " '`).
pub(crate) fn esc(text: &str) -> String {
    let mut out = String::with_capacity(text.len());
    for c in text.chars() {
        match c {
            '&' => out.push_str("&amp;"),
            '<' => out.push_str("&lt;"),
            '>' => out.push_str("&gt;"),
            '"' => out.push_str("&quot;"),
            '\'' => out.push_str("&#39;"),
            _ => out.push(c),
        }
    }
    out
}

/// `value` with `decimals` decimals, or `n/a` when it is not finite.
pub(crate) fn fixed(value: f64, decimals: usize) -> String {
    if value.is_finite() {
        format!("{value:.decimals$}")
    } else {
        "n/a".to_owned()
    }
}

/// Like [`fixed`] but with a typographic minus sign, for labels read by people.
pub(crate) fn fixed_label(value: f64, decimals: usize) -> String {
    let text = fixed(value, decimals);
    // `-0.0` prints as "-0.0"; a label should read "0.0".
    if text.starts_with('-') && text[1..].chars().all(|c| c == '0' || c == '.') {
        return text[1..].to_owned();
    }
    text.replacen('-', "\u{2212}", 1)
}

/// An integer with a typographic minus sign.
pub(crate) fn int_label(value: i64) -> String {
    if value < 0 {
        format!("\u{2212}{}", value.unsigned_abs())
    } else {
        value.to_string()
    }
}

/// An SVG coordinate: one decimal, without a trailing `.0`.
pub(crate) fn coord(value: f64) -> String {
    let rounded = (value * 10.0).round() / 10.0;
    let text = format!("{rounded:.1}");
    match text.strip_suffix(".0") {
        Some("-0") => "0".to_owned(),
        Some(int) => int.to_owned(),
        None => text,
    }
}

/// A p-value: four decimals down to 0.0001, scientific notation below.
pub(crate) fn p_value(p: f64) -> String {
    if !p.is_finite() {
        "n/a".to_owned()
    } else if p >= 0.0001 || p == 0.0 {
        format!("{p:.4}")
    } else {
        format!("{p:.1e}")
    }
}

/// A duration in seconds, for people: `12.3 s`, `4 min 05 s`, `1 h 02 min`.
pub(crate) fn duration(seconds: f64) -> String {
    if !seconds.is_finite() || seconds < 0.0 {
        return "n/a".to_owned();
    }
    if seconds < 60.0 {
        return format!("{seconds:.1} s");
    }
    let total = seconds.round() as u64;
    let (h, m, s) = (total / 3600, (total % 3600) / 60, total % 60);
    if h > 0 {
        format!("{h} h {m:02} min")
    } else {
        format!("{m} min {s:02} s")
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn formats() {
        assert_eq!(
            esc("<a href=\"x\">&'"),
            "&lt;a href=&quot;x&quot;&gt;&amp;&#39;"
        );
        assert_eq!(fixed(0.96249, 3), "0.962");
        assert_eq!(fixed(f64::NAN, 3), "n/a");
        assert_eq!(fixed_label(-0.5, 1), "\u{2212}0.5");
        assert_eq!(fixed_label(-0.0001, 2), "0.00");
        assert_eq!(int_label(-10), "\u{2212}10");
        assert_eq!(coord(12.04), "12");
        assert_eq!(coord(-0.01), "0");
        assert_eq!(coord(3.25), "3.3");
        assert_eq!(p_value(0.03125), "0.0312");
        assert_eq!(p_value(0.0625), "0.0625");
        assert_eq!(p_value(0.00002), "2.0e-5");
        assert_eq!(duration(12.34), "12.3 s");
        assert_eq!(duration(245.0), "4 min 05 s");
        assert_eq!(duration(3720.0), "1 h 02 min");
    }
}
