//! The plain data a report is rendered from.
//!
//! The caller (the CLI, over the registry's SQL views) fills these structs; this crate never
//! reads a registry itself. Every struct is `serde`-friendly: optional fields and lists default
//! when absent, so an [`ExperimentData`] can also be written to and read back from JSON (the
//! example binary and the tests do).
//!
//! Conventions:
//! - models, users, arms and classes are identified by their names as text; the order in which a
//!   model first appears (runs, then per-user scores, curves, confusion cells, training logs) is
//!   the order of the table columns and of the plot colours;
//! - offsets are target-window offsets in samples (`0` is the current time `k`, negative is the
//!   past), converted to seconds with [`ExperimentData::rate_hz`];
//! - AUROC values are macro one-vs-rest AUROC in `[0, 1]`; a value that is not finite is shown as
//!   "n/a" and left out of plots and statistics;
//! - class indices (timeline) index [`ExperimentData::classes`].

use serde::{Deserialize, Serialize};

/// The classes in the paper's order: stair ascent, level ground, stair descent.
pub const DEFAULT_CLASSES: [&str; 3] = ["SA", "LG", "SD"];

fn default_classes() -> Vec<String> {
    DEFAULT_CLASSES.iter().map(|c| (*c).to_owned()).collect()
}

/// Everything one experiment's page shows.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExperimentData {
    /// The experiment's (spec's) name; the page title.
    pub name: String,
    /// The spec's description, shown under the title.
    #[serde(default)]
    pub description: Option<String>,
    /// The spec's YAML text as it was added to the registry.
    #[serde(default)]
    pub spec_yaml: String,
    /// The code version that produced the runs (e.g. a git describe string).
    #[serde(default)]
    pub code_version: String,
    /// The dataset as the spec names it (e.g. `data/hugadb-v1`).
    #[serde(default)]
    pub dataset: String,
    /// The dataset's content fingerprint.
    #[serde(default)]
    pub dataset_fingerprint: String,
    /// Whether the dataset is synthetic: the page then carries a banner saying its numbers are
    /// not results.
    #[serde(default)]
    pub synthetic: bool,
    /// When the page's data was read (any text, e.g. RFC 3339); the renderer never reads the
    /// clock, so that the same data always gives the same page.
    #[serde(default)]
    pub generated_at: Option<String>,
    /// Class names in index order; defaults to [`DEFAULT_CLASSES`].
    #[serde(default = "default_classes")]
    pub classes: Vec<String>,
    /// Every run of the experiment, done or failed.
    #[serde(default)]
    pub runs: Vec<RunInfo>,
    /// Per-user AUROC at offset 0: one value per model, user and seed. The renderer averages
    /// each user's seeds before any mean, interval or test (the user is the independent unit)
    /// and shows the spread over seeds.
    #[serde(default)]
    pub user_auroc: Vec<UserScore>,
    /// Per-user values of the other metrics and offsets that [`ExperimentData::comparisons`]
    /// name (AUROC at offset 0 is [`ExperimentData::user_auroc`]); one per model, user, seed.
    #[serde(default)]
    pub metric_scores: Vec<MetricScore>,
    /// The comparisons the spec declared (`compare:`), in spec order: the only ones tested in
    /// the declared direction and Holm-adjusted together.
    #[serde(default)]
    pub comparisons: Vec<DeclaredComparison>,
    /// Why the declared comparisons could not be read (e.g. the stored spec does not parse);
    /// shown above the tests, which are then all exploratory.
    #[serde(default)]
    pub comparisons_note: Option<String>,
    /// AUROC against target-window offset, mean over users.
    #[serde(default)]
    pub offset_curves: Vec<CurvePoint>,
    /// Sampling rate in Hz: converts offsets (samples) to seconds. Must be positive when there
    /// are offset curves.
    #[serde(default)]
    pub rate_hz: f64,
    /// δ, the offset (samples) with the best mean AUROC, marked on the offset plot.
    #[serde(default)]
    pub delta: Option<i32>,
    /// Confusion counts at offset 0, summed over users.
    #[serde(default)]
    pub confusion: Vec<ConfusionCell>,
    /// One sequence's inference, drawn as a timeline.
    #[serde(default)]
    pub timeline: Option<Timeline>,
    /// The self-labelling protocol: AUROC of every run (user × ordering × seed) per day and
    /// arm; the page averages each user's runs before the mean and interval over users.
    #[serde(default)]
    pub days: Vec<DayRun>,
    /// The declared tests of the days (`days-tests:`), computed over users; empty when the spec
    /// declares none.
    #[serde(default)]
    pub days_tests: Vec<DaysTestResult>,
    /// What each arm added per day: the labels against the truth, summed over runs, with each
    /// user's mean accuracy.
    #[serde(default)]
    pub pseudo_labels: Vec<PseudoLabelDay>,
    /// Recipe selection inside the training users (`select:`): per model, outer test user and
    /// candidate, the mean inner AUROC and whether it was chosen.
    #[serde(default)]
    pub selection: Vec<SelectionScore>,
    /// Loss per epoch of each training run.
    #[serde(default)]
    pub train_curves: Vec<TrainPoint>,
    /// The suit pipeline replayed offline on each held-out user (`gaitcast suit eval`): one row
    /// per model and user.
    #[serde(default)]
    pub suit: Vec<SuitUserRow>,
    /// The same per model, user and transition (`LG>SA`, …): its transition steps and switches.
    #[serde(default)]
    pub suit_transitions: Vec<SuitTransitionRow>,
    /// Per model, the switches by their lead or lag in steps against the first new-mode step.
    #[serde(default)]
    pub suit_lags: Vec<SuitLagRow>,
    /// Trained models flagged by the fit check as not learned (shown as warnings, never
    /// hidden: their scores stay in every table).
    #[serde(default)]
    pub not_learned: Vec<FitFlag>,
    /// Macro AUROC values at offset 0 that averaged fewer than three classes, or that have no
    /// value because the scored steps hold a single class.
    #[serde(default)]
    pub partial_classes: Vec<ClassCount>,
    /// External validation (`test-dataset`): per model, user of the second dataset and seed,
    /// the macro AUROC at offset 0. Kept apart from [`ExperimentData::user_auroc`].
    #[serde(default)]
    pub external_auroc: Vec<UserScore>,
    /// The external test dataset's name, when there is one.
    #[serde(default)]
    pub external_dataset: Option<String>,
}

