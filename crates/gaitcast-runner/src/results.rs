//! The rows a run writes, and their Parquet files. The row structs and their columns are the
//! registry's contract, defined once in [`gaitcast_registry::rows`] (which the registry's views
//! read too); this module gathers a run's rows and writes each kind through it.

use crate::error::RunnerError;
use gaitcast_registry::rows::{self, Row};
use std::path::Path;

pub use gaitcast_registry::rows::{
    ConfusionRow, DayRow, FitRow, MetricRow, PredictionRow, PseudoLabelRow, SelectionRow,
    TrainLogRow,
};

/// Everything a run produced, before it is written.
#[derive(Debug, Clone, Default)]
pub struct RunResults {
    pub metrics: Vec<MetricRow>,
    pub predictions: Vec<PredictionRow>,
    pub confusion: Vec<ConfusionRow>,
    pub train_log: Vec<TrainLogRow>,
    pub days: Vec<DayRow>,
    pub fits: Vec<FitRow>,
    pub pseudo_labels: Vec<PseudoLabelRow>,
    pub selection: Vec<SelectionRow>,
}

/// Identity columns every file repeats.
pub struct RunIdentity<'a> {
    pub run_id: &'a str,
    pub experiment: &'a str,
    pub model: &'a str,
}

impl RunIdentity<'_> {
    /// The values of a run kind's shared columns: its first `kind.shared` of `run_id,
    /// experiment, model` (the contract's order, checked by the tests).
    fn shared(&self, kind: &rows::Kind) -> Vec<&str> {
        [self.run_id, self.experiment, self.model]
            .into_iter()
            .take(kind.shared)
            .collect()
    }
}

/// Writes `rows` into `dir` as the file of their kind, unless there are none.
fn write_kind<R: Row>(dir: &Path, id: &RunIdentity<'_>, rows: &[R]) -> Result<(), RunnerError> {
    if rows.is_empty() {
        return Ok(());
    }
    let path = dir.join(R::KIND.file_name());
    rows::write_file(&path, &id.shared(R::KIND), rows).map_err(rows_error)
}

/// A Parquet file that could not be written, as the runner reports it.
pub(crate) fn rows_error(e: rows::RowsError) -> RunnerError {
    RunnerError::Write {
        path: e.path,
        message: e.message,
    }
}

impl RunResults {
    /// Writes the non-empty kinds into `dir` (`metrics.parquet`, …).
    pub fn write(&self, dir: &Path, id: &RunIdentity<'_>) -> Result<(), RunnerError> {
        write_kind(dir, id, &self.metrics)?;
        write_kind(dir, id, &self.predictions)?;
        write_kind(dir, id, &self.confusion)?;
        write_kind(dir, id, &self.train_log)?;
        write_kind(dir, id, &self.days)?;
        write_kind(dir, id, &self.fits)?;
        write_kind(dir, id, &self.pseudo_labels)?;
        write_kind(dir, id, &self.selection)?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn results() -> RunResults {
        RunResults {
            metrics: vec![MetricRow {
                dataset: "d".into(),
                user: "u01".into(),
                offset: 0,
                metric: "auroc".into(),
                class: "macro".into(),
                value: None,
                n: 10,
                n_classes: Some(1),
            }],
            train_log: vec![TrainLogRow {
                epoch: 0,
                train_loss: 1.0,
                val_loss: Some(0.9),
                val_auroc: None,
                seconds: 0.5,
            }],
            ..RunResults::default()
        }
    }

    const ID: RunIdentity<'static> = RunIdentity {
        run_id: "r1",
        experiment: "exp",
        model: "tcn",
    };

    #[test]
    fn only_the_kinds_a_run_produced_get_a_file() {
        let dir = tempfile::tempdir().expect("tempdir");
        results().write(dir.path(), &ID).expect("write");
        let mut files: Vec<String> = std::fs::read_dir(dir.path())
            .expect("list")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .collect();
        files.sort();
        assert_eq!(files, ["metrics.parquet", "train_log.parquet"]);
    }

    #[test]
    fn each_file_carries_the_identity_columns_of_its_kind() {
        let dir = tempfile::tempdir().expect("tempdir");
        let written = results();
        written.write(dir.path(), &ID).expect("write");
        let metrics = rows::read_file::<MetricRow>(&dir.path().join("metrics.parquet"))
            .expect("read metrics");
        assert_eq!(
            metrics,
            vec![(
                vec!["r1".to_owned(), "exp".to_owned(), "tcn".to_owned()],
                written.metrics[0].clone()
            )]
        );
        let log = rows::read_file::<TrainLogRow>(&dir.path().join("train_log.parquet"))
            .expect("read the train log");
        assert_eq!(
            log,
            vec![(vec!["r1".to_owned()], written.train_log[0].clone())]
        );
    }

    #[test]
    fn a_write_into_a_missing_folder_names_the_file() {
        let dir = tempfile::tempdir().expect("tempdir");
        let missing = dir.path().join("gone");
        let error = results().write(&missing, &ID).expect_err("no folder");
        match error {
            RunnerError::Write { path, .. } => {
                assert_eq!(path, missing.join("metrics.parquet"));
            }
            other => panic!("unexpected error {other}"),
        }
    }
}
