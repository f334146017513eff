use super::*;
use gaitcast_spec::{DatasetFacts, PlanContext, Spec};

fn facts() -> DatasetFacts {
    let users: Vec<String> = ["u01", "u02", "u03"].map(String::from).to_vec();
    DatasetFacts {
        fingerprint: "fp".into(),
        features: vec!["left_thigh_angle".into(), "right_thigh_angle".into()],
        sequences_per_user: users.iter().map(|u| (u.clone(), 6)).collect(),
        sequences: gaitcast_spec::SequenceFacts::numbered(&users, 6),
        users,
        min_sequence_len: 1000,
    }
}

fn plans(protocol: &str, model: &str) -> Vec<RunPlan> {
    let yaml = format!(
        "\
name: days
dataset: {{ path: data/synthetic, features: [left_thigh_angle, right_thigh_angle] }}
window: {{ target-half: 15 }}
seeds: [0, 1]
models:
  {model}
protocol:
  self-labelling-days:
{protocol}"
    );
    let spec = Spec::parse(&yaml, "experiments/days.yaml").expect("valid spec");
    spec.plan(&PlanContext::new(&facts(), "test"))
        .expect("plans")
}

const TCN: &str = "tcn: { arch: tcn, channels: [8, 8, 8], epochs: 1, val-users: 1 }";
const PROTOCOL: &str = "    days: 3\n    sequences-per-day: 2\n    orderings: 6\n    arms: [ground-truth, self-label, thresholded]\n    delta: -5\n";

fn keys(plans: &[RunPlan]) -> Vec<(String, u64, String)> {
    plans
        .iter()
        .map(|p| {
            let user = match &p.fold {
                gaitcast_spec::FoldSpec::LeaveOneUserOut { test_user } => test_user.clone(),
                other => panic!("{other:?}"),
            };
            let inputs = day0_inputs(p, "synthetic").expect("self-labelling");
            (user, p.seed, day0_key(&inputs, "fp", "test"))
        })
        .collect()
}

#[test]
fn one_day0_per_user_and_seed_whatever_the_arm_ordering_or_update() {
    let plans = plans(PROTOCOL, TCN);
    // 3 users × 2 seeds × 6 orderings × 3 arms.
    assert_eq!(plans.len(), 108);
    let keys = keys(&plans);
    let distinct: std::collections::BTreeSet<&String> = keys.iter().map(|k| &k.2).collect();
    assert_eq!(distinct.len(), 6, "one per user and seed");
    for a in &keys {
        for b in &keys {
            assert_eq!((a.0 == b.0 && a.1 == b.1), a.2 == b.2, "{a:?} {b:?}");
        }
    }
    // The update rule, the number of days, the sequences per day, δ, the threshold and
    // the model's name do not change day 0.
    let other = "    days: 2\n    sequences-per-day: 3\n    orderings: 2\n    arms: [thresholded]\n    threshold: 0.7\n    delta: 3\n    update: fine-tune\n";
    let renamed = TCN.replacen("tcn:", "mine:", 1);
    let again = self::keys(&self::plans(other, &renamed));
    for k in &again {
        assert!(keys.contains(k), "{k:?}");
    }
    // A model parameter, the window, the dataset or the code version do.
    let wider = self::keys(&self::plans(
        PROTOCOL,
        &TCN.replace("[8, 8, 8]", "[8, 8, 16]"),
    ));
    assert!(wider.iter().all(|k| !distinct.contains(&k.2)));
    let inputs = day0_inputs(&plans[0], "synthetic").expect("inputs");
    assert_ne!(day0_key(&inputs, "fp2", "test"), keys[0].2);
    assert_ne!(day0_key(&inputs, "fp", "test2"), keys[0].2);
    let renamed_data = day0_inputs(&plans[0], "other").expect("inputs");
    assert_ne!(day0_key(&renamed_data, "fp", "test"), keys[0].2);
    assert_eq!(keys[0].2.len(), KEY_LEN);
    // 108 runs of 3 days: 324 trainings; with day 0 shared, 6 day-0 models and 2 days per
    // run.
    let t = trainings(&plans, "synthetic");
    assert_eq!((t.planned, t.day0_shared), (108 * 3, 6 + 108 * 2));
}

