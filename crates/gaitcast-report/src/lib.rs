//! HTML reports for gaitcast experiments: one self-contained page per experiment, and an index
//! page over experiments.
//!
//! The crate renders plain Rust data ([`ExperimentData`], [`IndexEntry`]) that the caller reads
//! from the registry; it never touches the registry (DuckDB) itself. Pages are rendered with
//! minijinja templates compiled into the binary (`include_str!`), the plots are inline SVG
//! written here, the style sheet is inline, and nothing is fetched from a network: a page is one
//! file that opens the same from a laptop's disk, a CI artifact or a printer. There is no
//! JavaScript. The renderer reads no clock and no environment, so the same data always gives the
//! same bytes.
//!
//! Two more pages compare: [`render_compare`] puts experiments, models, sweep variants or runs
//! side by side ([`CompareData`]: per-user table, paired tests over users, offset curves
//! overlaid, parameter differences), and [`render_sweep`] shows a sweep's variants
//! ([`SweepData`]: AUROC against each swept parameter, parallel coordinates of every variant).
//!
//! An experiment's page shows, wherever its data exists (an empty section is left out):
//! - **AUROC per user** — users as rows, models as columns (each user's seeds averaged), mean and
//!   95 % Student-t interval over users ([`gaitcast_eval::mean_ci`]), the spread over seeds when
//!   there are several; the **declared comparisons** ([`ExperimentData::comparisons`]), each a
//!   paired Wilcoxon signed-rank test in its declared direction ([`gaitcast_eval::declared_test`],
//!   which the quickstart's headline uses too) with n, method, statistic, p and the
//!   Holm-adjusted p over the declared set ([`gaitcast_eval::holm_declared`]); every other pair
//!   of models two-sided and labelled exploratory;
//! - **confusion matrices** per model (the paper's Fig. 4): row-normalised fractions and counts,
//!   shaded by the fraction;
//! - **AUROC over the target window** (Fig. 5): every model solid, the "repeat the estimate at
//!   k" baselines dashed, δ dotted; offsets in samples below and in seconds above;
//! - **inference over one sequence** (Fig. 6): the input signals with the input window shaded;
//!   the ground truth, the estimate at k and the target-window probabilities as a heat map;
//! - **suit pipeline**: the offline suit evaluation per held-out user (step accuracy, mode
//!   switches followed and missed, median and mean switch latency), the mean over users with a
//!   95 % Student-t interval of the accuracy, and a per-user dot plot of accuracy and latency;
//! - **self-labelling days** (Fig. 7): AUROC per day and arm, mean and 95 % Student-t interval
//!   over new users (each user's orderings and seeds averaged first), every run a faint dot; an
//!   interval that leaves [0, 1] is listed as computed and drawn clipped at the bound, marked;
//! - **training curves**: loss per epoch, mean per model with each run faintly behind;
//! - **runs and reproduction**: run ids, status, errors, wall times, the code version, the
//!   dataset and its fingerprint, and the experiment's YAML spec.
//!
//! Plots carry `data-plot` on the `<svg>`, `data-series` / `data-kind` on each series and
//! `data-role` on marks (δ, k, the input window, error bars), and table cells carry `data-user`,
//! `data-model`, `data-truth` / `data-predicted`, so that tests can check a page's structure
//! without a browser. Every string from the data is HTML-escaped.
//!
//! ```
//! use gaitcast_report::{ExperimentData, UserScore, render_experiment};
//! let data = ExperimentData {
//!     name: "demo".into(),
//!     user_auroc: vec![
//!         UserScore { model: "tcn".into(), user: "u1".into(), auroc: 0.96, seed: None },
//!         UserScore { model: "tcn".into(), user: "u2".into(), auroc: 0.94, seed: None },
//!     ],
//!     ..Default::default()
//! };
//! let html = render_experiment(&data)?;
//! assert!(html.contains(r#"data-user="u1" data-model="tcn">0.960<"#));
//! # Ok::<(), gaitcast_report::ReportError>(())
//! ```

mod browse;
mod compare;
mod error;
mod fleet;
mod format;
mod input;
mod plots;
mod svg;
mod view;

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use minijinja::{Environment, UndefinedBehavior, Value};

pub use crate::browse::{
    BrowseData, BrowseExperiment, BrowseLink, BrowseRun, experiment_path, render_browse_experiment,
    render_browse_index,
};
pub use crate::compare::{CompareData, CompareItem, ParamRow, SweepData, SweepVariant};
pub use crate::error::{ReportError, Result};
pub use crate::fleet::{AliasRow, FleetData, FleetDeployment, FleetSuit, render_fleet};
pub use crate::input::{
    ClaimState, ClassCount, ConfusionCell, CurveKind, CurvePoint, DEFAULT_CLASSES, DayRun,
    DaysTestResult, DeclaredComparison, ExperimentData, FitFlag, IndexEntry, MetricScore,
    PseudoLabelDay, RunInfo, SelectionScore, Signal, SuitLagRow, SuitTransitionRow, SuitUserRow,
    TRANSITION_ORDER, Timeline, TrainPoint, UserScore, WindowProbs,
};

/// The name of the page [`write_report`] writes.
pub const INDEX_HTML: &str = "index.html";

const LAYOUT: &str = include_str!("../templates/layout.html");
const EXPERIMENT: &str = include_str!("../templates/experiment.html");
const INDEX: &str = include_str!("../templates/index.html");
const COMPARE: &str = include_str!("../templates/compare.html");
const SWEEP: &str = include_str!("../templates/sweep.html");
const BROWSE: &str = include_str!("../templates/browse.html");
const FLEET: &str = include_str!("../templates/fleet.html");
const CSS: &str = include_str!("../templates/style.css");

