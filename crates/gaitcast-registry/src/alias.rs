//! Model aliases: a name (`production`, `candidate`) that points at one model, moved by
//! `gaitcast model alias set`, every move kept.
//!
//! The source of truth is the append-only log `aliases.jsonl` beside the catalog
//! ([`RegistryLayout::alias_log`]): one line per change, numbered, fsynced, under a file lock so
//! two writers never take the same number. Resolving an alias (`@production` as a model
//! reference) reads the log, so it never waits for the catalog. The table `model_aliases` is
//! the log copied at every writable open and rebuild, for SQL; the view `current_aliases` is
//! each alias's latest change.

use std::path::Path;

use duckdb::{Connection, params};
use gaitcast_layout::RegistryLayout;
use serde::{Deserialize, Serialize};

use crate::catalog::db_error;
use crate::error::{RegistryError, Result};
use crate::ids::{IdArg, ModelId};
use crate::open::Registry;
use crate::warning::RegistryWarning;

/// One change of an alias: from then on, `alias` names `model_id`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AliasChange {
    /// The change's number, in the order they were made.
    pub id: i64,
    pub alias: String,
    pub model_id: String,
    /// When (RFC 3339, UTC).
    pub set_at: String,
    /// Why, in the user's words.
    #[serde(default)]
    pub note: Option<String>,
}

/// The view over `model_aliases`: each alias with its latest change.
pub(crate) const CURRENT_ALIASES_VIEW: &str = "SELECT alias, arg_max(model_id, id) AS model_id, \
     max(set_at) AS set_at, arg_max(note, id) AS note, count(*) AS changes FROM model_aliases \
     GROUP BY alias";

/// An alias is a plain name: ASCII letters, digits, `-`, `_` or `.`, not starting with a dot.
fn check_name(alias: &str) -> Result<()> {
    if gaitcast_layout::is_safe_name(alias) {
        Ok(())
    } else {
        Err(RegistryError::InvalidId {
            what: "alias",
            value: alias.to_owned(),
            reason: "use ASCII letters, digits, '-', '_' or '.' (e.g. production)",
        })
    }
}

/// Reads the alias log; a missing log is an empty one, a torn last line (a crash mid-append)
/// is dropped with a warning, any other bad line is an error naming it.
pub fn read_alias_log(
    path: &Path,
    warnings: &mut Vec<RegistryWarning>,
) -> Result<Vec<AliasChange>> {
    crate::deploy::read_log(
        path,
        "read the alias log",
        warnings,
        |path, line, source| RegistryError::AliasLog { path, line, source },
    )
}

/// Copies the log into `model_aliases` (the table is the log's copy: emptied first).
pub(crate) fn sync_aliases(
    conn: &Connection,
    db: &Path,
    root: &Path,
    warnings: &mut Vec<RegistryWarning>,
) -> Result<usize> {
    let log = read_alias_log(&RegistryLayout::new(root).alias_log(), warnings)?;
    let what = "copy the alias log";
    conn.execute_batch("DELETE FROM model_aliases")
        .map_err(db_error(db, what))?;
    for c in &log {
        conn.execute(
            "INSERT INTO model_aliases VALUES (?, ?, ?, CAST(? AS TIMESTAMPTZ), ?)",
            params![c.id, c.alias, c.model_id, c.set_at, c.note],
        )
        .map_err(db_error(db, what))?;
    }
    Ok(log.len())
}

/// Per suit: the model it serves now (its last accepted deployment), the aliases that name
/// that model now, and its last deployment whatever its outcome (a staged rollout's refusals
/// and silences show there).
pub(crate) const FLEET_VIEW: &str = "WITH last AS (SELECT suit, arg_max(model_id, id) AS last_model, \
     arg_max(outcome, id) AS last_outcome, max(published_at) AS last_at, arg_max(detail, id) AS last_detail \
     FROM deployments GROUP BY suit), \
     serving AS (SELECT suit, arg_max(model_id, id) AS serving FROM deployments \
     WHERE outcome = 'accepted' GROUP BY suit) \
     SELECT l.suit, s.serving, (SELECT string_agg(a.alias, ',' ORDER BY a.alias) FROM current_aliases a \
     WHERE a.model_id = s.serving) AS aliases, l.last_model, l.last_outcome, l.last_at, l.last_detail \
     FROM last l LEFT JOIN serving s USING (suit)";

