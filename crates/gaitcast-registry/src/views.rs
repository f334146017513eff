//! The SQL views: one per Parquet file kind, read straight from the run folders, and the
//! convenience views that join them with the `runs` table.
//!
//! The Parquet views glob `<root>/runs/[!.]*/<name>.parquet`: the `[!.]` keeps DuckDB out of the
//! `.tmp-*` folders that runs are still being written to (DuckDB's `*` matches a leading dot).
//! The root is written into the view as an absolute path when the registry is opened, so a
//! registry folder that was moved works again on its next open. DuckDB's `read_parquet` refuses
//! a glob that matches nothing, so a kind with no file yet gets an empty, typed `SELECT` with the
//! contract's columns instead, and the views are written again once a run brings the first file.
//! The kinds, their folders and their columns are [`crate::rows`]'s: the writers' contract.

use std::path::Path;

/// One Parquet file kind (its name, folder and columns): the contract of [`crate::rows`].
pub(crate) use crate::rows::Kind as ParquetKind;

/// The six Parquet kinds a run folder may hold, and the two of a suit evaluation folder, in
/// the order the views are written.
pub(crate) const PARQUET_KINDS: [&ParquetKind; 8] = crate::rows::KINDS;

/// The convenience views: each Parquet view joined with the run's identity from `runs`.
/// Columns the Parquet file already has (`experiment`, `model` in metrics) are not repeated.
pub(crate) const JOINED_VIEWS: [(&str, &str); 8] = [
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
    let empty = format!("SELECT {} WHERE false", columns.join(", "));
    if !has_files {
        return empty;
    }
    let glob = format!(
        "{}/{}/[!.]*/{}.parquet",
        glob_escape(&root.to_string_lossy()),
        kind.dir,
        kind.name
    );
    format!(
        "{empty} UNION ALL BY NAME SELECT * FROM read_parquet({}, union_by_name = true, hive_partitioning = false)",
        sql_string(&glob)
    )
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
