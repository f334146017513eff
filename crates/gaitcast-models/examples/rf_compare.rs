//! The paper's Random Forest baseline on one leave-one-user-out fold, timed, with the CSVs that
//! `bench/rf_sklearn.py` needs to run scikit-learn on the very same feature rows.
//!
//! ```text
//! cargo run -p gaitcast-models --example rf_compare -- \
//!     [--data DIR | --synthetic] [--user ID | --all] [--out DIR] [--trees N] [--threads N] \
//!     [--seed N]
//! python3 bench/rf_sklearn.py DIR
//! ```
//!
//! Data: the canonical dataset folder `--data DIR`; without it `data/hugadb-v1` of the workspace
//! when its manifest exists, else the paper-protocol synthetic generator (5 users). Features:
//! the six window statistics of the left and right thigh angles (columns 0 and 1) over 60
//! samples. The fold trains on every other user and tests on `--user` (default: the first);
//! `--all` runs every fold and prints the mean AUROC (no CSVs). The AUROC is the one-vs-rest
//! macro mean over the classes present in the test labels, each a Mann–Whitney statistic with
//! average ranks for ties.

use gaitcast_data::synth::{SynthConfig, generate};
use gaitcast_data::{Dataset, Sequence};
use gaitcast_models::forest::{
    ForestParams, LabelledWindows, PAPER_WINDOW, RandomForest, labelled_windows,
};
use std::error::Error;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

const SIGNALS: [usize; 2] = [0, 1];
const CLASS_NAMES: [&str; 3] = ["SA", "LG", "SD"];

struct Args {
    data: Option<PathBuf>,
    synthetic: bool,
    user: Option<String>,
    all: bool,
    out: PathBuf,
    trees: usize,
    threads: Option<usize>,
    seed: u64,
}

fn parse_args() -> Result<Args, Box<dyn Error>> {
    let mut args = Args {
        data: None,
        synthetic: false,
        user: None,
        all: false,
        out: std::env::temp_dir().join("gaitcast-rf-compare"),
        trees: 100,
        threads: None,
        seed: 0,
    };
    let mut it = std::env::args().skip(1);
    while let Some(a) = it.next() {
        let mut value = || it.next().ok_or_else(|| format!("{a} needs a value"));
        match a.as_str() {
            "--data" => args.data = Some(PathBuf::from(value()?)),
            "--synthetic" => args.synthetic = true,
            "--user" => args.user = Some(value()?),
            "--all" => args.all = true,
            "--out" => args.out = PathBuf::from(value()?),
            "--trees" => args.trees = value()?.parse()?,
            "--threads" => args.threads = Some(value()?.parse()?),
            "--seed" => args.seed = value()?.parse()?,
            "-h" | "--help" => {
                println!(
                    "rf_compare [--data DIR | --synthetic] [--user ID | --all] [--out DIR] [--trees N] [--threads N] [--seed N]"
                );
                std::process::exit(0);
            }
            other => return Err(format!("unknown argument {other}").into()),
        }
    }
    Ok(args)
}

fn load(args: &Args) -> Result<(String, Vec<Sequence>), Box<dyn Error>> {
    let default = std::path::PathBuf::from(
        std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_else(|| env!("CARGO_MANIFEST_DIR").into()),
    )
    .join("../../data/hugadb-v1");
    let dir = match (&args.data, args.synthetic) {
        (Some(d), _) => Some(d.clone()),
        (None, false) if default.join("manifest.yaml").exists() => Some(default),
        _ => None,
    };
    match dir {
        Some(dir) => {
            let seqs = Dataset::open(&dir)?.load_all()?;
            Ok((dir.display().to_string(), seqs))
        }
        None => {
            let cfg = SynthConfig {
                users: 5,
                seed: 0,
                rate_hz: 30.0,
            };
            Ok(("synthetic (5 users, seed 0)".to_string(), generate(&cfg)?))
        }
    }
}

/// Mann–Whitney AUROC of `scores` for the positives, average ranks for ties; `None` without
/// both positives and negatives.
fn binary_auroc(scores: &[f32], positive: &[bool]) -> Option<f64> {
    let n_pos = positive.iter().filter(|&&p| p).count();
    let n_neg = positive.len() - n_pos;
    if n_pos == 0 || n_neg == 0 {
        return None;
    }
    let mut order: Vec<usize> = (0..scores.len()).collect();
    order.sort_by(|&a, &b| scores[a].total_cmp(&scores[b]));
    let mut rank_sum = 0.0f64;
    let mut i = 0;
    while i < order.len() {
        let mut j = i;
        while j + 1 < order.len() && scores[order[j + 1]] == scores[order[i]] {
            j += 1;
        }
        // Ranks i+1 ..= j+1 share their mean.
        let rank = (i + j + 2) as f64 / 2.0;
        rank_sum += rank * order[i..=j].iter().filter(|&&k| positive[k]).count() as f64;
        i = j + 1;
    }
    let (p, n) = (n_pos as f64, n_neg as f64);
    Some((rank_sum - p * (p + 1.0) / 2.0) / (p * n))
}

/// One-vs-rest macro AUROC and the per-class values.
fn ovr_macro_auroc(proba: &[f32], labels: &[usize], k: usize) -> (f64, Vec<Option<f64>>) {
    let per_class: Vec<Option<f64>> = (0..k)
        .map(|c| {
            let scores: Vec<f32> = proba.iter().skip(c).step_by(k).copied().collect();
            let positive: Vec<bool> = labels.iter().map(|&y| y == c).collect();
            binary_auroc(&scores, &positive)
        })
        .collect();
    let present: Vec<f64> = per_class.iter().flatten().copied().collect();
    (
        present.iter().sum::<f64>() / present.len() as f64,
        per_class,
    )
}

