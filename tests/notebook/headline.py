"""A gaitcast registry read from Python, while gaitcast may be writing it.

The catalog (registry/gaitcast.duckdb) belongs to the one process that writes it; DuckDB lets
no other process open it while that one does. This recipe never opens it: it reads the
registry's source of truth, the committed run folders' Parquet files, with an in-memory DuckDB
connection, and hands pandas the rows.

    python3 tests/notebook/headline.py [REGISTRY] [EXPERIMENT]

prints the headline's first figure, the mean macro AUROC at the current time (offset 0) per
model: each user's mean over seeds, then the mean over users (what `gaitcast quickstart`'s
headline and a report's per-user table show), and the users it averages.

Which runs are an experiment's is in registry/experiments/<name>.json (`runs`); a run counts
once its folder holds run.json with status "done" (a folder is committed whole, by one rename,
so a half-written run is never seen). Rows of another dataset (a `test-dataset`'s external
users) are left out, as the headline leaves them out.
"""

import json
import pathlib
import sys

import duckdb
import pandas as pd


def committed_runs(registry: pathlib.Path, experiment: str) -> list[tuple[pathlib.Path, dict]]:
    """The experiment's finished runs: (folder, run.json)."""
    side = json.loads((registry / "experiments" / f"{experiment}.json").read_text())
    out = []
    for run_id in side["runs"]:
        folder = registry / "runs" / run_id
        try:
            record = json.loads((folder / "run.json").read_text())
        except FileNotFoundError:
            continue  # pending or running: not committed yet
        if record.get("status") == "done":
            out.append((folder, record))
    return out


def metrics(registry: pathlib.Path, experiment: str) -> pd.DataFrame:
    """Every metric row of the experiment's finished runs, on their own dataset."""
    runs = committed_runs(registry, experiment)
    files = [str(f / "metrics.parquet") for f, _ in runs if (f / "metrics.parquet").is_file()]
    if not files:
        return pd.DataFrame()
    # A dataset's name is its folder's (what `gaitcast data import` writes in its manifest).
    own = pd.DataFrame(
        [(r["run_id"], pathlib.PurePath(r["dataset"]).name if r.get("dataset") else None)
         for _, r in runs],
        columns=["run_id", "own_dataset"],
    )
    con = duckdb.connect()  # in memory: never the writer's catalog
    con.register("own", own)
    return con.execute(
        "SELECT m.* FROM read_parquet(?, union_by_name = true) AS m JOIN own USING (run_id) "
        "WHERE m.dataset = own.own_dataset OR own.own_dataset IS NULL",
        [files],
    ).df()


def auroc_at_k(rows: pd.DataFrame) -> pd.DataFrame:
    """Mean macro AUROC at offset 0 per model: over each user's seeds, then over users."""
    at_k = rows[(rows["metric"] == "auroc") & (rows["class"] == "macro") & (rows["offset"] == 0)]
    per_user = at_k.groupby(["model", "user"])["value"].mean()
    return per_user.groupby("model").agg(mean_auroc="mean", users="count").reset_index()


def main() -> None:
    registry = pathlib.Path(sys.argv[1] if len(sys.argv) > 1 else "registry")
    experiment = sys.argv[2] if len(sys.argv) > 2 else "quick-hugadb"
    table = auroc_at_k(metrics(registry, experiment))
    for row in table.itertuples():
        print(f"{row.model}\t{row.mean_auroc:.17g}\t{row.users}")


if __name__ == "__main__":
    main()
