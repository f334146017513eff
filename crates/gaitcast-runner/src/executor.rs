//! Where the pending runs of an experiment execute: the [`Executor`] interface, with this
//! machine ([`Local`]) and a Slurm cluster ([`Slurm`]) behind it. Another engine (Kubernetes
//! indexed Jobs, say) is one more implementation: it submits the pending runs and has each
//! worker execute one through [`crate::runner::execute_one`], which owns claiming, the done
//! check, the commit and indexing.

use crate::error::RunnerError;
use crate::runner::{OnProgress, Planned, Summary, Workspace, execute_pending};
use crate::slurm::{self, SlurmOptions, Submission};

/// What an executor did with an experiment's pending runs.
#[derive(Debug)]
pub enum Execution {
    /// Executed here, to the end.
    Finished(Summary),
    /// Handed to a scheduler (`None`: nothing needed submitting).
    Submitted(Option<Submission>),
}

/// An engine that executes the pending runs of a planned experiment.
pub trait Executor {
    /// Its name, as `--executor` spells it.
    fn name(&self) -> &'static str;

    /// Executes (or submits) every pending run of `planned`.
    fn execute(
        &self,
        ws: &Workspace,
        planned: &Planned,
        on_event: &OnProgress<'_>,
    ) -> Result<Execution, RunnerError>;
}

/// This process, `jobs` runs at a time.
#[derive(Debug, Clone, Copy)]
pub struct Local {
    pub jobs: usize,
}

impl Executor for Local {
    fn name(&self) -> &'static str {
        "local"
    }

    fn execute(
        &self,
        ws: &Workspace,
        planned: &Planned,
        on_event: &OnProgress<'_>,
    ) -> Result<Execution, RunnerError> {
        execute_pending(ws, planned, self.jobs, on_event).map(Execution::Finished)
    }
}

/// One Slurm job array per submission (see [`crate::slurm`]).
#[derive(Debug, Clone, Default)]
pub struct Slurm {
    pub options: SlurmOptions,
}

impl Executor for Slurm {
    fn name(&self) -> &'static str {
        "slurm"
    }

    fn execute(
        &self,
        ws: &Workspace,
        planned: &Planned,
        on_event: &OnProgress<'_>,
    ) -> Result<Execution, RunnerError> {
        slurm::submit(ws, planned, &self.options, on_event).map(Execution::Submitted)
    }
}