/// A trained model that did not learn, by the fit check of the models crate.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FitFlag {
    pub model: String,
    pub fold: Option<String>,
    pub seed: Option<u64>,
    /// The self-labelling day (0 for cross-validation).
    pub day: i64,
    pub reasons: String,
}

/// How many classes a user's macro AUROC averaged (`auroc` `None`: no value, one class).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ClassCount {
    pub model: String,
    pub user: String,
    pub seed: Option<u64>,
    pub n_classes: i64,
    pub auroc: Option<f64>,
}

impl Default for ExperimentData {
    /// An empty experiment with the paper's classes and no data: every section is omitted.
    fn default() -> Self {
        Self {
            name: String::new(),
            description: None,
            spec_yaml: String::new(),
            code_version: String::new(),
            dataset: String::new(),
            dataset_fingerprint: String::new(),
            synthetic: false,
            generated_at: None,
            classes: default_classes(),
            runs: Vec::new(),
            user_auroc: Vec::new(),
            metric_scores: Vec::new(),
            comparisons: Vec::new(),
            comparisons_note: None,
            offset_curves: Vec::new(),
            rate_hz: 0.0,
            delta: None,
            confusion: Vec::new(),
            timeline: None,
            days: Vec::new(),
            days_tests: Vec::new(),
            pseudo_labels: Vec::new(),
            selection: Vec::new(),
            train_curves: Vec::new(),
            suit: Vec::new(),
            suit_transitions: Vec::new(),
            suit_lags: Vec::new(),
            not_learned: Vec::new(),
            partial_classes: Vec::new(),
            external_auroc: Vec::new(),
            external_dataset: None,
        }
    }
}

