//! Confusion matrices per model: counts, row fractions and the shade of each cell.

use gaitcast_eval::ConfusionMatrix;
use serde::Serialize;

use super::push_unique;
use crate::format::fixed;
use crate::input::ExperimentData;

#[derive(Serialize)]
pub(crate) struct ConfusionEntry {
    predicted: String,
    count: u64,
    frac: String,
    percent: String,
    style: String,
    dark: bool,
    diagonal: bool,
}

#[derive(Serialize)]
pub(crate) struct ConfusionRow {
    truth: String,
    total: u64,
    cells: Vec<ConfusionEntry>,
}

#[derive(Serialize)]
pub(crate) struct ConfusionView {
    model: String,
    classes: Vec<String>,
    rows: Vec<ConfusionRow>,
    col_totals: Vec<u64>,
    total: u64,
    accuracy: String,
}

/// Confusion matrices per model, with a shade that grows with the row fraction.
pub(super) fn confusion(data: &ExperimentData, models: &[String]) -> Vec<ConfusionView> {
    let mut classes: Vec<String> = data.classes.clone();
    for c in &data.confusion {
        push_unique(&mut classes, &c.truth);
        push_unique(&mut classes, &c.predicted);
    }
    let index = |name: &str| classes.iter().position(|c| c == name).unwrap_or(0);
    models
        .iter()
        .filter(|m| data.confusion.iter().any(|c| &c.model == *m))
        .map(|m| {
            let k = classes.len();
            let mut cm = ConfusionMatrix {
                counts: vec![vec![0; k]; k],
            };
            for c in data.confusion.iter().filter(|c| &c.model == m) {
                cm.counts[index(&c.truth)][index(&c.predicted)] += c.count;
            }
            let norm = cm.row_normalized();
            let rows = classes
                .iter()
                .enumerate()
                .map(|(i, truth)| ConfusionRow {
                    truth: truth.clone(),
                    total: cm.counts[i].iter().sum(),
                    cells: classes
                        .iter()
                        .enumerate()
                        .map(|(j, predicted)| {
                            let f = norm[i][j];
                            ConfusionEntry {
                                predicted: predicted.clone(),
                                count: cm.counts[i][j],
                                frac: fixed(f, 3),
                                percent: format!("{:.1} %", f * 100.0),
                                style: shade(f),
                                dark: f > 0.55,
                                diagonal: i == j,
                            }
                        })
                        .collect(),
                })
                .collect();
            let col_totals = (0..k)
                .map(|j| cm.counts.iter().map(|r| r[j]).sum())
                .collect();
            ConfusionView {
                model: m.clone(),
                classes: classes.clone(),
                rows,
                col_totals,
                total: cm.total(),
                accuracy: cm
                    .accuracy()
                    .map_or_else(|| "n/a".to_owned(), |a| fixed(a, 3)),
            }
        })
        .collect()
}

/// A blue background whose strength is the row fraction (the paper's Fig. 4 colour map).
fn shade(f: f64) -> String {
    let f = if f.is_finite() {
        f.clamp(0.0, 1.0)
    } else {
        0.0
    };
    // From near-white (247, 251, 255) to dark blue (8, 48, 107), like Matplotlib's "Blues".
    let mix = |a: f64, b: f64| (a + (b - a) * f).round() as u8;
    format!(
        "background-color: rgb({}, {}, {})",
        mix(247.0, 8.0),
        mix(251.0, 48.0),
        mix(255.0, 107.0)
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shades_run_from_light_to_dark() {
        assert_eq!(shade(0.0), "background-color: rgb(247, 251, 255)");
        assert_eq!(shade(1.0), "background-color: rgb(8, 48, 107)");
        // Out of range and NaN are clamped, never an invalid colour.
        assert_eq!(shade(f64::NAN), shade(0.0));
        assert_eq!(shade(7.0), shade(1.0));
    }
}
