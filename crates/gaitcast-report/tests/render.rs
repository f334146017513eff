//! Renders hand-built experiments and checks the page's structure by string search and a tiny
//! tag scanner: which plots are there, with how many series of which kind, whether the tables
//! show the input, the Wilcoxon p-values, omitted sections, escaping and self-containment.

mod common;

use common::{USERS, scores, text_after};
use gaitcast_report::{
    ClassCount, ConfusionCell, CurveKind, CurvePoint, DayRun, DeclaredComparison, ExperimentData,
    FitFlag, IndexEntry, ReportError, RunInfo, Signal, SuitUserRow, Timeline, TrainPoint,
    UserScore, WindowProbs, render_experiment, render_index, write_report,
};

const TCN: [f64; 5] = [0.96, 0.97, 0.95, 0.98, 0.93];
const RF: [f64; 5] = [0.92, 0.90, 0.94, 0.93, 0.91];

fn curve(model: &str, kind: CurveKind, peak: f64) -> Vec<CurvePoint> {
    (-20..=20)
        .map(|offset| CurvePoint {
            model: model.to_owned(),
            offset,
            auroc: peak - 0.001 * f64::from(offset + 5).abs(),
            kind,
            ci_low: None,
            ci_high: None,
        })
        .collect()
}

fn confusion(model: &str, counts: [[u64; 3]; 3]) -> Vec<ConfusionCell> {
    let classes = ["SA", "LG", "SD"];
    let mut out = Vec::new();
    for (i, truth) in classes.iter().enumerate() {
        for (j, predicted) in classes.iter().enumerate() {
            out.push(ConfusionCell {
                model: model.to_owned(),
                truth: (*truth).to_owned(),
                predicted: (*predicted).to_owned(),
                count: counts[i][j],
            });
        }
    }
    out
}

fn timeline() -> Timeline {
    let n = 200;
    let t: Vec<f64> = (0..n).map(|i| f64::from(i) / 20.0).collect();
    let class = |i: usize| {
        if i < 80 {
            1
        } else if i < 140 {
            0
        } else {
            2
        }
    };
    Timeline {
        model: "tcn".into(),
        user: Some("u3".into()),
        sequence: Some("s1".into()),
        signals: vec![
            Signal {
                name: "left_thigh_angle".into(),
                unit: Some("deg".into()),
                values: t.iter().map(|s| 30.0 * (6.0 * s).sin()).collect(),
            },
            Signal {
                name: "right_thigh_angle".into(),
                unit: Some("deg".into()),
                values: t.iter().map(|s| 30.0 * (6.0 * s).cos()).collect(),
            },
        ],
        t,
        k: 100,
        input_window: 40,
        labels: (0..n as usize).map(|i| Some(class(i))).collect(),
        estimates: (0..n as usize)
            .map(|i| (i >= 40).then(|| class(i.saturating_sub(5))))
            .collect(),
        window_probs: Some(WindowProbs {
            offsets: (-20..=20).collect(),
            probs: (-20..=20)
                .map(|o: i32| {
                    let c = class((100 + o) as usize);
                    (0..3).map(|j| if j == c { 0.8 } else { 0.1 }).collect()
                })
                .collect(),
        }),
        step_probs: Vec::new(),
    }
}

/// Step accuracy of the suit pipeline per user (u5: no scored step).
const SUIT_ACC: [Option<f64>; 5] = [Some(0.78), Some(0.82), Some(0.6), Some(0.91), None];
/// Median switch latency per user (u5: no switch).
const SUIT_LAT: [Option<f64>; 5] = [Some(1.25), Some(-0.2), Some(0.85), Some(0.5), None];

/// The suit evaluation of the TCN on each user.
fn suit_rows() -> Vec<SuitUserRow> {
    USERS
        .iter()
        .enumerate()
        .map(|(i, user)| SuitUserRow {
            model: "tcn".into(),
            user: (*user).to_owned(),
            steps: 100 + i as u64 * 10,
            scored: if SUIT_ACC[i].is_some() {
                95 + i as u64
            } else {
                0
            },
            accuracy: SUIT_ACC[i],
            switches: if SUIT_LAT[i].is_some() {
                10 + i as u64
            } else {
                0
            },
            missed: if SUIT_LAT[i].is_some() { i as u64 } else { 0 },
            latency_median_s: SUIT_LAT[i],
            latency_mean_s: SUIT_LAT[i].map(|l| l + 0.1),
            n_models: 1,
            eval_id: Some("e0123456789abcdef".into()),
            // Step level for the first four users: steady 80 + i steps, 70 + i correct;
            // transition 12 steps, 6 + i correct; 4 switches, i before.
            steady: if i < 4 { 80 + i as u64 } else { 0 },
            steady_correct: if i < 4 { 70 + i as u64 } else { 0 },
            transition_steps: if i < 4 { 12 } else { 0 },
            transition_correct: if i < 4 { 6 + i as u64 } else { 0 },
            with_first_step: if i < 4 { 4 } else { 0 },
            before: if i < 4 { i as u64 } else { 0 },
            lag_median_steps: (i < 4).then_some(i as f64 - 1.0),
            lag_median_s: (i < 4).then_some(0.3 * i as f64 - 0.3),
        })
        .collect()
}