/// One run, as `run.json` describes it.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RunInfo {
    /// The run's content id.
    pub run_id: String,
    /// The model's name in the spec.
    pub model: String,
    /// The architecture (`tcn`, `transformer`, `random-forest`).
    #[serde(default)]
    pub arch: String,
    /// The fold (number or name, as text).
    #[serde(default)]
    pub fold: Option<String>,
    /// The test (new) user.
    #[serde(default)]
    pub user: Option<String>,
    /// The seed.
    #[serde(default)]
    pub seed: Option<u64>,
    /// The self-labelling arm (`ground-truth`, `self-label`, `thresholded`).
    #[serde(default)]
    pub arm: Option<String>,
    /// The self-labelling day.
    #[serde(default)]
    pub day: Option<i64>,
    /// `done` or `failed`.
    #[serde(default)]
    pub status: String,
    /// Why a failed run failed.
    #[serde(default)]
    pub error: Option<String>,
    /// Wall-clock duration in seconds.
    #[serde(default)]
    pub wall_s: Option<f64>,
    /// CPU time of the process while it ran, seconds (the registry's `run_system`).
    #[serde(default)]
    pub cpu_s: Option<f64>,
    /// The process's peak resident memory when it ended, MiB.
    #[serde(default)]
    pub peak_rss_mb: Option<f64>,
    /// Other runs that shared its process (then CPU and memory are the process's).
    #[serde(default)]
    pub shared_runs: Option<u32>,
    /// The host it ran on.
    #[serde(default)]
    pub host: Option<String>,
}

/// One model's AUROC on one user (offset 0, macro one-vs-rest).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct UserScore {
    /// The model's name.
    pub model: String,
    /// The held-out user.
    pub user: String,
    /// Macro one-vs-rest AUROC at offset 0.
    pub auroc: f64,
    /// The run's seed; `None` counts as one seed of its own.
    #[serde(default)]
    pub seed: Option<u64>,
}

/// One model's value of a metric at an offset on one user and seed (class `macro`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MetricScore {
    /// The model's name.
    pub model: String,
    /// The held-out user.
    pub user: String,
    /// The run's seed; `None` counts as one seed of its own.
    #[serde(default)]
    pub seed: Option<u64>,
    /// The metric's name in the registry (`auroc`, `accuracy`).
    pub metric: String,
    /// Target-window offset in samples.
    #[serde(default)]
    pub offset: i32,
    /// The value.
    pub value: f64,
}

fn auroc_name() -> String {
    "auroc".to_owned()
}

/// A comparison the spec states (`compare:`): `model` against `against`, per user (seeds
/// averaged), paired, with the stated alternative about `model − against`; declared or
/// exploratory by [`Self::claim`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DeclaredComparison {
    /// The model tested.
    pub model: String,
    /// The model it is tested against.
    pub against: String,
    /// The declared alternative (`greater`: `model` scores higher).
    pub alternative: gaitcast_eval::Alternative,
    /// The metric (`auroc`, the default, or `accuracy`).
    #[serde(default = "auroc_name")]
    pub metric: String,
    /// Target-window offset in samples (default 0, the current time).
    #[serde(default)]
    pub offset: i32,
    /// How the registry's declarations judge this comparison; `None`: not known (then it is
    /// exploratory).
    #[serde(default)]
    pub claim: Option<ClaimState>,
}

impl DeclaredComparison {
    /// Whether a declaration older than every result it reads covers it.
    pub fn is_declared(&self) -> bool {
        self.claim.as_ref().is_some_and(|c| c.declared)
    }
}

/// A claim's standing (the registry's `claim_status`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ClaimState {
    pub declared: bool,
    /// `declared (declared before any result; declared …, first result …)` and the like.
    pub detail: String,
}

impl ClaimState {
    /// The words for a claim's standing: its detail, or, for a claim the registry has no
    /// standing of, that it is exploratory.
    pub fn detail_of(claim: Option<&ClaimState>) -> String {
        claim.map_or_else(
            || "exploratory (no declaration recorded for it)".to_owned(),
            |c| c.detail.clone(),
        )
    }
}

/// What a point of an offset curve belongs to.
#[derive(
    Clone, Copy, Debug, Default, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum CurveKind {
    /// The model's own estimate at each offset of the target window (solid line).
    #[default]
    Model,
    /// The baseline that repeats the model's estimate at `k` for every offset (dashed line).
    Repeat,
}

