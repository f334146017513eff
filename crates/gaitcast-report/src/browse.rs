//! The pages of `gaitcast serve`: the registry's experiments with the state of their runs, one
//! experiment's runs, links to the rendered reports and comparison pages. The data comes from
//! the caller (the runner reads the files); this module only shapes and renders it.

use serde::Serialize;

use crate::error::Result;
use crate::format::duration;

/// One run as the browser lists it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BrowseRun {
    pub run_id: String,
    /// `done`, `failed`, `stopped` (successive halving), `running` or `pending`.
    pub state: String,
    pub model: Option<String>,
    pub user: Option<String>,
    pub seed: Option<u64>,
    pub wall_s: Option<f64>,
    pub cpu_s: Option<f64>,
    pub peak_rss_mb: Option<f64>,
    pub error: Option<String>,
    /// A running run's worker (`host pid`) and since when it holds the run.
    pub worker: Option<String>,
    /// A running run: seconds since its newest checkpoint, and its trainings with one.
    pub checkpoint_age_s: Option<f64>,
    pub checkpoints: usize,
}

/// One experiment as the browser lists it.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BrowseExperiment {
    pub name: String,
    pub spec_path: Option<String>,
    pub added_at: Option<String>,
    pub runs: Vec<BrowseRun>,
    /// A link to its rendered report, when there is one.
    pub report_href: Option<String>,
}

/// A link to a rendered comparison page.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct BrowseLink {
    pub label: String,
    pub href: String,
}

/// Everything the browser's pages show.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct BrowseData {
    /// The registry's folder, as shown.
    pub registry: String,
    /// When the files were read (RFC 3339).
    pub generated_at: String,
    /// The seconds after which a page reloads itself.
    pub refresh_s: u32,
    pub experiments: Vec<BrowseExperiment>,
    pub compare_pages: Vec<BrowseLink>,
    /// A link to the rendered index page, when there is one.
    pub index_href: Option<String>,
}

#[derive(Serialize)]
struct RunView {
    run_id: String,
    state: String,
    model: String,
    user: String,
    seed: String,
    wall: String,
    cpu: String,
    memory: String,
    worker: String,
    progress: String,
    error: String,
}

#[derive(Serialize)]
struct ExperimentView {
    name: String,
    href: String,
    spec_path: Option<String>,
    added_at: String,
    report_href: Option<String>,
    done: usize,
    failed: usize,
    stopped: usize,
    running: usize,
    pending: usize,
    /// Finished: done, failed or stopped.
    finished: usize,
    total: usize,
    runs: Vec<RunView>,
}

#[derive(Serialize)]
struct Page {
    registry: String,
    generated_at: String,
    refresh_s: u32,
    experiments: Vec<ExperimentView>,
    experiment: Option<ExperimentView>,
    compare_pages: Vec<BrowseLink>,
    index_href: Option<String>,
}

/// The path of an experiment's page on the server.
pub fn experiment_path(name: &str) -> String {
    format!("/experiments/{}", url_segment(name))
}

/// `name` with every byte outside `[A-Za-z0-9._-]` percent-encoded.
fn url_segment(name: &str) -> String {
    name.bytes()
        .map(|b| match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'.' | b'_' | b'-' => (b as char).to_string(),
            _ => format!("%{b:02X}"),
        })
        .collect()
}

