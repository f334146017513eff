//! Evaluates the suit pipeline on real HuGaDB data with the leave-one-user-out TCNs of an
//! experiment: each fold's model runs, sample by sample, over its held-out user's sequences.
//!
//! ```text
//! cargo run --example suit_eval_hugadb -- [--registry registry] [--data data/hugadb-v1]
//!     [--experiment hugadb-current-time-short] [--out DIR] [--oracle]
//! ```
//!
//! The experiment's runs are read from `<registry>/experiments/<experiment>.json`, each run's
//! held-out user and architecture from `<registry>/runs/<id>/run.json`; TCN runs only. Prints
//! per user and pooled: steps, step accuracy, switch latency (median, mean; at T2), missed
//! switches. With `--out`, writes `steps.csv` and `switches.csv` there.
//!
//! `--oracle` replaces each model by a perfect one (the window emitted at `k` holds, at offset
//! `o`, the one-hot label of `k + o`; uniform where excluded or outside the sequence) and runs the
//! same controller: what the gait-phase and step logic alone cost, the ceiling of the figures.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use gaitcast_data::{Dataset, Sequence};
use gaitcast_models::TrainedModel;
use gaitcast_suit::{
    Controller, EvalSummary, PipelineConfig, SequenceEval, evaluate_sequence, pool,
    samples_from_sequence, score_sequence,
};

type Error = Box<dyn std::error::Error>;

fn main() -> Result<(), Error> {
    let mut registry = PathBuf::from("registry");
    let mut data = PathBuf::from("data/hugadb-v1");
    let mut experiment = "hugadb-current-time-short".to_string();
    let mut out: Option<PathBuf> = None;
    let mut oracle = false;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().ok_or_else(|| format!("{a} needs a value"));
        match a.as_str() {
            "--registry" => registry = value()?.into(),
            "--data" => data = value()?.into(),
            "--experiment" => experiment = value()?,
            "--out" => out = Some(value()?.into()),
            "--oracle" => oracle = true,
            other => return Err(format!("unknown argument {other}").into()),
        }
    }
    let runs = tcn_runs(&registry, &experiment)?;
    println!(
        "{} TCN runs of {experiment}; data {}",
        runs.len(),
        data.display()
    );
    let ds = Dataset::open(&data)?;
    let sequences = ds.load_all()?;
    let config = PipelineConfig::default();
    let mut all: Vec<SequenceEval> = Vec::new();
    let mut per_user: BTreeMap<String, (String, EvalSummary)> = BTreeMap::new();
    let started = std::time::Instant::now();
    for (run_id, user) in &runs {
        let model = TrainedModel::load(registry.join("runs").join(run_id).join("model"))?;
        let mut evals = Vec::new();
        for seq in sequences.iter().filter(|s| s.user.as_str() == user) {
            evals.push(if oracle {
                evaluate_oracle(seq, model.meta.architecture.target_half(), &config)?
            } else {
                evaluate_sequence(&model, seq, &config)?
            });
        }
        if evals.is_empty() {
            return Err(format!("run {run_id}: no sequences of user {user} in the dataset").into());
        }
        per_user.insert(user.clone(), (run_id.clone(), pool(&evals)));
        all.extend(evals);
    }
    println!(
        "evaluated {} sequences in {:.1} s\n",
        all.len(),
        started.elapsed().as_secs_f64()
    );
    println!(
        "{:<6} {:<18} {:>6} {:>7} {:>9} {:>8} {:>10} {:>10} {:>7}",
        "user", "run", "steps", "scored", "accuracy", "switches", "median_s", "mean_s", "missed"
    );
    for (user, (run, s)) in &per_user {
        println!("{}", row(user, run, s));
    }
    println!("{}", row("all", "-", &pool(&all)));
    let per_user_acc: Vec<f64> = per_user.values().filter_map(|(_, s)| s.accuracy).collect();
    if !per_user_acc.is_empty() {
        let mean = per_user_acc.iter().sum::<f64>() / per_user_acc.len() as f64;
        println!("mean of the per-user accuracies: {mean:.3}");
    }
    if let Some(dir) = out {
        std::fs::create_dir_all(&dir)?;
        write_csv(&dir, &all)?;
        println!("wrote {}/steps.csv and switches.csv", dir.display());
    }
    Ok(())
}

