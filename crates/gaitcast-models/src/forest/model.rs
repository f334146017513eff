//! A fitted forest with what it reads: [`ForestModel`], saved and loaded as a model folder.
//!
//! ```text
//! model/
//!   forest.json     the fitted trees and their parameters (RandomForest::to_json, unchanged)
//!   config.json     format, "architecture": {"arch": "random-forest", window, stats},
//!                   features (signals in input order), classes, rate, N = 0, training
//!   MODEL_CARD.md   what the model reads and emits, how it was fitted
//! ```
//!
//! `forest.json` holds the trees and nothing about their input; `config.json` says which signals
//! (by name), window and statistics make a row, so a stored forest predicts exactly what it
//! predicted before saving (integers carry the leaf counts and floats round-trip). Older
//! folders hold only `forest.json`: they cannot be replayed and loading says so, naming the
//! missing `config.json`. `forest.json` is written before `config.json`, so a folder with a
//! `config.json` is complete, as for the networks.

use std::fs;
use std::path::Path;

use gaitcast_data::window::TargetWindow;
use gaitcast_data::{Class, Sequence};
use serde::{Deserialize, Serialize};

use super::{RandomForest, STAT_NAMES, STATS_PER_SIGNAL, ValidForestParams};
use super::{labelled_windows, window_features};
use crate::artifact::{CARD_FILE, CONFIG_FILE, FORMAT, FORMAT_VERSION, write_atomic};
use crate::error::{ModelError, Result};

/// The file of the fitted trees inside a forest's model folder.
pub const FOREST_FILE: &str = "forest.json";
/// The `architecture.arch` tag of a forest's `config.json`.
pub const FOREST_ARCH: &str = "random-forest";
/// The layout version of a forest's `config.json` this build writes and reads.
pub const FOREST_CONFIG_FORMAT: u32 = FORMAT_VERSION;

/// What a forest was fitted on.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ForestSummary {
    pub train_sequences: usize,
    pub train_users: Vec<String>,
    /// Labelled windows (rows) it was fitted on.
    pub rows: usize,
    /// Rows per class, in [`Class::ALL`] order.
    pub class_counts: [usize; 3],
}

/// A Random Forest with its input: the signals (by name, in row order), the window and the
/// statistics of each signal that make a row. It estimates offset 0 only (N = 0).
#[derive(Debug, Clone, PartialEq)]
pub struct ForestModel {
    forest: RandomForest,
    features: Vec<String>,
    window: usize,
    stats: Vec<usize>,
    classes: Vec<Class>,
    rate_hz: f64,
    training: Option<ForestSummary>,
}

/// The wire form of a forest's `config.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ForestConfig {
    format: String,
    format_version: u32,
    architecture: ForestArchitecture,
    /// Signal names in input order.
    features: Vec<String>,
    classes: Vec<String>,
    rate_hz: f64,
    /// Always 0: the forest estimates the current step.
    target_half: usize,
    /// The window, in samples.
    input_window: usize,
    /// The trees' file, relative to the folder.
    forest: String,
    training: Option<ForestSummary>,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct ForestArchitecture {
    arch: String,
    window: usize,
    /// Statistic names ([`STAT_NAMES`]) of each signal, in row order.
    stats: Vec<String>,
}

impl ForestModel {
    /// Fits `params` on the labelled windows of `train`: `window` samples of each of `features`
    /// (looked up by name in the first sequence; every sequence must name them alike), each
    /// summarised by the statistics `stats` (indices into [`STAT_NAMES`], in row order).
    pub fn fit(
        train: &[&Sequence],
        features: &[String],
        window: usize,
        stats: &[usize],
        params: &ValidForestParams,
    ) -> Result<Self> {
        check_stats(stats).map_err(ModelError::Config)?;
        let first = train
            .first()
            .ok_or_else(|| ModelError::Training("no training sequences".into()))?;
        let columns = column_indices(first, features)?;
        let data = labelled_windows(train.iter().copied(), &columns, window)?;
        let x = select_stats(&data.x, columns.len(), stats);
        let forest = params.fit(&x, columns.len() * stats.len(), &data.y)?;
        let mut users: Vec<String> = train.iter().map(|s| s.user.to_string()).collect();
        users.sort();
        users.dedup();
        let summary = ForestSummary {
            train_sequences: train.len(),
            train_users: users,
            rows: data.len(),
            class_counts: data.class_counts(),
        };
        Self::new(
            forest,
            features.to_vec(),
            window,
            stats.to_vec(),
            first.rate_hz,
            Some(summary),
        )
    }