fn run(run_id: &str, model: &str, fold: usize, status: &str) -> RunInfo {
    RunInfo {
        run_id: run_id.into(),
        model: model.into(),
        arch: model.into(),
        fold: Some(fold.to_string()),
        user: Some(USERS[fold].into()),
        seed: Some(0),
        status: status.into(),
        error: (status == "failed").then(|| "out of memory".to_owned()),
        wall_s: Some(12.5),
        ..Default::default()
    }
}

/// Two models × five users, every section filled.
fn full() -> ExperimentData {
    let mut runs = Vec::new();
    for (fold, _) in USERS.iter().enumerate() {
        runs.push(run(&format!("tcn-{fold}"), "tcn", fold, "done"));
        runs.push(run(&format!("rf-{fold}"), "rf", fold, "done"));
    }
    let mut offset_curves = curve("tcn", CurveKind::Model, 0.97);
    offset_curves.extend(curve("tcn", CurveKind::Repeat, 0.95));
    offset_curves.extend(curve("rf", CurveKind::Repeat, 0.92));
    let mut confusion_cells = confusion("tcn", [[90, 8, 2], [3, 95, 2], [1, 9, 90]]);
    confusion_cells.extend(confusion("rf", [[80, 15, 5], [4, 90, 6], [2, 18, 80]]));
    let mut user_auroc = scores("tcn", &TCN, None);
    user_auroc.extend(scores("rf", &RF, None));
    // Five new users × two orderings per arm and day.
    let days = ["ground-truth", "self-label", "thresholded"]
        .iter()
        .enumerate()
        .flat_map(|(a, arm)| {
            (0..3).flat_map(move |day| {
                USERS.iter().enumerate().flat_map(move |(u, user)| {
                    (0..2).map(move |ordering| DayRun {
                        model: "tcn".into(),
                        arm: (*arm).to_owned(),
                        day,
                        user: (*user).to_owned(),
                        ordering: Some(ordering),
                        seed: Some(0),
                        auroc: 0.90
                            + 0.01 * day as f64
                            + 0.002 * a as f64
                            + 0.004 * u as f64
                            + 0.0013 * ordering as f64,
                        // The first ordering's test sequences hold two classes.
                        n_classes: Some(2 + ordering),
                    })
                })
            })
        })
        .collect();
    let train_curves = ["tcn-0", "tcn-1"]
        .iter()
        .flat_map(|run_id| {
            (1..=10).map(move |epoch| TrainPoint {
                model: "tcn".into(),
                run_id: (*run_id).to_owned(),
                epoch,
                train_loss: 1.0 / f64::from(epoch),
                val_loss: Some(1.2 / f64::from(epoch)),
            })
        })
        .collect();
    ExperimentData {
        name: "paper-current-time".into(),
        description: Some("TCN against RF".into()),
        spec_yaml: "name: paper-current-time\nmodels:\n  tcn: {arch: tcn}\n".into(),
        code_version: "v0.1.0-7-gabcdef0".into(),
        dataset: "data/hugadb-v1".into(),
        dataset_fingerprint: "sha256:0123456789abcdef".into(),
        generated_at: Some("2025-01-01T00:00:00Z".into()),
        runs,
        user_auroc,
        offset_curves,
        rate_hz: 20.0,
        delta: Some(-5),
        confusion: confusion_cells,
        timeline: Some(timeline()),
        days,
        train_curves,
        suit: suit_rows(),
        comparisons: vec![DeclaredComparison {
            model: "tcn".into(),
            against: "rf".into(),
            alternative: gaitcast_eval::Alternative::Greater,
            metric: "auroc".into(),
            offset: 0,
            claim: None,
        }],
        ..Default::default()
    }
}

/// A tag found by [`tags`]: its name and attributes.
#[derive(Debug)]
struct Tag {
    name: String,
    attrs: Vec<(String, String)>,
}

impl Tag {
    fn attr(&self, name: &str) -> Option<&str> {
        self.attrs
            .iter()
            .find(|(k, _)| k == name)
            .map(|(_, v)| v.as_str())
    }
}

/// Every opening tag in `html`, in order (a tiny scanner: enough for this crate's output, whose
/// attribute values are always double-quoted and escaped).
fn tags(html: &str) -> Vec<Tag> {
    let mut out = Vec::new();
    let mut rest = html;
    while let Some(start) = rest.find('<') {
        rest = &rest[start + 1..];
        if rest.starts_with('/') || rest.starts_with('!') {
            continue;
        }
        let end = rest.find('>').expect("unterminated tag");
        let inner = rest[..end].trim_end_matches('/');
        let name_end = inner
            .find(|c: char| c.is_whitespace())
            .unwrap_or(inner.len());
        let name = inner[..name_end].to_owned();
        let mut attrs = Vec::new();
        let mut a = &inner[name_end..];
        while let Some(eq) = a.find("=\"") {
            let key = a[..eq].trim().to_owned();
            let after = &a[eq + 2..];
            let close = after.find('"').expect("unterminated attribute");
            attrs.push((key, after[..close].to_owned()));
            a = &after[close + 1..];
        }
        out.push(Tag { name, attrs });
        rest = &rest[end..];
    }
    out
}

