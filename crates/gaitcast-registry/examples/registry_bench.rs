//! The registry benchmark's tool (`bench/registry.sh` drives it): writes synthetic but valid run
//! folders through the contract's writers, and times the registry's own operations in-process.
//!
//! ```text
//! registry_bench generate <root> --runs N [--from K] [--seed S]
//!     writes runs K..K+N under <root>/runs (each from one seeded template: run.json, metrics,
//!     confusion, train_log, fits, predictions, model/; on every core) and the experiment
//!     `bench` listing runs 0..K+N (experiments/bench.yaml and .json), as the runner leaves
//!     them; prints the seconds
//! registry_bench time <root> [--reps R]
//!     opens the catalog read-only R times and runs the benchmark's queries R times each;
//!     prints `<figure> <median ms> <min ms>` lines
//! registry_bench index-one <root> --index K
//!     writes runs K and K+1 and times `Registry::index_run` on each in one process (the
//!     runner's per-run indexing); prints the second's time and the first's
//! registry_bench index-new <root>
//!     times opening the catalog for writing, `Registry::index_new` and closing it (what
//!     `gaitcast registry index` does; with nothing new, its walk over the folders)
//! registry_bench rebuild <root>
//!     times `Registry::rebuild` in-process (what `gaitcast registry rebuild` does)
//! registry_bench query <root> <sql>
//!     what `gaitcast query` does in a small process: open for reading, compare the run folders
//!     with the catalog's runs, run the statement, print its table (for timing the whole process
//!     of a binary without the CLI's models and network stack linked in)
//! ```
//!
//! A run of the template: one user of 15 (`u01`..`u15`), one of three models, 121 target-window
//! offsets (−60..60); `metrics` 6 rows per offset (macro and per-class AUROC, the repeated
//! estimate's macro AUROC, accuracy), `confusion` 9 cells per offset, 20 epochs of `train_log`,
//! one `fits` row, 400 stored predictions (one sequence at offsets −10 and 0).

use std::path::{Path, PathBuf};
use std::time::Instant;

use gaitcast_registry::Registry;
use gaitcast_registry::rows::{self, ConfusionRow, FitRow, MetricRow, PredictionRow, TrainLogRow};

/// The benchmark's queries: name and SQL (the same text `bench/registry.sh` gives DuckDB from
/// Python over the Parquet files, with the views' names replaced by the files).
const QUERIES: [(&str, &str); 4] = [
    ("select_1", "SELECT 1"),
    (
        "auroc_curve_model_curves",
        "SELECT model, \"offset\", mean AS auroc FROM model_curves \
         WHERE metric = 'auroc' AND class = 'macro' ORDER BY model, \"offset\"",
    ),
    (
        "auroc_curve_run_metrics",
        "SELECT model, \"offset\", avg(value) AS auroc FROM run_metrics \
         WHERE metric = 'auroc' AND class = 'macro' GROUP BY ALL ORDER BY model, \"offset\"",
    ),
    (
        "per_user_experiment_metrics",
        "SELECT \"user\", model, avg(value) AS auroc, count(*) AS n FROM experiment_metrics \
         WHERE experiment = 'bench' AND metric = 'auroc' AND class = 'macro' AND \"offset\" = 0 \
         GROUP BY ALL ORDER BY 1, 2",
    ),
];

const MODELS: [(&str, &str); 3] = [
    ("tcn", "tcn"),
    ("transformer", "transformer"),
    ("rf", "random-forest"),
];
const CLASSES: [&str; 3] = ["SA", "LG", "SD"];

/// A small, seeded generator (SplitMix64): the template's values, reproducible from the seed.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [lo, hi).
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * ((self.next() >> 11) as f64 / (1u64 << 53) as f64)
    }
}

fn run_id(index: usize) -> String {
    format!("bench{index:06}")
}

