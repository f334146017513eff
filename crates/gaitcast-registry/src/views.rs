//! The SQL views and the SQL that reads Parquet files: the convenience views that join the
//! result tables with the `runs` table, the one view still read straight from the run folders
//! (`predictions`), and the typed `SELECT` over a list of files that ingestion inserts.
//!
//! Every kind but `predictions` is a table filled when a run is indexed ([`crate::ingest`]), so
//! no view names a path except `predictions`: it globs `<root>/runs/[!.]*/predictions.parquet`
//! (the `[!.]` keeps DuckDB out of the `.tmp-*` folders runs are still being written to; DuckDB's
//! `*` matches a leading dot). Its root is the absolute path the catalog was last opened for
//! writing at; a reader of a moved registry makes its own temporary `predictions` (and
//! `run_predictions`) for the new place. DuckDB's `read_parquet` refuses a glob that matches
//! nothing, so before the first predictions file the view is an empty, typed `SELECT` with the
//! contract's columns, written again by the indexing that brings the first file. The kinds,
//! their folders and their columns are [`crate::rows`]'s: the writers' contract.

use std::path::{Path, PathBuf};

/// One Parquet file kind (its name, folder and columns): the contract of [`crate::rows`].
pub(crate) use crate::rows::Kind as ParquetKind;

/// The six Parquet kinds a run folder may hold, and the two of a suit evaluation folder, in
/// the order the views are written.
pub(crate) const PARQUET_KINDS: [&ParquetKind; 10] = crate::rows::KINDS;

/// Whether a kind is ingested into a table of its name (every kind but `predictions`, whose
/// files are too large to copy into the catalog: a run keeps every stored step at each stored
/// offset, hundreds of thousands of rows).
pub(crate) fn is_ingested(kind: &ParquetKind) -> bool {
    kind.name != crate::rows::PREDICTIONS.name
}

/// The kinds ingested into tables, in [`PARQUET_KINDS`] order.
pub(crate) fn ingested_kinds() -> impl Iterator<Item = &'static ParquetKind> {
    PARQUET_KINDS.into_iter().filter(|kind| is_ingested(kind))
}

/// The order a kind's table is kept in, where its queries read a small part of a large table:
/// `metrics` (726 rows a run, 7 million at 10,000 runs) sorted by metric and class puts the
/// macro AUROC rows every curve reads in their own row groups, whose zone maps let DuckDB skip
/// the rest (several times faster than a scan of the whole table). A bulk load inserts in this
/// order; runs indexed one by one append, and [`crate::Registry::index_run`] sorts the table
/// again once the unsorted tail has grown ([`crate::ingest::recluster_if_grown`]).
pub(crate) fn cluster_key(kind: &ParquetKind) -> Option<&'static str> {
    (kind.name == crate::rows::METRICS.name)
        .then_some("\"metric\", \"class\", \"run_id\", \"offset\"")
}

/// The one joined view that names a path (through `predictions`).
pub(crate) const RUN_PREDICTIONS: &str = "run_predictions";

/// The convenience views: each Parquet view joined with the run's identity from `runs`.
/// Columns the Parquet file already has (`experiment`, `model` in metrics) are not repeated.
pub(crate) const JOINED_VIEWS: [(&str, &str); 13] = [
    // Means over runs from the running sums (crate::sums): a cost that does not grow with
    // the history.
    ("metric_means", crate::sums::METRIC_MEANS_VIEW),
    ("model_curves", crate::sums::MODEL_CURVES_VIEW),
    // How each current claim stands against the results (crate::declare).
    ("claim_status", crate::declare::CLAIM_STATUS_VIEW),
    // Each alias's model now, and each suit's model and aliases (crate::alias).
    ("current_aliases", crate::alias::CURRENT_ALIASES_VIEW),
    ("fleet", crate::alias::FLEET_VIEW),
    // Per experiment (a run shared by several experiments appears under each).
    (
        "experiment_metrics",
        "SELECT e.experiment, m.* EXCLUDE (experiment), r.arch, r.protocol, r.fold, r.seed, \
         r.arm, r.status FROM experiment_runs AS e JOIN metrics AS m USING (run_id) \
         JOIN runs AS r USING (run_id)",
    ),
    (
        "experiment_days",
        "SELECT e.experiment, d.* EXCLUDE (experiment), r.arch, r.fold, r.seed, r.status \
         FROM experiment_runs AS e JOIN days AS d USING (run_id) JOIN runs AS r USING (run_id)",
    ),
    (
        "run_metrics",
        "SELECT m.*, r.arch, r.protocol, r.fold, r.seed, r.arm, r.day, r.status \
         FROM metrics AS m JOIN runs AS r USING (run_id)",
    ),
    (
        "run_predictions",
        "SELECT p.*, r.experiment, r.model, r.arch, r.protocol, r.fold, r.seed, r.arm, r.day \
         FROM predictions AS p JOIN runs AS r USING (run_id)",
    ),
    (
        "run_confusion",
        "SELECT c.*, r.experiment, r.model, r.arch, r.protocol, r.fold, r.seed, r.arm, r.day \
         FROM confusion AS c JOIN runs AS r USING (run_id)",
    ),
    (
        "run_train_log",
        "SELECT l.*, r.experiment, r.model, r.arch, r.protocol, r.fold, r.\"user\", r.seed, \
         r.arm, r.day FROM train_log AS l JOIN runs AS r USING (run_id)",
    ),
    (
        "experiment_fits",
        "SELECT e.experiment, f.* EXCLUDE (experiment), r.arch, r.fold, r.\"user\", r.seed, \
         r.arm, r.status FROM experiment_runs AS e JOIN fits AS f USING (run_id) \
         JOIN runs AS r USING (run_id)",
    ),
    (
        "run_days",
        "SELECT d.*, r.arch, r.fold, r.seed, r.status \
         FROM days AS d JOIN runs AS r USING (run_id)",
    ),
];

