//! The index page's view model: one row per experiment, each linking to its page.

use serde::Serialize;

use crate::error::{ReportError, Result};
use crate::input::IndexEntry;

#[derive(Serialize)]
pub(crate) struct IndexRow {
    name: String,
    href: String,
    description: String,
    dataset: String,
    code_version: String,
    synthetic: bool,
    models: String,
    n_runs: usize,
    n_failed: usize,
    headline: String,
    generated_at: String,
}

#[derive(Serialize)]
pub(crate) struct IndexView {
    entries: Vec<IndexRow>,
}

/// Whether `href` is a relative link inside the reports folder.
fn relative_link(href: &str) -> bool {
    let scheme = href
        .split(['/', '?', '#'])
        .next()
        .is_some_and(|first| first.contains(':'));
    !(href.is_empty() || scheme || href.starts_with('/') || href.starts_with('\\'))
}

/// Builds the index page's view model.
pub(crate) fn index(entries: &[IndexEntry]) -> Result<IndexView> {
    let entries = entries
        .iter()
        .map(|e| {
            if !relative_link(&e.href) {
                return Err(ReportError::invalid(
                    format!("index entry {:?}", e.name),
                    format!(
                        "href {:?} is not a relative link inside the reports folder",
                        e.href
                    ),
                ));
            }
            Ok(IndexRow {
                name: e.name.clone(),
                href: e.href.clone(),
                description: e.description.clone().unwrap_or_default(),
                dataset: e.dataset.clone(),
                code_version: e.code_version.clone(),
                synthetic: e.synthetic,
                models: e.models.join(", "),
                n_runs: e.n_runs,
                n_failed: e.n_failed,
                headline: e.headline.clone().unwrap_or_default(),
                generated_at: e.generated_at.clone().unwrap_or_default(),
            })
        })
        .collect::<Result<Vec<_>>>()?;
    Ok(IndexView { entries })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn links() {
        assert!(relative_link("paper-current-time/index.html"));
        assert!(relative_link("a/b.html#users"));
        assert!(!relative_link("https://example.org/x"));
        assert!(!relative_link("javascript:alert(1)"));
        assert!(!relative_link("/etc/passwd"));
        assert!(!relative_link("//host/x"));
        assert!(!relative_link(""));
    }
}