fn view(e: &BrowseExperiment, with_runs: bool) -> ExperimentView {
    let count = |state: &str| e.runs.iter().filter(|r| r.state == state).count();
    let text = |v: &Option<String>| v.clone().unwrap_or_default();
    ExperimentView {
        name: e.name.clone(),
        href: experiment_path(&e.name),
        spec_path: e.spec_path.clone(),
        added_at: text(&e.added_at),
        report_href: e.report_href.clone(),
        done: count("done"),
        failed: count("failed"),
        stopped: count("stopped"),
        finished: count("done") + count("failed") + count("stopped"),
        running: count("running"),
        pending: count("pending"),
        total: e.runs.len(),
        runs: if with_runs {
            e.runs
                .iter()
                .map(|r| RunView {
                    run_id: r.run_id.clone(),
                    state: r.state.clone(),
                    model: text(&r.model),
                    user: text(&r.user),
                    seed: r.seed.map(|s| s.to_string()).unwrap_or_default(),
                    wall: r.wall_s.map(duration).unwrap_or_default(),
                    cpu: r.cpu_s.map(duration).unwrap_or_default(),
                    memory: r
                        .peak_rss_mb
                        .map(|m| format!("{m:.0} MiB"))
                        .unwrap_or_default(),
                    worker: text(&r.worker),
                    progress: match (r.state.as_str(), r.checkpoint_age_s) {
                        ("running", Some(age)) => format!(
                            "{} training(s) checkpointed, the newest {} ago",
                            r.checkpoints,
                            duration(age)
                        ),
                        ("running", None) => "started, no epoch finished yet".to_owned(),
                        _ => String::new(),
                    },
                    error: text(&r.error),
                })
                .collect()
        } else {
            Vec::new()
        },
    }
}

fn page(data: &BrowseData, experiment: Option<&BrowseExperiment>) -> Page {
    Page {
        registry: data.registry.clone(),
        generated_at: data.generated_at.clone(),
        refresh_s: data.refresh_s.max(1),
        experiments: data.experiments.iter().map(|e| view(e, false)).collect(),
        experiment: experiment.map(|e| view(e, true)),
        compare_pages: data.compare_pages.clone(),
        index_href: data.index_href.clone(),
    }
}

/// The browser's front page: every experiment with its runs' states and its report.
pub fn render_browse_index(data: &BrowseData) -> Result<String> {
    crate::render("browse.html", page(data, None))
}

/// One experiment's page: every run with its state, costs and progress; `None` when the
/// experiment is not in `data`.
pub fn render_browse_experiment(data: &BrowseData, name: &str) -> Result<Option<String>> {
    let Some(e) = data.experiments.iter().find(|e| e.name == name) else {
        return Ok(None);
    };
    crate::render("browse.html", page(data, Some(e))).map(Some)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(id: &str, state: &str) -> BrowseRun {
        BrowseRun {
            run_id: id.into(),
            state: state.into(),
            ..Default::default()
        }
    }

    #[test]
    fn the_index_counts_each_experiments_states_and_links_its_pages() {
        let data = BrowseData {
            registry: "registry".into(),
            generated_at: "2026-12-25T00:00:00Z".into(),
            refresh_s: 5,
            experiments: vec![BrowseExperiment {
                name: "quick hugadb".into(),
                runs: vec![
                    run("a", "done"),
                    run("b", "done"),
                    run("c", "failed"),
                    run("d", "running"),
                    run("e", "pending"),
                ],
                report_href: Some("/reports/quick/index.html".into()),
                ..Default::default()
            }],
            compare_pages: vec![BrowseLink {
                label: "compare-a-b".into(),
                href: "/reports/compare-a-b/index.html".into(),
            }],
            index_href: None,
        };
        // minijinja escapes '/' in attributes; a browser reads the entity back.
        let html = render_browse_index(&data)
            .expect("renders")
            .replace("&#x2f;", "/");
        let row = &html[html.find("data-experiment=\"quick hugadb\"").expect("row")..];
        let row = &row[..row.find("</tr>").expect("end")];
        for (stat, n) in [("done", 2), ("running", 1), ("pending", 1)] {
            assert!(
                row.contains(&format!("data-stat=\"{stat}\">{n}<")),
                "{stat}: {row}"
            );
        }
        assert!(row.contains("<strong>1</strong>"), "failed shown: {row}");
        assert!(
            row.contains("href=\"/experiments/quick%20hugadb\""),
            "{row}"
        );
        assert!(row.contains("3/5"), "{row}");
        assert!(html.contains("href=\"/reports/compare-a-b/index.html\""));
        assert!(html.contains("http-equiv=\"refresh\" content=\"5\""));
        let page = render_browse_experiment(&data, "quick hugadb")
            .expect("renders")
            .expect("known");
        assert_eq!(page.matches("data-state=\"done\"").count(), 2);
        assert!(page.contains("started, no epoch finished yet"));
        assert!(
            render_browse_experiment(&data, "other")
                .expect("renders")
                .is_none()
        );
    }
}
