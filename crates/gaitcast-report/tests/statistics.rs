//! The page's statistics use the user as the independent unit and test what was declared:
//! declared comparisons in their direction with Holm over the declared set, other pairs
//! two-sided and labelled exploratory, seeds and orderings averaged per user before any mean,
//! interval or test, and intervals that leave [0, 1] shown as computed and marked.
//!
//! Expected p-values are worked out by hand from the exact signed-rank distribution of five
//! untied ranks (2^5 = 32 equally likely sign patterns), not read from the code's output.

mod common;

use common::{USERS, scores, text_after};
use gaitcast_eval::Alternative;
use gaitcast_report::{
    DayRun, DeclaredComparison, ExperimentData, MetricScore, UserScore, render_experiment,
};

fn declare(model: &str, against: &str, alternative: Alternative) -> DeclaredComparison {
    DeclaredComparison {
        model: model.into(),
        against: against.into(),
        alternative,
        metric: "auroc".into(),
        offset: 0,
        claim: None,
    }
}

/// The opening tag (with its attributes) of the first element whose tag contains `needle`.
fn tag<'a>(html: &'a str, needle: &str) -> &'a str {
    let at = html
        .find(needle)
        .unwrap_or_else(|| panic!("{needle} not found"));
    let start = html[..at].rfind('<').expect("tag start");
    let end = at + html[at..].find('>').expect("tag end");
    &html[start..=end]
}

fn attr<'a>(tag: &'a str, name: &str) -> Option<&'a str> {
    let key = format!(" {name}=\"");
    let at = tag.find(&key)? + key.len();
    Some(&tag[at..at + tag[at..].find('"')?])
}

/// The text of the first element whose opening tag contains `needle`, after `from`.
fn text_after_in<'a>(html: &'a str, from: &str, needle: &str) -> &'a str {
    let at = html
        .find(from)
        .unwrap_or_else(|| panic!("{from} not found"));
    text_after(&html[at..], needle)
}

/// TCN better than RF on all five users (differences 0.01..0.05, ranks 1..5): W+ = 15;
/// Transformer better on four, worse on the user with rank 2: W+ = 13.
fn three_models() -> ExperimentData {
    let rf = [0.90, 0.90, 0.90, 0.90, 0.90];
    let mut user_auroc = scores("tcn", &[0.91, 0.92, 0.93, 0.94, 0.95], None);
    user_auroc.extend(scores("transformer", &[0.91, 0.88, 0.93, 0.94, 0.95], None));
    user_auroc.extend(scores("rf", &rf, None));
    ExperimentData {
        name: "declared".into(),
        user_auroc,
        comparisons: vec![
            declare("tcn", "rf", Alternative::Greater),
            declare("transformer", "rf", Alternative::Greater),
        ],
        ..Default::default()
    }
}

#[test]
fn declared_comparisons_are_holm_adjusted_and_other_pairs_are_exploratory() {
    let html = render_experiment(&three_models()).expect("renders");
    let tcn = tag(&html, "data-comparison=\"tcn greater rf\"");
    let tf = tag(&html, "data-comparison=\"transformer greater rf\"");
    // P(W+ >= 15) = 1/32; P(W+ >= 13) = 3/32 (negative sets {}, {1}, {2}).
    assert_eq!(attr(tcn, "data-p"), Some("0.03125"));
    assert_eq!(attr(tf, "data-p"), Some("0.09375"));
    // Holm over the two: 2 · 1/32 = 0.0625 for the smaller; max(0.0625, 1 · 3/32) for the other.
    assert_eq!(attr(tcn, "data-p-holm"), Some("0.0625"));
    assert_eq!(attr(tf, "data-p-holm"), Some("0.09375"));
    assert_eq!(attr(tcn, "data-n"), Some("5"));
    let declared = &html[html
        .find("data-table=\"declared\"")
        .expect("declared table")..];
    assert!(declared.contains("data-stat=\"p-holm\">0.0625<"));
    assert!(declared.contains("data-stat=\"statistic\">W+ = 13<"));
    assert!(declared.contains("data-stat=\"method\">exact<"));

    // TCN vs Transformer was not declared: two-sided, labelled exploratory, no Holm value.
    let row = tag(&html, "data-pair=\"tcn vs transformer\"");
    assert_eq!(attr(row, "data-role"), Some("exploratory"));
    assert_eq!(attr(row, "data-p-holm"), None);
    let exploratory = &html[html
        .find("data-table=\"exploratory\"")
        .expect("exploratory")..];
    assert!(exploratory.contains("<em>exploratory</em>"));
    // Differences tcn − transformer: 0, +0.04, 0, 0, 0 → one ranked difference, two-sided 1.0.
    assert_eq!(attr(row, "data-p-two"), Some("1"));
    assert_eq!(
        text_after_in(
            exploratory,
            "data-pair=\"tcn vs transformer\"",
            "data-stat=\"ranked\""
        ),
        "1"
    );
    // Declared pairs are not repeated as exploratory.
    assert!(!html.contains("data-pair=\"tcn vs rf\""));
    assert!(!html.contains("data-pair=\"rf vs tcn\""));
}

