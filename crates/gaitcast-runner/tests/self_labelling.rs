//! The self-labelling days with `update: fine-tune` on tiny synthetic data: each day continues
//! from the previous day's model (weights and input normalisation), day 0 trains from scratch
//! exactly as a retrain does, and a whole experiment runs through the runner into its files.
//! The day-0 model shared through the registry (`gaitcast_runner::day0`) gives every run the
//! same rows as training it in the run, is retrained when damaged, and is trained once per new
//! user by two workers; so are the later days two runs have in common. The estimate of
//! `gaitcast check` (`gaitcast_runner::estimate`) is read off a registry's finished runs.

use std::collections::{BTreeMap, BTreeSet};

use gaitcast_data::Sequence;
use gaitcast_data::synth::{SynthConfig, generate};
use gaitcast_layout::RegistryLayout;
use gaitcast_models::{Normalization, Predictor, TrainedModel, TrainingSummary, split_validation};
use gaitcast_runner::day0::{Day0Store, day0_inputs};
use gaitcast_runner::execute::{RunData, execute, execute_with};
use gaitcast_runner::results::{RunIdentity, RunResults};
use gaitcast_runner::{Progress, Workspace, execute_pending, plan};
use gaitcast_spec::{DatasetFacts, PlanContext, RunPlan, RunProtocol, SequenceFacts, Spec};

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
        sequences: seqs
            .iter()
            .map(|s| SequenceFacts {
                id: s.id.clone(),
                user: s.user.to_string(),
                class_samples: gaitcast_data::Class::ALL
                    .iter()
                    .map(|c| {
                        let n = s
                            .labels
                            .iter()
                            .filter(|l| **l == gaitcast_data::Label::Class(*c))
                            .count();
                        (c.name().to_string(), n)
                    })
                    .collect(),
            })
            .collect(),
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

/// A temporary workspace with three synthetic users in `data/synthetic` and an empty
/// `experiments/`, as the runner's end-to-end tests start from.
fn synthetic_workspace() -> tempfile::TempDir {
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
    std::fs::create_dir_all(dir.path().join("experiments")).expect("mkdir");
    dir
}