/// The markup of the `<svg data-plot="{plot}">` element, if present.
fn plot<'a>(html: &'a str, name: &str) -> Option<&'a str> {
    let start = html.find(&format!("<svg data-plot=\"{name}\""))?;
    let end = html[start..].find("</svg>")? + start;
    Some(&html[start..end])
}

/// `(data-series, data-kind)` of every `<path>` with a `data-kind` in `svg`.
fn series(svg: &str) -> Vec<(String, String)> {
    tags(svg)
        .into_iter()
        .filter(|t| t.name == "path")
        .filter_map(|t| {
            Some((
                t.attr("data-series")?.to_owned(),
                t.attr("data-kind")?.to_owned(),
            ))
        })
        .collect()
}

fn count(haystack: &str, needle: &str) -> usize {
    haystack.matches(needle).count()
}

#[test]
fn every_plot_is_present_with_its_series() {
    let html = render_experiment(&full()).expect("renders");

    let offsets = plot(&html, "auroc-offset").expect("offset plot");
    let s = series(offsets);
    assert_eq!(s.iter().filter(|(_, k)| k == "model").count(), 1, "{s:?}");
    assert_eq!(s.iter().filter(|(_, k)| k == "repeat").count(), 2, "{s:?}");
    assert!(s.contains(&("tcn".into(), "model".into())));
    assert!(s.contains(&("rf".into(), "repeat".into())));
    // The repeat baselines are dashed, the model curve solid.
    for t in tags(offsets).iter().filter(|t| t.name == "path") {
        match t.attr("data-kind") {
            Some("repeat") => assert!(t.attr("stroke-dasharray").is_some()),
            Some("model") => assert!(t.attr("stroke-dasharray").is_none()),
            _ => {}
        }
    }
    let delta: Vec<_> = tags(offsets)
        .into_iter()
        .filter(|t| t.attr("data-role") == Some("delta"))
        .collect();
    assert_eq!(delta.len(), 1);
    assert_eq!(delta[0].attr("data-offset"), Some("-5"));
    assert!(delta[0].attr("stroke-dasharray").is_some(), "δ is dotted");
    assert!(offsets.contains("offset from k (samples)"));
    assert!(offsets.contains("offset from k (s, at 20 Hz)"));
    assert!(offsets.contains("\u{3b4} = \u{2212}5 (\u{2212}0.25 s)"));

    let timeline = plot(&html, "timeline").expect("timeline");
    let s = series(timeline);
    assert_eq!(s.iter().filter(|(_, k)| k == "signal").count(), 2, "{s:?}");
    assert_eq!(s.iter().filter(|(_, k)| k == "truth").count(), 1);
    assert_eq!(s.iter().filter(|(_, k)| k == "estimate").count(), 1);
    assert_eq!(count(timeline, "data-role=\"input-window\""), 1);
    assert!(timeline.contains("data-start=\"61\" data-end=\"100\""));
    assert_eq!(count(timeline, "data-heat=\"window\""), 1);
    assert_eq!(count(timeline, "data-role=\"target-window\""), 1);
    assert!(timeline.contains("time (s)") && timeline.contains("signal (deg)"));

    let days = plot(&html, "days").expect("days plot");
    let s = series(days);
    assert_eq!(s.len(), 3, "{s:?}");
    assert!(s.iter().all(|(_, k)| k == "arm"));
    assert_eq!(
        count(days, "data-role=\"ci\""),
        9,
        "an error bar per arm and day"
    );

    let train = plot(&html, "train-curves").expect("training curves");
    let s = series(train);
    assert_eq!(s.iter().filter(|(_, k)| k == "train").count(), 1);
    assert_eq!(s.iter().filter(|(_, k)| k == "val").count(), 1);
    assert_eq!(s.iter().filter(|(_, k)| k == "train-run").count(), 2);
    assert!(train.contains(">epoch<"));

    let suit = plot(&html, "suit").expect("suit plot");
    let s = series(suit);
    assert_eq!(
        s,
        [
            ("tcn".to_owned(), "accuracy-mean".to_owned()),
            ("tcn".to_owned(), "latency-mean".to_owned())
        ]
    );
    let dots = |kind: &str| {
        tags(suit)
            .into_iter()
            .filter(|t| t.name == "circle" && t.attr("data-kind") == Some(kind))
            .count()
    };
    assert_eq!(
        dots("accuracy"),
        4,
        "no dot for the user without an accuracy"
    );
    assert_eq!(dots("latency"), 4);
    assert_eq!(count(suit, "data-role=\"zero\""), 1);
    assert!(suit.contains(">held-out user<") && suit.contains(">step accuracy<"));

    assert_eq!(count(&html, "<svg "), 5);
    for section in [
        "users",
        "confusion",
        "offsets",
        "timeline",
        "suit",
        "days",
        "training",
        "runs",
        "reproduce",
    ] {
        assert!(
            html.contains(&format!("data-section=\"{section}\"")),
            "{section}"
        );
    }
}