    /// Assembles a model from a fitted forest and its input description, checking that they
    /// fit together (`features × stats` columns, three classes, a positive window and rate).
    pub fn new(
        forest: RandomForest,
        features: Vec<String>,
        window: usize,
        stats: Vec<usize>,
        rate_hz: f64,
        training: Option<ForestSummary>,
    ) -> Result<Self> {
        check_stats(&stats).map_err(ModelError::Config)?;
        if features.is_empty() || window == 0 {
            return Err(ModelError::Config(
                "a forest reads at least one signal over a window of at least one sample".into(),
            ));
        }
        if forest.n_features() != features.len() * stats.len() {
            return Err(ModelError::Config(format!(
                "the forest splits on {} columns, but {} signals × {} statistics make {}",
                forest.n_features(),
                features.len(),
                stats.len(),
                features.len() * stats.len()
            )));
        }
        if forest.n_classes() != Class::ALL.len() {
            return Err(ModelError::Config(format!(
                "the forest has {} classes, not {}",
                forest.n_classes(),
                Class::ALL.len()
            )));
        }
        if !(rate_hz.is_finite() && rate_hz > 0.0) {
            return Err(ModelError::Config(format!(
                "sample rate must be positive, got {rate_hz}"
            )));
        }
        Ok(Self {
            forest,
            features,
            window,
            stats,
            classes: Class::ALL.to_vec(),
            rate_hz,
            training,
        })
    }

    pub fn forest(&self) -> &RandomForest {
        &self.forest
    }

    /// Signal names in input order.
    pub fn features(&self) -> &[String] {
        &self.features
    }

    /// The window, in samples.
    pub fn window(&self) -> usize {
        self.window
    }

    /// Indices into [`STAT_NAMES`] of each signal's statistics, in row order.
    pub fn stats(&self) -> &[usize] {
        &self.stats
    }

    pub fn classes(&self) -> &[Class] {
        &self.classes
    }

    pub fn rate_hz(&self) -> f64 {
        self.rate_hz
    }

    pub fn training(&self) -> Option<&ForestSummary> {
        self.training.as_ref()
    }

    /// N = 0: the current step only.
    pub fn target_window(&self) -> TargetWindow {
        TargetWindow::new(0)
    }

    /// Class probabilities at every step of `seq`, `[t][1][3]`; its signals are looked up by
    /// name. Steps before the first full window get uniform probabilities (they are never
    /// scored: scoring starts at the largest input window of an experiment's models).
    pub fn predict_sequence(&self, seq: &Sequence) -> Result<Vec<f32>> {
        seq.check_shape()
            .map_err(|e| ModelError::Input(format!("sequence {}: {e}", seq.id)))?;
        let columns = column_indices(seq, &self.features)?;
        let k = self.classes.len();
        let mut probs = vec![1.0 / k as f32; seq.len() * k];
        let (x, steps) = window_features(seq, &columns, self.window);
        if !steps.is_empty() {
            let x = select_stats(&x, columns.len(), &self.stats);
            let p = self.forest.predict_proba(&x)?;
            for (i, &t) in steps.iter().enumerate() {
                probs[t * k..(t + 1) * k].copy_from_slice(&p[i * k..(i + 1) * k]);
            }
        }
        Ok(probs)
    }

    /// Writes the model folder `dir` (created if needed): `forest.json`, the model card, then
    /// `config.json`.
    pub fn save(&self, dir: impl AsRef<Path>) -> Result<()> {
        let dir = dir.as_ref();
        fs::create_dir_all(dir).map_err(|e| ModelError::io(dir, e))?;
        let trees = dir.join(FOREST_FILE);
        write_atomic(&trees, self.forest.to_json()?.as_bytes())?;
        let card = dir.join(CARD_FILE);
        write_atomic(&card, self.model_card().as_bytes())?;
        let config = dir.join(CONFIG_FILE);
        let json = serde_json::to_string_pretty(&self.config())
            .map_err(|e| ModelError::json(&config, e))?;
        write_atomic(&config, json.as_bytes())
    }