#[test]
fn a_fine_tune_experiment_runs_through_the_runner_and_records_its_days() {
    let dir = synthetic_workspace();
    let spec_path = dir.path().join("experiments/days.yaml");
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

// --- The shared day-0 model (gaitcast_runner::day0) -------------------------------------------

fn shared_spec(update: &str) -> String {
    spec_yaml(update).replace("orderings: 1", "orderings: 2")
}

fn shared_plans(update: &str, seqs: &[Sequence]) -> Vec<RunPlan> {
    let spec = Spec::parse(&shared_spec(update), "experiments/days.yaml").expect("valid spec");
    spec.plan(&PlanContext::new(&facts(seqs), "test"))
        .expect("plans")
}

/// A run's rows as files, and what of them is not a timing: the days' and fits' Parquet bytes,
/// and the training log without its seconds (bit patterns, so NaN compares).
/// A training-log row without its seconds: epoch and the bits of its losses.
type LogBits = (i32, u64, Option<u64>, Option<u64>);

fn comparable(results: &RunResults) -> (Vec<u8>, Vec<u8>, Vec<LogBits>) {
    let dir = tempfile::tempdir().expect("temp dir");
    results
        .write(
            dir.path(),
            &RunIdentity {
                run_id: "r",
                experiment: "e",
                model: "tcn",
            },
        )
        .expect("writes");
    let read = |name: &str| std::fs::read(dir.path().join(name)).expect(name);
    let log = results
        .train_log
        .iter()
        .map(|r| {
            (
                r.epoch,
                r.train_loss.to_bits(),
                r.val_loss.map(f64::to_bits),
                r.val_auroc.map(f64::to_bits),
            )
        })
        .collect();
    (read("days.parquet"), read("fits.parquet"), log)
}

fn prediction_bits(model: &Predictor, seq: &Sequence) -> Vec<u32> {
    model
        .predict_sequence(seq)
        .expect("predicts")
        .iter()
        .map(|p| p.to_bits())
        .collect()
}

fn said(messages: &[String], what: &str) -> usize {
    messages.iter().filter(|m| m.contains(what)).count()
}

#[test]
fn a_shared_day0_model_gives_every_run_exactly_the_results_of_training_it() {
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
    let dir = tempfile::tempdir().expect("temp dir");
    let store = Day0Store::new(
        RegistryLayout::new(dir.path().join("registry")),
        "test",
        "test",
    );
    let probe = seqs.iter().find(|s| s.user.as_str() == "u01").expect("u01");
    // Fine-tune continues from the day-0 model's weights and normalisation; retrain's
    // self-label arm labels day 1 with its estimates: both read the stored model.
    let mut keys = std::collections::BTreeSet::new();
    for update in [FINE_TUNE, RETRAIN] {
        let plans = shared_plans(update, &seqs);
        assert_eq!(plans.len(), 4, "two orderings × two arms");
        for (i, plan) in plans.iter().enumerate() {
            let (old, old_model) = execute(plan, &data, &mut |_| {}).expect("trains every day");
            let mut messages = Vec::new();
            let (new, new_model) = execute_with(plan, &data, Some(&store), &mut |m| {
                messages.push(m.to_string())
            })
            .expect("shares day 0");
            let first = i == 0 && update == FINE_TUNE;
            assert_eq!(
                said(&messages, "shared as day-0 model"),
                usize::from(first),
                "{messages:?}"
            );
            assert_eq!(
                said(&messages, "reusing the shared day-0 model"),
                usize::from(!first)
            );
            assert_eq!(comparable(&old), comparable(&new), "run {i}");
            assert_eq!(old.days, new.days);
            assert_eq!(
                prediction_bits(&old_model, probe),
                prediction_bits(&new_model, probe)
            );
            keys.insert(store.key(&day0_inputs(plan, "synthetic").expect("days")));
        }
    }
    assert_eq!(
        keys.len(),
        1,
        "one day 0 for both updates, both arms and both orderings"
    );
    let folders: Vec<String> = std::fs::read_dir(store.dir())
        .expect("the store")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(
        folders,
        keys.into_iter().collect::<Vec<_>>(),
        "no staging folder left"
    );
}

#[test]
fn a_damaged_or_incomplete_shared_day0_model_is_trained_again_never_used() {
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
    let dir = tempfile::tempdir().expect("temp dir");
    let store = Day0Store::new(
        RegistryLayout::new(dir.path().join("registry")),
        "test",
        "test",
    );
    let plan = &shared_plans(RETRAIN, &seqs)[1];
    let key = store.key(&day0_inputs(plan, "synthetic").expect("days"));
    let (reference, _) = execute(plan, &data, &mut |_| {}).expect("runs");
    let run = |messages: &mut Vec<String>| {
        execute_with(plan, &data, Some(&store), &mut |m| {
            messages.push(m.to_string())
        })
        .expect("runs")
        .0
    };
    let mut messages = Vec::new();
    run(&mut messages);
    let folder = store.folder(&key);
    let weights = folder.join("model/weights.bpk");
    // One flipped byte of the weights: its sha256 no longer matches day0.json's.
    let mut bytes = std::fs::read(&weights).expect("weights");
    let last = bytes.len() - 1;
    bytes[last] ^= 0x01;
    std::fs::write(&weights, &bytes).expect("damages");
    // A folder without its manifest (day0.json is written last): never complete.
    type Damage<'a> = (&'a str, Box<dyn Fn() + 'a>);
    let damages: [Damage; 2] = [
        ("sha256", Box::new(|| {})),
        (
            "day0.json",
            Box::new(|| std::fs::remove_file(folder.join("day0.json")).expect("removes")),
        ),
    ];
    for (what, damage) in damages {
        damage();
        let mut messages = Vec::new();
        let results = run(&mut messages);
        assert_eq!(
            said(&messages, "fails its check"),
            1,
            "{what}: {messages:?}"
        );
        assert!(
            messages.iter().any(|m| m.contains(what)),
            "{what}: {messages:?}"
        );
        assert_eq!(said(&messages, "shared as day-0 model"), 1, "{messages:?}");
        assert_eq!(comparable(&results), comparable(&reference), "{what}");
        // Moved aside for a look, a good folder in its place, used by the next run.
        let aside = std::fs::read_dir(store.dir())
            .expect("the store")
            .filter(|e| {
                e.as_ref()
                    .is_ok_and(|e| e.file_name().to_string_lossy().starts_with(".damaged-"))
            })
            .count();
        assert_eq!(aside, 1);
        let mut messages = Vec::new();
        run(&mut messages);
        assert_eq!(
            said(&messages, "reusing the shared day-0 model"),
            1,
            "{messages:?}"
        );
    }
}

#[test]
fn two_workers_train_each_distinct_day0_model_once() {
    let dir = synthetic_workspace();
    let spec_path = dir.path().join("experiments/days.yaml");
    let two_users = shared_spec(RETRAIN).replace("new-users: [u01]", "new-users: [u01, u02]");
    std::fs::write(&spec_path, two_users).expect("writes the spec");
    let ws = Workspace::at(dir.path());
    let planned = plan(&ws, &spec_path).expect("plans");
    assert_eq!(
        planned.pending().len(),
        8,
        "two users × two orderings × two arms"
    );
    let messages = std::sync::Mutex::new(Vec::new());
    let summary = execute_pending(&ws, &planned, 2, &|p| {
        if let Progress::Note { event, .. } = p {
            messages.lock().expect("lock").push(event.to_string());
        }
    })
    .expect("executes");
    assert_eq!((summary.done, summary.failed), (8, 0));
    let messages = messages.into_inner().expect("lock");
    // Two distinct day-0 models (one per new user), each trained once by one of the workers.
    assert_eq!(said(&messages, "shared as day-0 model"), 2, "{messages:?}");
    assert_eq!(
        said(&messages, "reusing the shared day-0 model"),
        6,
        "{messages:?}"
    );
    let store = Day0Store::new(
        ws.layout(),
        &planned.dataset.manifest.fingerprint,
        &ws.code_version,
    );
    for run in &planned.runs {
        let key = store.key(&day0_inputs(run, "synthetic").expect("days"));
        assert!(store.folder(&key).join("day0.json").is_file());
    }
    assert!(
        !ws.layout()
            .claims()
            .read_dir()
            .expect("claims")
            .any(|e| e.is_ok_and(|e| e.file_name().to_string_lossy().starts_with("day0-"))),
        "every day-0 claim released"
    );
}

/// HuGaDB v1's facts from its `files.tsv` (one sequence per file, named by the file's stem, with
/// its walking, stair-ascent and stair-descent sample counts).
fn hugadb_facts(root: &std::path::Path) -> DatasetFacts {
    let raw = std::env::var_os("GAITCAST_HUGADB")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|| root.join("../shared/datasets/hugadb-v1"));
    let text = std::fs::read_to_string(raw.join("files.tsv")).unwrap_or_else(|e| {
        panic!(
            "HuGaDB v1 is needed at {} (or GAITCAST_HUGADB): {e}",
            raw.display()
        )
    });
    let mut sequences = Vec::new();
    for line in text.lines().skip(1).filter(|l| !l.trim().is_empty()) {
        let c: Vec<&str> = line.split('\t').collect();
        assert_eq!(c.len(), 7, "files.tsv: {line}");
        let user = format!("p{:02}", c[1].parse::<u32>().expect("subject"));
        let n = |i: usize| c[i].parse::<usize>().expect("count");
        sequences.push(SequenceFacts {
            id: c[0].trim_end_matches(".txt").to_string(),
            user,
            class_samples: [("LG", n(3)), ("SA", n(4)), ("SD", n(5))]
                .iter()
                .map(|(k, v)| (k.to_string(), *v))
                .collect(),
        });
    }
    let mut per_user: BTreeMap<String, usize> = BTreeMap::new();
    for s in &sequences {
        *per_user.entry(s.user.clone()).or_insert(0) += 1;
    }
    DatasetFacts {
        fingerprint: "hugadb".into(),
        features: FEATURES.map(String::from).to_vec(),
        users: per_user.keys().cloned().collect(),
        min_sequence_len: 10_000,
        sequences_per_user: per_user,
        sequences,
    }
}