fn write_csv(path: &Path, set: &LabelledWindows) -> Result<(), Box<dyn Error>> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(w, "{},label", set.names.join(","))?;
    for (row, y) in set.x.chunks_exact(set.n_features).zip(&set.y) {
        for v in row {
            write!(w, "{v},")?;
        }
        writeln!(w, "{y}")?;
    }
    w.flush()?;
    Ok(())
}

fn write_proba(path: &Path, proba: &[f32]) -> Result<(), Box<dyn Error>> {
    let mut w = std::io::BufWriter::new(std::fs::File::create(path)?);
    writeln!(w, "{}", CLASS_NAMES.join(","))?;
    for row in proba.chunks_exact(3) {
        writeln!(w, "{},{},{}", row[0], row[1], row[2])?;
    }
    w.flush()?;
    Ok(())
}

struct Fold {
    train: LabelledWindows,
    test: LabelledWindows,
    forest: RandomForest,
    proba: Vec<f32>,
    fit_s: f64,
    predict_s: f64,
    auroc: f64,
    per_class: Vec<Option<f64>>,
}

fn run_fold(seqs: &[Sequence], user: &str, args: &Args) -> Result<Fold, Box<dyn Error>> {
    let train = labelled_windows(
        seqs.iter().filter(|s| s.user.as_str() != user),
        &SIGNALS,
        PAPER_WINDOW,
    )?;
    let test = labelled_windows(
        seqs.iter().filter(|s| s.user.as_str() == user),
        &SIGNALS,
        PAPER_WINDOW,
    )?;
    if test.is_empty() {
        return Err(format!("user {user} has no labelled windows").into());
    }
    let params = ForestParams::default()
        .n_trees(args.trees)
        .n_threads(args.threads)
        .seed(args.seed)
        .check()?;
    let t = Instant::now();
    let forest = params.fit(&train.x, train.n_features, &train.y)?;
    let fit_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let proba = forest.predict_proba(&test.x)?;
    let predict_s = t.elapsed().as_secs_f64();
    let (auroc, per_class) = ovr_macro_auroc(&proba, &test.y, forest.n_classes());
    Ok(Fold {
        train,
        test,
        forest,
        proba,
        fit_s,
        predict_s,
        auroc,
        per_class,
    })
}

fn main() -> Result<(), Box<dyn Error>> {
    let args = parse_args()?;
    let (source, seqs) = load(&args)?;
    let mut users: Vec<String> = seqs.iter().map(|s| s.user.as_str().to_string()).collect();
    users.sort();
    users.dedup();
    let threads = args
        .threads
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()));
    println!(
        "data: {source}: {} sequences, users {}; {} trees, {threads} threads, seed {}",
        seqs.len(),
        users.join(" "),
        args.trees,
        args.seed
    );

    if args.all {
        let mut aurocs = Vec::new();
        let mut fit_total = 0.0;
        for user in &users {
            match run_fold(&seqs, user, &args) {
                Ok(f) => {
                    println!(
                        "user {user}: train {} test {} rows, fit {:.2} s, AUROC {:.3}",
                        f.train.len(),
                        f.test.len(),
                        f.fit_s,
                        f.auroc
                    );
                    fit_total += f.fit_s;
                    aurocs.push(f.auroc);
                }
                Err(e) => println!("user {user}: skipped ({e})"),
            }
        }
        println!(
            "mean AUROC over {} users: {:.3}; total fit {:.1} s",
            aurocs.len(),
            aurocs.iter().sum::<f64>() / aurocs.len() as f64,
            fit_total
        );
        return Ok(());
    }

    let user = match &args.user {
        Some(u) => u.clone(),
        None => users.first().cloned().ok_or("no users")?,
    };
    let fold = run_fold(&seqs, &user, &args)?;
    println!(
        "test user {user}: train {} rows {:?}, test {} rows {:?} (SA, LG, SD), {} features",
        fold.train.len(),
        fold.train.class_counts(),
        fold.test.len(),
        fold.test.class_counts(),
        fold.train.n_features
    );
    let trees = fold.forest.trees();
    let nodes = trees.iter().map(|t| t.n_nodes()).sum::<usize>() as f64 / trees.len() as f64;
    let depth = trees.iter().map(|t| t.depth()).max().unwrap_or(0);
    println!(
        "rust: fit {:.2} s, predict {:.3} s, mean nodes per tree {nodes:.0}, max depth {depth}",
        fold.fit_s, fold.predict_s
    );
    let per: Vec<String> = CLASS_NAMES
        .iter()
        .zip(&fold.per_class)
        .filter_map(|(n, a)| a.map(|a| format!("{n} {a:.4}")))
        .collect();
    println!(
        "rust: OvR macro AUROC {:.4}  {}",
        fold.auroc,
        per.join("  ")
    );

    let t = Instant::now();
    let json = fold.forest.to_json()?;
    let ser_s = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let back = RandomForest::from_json(&json)?;
    let de_s = t.elapsed().as_secs_f64();
    println!(
        "rust: JSON {:.1} MB, write {ser_s:.2} s, read {de_s:.2} s, round trip exact: {}",
        json.len() as f64 / 1e6,
        back == fold.forest
    );

    std::fs::create_dir_all(&args.out)?;
    write_csv(&args.out.join("train.csv"), &fold.train)?;
    write_csv(&args.out.join("test.csv"), &fold.test)?;
    write_proba(&args.out.join("rust_proba.csv"), &fold.proba)?;
    println!(
        "wrote {0}/train.csv, test.csv, rust_proba.csv; now: python3 bench/rf_sklearn.py {0}",
        args.out.display()
    );
    Ok(())
}