/// Writes run `index` as the runner does: into `.tmp-<id>`, renamed into place at the end.
fn write_run(root: &Path, index: usize, seed: u64) -> Result<PathBuf, String> {
    let mut rng = Rng(seed ^ (index as u64).wrapping_mul(0xA24B_AED4_963E_E407));
    let id = run_id(index);
    let (model, arch) = MODELS[index % MODELS.len()];
    let user = format!("u{:02}", (index / MODELS.len()) % 15 + 1);
    let run_seed = (index / (MODELS.len() * 15)) as u64;
    let runs = root.join("runs");
    let tmp = runs.join(format!(".tmp-{id}-{}", std::process::id()));
    std::fs::create_dir_all(tmp.join("model")).map_err(|e| format!("{}: {e}", tmp.display()))?;
    let json = serde_json::json!({
        "run_id": id,
        "experiment": "bench",
        "model": model,
        "arch": arch,
        "protocol": "cross-validation",
        "fold": user,
        "user": user,
        "seed": run_seed,
        "arm": null,
        "day": null,
        "params": { "lr": 1e-3, "epochs": 20, "channels": [16, 32, 64] },
        "dataset": "data/hugadb",
        "dataset_fingerprint": "bench-fingerprint",
        "code_version": "bench",
        "status": "done",
        "error": null,
        "started_at": "2026-12-17T10:00:00Z",
        "finished_at": "2026-12-17T10:05:00Z",
        "wall_s": 300.0
    });
    std::fs::write(tmp.join("run.json"), json.to_string())
        .map_err(|e| format!("{}: {e}", tmp.display()))?;
    std::fs::write(tmp.join("model").join("weights.bin"), b"weights")
        .map_err(|e| format!("{}: {e}", tmp.display()))?;
    let mut metrics = Vec::new();
    let mut confusion = Vec::new();
    for offset in -60..=60 {
        let base = 0.95 - 0.004 * f64::from(offset).abs() + rng.uniform(-0.02, 0.02);
        let metric = |metric: &str, class: &str, value: f64, n_classes| MetricRow {
            dataset: "hugadb".into(),
            user: user.clone(),
            offset,
            metric: metric.into(),
            class: class.into(),
            value: Some(value),
            n: 4_000,
            n_classes,
        };
        metrics.push(metric("auroc", "macro", base, Some(3)));
        for class in CLASSES {
            metrics.push(metric(
                "auroc",
                class,
                base + rng.uniform(-0.03, 0.03),
                Some(1),
            ));
        }
        metrics.push(metric("auroc_repeat", "macro", base - 0.01, Some(3)));
        metrics.push(metric("accuracy", "macro", base - 0.1, None));
        for truth in CLASSES {
            for predicted in CLASSES {
                let base: i64 = if truth == predicted { 1_200 } else { 40 };
                let count = base + (rng.next() % 50) as i64;
                confusion.push(ConfusionRow {
                    dataset: "hugadb".into(),
                    user: user.clone(),
                    offset,
                    truth: truth.into(),
                    predicted: predicted.into(),
                    count,
                });
            }
        }
    }
    let train_log: Vec<TrainLogRow> = (0..20)
        .map(|epoch| TrainLogRow {
            epoch,
            train_loss: 1.0 / f64::from(epoch + 1) + rng.uniform(0.0, 0.05),
            val_loss: Some(1.1 / f64::from(epoch + 1)),
            val_auroc: Some(0.7 + 0.01 * f64::from(epoch)),
            seconds: 8.0 + rng.uniform(0.0, 1.0),
        })
        .collect();
    let fits = vec![FitRow {
        day: 0,
        epochs_run: 20,
        best_epoch: Some(17),
        train_loss: Some(0.06),
        chance_loss: Some(1.05),
        val_loss: Some(0.08),
        val_auroc: Some(0.9),
        val_sequences: 6,
        val_users: "u02,u03".into(),
        validation: "a share of every training user's sequences".into(),
        learned: true,
        reasons: String::new(),
    }];
    let predictions: Vec<PredictionRow> = [-10, 0]
        .into_iter()
        .flat_map(|offset| (0..200).map(move |t| (offset, t)))
        .map(|(offset, t)| {
            let a = rng.uniform(0.0, 1.0) as f32;
            let b = (1.0 - a) * 0.5;
            PredictionRow {
                dataset: "hugadb".into(),
                user: user.clone(),
                sequence: "s01".into(),
                t,
                offset,
                p: [a, b, 1.0 - a - b],
                label: (t / 70) as i8,
            }
        })
        .collect();
    let identity = [id.as_str(), "bench", model];
    let write = |result: Result<(), rows::RowsError>| result.map_err(|e| e.to_string());
    write(rows::write_file(
        &tmp.join(rows::METRICS.file_name()),
        &identity,
        &metrics,
    ))?;
    write(rows::write_file(
        &tmp.join(rows::CONFUSION.file_name()),
        &identity[..1],
        &confusion,
    ))?;
    write(rows::write_file(
        &tmp.join(rows::TRAIN_LOG.file_name()),
        &identity[..1],
        &train_log,
    ))?;
    write(rows::write_file(
        &tmp.join(rows::FITS.file_name()),
        &identity,
        &fits,
    ))?;
    write(rows::write_file(
        &tmp.join(rows::PREDICTIONS.file_name()),
        &identity[..1],
        &predictions,
    ))?;
    let dir = runs.join(&id);
    std::fs::rename(&tmp, &dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    Ok(dir)
}

/// The experiment `bench` with runs 0..total, as `add_experiment_with_runs` leaves it on disk
/// (what a rebuild reads).
fn write_experiment(root: &Path, total: usize) -> Result<(), String> {
    let folder = root.join("experiments");
    std::fs::create_dir_all(&folder).map_err(|e| format!("{}: {e}", folder.display()))?;
    std::fs::write(folder.join("bench.yaml"), "name: bench\n")
        .map_err(|e| format!("{}: {e}", folder.display()))?;
    let sidecar = serde_json::json!({
        "name": "bench",
        "spec_path": "bench.yaml",
        "added_at": "2026-12-17T10:00:00Z",
        "runs": (0..total).map(run_id).collect::<Vec<_>>(),
    });
    std::fs::write(folder.join("bench.json"), sidecar.to_string())
        .map_err(|e| format!("{}: {e}", folder.display()))
}

fn median_min(mut samples: Vec<f64>) -> (f64, f64) {
    samples.sort_by(f64::total_cmp);
    (samples[samples.len() / 2], samples[0])
}

fn ms_since(start: Instant) -> f64 {
    start.elapsed().as_secs_f64() * 1e3
}

fn flag(args: &[String], name: &str) -> Option<usize> {
    args.iter()
        .position(|a| a == name)
        .and_then(|i| args.get(i + 1))
        .and_then(|v| v.parse().ok())
}

fn main() -> Result<(), String> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let usage =
        "usage: registry_bench generate|time|index-one|index-new|rebuild|query <root> [options]";
    let (Some(command), Some(root)) = (args.first(), args.get(1)) else {
        return Err(usage.to_owned());
    };
    let root = PathBuf::from(root);
    let seed = flag(&args, "--seed").unwrap_or(7) as u64;
    match command.as_str() {
        "generate" => {
            let runs = flag(&args, "--runs").ok_or("generate needs --runs N")?;
            let from = flag(&args, "--from").unwrap_or(0);
            let start = Instant::now();
            // Every run is seeded by its index alone, so the cores can share the work (10,000
            // runs are 50,000 Parquet files) without changing a byte of what is written.
            let threads = std::thread::available_parallelism().map_or(1, |n| n.get());
            std::thread::scope(|scope| {
                let workers: Vec<_> = (0..threads)
                    .map(|worker| {
                        let root = &root;
                        scope.spawn(move || {
                            (from + worker..from + runs)
                                .step_by(threads)
                                .try_for_each(|index| write_run(root, index, seed).map(|_| ()))
                        })
                    })
                    .collect();
                workers.into_iter().try_for_each(|worker| {
                    worker
                        .join()
                        .map_err(|_| "a generating thread panicked".to_owned())?
                })
            })?;
            write_experiment(&root, from + runs)?;
            println!("generate {:.3} s", start.elapsed().as_secs_f64());
        }
        "time" => {
            let reps = flag(&args, "--reps").unwrap_or(5).max(1);
            let mut opens = Vec::new();
            for _ in 0..reps {
                let start = Instant::now();
                let registry = Registry::open_read_only(&root).map_err(|e| e.to_string())?;
                opens.push(ms_since(start));
                drop(registry);
            }
            let (median, min) = median_min(opens);
            println!("open_read_only {median:.3} {min:.3}");
            let registry = Registry::open_read_only(&root).map_err(|e| e.to_string())?;
            for (name, sql) in QUERIES {
                let mut samples = Vec::new();
                let mut rows = 0;
                for _ in 0..reps {
                    let start = Instant::now();
                    let result = registry.query(sql).map_err(|e| format!("{name}: {e}"))?;
                    samples.push(ms_since(start));
                    rows = result.rows.len();
                }
                let (median, min) = median_min(samples);
                println!("{name} {median:.3} {min:.3} rows={rows}");
            }
        }
        "index-one" => {
            let index = flag(&args, "--index").ok_or("index-one needs --index K")?;
            let first = write_run(&root, index, seed)?;
            let second = write_run(&root, index + 1, seed)?;
            let mut registry = Registry::open(&root).map_err(|e| e.to_string())?;
            // The first indexing in a process also reads the tables it touches from the file
            // (their indexes and column segments); the runner's coordinator indexes run after
            // run in one process, as the second one here is.
            let start = Instant::now();
            registry.index_run(&first).map_err(|e| e.to_string())?;
            let first_ms = ms_since(start);
            let start = Instant::now();
            registry.index_run(&second).map_err(|e| e.to_string())?;
            println!(
                "index_run {:.3} first_in_process {first_ms:.3}",
                ms_since(start)
            );
        }
        "index-new" => {
            let start = Instant::now();
            let mut registry = Registry::open(&root).map_err(|e| e.to_string())?;
            let report = registry.index_new().map_err(|e| e.to_string())?;
            drop(registry);
            println!(
                "index_new {:.3} indexed={}",
                ms_since(start),
                report.indexed.len()
            );
        }
        "rebuild" => {
            let start = Instant::now();
            let (_, report) = Registry::rebuild(&root).map_err(|e| e.to_string())?;
            println!(
                "rebuild {:.3} runs={} skipped={}",
                ms_since(start),
                report.indexed.len(),
                report.skipped.len()
            );
        }
        "query" => {
            let sql = args.get(2).ok_or("query needs the SQL")?;
            let registry = Registry::open_for_reading(&root).map_err(|e| e.to_string())?;
            // `gaitcast query`'s check that every run folder is in the catalog.
            let folders = std::fs::read_dir(root.join("runs"))
                .map_err(|e| e.to_string())?
                .flatten()
                .filter(|entry| !entry.file_name().to_string_lossy().starts_with('.'))
                .count();
            let indexed = registry
                .query("SELECT count(*) FROM runs")
                .map_err(|e| e.to_string())?;
            let indexed = indexed
                .rows
                .first()
                .and_then(|row| row.first())
                .and_then(|count| count.as_i64());
            if indexed != i64::try_from(folders).ok() {
                eprintln!("warning: run folders not in the catalog yet");
            }
            let result = registry.query(sql).map_err(|e| e.to_string())?;
            print!("{}", result.to_table());
        }
        _ => return Err(usage.to_owned()),
    }
    Ok(())
}
