//! The recipe selection of a `select:` experiment: per model, a row per outer fold (its test
//! user) with each candidate's mean inner AUROC, the chosen one marked, and the candidates'
//! recipes below.

use serde::Serialize;

use crate::format::fixed;
use crate::input::ExperimentData;

#[derive(Serialize)]
pub(crate) struct SelectionView {
    model: String,
    /// `candidate i: recipe`, in candidate order.
    recipes: Vec<String>,
    rows: Vec<SelectionRowView>,
    /// How often each candidate was chosen, in candidate order.
    chosen_counts: Vec<usize>,
}

#[derive(Serialize)]
struct SelectionRowView {
    user: String,
    cells: Vec<SelectionCell>,
}

#[derive(Serialize)]
struct SelectionCell {
    text: String,
    chosen: bool,
}

/// One view per model with selection rows, in the order the models first appear.
pub(crate) fn selection_views(data: &ExperimentData) -> Vec<SelectionView> {
    let mut models: Vec<&str> = Vec::new();
    for s in &data.selection {
        if !models.contains(&s.model.as_str()) {
            models.push(&s.model);
        }
    }
    models
        .into_iter()
        .map(|model| {
            let mine: Vec<_> = data.selection.iter().filter(|s| s.model == model).collect();
            let n = mine
                .iter()
                .map(|s| s.candidate + 1)
                .max()
                .unwrap_or(0)
                .max(0) as usize;
            let mut recipes = vec![String::new(); n];
            for s in &mine {
                recipes[s.candidate as usize] = format!("candidate {}: {}", s.candidate, s.recipe);
            }
            let mut users: Vec<&str> = Vec::new();
            for s in &mine {
                if !users.contains(&s.user.as_str()) {
                    users.push(&s.user);
                }
            }
            let mut chosen_counts = vec![0; n];
            let rows = users
                .into_iter()
                .map(|user| {
                    let cells = (0..n)
                        .map(|c| {
                            let s = mine
                                .iter()
                                .find(|s| s.user == user && s.candidate as usize == c);
                            let chosen = s.is_some_and(|s| s.chosen);
                            if chosen {
                                chosen_counts[c] += 1;
                            }
                            SelectionCell {
                                text: s
                                    .and_then(|s| s.mean_auroc)
                                    .map_or_else(|| "\u{2014}".to_owned(), |v| fixed(v, 3)),
                                chosen,
                            }
                        })
                        .collect();
                    SelectionRowView {
                        user: user.to_owned(),
                        cells,
                    }
                })
                .collect();
            SelectionView {
                model: model.to_owned(),
                recipes,
                rows,
                chosen_counts,
            }
        })
        .collect()
}
