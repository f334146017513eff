//! The registry: a DuckDB catalog of runs and SQL views over their Parquet results.
//!
//! Runs write their results as Parquet files into their own folder; the Parquet files are the
//! source of truth. The registry indexes those folders in a DuckDB file (the *catalog*), copying
//! their rows into its tables, so that a question about a sweep is one SQL query that does not
//! open thousands of files. The catalog can be rebuilt from the folders at any time
//! ([`Registry::rebuild`]).
//!
//! ```no_run
//! use gaitcast_registry::Registry;
//!
//! # fn main() -> Result<(), gaitcast_registry::RegistryError> {
//! let mut registry = Registry::open("registry")?;
//! registry.index_run("registry/runs/3f2a9c")?;
//! let mean = registry.query(
//!     r#"SELECT model, avg(value) AS auroc FROM run_metrics
//!        WHERE metric = 'auroc' AND class = 'macro' AND "offset" = 0
//!        GROUP BY model ORDER BY model"#,
//! )?;
//! print!("{}", mean.to_table());
//! # Ok(())
//! # }
//! ```
//!
//! # Layout
//!
//! ```text
//! <root>/                      typically registry/
//!   gaitcast.duckdb            the catalog (this crate is the only one that opens it)
//!   runs/<run-id>/             one complete run: run.json, *.parquet, model/
//!   runs/.tmp-<run-id>-<pid>/  a run being written; renamed into place when complete
//!   experiments/<name>.yaml    copies of the specs added, with <name>.json (origin, time)
//!   deployments.jsonl          every deployment recorded, one JSON object a line
//!   suit-evals/<eval-id>/      the suit pipeline replayed offline on recorded sequences:
//!                              eval.json, suit_steps.parquet, suit_switches.parquet
//!   suits/<device>/            the bundle last accepted by each suit (gaitcast bridge serve)
//! ```
//!
//! A folder under `runs/` whose name starts with a dot is never read: not by indexing, not by
//! the views.
//!
//! # Tables
//!
//! - `experiments(name, spec_path, spec_yaml, added_at)`: one row per experiment; an experiment
//!   known only from its runs has no spec.
//! - `runs(run_id, experiment, model, arch, protocol, fold, "user", seed, arm, "day", params,
//!   dataset, dataset_fingerprint, code_version, status, error, started_at, finished_at,
//!   wall_s, path)`: one row per run folder, from its `run.json`. `fold` is text, `params` the
//!   parameters as JSON text, `status` `done` or `failed`, `path` the folder relative to the
//!   root (`runs/<run-id>`), timestamps `TIMESTAMPTZ`.
//! - `run_params(run_id, "key", "value", number)`: `params` flattened to dotted keys
//!   (`opt.lr`), `value` as text, `number` where the value is a number. The bundled DuckDB has
//!   no JSON extension, so this is how a sweep is grouped by a parameter.
//! - `models(model_id, run_id, experiment, model, arch, path, created_at)`: one row per run
//!   with a `model/` folder; the model id is the run id.
//! - `deployments(id, suit, model_id, published_at, outcome, detail)`: what the bridge recorded.
//! - `model_aliases(id, alias, model_id, set_at, note)`: every change of a model alias (the
//!   copy of `aliases.jsonl`); views `current_aliases(alias, model_id, set_at, note, changes)`
//!   and `fleet(suit, serving, aliases, last_model, last_outcome, last_at, last_detail)`: each
//!   suit's model now, the aliases naming it, and its last deployment.
//! - `run_system(run_id, host, pid, cores, threads, cpu_s, thread_cpu_s, peak_rss_mb,
//!   shared_runs)`: what a run cost the machine, from `run.json`'s `system` (runs written
//!   before it have no row).
//!
//! # Result tables and views
//!
//! The rows of every run folder's Parquet files are copied into tables of the catalog when the
//! run is indexed (one `INSERT … SELECT FROM read_parquet` of that run's file per kind, in the
//! indexing transaction; see *Ingestion* below), so a query reads DuckDB's own storage,
//! whatever the number of runs. `predictions` alone stays a view over the files
//! (`runs/[!.]*/predictions.parquet`, read with `union_by_name`): a run keeps every stored step at
//! each stored offset, too much to copy. Each has the contract's columns (a file written before a
//! column existed reads it as NULL):
//!
//! - `metrics(run_id, experiment, model, dataset, "user", "offset", metric, class, value, n,
//!   n_classes)`; `metric` is `auroc`, `auroc_repeat`, `accuracy`, …; `class` `macro`, `SA`,
//!   `LG`, `SD`. A user is keyed by (`dataset`, `user`): with a `test-dataset` every model is
//!   also scored on each user of the second dataset. `n_classes` is the number of classes a
//!   macro AUROC averaged (fewer than 3 when the scored steps lack a class; 1 on per-class
//!   rows); a scored set with a single class has a macro row with `value` NULL. Files written
//!   before these columns existed read them as NULL.
//! - `predictions(run_id, dataset, "user", sequence, t, "offset", p_sa, p_lg, p_sd, label)`.
//! - `confusion(run_id, dataset, "user", "offset", truth, predicted, count)`.
//! - `train_log(run_id, epoch, train_loss, val_loss, val_auroc, seconds)`.
//! - `days(run_id, experiment, model, "user", arm, ordering, "day", added_sequences,
//!   pseudo_label_accuracy, pseudo_label_coverage, auroc, n, n_classes, delta,
//!   pseudo_label_without_truth, sequences)`: one row per day of a self-labelling run (day 0
//!   trains on the other users only); `delta` is the δ its arm labelled at, `sequences` the
//!   day's test sequences.
//! - `experiment_versions(experiment, version, spec_sha256, recorded_at, spec_path, spec_yaml)`:
//!   every distinct spec text recorded under an experiment's name, oldest first, never
//!   rewritten (the `experiments` row is only the current one).
//! - `declarations(experiment, number, declared_at, spec_sha256, note)` and
//!   `declared_claims(experiment, number, declared_at, claim, kind, models, recipe_sha256)`:
//!   every declaration (`gaitcast experiment declare`), append-only, from the committed
//!   `<spec>.declared.jsonl`; `experiment_claims(experiment, claim, kind, models,
//!   recipe_sha256, runs)`: the current spec's claims and the runs each reads; view
//!   `claim_status`: each current claim `declared` or `exploratory`, with its `reason`,
//!   `declared_at` and `first_result` ([`declare`]).
//! - `pseudo_labels(run_id, experiment, model, "user", arm, ordering, "day", truth, label,
//!   count)`: per day, the labels an arm added against the truth, one row per cell (`none`: no
//!   walking label in the truth, or no label given).
//! - `fits(run_id, experiment, model, "day", epochs_run, best_epoch, train_loss, chance_loss,
//!   val_loss, val_auroc, val_sequences, val_users, validation, learned, reasons)`: one row per
//!   model a run trained (day 0 for cross-validation): the kept epoch, its training loss
//!   against the best constant predictor's, what it validated on, and whether it learned
//!   (`learned` false with the `reasons` otherwise; a forest is never flagged).
//!
//! From `suit-evals/<eval-id>/<name>.parquet` (written by `gaitcast suit eval`, ingested when it
//! calls [`Registry::refresh_views`] and by [`Registry::index_new`]):
//!
//! - `suit_steps(eval_id, model_id, experiment, model, sequence, "user", leg, t1, t2, t3,
//!   detected_at, detected_s, class, truth, correct, p_sa, p_lg, p_sd, kind, transition)`:
//!   every step the suit pipeline classified at its T2, with the ground truth over T1..T3
//!   (`NULL` when excluded), `kind` `steady` or `transition` and a transition step's switch
//!   (`LG>SA`; the definition is `gaitcast_suit::eval`'s);
//! - `suit_switches(eval_id, model_id, experiment, model, sequence, "user", sample, time_s,
//!   "from", "to", detected, step_leg, latency_s, detection_latency_s, first_step_t2,
//!   lag_steps, lag_s)`: every ground-truth mode switch, how late the first step of the new mode
//!   was classified as such, and the lead (negative) or lag in steps and seconds against the
//!   first step taken in the new mode.
//!
//! Joined with the run's identity from `runs`:
//!
//! - `run_metrics`: `metrics` + `arch, protocol, fold, seed, arm, "day", status`.
//! - `run_predictions`, `run_confusion`: the view + `experiment, model, arch, protocol, fold,
//!   seed, arm, "day"`.
//! - `run_train_log`: `train_log` + `experiment, model, arch, protocol, fold, "user", seed, arm,
//!   "day"`.
//! - `run_days`: `days` + `arch, fold, seed, status`.
//!
//! From the running sums of `metrics` (table `metric_sums(experiment, model, dataset, "user",
//! metric, class, "offset", "rows", "values", total, total_sq)`, kept in step by every index
//! and load; `crate::sums`), answers whose cost does not grow with the number of runs:
//!
//! - `metric_means`: per (experiment, model, dataset, user, metric, class, offset) the `rows`,
//!   the non-NULL `values`, their `mean` and `sd` over runs;
//! - `model_curves`: per (model, metric, class, offset) over every experiment, dataset and
//!   user, the `mean` that `avg(value)` over `run_metrics` gives (to rounding): the per-model
//!   curve, e.g. `SELECT model, "offset", mean FROM model_curves WHERE metric = 'auroc' AND
//!   class = 'macro'`.
//! - `experiment_fits`: `fits` per experiment (a shared run under each) + `arch, fold, "user",
//!   seed, arm, status`. The runs that did not learn:
//!   `SELECT experiment, fold, seed, reasons FROM experiment_fits WHERE NOT learned`.
//!
//! `offset`, `user` and `day` are SQL keywords: quote them (`"offset"`).
//!
//! # Example queries
//!
//! ```sql
//! -- Mean macro AUROC at offset 0 per model, over users (and seeds).
//! SELECT model, avg(value) FROM run_metrics
//! WHERE metric = 'auroc' AND class = 'macro' AND "offset" = 0 GROUP BY model;
//!
//! -- The AUROC curve over target offsets, per model (the paper's Fig. 4).
//! SELECT model, "offset", avg(value) AS auroc FROM run_metrics
//! WHERE experiment = 'paper-loso' AND metric = 'auroc' AND class = 'macro'
//! GROUP BY ALL ORDER BY model, "offset";
//!
//! -- δ: the best offset per model.
//! SELECT model, arg_max("offset", auroc) AS delta, max(auroc) FROM (
//!   SELECT model, "offset", avg(value) AS auroc FROM run_metrics
//!   WHERE metric = 'auroc' AND class = 'macro' GROUP BY ALL) GROUP BY model;
//!
//! -- Step accuracy and median switch latency of the suit pipeline, per user.
//! SELECT s."user", avg(CAST(correct AS DOUBLE)) AS accuracy, count(*) AS steps
//! FROM suit_steps AS s WHERE truth IS NOT NULL GROUP BY ALL ORDER BY 1;
//! SELECT "user", median(latency_s), count(*) FILTER (NOT detected) AS missed
//! FROM suit_switches GROUP BY ALL ORDER BY 1;
//!
//! -- Steady against transition steps, and each transition's share recognised in time.
//! SELECT kind, transition, count(*), avg(CAST(correct AS DOUBLE)) FROM suit_steps
//! WHERE kind IS NOT NULL GROUP BY ALL ORDER BY 1, 2;
//! SELECT "from" || '>' || "to" AS transition, avg(CAST(coalesce(lag_steps < 0, false) AS DOUBLE)) AS before,
//! median(lag_steps), median(lag_s) FROM suit_switches WHERE first_step_t2 IS NOT NULL
//! GROUP BY ALL ORDER BY 1;
//!
//! -- The self-labelling day plot: AUROC per arm and day.
//! SELECT arm, "day", avg(value) FROM run_metrics
//! WHERE protocol = 'self-labelling-days' AND metric = 'auroc' AND class = 'macro'
//!   AND "offset" = 0 GROUP BY ALL ORDER BY arm, "day";
//!
//! -- A sweep grouped by its learning rate.
//! SELECT p.number AS lr, avg(m.value) FROM run_metrics AS m JOIN run_params AS p USING (run_id)
//! WHERE p."key" = 'lr' AND m.metric = 'auroc' AND m.class = 'macro' AND m."offset" = 0
//! GROUP BY ALL ORDER BY lr;
//!
//! -- What failed, and why.
//! SELECT run_id, model, fold, error FROM runs WHERE status = 'failed';
//! ```
//!
//! # Queries change nothing
//!
//! [`Registry::query`] answers one read-only statement (`SELECT`, `WITH`, `FROM`, `DESCRIBE`,
//! `SHOW`, `SUMMARIZE`): DuckDB's `query()` table function parses it and accepts a single
//! `SELECT`-like statement only, and it runs in a transaction that is rolled back. A
//! `DELETE FROM runs` or `DROP VIEW metrics` is refused with DuckDB's message.
//!
//! # One writer
//!
//! DuckDB lets one process write a database file (and readers only while no one writes). So
//! workers never open the catalog: they write their run folder (Parquet and `run.json`) and
//! rename it into place, and one process (the runner's coordinator) indexes finished runs.
//! [`Registry::open`] fails with [`RegistryError::Locked`], naming the holder, while another
//! process holds the file. A writer should hold the catalog only as long as it indexes, so that
//! `gaitcast query` can open it read-only in between ([`Registry::open_read_only`]); to read
//! while a writer holds it, [`Registry::snapshot`] builds an in-memory catalog from the files.
//! Every reader (the CLI, the report) opens it with [`Registry::open_for_reading`], which does
//! the one or, when the file is locked, the other.
//!
//! # The typed API
//!
//! Identities are validated newtypes ([`RunId`], [`ModelId`], [`ExperimentName`],
//! [`DeviceName`]: safe path segments, checked on construction); look-ups take them (or text,
//! checked on the way in, [`IdArg`]) and every statement with a value in it binds it as a
//! parameter. Above the tables the registry answers the questions every caller shares:
//!
//! - [`ModelRef`] (`id | id prefix | experiment:model | best`) → [`Registry::resolve_model`],
//!   [`Registry::models_matching`];
//! - [`Registry::delta`]: δ, defined once, over an experiment's runs as `experiment_runs` lists
//!   them (shared runs included); an experiment with no macro AUROC per offset is
//!   [`RegistryError::NoDelta`], never a default;
//! - [`Registry::suit_history`], [`Registry::suit_histories`] and [`Registry::rollback_target`]:
//!   what a suit serves and what a rollback publishes again.
//!
//! # Ingestion
//!
//! The Parquet files stay the source of truth; the tables are a copy the catalog keeps in step:
//!
//! - [`Registry::index_run`] replaces one run's rows (deleting them first only when the run was
//!   ingested before, so a new run's cost does not depend on the history);
//! - [`Registry::index_changed`] indexes the runs the catalog lacks and again those whose
//!   files changed since (`ingested(folder, signature)`: names, sizes, times and inodes of a
//!   folder's files), and forgets the rows of folders that are gone: one `stat` per file of
//!   every folder;
//! - [`Registry::index_new`] does the same but skips the walk when `runs/` itself is unchanged
//!   since the last call (its time, size and inode, stored once older than two seconds): runs
//!   enter and leave `runs/` only by rename, so nothing can be new, and a call with nothing new
//!   costs the same at 100 or 100,000 runs;
//! - [`Registry::rebuild`] and [`Registry::snapshot`] read everything in bulk: one statement per
//!   kind over the list of every folder's file (files of one Parquet schema read as one, without
//!   DuckDB unifying their schemas file by file; no insertion order kept), `run.json` through
//!   DuckDB's appender, the folders read and checked on every core;
//! - `metrics` is kept sorted by metric and class, so that a curve (the macro AUROC per offset)
//!   reads only the row groups of its metric: a bulk load inserts in that order, and the runs
//!   indexed one by one append unsorted until the tail exceeds a fifth of the table (and 100,000
//!   rows), when the next indexing sorts the table again in one transaction (about twenty times
//!   on the way to 10,000 runs: a constant cost per run on average);
//! - a run with a Parquet file that cannot be read is moved aside to `runs/.damaged-<id>-<pid>`
//!   ([`RegistryError::DamagedRun`]) and forgotten, on each of those paths, so the next `run`
//!   recomputes it.
//!
//! Rows appear once their folder is indexed (a finished run the catalog was too busy to index
//! is in `runs/` but not yet in `metrics`: `gaitcast query` says so).
//!
//! # Schema versions
//!
//! `gaitcast_meta` holds the schema version (2), the column contract the tables were made for,
//! and the root the `predictions` view reads; an open reads it in one statement and nothing else,
//! so opening costs the same at ten runs and at ten thousand. A catalog of schema 1 (every kind a
//! view over the files) is upgraded by its first writable open (the tables filled from the
//! files once); read-only, it still answers, from temporary views over the files, and says that
//! one writable open makes it fast ([`RegistryWarning::LegacyCatalog`]). A build whose column contract adds a column adds it to the
//! tables on a writable open.
//!
//! # Moving the registry
//!
//! The catalog stores run folders relative to the root; the tables name no path. The
//! `predictions` view names the root it was written for: a writable open at another place
//! writes it again, and a read-only one makes its own temporary `predictions` and
//! `run_predictions` for the new place, so a moved registry folder works on its next open.
//!
//! # Warnings
//!
//! The registry prints nothing. What it works around without failing (a read-only open of a
//! schema-1 catalog, a damaged run moved aside while the tables are filled, a torn last line of
//! the deployment log) is a [`RegistryWarning`] that the handle keeps
//! ([`Registry::warnings`], [`Registry::take_warnings`]; [`append_deployment`] returns its
//! own), for the program to show: the CLI prints each on stderr.

