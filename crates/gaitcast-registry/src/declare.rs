//! Declarations: what an experiment claims, recorded before its results, and how each claim
//! stands against the results (`declared` or `exploratory`, with both dates).
//!
//! A declaration (`gaitcast experiment declare FILE`) is one JSON line appended to two files:
//! the committed file beside the spec (`<stem>.declared.jsonl`, which travels with a clone) and
//! the registry's copy (`experiments/<name>.declared.jsonl`). Neither is ever rewritten: the
//! registry refuses a committed file whose lines differ from, or are fewer than, its copy's
//! ([`RegistryError::DeclarationsRewritten`]). Tables `declarations` and `declared_claims` hold
//! them; `experiment_claims` holds the *current* spec's claims with the runs each reads
//! (replaced whenever the experiment is recorded, kept in `experiments/<name>.claims.json`).
//!
//! View `claim_status`, one row per current claim: a claim is `declared` when a declaration of
//! the same claim with the same recipe is older than the first stored result of every run it
//! reads (runs are shared between experiments by content id, so the earliest result counts,
//! whichever experiment stored it), `exploratory` otherwise, with `declared_at`,
//! `first_result` and a `reason`.

use std::path::Path;

use gaitcast_spec::Claim;
use serde::{Deserialize, Serialize};

use crate::catalog::db_error;
use crate::error::{RegistryError, Result};
use crate::ids::{ExperimentName, IdArg};
use crate::open::Registry;
use crate::query::text;
use gaitcast_layout::RegistryLayout;

/// One declaration of an experiment: its claims as the spec stated them at `declared_at`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Declaration {
    pub experiment: String,
    /// 1 for the first declaration, then 2, 3, …
    pub number: i64,
    /// When it was declared (RFC 3339, UTC).
    pub declared_at: String,
    /// SHA-256 (hex) of the spec text declared.
    pub spec_sha256: String,
    pub claims: Vec<Claim>,
    /// What the declarer knew (results seen before, on which users), in their words.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub note: Option<String>,
}

/// A current claim of an experiment and the runs it reads.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ExperimentClaim {
    #[serde(flatten)]
    pub claim: Claim,
    pub runs: Vec<String>,
}

/// How one current claim stands.
#[derive(Debug, Clone, PartialEq)]
pub struct ClaimStatus {
    pub claim: String,
    pub kind: String,
    /// `declared` or `exploratory`.
    pub status: String,
    /// `declared before any result`, `declared after the first result`, `never declared`, or
    /// `declared with another recipe`.
    pub reason: String,
    /// The earliest declaration of this claim with this recipe.
    pub declared_at: Option<String>,
    /// The earliest stored result of the runs it reads.
    pub first_result: Option<String>,
}

impl ClaimStatus {
    /// Whether the claim is declared.
    pub fn is_declared(&self) -> bool {
        self.status == "declared"
    }

    /// `declared 2026-12-25 05:30 UTC, first result 06:10 UTC` and the like: the status with
    /// both dates, as the report and the headline print it.
    pub fn describe(&self) -> String {
        let at = |t: &Option<String>| t.clone().unwrap_or_else(|| "none".into());
        format!(
            "{} ({}; declared {}, first result {})",
            self.status,
            self.reason,
            at(&self.declared_at),
            at(&self.first_result)
        )
    }
}

/// Every declaration in the file at `path`, oldest first; none when there is no file. A torn
/// last line is left out; any other bad line is an error naming it.
pub fn read(path: &Path) -> Result<Vec<Declaration>> {
    crate::history::read_lines(path, "read an experiment's declarations")
}

fn append(path: &Path, d: &Declaration) -> Result<()> {
    let line = serde_json::to_string(d).map_err(|source| RegistryError::History {
        path: path.to_path_buf(),
        line: d.number as usize,
        source,
    })?;
    gaitcast_layout::fs::append_line(path, &line)?;
    Ok(())
}