fn checkout_root() -> std::path::PathBuf {
    std::path::PathBuf::from(
        std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_else(|| env!("CARGO_MANIFEST_DIR").into()),
    )
    .join("../..")
}

/// The trainings of the HuGaDB self-labelling experiments before and after sharing day 0, by
/// planning the committed spec files on HuGaDB's files (`files.tsv`). Printed for the record
/// (`--nocapture`).
#[test]
fn the_hugadb_self_labelling_experiments_train_each_day0_once_per_new_user() {
    let root = checkout_root();
    let facts = hugadb_facts(&root);
    for name in [
        "paper-self-labelling",
        "hugadb-self-labelling",
        "hugadb-self-labelling-control",
        "hugadb-self-labelling-retrain",
        "hugadb-self-labelling-walking",
    ] {
        let spec = Spec::load(&root.join(format!("experiments/{name}.yaml"))).expect("loads");
        let mut ctx = PlanContext::new(&facts, "test");
        ctx.delta = Some(-10);
        let plans = spec.plan(&ctx).expect("plans");
        let t = gaitcast_runner::day0::trainings(&plans, "hugadb-v1");
        let users: std::collections::BTreeSet<String> =
            plans.iter().map(|p| format!("{:?}", p.fold)).collect();
        let (mut arms, mut orderings) = (BTreeSet::new(), BTreeSet::new());
        for p in &plans {
            if let RunProtocol::SelfLabellingDays { arm, ordering, .. } = &p.protocol {
                arms.insert(arm.kind().name());
                orderings.insert(*ordering);
            }
        }
        // Lexicographic permutations of three groups: orderings 2i and 2i + 1 begin with i.
        let first_groups: BTreeSet<usize> = orderings.iter().map(|o| o / 2).collect();
        println!(
            "{name}: {} runs, {} new users: {} trainings, {} with day 0 shared, {} distinct",
            plans.len(),
            users.len(),
            t.planned,
            t.day0_shared,
            t.distinct
        );
        assert!(users.len() <= 14, "{name}");
        assert_eq!(t.planned, plans.len() * 3, "{name}: three days per run");
        assert_eq!(t.day0_shared, users.len() + plans.len() * 2, "{name}");
        // Per new user: one day 0, one day 1 per arm and first group, one day 2 per arm and
        // ordering.
        assert_eq!(
            t.distinct,
            users.len() * (1 + arms.len() * first_groups.len() + arms.len() * orderings.len()),
            "{name}"
        );
    }
}