#[test]
fn user_table_shows_the_input_and_the_summary() {
    let html = render_experiment(&full()).expect("renders");
    for (model, values) in [("tcn", TCN), ("rf", RF)] {
        for (user, v) in USERS.iter().zip(values) {
            let cell = tags(&html).into_iter().find(|t| {
                t.name == "td"
                    && t.attr("data-user") == Some(user)
                    && t.attr("data-model") == Some(model)
            });
            assert!(cell.is_some(), "{model} {user}");
            let needle = format!("data-user=\"{user}\" data-model=\"{model}\"");
            let at = html.find(&needle).expect("cell");
            let text = &html[at..];
            let text = &text[text.find('>').expect("tag end") + 1..];
            let text = &text[..text.find('<').expect("cell end")];
            assert_eq!(text, format!("{v:.3}"), "{model} {user}");
        }
    }
    // Mean and 95 % interval of the TCN, from gaitcast_eval::mean_ci.
    let ci = gaitcast_eval::logit_mean_ci(&TCN, 0.95).expect("ci");
    assert!(html.contains(&format!(
        "data-model=\"tcn\" data-stat=\"mean\">{:.3}<",
        ci.mean
    )));
    assert!(html.contains(&format!(
        "data-model=\"tcn\" data-stat=\"ci\">[{:.3}, {:.3}]<",
        ci.lower, ci.upper
    )));
}

#[test]
fn step_level_table_shows_each_users_shares_and_their_mean_over_users() {
    let html = render_experiment(&full()).expect("renders");
    let at = html
        .find("data-table=\"suit-steps\"")
        .expect("a step-level table");
    let table = &html[at..at + html[at..].find("</table>").expect("table end")];
    let rows = suit_rows();
    let with: Vec<&SuitUserRow> = rows.iter().filter(|r| r.steady > 0).collect();
    assert_eq!(
        count(table, "<tr data-model=\"tcn\" data-user="),
        with.len()
    );
    for r in &with {
        let at = table
            .find(&format!("data-user=\"{}\"", r.user))
            .expect("a row per user with step kinds");
        let row = &table[at..at + table[at..].find("</tr>").expect("row end")];
        let stat = |name: &str| text_after(row, &format!("data-stat=\"{name}\""));
        let share = |k: u64, n: u64| format!("{:.3}", k as f64 / n as f64);
        assert_eq!(stat("steady-accuracy"), share(r.steady_correct, r.steady));
        assert_eq!(
            stat("transition-accuracy"),
            share(r.transition_correct, r.transition_steps)
        );
        assert_eq!(stat("before"), share(r.before, r.with_first_step));
    }
    // The means over users are logit intervals of each user's share.
    let steady: Vec<f64> = with
        .iter()
        .map(|r| r.steady_correct as f64 / r.steady as f64)
        .collect();
    let ci = gaitcast_eval::logit_mean_ci(&steady, 0.95).expect("ci");
    let foot = &table[table.find("<tfoot>").expect("foot")..];
    assert_eq!(
        text_after(foot, "data-stat=\"steady-accuracy\""),
        format!("{:.3}", ci.mean)
    );
    assert_eq!(
        text_after(foot, "data-stat=\"steady-accuracy-ci\""),
        format!("[{:.3}, {:.3}]", ci.lower, ci.upper)
    );
    // Without step kinds (every row zero) the table is left out, the suit table stays.
    let mut old = full();
    for r in &mut old.suit {
        r.steady = 0;
        r.transition_steps = 0;
    }
    let html = render_experiment(&old).expect("renders");
    assert!(!html.contains("data-table=\"suit-steps\""));
    assert!(html.contains("data-table=\"suit\""));
}