    /// Loads a forest's model folder. A folder with only `forest.json` (written before the
    /// forest had a `config.json`) does not say what the trees read, and is refused with an
    /// error naming the missing file.
    pub fn load(dir: impl AsRef<Path>) -> Result<Self> {
        let dir = dir.as_ref();
        let config_path = dir.join(CONFIG_FILE);
        if !config_path.exists() && dir.join(FOREST_FILE).is_file() {
            return Err(ModelError::Artifact {
                path: config_path,
                message: format!(
                    "missing: this forest folder holds only {FOREST_FILE} (written before forests \
                     recorded their input), which does not say which signals, window and \
                     statistics the trees read; it cannot be replayed, run it again"
                ),
            });
        }
        let text = fs::read_to_string(&config_path).map_err(|e| ModelError::io(&config_path, e))?;
        let config: ForestConfig =
            serde_json::from_str(&text).map_err(|e| ModelError::json(&config_path, e))?;
        let bad = |message: String| ModelError::Artifact {
            path: config_path.clone(),
            message,
        };
        if config.format != FORMAT || config.format_version != FOREST_CONFIG_FORMAT {
            return Err(bad(format!(
                "format {} v{} is not {FORMAT} v{FOREST_CONFIG_FORMAT}",
                config.format, config.format_version
            )));
        }
        if config.architecture.arch != FOREST_ARCH {
            return Err(bad(format!(
                "architecture {:?} is not {FOREST_ARCH:?}",
                config.architecture.arch
            )));
        }
        if config.target_half != 0 || config.input_window != config.architecture.window {
            return Err(bad(format!(
                "target_half {} / input_window {} disagree with a forest over a window of {}",
                config.target_half, config.input_window, config.architecture.window
            )));
        }
        let classes = config
            .classes
            .iter()
            .map(|c| Class::parse(c).ok_or_else(|| bad(format!("unknown class {c:?}"))))
            .collect::<Result<Vec<_>>>()?;
        if classes != Class::ALL {
            return Err(bad(format!(
                "classes {:?} are not SA, LG, SD in that order",
                config.classes
            )));
        }
        let stats = config
            .architecture
            .stats
            .iter()
            .map(|s| {
                STAT_NAMES
                    .iter()
                    .position(|n| n == s)
                    .ok_or_else(|| bad(format!("unknown window statistic {s:?}")))
            })
            .collect::<Result<Vec<_>>>()?;
        let trees_path = dir.join(&config.forest);
        let trees = fs::read_to_string(&trees_path).map_err(|e| ModelError::io(&trees_path, e))?;
        let forest = RandomForest::from_json(&trees).map_err(|e| ModelError::Artifact {
            path: trees_path.clone(),
            message: e.to_string(),
        })?;
        Self::new(
            forest,
            config.features,
            config.architecture.window,
            stats,
            config.rate_hz,
            config.training,
        )
        .map_err(|e| bad(e.to_string()))
    }

    fn config(&self) -> ForestConfig {
        ForestConfig {
            format: FORMAT.to_string(),
            format_version: FOREST_CONFIG_FORMAT,
            architecture: ForestArchitecture {
                arch: FOREST_ARCH.to_string(),
                window: self.window,
                stats: self.stat_names(),
            },
            features: self.features.clone(),
            classes: self.classes.iter().map(|c| c.name().to_string()).collect(),
            rate_hz: self.rate_hz,
            target_half: 0,
            input_window: self.window,
            forest: FOREST_FILE.to_string(),
            training: self.training.clone(),
        }
    }

    fn stat_names(&self) -> Vec<String> {
        self.stats
            .iter()
            .map(|&s| STAT_NAMES[s].to_string())
            .collect()
    }