/// The key of each day of `plan`, day 0 first.
fn day_keys(plan: &RunPlan) -> Vec<String> {
    day_trainings(plan, "synthetic", "fp", "test")
        .expect("self-labelling")
        .into_iter()
        .map(|t| t.key)
        .collect()
}

fn protocol_of(plan: &RunPlan) -> (usize, &'static str) {
    match &plan.protocol {
        RunProtocol::SelfLabellingDays { ordering, arm, .. } => (*ordering, arm.kind().name()),
        other => panic!("{other:?}"),
    }
}

#[test]
fn later_days_share_exactly_when_they_add_the_same_sequences_with_the_same_labels() {
    let plans = plans(PROTOCOL, TCN);
    let user_seed = |p: &RunPlan| (format!("{:?}", p.fold), p.seed);
    for a in &plans {
        let (ka, (oa, arm_a)) = (day_keys(a), protocol_of(a));
        assert_eq!(ka.len(), 3);
        // Day 0 keeps the day-0 key.
        let inputs = day0_inputs(a, "synthetic").expect("inputs");
        assert_eq!(ka[0], day0_key(&inputs, "fp", "test"));
        for b in &plans {
            let (kb, (ob, arm_b)) = (day_keys(b), protocol_of(b));
            let same_base = user_seed(a) == user_seed(b);
            // Orderings 2i and 2i + 1 begin with group i (lexicographic permutations of 3).
            let day1 = same_base && arm_a == arm_b && oa / 2 == ob / 2;
            assert_eq!(ka[1] == kb[1], day1, "day 1: {oa} {arm_a} vs {ob} {arm_b}");
            let day2 = same_base && arm_a == arm_b && oa == ob;
            assert_eq!(ka[2] == kb[2], day2, "day 2: {oa} {arm_a} vs {ob} {arm_b}");
            // No key of one day is another day's.
            assert!(ka[0] != kb[1] && ka[1] != kb[2] && ka[0] != kb[2]);
        }
    }
    // 6 (user, seed) pairs: 6 day-0 models, 3 first groups × 3 arms on day 1, 6 orderings ×
    // 3 arms on day 2.
    let t = trainings(&plans, "synthetic");
    assert_eq!(t.distinct, 6 + 6 * 9 + 6 * 18);

    // The ground-truth arm's labels do not depend on δ or the threshold; the others' do.
    let other_delta = self::plans(&PROTOCOL.replace("delta: -5", "delta: -7"), TCN);
    for (a, b) in plans.iter().zip(&other_delta) {
        assert_eq!(protocol_of(a), protocol_of(b));
        let same = protocol_of(a).1 == "ground-truth";
        assert_eq!(
            day_keys(a)[1..] == day_keys(b)[1..],
            same,
            "{:?}",
            protocol_of(a)
        );
        assert_eq!(day_keys(a)[0], day_keys(b)[0]);
    }
    let thresholds = |th: &str| {
        self::plans(&format!("{PROTOCOL}    threshold: {th}\n"), TCN)
            .into_iter()
            .filter(|p| protocol_of(p).1 == "thresholded")
            .map(|p| day_keys(&p))
            .collect::<Vec<_>>()
    };
    let (th7, th8) = (thresholds("0.7"), thresholds("0.8"));
    assert!(
        th7.iter()
            .zip(&th8)
            .all(|(a, b)| a[0] == b[0] && a[1] != b[1])
    );

    // A fine-tune starts from the previous day's model: another training than a retrain's,
    // and another one for other fine-tune epochs or learning rate.
    let fine_tune = |extra: &str| {
        self::plans(&format!("{PROTOCOL}    update: fine-tune\n{extra}"), TCN)
            .iter()
            .map(day_keys)
            .collect::<Vec<_>>()
    };
    let (ft, ft_lr) = (fine_tune(""), fine_tune("    fine-tune-lr: 5.0e-4\n"));
    for ((r, f), g) in plans.iter().map(day_keys).zip(&ft).zip(&ft_lr) {
        assert_eq!(r[0], f[0], "day 0 is the same training");
        assert!(r[1] != f[1] && r[2] != f[2] && f[1] != g[1]);
    }
    // Other sequences per day add other sequences.
    let per_day = self::plans(
        &PROTOCOL.replace("sequences-per-day: 2", "sequences-per-day: 1"),
        TCN,
    );
    assert!(
        plans
            .iter()
            .zip(&per_day)
            .all(|(a, b)| day_keys(a)[1] != day_keys(b)[1])
    );
}
