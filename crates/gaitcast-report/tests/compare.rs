//! The comparison and sweep pages rendered from plain data: structure, escaping, and the
//! refusals of inconsistent input. (End-to-end tests from a real registry are the CLI's,
//! `crates/gaitcast-cli/tests/compare.rs`.)

mod common;

use common::{USERS, scores, text_after};
use gaitcast_report::{
    CompareData, CompareItem, CurveKind, CurvePoint, ParamRow, SweepData, SweepVariant,
    render_compare, render_sweep,
};
use serde_json::json;

fn item(label: &str, fingerprint: &str) -> CompareItem {
    CompareItem {
        label: label.into(),
        reference: label.into(),
        kind: "experiment".into(),
        experiment: label.into(),
        model: "tcn".into(),
        n_runs: 5,
        dataset: "data/x".into(),
        dataset_fingerprint: fingerprint.into(),
        code_version: "v1".into(),
        ..Default::default()
    }
}

fn curve(label: &str, peak: f64) -> Vec<CurvePoint> {
    (-10..=10)
        .map(|o| CurvePoint {
            model: label.into(),
            offset: o,
            auroc: peak - 0.003 * f64::from(o).abs(),
            kind: CurveKind::Model,
            ci_low: None,
            ci_high: None,
        })
        .collect()
}

#[test]
fn a_comparison_page_escapes_labels_and_warns_about_different_data() {
    let odd = "a<b\"c";
    let data = CompareData {
        title: format!("{odd} vs plain"),
        items: vec![item(odd, "f1"), item("plain", "f2")],
        user_auroc: [
            scores(odd, &[0.96, 0.97, 0.95, 0.98, 0.93], None),
            scores("plain", &[0.92, 0.90, 0.94, 0.93, 0.91], None),
        ]
        .concat(),
        offset_curves: [curve(odd, 0.95), curve("plain", 0.9)].concat(),
        rate_hz: 30.0,
        params: vec![ParamRow {
            key: "model.lr".into(),
            values: vec![Some("0.001".into()), None],
        }],
        ..Default::default()
    };
    let html = render_compare(&data).expect("renders");
    assert!(!html.contains(odd), "the label is escaped everywhere");
    assert!(html.contains("a&lt;b&quot;c"));
    assert!(html.contains("data-role=\"different-data\""));
    for user in USERS {
        assert!(
            html.contains(&format!("<tr data-user=\"{user}\">")),
            "{user}"
        );
    }
    assert_eq!(
        text_after(&html, "data-item=\"plain\" data-stat=\"n\""),
        "5"
    );
    // Five users all favouring the first item: the exact two-sided p is 2/32.
    assert_eq!(text_after(&html, "data-stat=\"p\""), "0.0625");
    assert!(html.contains("data-plot=\"auroc-offset\""));
    // A key an item lacks shows a dash.
    assert!(html.contains("<td class=\"text mono\">\u{2014}</td>"));
}

#[test]
fn inconsistent_comparison_input_is_refused() {
    let data = CompareData {
        items: vec![item("a", "f"), item("b", "f")],
        user_auroc: scores("c", &[0.9], None),
        ..Default::default()
    };
    let err = render_compare(&data).expect_err("an unknown item");
    assert!(err.to_string().contains("\"c\""), "{err}");
    let data = CompareData {
        items: vec![item("a", "f"), item("b", "f")],
        offset_curves: curve("a", 0.9),
        rate_hz: 0.0,
        ..Default::default()
    };
    assert!(render_compare(&data).is_err(), "curves need a rate");
}

#[test]
fn a_sweep_page_has_a_row_a_polyline_and_a_dot_per_variant() {
    let settings = [(2, "sqrt"), (4, "sqrt"), (2, "all")];
    let variants: Vec<SweepVariant> = settings
        .iter()
        .map(|(trees, mf)| SweepVariant {
            model: "rf".into(),
            label: format!("rf[max-features={mf}, trees={trees}]"),
            values: vec![
                ("rf.max-features".into(), json!(mf)),
                ("rf.trees".into(), json!(trees)),
            ],
            n_runs: 5,
            n_failed: 0,
        })
        .collect();
    let user_auroc = variants
        .iter()
        .enumerate()
        .flat_map(|(i, v)| {
            let base = 0.8 + 0.05 * i as f64;
            scores(
                &v.label,
                &[base, base + 0.01, base - 0.01, base, base],
                None,
            )
        })
        .collect();
    let data = SweepData {
        experiment: "s".into(),
        keys: vec!["rf.max-features".into(), "rf.trees".into()],
        variants,
        user_auroc,
        ..Default::default()
    };
    let html = render_sweep(&data).expect("renders");
    assert_eq!(html.matches("<tr data-variant=").count(), 3);
    assert_eq!(html.matches("data-plot=\"parallel\"").count(), 1);
    assert_eq!(
        html.matches("data-kind=\"variant\" data-auroc=").count(),
        3 + 2 * 3
    );
    assert_eq!(html.matches("data-plot=\"sweep-param\"").count(), 2);
    // The best variant's mean is bold.
    assert!(
        html.contains("data-stat=\"mean\" class=\"best\">0.900<"),
        "{html}"
    );
}