    /// The model card (Markdown) written into the model folder.
    pub fn model_card(&self) -> String {
        let p = self.forest.params();
        let mut s = String::from("# gaitcast model: random-forest\n\n");
        s.push_str(
            "The paper's Random Forest baseline: handcrafted statistics of a window of the thigh \
             signals, classified by a Random Forest with scikit-learn's semantics. It estimates \
             the walking mode at the current step only (offset 0).\n\n## Interface\n\n",
        );
        s.push_str(&format!(
            "- inputs: {} at {} Hz, in this order: {}\n",
            self.features.len(),
            self.rate_hz,
            self.features
                .iter()
                .map(|f| format!("`{f}`"))
                .collect::<Vec<_>>()
                .join(", ")
        ));
        s.push_str(&format!(
            "- window: {} samples ({:.2} s); per signal: {}\n",
            self.window,
            self.window as f64 / self.rate_hz,
            self.stat_names().join(", ")
        ));
        s.push_str(&format!(
            "- output: probabilities `[1][{}]` at offset 0, classes {}; steps before the first \
             full window are uniform\n",
            self.classes.len(),
            self.classes
                .iter()
                .map(|c| c.name())
                .collect::<Vec<_>>()
                .join(", ")
        ));
        s.push_str("\n## Forest\n\n");
        s.push_str(&format!(
            "- {} trees, max features {:?}, min samples leaf {}, min samples split {}, max depth \
             {}, bootstrap {}, seed {}\n",
            p.n_trees,
            p.max_features,
            p.min_samples_leaf,
            p.min_samples_split,
            p.max_depth.map_or("none".to_string(), |d| d.to_string()),
            p.bootstrap,
            p.seed
        ));
        s.push_str("\n## Training\n\n");
        match &self.training {
            None => s.push_str("Not recorded.\n"),
            Some(t) => s.push_str(&format!(
                "- {} training sequences (users {}), {} labelled windows (SA {}, LG {}, SD {})\n",
                t.train_sequences,
                t.train_users.join(", "),
                t.rows,
                t.class_counts[0],
                t.class_counts[1],
                t.class_counts[2]
            )),
        }
        s.push_str(
            "\n## Limits\n\n\
             Trained on few users; performance on a new user is what the cross-validation of \
             its run says, not more. Probabilities are tree votes, not calibrated.\n",
        );
        s
    }
}

fn check_stats(stats: &[usize]) -> std::result::Result<(), String> {
    if stats.is_empty() {
        return Err("a forest needs at least one window statistic".into());
    }
    if let Some(s) = stats.iter().find(|&&s| s >= STATS_PER_SIGNAL) {
        return Err(format!(
            "window statistic {s} is not one of the {STATS_PER_SIGNAL} ({})",
            STAT_NAMES.join(", ")
        ));
    }
    Ok(())
}

/// The column of each of `features` in `seq`.
fn column_indices(seq: &Sequence, features: &[String]) -> Result<Vec<usize>> {
    features
        .iter()
        .map(|name| {
            seq.feature_names
                .iter()
                .position(|n| n == name)
                .ok_or_else(|| {
                    ModelError::Input(format!("feature {name} is not in sequence {}", seq.id))
                })
        })
        .collect()
}

