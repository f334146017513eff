//! The headline as text: what `gaitcast quickstart` prints.

use std::fmt;

use gaitcast_eval::Alternative;

use super::{Headline, OverUsers, StepLevelLine, opt, p_text};

impl fmt::Display for Headline {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write_models(self, f)?;
        write_tests(self, f)?;
        write_window(self, f)?;
        write_suit(self, f)?;
        writeln!(
            f,
            "\nfit check: {} of {} trained networks flagged not learned",
            self.not_learned, self.networks_trained
        )?;
        if !self.effects.is_empty() {
            writeln!(f, "\nthe paper's effects in these numbers:")?;
            for e in &self.effects {
                writeln!(f, "  [{}] {}: {}", e.status.mark(), e.claim, e.detail)?;
            }
        }
        Ok(())
    }
}

/// The first line and the AUROC at k per model.
fn write_models(h: &Headline, f: &mut fmt::Formatter<'_>) -> fmt::Result {
    let seeds = match h.seeds.as_slice() {
        [] => String::new(),
        [s] => format!(", seed {s}"),
        s => format!(
            ", seeds {} (each user's seeds averaged)",
            s.iter().map(u64::to_string).collect::<Vec<_>>().join(", ")
        ),
    };
    writeln!(
        f,
        "{} on {}{}: {} held-out users ({}){seeds}",
        h.experiment,
        h.dataset,
        if h.synthetic {
            " (SYNTHETIC: not a result)"
        } else {
            ""
        },
        h.users.len(),
        h.users.join(", ")
    )?;
    writeln!(
        f,
        "\nAUROC at the current time k (macro one-vs-rest), mean over users [95 % logit interval]:"
    )?;
    let width = h.models.iter().map(|m| m.model.len()).max().unwrap_or(0);
    for m in &h.models {
        let ci =
            m.ci.map_or("[—]".to_owned(), |(lo, hi)| format!("[{lo:.3}, {hi:.3}]"));
        let users = m
            .per_user
            .iter()
            .map(|(u, v)| format!("{u} {v:.3}"))
            .collect::<Vec<_>>()
            .join("  ");
        writeln!(
            f,
            "  {:<width$}  {} {ci:<16}  {users}",
            m.model,
            opt(m.mean)
        )?;
    }
    Ok(())
}

/// Each stated test, its status, and what its n allows.
fn write_tests(h: &Headline, f: &mut fmt::Formatter<'_>) -> fmt::Result {
    for t in &h.tests {
        let sign = match t.alternative {
            Alternative::Greater => ">",
            Alternative::Less => "<",
            Alternative::TwoSided => "≠",
        };
        let what = if t.metric == "auroc" && t.offset == 0 {
            String::new()
        } else {
            format!(" ({} at {:+})", t.metric, t.offset)
        };
        match (t.statistic, t.p) {
            (Some(w), Some(p)) => {
                let name = if t.alternative == Alternative::TwoSided {
                    "min(W+, W−)"
                } else {
                    "W+"
                };
                writeln!(
                    f,
                    "{} test {} {sign} {}{what}: Wilcoxon signed-rank over {} users, {name} = {w}, p = {} (Holm over {} stated: {}); {} higher on {} of {}",
                    if t.declared {
                        "declared"
                    } else {
                        "exploratory"
                    },
                    t.model,
                    t.against,
                    t.n,
                    p_text(p),
                    h.tests.len(),
                    p_text(t.p_holm),
                    t.model,
                    t.higher,
                    t.n
                )?;
            }
            _ => writeln!(
                f,
                "{} test {} {sign} {}{what}: not computed ({})",
                if t.declared {
                    "declared"
                } else {
                    "exploratory"
                },
                t.model,
                t.against,
                t.note.as_deref().unwrap_or("no value")
            )?,
        }
        writeln!(f, "  status: {}", t.status)?;
        if t.smallest_p > 0.05 {
            writeln!(
                f,
                "  n = {} users: the smallest exact p is {} = {}, so this test cannot reach p < 0.05 whatever the scores",
                t.n,
                if t.alternative == Alternative::TwoSided {
                    format!("2/{}", 1u64 << t.n.min(63))
                } else {
                    format!("1/{}", 1u64 << t.n.min(63))
                },
                p_text(t.smallest_p)
            )?;
        }
    }
    Ok(())
}

