//! Deployments: the append-only log (`deployments.jsonl`) and its table, recording what the
//! bridge published to a suit, each suit's history, the model it serves now and the one a
//! rollback goes back to.

use std::path::Path;

use duckdb::{Connection, params};
use gaitcast_layout::RegistryLayout;
use serde::{Deserialize, Serialize};

use crate::catalog::db_error;
use crate::error::{RegistryError, Result};
use crate::ids::{DeviceName, IdArg, ModelId};
use crate::open::Registry;
use crate::query::{ModelEntry, text};
use crate::warning::RegistryWarning;

/// What [`Registry::record_deployment`] records.
#[derive(Clone, Copy, Debug)]
pub struct NewDeployment<'a> {
    /// The suit (device) name.
    pub suit: &'a str,
    /// The model published.
    pub model_id: &'a str,
    /// What happened.
    pub outcome: &'a str,
    /// Anything more to say.
    pub detail: Option<&'a str>,
}

/// The outcome word the bridge records for a bundle the suit verified and now serves.
pub const ACCEPTED: &str = "accepted";

/// One suit's deployments, oldest first.
#[derive(Clone, Debug, PartialEq)]
pub struct SuitHistory {
    /// The suit.
    pub suit: DeviceName,
    /// Every deployment recorded for it, oldest first.
    pub deployments: Vec<Deployment>,
}

impl SuitHistory {
    /// The model the suit serves now: the model of its last accepted deployment.
    pub fn serving(&self) -> Option<&str> {
        self.accepted().last().copied()
    }

    /// The models of the accepted deployments, oldest first.
    fn accepted(&self) -> Vec<&str> {
        self.deployments
            .iter()
            .filter(|d| d.outcome == ACCEPTED)
            .map(|d| d.model_id.as_str())
            .collect()
    }

    /// What a rollback publishes: the last accepted model before the current one that is a
    /// different model (re-publishing the current one would change nothing). Fails with
    /// [`RegistryError::NoRollback`] when nothing was accepted, or only one model ever was.
    pub fn rollback_target(&self) -> Result<(ModelId, ModelId)> {
        let accepted = self.accepted();
        let refuse = |reason: String| RegistryError::NoRollback {
            suit: self.suit.to_string(),
            reason,
        };
        let Some(&current) = accepted.last() else {
            return Err(refuse("has no accepted deployment to roll back".to_owned()));
        };
        let Some(&previous) = accepted.iter().rev().find(|m| **m != current) else {
            return Err(refuse(format!(
                "has only ever accepted {current}: nothing to roll back to"
            )));
        };
        Ok((ModelId::new(current)?, ModelId::new(previous)?))
    }
}

/// One line of the deployment log, and one row of `deployments`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Deployment {
    /// The deployment's number, in the order they were recorded.
    pub id: i64,
    /// The suit (device) it was published to.
    pub suit: String,
    /// The model published (a `models.model_id`).
    pub model_id: String,
    /// When it was recorded (RFC 3339, UTC).
    pub published_at: String,
    /// What happened (the bridge's word: published, acked, rejected, rolled-back, …).
    pub outcome: String,
    /// Anything more the bridge had to say.
    pub detail: Option<String>,
}

/// Inserts a deployment row.
pub(crate) fn insert_deployment(
    conn: &Connection,
    db: &Path,
    deployment: &Deployment,
) -> Result<()> {
    conn.execute(
        "INSERT INTO deployments VALUES (?, ?, ?, CAST(? AS TIMESTAMPTZ), ?, ?)",
        params![
            deployment.id,
            deployment.suit,
            deployment.model_id,
            deployment.published_at,
            deployment.outcome,
            deployment.detail,
        ],
    )
    .map_err(db_error(
        db,
        format!(
            "record deployment {} to {:?}",
            deployment.id, deployment.suit
        ),
    ))?;
    Ok(())
}