#[test]
fn the_declared_direction_is_tested_not_the_one_the_data_favour() {
    let mut data = three_models();
    data.comparisons = vec![
        declare("rf", "tcn", Alternative::Greater),
        declare("rf", "transformer", Alternative::Less),
    ];
    let html = render_experiment(&data).expect("renders");
    // RF greater than TCN with every user favouring the TCN: P(W+ >= 0) = 1.
    assert_eq!(
        attr(tag(&html, "data-comparison=\"rf greater tcn\""), "data-p"),
        Some("1")
    );
    // RF less than the Transformer: W+ (rf − transformer) = 2, P(W+ <= 2) = 3/32.
    let less = tag(&html, "data-comparison=\"rf less transformer\"");
    assert_eq!(attr(less, "data-p"), Some("0.09375"));
    // Holm: sorted (3/32, 1): 2 · 3/32 = 0.1875, then max(0.1875, 1) = 1.
    assert_eq!(attr(less, "data-p-holm"), Some("0.1875"));
}

#[test]
fn without_declarations_every_pair_is_exploratory_and_two_sided() {
    let mut data = three_models();
    data.comparisons.clear();
    data.comparisons_note = Some("The stored spec does not parse.".into());
    let html = render_experiment(&data).expect("renders");
    assert!(!html.contains("data-table=\"declared\""));
    assert!(html.contains("The stored spec does not parse."));
    let row = tag(&html, "data-pair=\"tcn vs rf\"");
    assert_eq!(attr(row, "data-role"), Some("exploratory"));
    // Two-sided: 2 · 1/32.
    assert_eq!(attr(row, "data-p-two"), Some("0.0625"));
    assert_eq!(html.matches("data-role=\"exploratory\"").count(), 3);
}

#[test]
fn a_declared_test_without_data_stays_in_the_holm_family_as_p_1() {
    let mut data = three_models();
    data.comparisons = vec![
        declare("tcn", "rf", Alternative::Greater),
        declare("tcn", "lstm", Alternative::Greater),
    ];
    let html = render_experiment(&data).expect("renders");
    let tcn = tag(&html, "data-comparison=\"tcn greater rf\"");
    assert_eq!(attr(tcn, "data-p"), Some("0.03125"));
    // Family of two: 2 · 1/32, although the second test could not be computed.
    assert_eq!(attr(tcn, "data-p-holm"), Some("0.0625"));
    let missing = tag(&html, "data-comparison=\"tcn greater lstm\"");
    assert_eq!(attr(missing, "data-n"), Some("0"));
    assert_eq!(attr(missing, "data-p-holm"), Some("1"));
    assert!(html.contains("counted as p = 1 in the Holm family"));
}