/// δ and the AUROC over the future offsets against the repeat baselines.
fn write_window(h: &Headline, f: &mut fmt::Formatter<'_>) -> fmt::Result {
    if let Some(w) = &h.window {
        match w.delta {
            Some((d, a)) => writeln!(
                f,
                "\ntarget window ({}): δ = {d:+} samples ({:+.2} s), AUROC {a:.3} there; {} at k",
                w.model,
                f64::from(d) / w.rate_hz,
                opt(w.at_k)
            )?,
            None => writeln!(f, "\ntarget window ({}): no δ", w.model)?,
        }
        if !w.points.is_empty() {
            let mut rows: Vec<(String, Vec<Option<f64>>)> =
                vec![(w.model.clone(), w.points.iter().map(|p| p.auroc).collect())];
            let mut repeat_names: Vec<&str> = Vec::new();
            for p in &w.points {
                for (m, _) in &p.repeats {
                    if !repeat_names.contains(&m.as_str()) {
                        repeat_names.push(m);
                    }
                }
            }
            for m in repeat_names {
                rows.push((
                    format!("{m}, estimate at k repeated"),
                    w.points
                        .iter()
                        .map(|p| p.repeats.iter().find(|(r, _)| r == m).and_then(|(_, v)| *v))
                        .collect(),
                ));
            }
            let width = rows.iter().map(|(n, _)| n.len()).max().unwrap_or(0);
            write!(f, "  {:<width$}", "AUROC at offset")?;
            for p in &w.points {
                write!(
                    f,
                    "  {:>13}",
                    format!("{:+} ({:+.1} s)", p.offset, f64::from(p.offset) / w.rate_hz)
                )?;
            }
            writeln!(f)?;
            for (name, values) in rows {
                write!(f, "  {name:<width$}")?;
                for v in values {
                    write!(f, "  {:>13}", opt(v))?;
                }
                writeln!(f)?;
            }
        }
    }
    Ok(())
}

/// The suit replay: step accuracy, switches and latency.
fn write_suit(h: &Headline, f: &mut fmt::Formatter<'_>) -> fmt::Result {
    if let Some(s) = &h.suit {
        writeln!(
            f,
            "\nsuit pipeline ({} replayed sample by sample on each held-out user): step accuracy {} over {} scored steps (chance 0.333{})",
            s.model,
            opt(s.accuracy),
            s.scored,
            s.majority
                .as_ref()
                .map_or(String::new(), |(c, share)| format!(
                    ", always {c} {share:.3}"
                ))
        )?;
        writeln!(
            f,
            "  mode switches: {}, missed {}; latency to the first step classified as the new mode (at its T2) median {}, mean {}",
            s.switches,
            s.missed,
            s.latency_median_s
                .map_or("—".into(), |l| format!("{l:+.2} s")),
            s.latency_mean_s
                .map_or("—".into(), |l| format!("{l:+.2} s"))
        )?;
        if !s.per_user.is_empty() {
            let users = s
                .per_user
                .iter()
                .map(|(u, a, l)| {
                    format!(
                        "{u} {} / {}",
                        opt(*a),
                        l.map_or("—".into(), |l| format!("{l:+.2} s"))
                    )
                })
                .collect::<Vec<_>>()
                .join(", ");
            writeln!(f, "  per user (accuracy / median latency): {users}")?;
        }
        if let Some(l) = &s.step_level {
            write_step_level(l, f)?;
        }
    }
    Ok(())
}

/// `0.912 [0.880, 0.936] (n 4)`, or `—`.
fn over_users(v: Option<OverUsers>, decimals: usize, signed: bool) -> String {
    let num = |x: f64| {
        if signed {
            format!("{x:+.decimals$}")
        } else {
            format!("{x:.decimals$}")
        }
    };
    v.map_or("—".into(), |v| match v.ci {
        Some((lo, hi)) => format!("{} [{}, {}]", num(v.mean), num(lo), num(hi)),
        None => format!("{} (n {})", num(v.mean), v.users),
    })
}

/// The step-level lines: steady against transition steps, the share recognised before the
/// first new-mode step, the lag, and per transition.
fn write_step_level(l: &StepLevelLine, f: &mut fmt::Formatter<'_>) -> fmt::Result {
    writeln!(
        f,
        "  step level (mean over users, 95% CI): steady {} over {} steps, transition {} over {} steps",
        over_users(l.steady, 3, false),
        l.steady_steps,
        over_users(l.transition, 3, false),
        l.transition_steps
    )?;
    writeln!(
        f,
        "  transitions recognised before the first new-mode step {}; median lag {} steps, {} s",
        over_users(l.before, 3, false),
        over_users(l.lag_steps, 1, true),
        over_users(l.lag_s, 2, true)
    )?;
    if !l.transitions.is_empty() {
        let each = l
            .transitions
            .iter()
            .map(|(name, acc, before)| {
                format!(
                    "{name} {} / {}",
                    acc.map_or("—".into(), |a| format!("{:.3}", a.mean)),
                    before.map_or("—".into(), |b| format!("{:.3}", b.mean))
                )
            })
            .collect::<Vec<_>>()
            .join(", ");
        writeln!(
            f,
            "  per transition (step accuracy / recognised before): {each}"
        )?;
    }
    Ok(())
}