/// Keeps the selected window statistics (indices into [`STAT_NAMES`]) of each signal's six.
pub fn select_stats(x: &[f32], signals: usize, stats: &[usize]) -> Vec<f32> {
    if stats.len() == STATS_PER_SIGNAL && stats.iter().enumerate().all(|(i, &s)| i == s) {
        return x.to_vec();
    }
    x.chunks_exact(signals * STATS_PER_SIGNAL)
        .flat_map(|row| {
            (0..signals)
                .flat_map(move |s| stats.iter().map(move |&k| row[s * STATS_PER_SIGNAL + k]))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::forest::ForestParams;
    use crate::testutil::toy_sequence;
    use gaitcast_data::Label;

    fn fitted(stats: &[usize]) -> (ForestModel, Vec<Sequence>) {
        let seqs: Vec<Sequence> = (0..3)
            .map(|i| toy_sequence(&format!("s{i}"), &format!("u{i}"), 150, i as u64))
            .collect();
        let train: Vec<&Sequence> = seqs.iter().collect();
        let features: Vec<String> = seqs[0].feature_names[..2].to_vec();
        let params = ForestParams::default()
            .n_trees(7)
            .min_samples_leaf(2)
            .seed(3)
            .n_threads(Some(2))
            .check()
            .expect("valid");
        let model = ForestModel::fit(&train, &features, 20, stats, &params).expect("fits");
        (model, seqs)
    }

    #[test]
    fn saved_forest_loads_and_predicts_bit_for_bit() {
        let (model, seqs) = fitted(&[0, 3, 5]);
        let dir = tempfile::tempdir().expect("temp dir");
        model.save(dir.path()).expect("saves");
        for file in [FOREST_FILE, CONFIG_FILE, CARD_FILE] {
            assert!(dir.path().join(file).is_file(), "{file} missing");
        }
        let loaded = ForestModel::load(dir.path()).expect("loads");
        assert_eq!(loaded, model);
        for seq in &seqs {
            let before = model.predict_sequence(seq).expect("predicts");
            let after = loaded.predict_sequence(seq).expect("predicts");
            assert_eq!(before.len(), seq.len() * 3);
            let bits = |v: &[f32]| v.iter().map(|p| p.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(&before), bits(&after));
            // The first 19 steps have no full window: uniform.
            assert!(before[..19 * 3].iter().all(|&p| p == 1.0 / 3.0));
            assert!(before[19 * 3..].iter().any(|&p| p != 1.0 / 3.0));
        }
        let summary = model.training().expect("summary");
        assert_eq!(summary.train_users, vec!["u0", "u1", "u2"]);
        // One row per labelled step with a full window.
        let rows: usize = seqs
            .iter()
            .map(|s| {
                s.labels[19..]
                    .iter()
                    .filter(|l| matches!(l, Label::Class(_)))
                    .count()
            })
            .sum();
        assert_eq!(summary.rows, rows);
        assert_eq!(summary.class_counts.iter().sum::<usize>(), rows);
        let card = std::fs::read_to_string(dir.path().join(CARD_FILE)).expect("card");
        assert!(card.contains("first, max, std") && card.contains("7 trees"));
    }

    #[test]
    fn predictions_follow_the_selected_statistics() {
        // The same seed on other statistics grows other trees; both predict through their own
        // selection (a forest that ignored `stats` would fail on the column count).
        let (all, seqs) = fitted(&[0, 1, 2, 3, 4, 5]);
        let (two, _) = fitted(&[4, 5]);
        assert_eq!(all.forest().n_features(), 12);
        assert_eq!(two.forest().n_features(), 4);
        assert_ne!(
            all.predict_sequence(&seqs[0]).expect("predicts"),
            two.predict_sequence(&seqs[0]).expect("predicts")
        );
    }

    #[test]
    fn an_old_forest_folder_is_refused_naming_the_missing_config() {
        let (model, _) = fitted(&[0, 1]);
        let dir = tempfile::tempdir().expect("temp dir");
        std::fs::write(
            dir.path().join(FOREST_FILE),
            model.forest().to_json().expect("json"),
        )
        .expect("write");
        let err = ForestModel::load(dir.path()).expect_err("refused");
        let text = err.to_string();
        assert!(
            text.contains(CONFIG_FILE) && text.contains(FOREST_FILE),
            "{text}"
        );
        assert!(matches!(err, ModelError::Artifact { .. }));
    }

    #[test]
    fn a_damaged_config_is_refused() {
        let (model, _) = fitted(&[0, 1]);
        let dir = tempfile::tempdir().expect("temp dir");
        model.save(dir.path()).expect("saves");
        let config = dir.path().join(CONFIG_FILE);
        let text = std::fs::read_to_string(&config).expect("config");
        let broken = |from: &str, to: &str| {
            std::fs::write(&config, text.replacen(from, to, 1)).expect("write");
            ForestModel::load(dir.path()).expect_err("must be refused")
        };
        assert!(matches!(
            broken("\"last\"", "\"median\""),
            ModelError::Artifact { .. }
        ));
        assert!(matches!(
            broken("\"window\": 20", "\"window\": 21"),
            ModelError::Artifact { .. }
        ));
        // Three signals × two statistics is not what the trees split on.
        let extra = text.replacen("\"features\": [", "\"features\": [\"extra\", ", 1);
        std::fs::write(&config, extra).expect("write");
        assert!(ForestModel::load(dir.path()).is_err());
    }

    #[test]
    fn stats_selection_keeps_the_chosen_columns() {
        let x: Vec<f32> = (0..12).map(|v| v as f32).collect(); // one row, two signals
        assert_eq!(select_stats(&x, 2, &[0, 5]), vec![0.0, 5.0, 6.0, 11.0]);
        assert_eq!(select_stats(&x, 2, &[0, 1, 2, 3, 4, 5]), x);
        assert_eq!(select_stats(&x, 2, &[5, 0]), vec![5.0, 0.0, 11.0, 6.0]);
    }
}