/// The view over the tables; see the module's documentation.
pub(crate) const CLAIM_STATUS_VIEW: &str = "WITH first AS (\
     SELECT c.experiment, c.claim, min(r.finished_at) AS first_result \
     FROM experiment_claims AS c, unnest(c.runs) AS u(run_id) JOIN runs AS r ON r.run_id = u.run_id \
     WHERE r.status = 'done' GROUP BY ALL), \
   same AS (SELECT c.experiment, c.claim, min(d.declared_at) AS declared_at \
     FROM experiment_claims AS c JOIN declared_claims AS d ON d.experiment = c.experiment \
     AND d.claim = c.claim AND d.recipe_sha256 = c.recipe_sha256 GROUP BY ALL), \
   other AS (SELECT c.experiment, c.claim, min(d.declared_at) AS other_recipe_at \
     FROM experiment_claims AS c JOIN declared_claims AS d ON d.experiment = c.experiment \
     AND d.claim = c.claim AND d.recipe_sha256 <> c.recipe_sha256 GROUP BY ALL) \
   SELECT c.experiment, c.claim, c.kind, c.models, c.recipe_sha256, \
     CASE WHEN s.declared_at IS NOT NULL AND (f.first_result IS NULL OR s.declared_at < f.first_result) \
       THEN 'declared' ELSE 'exploratory' END AS status, \
     CASE WHEN s.declared_at IS NULL AND o.other_recipe_at IS NOT NULL THEN 'declared with another recipe' \
       WHEN s.declared_at IS NULL THEN 'never declared' \
       WHEN f.first_result IS NOT NULL AND s.declared_at >= f.first_result THEN 'declared after the first result' \
       ELSE 'declared before any result' END AS reason, \
     s.declared_at, f.first_result, o.other_recipe_at, len(c.runs) AS runs \
   FROM experiment_claims AS c LEFT JOIN first AS f USING (experiment, claim) \
   LEFT JOIN same AS s USING (experiment, claim) LEFT JOIN other AS o USING (experiment, claim)";

impl Registry {
    /// Declares `claims` for experiment `name` from the spec at `spec_path` (text `yaml`): one
    /// line appended to the committed file beside the spec and to the registry's copy.
    pub fn declare(
        &mut self,
        name: &str,
        spec_path: &Path,
        yaml: &str,
        claims: &[Claim],
        note: Option<&str>,
    ) -> Result<Declaration> {
        self.writable("declare an experiment")?;
        let name = ExperimentName::new(name)?;
        self.sync_declarations(name.as_str(), spec_path)?;
        let committed = gaitcast_layout::declarations_beside(spec_path);
        let existing = read(&committed)?;
        let copy = RegistryLayout::new(&self.root).experiment_declarations(name.as_str());
        if existing.is_empty() && !read(&copy)?.is_empty() {
            // The registry holds declarations the committed file lost: appending to a new file
            // would start a second history.
            return Err(RegistryError::DeclarationsRewritten {
                path: committed,
                line: 1,
                copy,
            });
        }
        let declaration = Declaration {
            experiment: name.as_str().to_owned(),
            number: existing.last().map_or(1, |d| d.number + 1),
            declared_at: gaitcast_layout::now_rfc3339(),
            spec_sha256: crate::history::spec_sha256(yaml),
            claims: claims.to_vec(),
            note: note.map(str::to_owned),
        };
        append(&committed, &declaration)?;
        self.sync_declarations(name.as_str(), spec_path)?;
        Ok(declaration)
    }

    /// Brings the registry's copy of `name`'s declarations up to the committed file beside
    /// `spec_path` (a fresh clone's registry learns them here); returns how many were new. No
    /// committed file: nothing to bring. A committed file that lost or changed a line the copy
    /// holds is refused, naming the file and the line.
    pub fn sync_declarations(&mut self, name: &str, spec_path: &Path) -> Result<usize> {
        self.writable("record an experiment's declarations")?;
        let committed_path = gaitcast_layout::declarations_beside(spec_path);
        if !committed_path.is_file() {
            return Ok(0);
        }
        let committed = read(&committed_path)?;
        let copy_path = RegistryLayout::new(&self.root).experiment_declarations(name);
        let copy = read(&copy_path)?;
        for (i, kept) in copy.iter().enumerate() {
            if committed.get(i) != Some(kept) {
                return Err(RegistryError::DeclarationsRewritten {
                    path: committed_path,
                    line: i + 1,
                    copy: copy_path,
                });
            }
        }
        if let Some(d) = committed.iter().find(|d| d.experiment != name) {
            return Err(RegistryError::Invalid {
                what: "a declaration file".into(),
                message: format!(
                    "{}: declaration {} is of experiment {:?}, not {name:?}",
                    committed_path.display(),
                    d.number,
                    d.experiment
                ),
            });
        }
        let new = &committed[copy.len()..];
        if let Some(folder) = copy_path.parent() {
            std::fs::create_dir_all(folder).map_err(|source| RegistryError::Io {
                path: folder.to_path_buf(),
                what: "create the experiments folder",
                source,
            })?;
        }
        for d in new {
            append(&copy_path, d)?;
            insert_declaration(&self.conn, &self.db, d)?;
        }
        Ok(new.len())
    }

