//! The self-labelling days with `update: fine-tune` on tiny synthetic data: each day continues
//! from the previous day's model (weights and input normalisation), day 0 trains from scratch
//! exactly as a retrain does, and a whole experiment runs through the runner into its files.

use std::collections::BTreeMap;

use gaitcast_data::Sequence;
use gaitcast_data::synth::{SynthConfig, generate};
use gaitcast_models::{Normalization, Predictor, TrainedModel, TrainingSummary, split_validation};
use gaitcast_runner::execute::{RunData, execute};
use gaitcast_runner::{Workspace, execute_pending, plan};
use gaitcast_spec::{DatasetFacts, PlanContext, RunPlan, Spec};

const FEATURES: [&str; 2] = ["left_thigh_angle", "right_thigh_angle"];

fn spec_yaml(update: &str) -> String {
    format!(
        "\
name: days
dataset: {{ path: data/synthetic, features: [left_thigh_angle, right_thigh_angle] }}
window: {{ target-half: 15 }}
seeds: [0]
models:
  tcn: {{ arch: tcn, channels: [8, 8, 8], epochs: 1, batch: 4, crop: 128, max-steps-per-epoch: 2, val-users: 1 }}
protocol:
  self-labelling-days:
    days: 3
    sequences-per-day: 2
    orderings: 1
    new-users: [u01]
    arms: [ground-truth, self-label]
    delta: -5
{update}"
    )
}

const FINE_TUNE: &str =
    "    update: fine-tune\n    fine-tune-epochs: 2\n    fine-tune-lr: 3.0e-3\n";
const RETRAIN: &str = "    update: retrain\n";

fn facts(seqs: &[Sequence]) -> DatasetFacts {
    let mut per_user = BTreeMap::new();
    for s in seqs {
        *per_user.entry(s.user.to_string()).or_insert(0usize) += 1;
    }
    DatasetFacts {
        fingerprint: "test".into(),
        features: FEATURES.map(String::from).to_vec(),
        users: per_user.keys().cloned().collect(),
        min_sequence_len: seqs.iter().map(|s| s.len()).min().unwrap_or(0),
        sequences_per_user: per_user,
    }
}

fn plans(update: &str, seqs: &[Sequence]) -> Vec<RunPlan> {
    let spec = Spec::parse(&spec_yaml(update), "experiments/days.yaml").expect("valid spec");
    let data = facts(seqs);
    spec.plan(&PlanContext::new(&data, "test")).expect("plans")
}

fn net(f: &Predictor) -> &TrainedModel {
    f.network().expect("a network")
}

/// How many fine-tunes lie behind a model's summary.
fn chain(summary: &TrainingSummary) -> usize {
    summary
        .fine_tuned_from
        .as_ref()
        .and_then(|f| f.training.as_deref())
        .map_or(0, |t| 1 + chain(t))
}

#[test]
fn fine_tune_days_continue_from_the_previous_days_model() {
    let seqs = generate(&SynthConfig {
        users: 3,
        ..SynthConfig::default()
    })
    .expect("synthetic data");
    let data = RunData {
        dataset: "synthetic",
        seqs: &seqs,
        test: None,
        eval_start: 0,
    };
    let tuned = plans(FINE_TUNE, &seqs);
    let retrained = plans(RETRAIN, &seqs);
    assert_eq!(tuned.len(), 2, "two arms");
    for (ft, rt) in tuned.iter().zip(&retrained) {
        assert_ne!(ft.id, rt.id);
        let mut messages = Vec::new();
        let (results, fitted) =
            execute(ft, &data, &mut |m| messages.push(m.to_string())).expect("fine-tune run");
        let (r_results, r_fitted) = execute(rt, &data, &mut |_| {}).expect("retrain run");
        // Every day is recorded, each adding the previous day's two sequences.
        let days: Vec<(i32, i32)> = results
            .days
            .iter()
            .map(|d| (d.day, d.added_sequences))
            .collect();
        assert_eq!(days, [(0, 0), (1, 2), (2, 4)]);
        assert!(
            results
                .days
                .iter()
                .all(|d| d.auroc.is_some_and(|a| (0.0..=1.0).contains(&a)) && d.n > 0)
        );
        // Day 0 trains from scratch, as a retrain does: the same model, the same score.
        assert_eq!(results.days[0].auroc, r_results.days[0].auroc);
        // Days 1 and 2 fine-tune: at most 2 epochs each, after a row for the starting weights
        // (epoch d·1000, no training loss, its validation loss).
        let epochs: Vec<i32> = results.train_log.iter().map(|r| r.epoch).collect();
        assert_eq!(&epochs[..1], &[1]);
        for day in [1000, 2000] {
            let of_day: Vec<_> = results
                .train_log
                .iter()
                .filter(|r| r.epoch / 1000 == day / 1000)
                .collect();
            assert_eq!(of_day[0].epoch, day);
            assert!(of_day[0].train_loss.is_nan() && of_day[0].val_loss.is_some());
            assert!((2..=3).contains(&of_day.len()), "{epochs:?}");
        }
        assert!(
            messages
                .iter()
                .any(|m| m.starts_with("day 1: fine-tuning the previous day's model")),
            "{messages:?}"
        );
        // The last model is two fine-tunes away from day 0's and reads inputs as day 0's did:
        // the normalisation of day 0's fit set, not refitted on the new user's data.
        let model = net(&fitted);
        let summary = model.meta.training.as_ref().expect("summary");
        assert_eq!(chain(summary), 2);
        assert_eq!(summary.config.max_epochs, 2);
        assert_eq!(summary.config.lr, 3e-3);
        let others: Vec<&Sequence> = seqs.iter().filter(|s| s.user.as_str() != "u01").collect();
        let (fit0, _) = split_validation("synthetic", &others, 1, 0).expect("splits");
        let features = FEATURES.map(String::from);
        let norm0 = Normalization::fit(&fit0, &features).expect("fits");
        assert_eq!(model.meta.normalization, norm0);
        // A retrain refits it on what its last day trains on.
        let retrained = net(&r_fitted);
        assert!(
            retrained
                .meta
                .training
                .as_ref()
                .expect("summary")
                .fine_tuned_from
                .is_none()
        );
        assert_ne!(retrained.meta.normalization, norm0);
    }
    // Deterministic for the plan's seed.
    let (again, _) = execute(&tuned[1], &data, &mut |_| {}).expect("fine-tune run");
    let (first, _) = execute(&tuned[1], &data, &mut |_| {}).expect("fine-tune run");
    assert_eq!(again.days, first.days);
}