/// The latest change of every alias, by name.
fn current(log: &[AliasChange]) -> Vec<AliasChange> {
    let mut by: std::collections::BTreeMap<&str, &AliasChange> = Default::default();
    for c in log {
        by.insert(&c.alias, c);
    }
    by.into_values().cloned().collect()
}

impl Registry {
    /// Points `alias` at `model` (a model the catalog knows), appending the change to the log
    /// under its lock and copying it into the table.
    pub fn set_alias(
        &mut self,
        alias: &str,
        model: impl IdArg<ModelId>,
        note: Option<&str>,
    ) -> Result<AliasChange> {
        self.writable("set an alias")?;
        check_name(alias)?;
        let model = model.into_id()?;
        if self.model(&model)?.is_none() {
            return Err(RegistryError::NoModel {
                reference: model.to_string(),
                detail: "no such model in the catalog (`gaitcast query \"SELECT model_id, experiment, model FROM models\"` lists them)".to_owned(),
            });
        }
        let layout = RegistryLayout::new(&self.root);
        let lock = gaitcast_layout::fs::lock_exclusive(&layout.alias_lock())?;
        let mut warnings = Vec::new();
        let log = read_alias_log(&layout.alias_log(), &mut warnings)?;
        let change = AliasChange {
            id: log.iter().map(|c| c.id).max().unwrap_or(0) + 1,
            alias: alias.to_owned(),
            model_id: model.to_string(),
            set_at: gaitcast_layout::now_rfc3339(),
            note: note.map(str::to_owned),
        };
        let line = serde_json::to_string(&change).unwrap_or_default();
        gaitcast_layout::fs::append_line(&layout.alias_log(), &line)?;
        drop(lock);
        self.warnings.extend(warnings);
        sync_aliases(&self.conn, &self.db, &self.root, &mut self.warnings)?;
        Ok(change)
    }

    /// Every change of every alias, in the order they were made (read from the log).
    pub fn alias_changes(&self) -> Result<Vec<AliasChange>> {
        let mut warnings = Vec::new();
        read_alias_log(&RegistryLayout::new(&self.root).alias_log(), &mut warnings)
    }

    /// Every alias with the model it names now, by name.
    pub fn aliases(&self) -> Result<Vec<AliasChange>> {
        Ok(current(&self.alias_changes()?))
    }

    /// Every change of `alias`, oldest first (empty for an alias never set).
    pub fn alias_history(&self, alias: &str) -> Result<Vec<AliasChange>> {
        check_name(alias)?;
        let mut log = self.alias_changes()?;
        log.retain(|c| c.alias == alias);
        Ok(log)
    }

    /// The change that set `alias` last, if it was ever set.
    pub fn alias_target(&self, alias: &str) -> Result<Option<AliasChange>> {
        Ok(self.alias_history(alias)?.pop())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn change(id: i64, alias: &str, model: &str) -> AliasChange {
        AliasChange {
            id,
            alias: alias.into(),
            model_id: model.into(),
            set_at: "2026-12-25T00:00:00Z".into(),
            note: None,
        }
    }

    #[test]
    fn the_log_keeps_every_change_and_a_torn_tail_is_dropped_with_a_warning() {
        let dir = tempfile::tempdir().expect("tempdir");
        let path = dir.path().join("aliases.jsonl");
        let lines: Vec<String> = [
            change(1, "production", "m1"),
            change(2, "candidate", "m2"),
            change(3, "production", "m2"),
        ]
        .iter()
        .map(|c| serde_json::to_string(c).expect("json"))
        .collect();
        std::fs::write(&path, format!("{}\n{{\"id\": 4, \"ali", lines.join("\n"))).expect("write");
        let mut warnings = Vec::new();
        let log = read_alias_log(&path, &mut warnings).expect("reads");
        assert_eq!(log.len(), 3);
        assert_eq!(warnings.len(), 1, "{warnings:?}");
        let now = current(&log);
        assert_eq!(
            now.iter()
                .map(|c| (c.alias.as_str(), c.model_id.as_str()))
                .collect::<Vec<_>>(),
            [("candidate", "m2"), ("production", "m2")]
        );
        // A bad line that is not the last is an error that names its line.
        std::fs::write(&path, format!("garbage\n{}\n", lines[0])).expect("write");
        let err = read_alias_log(&path, &mut Vec::new()).expect_err("bad line");
        assert!(err.to_string().contains("line 1"), "{err}");
        assert!(check_name("../x").is_err() && check_name("production").is_ok());
    }
}