    /// Replaces the current claims of `name` (table `experiment_claims` and its side file).
    pub fn set_experiment_claims(&mut self, name: &str, claims: &[ExperimentClaim]) -> Result<()> {
        self.writable("record an experiment's claims")?;
        let name = ExperimentName::new(name)?;
        let path = RegistryLayout::new(&self.root).experiment_claims(name.as_str());
        let json = serde_json::to_string_pretty(claims).unwrap_or_default();
        gaitcast_layout::fs::write_atomic(&path, json.as_bytes())?;
        replace_claims(&self.conn, &self.db, name.as_str(), claims)
    }

    /// How each current claim of `name` stands, in the spec's order.
    pub fn claim_status(&self, name: impl IdArg<ExperimentName>) -> Result<Vec<ClaimStatus>> {
        let name = name.into_id()?;
        let result = self.select(
            "SELECT claim, kind, status, reason, CAST(declared_at AS VARCHAR), \
             CAST(first_result AS VARCHAR) FROM claim_status WHERE experiment = ? \
             ORDER BY kind, claim",
            &[&name],
            "read the claims' status",
        )?;
        let mut out: Vec<ClaimStatus> = result
            .rows
            .iter()
            .map(|r| ClaimStatus {
                claim: text(&r[0]).unwrap_or_default(),
                kind: text(&r[1]).unwrap_or_default(),
                status: text(&r[2]).unwrap_or_default(),
                reason: text(&r[3]).unwrap_or_default(),
                declared_at: text(&r[4]),
                first_result: text(&r[5]),
            })
            .collect();
        // The spec's order, from the side file.
        let order: Vec<String> = std::fs::read_to_string(
            RegistryLayout::new(&self.root).experiment_claims(name.as_str()),
        )
        .ok()
        .and_then(|t| serde_json::from_str::<Vec<ExperimentClaim>>(&t).ok())
        .map(|c| c.into_iter().map(|c| c.claim.claim).collect())
        .unwrap_or_default();
        out.sort_by_key(|s| order.iter().position(|c| *c == s.claim));
        Ok(out)
    }
}

pub(crate) fn insert_declaration(
    conn: &duckdb::Connection,
    db: &Path,
    d: &Declaration,
) -> Result<()> {
    let what = || format!("record declaration {} of {:?}", d.number, d.experiment);
    conn.execute(
        "INSERT OR IGNORE INTO declarations VALUES (?, ?, CAST(? AS TIMESTAMPTZ), ?, ?)",
        duckdb::params![d.experiment, d.number, d.declared_at, d.spec_sha256, d.note],
    )
    .map_err(db_error(db, what()))?;
    for c in &d.claims {
        conn.execute(
            "INSERT INTO declared_claims VALUES (?, ?, CAST(? AS TIMESTAMPTZ), ?, ?, \
             string_split(?, ','), ?)",
            duckdb::params![
                d.experiment,
                d.number,
                d.declared_at,
                c.claim,
                c.kind,
                c.models.join(","),
                c.recipe_sha256
            ],
        )
        .map_err(db_error(db, what()))?;
    }
    Ok(())
}

pub(crate) fn replace_claims(
    conn: &duckdb::Connection,
    db: &Path,
    name: &str,
    claims: &[ExperimentClaim],
) -> Result<()> {
    let what = || format!("record the claims of {name:?}");
    conn.execute(
        "DELETE FROM experiment_claims WHERE experiment = ?",
        duckdb::params![name],
    )
    .map_err(db_error(db, what()))?;
    for c in claims {
        conn.execute(
            "INSERT INTO experiment_claims VALUES (?, ?, ?, string_split(?, ','), ?, \
             CASE WHEN ? = '' THEN []::VARCHAR[] ELSE string_split(?, ',') END)",
            duckdb::params![
                name,
                c.claim.claim,
                c.claim.kind,
                c.claim.models.join(","),
                c.claim.recipe_sha256,
                c.runs.join(","),
                c.runs.join(",")
            ],
        )
        .map_err(db_error(db, what()))?;
    }
    Ok(())
}

/// Loads the registry's declaration copies and claim side files into a fresh catalog.
pub(crate) fn load(conn: &duckdb::Connection, db: &Path, root: &Path, name: &str) -> Result<()> {
    let layout = RegistryLayout::new(root);
    for d in read(&layout.experiment_declarations(name))? {
        insert_declaration(conn, db, &d)?;
    }
    if let Ok(t) = std::fs::read_to_string(layout.experiment_claims(name)) {
        let claims: Vec<ExperimentClaim> =
            serde_json::from_str(&t).map_err(|e| RegistryError::Invalid {
                what: "an experiment's claims".into(),
                message: format!("{}: {e}", layout.experiment_claims(name).display()),
            })?;
        replace_claims(conn, db, name, &claims)?;
    }
    Ok(())
}