#[test]
fn other_metrics_come_from_metric_scores() {
    let mut data = three_models();
    // Accuracy at offset 0: the RF better on every user, the reverse of the AUROC.
    for (i, user) in USERS.iter().enumerate() {
        for (model, value) in [("tcn", 0.80 + 0.01 * i as f64), ("rf", 0.95)] {
            data.metric_scores.push(MetricScore {
                model: model.into(),
                user: (*user).into(),
                seed: None,
                metric: "accuracy".into(),
                offset: 0,
                value,
            });
        }
    }
    data.comparisons = vec![DeclaredComparison {
        metric: "accuracy".into(),
        ..declare("tcn", "rf", Alternative::Less)
    }];
    let html = render_experiment(&data).expect("renders");
    let row = tag(&html, "data-comparison=\"tcn less rf\"");
    assert_eq!(attr(row, "data-p"), Some("0.03125"));
    assert_eq!(attr(row, "data-n"), Some("5"));
}

#[test]
fn seeds_are_averaged_per_user_before_means_intervals_and_tests() {
    // Seed 0 favours the TCN on every user, seed 1 only on u1..u3; their per-user means favour
    // it on every user. Pooling the ten runs as if independent would claim n = 10.
    let mut user_auroc = scores("tcn", &[0.95, 0.95, 0.95, 0.95, 0.95], Some(0));
    user_auroc.extend(scores("tcn", &[0.93, 0.93, 0.93, 0.89, 0.89], Some(1)));
    user_auroc.extend(scores("rf", &[0.90, 0.91, 0.92, 0.895, 0.905], Some(0)));
    user_auroc.extend(scores("rf", &[0.90, 0.91, 0.92, 0.895, 0.905], Some(1)));
    let data = ExperimentData {
        name: "seeds".into(),
        user_auroc,
        comparisons: vec![declare("tcn", "rf", Alternative::Greater)],
        ..Default::default()
    };
    let html = render_experiment(&data).expect("renders");
    // u4: (0.95 + 0.89) / 2 = 0.92.
    assert_eq!(
        text_after_in(
            &html,
            "data-table=\"user-auroc\"",
            "data-user=\"u4\" data-model=\"tcn\""
        ),
        "0.920"
    );
    assert_eq!(
        text_after_in(
            &html,
            "data-table=\"user-auroc\"",
            "data-model=\"tcn\" data-stat=\"n\""
        ),
        "5"
    );
    // Mean and interval over the five user means.
    let user_means = [0.94, 0.94, 0.94, 0.92, 0.92];
    let ci = gaitcast_eval::logit_mean_ci(&user_means, 0.95).expect("ci");
    assert_eq!(
        text_after_in(
            &html,
            "data-table=\"user-auroc\"",
            "data-model=\"tcn\" data-stat=\"ci\""
        ),
        format!("[{:.3}, {:.3}]", ci.lower, ci.upper)
    );
    // The test pairs five users (differences 0.04, 0.03, 0.02, 0.025, 0.015: all positive).
    let row = tag(&html, "data-comparison=\"tcn greater rf\"");
    assert_eq!(attr(row, "data-n"), Some("5"));
    assert_eq!(attr(row, "data-p"), Some("0.03125"));
    // The seed spread: per seed, the TCN's mean over users, and their range.
    let spread = &html[html
        .find("data-table=\"seed-spread\"")
        .expect("seed spread")..];
    let tcn = &spread[spread.find("<tr data-model=\"tcn\"").expect("tcn row")..];
    let tcn = &tcn[..tcn.find("</tr>").expect("row end")];
    assert!(tcn.contains("data-seeds=\"2\""));
    assert!(tcn.contains("data-stat=\"seed-mean\">0.950<"), "{tcn}");
    // (0.93 · 3 + 0.89 · 2) / 5 = 0.914.
    assert!(tcn.contains("data-stat=\"seed-mean\">0.914<"), "{tcn}");
    assert!(
        tcn.contains("data-stat=\"seed-min\">0.914<")
            && tcn.contains("data-stat=\"seed-max\">0.950<")
    );

    // One seed per model: no spread table.
    let mut one = data.clone();
    one.user_auroc.retain(|s| s.seed == Some(0));
    assert!(
        !render_experiment(&one)
            .expect("renders")
            .contains("data-table=\"seed-spread\"")
    );
    // The same user and seed twice is refused.
    let mut twice = data;
    twice.user_auroc.push(UserScore {
        model: "tcn".into(),
        user: "u1".into(),
        auroc: 0.5,
        seed: Some(0),
    });
    assert!(render_experiment(&twice).is_err());
}