/// The stair-pairs rule on HuGaDB: 14 new users (p02 has two pairs), three groups each, every
/// group one stair-ascent and one stair-descent recording that hold level walking between them,
/// so that every day adds and tests all three modes; every run tests each group exactly once,
/// and the ids of the groups are in its identity.
#[test]
fn every_hugadb_day_group_holds_all_three_modes() {
    let root = checkout_root();
    let facts = hugadb_facts(&root);
    let spec = Spec::load(&root.join("experiments/hugadb-self-labelling.yaml")).expect("loads");
    let plans = spec.plan(&PlanContext::new(&facts, "test")).expect("plans");
    let by_id: BTreeMap<&str, &SequenceFacts> =
        facts.sequences.iter().map(|s| (s.id.as_str(), s)).collect();
    let mut users = BTreeSet::new();
    for p in &plans {
        let RunProtocol::SelfLabellingDays { groups, .. } = &p.protocol else {
            panic!("a days run");
        };
        users.insert(format!("{:?}", p.fold));
        assert_eq!(groups.len(), 3, "{:?}", p.fold);
        for g in groups {
            assert_eq!(g.len(), 2);
            let holds = |c: &str| g.iter().any(|id| by_id[id.as_str()].holds(c));
            assert!(holds("SA") && holds("LG") && holds("SD"), "{g:?}");
            assert!(
                by_id[g[0].as_str()].holds("SA") && by_id[g[1].as_str()].holds("SD"),
                "{g:?}"
            );
        }
        let text = p.config_text();
        assert!(text.contains(r#""grouping":"stair-pairs""#), "{text}");
        assert!(text.contains(&groups[0][0]), "{text}");
    }
    assert_eq!(users.len(), 14);
    assert!(
        !users.iter().any(|u| u.contains("p02")),
        "p02 has two pairs"
    );
    // Under the old rule (consecutive pairs by id), some of these users' days lack a mode.
    let old = Spec::parse(
        &std::fs::read_to_string(root.join("experiments/hugadb-self-labelling.yaml"))
            .expect("read")
            .replace("groups: stair-pairs", "groups: consecutive"),
        "experiments/hugadb-self-labelling.yaml",
    )
    .expect("parses");
    let old_plans = old.plan(&PlanContext::new(&facts, "test")).expect("plans");
    let lacking = old_plans
        .iter()
        .filter(|p| {
            let RunProtocol::SelfLabellingDays { groups, .. } = &p.protocol else {
                return false;
            };
            groups.iter().any(|g| {
                !["SA", "LG", "SD"]
                    .iter()
                    .all(|c| g.iter().any(|id| by_id[id.as_str()].holds(c)))
            })
        })
        .count();
    assert!(
        lacking > 0,
        "the consecutive rule leaves some days without a mode"
    );
    // A later day's key names the sequences it adds by id, so a day model of another grouping
    // (or of the format that named them by position) is never reused.
    for p in &plans {
        let RunProtocol::SelfLabellingDays {
            groups, ordering, ..
        } = &p.protocol
        else {
            continue;
        };
        let days = gaitcast_runner::day0::day_trainings(p, "hugadb-v1", "f", "v").expect("days");
        let first = &groups[[0, 0, 1, 1, 2, 2][*ordering]];
        let added: Vec<&str> = days[1].inputs["added"]
            .as_array()
            .expect("added")
            .iter()
            .map(|a| a["sequence"].as_str().expect("an id"))
            .collect();
        assert_eq!(added, first.iter().map(String::as_str).collect::<Vec<_>>());
        assert_eq!(days[1].inputs["days-format"], 2);
    }
}

/// Why later days can be shared (`gaitcast_runner::day0::day_trainings`), trained without the
/// store: day `d`'s model depends on the arm and on the ordering's first `d` groups only, so
/// day 1 of orderings 0 = (0, 1, 2) and 1 = (0, 2, 1) is one model in every arm (the same fit
/// row, and the same estimates of the same sequence), while day 2 (other groups added, or the
/// same ones in another order) differs.
#[test]
fn day1_models_coincide_for_orderings_that_begin_with_the_same_group() {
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
    let spec = Spec::parse(
        &spec_yaml(RETRAIN).replace("orderings: 1", "orderings: 3"),
        "experiments/days.yaml",
    )
    .expect("valid spec");
    let plans = spec
        .plan(&PlanContext::new(&facts(&seqs), "test"))
        .expect("plans");
    // Orderings 0, 1, 2 × arms ground-truth, self-label.
    assert_eq!(plans.len(), 6);
    let fits: Vec<Vec<String>> = plans
        .iter()
        .map(|p| {
            let (r, _) = execute(p, &data, &mut |_| {}).expect("runs");
            r.fits.iter().map(|f| format!("{f:?}")).collect()
        })
        .collect();
    for arm in 0..2 {
        let (o0, o1, o2) = (&fits[arm], &fits[2 + arm], &fits[4 + arm]);
        assert_eq!(o0[0], o2[0], "day 0 is shared by every ordering");
        assert_eq!(
            o0[1], o1[1],
            "arm {arm}: orderings 0 and 1 begin with group 0"
        );
        assert_ne!(o0[1], o2[1], "arm {arm}: ordering 2 begins with group 1");
        assert_ne!(o0[2], o1[2], "arm {arm}: day 2 adds another group");
    }
    assert_ne!(fits[0][1], fits[1][1], "day 1 of the two arms differ");
}

// --- Later days shared, and the estimate -------------------------------------------------------

fn three_arms(orderings: usize) -> String {
    spec_yaml(RETRAIN)
        .replace("orderings: 1", &format!("orderings: {orderings}"))
        .replace(
            "arms: [ground-truth, self-label]",
            "arms: [ground-truth, self-label, thresholded]\n    threshold: 0.6",
        )
}

#[test]
fn every_distinct_later_day_is_trained_once_and_reusing_it_changes_no_row() {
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
    let spec = Spec::parse(&three_arms(3), "experiments/days.yaml").expect("valid spec");
    let plans = spec
        .plan(&PlanContext::new(&facts(&seqs), "test"))
        .expect("plans");
    assert_eq!(plans.len(), 9, "three orderings × three arms");
    let dir = tempfile::tempdir().expect("temp dir");
    let store = Day0Store::new(
        RegistryLayout::new(dir.path().join("registry")),
        "test",
        "test",
    );
    let references: Vec<_> = plans
        .iter()
        .map(|p| {
            let (r, m) = execute(p, &data, &mut |_| {}).expect("trains every day");
            (comparable(&r), r.days, m)
        })
        .collect();
    let probe = seqs.iter().find(|s| s.user.as_str() == "u01").expect("u01");
    let mut messages = Vec::new();
    for (plan, (rows, days, model)) in plans.iter().zip(&references) {
        let (shared, shared_model) = execute_with(plan, &data, Some(&store), &mut |m| {
            messages.push(m.to_string())
        })
        .expect("shares");
        assert_eq!(&comparable(&shared), rows, "{:?}", plan.protocol);
        assert_eq!(&shared.days, days);
        assert_eq!(
            prediction_bits(model, probe),
            prediction_bits(&shared_model, probe)
        );
    }
    // One day 0; day 1: orderings 0 and 1 begin with group 0, ordering 2 with group 1, in each
    // of the three arms; day 2: one per ordering and arm.
    let count = |what: &str, day: usize| said(&messages, &format!("{what} day-{day} model"));
    assert_eq!(
        (count("shared as", 0), count("reusing the shared", 0)),
        (1, 8)
    );
    assert_eq!(
        (count("shared as", 1), count("reusing the shared", 1)),
        (6, 3)
    );
    assert_eq!(
        (count("shared as", 2), count("reusing the shared", 2)),
        (9, 0)
    );
    // The folders are the planned keys, nothing else (no staging folder left).
    let mut planned: BTreeSet<String> = BTreeSet::new();
    for p in &plans {
        let days = store.trainings(p, "synthetic").expect("days");
        planned.extend(days.into_iter().filter(|t| t.day > 0).map(|t| t.key));
    }
    let folders: BTreeSet<String> = std::fs::read_dir(store.days_dir())
        .expect("the store")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(folders, planned);
    assert_eq!(
        gaitcast_runner::day0::trainings(&plans, "synthetic").distinct,
        1 + 6 + 9
    );

    // A damaged day-1 folder (one flipped byte of its weights) is moved aside and trained
    // again, with the same rows; the next run reuses the new one.
    let plan = &plans[0];
    let day1 = &store.trainings(plan, "synthetic").expect("days")[1];
    let weights = store.day_folder(1, &day1.key).join("model/weights.bpk");
    let mut bytes = std::fs::read(&weights).expect("weights");
    bytes[0] ^= 0x01;
    std::fs::write(&weights, &bytes).expect("damages");
    for expect_retrain in [true, false] {
        let mut messages = Vec::new();
        let (again, _) = execute_with(plan, &data, Some(&store), &mut |m| {
            messages.push(m.to_string())
        })
        .expect("runs");
        assert_eq!(comparable(&again), references[0].0);
        assert_eq!(
            said(&messages, "fails its check"),
            usize::from(expect_retrain),
            "{messages:?}"
        );
        assert_eq!(
            said(&messages, "shared as day-1 model"),
            usize::from(expect_retrain),
            "{messages:?}"
        );
        assert_eq!(said(&messages, "shared as"), usize::from(expect_retrain));
    }
    let aside = std::fs::read_dir(store.days_dir())
        .expect("the store")
        .filter(|e| {
            e.as_ref()
                .is_ok_and(|e| e.file_name().to_string_lossy().starts_with(".damaged-"))
        })
        .count();
    assert_eq!(aside, 1);
}

/// The seconds column of a Parquet file, read with the parquet crate (not the registry's rows).
fn seconds_column(path: &std::path::Path) -> Vec<(i32, f64)> {
    use parquet::file::reader::FileReader;
    let file = std::fs::File::open(path).expect("train_log.parquet");
    let reader = parquet::file::reader::SerializedFileReader::new(file).expect("Parquet");
    let mut out = Vec::new();
    for row in reader.get_row_iter(None).expect("rows") {
        let row = row.expect("row");
        let (mut epoch, mut seconds) = (None, None);
        for (name, field) in row.get_column_iter() {
            match (name.as_str(), field) {
                ("epoch", parquet::record::Field::Int(e)) => epoch = Some(*e),
                ("seconds", parquet::record::Field::Double(s)) => seconds = Some(*s),
                _ => {}
            }
        }
        out.push((epoch.expect("epoch"), seconds.expect("seconds")));
    }
    out
}

#[test]
fn the_estimate_counts_distinct_trainings_at_the_registrys_median_training_time() {
    let dir = synthetic_workspace();
    let ws = Workspace::at(dir.path());
    let tcn = "tcn: { arch: tcn, channels: [8, 8, 8], epochs: 1, batch: 4, crop: 128, max-steps-per-epoch: 2, val-users: 1 }";
    // A cross-validation experiment with the self-labelling spec's TCN recipe, run first.
    let cv = format!(
        "name: measure\ndataset: {{ path: data/synthetic, features: [left_thigh_angle, right_thigh_angle] }}\n\
         window: {{ target-half: 15 }}\nseeds: [0]\nfolds: leave-one-user-out\nmodels:\n  {tcn}\n\
         protocol: cross-validation\n"
    );
    let cv_path = dir.path().join("experiments/measure.yaml");
    std::fs::write(&cv_path, cv).expect("writes");
    let days_path = dir.path().join("experiments/days.yaml");
    let days = three_arms(3).replace(
        "models:\n",
        "models:\n  other: { arch: tcn, channels: [4, 4, 4], epochs: 1, batch: 4, crop: 128, max-steps-per-epoch: 2, val-users: 1 }\n",
    );
    std::fs::write(&days_path, &days).expect("writes");

    // Nothing finished yet: no estimate, and it says which models.
    let planned = plan(&ws, &days_path).expect("plans");
    let e = gaitcast_runner::estimate::estimate(&ws, &planned).expect("estimates");
    assert!(e.models.iter().all(|m| m.measured.is_none()));
    assert_eq!(e.total_s(), (0.0, false));
    let tcn_model = |e: &gaitcast_runner::estimate::Estimate| {
        e.models
            .iter()
            .find(|m| m.model == "tcn")
            .expect("tcn")
            .clone()
    };
    let before = tcn_model(&e);
    assert_eq!(before.pending_runs, 9);
    assert_eq!(before.planned_trainings, 27);
    assert_eq!(before.trainings, 1 + 6 + 9, "distinct trainings");

    let measured = plan(&ws, &cv_path).expect("plans");
    let summary = execute_pending(&ws, &measured, 1, &|_| {}).expect("executes");
    assert_eq!((summary.done, summary.failed), (3, 0));
    // What the estimate must have read: each run's training seconds and wall time.
    let (mut trainings, mut overheads) = (Vec::new(), Vec::new());
    for run in &measured.runs {
        let folder = ws.registry.join("runs").join(run.id.to_string());
        let secs: f64 = seconds_column(&folder.join("train_log.parquet"))
            .iter()
            .map(|(_, s)| s)
            .sum();
        let json: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(folder.join("run.json")).expect("run.json"),
        )
        .expect("json");
        let wall = json["wall_s"].as_f64().expect("wall_s");
        trainings.push(secs);
        overheads.push((wall - secs).max(0.0));
    }
    trainings.sort_by(f64::total_cmp);
    overheads.sort_by(f64::total_cmp);

    let planned = plan(&ws, &days_path).expect("plans");
    let e = gaitcast_runner::estimate::estimate(&ws, &planned).expect("estimates");
    let m = tcn_model(&e);
    let x = m.measured.clone().expect("measured");
    assert!(x.same_recipe);
    assert_eq!((x.runs, x.trainings), (3, 3));
    assert_eq!(x.training_s, trainings[1], "the median of three");
    // Cross-validation runs are another protocol: no overhead measured for the days.
    assert_eq!(x.overhead_s, 0.0);
    // The run that holds out u01 (seed 0, the same recipe) is day 0's training: 15 to run.
    assert_eq!(
        m.trainings,
        16 - 1,
        "day 0 stood in for by a cross-validation run"
    );
    assert_eq!(m.seconds(), Some(15.0 * trainings[1]));
    // The other TCN recipe learns from the same architecture.
    let other = e.models.iter().find(|m| m.model == "other").expect("other");
    assert!(!other.measured.as_ref().expect("measured").same_recipe);
    assert!(e.total_s().1);

    // With the cross-validation spec itself pending again under another seed, its own
    // protocol's overhead counts.
    let cv_again = std::fs::read_to_string(&cv_path)
        .expect("reads")
        .replace("seeds: [0]", "seeds: [1]");
    std::fs::write(&cv_path, cv_again).expect("writes");
    let planned = plan(&ws, &cv_path).expect("plans");
    let e = gaitcast_runner::estimate::estimate(&ws, &planned).expect("estimates");
    let m = tcn_model(&e);
    assert_eq!((m.pending_runs, m.trainings), (3, 3));
    let x = m.measured.clone().expect("measured");
    assert_eq!(x.overhead_s, overheads[1]);
    assert_eq!(m.seconds(), Some(3.0 * trainings[1] + 3.0 * overheads[1]));

    // Half of the days run: the shared trainings already committed are not counted again.
    let planned = plan(&ws, &days_path).expect("plans");
    let store = Day0Store::new(
        ws.layout(),
        &planned.dataset.manifest.fingerprint,
        &ws.code_version,
    );
    let tcn_runs: Vec<&RunPlan> = planned.runs.iter().filter(|r| r.model == "tcn").collect();
    let seqs = gaitcast_data::Dataset::open(dir.path().join("data/synthetic"))
        .expect("opens")
        .load_all()
        .expect("loads");
    let data = RunData {
        dataset: &planned.dataset.manifest.name,
        seqs: &seqs,
        test: None,
        eval_start: 0,
    };
    execute_with(tcn_runs[0], &data, Some(&store), &mut |_| {}).expect("runs");
    let e = gaitcast_runner::estimate::estimate(&ws, &planned).expect("estimates");
    assert_eq!(
        tcn_model(&e).trainings,
        16 - 3,
        "day 0 (from the cross-validation run, now in the store) and its two later days"
    );
}

/// `spec_yaml`'s TCN recipe as a leave-one-user-out experiment that holds out only u01: its
/// one TCN run trains what day 0 of u01 as the new user trains.
const CV_OF_U01: &str = "\
name: cv
dataset: { path: data/synthetic, features: [left_thigh_angle, right_thigh_angle] }
window: { target-half: 15 }
folds: { leave-one-user-out-subset: { test-users: [u01] } }
seeds: [0]
models:
  tcn: { arch: tcn, channels: [8, 8, 8], epochs: 1, batch: 4, crop: 128, max-steps-per-epoch: 2, val-users: 1 }
protocol: cross-validation
";

/// Plans and executes `yaml` as `experiments/<name>.yaml` in `dir`; the planned runs.
fn run_spec(dir: &std::path::Path, name: &str, yaml: &str) -> Vec<RunPlan> {
    let spec_path = dir.join(format!("experiments/{name}.yaml"));
    std::fs::write(&spec_path, yaml).expect("writes the spec");
    let ws = Workspace::at(dir);
    let planned = plan(&ws, &spec_path).expect("plans");
    let summary = execute_pending(&ws, &planned, 1, &|_| {}).expect("executes");
    assert_eq!(summary.failed, 0);
    planned.runs
}

#[test]
fn a_finished_cross_validation_run_stands_in_for_day0_and_changes_no_row() {
    // With the cross-validation run done first, day 0 takes its model; without it, day 0
    // trains. Every row and the models' predictions are the same.
    let with_cv = synthetic_workspace();
    let cv = run_spec(with_cv.path(), "cv", CV_OF_U01);
    assert_eq!(cv.len(), 1);
    let days = spec_yaml(RETRAIN);
    let runs = run_spec(with_cv.path(), "days", &days);
    let alone = synthetic_workspace();
    let same_runs = run_spec(alone.path(), "days", &days);
    assert_eq!(
        runs.iter().map(|r| r.id.to_string()).collect::<Vec<_>>(),
        same_runs
            .iter()
            .map(|r| r.id.to_string())
            .collect::<Vec<_>>()
    );
    // The shared day 0 of u01 names the run it came from (and only in the first workspace).
    let manifest = |dir: &std::path::Path| -> serde_json::Value {
        let store = RegistryLayout::new(dir.join("registry")).shared_day0();
        let folders: Vec<_> = std::fs::read_dir(&store)
            .expect("the store")
            .map(|e| e.expect("entry").path())
            .collect();
        assert_eq!(folders.len(), 1, "one day 0: {folders:?}");
        let text = std::fs::read_to_string(folders[0].join("day0.json")).expect("day0.json");
        serde_json::from_str(&text).expect("json")
    };
    assert_eq!(manifest(with_cv.path())["from_run"], cv[0].id.to_string());
    assert!(manifest(alone.path()).get("from_run").is_none());
    let seqs = generate(&SynthConfig {
        users: 3,
        ..SynthConfig::default()
    })
    .expect("synthetic data");
    let probe = seqs.iter().find(|s| s.user.as_str() == "u02").expect("u02");
    for run in &runs {
        let folder = |dir: &std::path::Path| dir.join("registry/runs").join(run.id.to_string());
        for file in ["days.parquet", "fits.parquet", "metrics.parquet"] {
            let read = |dir: &std::path::Path| std::fs::read(folder(dir).join(file)).ok();
            assert_eq!(
                read(with_cv.path()),
                read(alone.path()),
                "{file} of {}",
                run.id
            );
        }
        let model =
            |dir: &std::path::Path| Predictor::load(folder(dir).join("model")).expect("model");
        assert_eq!(
            prediction_bits(&model(with_cv.path()), probe),
            prediction_bits(&model(alone.path()), probe)
        );
    }
    // Another recipe (another learning rate) is another training: it does not stand in.
    let other = synthetic_workspace();
    run_spec(
        other.path(),
        "cv",
        &CV_OF_U01.replace("val-users: 1 }", "val-users: 1, lr: 3.0e-3 }"),
    );
    run_spec(other.path(), "days", &days);
    assert!(manifest(other.path()).get("from_run").is_none());
}

// --- δ from the day-0 validation, the diagnostic arm, the labels' record -----------------------

/// Three synthetic users (u01 the new user of `spec_yaml`).
fn three_users() -> Vec<Sequence> {
    generate(&SynthConfig {
        users: 3,
        ..SynthConfig::default()
    })
    .expect("synthetic data")
}

fn synthetic_data(seqs: &[Sequence]) -> RunData<'_> {
    RunData {
        dataset: "synthetic",
        seqs,
        test: None,
        eval_start: 0,
    }
}