/// Indexes the log's deployments that the table lacks (appended while the catalog was busy);
/// returns how many. A torn last line of the log goes to `warnings`.
pub(crate) fn sync_deployments(
    conn: &Connection,
    db: &Path,
    root: &Path,
    warnings: &mut Vec<RegistryWarning>,
) -> Result<usize> {
    let log = read_deployment_log(&RegistryLayout::new(root).deployment_log(), warnings)?;
    if log.is_empty() {
        return Ok(0);
    }
    let mut known = std::collections::BTreeSet::new();
    let mut statement = conn
        .prepare("SELECT id FROM deployments")
        .map_err(db_error(db, "list deployments"))?;
    let ids = statement
        .query_map([], |row| row.get::<_, i64>(0))
        .map_err(db_error(db, "list deployments"))?;
    for id in ids {
        known.insert(id.map_err(db_error(db, "list deployments"))?);
    }
    let mut added = 0;
    for deployment in log.iter().filter(|d| !known.contains(&d.id)) {
        insert_deployment(conn, db, deployment)?;
        added += 1;
    }
    Ok(added)
}

/// Reads the deployment log; a missing log is an empty one.
pub(crate) fn read_deployment_log(
    path: &Path,
    warnings: &mut Vec<RegistryWarning>,
) -> Result<Vec<Deployment>> {
    read_log(
        path,
        "read the deployment log",
        warnings,
        |path, line, source| RegistryError::DeploymentLog { path, line, source },
    )
}

/// Reads an append-only JSON-lines log of `T` (the deployment and alias logs); a missing log is
/// an empty one. A last line without its newline is an append cut by a crash: that entry was
/// never durably recorded (the append fsyncs the whole line), so it is dropped, with a warning.
/// Any other line that does not parse is the error `bad` makes, naming it.
pub(crate) fn read_log<T: serde::de::DeserializeOwned>(
    path: &Path,
    what: &'static str,
    warnings: &mut Vec<RegistryWarning>,
    bad: impl Fn(std::path::PathBuf, usize, serde_json::Error) -> RegistryError,
) -> Result<Vec<T>> {
    let text = match std::fs::read_to_string(path) {
        Ok(text) => text,
        Err(error) if error.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(source) => {
            return Err(RegistryError::Io {
                path: path.to_path_buf(),
                what,
                source,
            });
        }
    };
    let torn_tail = !text.is_empty() && !text.ends_with('\n');
    let count = text.lines().count();
    let mut out = Vec::new();
    for (index, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        match serde_json::from_str(line) {
            Ok(entry) => out.push(entry),
            Err(_) if torn_tail && index + 1 == count => {
                warnings.push(RegistryWarning::TornDeploymentLine {
                    path: path.to_path_buf(),
                    line: index + 1,
                });
            }
            Err(source) => return Err(bad(path.to_path_buf(), index + 1, source)),
        }
    }
    Ok(out)
}

/// A rollback: the model a suit serves now and the earlier model to publish again.
#[derive(Clone, Debug, PartialEq)]
pub struct Rollback {
    /// The model the suit serves now.
    pub current: ModelId,
    /// The model to publish again, as the catalog knows it.
    pub previous: ModelEntry,
}

/// Appends a deployment to `<root>/deployments.jsonl` (fsynced) without touching the catalog:
/// what a suit serves is never lost because the catalog was busy. The id is one more than the
/// log's highest. Every writable open of the catalog indexes log entries it lacks
/// ([`Registry::open`]), so a deployment appended while a `query` held the catalog shows up at
/// the next open. Returns the deployment with what reading the log worked around (a torn last
/// line, which the append then cuts).
pub fn append_deployment(
    root: &Path,
    new: NewDeployment<'_>,
) -> Result<(Deployment, Vec<RegistryWarning>)> {
    let suit = DeviceName::new(new.suit)?;
    let model_id = ModelId::new(new.model_id)?;
    let log = RegistryLayout::new(root).deployment_log();
    let mut warnings = Vec::new();
    let id = read_deployment_log(&log, &mut warnings)?
        .iter()
        .map(|d| d.id)
        .max()
        .unwrap_or(0)
        + 1;
    let deployment = Deployment {
        id,
        suit: suit.into(),
        model_id: model_id.into(),
        published_at: gaitcast_layout::now_rfc3339(),
        outcome: new.outcome.to_owned(),
        detail: new.detail.map(str::to_owned),
    };
    let line = serde_json::to_string(&deployment).unwrap_or_default();
    gaitcast_layout::fs::append_line(&log, &line)?;
    Ok((deployment, warnings))
}

