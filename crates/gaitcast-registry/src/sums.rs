//! Running sums of the `metrics` table, per (experiment, model, dataset, user, metric, class,
//! offset): the table `metric_sums` and the views over it, `metric_means` and `model_curves`.
//!
//! A curve averaged over every run (`SELECT model, "offset", avg(value) FROM run_metrics …`)
//! scans one row per run and offset: its cost grows with the history. The sums answer the same
//! question from a table whose size is the number of groups, whatever the number of runs:
//! indexing a run adds its file's rows to the sums (read from the file, not from `metrics`, so
//! the cost is the run's own), re-indexing or forgetting a run subtracts the rows it had, and
//! every bulk load (a rebuild, a snapshot, a fresh or upgraded catalog) computes them again
//! from `metrics`. Counts are exact; the sums are f64 additions in indexing order, so a mean
//! read here equals `avg(value)` over `run_metrics` to within rounding (a subtraction leaves
//! the rounding of the addition it undoes), and a rebuild recomputes them exactly.
//!
//! Groups follow `avg`: `rows` counts the rows, `values` the non-NULL values that `total` and
//! `total_sq` sum; a group whose rows are all gone is deleted.

use std::path::Path;

use duckdb::{Connection, params};

use crate::catalog::db_error;
use crate::error::Result;

/// The table, created with the catalog's other tables. No key: a group's columns may be NULL
/// (a file written before a column existed reads it as NULL), and groups are matched with
/// `IS NOT DISTINCT FROM`, as `GROUP BY` matches them.
pub(crate) const TABLE_SQL: &str = r#"
CREATE TABLE IF NOT EXISTS metric_sums (
    experiment VARCHAR,
    model VARCHAR,
    dataset VARCHAR,
    "user" VARCHAR,
    metric VARCHAR,
    class VARCHAR,
    "offset" INTEGER,
    "rows" BIGINT NOT NULL,
    "values" BIGINT NOT NULL,
    total DOUBLE NOT NULL,
    total_sq DOUBLE NOT NULL
);
"#;

/// The group columns, in the table's order.
const GROUP: [&str; 7] = [
    "experiment",
    "model",
    "dataset",
    "\"user\"",
    "metric",
    "class",
    "\"offset\"",
];

/// The `gaitcast_meta` key that says the sums were computed over the whole table at least once
/// (an upgraded catalog computes them on its first open for writing).
pub(crate) const FILLED_KEY: &str = "metric_sums";

/// `metric_means`: each group's mean and standard deviation over runs.
pub(crate) const METRIC_MEANS_VIEW: &str = r#"SELECT experiment, model, dataset, "user", metric,
    class, "offset", "rows", "values", CASE WHEN "values" > 0 THEN total / "values" END AS mean,
    CASE WHEN "values" > 1 THEN sqrt(greatest(total_sq - total * total / "values", 0)
    / ("values" - 1)) END AS sd FROM metric_sums"#;

/// `model_curves`: each model's mean per metric, class and offset over every experiment,
/// dataset and user: the number `avg(value)` over `run_metrics` gives for the same model,
/// metric, class and offset.
pub(crate) const MODEL_CURVES_VIEW: &str = r#"SELECT model, metric, class, "offset",
    sum("rows") AS "rows", sum("values") AS "values",
    CASE WHEN sum("values") > 0 THEN sum(total) / sum("values") END AS mean
    FROM metric_sums GROUP BY model, metric, class, "offset""#;

/// The groups of `source` (a `SELECT` of metrics rows): counts and sums, multiplied by `sign`.
fn groups_sql(source: &str, sign: i8) -> String {
    let group = GROUP.join(", ");
    format!(
        r#"SELECT {group}, {sign} * count(*) AS "rows", {sign} * count(value) AS "values",
        {sign} * coalesce(sum(value), 0) AS total,
        {sign} * coalesce(sum(value * value), 0) AS total_sq
        FROM ({source}) GROUP BY {group}"#
    )
}

/// The temporary table of one merge's groups.
const DELTA: &str = "gaitcast_sums_delta";

/// Adds the groups in [`DELTA`] to `metric_sums` (a group not there yet is inserted), removes
/// the groups left with no rows, and drops [`DELTA`].
fn merge_sql() -> String {
    let same = GROUP
        .iter()
        .map(|c| format!("s.{c} IS NOT DISTINCT FROM d.{c}"))
        .collect::<Vec<_>>()
        .join(" AND ");
    format!(
        r#"UPDATE metric_sums AS s SET "rows" = s."rows" + d."rows",
            "values" = s."values" + d."values", total = s.total + d.total,
            total_sq = s.total_sq + d.total_sq FROM {DELTA} AS d WHERE {same};
        INSERT INTO metric_sums SELECT d.* FROM {DELTA} AS d
            WHERE NOT EXISTS (SELECT 1 FROM metric_sums AS s WHERE {same});
        DELETE FROM metric_sums WHERE "rows" <= 0;
        DROP TABLE {DELTA};"#
    )
}

/// Adds the rows `select` reads (one run's metrics file, through the contract's columns).
/// Errors are DuckDB's message, for the caller to name the file.
pub(crate) fn add(conn: &Connection, select: &str) -> std::result::Result<(), String> {
    conn.execute_batch(&format!(
        "CREATE OR REPLACE TEMP TABLE {DELTA} AS {};\n{}",
        groups_sql(select, 1),
        merge_sql()
    ))
    .map_err(|error| error.to_string())
}

/// Subtracts the rows the run `run_id` has in `metrics` (before they are deleted).
pub(crate) fn subtract_run(conn: &Connection, db: &Path, run_id: &str) -> Result<()> {
    let what = format!("take the run {run_id} out of the metric sums");
    conn.execute(
        &format!(
            "CREATE OR REPLACE TEMP TABLE {DELTA} AS {}",
            groups_sql("SELECT * FROM metrics WHERE run_id = ?", -1)
        ),
        params![run_id],
    )
    .map_err(db_error(db, what.clone()))?;
    conn.execute_batch(&merge_sql()).map_err(db_error(db, what))
}

/// Computes every group again from the whole `metrics` table (after a bulk load, or on a
/// catalog that had no sums), and records that it did.
pub(crate) fn refill(conn: &Connection, db: &Path) -> Result<()> {
    conn.execute_batch(&format!(
        "DELETE FROM metric_sums;\nINSERT INTO metric_sums {};",
        groups_sql("SELECT * FROM metrics", 1)
    ))
    .map_err(db_error(db, "compute the metric sums"))?;
    crate::catalog::set_meta(conn, db, FILLED_KEY, "1")
}
