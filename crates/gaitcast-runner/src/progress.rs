//! What the runner reports while it executes, as typed events: the caller (the CLI's bars,
//! a worker's or a Slurm task's log) decides how to show them; the runner never prints.
//!
//! One execution of pending runs ([`crate::execute_pending`], [`crate::runner::execute_one`])
//! reports, in order: [`Progress::Planned`] once, then for every run it takes
//! [`Progress::RunStarted`], the run's own [`Progress::Epoch`]s and [`Progress::Note`]s, and one
//! of [`Progress::RunFinished`] (with its [`RunSummary`]), [`Progress::RunFailed`] or
//! [`Progress::RunSkipped`]. With several jobs the events of different runs interleave; each
//! carries its run's plan. [`Progress::Warning`] may come at any time.
//!
//! Inside one run, [`crate::execute::execute`] reports [`RunEvent`]s (it knows no plan index);
//! the runner wraps them into [`Progress`] with the run they belong to.

use gaitcast_spec::RunPlan;
use std::fmt;

/// One finished training epoch of a network, as the fit loop logged it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpochProgress {
    /// 1-based.
    pub epoch: usize,
    /// The most epochs this fit may run (early stopping may end it sooner).
    pub max_epochs: usize,
    pub train_loss: f64,
    pub val_loss: Option<f64>,
    /// Macro AUROC at offset 0 on the validation sequences.
    pub val_auroc: Option<f64>,
    /// The best epoch so far (its weights are kept).
    pub best: bool,
    /// Wall-clock seconds of the epoch, validation included.
    pub seconds: f64,
}

/// What one run reports while it executes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum RunEvent<'a> {
    /// A network finished an epoch.
    Epoch(EpochProgress),
    /// A self-labelling day begins (`day` 0-based, of `days`), with what it does in words.
    Day {
        day: usize,
        days: usize,
        what: &'a str,
    },
    /// Something about the run worth a line that fails nothing (a training continued from
    /// its checkpoint, a checkpoint that could not be used).
    Notice(&'a str),
}

impl fmt::Display for RunEvent<'_> {
    /// The line a log shows for the event.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            RunEvent::Epoch(e) => {
                write!(
                    f,
                    "epoch {}/{} loss {:.4}",
                    e.epoch, e.max_epochs, e.train_loss
                )?;
                if let Some(v) = e.val_loss {
                    write!(f, " val {v:.4}")?;
                }
                if let Some(a) = e.val_auroc {
                    write!(f, " val AUROC@0 {a:.3}")?;
                }
                Ok(())
            }
            RunEvent::Day { day, what, .. } => write!(f, "day {day}: {what}"),
            RunEvent::Notice(message) => f.write_str(message),
        }
    }
}

/// Why a run was not executed by this worker after all.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SkipReason {
    /// Another live worker holds its claim (or took it over before this one could commit).
    HeldElsewhere,
    /// Found done once claimed: another worker finished it after it was planned here.
    AlreadyDone,
}

impl fmt::Display for SkipReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            SkipReason::HeldElsewhere => "held by another worker, skipped",
            SkipReason::AlreadyDone => "finished by another worker meanwhile",
        })
    }
}

/// The one-line account of a finished run, built from what the run wrote: every field is the
/// value of the run's registry rows (`runs`, `fits`, `metrics`).
#[derive(Debug, Clone, PartialEq)]
pub struct RunSummary {
    pub run_id: String,
    pub experiment: String,
    pub model: String,
    pub arch: String,
    /// As the `runs` row spells it: `loso-<user>`, `kfold-<i>-of-<k>`, `explicit`.
    pub fold: String,
    /// The held-out user of a leave-one-user-out fold.
    pub user: Option<String>,
    pub seed: u64,
    /// Epochs run, summed over the run's fits (one per self-labelling day); `None` for a
    /// model without epochs (a forest).
    pub epochs: Option<usize>,
    /// The kept epoch's validation loss of the run's last fit (the model it saved).
    pub best_val_loss: Option<f64>,
    /// The offset of [`RunSummary::auroc`] (0: the current step).
    pub auroc_offset: i32,
    /// Macro AUROC at `auroc_offset`, the mean over the scored users (over the days, for the
    /// self-labelling protocol).
    pub auroc: Option<f64>,
    /// Whether every fit passed the fit check; `None` when no fit has one (a forest).
    pub learned: Option<bool>,
    /// Why a fit is flagged as not learned: `day <d>: <reasons>` (empty when none is).
    pub not_learned: Vec<String>,
    /// The run's wall time in seconds, as `runs.wall_s` records it.
    pub wall_s: f64,
}

impl RunSummary {
    /// The run id's first characters, enough to name it on a line (`gaitcast` resolves
    /// prefixes).
    pub fn id_prefix(&self) -> &str {
        self.run_id.get(..8).unwrap_or(&self.run_id)
    }
}