/// Whether any complete folder under `<root>/<kind.dir>` holds `<kind.name>.parquet`.
pub(crate) fn any_file(root: &Path, kind: &ParquetKind) -> bool {
    let file = format!("{}.parquet", kind.name);
    let Ok(entries) = std::fs::read_dir(root.join(kind.dir)) else {
        return false;
    };
    entries.flatten().any(|entry| {
        let folder = entry.file_name();
        let complete = folder
            .to_str()
            .is_some_and(|folder| !folder.starts_with('.'));
        complete && entry.path().join(&file).is_file()
    })
}

/// The body of a Parquet view: the empty, typed rows of the contract, with the files under
/// `root` (when there are any) appended by column name. Every contract column is in the view
/// even when no file has it yet (files written before a column was added read it as NULL), and
/// the column order is the contract's.
pub(crate) fn parquet_view_body(root: &Path, kind: &ParquetKind, has_files: bool) -> String {
    if !has_files {
        return typed_empty(kind);
    }
    let glob = format!(
        "{}/{}/[!.]*/{}.parquet",
        glob_escape(&root.to_string_lossy()),
        kind.dir,
        kind.name
    );
    typed_union(kind, &sql_string(&glob))
}

/// The contract's columns of `kind` as one typed `SELECT` that yields no row.
fn typed_empty(kind: &ParquetKind) -> String {
    let columns: Vec<String> = kind
        .columns
        .iter()
        .map(|column| {
            format!(
                "CAST(NULL AS {}) AS {}",
                column.ty.sql(),
                ident(column.name)
            )
        })
        .collect();
    format!("SELECT {} WHERE false", columns.join(", "))
}

/// The typed empty rows with the files `source` names (a glob or a list literal) appended by
/// column name.
fn typed_union(kind: &ParquetKind, source: &str) -> String {
    typed_union_of(kind, source, true)
}

/// [`typed_union`]; `union_by_name` false when every file has one schema, which spares DuckDB
/// reading each file's schema before the scan (it reads the first one's).
fn typed_union_of(kind: &ParquetKind, source: &str, union_by_name: bool) -> String {
    format!(
        "{} UNION ALL BY NAME SELECT * FROM read_parquet({source}, union_by_name = {union_by_name}, hive_partitioning = false)",
        typed_empty(kind)
    )
}

/// The `SELECT` that ingestion inserts into the kind's table: exactly the contract's columns,
/// in its order, of the rows of `files` (a column a file lacks reads NULL; one the contract
/// does not name is dropped). One statement reads them all, however many. `one_schema`: the
/// caller knows the files share one Parquet schema (one file does), so DuckDB need not unify
/// theirs.
pub(crate) fn select_files(kind: &ParquetKind, files: &[PathBuf], one_schema: bool) -> String {
    let list: Vec<String> = files
        .iter()
        .map(|file| sql_string(&glob_escape(&file.to_string_lossy())))
        .collect();
    let columns: Vec<String> = kind.columns.iter().map(|c| ident(c.name)).collect();
    let union_by_name = !one_schema && files.len() > 1;
    format!(
        "SELECT {} FROM ({})",
        columns.join(", "),
        typed_union_of(kind, &format!("[{}]", list.join(", ")), union_by_name)
    )
}

/// The table a kind is ingested into: the contract's columns and types. No column is `NOT
/// NULL`: files written before a column was added read it as NULL.
pub(crate) fn table_sql(kind: &ParquetKind) -> String {
    let columns: Vec<String> = kind
        .columns
        .iter()
        .map(|column| format!("{} {}", ident(column.name), column.ty.sql()))
        .collect();
    format!(
        "CREATE TABLE IF NOT EXISTS {} ({});\n",
        ident(kind.name),
        columns.join(", ")
    )
}