fn day0_delta_spec(arms: &str, update: &str) -> String {
    spec_yaml(update)
        .replace("delta: -5", "delta: day0-validation")
        .replace("arms: [ground-truth, self-label]", arms)
}

/// δ chosen by the day-0 model on its validation of the other users: recorded on every day of a
/// labelling arm, and the same however the new user's recordings change (its signals scaled and
/// shifted, its labels rotated), since no model that chooses it read them.
#[test]
fn delta_from_the_day0_validation_never_reads_the_new_user() {
    let seqs = three_users();
    let mut changed = seqs.clone();
    for s in changed.iter_mut().filter(|s| s.user.as_str() == "u01") {
        for v in s.columns.iter_mut().flatten() {
            *v = *v * 1.7 + 11.0;
        }
        for l in s.labels.iter_mut() {
            if let gaitcast_data::Label::Class(c) = *l {
                let next = gaitcast_data::Class::from_index((c.index() + 1) % 3).expect("class");
                *l = gaitcast_data::Label::Class(next);
            }
        }
    }
    let yaml = day0_delta_spec("arms: [self-label]", RETRAIN);
    let spec = Spec::parse(&yaml, "experiments/days.yaml").expect("valid spec");
    let deltas = |seqs: &[Sequence]| -> Vec<Option<i32>> {
        let plans = spec
            .plan(&PlanContext::new(&facts(seqs), "test"))
            .expect("plans");
        assert_eq!(plans.len(), 1);
        assert!(
            plans[0]
                .config_text()
                .contains(r#""delta":"day0-validation""#)
        );
        let data = synthetic_data(seqs);
        let mut said = Vec::new();
        let (r, _) = execute(&plans[0], &data, &mut |m| said.push(m.to_string())).expect("runs");
        assert!(
            said.iter()
                .any(|m| m.contains("from the day-0 model's validation")),
            "{said:?}"
        );
        r.days.iter().map(|d| d.delta).collect()
    };
    let original = deltas(&seqs);
    assert_eq!(original.len(), 3);
    assert!(original.iter().all(|d| d.is_some()), "{original:?}");
    assert!(original.windows(2).all(|w| w[0] == w[1]), "one δ a run");
    let d = original[0].expect("δ");
    assert!((-15..=15).contains(&d), "inside the target window: {d}");
    assert_eq!(deltas(&changed), original, "the new user's data changed δ");
}

/// The diagnostic arm labels exactly the samples the ground-truth arm trains on (those with a
/// walking label); the self-label arm labels every sample hindsight reaches, the last |δ| not.
/// The `pseudo_labels` cells count every added sample once.
#[test]
fn the_diagnostic_arm_trains_on_exactly_the_ground_truth_arms_samples() {
    let mut seqs = three_users();
    // Some samples without a walking label (standing) in the new user's sequences.
    for s in seqs.iter_mut().filter(|s| s.user.as_str() == "u01") {
        for l in s.labels.iter_mut().skip(40).step_by(7) {
            *l = gaitcast_data::Label::Excluded;
        }
    }
    let yaml = spec_yaml(RETRAIN).replace(
        "arms: [ground-truth, self-label]",
        "arms: [ground-truth, self-label, self-label-walking]",
    );
    let spec = Spec::parse(&yaml, "experiments/days.yaml").expect("valid spec");
    let plans = spec
        .plan(&PlanContext::new(&facts(&seqs), "test"))
        .expect("plans");
    assert_eq!(plans.len(), 3);
    let data = synthetic_data(&seqs);
    let results: Vec<RunResults> = plans
        .iter()
        .map(|p| execute(p, &data, &mut |_| {}).expect("runs").0)
        .collect();
    // cells[truth][label] of day 1 per arm (truth/label 3: none).
    let cells = |r: &RunResults| -> [[i64; 4]; 4] {
        let names = ["SA", "LG", "SD", "none"];
        let mut c = [[0i64; 4]; 4];
        for row in r.pseudo_labels.iter().filter(|p| p.day == 1) {
            let t = names.iter().position(|n| *n == row.truth).expect("truth");
            let l = names.iter().position(|n| *n == row.label).expect("label");
            c[t][l] += row.count;
        }
        c
    };
    let labelled = |c: &[[i64; 4]; 4], truth: std::ops::Range<usize>| -> i64 {
        truth.map(|t| c[t][..3].iter().sum::<i64>()).sum()
    };
    let (gt, sl, walking) = (cells(&results[0]), cells(&results[1]), cells(&results[2]));
    let total: i64 = gt.iter().flatten().sum();
    assert!(total > 0);
    assert_eq!(
        sl.iter().flatten().sum::<i64>(),
        total,
        "every sample counted once"
    );
    // Ground truth labels the walking-labelled samples, never the others.
    assert_eq!(labelled(&gt, 3..4), 0);
    let walking_samples: i64 = (0..3).map(|t| gt[t].iter().sum::<i64>()).sum();
    assert_eq!(labelled(&gt, 0..3), walking_samples);
    // The diagnostic arm: the same samples (those the hindsight reaches; δ = −5 leaves the
    // last 5 of each sequence), none without a walking label.
    assert_eq!(labelled(&walking, 3..4), 0);
    let unreached: i64 = (0..3).map(|t| walking[t][3]).sum();
    assert_eq!(labelled(&walking, 0..3) + unreached, walking_samples);
    assert!(unreached <= 5 * 2, "at most |δ| per sequence: {unreached}");
    // The self-label arm labels the standing samples too.
    assert!(labelled(&sl, 3..4) > 0);
    let day1 = |r: &RunResults| r.days.iter().find(|d| d.day == 1).cloned().expect("day 1");
    assert!(day1(&results[1]).pseudo_label_without_truth.expect("share") > 0.0);
    assert_eq!(
        day1(&results[2]).pseudo_label_without_truth,
        Some(0.0),
        "the diagnostic arm labels no sample without a walking label"
    );
    // Both self-labelling arms label with the same model and δ: on the walking samples their
    // labels agree one for one.
    for t in 0..3 {
        for l in 0..3 {
            assert_eq!(walking[t][l], sl[t][l], "truth {t} label {l}");
        }
    }
}

/// The control arm adds the day's sequences without a single label: its later days train on the
/// other users alone (no pseudo-label cell but `label = none`), and it shares day 0 with the
/// other arms.
#[test]
fn the_control_arm_adds_no_label_of_the_new_user() {
    let seqs = three_users();
    let yaml = spec_yaml(FINE_TUNE).replace(
        "arms: [ground-truth, self-label]",
        "arms: [ground-truth, unlabelled]",
    );
    let spec = Spec::parse(&yaml, "experiments/days.yaml").expect("valid spec");
    let plans = spec
        .plan(&PlanContext::new(&facts(&seqs), "test"))
        .expect("plans");
    let data = synthetic_data(&seqs);
    let gt = execute(&plans[0], &data, &mut |_| {}).expect("runs").0;
    let control = execute(&plans[1], &data, &mut |_| {}).expect("runs").0;
    assert!(
        control
            .pseudo_labels
            .iter()
            .all(|c| c.label == "none" || c.count == 0)
    );
    assert!(control.pseudo_labels.iter().any(|c| c.count > 0));
    assert_eq!(gt.days[0].auroc, control.days[0].auroc, "one day 0");
    assert_eq!(control.days[1].pseudo_label_coverage, Some(0.0));
    assert!(!plans[1].config_text().contains(r#""delta":"#));
}
