//! The comparison pages and `gaitcast diff`, end to end on real registries built in temporary
//! folders (seeded synthetic data, seconds-long experiments):
//!
//! - `report --compare` of two experiments: the per-user table has the users and values the
//!   registry's SQL gives, each paired test's W and p are `gaitcast_eval::wilcoxon`'s on those
//!   values (two-sided, and one-sided when asked), the offset plot has one curve per item, and
//!   the parameter table names the key the two specs differ in; with three items (one a run
//!   prefix) every pair is tested, Holm-adjusted over the pairs and labelled exploratory;
//! - a sweep over two forest parameters: its page has one polyline per variant in the parallel
//!   coordinates and one plot per parameter, each variant's mean equals the registry's (the
//!   variant recovered from `run_params`), and the index links the page;
//! - `diff` of two runs of the sweep names exactly the swept keys that differ;
//! - the messages for items that resolve to nothing (insta snapshot).

mod common;

use std::collections::BTreeMap;
use std::path::Path;

use common::{csv, fails, ok, run_tiny, synth, tiny_spec};
use gaitcast_eval::{Alternative, WilcoxonOptions, holm, wilcoxon};

/// The value of attribute `name` in the first tag that contains `needle`.
fn attr<'a>(html: &'a str, needle: &str, name: &str) -> &'a str {
    let at = html
        .find(needle)
        .unwrap_or_else(|| panic!("{needle} not found"));
    let tag = &html[html[..at].rfind('<').expect("tag start")..];
    let tag = &tag[..tag.find('>').expect("tag end")];
    let key = format!(" {name}=\"");
    let from = tag
        .find(&key)
        .unwrap_or_else(|| panic!("no {name} in {tag}"))
        + key.len();
    &tag[from..from + tag[from..].find('"').expect("closing quote")]
}

/// The text of the element whose opening tag contains `needle`.
fn cell<'a>(html: &'a str, needle: &str) -> &'a str {
    let at = html
        .find(needle)
        .unwrap_or_else(|| panic!("{needle} not found"));
    let text = &html[at..];
    let text = &text[text.find('>').expect("tag end") + 1..];
    &text[..text.find('<').expect("element end")]
}

/// Per user: the macro AUROC at offset 0 of `experiment`, each user's seeds averaged, as the
/// registry computes it (full precision).
fn user_values(dir: &Path, experiment: &str) -> BTreeMap<String, f64> {
    let out = csv(
        &format!(
            "SELECT \"user\", printf('%.17g', avg(v)) AS v FROM (SELECT \"user\", seed, avg(value) AS v \
             FROM experiment_metrics WHERE experiment = '{experiment}' AND metric = 'auroc' AND class = 'macro' \
             AND \"offset\" = 0 AND status = 'done' AND value IS NOT NULL GROUP BY ALL) GROUP BY 1 ORDER BY 1"
        ),
        dir,
    );
    out.lines()
        .skip(1)
        .map(|l| {
            let (u, v) = l.split_once(',').expect("two columns");
            (u.to_owned(), v.parse().expect("a number"))
        })
        .collect()
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-12 * a.abs().max(1.0)
}

/// The `data-series` of every `<path>` of the offset plot with `data-kind="model"`.
fn model_curves(html: &str) -> Vec<String> {
    let plot = &html[html
        .find("data-plot=\"auroc-offset\"")
        .expect("offset plot")..];
    let plot = &plot[..plot.find("</svg>").expect("end of plot")];
    let mut series: Vec<String> = plot
        .split("<path ")
        .skip(1)
        .filter(|t| t.contains("data-kind=\"model\""))
        .map(|t| attr(&format!("<path {t}"), "data-kind", "data-series").to_owned())
        .collect();
    series.sort();
    series.dedup();
    series
}