impl fmt::Display for RunSummary {
    /// `<id prefix> <model> <fold or user> seed <s>: <n> epochs, best val loss <l>, AUROC@<k>
    /// <a>, <t> s, learned | NOT learned (<why>)`; absent values are left out.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let fold = match &self.user {
            Some(u) => format!("user {u}"),
            None => self.fold.clone(),
        };
        write!(
            f,
            "{} {} {fold} seed {}:",
            self.id_prefix(),
            self.model,
            self.seed
        )?;
        let mut parts = Vec::new();
        if let Some(n) = self.epochs {
            parts.push(format!("{n} epoch{}", if n == 1 { "" } else { "s" }));
        }
        if let Some(l) = self.best_val_loss {
            parts.push(format!("best val loss {l:.4}"));
        }
        if let Some(a) = self.auroc {
            parts.push(format!("AUROC@{} {a:.3}", self.auroc_offset));
        }
        parts.push(format!("{:.1} s", self.wall_s));
        match self.learned {
            Some(true) => parts.push("learned".into()),
            Some(false) => parts.push(format!("NOT learned ({})", self.not_learned.join("; "))),
            None => {}
        }
        write!(f, " {}", parts.join(", "))
    }
}

/// What an execution of pending runs reports.
#[derive(Debug, Clone, Copy)]
pub enum Progress<'a> {
    /// Before any run: the experiment's planned runs, how many are done already, and how many
    /// this execution takes on.
    Planned {
        experiment: &'a str,
        total: usize,
        done: usize,
        pending: usize,
    },
    /// A run is claimed and begins (`index` 0-based among the `pending`).
    RunStarted {
        plan: &'a RunPlan,
        index: usize,
        pending: usize,
    },
    /// A network of the run finished an epoch.
    Epoch {
        plan: &'a RunPlan,
        epoch: EpochProgress,
    },
    /// A step of the run in words (a self-labelling day beginning).
    Note {
        plan: &'a RunPlan,
        event: RunEvent<'a>,
    },
    /// The run is done and committed.
    RunFinished {
        plan: &'a RunPlan,
        index: usize,
        pending: usize,
        summary: &'a RunSummary,
    },
    /// The run failed; its `run.json` holds the error.
    RunFailed {
        plan: &'a RunPlan,
        index: usize,
        pending: usize,
        error: &'a str,
        seconds: f64,
    },
    /// The run was left to another worker.
    RunSkipped {
        plan: &'a RunPlan,
        index: usize,
        pending: usize,
        reason: SkipReason,
    },
    /// Something the user should know that fails nothing (a run complete but not indexed, a
    /// damaged run folder moved aside).
    Warning {
        plan: Option<&'a RunPlan>,
        message: &'a str,
    },
}

impl<'a> Progress<'a> {
    /// A run's own event, as the execution reports it.
    pub fn of_run(plan: &'a RunPlan, event: RunEvent<'a>) -> Self {
        match event {
            RunEvent::Epoch(epoch) => Progress::Epoch { plan, epoch },
            other => Progress::Note { plan, event: other },
        }
    }

    /// The run the event is about, if it is about one.
    pub fn plan(&self) -> Option<&'a RunPlan> {
        match *self {
            Progress::Planned { .. } => None,
            Progress::RunStarted { plan, .. }
            | Progress::Epoch { plan, .. }
            | Progress::Note { plan, .. }
            | Progress::RunFinished { plan, .. }
            | Progress::RunFailed { plan, .. }
            | Progress::RunSkipped { plan, .. } => Some(plan),
            Progress::Warning { plan, .. } => plan,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn summary() -> RunSummary {
        RunSummary {
            run_id: "0123456789abcdef".into(),
            experiment: "e".into(),
            model: "tcn".into(),
            arch: "tcn".into(),
            fold: "loso-u03".into(),
            user: Some("u03".into()),
            seed: 7,
            epochs: Some(8),
            best_val_loss: Some(0.41234),
            auroc_offset: 0,
            auroc: Some(0.9126),
            learned: Some(true),
            not_learned: Vec::new(),
            wall_s: 12.34,
        }
    }

    #[test]
    fn a_summary_line_names_the_run_and_its_results() {
        assert_eq!(
            summary().to_string(),
            "01234567 tcn user u03 seed 7: 8 epochs, best val loss 0.4123, AUROC@0 0.913, \
             12.3 s, learned"
        );
        let flagged = RunSummary {
            learned: Some(false),
            not_learned: vec!["day 0: flat".into(), "day 1: chance".into()],
            ..summary()
        };
        assert!(
            flagged
                .to_string()
                .ends_with(", NOT learned (day 0: flat; day 1: chance)"),
            "{flagged}"
        );
    }

    #[test]
    fn a_forest_summary_leaves_out_what_it_has_not() {
        let forest = RunSummary {
            model: "rf".into(),
            arch: "random-forest".into(),
            user: None,
            fold: "kfold-1-of-3".into(),
            epochs: None,
            best_val_loss: None,
            learned: None,
            ..summary()
        };
        assert_eq!(
            forest.to_string(),
            "01234567 rf kfold-1-of-3 seed 7: AUROC@0 0.913, 12.3 s"
        );
        let short = RunSummary {
            run_id: "abc".into(),
            ..forest
        };
        assert_eq!(short.id_prefix(), "abc");
    }

    #[test]
    fn run_events_read_as_log_lines() {
        let epoch = RunEvent::Epoch(EpochProgress {
            epoch: 3,
            max_epochs: 8,
            train_loss: 0.5,
            val_loss: Some(0.25),
            val_auroc: None,
            best: true,
            seconds: 1.0,
        });
        assert_eq!(epoch.to_string(), "epoch 3/8 loss 0.5000 val 0.2500");
        let day = RunEvent::Day {
            day: 1,
            days: 3,
            what: "training",
        };
        assert_eq!(day.to_string(), "day 1: training");
    }
}
