//! The quality notes: models that did not learn, user values over fewer than three classes, and
//! the external validation rows.

use serde::Serialize;

use super::stats::proportion_mean_and_ci;
use crate::input::ExperimentData;

/// External validation: one model's mean over the second dataset's users.
#[derive(Serialize)]
pub(crate) struct ExternalRow {
    model: String,
    n_users: usize,
    mean: String,
    ci: String,
}

/// The warnings of the fit check, the class-count notes and the external validation rows.
pub(super) fn quality(
    data: &ExperimentData,
    models: &[String],
) -> (Vec<String>, Vec<String>, Vec<ExternalRow>) {
    let seed = |s: Option<u64>| s.map_or(String::new(), |s| format!(", seed {s}"));
    let fit = data
        .not_learned
        .iter()
        .map(|f| {
            format!(
                "{} {}{}{}: {}",
                f.model,
                f.fold.as_deref().unwrap_or("-"),
                seed(f.seed),
                if f.day > 0 {
                    format!(", day {}", f.day)
                } else {
                    String::new()
                },
                f.reasons
            )
        })
        .collect();
    let classes = data
        .partial_classes
        .iter()
        .map(|c| match c.auroc {
            Some(a) => format!(
                "{} {}{}: {a:.3} averages {} of 3 classes",
                c.model,
                c.user,
                seed(c.seed),
                c.n_classes
            ),
            None => format!(
                "{} {}{}: no AUROC (the scored steps hold {} class)",
                c.model,
                c.user,
                seed(c.seed),
                c.n_classes
            ),
        })
        .collect();
    let external = models
        .iter()
        .filter_map(|m| {
            // The user is the unit: each user's seeds averaged first.
            let mut per_user: std::collections::BTreeMap<&str, Vec<f64>> = Default::default();
            for u in data.external_auroc.iter().filter(|u| &u.model == m) {
                per_user.entry(u.user.as_str()).or_default().push(u.auroc);
            }
            if per_user.is_empty() {
                return None;
            }
            let values: Vec<f64> = per_user
                .values()
                .map(|v| v.iter().sum::<f64>() / v.len() as f64)
                .collect();
            let (mean, ci) = proportion_mean_and_ci(&values, |v| format!("{v:.3}"));
            Some(ExternalRow {
                model: m.clone(),
                n_users: values.len(),
                mean,
                ci,
            })
        })
        .collect();
    (fit, classes, external)
}
