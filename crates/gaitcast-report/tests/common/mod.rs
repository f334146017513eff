//! Fixtures shared by the report's integration tests.

use gaitcast_report::UserScore;

/// The five users of the fixtures.
pub const USERS: [&str; 5] = ["u1", "u2", "u3", "u4", "u5"];

/// One AUROC per user of [`USERS`], in order, for `model` (and `seed`).
pub fn scores(model: &str, values: &[f64], seed: Option<u64>) -> Vec<UserScore> {
    USERS
        .iter()
        .zip(values)
        .map(|(user, auroc)| UserScore {
            model: model.into(),
            user: (*user).into(),
            auroc: *auroc,
            seed,
        })
        .collect()
}

/// The text of the first element whose opening tag contains `needle` (up to the next tag).
pub fn text_after<'a>(html: &'a str, needle: &str) -> &'a str {
    let at = html
        .find(needle)
        .unwrap_or_else(|| panic!("{needle} not found"));
    let text = &html[at..];
    let text = &text[text.find('>').expect("tag end") + 1..];
    &text[..text.find('<').expect("element end")]
}
