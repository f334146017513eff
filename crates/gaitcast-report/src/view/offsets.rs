//! The headline numbers of each AUROC-over-offset curve.

use serde::Serialize;

use crate::format::{fixed, int_label};
use crate::input::{CurveKind, ExperimentData};

#[derive(Serialize)]
pub(crate) struct OffsetRow {
    model: String,
    kind: &'static str,
    at_zero: String,
    at_delta: String,
    best: String,
    best_offset: String,
    worst: String,
    worst_offset: String,
    n_offsets: usize,
}

/// Headline numbers of each offset curve.
pub(super) fn offset_rows(data: &ExperimentData, models: &[String]) -> Vec<OffsetRow> {
    let mut rows = Vec::new();
    for kind in [CurveKind::Model, CurveKind::Repeat] {
        for m in models {
            let pts: Vec<_> = data
                .offset_curves
                .iter()
                .filter(|p| &p.model == m && p.kind == kind && p.auroc.is_finite())
                .collect();
            if pts.is_empty() {
                continue;
            }
            let at = |o: i32| {
                pts.iter()
                    .find(|p| p.offset == o)
                    .map_or_else(|| "\u{2014}".to_owned(), |p| fixed(p.auroc, 3))
            };
            let best = pts.iter().copied().max_by(|a, b| {
                a.auroc
                    .total_cmp(&b.auroc)
                    .then_with(|| b.offset.abs().cmp(&a.offset.abs()))
            });
            let worst = pts
                .iter()
                .copied()
                .min_by(|a, b| a.auroc.total_cmp(&b.auroc));
            rows.push(OffsetRow {
                model: m.clone(),
                kind: kind.as_str(),
                at_zero: at(0),
                at_delta: data.delta.map_or_else(|| "\u{2014}".to_owned(), at),
                best: best.map_or_else(String::new, |p| fixed(p.auroc, 3)),
                best_offset: best.map_or_else(String::new, |p| int_label(i64::from(p.offset))),
                worst: worst.map_or_else(String::new, |p| fixed(p.auroc, 3)),
                worst_offset: worst.map_or_else(String::new, |p| int_label(i64::from(p.offset))),
                n_offsets: pts.len(),
            });
        }
    }
    rows
}