/// The controller fed with the labels' own target windows (see the module docs).
fn evaluate_oracle(
    seq: &Sequence,
    half: usize,
    config: &PipelineConfig,
) -> Result<SequenceEval, Error> {
    let mut controller = Controller::new(config, seq.rate_hz, half)?;
    let mut steps = Vec::new();
    let mut window = Vec::with_capacity((2 * half + 1) * 3);
    for (k, sample) in samples_from_sequence(seq, &[])?.iter().enumerate() {
        window.clear();
        for o in -(half as i64)..=half as i64 {
            let class = usize::try_from(k as i64 + o)
                .ok()
                .and_then(|t| seq.labels.get(t))
                .and_then(|l| l.class());
            match class {
                Some(c) => window.extend((0..3).map(|i| if i == c.index() { 1.0 } else { 0.0 })),
                None => window.extend([1.0 / 3.0; 3]),
            }
        }
        steps.extend(controller.push(sample, &window)?.steps);
    }
    Ok(score_sequence(seq, &steps)?)
}

fn opt(v: Option<f64>, digits: usize) -> String {
    v.map_or("-".to_string(), |x| format!("{x:.digits$}"))
}

fn row(user: &str, run: &str, s: &EvalSummary) -> String {
    format!(
        "{:<6} {:<18} {:>6} {:>7} {:>9} {:>8} {:>10} {:>10} {:>7}",
        user,
        run,
        s.n_steps,
        s.n_scored,
        opt(s.accuracy, 3),
        s.n_switches,
        opt(s.latency_median_s, 2),
        opt(s.latency_mean_s, 2),
        s.n_missed
    )
}

/// `(run id, held-out user)` of the experiment's TCN runs that are done.
fn tcn_runs(registry: &Path, experiment: &str) -> Result<Vec<(String, String)>, Error> {
    let catalog = registry
        .join("experiments")
        .join(format!("{experiment}.json"));
    let text =
        std::fs::read_to_string(&catalog).map_err(|e| format!("{}: {e}", catalog.display()))?;
    let value: serde_json::Value = serde_json::from_str(&text)?;
    let ids = value["runs"]
        .as_array()
        .ok_or_else(|| format!("{}: no runs list", catalog.display()))?;
    let mut out = Vec::new();
    for id in ids.iter().filter_map(|v| v.as_str()) {
        let path = registry.join("runs").join(id).join("run.json");
        let run: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(&path).map_err(|e| format!("{}: {e}", path.display()))?,
        )?;
        if run["arch"] == "tcn" && run["status"] == "done" {
            let user = run["user"]
                .as_str()
                .ok_or_else(|| format!("{}: no held-out user", path.display()))?;
            out.push((id.to_string(), user.to_string()));
        }
    }
    out.sort_by(|a, b| a.1.cmp(&b.1));
    Ok(out)
}

fn write_csv(dir: &Path, evals: &[SequenceEval]) -> Result<(), Error> {
    let mut steps = String::from(
        "sequence,user,leg,t1,t2,t3,detected_at,t2_s,class,truth,correct,p_sa,p_lg,p_sd\n",
    );
    let mut switches = String::from(
        "sequence,user,sample,time_s,from,to,detected,step_leg,step_t2,latency_s,detection_latency_s\n",
    );
    for e in evals {
        for s in &e.steps {
            writeln!(
                steps,
                "{},{},{},{},{},{},{},{:.3},{},{},{},{:.4},{:.4},{:.4}",
                s.sequence,
                s.user,
                s.leg,
                s.t1,
                s.t2,
                s.t3,
                s.detected_at,
                s.t2_s,
                s.class,
                s.truth.unwrap_or(""),
                s.correct.map_or(String::new(), |c| c.to_string()),
                s.p_sa,
                s.p_lg,
                s.p_sd
            )?;
        }
        for s in &e.switches {
            writeln!(
                switches,
                "{},{},{},{:.3},{},{},{},{},{},{},{}",
                s.sequence,
                s.user,
                s.sample,
                s.time_s,
                s.from,
                s.to,
                s.detected,
                s.step_leg.unwrap_or(""),
                s.step_t2.map_or(String::new(), |t| t.to_string()),
                s.latency_s.map_or(String::new(), |t| format!("{t:.3}")),
                s.detection_latency_s
                    .map_or(String::new(), |t| format!("{t:.3}")),
            )?;
        }
    }
    std::fs::write(dir.join("steps.csv"), steps)?;
    std::fs::write(dir.join("switches.csv"), switches)?;
    Ok(())
}