#[test]
fn compare_pages_show_the_registrys_values_and_gaitcast_evals_tests() {
    let dir = tempfile::tempdir().expect("temp dir");
    let root = dir.path();
    run_tiny(root, "tiny");
    std::fs::write(
        root.join("experiments/tiny-b.yaml"),
        tiny_spec("tiny-b", None, 3, false),
    )
    .expect("spec");
    ok(&["run", "experiments/tiny-b.yaml"], root);

    let out = ok(&["report", "--compare", "tiny", "tiny-b"], root);
    assert!(out.contains("compare-tiny-vs-tiny-b"), "{out}");
    let html = std::fs::read_to_string(root.join("reports/compare-tiny-vs-tiny-b/index.html"))
        .expect("page");
    assert!(
        !html.contains("http://") && !html.contains("https://") && !html.contains("<script"),
        "self-contained"
    );

    // The per-user table: exactly the registry's users, each value the registry's.
    let a = user_values(root, "tiny");
    let b = user_values(root, "tiny-b");
    assert_eq!(a.len(), 3, "{a:?}");
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    let table = &html[html.find("data-table=\"compare-users\"").expect("table")..];
    let table = &table[..table.find("</table>").expect("end")];
    assert_eq!(table.matches("<tr data-user=").count(), a.len());
    for (item, values) in [("tiny", &a), ("tiny-b", &b)] {
        for (user, v) in values {
            let shown = cell(table, &format!("data-user=\"{user}\" data-item=\"{item}\""));
            assert_eq!(shown, format!("{v:.3}"), "{item} {user}");
        }
    }
    // The paired test over the users both scored: gaitcast_eval's W and p on those values.
    let x: Vec<f64> = a.values().copied().collect();
    let y: Vec<f64> = b.values().copied().collect();
    let check = |html: &str, alternative: Alternative, name: &str| {
        let t = wilcoxon(
            &x,
            &y,
            &WilcoxonOptions {
                alternative,
                ..Default::default()
            },
        )
        .expect("a test");
        let row = format!("data-test=\"tiny {name} tiny-b\"");
        assert_eq!(attr(html, &row, "data-n"), "3");
        let w: f64 = attr(html, &row, "data-statistic").parse().expect("W");
        let p: f64 = attr(html, &row, "data-p").parse().expect("p");
        assert!(close(w, t.statistic), "W {w} vs {}", t.statistic);
        assert!(close(p, t.p_value), "p {p} vs {}", t.p_value);
        let users = cell(
            &html[html.find(&row).expect("row")..],
            "data-stat=\"users\"",
        );
        assert_eq!(users, a.keys().cloned().collect::<Vec<_>>().join(", "));
    };
    check(&html, Alternative::TwoSided, "two-sided");
    assert!(!html.contains("(exploratory)"), "one pair is not a family");
    // The offset curves overlaid: one per item.
    assert_eq!(model_curves(&html), ["tiny", "tiny-b"]);
    // The parameter differences: the one key the specs differ in, with both values.
    let params = &html[html.find("data-table=\"params\"").expect("params")..];
    let params = &params[..params.find("</table>").expect("end")];
    assert_eq!(params.matches("<tr data-key=").count(), 1, "{params}");
    assert!(
        params.contains(
            "data-key=\"model.max-steps-per-epoch\"><td class=\"text mono\">model.max-steps-per-epoch</td>\
             <td class=\"text mono\">2</td><td class=\"text mono\">3</td>"
        ),
        "{params}"
    );

    // One-sided when asked, about the earlier item minus the later.
    ok(
        &[
            "report",
            "--compare",
            "tiny",
            "tiny-b",
            "--alternative",
            "greater",
            "--out",
            "reports/greater",
        ],
        root,
    );
    let html = std::fs::read_to_string(root.join("reports/greater/index.html")).expect("page");
    check(&html, Alternative::Greater, "greater");

    // Three items, one of them a run by a prefix of its id: three pairs, Holm over them.
    let run = csv(
        "SELECT run_id FROM runs WHERE experiment = 'tiny-b' ORDER BY run_id LIMIT 1",
        root,
    );
    let run = run.lines().nth(1).expect("a run").to_owned();
    let prefix = &run[..10];
    ok(
        &[
            "report",
            "--compare",
            "tiny",
            "tiny-b",
            prefix,
            "--out",
            "reports/three",
        ],
        root,
    );
    let html = std::fs::read_to_string(root.join("reports/three/index.html")).expect("page");
    let run_label = format!("run {}", &run[..12]);
    assert!(html.contains(&format!("data-item=\"{run_label}\" data-kind=\"run\"")));
    assert!(html.contains("Paired tests <span class=\"muted\">(exploratory)</span>"));
    let pairs = [
        ("tiny", "tiny-b"),
        ("tiny", run_label.as_str()),
        ("tiny-b", run_label.as_str()),
    ];
    let ps: Vec<f64> = pairs
        .iter()
        .map(|(l, r)| {
            let p = attr(&html, &format!("data-test=\"{l} two-sided {r}\""), "data-p");
            // A test that could not run counts as p = 1 in the family.
            p.parse().unwrap_or(1.0)
        })
        .collect();
    let expected = holm(&ps).expect("holm");
    for ((l, r), e) in pairs.iter().zip(expected) {
        let got: f64 = attr(
            &html,
            &format!("data-test=\"{l} two-sided {r}\""),
            "data-p-holm",
        )
        .parse()
        .expect("p Holm");
        assert!(close(got, e), "{l} vs {r}: {got} vs {e}");
    }
    // The run's one user is paired with that user alone.
    assert_eq!(
        attr(
            &html,
            &format!("data-test=\"tiny two-sided {run_label}\""),
            "data-n"
        ),
        "1"
    );
    assert_eq!(model_curves(&html), {
        let mut v = vec![run_label.clone(), "tiny".into(), "tiny-b".into()];
        v.sort();
        v
    });
}