#[test]
fn suit_table_shows_the_input_and_the_mean_over_users() {
    let html = render_experiment(&full()).expect("renders");
    assert_eq!(count(&html, "data-table=\"suit\""), 1);
    assert!(html.contains("href=\"#suit\""), "in the contents");
    assert!(html.contains("e0123456789abcdef"), "names the evaluation");
    let rows = suit_rows();
    for r in &rows {
        let at = html
            .find(&format!("<tr data-model=\"tcn\" data-user=\"{}\">", r.user))
            .expect("a row per user");
        let row = &html[at..at + html[at..].find("</tr>").expect("row end")];
        let stat = |name: &str| text_after(row, &format!("data-stat=\"{name}\""));
        let secs = |v: Option<f64>| {
            v.map_or("\u{2014}".to_owned(), |v| {
                format!("{v:.2}").replace('-', "\u{2212}")
            })
        };
        assert_eq!(
            stat("accuracy"),
            r.accuracy
                .map_or("\u{2014}".to_owned(), |a| format!("{a:.3}")),
            "{}",
            r.user
        );
        assert_eq!(stat("steps"), r.steps.to_string());
        assert_eq!(stat("scored"), r.scored.to_string());
        assert_eq!(stat("switches"), r.switches.to_string());
        assert_eq!(stat("missed"), r.missed.to_string());
        assert_eq!(stat("latency-median"), secs(r.latency_median_s));
        assert_eq!(stat("latency-mean"), secs(r.latency_mean_s));
    }
    // Mean and 95 % interval over the users with an accuracy, from gaitcast_eval::mean_ci.
    let acc: Vec<f64> = SUIT_ACC.iter().flatten().copied().collect();
    let ci = gaitcast_eval::logit_mean_ci(&acc, 0.95).expect("ci");
    let at = html
        .find("data-row=\"mean\" data-model=\"tcn\"")
        .expect("mean row");
    let foot = &html[at..at + html[at..].find("</tfoot>").expect("foot end")];
    assert_eq!(
        text_after(foot, "data-stat=\"accuracy\""),
        format!("{:.3}", ci.mean)
    );
    assert_eq!(
        text_after(foot, "data-stat=\"accuracy-ci\""),
        format!("[{:.3}, {:.3}]", ci.lower, ci.upper)
    );
    let lat: Vec<f64> = SUIT_LAT.iter().flatten().copied().collect();
    assert_eq!(
        text_after(foot, "data-stat=\"latency-median\""),
        format!("{:.2}", lat.iter().sum::<f64>() / lat.len() as f64)
    );
    // Counts: mean over all five users, then totals.
    let steps: u64 = rows.iter().map(|r| r.steps).sum();
    assert_eq!(
        text_after(foot, "data-stat=\"steps\""),
        format!("{:.1}", steps as f64 / 5.0)
    );
    let total = &foot[foot.find("data-row=\"total\"").expect("total row")..];
    assert_eq!(text_after(total, "data-stat=\"steps\""), steps.to_string());
    let correct: f64 = rows
        .iter()
        .filter_map(|r| Some(r.accuracy? * r.scored as f64))
        .sum();
    let scored: u64 = rows.iter().map(|r| r.scored).sum();
    assert_eq!(
        text_after(total, "data-stat=\"pooled-accuracy\""),
        format!("{:.3}", correct / scored as f64)
    );
    // One model per row: no column for pooled seeds.
    assert!(!html.contains("data-stat=\"models\""));

    // Two rows of one model and user are refused; without rows the section is absent.
    let mut data = full();
    data.suit.push(suit_rows()[0].clone());
    assert!(matches!(
        render_experiment(&data),
        Err(ReportError::InvalidInput { .. })
    ));
    let mut data = full();
    data.suit.clear();
    let html = render_experiment(&data).expect("renders");
    assert!(!html.contains("data-section=\"suit\""));
    assert!(!html.contains("href=\"#suit\""));
    assert!(plot(&html, "suit").is_none());
}

#[test]
fn declared_comparison_of_five_users_favouring_one_model() {
    let html = render_experiment(&full()).expect("renders");
    let row = tags(&html)
        .into_iter()
        .find(|t| t.name == "tr" && t.attr("data-comparison").is_some())
        .expect("a declared comparison row");
    assert_eq!(row.attr("data-comparison"), Some("tcn greater rf"));
    assert_eq!(row.attr("data-n"), Some("5"));
    // Five users all favouring the TCN: W+ = 15, exact p = 1/2^5; a family of one: Holm = p.
    assert_eq!(row.attr("data-p"), Some("0.03125"));
    assert_eq!(row.attr("data-p-holm"), Some("0.03125"));
    assert!(html.contains("data-stat=\"p\">0.0312<"));
    assert!(html.contains("data-stat=\"statistic\">W+ = 15<"));
    assert!(html.contains("data-stat=\"method\">exact<"));
    // The only pair is declared, so nothing is exploratory.
    assert!(!html.contains("data-table=\"exploratory\""));
}

#[test]
fn confusion_matrices_show_counts_and_row_fractions() {
    let html = render_experiment(&full()).expect("renders");
    assert_eq!(count(&html, "data-table=\"confusion\""), 2);
    let cells: Vec<_> = tags(&html)
        .into_iter()
        .filter(|t| t.name == "td" && t.attr("data-truth").is_some())
        .collect();
    assert_eq!(cells.len(), 18);
    let sa_lg_rf = cells
        .iter()
        .filter(|t| t.attr("data-truth") == Some("SA") && t.attr("data-predicted") == Some("LG"))
        .map(|t| (t.attr("data-count"), t.attr("data-frac")))
        .collect::<Vec<_>>();
    assert_eq!(
        sa_lg_rf,
        [(Some("8"), Some("0.080")), (Some("15"), Some("0.150"))]
    );
    // Shaded by the fraction.
    assert!(cells.iter().all(|t| {
        t.attr("style")
            .is_some_and(|s| s.starts_with("background-color: rgb("))
    }));
}