fn day(user: &str, ordering: i64, day: i64, auroc: f64) -> DayRun {
    DayRun {
        model: "tcn".into(),
        arm: "ground-truth".into(),
        day,
        user: user.into(),
        ordering: Some(ordering),
        seed: Some(0),
        auroc,
        n_classes: Some(3),
    }
}

#[test]
fn day_intervals_are_over_users_and_stay_inside_the_unit_interval() {
    // Day 0: u1 has one ordering (0.50), u2 three (0.50, 0.52, 0.54 → mean 0.52). Over users the
    // mean is 0.51 with n = 2; pooling the four runs would give 0.515 with n = 4.
    // Day 1: two users far apart (0.70, 0.98): a plain t-interval with 1 degree of freedom
    // (t = 12.706) would leave [0, 1]; the logit interval stays inside.
    let days = vec![
        day("u1", 0, 0, 0.50),
        day("u2", 0, 0, 0.50),
        day("u2", 1, 0, 0.52),
        day("u2", 2, 0, 0.54),
        day("u1", 0, 1, 0.70),
        day("u2", 0, 1, 0.98),
    ];
    let data = ExperimentData {
        name: "days".into(),
        days,
        ..Default::default()
    };
    let html = render_experiment(&data).expect("renders");
    let table = &html[html.find("data-table=\"days\"").expect("days table")..];
    let day0 = tag(table, "data-day=\"0\"");
    assert_eq!(attr(day0, "data-n"), Some("2"));
    assert_eq!(
        text_after_in(table, "data-day=\"0\"", "data-stat=\"mean\""),
        "0.510"
    );
    assert_eq!(
        text_after_in(table, "data-day=\"0\"", "data-stat=\"runs\""),
        "4"
    );
    // The interval over the two user means (0.50, 0.52), on the logit scale.
    let ci = gaitcast_eval::logit_mean_ci(&[0.50, 0.52], 0.95).expect("ci");
    assert_eq!(
        text_after_in(table, "data-day=\"0\"", "data-stat=\"ci\""),
        format!("[{:.3}, {:.3}]", ci.lower, ci.upper)
    );
    assert_eq!(attr(day0, "data-clipped"), None);
    let plain = gaitcast_eval::mean_ci(&[0.70, 0.98], 0.95).expect("t");
    assert!(
        plain.lower < 0.0 && plain.upper > 1.0,
        "the plain one leaves [0, 1]"
    );
    let day1 = tag(table, "data-day=\"1\"");
    assert_eq!(attr(day1, "data-clipped"), None);
    let ci = gaitcast_eval::logit_mean_ci(&[0.70, 0.98], 0.95).expect("ci");
    assert!(ci.lower > 0.0 && ci.upper < 1.0);
    assert_eq!(
        text_after_in(table, "data-day=\"1\"", "data-stat=\"ci\""),
        format!("[{:.3}, {:.3}]", ci.lower, ci.upper)
    );

    let svg = &html[html.find("<svg data-plot=\"days\"").expect("days plot")..];
    let svg = &svg[..svg.find("</svg>").expect("svg end")];
    // Every run is a dot; the error bars are one per day, none clipped.
    assert_eq!(svg.matches("data-role=\"run\"").count(), 6);
    assert_eq!(svg.matches("data-role=\"ci\"").count(), 2);
    assert_eq!(svg.matches("data-clipped=").count(), 0);
    assert!(svg.contains("mean over 2 user(s), 4 run(s)"));
}