impl CurveKind {
    /// The spelling used in `data-kind` attributes and in JSON.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Model => "model",
            Self::Repeat => "repeat",
        }
    }
}

/// One point of an AUROC-against-offset curve.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CurvePoint {
    /// The model's name.
    pub model: String,
    /// Target-window offset in samples.
    pub offset: i32,
    /// AUROC, mean over users.
    pub auroc: f64,
    /// The model's own estimate or the repeat baseline.
    #[serde(default)]
    pub kind: CurveKind,
    /// Optional 95 % interval over users (lower end), drawn as a light band around model
    /// curves.
    #[serde(default)]
    pub ci_low: Option<f64>,
    /// Upper end of the interval.
    #[serde(default)]
    pub ci_high: Option<f64>,
}

/// One cell of a model's confusion matrix (rows: truth, columns: prediction).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ConfusionCell {
    /// The model's name.
    pub model: String,
    /// The true class's name.
    pub truth: String,
    /// The predicted class's name.
    pub predicted: String,
    /// Samples with that truth and prediction.
    pub count: u64,
}

/// One input signal of a [`Timeline`].
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Signal {
    /// The feature's name (e.g. `left_thigh_angle`).
    pub name: String,
    /// The unit of its values (e.g. `deg`), shown on the axis label.
    #[serde(default)]
    pub unit: Option<String>,
    /// One value per sample of [`Timeline::t`]; non-finite values break the line.
    pub values: Vec<f64>,
}

/// The target-window probabilities produced at one step `k` (the paper's Fig. 6 heat map).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct WindowProbs {
    /// Target-window offsets in samples, relative to [`Timeline::k`].
    pub offsets: Vec<i32>,
    /// One row per offset, one probability per class.
    pub probs: Vec<Vec<f64>>,
}

/// One sequence's inference: what the model saw and what it said.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Timeline {
    /// The model shown.
    pub model: String,
    /// The sequence's user.
    #[serde(default)]
    pub user: Option<String>,
    /// The sequence's name.
    #[serde(default)]
    pub sequence: Option<String>,
    /// Time of each sample in seconds.
    pub t: Vec<f64>,
    /// The input features, one value per sample each.
    #[serde(default)]
    pub signals: Vec<Signal>,
    /// The index (into `t`) of the step `k` whose input window and target window are shown.
    pub k: usize,
    /// The input window's length `M + 1` in samples; it ends at `k`.
    pub input_window: usize,
    /// Ground-truth class index per sample (`None`: excluded or unlabelled).
    #[serde(default)]
    pub labels: Vec<Option<usize>>,
    /// The model's estimate at the current time for each step (`None`: no estimate yet).
    #[serde(default)]
    pub estimates: Vec<Option<usize>>,
    /// The target-window probabilities at step `k`.
    #[serde(default)]
    pub window_probs: Option<WindowProbs>,
    /// Alternatively, per-step probabilities (one row per sample, one value per class; empty
    /// rows for steps without any), drawn as a heat map over the whole sequence.
    #[serde(default)]
    pub step_probs: Vec<Vec<f64>>,
}

/// One declared test of the self-labelling days, over users (`a − b`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DaysTestResult {
    /// `improves` (one-sided, Holm over the family) or `versus` (two-sided, with a margin).
    pub kind: String,
    /// The claim's canonical text (the registry's `claim_status.claim`).
    #[serde(default)]
    pub claim_key: String,
    /// How the declarations judge it; `None`: not known (exploratory).
    #[serde(default)]
    pub claim: Option<ClaimState>,
    /// What is tested, in words (`self-label: day 2 > day 0`).
    pub label: String,
    pub alternative: String,
    /// Users with both sides.
    pub n: usize,
    /// Users whose `a` is higher.
    pub a_higher: usize,
    pub mean_a: Option<f64>,
    pub mean_b: Option<f64>,
    pub mean_difference: Option<f64>,
    /// The Hodges–Lehmann estimate of the paired difference and its exact interval.
    pub hl_estimate: Option<f64>,
    pub hl_low: Option<f64>,
    pub hl_high: Option<f64>,
    pub hl_level: Option<f64>,
    /// W+ of the signed-rank test.
    pub statistic: Option<f64>,
    pub p: Option<f64>,
    /// Holm over the `improves` family.
    pub p_holm: Option<f64>,
    pub why_untested: Option<String>,
    /// The equivalence margin of a `versus` test.
    pub margin: Option<f64>,
    /// The test's outcome in words, by the declared rule.
    pub verdict: String,
}