#[test]
fn empty_sections_are_omitted() {
    let data = ExperimentData {
        name: "only-scores".into(),
        user_auroc: scores("tcn", &TCN, None),
        ..Default::default()
    };
    let html = render_experiment(&data).expect("renders");
    assert!(html.contains("data-section=\"users\""));
    assert!(html.contains("data-section=\"reproduce\""));
    for section in [
        "confusion",
        "offsets",
        "timeline",
        "suit",
        "days",
        "training",
        "runs",
    ] {
        assert!(
            !html.contains(&format!("data-section=\"{section}\"")),
            "{section}"
        );
        assert!(
            !html.contains(&format!("href=\"#{section}\"")),
            "{section} in the contents"
        );
    }
    assert!(!html.contains("<svg"));
    // One model: no pairwise test.
    assert!(!html.contains("data-table=\"wilcoxon\""));

    let empty = render_experiment(&ExperimentData {
        name: "nothing".into(),
        ..Default::default()
    })
    .expect("renders");
    assert!(!empty.contains("data-section=\"users\""));
    assert!(empty.contains("(not recorded)"));
}

#[test]
fn user_strings_are_escaped() {
    let mut data = full();
    for s in &mut data.user_auroc {
        if s.model == "rf" {
            s.model = "<script>".into();
        }
    }
    for c in &mut data.offset_curves {
        if c.model == "rf" {
            c.model = "<script>".into();
        }
    }
    for c in &mut data.confusion {
        if c.model == "rf" {
            c.model = "<script>".into();
        }
    }
    data.runs[1].model = "<script>".into();
    data.runs[1].error = Some("a \"quoted\" & <b>bold</b> error".into());
    data.spec_yaml = "name: </pre><script>alert(1)</script>".into();
    data.name = "x\" onload=\"alert(1)".into();
    let html = render_experiment(&data).expect("renders");
    assert!(!html.contains("<script"), "an unescaped script tag");
    assert!(!html.contains("<b>bold"));
    assert!(!html.contains("\" onload=\""));
    assert!(html.contains("&lt;script&gt;"));
    // The escaped name still labels the plot's series.
    let offsets = plot(&html, "auroc-offset").expect("offset plot");
    assert!(offsets.contains("data-series=\"&lt;script&gt;\""));
}

#[test]
fn pages_are_self_contained() {
    let html = render_experiment(&full()).expect("renders");
    assert!(html.starts_with("<!DOCTYPE html>"));
    for needle in [
        "http://", "https://", "<script", "<link", "<img", "@import", "url(",
    ] {
        assert!(!html.contains(needle), "{needle}");
    }
    assert!(html.contains("<style>"));
    assert!(html.contains("@media print"));
    // What a reader needs to reproduce the page.
    assert!(html.contains("v0.1.0-7-gabcdef0"));
    assert!(html.contains("sha256:0123456789abcdef"));
    assert!(html.contains("data-run=\"tcn-0\""));
    assert!(html.contains("name: paper-current-time"));
    assert!(html.contains("12.5 s"));
    // Deterministic.
    assert_eq!(html, render_experiment(&full()).expect("renders"));
}

#[test]
fn failed_runs_are_listed_with_their_error() {
    let mut data = full();
    data.runs[3] = run("rf-1", "rf", 1, "failed");
    let html = render_experiment(&data).expect("renders");
    assert!(html.contains("data-table=\"failed-runs\""));
    assert!(html.contains("out of memory"));
    assert!(html.contains("1 failed"));
}

#[test]
fn inconsistent_input_is_refused() {
    let mut data = full();
    data.user_auroc.push(UserScore {
        model: "tcn".into(),
        user: "u1".into(),
        auroc: 0.5,
        seed: None,
    });
    assert!(matches!(
        render_experiment(&data),
        Err(ReportError::InvalidInput { .. })
    ));

    let mut data = full();
    if let Some(tl) = &mut data.timeline {
        tl.signals[0].values.pop();
    }
    let err = render_experiment(&data).expect_err("short signal");
    assert!(err.to_string().contains("left_thigh_angle"), "{err}");

    let mut data = full();
    if let Some(tl) = &mut data.timeline {
        tl.k = 10_000;
    }
    assert!(render_experiment(&data).is_err());

    let mut data = full();
    data.rate_hz = 0.0;
    assert!(render_experiment(&data).is_err());
}