impl Registry {
    /// Records a deployment (for the suit bridge): [`append_deployment`] to the log, then the
    /// `deployments` table. Returns it with its id and time; what reading the log worked around
    /// joins the handle's [`warnings`](Registry::warnings).
    pub fn record_deployment(&mut self, new: NewDeployment<'_>) -> Result<Deployment> {
        self.writable("record a deployment")?;
        let (deployment, warnings) = append_deployment(&self.root, new)?;
        self.warnings.extend(warnings);
        insert_deployment(&self.conn, &self.db, &deployment)?;
        Ok(deployment)
    }

    /// The deployments to one suit, oldest first.
    pub fn deployments_for(&self, suit: impl IdArg<DeviceName>) -> Result<Vec<Deployment>> {
        let suit = suit.into_id()?;
        let result = self.select(
            "SELECT id, suit, model_id, published_at, outcome, detail FROM deployments \
             WHERE suit = ? ORDER BY id",
            &[&suit.as_str()],
            "list deployments",
        )?;
        Ok(result
            .rows
            .into_iter()
            .map(|row| Deployment {
                id: row[0].as_i64().unwrap_or_default(),
                suit: text(&row[1]).unwrap_or_default(),
                model_id: text(&row[2]).unwrap_or_default(),
                published_at: text(&row[3]).unwrap_or_default(),
                outcome: text(&row[4]).unwrap_or_default(),
                detail: text(&row[5]),
            })
            .collect())
    }

    /// One suit's history (empty when nothing was ever published to it).
    pub fn suit_history(&self, suit: impl IdArg<DeviceName>) -> Result<SuitHistory> {
        let suit = suit.into_id()?;
        let deployments = self.deployments_for(&suit)?;
        Ok(SuitHistory { suit, deployments })
    }

    /// Every suit that has a deployment, by name, each with its history.
    pub fn suit_histories(&self) -> Result<Vec<SuitHistory>> {
        let result = self.select(
            "SELECT DISTINCT suit FROM deployments ORDER BY suit",
            &[],
            "list the suits",
        )?;
        result
            .rows
            .iter()
            .filter_map(|row| text(&row[0]))
            .map(|suit| self.suit_history(suit))
            .collect()
    }

    /// The rollback of one suit: the model it serves now and the earlier one to publish again
    /// ([`SuitHistory::rollback_target`]), looked up in the catalog. Fails with
    /// [`RegistryError::NoRollback`] when there is nothing to go back to, including when the
    /// earlier model is no longer in the registry.
    pub fn rollback_target(&self, suit: impl IdArg<DeviceName>) -> Result<Rollback> {
        let history = self.suit_history(suit)?;
        let (current, previous) = history.rollback_target()?;
        let previous = self
            .model(&previous)?
            .ok_or_else(|| RegistryError::NoRollback {
                suit: history.suit.to_string(),
                reason: format!("should go back to {previous}, which is no longer in the registry"),
            })?;
        Ok(Rollback { current, previous })
    }
}

