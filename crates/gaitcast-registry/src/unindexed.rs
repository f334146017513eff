//! Complete run folders the catalog does not know yet (a run that finished while the catalog
//! was busy): queries joining `runs` would silently miss them until `gaitcast registry index`.

use gaitcast_layout::RegistryLayout;

use crate::Registry;

impl Registry {
    /// How many run folders under `runs/` the catalog does not hold (0 when it holds them all,
    /// or when `runs/` cannot be read).
    ///
    /// Constant in the number of runs where the file system counts a folder's subfolders in
    /// its link count (ext4 up to 65,000 subfolders, XFS, tmpfs: `nlink` = 2 + subfolders):
    /// when `runs/` has no more subfolders than the catalog has runs, no complete folder can be
    /// missing, and nothing is listed. Constant too while `runs/` is unchanged since the last
    /// [`Registry::index_new`] (or rebuild) stored its listing stamp. Otherwise (runs added
    /// since and dot-folders beside them, or a file system that reports 1) the folders are
    /// listed and counted.
    pub fn unindexed_run_folders(&self) -> i64 {
        let layout = RegistryLayout::new(self.root());
        let Ok(meta) = std::fs::metadata(layout.runs()) else {
            return 0;
        };
        let indexed = self.query("SELECT count(*) FROM runs").ok().and_then(|r| {
            r.rows
                .first()
                .and_then(|row| row.first())
                .and_then(|v| v.as_i64())
        });
        if let (Some(subfolders), Some(indexed)) = (counted_subfolders(&meta), indexed)
            && subfolders <= indexed
        {
            return 0;
        }
        // Where the link count says nothing (ext4 sets it to 1 past 65,000 subfolders): the
        // listing unchanged since the last index or load that walked it, which indexed every
        // folder it could (those it could not, it reported).
        if self.listing(RegistryLayout::RUNS_DIR).1 {
            return 0;
        }
        let Ok(entries) = std::fs::read_dir(layout.runs()) else {
            return 0;
        };
        let folders = entries
            .flatten()
            .filter(|e| !e.file_name().to_string_lossy().starts_with('.'))
            .count() as i64;
        (folders - indexed.unwrap_or(folders)).max(0)
    }
}

/// The number of subfolders a folder's link count says it has, where the file system keeps
/// that count (a link count of 2 or more); `None` where it does not (1, or not Unix).
fn counted_subfolders(meta: &std::fs::Metadata) -> Option<i64> {
    #[cfg(unix)]
    {
        use std::os::unix::fs::MetadataExt;
        let links = i64::try_from(meta.nlink()).ok()?;
        (links >= 2).then_some(links - 2)
    }
    #[cfg(not(unix))]
    {
        let _ = meta;
        None
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn folders_the_catalog_does_not_hold_are_counted() {
        let dir = tempfile::tempdir().expect("tempdir");
        let root = dir.path().join("reg");
        let reg = Registry::open(&root).expect("opens");
        let layout = RegistryLayout::new(&root);
        assert_eq!(reg.unindexed_run_folders(), 0);
        std::fs::create_dir_all(layout.run("a1")).expect("mkdir");
        std::fs::create_dir_all(layout.run("b2")).expect("mkdir");
        std::fs::create_dir_all(layout.run_staging("c3", 7)).expect("mkdir");
        // Two complete-looking folders, none in the catalog; a staging folder does not count.
        assert_eq!(reg.unindexed_run_folders(), 2);
    }
}