pub mod alias;
mod catalog;
pub mod declare;
mod deploy;
mod error;
pub mod history;
mod ids;
mod index;
mod ingest;
mod meta;
mod open;
mod query;
mod record;
mod resolve;
mod result;
pub mod rows;
mod sums;
mod unindexed;
mod views;
mod warning;

pub use alias::AliasChange;
pub use catalog::{DB_FILE, DEPLOYMENT_LOG, EXPERIMENTS_DIR, RUNS_DIR, done_runs};
pub use declare::{ClaimStatus, Declaration, ExperimentClaim};
pub use deploy::{ACCEPTED, Deployment, NewDeployment, Rollback, SuitHistory, append_deployment};
pub use error::{RegistryError, Result};
pub use gaitcast_layout::RegistryLayout;
pub use gaitcast_layout::now_rfc3339;
pub use history::ExperimentVersion;
pub use ids::{DeviceName, ExperimentName, IdArg, ModelId, RunId};
pub use index::{IndexReport, PlannedExperiment, SkippedRun, planned_experiments};
pub use open::{Access, Registry};
pub use query::{Experiment, ModelEntry, RunEntry};
pub use record::{Arm, RUN_JSON, RunRecord, RunStatus, RunSystem};
pub use resolve::{Delta, ModelRef, Resolution, Resolved};
pub use result::{QueryResult, Value};
pub use warning::RegistryWarning;