#[test]
fn a_fine_tune_experiment_runs_through_the_runner_and_records_its_days() {
    let dir = tempfile::tempdir().expect("temp dir");
    gaitcast_data::synth::write(
        &dir.path().join("data/synthetic"),
        "synthetic",
        &SynthConfig {
            users: 3,
            ..SynthConfig::default()
        },
    )
    .expect("writes the synthetic data");
    let spec_path = dir.path().join("experiments/days.yaml");
    std::fs::create_dir_all(spec_path.parent().expect("parent")).expect("mkdir");
    std::fs::write(&spec_path, spec_yaml(FINE_TUNE)).expect("writes the spec");
    let ws = Workspace::at(dir.path());
    let planned = plan(&ws, &spec_path).expect("plans");
    assert_eq!(planned.pending().len(), 2);
    let summary = execute_pending(&ws, &planned, 1, &|_| {}).expect("executes");
    assert_eq!((summary.done, summary.failed), (2, 0));
    for run in &planned.runs {
        let folder = ws.registry.join("runs").join(run.id.to_string());
        let file = std::fs::File::open(folder.join("days.parquet")).expect("days.parquet");
        let reader =
            parquet::file::reader::SerializedFileReader::new(file).expect("a Parquet file");
        use parquet::file::reader::FileReader;
        assert_eq!(reader.metadata().file_metadata().num_rows(), 3);
        let model = TrainedModel::load(folder.join("model")).expect("the last day's model");
        assert_eq!(chain(model.meta.training.as_ref().expect("summary")), 2);
    }
    // Done runs are not recomputed.
    let again = plan(&ws, &spec_path).expect("plans");
    assert!(again.pending().is_empty());
}

#[test]
fn every_day_validates_on_the_same_other_users_never_the_new_one() {
    let seqs = generate(&SynthConfig {
        users: 4,
        ..SynthConfig::default()
    })
    .expect("synthetic data");
    let data = RunData {
        dataset: "synthetic",
        seqs: &seqs,
        test: None,
        eval_start: 0,
    };
    for seed in 0..3u64 {
        let yaml = spec_yaml(RETRAIN).replace("seeds: [0]", &format!("seeds: [{seed}]"));
        let spec = Spec::parse(&yaml, "experiments/days.yaml").expect("valid spec");
        let plans = spec
            .plan(&PlanContext::new(&facts(&seqs), "test"))
            .expect("plans");
        let (results, _) = execute(&plans[0], &data, &mut |_| {}).expect("runs");
        assert_eq!(results.fits.len(), 3, "one fit row per day");
        let val: Vec<&str> = results.fits.iter().map(|f| f.val_users.as_str()).collect();
        assert!(!val[0].is_empty());
        assert!(val.iter().all(|v| *v == val[0]), "seed {seed}: {val:?}");
        assert!(
            !val[0].split(',').any(|u| u == "u01"),
            "seed {seed}: {val:?}"
        );
        // The new user's added sequences train: the fit set grows by two each day.
        assert_eq!(
            results
                .days
                .iter()
                .map(|d| d.added_sequences)
                .collect::<Vec<_>>(),
            [0, 2, 4]
        );
    }
}
