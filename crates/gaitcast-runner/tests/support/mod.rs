//! What the runner's tests on real recordings share: where HuGaDB is, and a small import of a
//! few of its files into a test folder.

#![allow(dead_code)]

use std::path::{Path, PathBuf};

use gaitcast_data::hugadb::{self, ImportOptions};

/// Per participant (01, 02, 03) one recording with stair ascent and one with stair descent;
/// tests of two participants take the first four.
pub const FILES: [&str; 6] = [
    "HuGaDB_v1_various_01_04.txt",
    "HuGaDB_v1_various_01_05.txt",
    "HuGaDB_v1_various_02_01.txt",
    "HuGaDB_v1_various_02_05.txt",
    "HuGaDB_v1_various_03_00.txt",
    "HuGaDB_v1_various_03_02.txt",
];

/// The raw HuGaDB folder beside the checkout (`GAITCAST_HUGADB` overrides it).
pub fn hugadb_dir() -> PathBuf {
    if let Ok(p) = std::env::var("GAITCAST_HUGADB") {
        return PathBuf::from(p);
    }
    PathBuf::from(
        std::env::var_os("CARGO_MANIFEST_DIR").unwrap_or_else(|| env!("CARGO_MANIFEST_DIR").into()),
    )
    .join("../../../shared/datasets/hugadb-v1")
}

/// Copies `files` (each passed through `edit` with its name) into `root/raw` and imports them
/// with the default options as `root/data/hugadb-v1`.
pub fn import_with(root: &Path, files: &[&str], edit: &dyn Fn(&str, String) -> String) {
    let src = root.join("raw");
    std::fs::create_dir_all(&src).expect("mkdir raw");
    for f in files {
        let text = std::fs::read_to_string(hugadb_dir().join(f))
            .unwrap_or_else(|e| panic!("read the real recording {f}: {e}"));
        std::fs::write(src.join(f), edit(f, text)).expect("write the copy");
    }
    let report = hugadb::import_dir(
        &src,
        &root.join("data/hugadb-v1"),
        "hugadb-v1",
        &ImportOptions::default(),
        &mut |_, _, _| {},
    )
    .expect("imports");
    assert!(report.errors.is_empty(), "{:?}", report.errors);
}

/// [`import_with`], the files unchanged.
pub fn import(root: &Path, files: &[&str]) {
    import_with(root, files, &|_, text| text);
}