#[test]
fn serde_round_trip_renders_the_same_page() {
    let data = full();
    let json = serde_json::to_string(&data).expect("serialises");
    let back: ExperimentData = serde_json::from_str(&json).expect("deserialises");
    // serde_json may round a float's last bit, so compare what is shown, not the structs.
    let (a, b) = (
        render_experiment(&data).expect("renders"),
        render_experiment(&back).expect("renders"),
    );
    if a != b {
        let at = a
            .bytes()
            .zip(b.bytes())
            .position(|(x, y)| x != y)
            .unwrap_or(0);
        panic!(
            "the page differs after a JSON round trip: {:?} vs {:?}",
            &a[at.saturating_sub(200)..at + 60],
            &b[at.saturating_sub(200)..at + 60]
        );
    }
    // Missing lists and options default.
    let minimal: ExperimentData = serde_json::from_str(
        r#"{"name": "m", "user_auroc": [{"model": "a", "user": "u", "auroc": 0.9}]}"#,
    )
    .expect("minimal");
    assert_eq!(minimal.classes, ["SA", "LG", "SD"]);
    render_experiment(&minimal).expect("renders");
}

#[test]
fn index_links_every_experiment() {
    let entries = [
        IndexEntry {
            name: "paper-current-time".into(),
            href: "paper-current-time/index.html".into(),
            models: vec!["tcn".into(), "rf".into()],
            n_runs: 10,
            headline: Some("tcn 0.962 · rf 0.925".into()),
            ..Default::default()
        },
        IndexEntry {
            name: "<b>odd</b>".into(),
            href: "odd/index.html".into(),
            synthetic: true,
            ..Default::default()
        },
    ];
    let html = render_index(&entries).expect("renders");
    assert_eq!(count(&html, "<tr data-experiment="), 2);
    let links: Vec<_> = tags(&html)
        .into_iter()
        .filter(|t| t.name == "a")
        .filter_map(|t| t.attr("href").map(str::to_owned))
        .collect();
    // minijinja escapes `/` in attributes; a browser reads `&#x2f;` as `/`.
    assert_eq!(
        links,
        ["paper-current-time&#x2f;index.html", "odd&#x2f;index.html"]
    );
    assert!(!html.contains("<b>odd"));
    assert!(!html.contains("http"));

    let empty = render_index(&[]).expect("renders");
    assert!(empty.contains("data-empty=\"index\""));

    let remote = IndexEntry {
        name: "x".into(),
        href: "https://example.org/report.html".into(),
        ..Default::default()
    };
    assert!(matches!(
        render_index(&[remote]),
        Err(ReportError::InvalidInput { .. })
    ));
}