fn environment() -> Result<Environment<'static>> {
    let mut env = Environment::new();
    // A template that names a field the view model lacks is a bug: fail loudly.
    env.set_undefined_behavior(UndefinedBehavior::Strict);
    for (name, source) in [
        ("layout.html", LAYOUT),
        ("experiment.html", EXPERIMENT),
        ("index.html", INDEX),
        ("compare.html", COMPARE),
        ("sweep.html", SWEEP),
        ("browse.html", BROWSE),
        ("fleet.html", FLEET),
    ] {
        env.add_template(name, source)
            .map_err(|source| ReportError::Template { name, source })?;
    }
    Ok(env)
}

/// Converts the JSON form of a view model into a template value.
fn to_value(json: serde_json::Value) -> Value {
    match json {
        serde_json::Value::Null => Value::from(()),
        serde_json::Value::Bool(b) => Value::from(b),
        serde_json::Value::Number(n) => match (n.as_i64(), n.as_u64(), n.as_f64()) {
            (Some(i), _, _) => Value::from(i),
            (None, Some(u), _) => Value::from(u),
            (_, _, Some(f)) => Value::from(f),
            _ => Value::from(()),
        },
        serde_json::Value::String(s) => Value::from(s),
        serde_json::Value::Array(items) => {
            Value::from(items.into_iter().map(to_value).collect::<Vec<_>>())
        }
        serde_json::Value::Object(map) => Value::from(
            map.into_iter()
                .map(|(k, v)| (k, to_value(v)))
                .collect::<std::collections::BTreeMap<String, Value>>(),
        ),
    }
}

fn render(name: &'static str, view: impl serde::Serialize) -> Result<String> {
    let env = environment()?;
    let mut json = serde_json::to_value(view)?;
    if let serde_json::Value::Object(map) = &mut json {
        map.insert("css".to_owned(), CSS.into());
        map.insert("version".to_owned(), env!("CARGO_PKG_VERSION").into());
    }
    let template = env
        .get_template(name)
        .map_err(|source| ReportError::Template { name, source })?;
    template
        .render(to_value(json))
        .map_err(|source| ReportError::Template { name, source })
}

/// Renders one experiment's page as a complete HTML document.
///
/// Errors when the data is inconsistent (see [`ReportError::InvalidInput`]): a model with two
/// scores for one user, offset curves without a positive `rate_hz`, a timeline whose lists do
/// not match its time axis or whose `k` or class indices are out of range.
pub fn render_experiment(data: &ExperimentData) -> Result<String> {
    render("experiment.html", view::experiment(data)?)
}

/// Renders the index page over experiments; each entry links to its page by a relative link.
///
/// Errors when an entry's `href` is not relative (it has a scheme or starts with `/`).
pub fn render_index(entries: &[IndexEntry]) -> Result<String> {
    render("index.html", view::index(entries)?)
}

/// Renders the comparison page of items side by side (see [`CompareData`]): the items, the
/// per-user table, a paired Wilcoxon test per pair of items (Holm-adjusted and labelled
/// exploratory when there are several pairs), the offset curves overlaid and the configuration
/// keys that differ.
///
/// Errors when two items share a label, a score names no item, an item scores one user and
/// seed twice, or there are curves without a positive `rate_hz`.
pub fn render_compare(data: &CompareData) -> Result<String> {
    render("compare.html", view::compare(data)?)
}

/// Renders a sweep's page (see [`SweepData`]): every variant's mean AUROC over users, a plot of
/// AUROC against each swept parameter and the parallel coordinates of each swept model.
///
/// Errors when a variant scores one user and seed twice.
pub fn render_sweep(data: &SweepData) -> Result<String> {
    render("sweep.html", view::sweep(data)?)
}

/// Writes `html` to `<dir>/index.html` atomically: the folder is created if needed, the page is
/// written to a temporary file in it, flushed to disk and renamed over `index.html`, so a reader
/// sees the old page or the new one, never a part. Returns the page's path.
pub fn write_report(dir: impl AsRef<Path>, html: &str) -> Result<PathBuf> {
    write_page(dir, INDEX_HTML, html)
}

/// Writes `html` to `<dir>/<name>` atomically, as [`write_report`] does for `index.html`.
/// `name` must be a plain file name (no separator, no leading dot).
pub fn write_page(dir: impl AsRef<Path>, name: &str, html: &str) -> Result<PathBuf> {
    let dir = dir.as_ref();
    if name.is_empty() || name.starts_with('.') || name.contains(['/', '\\']) {
        return Err(ReportError::invalid(
            "page name",
            format!("{name:?} is not a plain file name"),
        ));
    }
    let io = |path: &Path| {
        let path = path.to_path_buf();
        move |source| ReportError::Io { path, source }
    };
    std::fs::create_dir_all(dir).map_err(io(dir))?;
    let target = dir.join(name);
    // Unique per process and call, so that concurrent writers never share a temporary file.
    static COUNTER: AtomicU64 = AtomicU64::new(0);
    let tmp = dir.join(format!(
        ".{name}.tmp-{}-{}",
        std::process::id(),
        COUNTER.fetch_add(1, Ordering::Relaxed)
    ));
    let result = (|| {
        let mut file = std::fs::File::create(&tmp).map_err(io(&tmp))?;
        file.write_all(html.as_bytes()).map_err(io(&tmp))?;
        file.sync_all().map_err(io(&tmp))?;
        drop(file);
        std::fs::rename(&tmp, &target).map_err(io(&target))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result?;
    Ok(target)
}