const SWEEP: &str = r#"
name: sweep
dataset: { path: data/synthetic, features: [left_thigh_angle, right_thigh_angle] }
window: { target-half: 15 }
folds: leave-one-user-out
seeds: [0]
models:
  rf:
    arch: random-forest
    trees: 2
protocol: cross-validation
sweep:
  grid:
    rf.trees: [2, 4]
    rf.min-samples-leaf: [1, 5]
"#;

/// The run of the sweep on `fold` with the given swept values, found through `run_params`.
fn sweep_run(dir: &Path, fold: &str, leaf: u32, trees: u32) -> String {
    let out = csv(
        &format!(
            "SELECT r.run_id FROM runs r JOIN run_params l ON l.run_id = r.run_id AND l.\"key\" = 'model.min-samples-leaf' \
             JOIN run_params t ON t.run_id = r.run_id AND t.\"key\" = 'model.trees' \
             WHERE r.fold = '{fold}' AND l.number = {leaf} AND t.number = {trees}"
        ),
        dir,
    );
    let ids: Vec<&str> = out.lines().skip(1).collect();
    assert_eq!(ids.len(), 1, "{out}");
    ids[0].to_owned()
}

fn diff_keys(dir: &Path, a: &str, b: &str) -> Vec<String> {
    let json: serde_json::Value =
        serde_json::from_str(&ok(&["diff", a, b, "--format", "json"], dir)).expect("JSON");
    json["config"]
        .as_array()
        .expect("config")
        .iter()
        .map(|k| k["key"].as_str().expect("key").to_owned())
        .collect()
}