#[test]
fn write_report_replaces_index_html_atomically() {
    let dir = std::env::temp_dir().join(format!("gaitcast-report-test-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let nested = dir.join("a/b");
    let path = write_report(&nested, "<p>one</p>").expect("writes");
    assert_eq!(path, nested.join("index.html"));
    assert_eq!(std::fs::read_to_string(&path).expect("reads"), "<p>one</p>");
    write_report(&nested, "<p>two</p>").expect("rewrites");
    assert_eq!(std::fs::read_to_string(&path).expect("reads"), "<p>two</p>");
    let leftovers: Vec<_> = std::fs::read_dir(&nested)
        .expect("lists")
        .flatten()
        .map(|e| e.file_name())
        .collect();
    assert_eq!(
        leftovers,
        ["index.html"],
        "no temporary file is left behind"
    );
    std::fs::remove_dir_all(&dir).expect("cleans up");
}

#[test]
fn per_step_heat_map_and_tied_models() {
    let mut data = full();
    if let Some(tl) = &mut data.timeline {
        tl.window_probs = None;
        tl.step_probs = (0..tl.t.len())
            .map(|i| {
                if i < 40 {
                    Vec::new()
                } else {
                    vec![0.2, 0.7, 0.1]
                }
            })
            .collect();
    }
    // Two models with equal scores on every user: the test is undefined and says why.
    data.user_auroc = scores("tcn", &TCN, None);
    data.user_auroc.extend(scores("rf", &TCN, None));
    let html = render_experiment(&data).expect("renders");
    let timeline = plot(&html, "timeline").expect("timeline");
    assert_eq!(count(timeline, "data-heat=\"steps\""), 1);
    assert_eq!(count(timeline, "data-heat=\"window\""), 0);
    assert_eq!(count(timeline, "data-role=\"target-window\""), 0);
    assert!(html.contains("data-stat=\"p\">\u{2014}<"));
    assert!(
        html.contains("counted as p = 1"),
        "the failed declared test stays in the family"
    );
    assert!(html.contains("zero"), "the note names the zero differences");
}

#[test]
fn not_learned_models_class_counts_and_external_users_are_shown() {
    let clean = render_experiment(&ExperimentData {
        name: "clean".into(),
        user_auroc: scores("tcn", &TCN, None),
        ..Default::default()
    })
    .expect("renders");
    assert!(!clean.contains("data-role=\"not-learned\""));
    assert!(!clean.contains("data-role=\"class-counts\""));
    assert!(!clean.contains("data-table=\"external\""));

    let data = ExperimentData {
        name: "flagged".into(),
        user_auroc: scores("tcn", &TCN, None),
        not_learned: vec![FitFlag {
            model: "tcn".into(),
            fold: Some("loso-u3".into()),
            seed: Some(1),
            day: 0,
            reasons: "training loss 1.038 is not below 0.9 × the constant predictor's 1.041".into(),
        }],
        partial_classes: vec![
            ClassCount {
                model: "tcn".into(),
                user: "u2".into(),
                seed: Some(0),
                n_classes: 2,
                auroc: Some(0.97),
            },
            ClassCount {
                model: "tcn".into(),
                user: "u9".into(),
                seed: None,
                n_classes: 1,
                auroc: None,
            },
        ],
        // Two external users, u1 with two seeds (averaged first: 0.8), u2 0.9.
        external_auroc: [("u1", 0, 0.7), ("u1", 1, 0.9), ("u2", 0, 0.9)]
            .iter()
            .map(|&(user, seed, auroc)| UserScore {
                model: "tcn".into(),
                user: user.into(),
                auroc,
                seed: Some(seed),
            })
            .collect(),
        external_dataset: Some("other-lab".into()),
        ..Default::default()
    };
    let html = render_experiment(&data).expect("renders");
    // The block from its marker to its end tag.
    let block = |needle: &str, end: &str| -> String {
        let at = html
            .find(needle)
            .unwrap_or_else(|| panic!("{needle} not found"));
        let rest = &html[at..];
        rest[..rest.find(end).expect("end tag")].to_string()
    };
    let warn = block("data-role=\"not-learned\"", "</div>");
    assert!(warn.contains("1 trained model(s) did not learn"), "{warn}");
    assert!(
        warn.contains("tcn loso-u3, seed 1: training loss 1.038"),
        "{warn}"
    );
    let notes = block("data-role=\"class-counts\"", "</div>");
    assert!(
        notes.contains("tcn u2, seed 0: 0.970 averages 2 of 3 classes"),
        "{notes}"
    );
    assert!(
        notes.contains("tcn u9: no AUROC (the scored steps hold 1 class)"),
        "{notes}"
    );
    let ext = block("data-table=\"external\"", "</table>");
    assert!(html.contains("External validation on other-lab"));
    assert!(ext.contains("<td data-stat=\"n\">2</td>"), "{ext}");
    assert!(ext.contains("<td data-stat=\"mean\">0.850</td>"), "{ext}");
}

#[test]
fn day_rows_count_the_runs_over_fewer_than_three_classes() {
    let html = render_experiment(&full()).expect("renders");
    let table = &html[html.find("data-table=\"days\"").expect("days table")..];
    let table = &table[..table.find("</table>").expect("end")];
    // Every arm and day: 5 users × 2 orderings, the first ordering over two classes.
    let rows = table.matches("<tr data-arm=").count();
    assert!(rows > 0);
    assert_eq!(
        table.matches("<td data-stat=\"partial\">5</td>").count(),
        rows,
        "{table}"
    );
}

/// Replaces what changes without the page changing: the code version and the time the data was
/// read (the input's), and the crate's version in the footer.
fn redacted(html: &str, data: &ExperimentData) -> String {
    let mut html = html.replace(&data.code_version, "[code-version]");
    if let Some(at) = &data.generated_at {
        html = html.replace(at, "[generated-at]");
    }
    html.replace(
        &format!("gaitcast-report {}", env!("CARGO_PKG_VERSION")),
        "gaitcast-report [version]",
    )
}

/// The whole page for the fixed input, byte for byte: a change of layout, a plot's geometry or
/// a number's format shows as a snapshot diff (`cargo insta review`, or `INSTA_UPDATE=always`).
#[test]
fn experiment_page_snapshot() {
    let data = full();
    let html = render_experiment(&data).expect("renders");
    insta::assert_snapshot!("experiment_page", redacted(&html, &data));
}

#[test]
fn index_page_snapshot() {
    let entries = [
        IndexEntry {
            name: "paper-current-time".into(),
            href: "paper-current-time/index.html".into(),
            models: vec!["tcn".into(), "rf".into()],
            n_runs: 10,
            n_failed: 1,
            headline: Some("tcn 0.962 · rf 0.925".into()),
            dataset: "data/hugadb-v1".into(),
            code_version: "v0.1.0-7-gabcdef0".into(),
            generated_at: Some("2025-01-01T00:00:00Z".into()),
            ..Default::default()
        },
        IndexEntry {
            name: "synthetic-smoke".into(),
            href: "synthetic-smoke/index.html".into(),
            synthetic: true,
            models: vec!["rf".into()],
            n_runs: 2,
            ..Default::default()
        },
    ];
    let html = render_index(&entries).expect("renders");
    let html = html
        .replace("v0.1.0-7-gabcdef0", "[code-version]")
        .replace("2025-01-01T00:00:00Z", "[generated-at]");
    insta::assert_snapshot!("index_page", html);
}
