//! The readable summary behind `gaitcast data describe`: what a dataset holds, per user and per
//! class, and every quality finding. Built from the manifest alone, so it is instant.

use crate::manifest::Manifest;
use crate::schema::Class;
use std::collections::BTreeMap;
use std::fmt::Write;

/// Per-user totals, in seconds.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct UserSummary {
    pub sequences: usize,
    pub class_s: [f64; 3],
    pub excluded_s: f64,
    pub total_s: f64,
}

/// Totals per user, sorted by user.
pub fn per_user(m: &Manifest) -> BTreeMap<String, UserSummary> {
    let mut out: BTreeMap<String, UserSummary> = BTreeMap::new();
    for s in &m.sequences {
        let u = out.entry(s.user.clone()).or_default();
        u.sequences += 1;
        for c in Class::ALL {
            u.class_s[c.index()] += *s.class_samples.get(c.name()).unwrap_or(&0) as f64 / m.rate_hz;
        }
        u.excluded_s += s.excluded_samples as f64 / m.rate_hz;
        u.total_s += s.samples as f64 / m.rate_hz;
    }
    out
}

/// Renders a plain-text table with right-aligned numeric columns.
pub fn table(header: &[&str], rows: &[Vec<String>]) -> String {
    let mut width: Vec<usize> = header.iter().map(|h| h.chars().count()).collect();
    for r in rows {
        for (i, c) in r.iter().enumerate() {
            width[i] = width[i].max(c.chars().count());
        }
    }
    let mut out = String::new();
    let line = |out: &mut String, cells: Vec<&str>| {
        let parts: Vec<String> = cells
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let numeric = c
                    .chars()
                    .next()
                    .is_some_and(|ch| ch.is_ascii_digit() || ch == '-');
                if i > 0 && numeric {
                    format!("{c:>w$}", w = width[i])
                } else {
                    format!("{c:<w$}", w = width[i])
                }
            })
            .collect();
        let _ = writeln!(out, "{}", parts.join("  ").trim_end());
    };
    line(&mut out, header.to_vec());
    let rule: Vec<String> = width.iter().map(|w| "-".repeat(*w)).collect();
    line(&mut out, rule.iter().map(String::as_str).collect());
    for r in rows {
        line(&mut out, r.iter().map(String::as_str).collect());
    }
    out
}

/// The full description of a dataset.
pub fn describe(m: &Manifest) -> String {
    let mut out = String::new();
    let _ = writeln!(out, "dataset      {}", m.name);
    let _ = writeln!(out, "description  {}", m.description);
    let _ = writeln!(
        out,
        "source       {}{}{}",
        m.source.kind,
        m.source
            .path
            .as_ref()
            .map(|p| format!(" ({p})"))
            .unwrap_or_default(),
        if m.source.synthetic {
            " — SYNTHETIC: never a substitute for real data in a reported result"
        } else {
            ""
        }
    );
    let _ = writeln!(out, "rate         {} Hz", m.rate_hz);
    let feats: Vec<String> = m
        .features
        .iter()
        .map(|f| format!("{} [{}]", f.name, f.unit))
        .collect();
    let _ = writeln!(out, "features     {}", feats.join(", "));
    let _ = writeln!(out, "classes      {}", m.classes.join(", "));
    let _ = writeln!(out, "label rule   {}", m.label_rule);
    let users = per_user(m);
    let _ = writeln!(out, "users        {}", users.len());
    let _ = writeln!(out, "sequences    {}", m.sequences.len());
    let _ = writeln!(out, "fingerprint  {}", m.fingerprint);
    if !m.source.settings.is_empty() {
        let s: Vec<String> = m
            .source
            .settings
            .iter()
            .map(|(k, v)| format!("{k}={v}"))
            .collect();
        let _ = writeln!(out, "settings     {}", s.join("; "));
    }
    let _ = writeln!(out, "\nDuration per class per user (seconds)");
    let mut rows = Vec::new();
    let mut total = UserSummary::default();
    for (user, u) in &users {
        rows.push(row(user, u));
        total.sequences += u.sequences;
        for i in 0..3 {
            total.class_s[i] += u.class_s[i];
        }
        total.excluded_s += u.excluded_s;
        total.total_s += u.total_s;
    }
    rows.push(row("all", &total));
    out.push_str(&table(
        &["user", "sequences", "SA", "LG", "SD", "excluded", "total"],
        &rows,
    ));
    let findings: Vec<Vec<String>> = m
        .sequences
        .iter()
        .flat_map(|s| {
            s.findings.iter().map(move |f| {
                vec![
                    s.id.clone(),
                    f.sensor.clone(),
                    f.kind.clone(),
                    f.action.clone(),
                    f.detail.clone(),
                ]
            })
        })
        .collect();
    let _ = writeln!(out, "\nQuality findings: {}", findings.len());
    if !findings.is_empty() {
        out.push_str(&table(
            &["sequence", "sensor", "finding", "action", "measurement"],
            &findings,
        ));
        let mut per_user: BTreeMap<&str, (usize, usize)> = BTreeMap::new();
        for s in &m.sequences {
            let e = per_user.entry(s.user.as_str()).or_default();
            e.1 += 1;
            if !s.findings.is_empty() {
                e.0 += 1;
            }
        }
        let summary: Vec<String> = per_user
            .iter()
            .filter(|(_, (bad, _))| *bad > 0)
            .map(|(u, (bad, all))| format!("{u} {bad}/{all}"))
            .collect();
        let _ = writeln!(
            out,
            "sequences with findings per user: {}",
            summary.join(", ")
        );
    }
    let _ = writeln!(out, "\nRejected files: {}", m.rejected.len());
    for r in &m.rejected {
        let _ = writeln!(out, "  {}: {}", r.file, r.error);
    }
    out
}

fn row(user: &str, u: &UserSummary) -> Vec<String> {
    vec![
        user.to_string(),
        u.sequences.to_string(),
        format!("{:.1}", u.class_s[0]),
        format!("{:.1}", u.class_s[1]),
        format!("{:.1}", u.class_s[2]),
        format!("{:.1}", u.excluded_s),
        format!("{:.1}", u.total_s),
    ]
}