/// The joined views that name no path, created once with the schema (and again when the
/// contract changes): DuckDB binds a view when it is queried, so they follow the tables.
pub(crate) fn joined_views_sql() -> String {
    let mut sql = String::new();
    for (name, body) in JOINED_VIEWS {
        if name != RUN_PREDICTIONS {
            sql.push_str(&format!(
                "CREATE OR REPLACE VIEW {} AS {body};\n",
                ident(name)
            ));
        }
    }
    sql
}

/// `predictions` over the files under `root` (typed and empty unless `live`) and
/// `run_predictions` over it, stored in the catalog or, for a reader, temporary.
pub(crate) fn predictions_views_sql(root: &Path, live: bool, temporary: bool) -> String {
    let create = if temporary {
        "CREATE OR REPLACE TEMP VIEW"
    } else {
        "CREATE OR REPLACE VIEW"
    };
    let predictions = &crate::rows::PREDICTIONS;
    let joined = JOINED_VIEWS
        .iter()
        .find(|(name, _)| *name == RUN_PREDICTIONS)
        .map_or("", |(_, body)| *body);
    format!(
        "{create} {} AS {};\n{create} {} AS {joined};\n",
        ident(predictions.name),
        parquet_view_body(root, predictions, live),
        ident(RUN_PREDICTIONS)
    )
}

/// For a reader of a catalog written before ingestion (schema 1): every kind as a temporary
/// view over the files present now, and the joined views over them, as that schema had them.
pub(crate) fn legacy_views_sql(root: &Path) -> String {
    let mut sql = String::new();
    for kind in PARQUET_KINDS {
        let body = parquet_view_body(root, kind, any_file(root, kind));
        sql.push_str(&format!(
            "CREATE OR REPLACE TEMP VIEW {} AS {body};\n",
            ident(kind.name)
        ));
    }
    for (name, body) in JOINED_VIEWS {
        sql.push_str(&format!(
            "CREATE OR REPLACE TEMP VIEW {} AS {body};\n",
            ident(name)
        ));
    }
    sql
}

/// A fingerprint of the column contract (every kind's name, folder, columns and types): a
/// catalog stores the one its tables were made for, so a build with another contract notices
/// at open, by comparing one text.
pub(crate) fn contract_fingerprint() -> String {
    let mut text = String::new();
    for kind in PARQUET_KINDS {
        text.push_str(kind.name);
        text.push('@');
        text.push_str(kind.dir);
        for column in kind.columns {
            text.push(' ');
            text.push_str(column.name);
            text.push(':');
            text.push_str(column.ty.sql());
        }
        text.push(';');
    }
    // The joined views too, so that a catalog made before a view changed gets it again.
    for (name, body) in JOINED_VIEWS {
        text.push_str(name);
        text.push('=');
        text.push_str(body);
        text.push(';');
    }
    // And the catalog's own tables: a catalog made before a table was added (`run_system`)
    // gets it at its next writable open, and a read-only open asks for that first.
    text.push_str(crate::catalog::SCHEMA);
    text
}

/// A SQL string literal (single quotes doubled; DuckDB does not treat backslashes specially).
pub(crate) fn sql_string(text: &str) -> String {
    format!("'{}'", text.replace('\'', "''"))
}

/// A quoted SQL identifier.
pub(crate) fn ident(name: &str) -> String {
    format!("\"{}\"", name.replace('"', "\"\""))
}

/// Escapes DuckDB's glob characters in a literal path, so that a registry under a folder named
/// like `exp[1]` still globs its own runs only. Each becomes a one-character bracket (`[[]`):
/// a backslash escape would not do, since DuckDB splits paths at backslashes too.
pub(crate) fn glob_escape(path: &str) -> String {
    let mut out = String::with_capacity(path.len());
    for c in path.chars() {
        if matches!(c, '*' | '?' | '[') {
            out.push('[');
            out.push(c);
            out.push(']');
        } else {
            out.push(c);
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn literals_are_escaped() {
        assert_eq!(sql_string("it's"), "'it''s'");
        assert_eq!(ident("offset"), "\"offset\"");
        assert_eq!(glob_escape("/a[1]/b*?"), "/a[[]1]/b[*][?]");
    }

    #[test]
    fn empty_view_has_the_contract_columns() {
        let body = parquet_view_body(Path::new("/nowhere"), PARQUET_KINDS[0], false);
        assert!(
            body.starts_with("SELECT CAST(NULL AS VARCHAR) AS \"run_id\""),
            "{body}"
        );
        assert!(
            body.contains("CAST(NULL AS INTEGER) AS \"offset\""),
            "{body}"
        );
        assert!(body.ends_with("WHERE false"), "{body}");
        let with_files = parquet_view_body(Path::new("/r"), PARQUET_KINDS[0], true);
        assert!(
            with_files.starts_with(&body.replace("/nowhere", "/r"))
                && with_files.contains(" UNION ALL BY NAME SELECT * FROM read_parquet('/r/"),
            "the contract's typed columns first, the files by name: {with_files}"
        );
    }
}