/// One candidate of one outer fold's recipe selection.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SelectionScore {
    pub model: String,
    /// The outer fold's test user (who steered nothing).
    pub user: String,
    pub candidate: i64,
    /// The candidate's canonical recipe (JSON).
    pub recipe: String,
    /// Mean macro AUROC at k over the inner test users.
    pub mean_auroc: Option<f64>,
    pub chosen: bool,
}

/// The labels an arm added on one day: summed over the runs (users × orderings), with the
/// accuracy on the walking-labelled samples averaged per user first, then over users.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PseudoLabelDay {
    pub arm: String,
    pub day: i64,
    /// Users whose runs added labels that day.
    pub users: usize,
    /// Mean over users of the accuracy on the labelled samples with a walking label.
    pub accuracy: Option<f64>,
    /// The lowest and highest user's accuracy.
    pub accuracy_min: Option<f64>,
    pub accuracy_max: Option<f64>,
    /// Share of the labelled samples without a walking label (standing, turning, …).
    pub without_truth: Option<f64>,
    /// Share of the added sequences' samples that got a label.
    pub coverage: Option<f64>,
    /// `counts[truth][label]`, truth SA, LG, SD, none; label SA, LG, SD, none.
    pub counts: Vec<Vec<i64>>,
}

/// One run's AUROC on one day of one arm of the self-labelling protocol.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct DayRun {
    /// The model's name (the series are per arm, and per model when there are several).
    #[serde(default)]
    pub model: String,
    /// `ground-truth`, `self-label` or `thresholded`.
    pub arm: String,
    /// The day (0: before any of the new user's data is added).
    pub day: i64,
    /// The new user: the unit over which the mean and interval are taken.
    pub user: String,
    /// The ordering of the new user's sequences; orderings of one user are not independent
    /// (they share the user, and day 0 is the same model), so they are averaged first.
    #[serde(default)]
    pub ordering: Option<i64>,
    /// The run's seed.
    #[serde(default)]
    pub seed: Option<u64>,
    /// AUROC on the day's test sequences; not finite: left out.
    pub auroc: f64,
    /// The classes that AUROC averaged (fewer than 3 when the day's test sequences lack one).
    #[serde(default)]
    pub n_classes: Option<i64>,
}

/// One epoch of one training run.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrainPoint {
    /// The model's name.
    pub model: String,
    /// The training run.
    pub run_id: String,
    /// The epoch (from 1).
    pub epoch: u32,
    /// Mean training loss of the epoch.
    pub train_loss: f64,
    /// Validation loss after the epoch, where the run has a validation split.
    #[serde(default)]
    pub val_loss: Option<f64>,
}