#[test]
fn a_sweep_page_draws_every_variant_and_diff_names_the_swept_keys() {
    let dir = tempfile::tempdir().expect("temp dir");
    let root = dir.path();
    synth(root, 3, 2);
    std::fs::create_dir_all(root.join("experiments")).expect("mkdir");
    std::fs::write(root.join("experiments/sweep.yaml"), SWEEP).expect("spec");
    ok(&["run", "experiments/sweep.yaml"], root);

    let out = ok(&["report", "sweep"], root);
    assert!(out.contains("sweep.html"), "{out}");
    let html = std::fs::read_to_string(root.join("reports/sweep/sweep.html")).expect("page");
    let variants = [(1, 2), (1, 4), (5, 2), (5, 4)];
    let label = |leaf: u32, trees: u32| format!("rf[min-samples-leaf={leaf}, trees={trees}]");
    // The parallel coordinates: one polyline per variant, each through both axes and AUROC.
    let plot = &html[html.find("data-plot=\"parallel\"").expect("parallel plot")..];
    let plot = &plot[..plot.find("</svg>").expect("end")];
    assert_eq!(plot.matches("<path ").count(), variants.len(), "{plot}");
    for (leaf, trees) in variants {
        let l = label(leaf, trees);
        let marker = format!("data-series=\"{l}\" data-kind=\"variant\"");
        assert_eq!(plot.matches(&marker).count(), 1, "{l}");
        let d = attr(plot, &marker, "d");
        assert_eq!(d.matches(['M', 'L']).count(), 3, "{l}: {d}");
    }
    assert_eq!(html.matches("data-plot=\"sweep-param\"").count(), 2);
    // Each variant's mean over users equals the registry's, the variant recovered from the
    // runs' configs.
    let means = csv(
        "SELECT l.number AS leaf, t.number AS trees, printf('%.17g', avg(v)) AS mean FROM (\
         SELECT m.run_id, m.\"user\", avg(m.value) AS v FROM experiment_metrics m WHERE m.experiment = 'sweep' \
         AND m.metric = 'auroc' AND m.class = 'macro' AND m.\"offset\" = 0 AND m.value IS NOT NULL GROUP BY ALL) x \
         JOIN run_params l ON l.run_id = x.run_id AND l.\"key\" = 'model.min-samples-leaf' \
         JOIN run_params t ON t.run_id = x.run_id AND t.\"key\" = 'model.trees' GROUP BY ALL ORDER BY ALL",
        root,
    );
    let rows: Vec<&str> = means.lines().skip(1).collect();
    assert_eq!(rows.len(), variants.len(), "{means}");
    for row in rows {
        let f: Vec<&str> = row.split(',').collect();
        let (leaf, trees): (f64, f64) = (f[0].parse().expect("leaf"), f[1].parse().expect("trees"));
        let expected: f64 = f[2].parse().expect("mean");
        let l = label(leaf as u32, trees as u32);
        let shown: f64 = attr(&html, &format!("data-variant=\"{l}\""), "data-auroc")
            .parse()
            .expect("a mean");
        assert!(close(shown, expected), "{l}: {shown} vs {expected}");
    }
    // The index links the sweep page.
    ok(&["report", "--all"], root);
    let index = std::fs::read_to_string(root.join("reports/index.html")).expect("index");
    // minijinja escapes `/` in attributes as `&#x2f;`.
    let index = index.replace("&#x2f;", "/");
    assert!(index.contains("href=\"sweep/sweep.html\""), "{index}");
    assert!(index.contains("href=\"sweep/index.html\""), "{index}");

    // diff of two runs of the sweep on one fold: exactly the swept keys that differ.
    let user = csv("SELECT min(\"user\") AS u FROM runs", root);
    let fold = format!("loso-{}", user.lines().nth(1).expect("a user"));
    let a = sweep_run(root, &fold, 1, 2);
    let b = sweep_run(root, &fold, 5, 4);
    let c = sweep_run(root, &fold, 1, 4);
    assert_eq!(
        diff_keys(root, &a, &b),
        ["model.min-samples-leaf", "model.trees"]
    );
    assert_eq!(diff_keys(root, &a, &c), ["model.trees"]);
    let text = ok(&["diff", &a[..12], &b], root);
    assert!(
        text.contains("config        2 key(s) differ (A → B):")
            && text.contains("  model.min-samples-leaf  1 → 5\n")
            && text.contains(&format!("  {:22}  2 → 4\n", "model.trees"))
            && text.contains("dataset       same: data/synthetic")
            && text.contains("code version  same: "),
        "{text}"
    );
    assert!(text.contains("  auroc "), "AUROC at k: {text}");

    // Items that resolve to nothing say what and where.
    let mut messages = String::new();
    for args in [
        &["report", "--compare", "sweep", "nosuch"][..],
        &["report", "--compare", "sweep:tcn", "sweep"],
        &["report", "--compare", "other:rf", "sweep"],
        &["report", "--compare", "sweep", "sweep"],
        &["diff", "zzzz", &a],
    ] {
        let text = fails(args, root);
        messages.push_str(&format!("$ gaitcast {}\n{text}\n", args.join(" ")));
    }
    for path in [root.to_path_buf(), root.canonicalize().expect("canonical")] {
        messages = messages.replace(&path.display().to_string(), "[tmp]");
    }
    messages = messages.replace(&a, "[run-id]");
    insta::assert_snapshot!("compare_unknown_items", messages);
}
