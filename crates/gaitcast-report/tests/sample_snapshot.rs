//! The page of the `sample_report` example (three models, seeds, the whole target window, a
//! sequence, the suit pipeline, self-labelling days, training logs) as a snapshot: the example's
//! generator is seeded, so its page is the same bytes on every run. Volatile fields (the code
//! version, the time the data was read, the crate's version) are redacted.

#[path = "../examples/sample_report.rs"]
#[allow(dead_code)] // The example's `main` is not called here.
mod sample_report;

use gaitcast_report::render_experiment;

#[test]
fn sample_page_snapshot() {
    let data = sample_report::sample();
    let html = render_experiment(&data).expect("renders");
    // The input's own volatile values, replaced literally; the crate's version by pattern.
    let mut html = html.replace(&data.code_version, "[code-version]");
    if let Some(at) = &data.generated_at {
        html = html.replace(at, "[generated-at]");
    }
    let mut settings = insta::Settings::clone_current();
    settings.add_filter(
        r"gaitcast-report \d+\.\d+\.\d+\S*",
        "gaitcast-report [version]",
    );
    settings.bind(|| insta::assert_snapshot!("sample_page", html));
}