/// One model's offline suit evaluation on one held-out user: the suit pipeline (streaming
/// model, gait phase, current-step estimate) run sample by sample over the user's recorded
/// sequences, as `gaitcast suit eval` does.
///
/// A step is scored against the majority ground truth over its span T1..T3 (a mostly excluded
/// step is kept but not scored); a ground-truth mode switch's latency is the time from the first
/// sample of the new mode to the T2 of the first step classified as the new mode (negative when
/// the step containing the switch already is); a switch without such a step before the next
/// one is missed.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SuitUserRow {
    /// The model's name.
    pub model: String,
    /// The held-out user whose sequences were replayed.
    pub user: String,
    /// Steps classified, scored or not.
    #[serde(default)]
    pub steps: u64,
    /// Steps with a ground truth.
    #[serde(default)]
    pub scored: u64,
    /// Correct / scored steps; `None` without scored steps.
    #[serde(default)]
    pub accuracy: Option<f64>,
    /// Ground-truth mode switches.
    #[serde(default)]
    pub switches: u64,
    /// Switches the suit never followed (no step of the new mode before the next switch).
    #[serde(default)]
    pub missed: u64,
    /// Median latency over the followed switches, seconds.
    #[serde(default)]
    pub latency_median_s: Option<f64>,
    /// Mean latency over the followed switches, seconds.
    #[serde(default)]
    pub latency_mean_s: Option<f64>,
    /// The number of evaluated models (seeds) pooled in this row; 0 or 1 is one model.
    #[serde(default)]
    pub n_models: u64,
    /// The evaluation the row comes from (`registry/suit-evals/<eval-id>/`).
    #[serde(default)]
    pub eval_id: Option<String>,
    /// Step level (`gaitcast_suit::eval`'s definition): scored steady steps and of them
    /// correct, transition steps and of them correct; all 0 for an evaluation written before
    /// steps had a kind.
    #[serde(default)]
    pub steady: u64,
    #[serde(default)]
    pub steady_correct: u64,
    #[serde(default)]
    pub transition_steps: u64,
    #[serde(default)]
    pub transition_correct: u64,
    /// Switches with a first new-mode step, and of them those recognised before it.
    #[serde(default)]
    pub with_first_step: u64,
    #[serde(default)]
    pub before: u64,
    /// Median lead (negative) or lag against the first new-mode step over the followed
    /// switches, in steps and seconds.
    #[serde(default)]
    pub lag_median_steps: Option<f64>,
    #[serde(default)]
    pub lag_median_s: Option<f64>,
}

/// The transitions in reading order, level-ground departures and returns first: the names of
/// `gaitcast_suit::eval`'s `TRANSITIONS` (this crate does not depend on it), the order every
/// page and the headline list them in.
pub const TRANSITION_ORDER: [&str; 6] = ["LG>SA", "SA>LG", "LG>SD", "SD>LG", "SA>SD", "SD>SA"];

/// One model's transition steps and switches of one kind (`LG>SA`) on one held-out user.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SuitTransitionRow {
    pub model: String,
    pub user: String,
    /// `from>to`.
    pub transition: String,
    /// Transition steps of this kind, and of them correct.
    #[serde(default)]
    pub steps: u64,
    #[serde(default)]
    pub correct: u64,
    /// Switches of this kind with a first new-mode step, and of them recognised before it.
    #[serde(default)]
    pub switches: u64,
    #[serde(default)]
    pub before: u64,
    /// Median lag over the followed switches of this kind, steps and seconds.
    #[serde(default)]
    pub lag_median_steps: Option<f64>,
    #[serde(default)]
    pub lag_median_s: Option<f64>,
}

/// One model's switches whose lag against the first new-mode step is `bin`: `-2` (two or more
/// steps before), `-1`, `0`, `1`, `2`, `3` (three or more after), `missed`, or `no first step`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SuitLagRow {
    pub model: String,
    pub bin: String,
    #[serde(default)]
    pub switches: u64,
    /// Median lag of these switches, seconds (`None` for `missed` and `no first step`).
    #[serde(default)]
    pub lag_median_s: Option<f64>,
}

/// One experiment on the index page.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct IndexEntry {
    /// The experiment's name.
    pub name: String,
    /// A relative link to its page (e.g. `paper-current-time/index.html`); links with a scheme
    /// (`https:`, `file:`, …) or starting with `/` are refused, to keep the reports a portable,
    /// self-contained folder.
    pub href: String,
    /// The spec's description.
    #[serde(default)]
    pub description: Option<String>,
    /// The dataset as the spec names it.
    #[serde(default)]
    pub dataset: String,
    /// The code version of its runs.
    #[serde(default)]
    pub code_version: String,
    /// Whether its dataset is synthetic.
    #[serde(default)]
    pub synthetic: bool,
    /// The models, in spec order.
    #[serde(default)]
    pub models: Vec<String>,
    /// Runs in all.
    #[serde(default)]
    pub n_runs: usize,
    /// Failed runs.
    #[serde(default)]
    pub n_failed: usize,
    /// A one-line result (e.g. `tcn 0.962 · rf 0.925 mean AUROC`).
    #[serde(default)]
    pub headline: Option<String>,
    /// When its data was read.
    #[serde(default)]
    pub generated_at: Option<String>,
}