impl Registry {
    /// Issues the next bundle sequence number for `suit`: one more than the last issued, kept
    /// in `<root>/suits/<device>/sequence` ([`RegistryLayout::suit_sequence`]) outside the
    /// catalog, so a rebuild never resets it. An exclusive lock on `sequence.lock` is held
    /// from reading the last number to committing the next (`write_atomic`), so two
    /// publications, in one process or several, never get the same number. A suit refuses
    /// any bundle whose number is not above the highest it accepted.
    ///
    /// [`RegistryLayout::suit_sequence`]: gaitcast_layout::RegistryLayout::suit_sequence
    pub fn next_sequence(root: &Path, suit: impl IdArg<DeviceName>) -> Result<u64> {
        let suit = suit.into_id()?;
        let layout = gaitcast_layout::RegistryLayout::new(root);
        let dir = layout.suit(suit.as_ref());
        gaitcast_layout::fs::create_dir_all(&dir)?;
        let io = |path: std::path::PathBuf, what: &'static str| {
            move |source: std::io::Error| RegistryError::Io { path, what, source }
        };
        let lock = gaitcast_layout::fs::lock_exclusive(&layout.suit_sequence_lock(suit.as_ref()))?;
        let path = layout.suit_sequence(suit.as_ref());
        let last = match std::fs::read_to_string(&path) {
            Ok(text) => text.trim().parse::<u64>().map_err(|e| RegistryError::Io {
                path: path.clone(),
                what: "read the last sequence number",
                source: std::io::Error::new(std::io::ErrorKind::InvalidData, e),
            })?,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => 0,
            Err(e) => return Err(io(path, "read the last sequence number")(e)),
        };
        let next = last + 1;
        gaitcast_layout::fs::write_atomic(&path, format!("{next}\n").as_bytes())?;
        drop(lock);
        Ok(next)
    }
}

#[cfg(test)]
mod sequence_tests {
    use super::*;

    #[test]
    fn sequences_rise_per_suit_and_are_never_reused_across_threads() {
        let dir = tempfile::tempdir().expect("tempdir");
        let root = dir.path().to_path_buf();
        assert_eq!(Registry::next_sequence(&root, "suit-a").expect("a"), 1);
        assert_eq!(Registry::next_sequence(&root, "suit-a").expect("a"), 2);
        assert_eq!(Registry::next_sequence(&root, "suit-b").expect("b"), 1);
        let threads: Vec<_> = (0..8)
            .map(|_| {
                let root = root.clone();
                std::thread::spawn(move || {
                    (0..10)
                        .map(|_| Registry::next_sequence(&root, "suit-a").expect("seq"))
                        .collect::<Vec<_>>()
                })
            })
            .collect();
        let mut all: Vec<u64> = threads
            .into_iter()
            .flat_map(|t| t.join().expect("thread"))
            .collect();
        all.sort_unstable();
        assert_eq!(all, (3..83).collect::<Vec<u64>>());
        assert!(Registry::next_sequence(&root, "../x").is_err());
    }
}

#[cfg(test)]
mod unverified_tests {
    use super::*;

    /// An ack the bridge could not authenticate is recorded `unverified-ack` (the bridge's
    /// word): neither what a suit serves nor a rollback ever rests on it.
    #[test]
    fn unverified_acks_never_count_as_served_or_as_a_rollback_target() {
        let deployment = |id: i64, model: &str, outcome: &str| Deployment {
            id,
            suit: "suit-a".into(),
            model_id: model.into(),
            published_at: String::new(),
            outcome: outcome.into(),
            detail: None,
        };
        let history = SuitHistory {
            suit: DeviceName::new("suit-a").expect("name"),
            deployments: vec![
                deployment(1, "m1", ACCEPTED),
                deployment(2, "m2", "unverified-ack"),
                deployment(3, "m3", "unverified-ack"),
            ],
        };
        assert_eq!(history.serving(), Some("m1"));
        let refused = history.rollback_target().expect_err("only m1 was accepted");
        assert!(
            refused.to_string().contains("only ever accepted m1"),
            "{refused}"
        );
    }
}
