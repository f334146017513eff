//! The catalog's own settings, the table `gaitcast_meta(key, value)`: its schema version,
//! column contract and root, whether the `predictions` view reads files, and the markers other
//! modules keep there (listing stamps, the sums' fill, the sorted rows of `metrics`).

use std::path::Path;

use duckdb::{Connection, params};

use crate::catalog::db_error;
use crate::error::Result;

/// The catalog's own settings (`gaitcast_meta`), read in one statement at every open.
#[derive(Debug, Default)]
pub(crate) struct Meta {
    pub(crate) schema_version: Option<String>,
    /// The column contract the result tables were made for ([`crate::views::contract_fingerprint`]).
    pub(crate) contract: Option<String>,
    /// The absolute root the stored `predictions` view globs.
    pub(crate) views_root: Option<String>,
    /// Whether that view reads files (`1`) or is the typed empty `SELECT` (`0`).
    pub(crate) predictions_live: bool,
}

/// Reads `gaitcast_meta`.
pub(crate) fn read_meta(conn: &Connection, db: &Path) -> Result<Meta> {
    let what = "read the catalog's settings";
    let mut statement = conn
        .prepare("SELECT \"key\", \"value\" FROM gaitcast_meta")
        .map_err(db_error(db, what))?;
    let rows = statement
        .query_map([], |row| {
            Ok((row.get::<_, String>(0)?, row.get::<_, String>(1)?))
        })
        .map_err(db_error(db, what))?;
    let mut meta = Meta::default();
    for row in rows {
        let (key, value) = row.map_err(db_error(db, what))?;
        match key.as_str() {
            "schema_version" => meta.schema_version = Some(value),
            "contract" => meta.contract = Some(value),
            "views_root" => meta.views_root = Some(value),
            "predictions_live" => meta.predictions_live = value == "1",
            _ => {}
        }
    }
    Ok(meta)
}

/// One value of `gaitcast_meta`, if set.
pub(crate) fn read_meta_value(conn: &Connection, db: &Path, key: &str) -> Result<Option<String>> {
    let what = "read the catalog's settings";
    let mut statement = conn
        .prepare("SELECT \"value\" FROM gaitcast_meta WHERE \"key\" = ?")
        .map_err(db_error(db, what))?;
    let mut rows = statement
        .query_map(params![key], |row| row.get::<_, String>(0))
        .map_err(db_error(db, what))?;
    rows.next().transpose().map_err(db_error(db, what))
}

/// Sets one value of `gaitcast_meta`, or removes it for `None`.
pub(crate) fn set_or_clear_meta(
    conn: &Connection,
    db: &Path,
    key: &str,
    value: Option<&str>,
) -> Result<()> {
    match value {
        Some(value) => set_meta(conn, db, key, value),
        None => conn
            .execute("DELETE FROM gaitcast_meta WHERE \"key\" = ?", params![key])
            .map(drop)
            .map_err(db_error(db, format!("clear the catalog's {key}"))),
    }
}

/// Sets one value of `gaitcast_meta`.
pub(crate) fn set_meta(conn: &Connection, db: &Path, key: &str, value: &str) -> Result<()> {
    conn.execute(
        "INSERT OR REPLACE INTO gaitcast_meta VALUES (?, ?)",
        params![key, value],
    )
    .map_err(db_error(db, format!("record the catalog's {key}")))?;
    Ok(())
}
