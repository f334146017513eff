//! Shared helpers of the integration tests under `tests/`.

use std::path::PathBuf;

/// The raw HuGaDB v1 folder beside the checkout (`../shared/datasets/hugadb-v1`), overridable
/// with `GAITCAST_HUGADB`. Tests that need it fail loudly when it is missing: CI always has it.
pub fn hugadb_dir() -> PathBuf {
    if let Ok(p) = std::env::var("GAITCAST_HUGADB") {
        return PathBuf::from(p);
    }
    // The checkout at run time (cargo test sets CARGO_MANIFEST_DIR for the test process), not
    // only at compile time: a build cache shared by several clones may hold a binary compiled
    // in another one.
    let root = PathBuf::from(
        std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_else(|| env!("CARGO_MANIFEST_DIR").into()),
    );
    root.join("../shared/datasets/hugadb-v1")
}

/// Reads `files.tsv` of the HuGaDB folder: file name → (n_samples, walking, up, down, standing).
pub fn hugadb_counts() -> anyhow::Result<Vec<(String, [usize; 5])>> {
    let text = std::fs::read_to_string(hugadb_dir().join("files.tsv"))?;
    let mut out = Vec::new();
    for line in text.lines().skip(1).filter(|l| !l.trim().is_empty()) {
        let cells: Vec<&str> = line.split('\t').collect();
        anyhow::ensure!(cells.len() == 7, "files.tsv line {line:?}");
        let mut n = [0usize; 5];
        for (i, c) in cells[2..7].iter().enumerate() {
            n[i] = c.trim().parse()?;
        }
        out.push((cells[0].to_string(), n));
    }
    Ok(out)
}
