//! Path owners: the folders and files of a registry root and of a suit's state folder.
//!
//! Names that come from users or the wire (run ids, device names, model folders) are only
//! joined after [`is_safe_name`] accepted them; the methods that take such a name assume it was
//! checked (ids made by gaitcast always pass).

use std::path::{Path, PathBuf};

/// True for a name that is safe as one path segment: non-empty, at most 128 bytes, ASCII
/// letters, digits, `-`, `_` and `.`, not starting with a dot (so never `.`, `..` or a
/// temporary name).
pub fn is_safe_name(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= 128
        && !name.starts_with('.')
        && name
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || matches!(b, b'-' | b'_' | b'.'))
}

/// The layout of a registry root.
///
/// Drawn in ARCHITECTURE.md's *On disk*, the one drawing of the layout.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct RegistryLayout {
    root: PathBuf,
}

impl RegistryLayout {
    /// The catalog's file name.
    pub const DB_FILE: &'static str = "gaitcast.duckdb";
    /// The deployment log's file name.
    pub const DEPLOYMENT_LOG: &'static str = "deployments.jsonl";
    /// The model alias log's file name.
    pub const ALIAS_LOG: &'static str = "aliases.jsonl";
    /// The folder of complete run folders.
    pub const RUNS_DIR: &'static str = "runs";
    /// Where unfinished runs keep their training checkpoints.
    pub const CHECKPOINTS_DIR: &'static str = "checkpoints";
    /// The folder of experiment spec copies.
    pub const EXPERIMENTS_DIR: &'static str = "experiments";
    /// The folder of run claims.
    pub const CLAIMS_DIR: &'static str = "claims";
    /// The folder of queued specs.
    pub const QUEUE_DIR: &'static str = "queue";
    /// The folder of suit replays.
    pub const SUIT_EVALS_DIR: &'static str = "suit-evals";
    /// The folder of per-suit lab state.
    pub const SUITS_DIR: &'static str = "suits";
    /// The folder of the lab's root chain and timestamp statements.
    pub const TRUST_DIR: &'static str = "trust";
    /// The execution log's file name.
    pub const EXECUTIONS_LOG: &'static str = "executions.jsonl";
    /// The folder of Slurm submissions.
    pub const SLURM_DIR: &'static str = "slurm";
    /// The folder of what runs share (outside `runs/`, so no catalog walk lists it).
    pub const SHARED_DIR: &'static str = "shared";
    /// The file a complete run folder is marked by (written last).
    pub const RUN_JSON: &'static str = "run.json";
    /// The prefix of a run folder being written.
    pub const TMP_RUN_PREFIX: &'static str = ".tmp-";
    /// The folder of a run's trained model, inside its run folder.
    pub const RUN_MODEL_DIR: &'static str = "model";
    /// The file a complete suit replay folder is marked by.
    pub const EVAL_JSON: &'static str = "eval.json";

    /// The registry rooted at `root`.
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self { root: root.into() }
    }

    /// The root folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The DuckDB catalog file.
    pub fn db(&self) -> PathBuf {
        self.root.join(Self::DB_FILE)
    }

    /// The fresh catalog process `pid` builds during a rebuild, renamed over [`Self::db`] when
    /// complete (a dot-name, so nothing lists it).
    pub fn db_rebuild(&self, pid: u32) -> PathBuf {
        self.root.join(format!(".{}.rebuild-{pid}", Self::DB_FILE))
    }

    /// The append-only deployment log.
    pub fn deployment_log(&self) -> PathBuf {
        self.root.join(Self::DEPLOYMENT_LOG)
    }

    /// The append-only log of model aliases (`production` → a model id), every change kept.
    pub fn alias_log(&self) -> PathBuf {
        self.root.join(Self::ALIAS_LOG)
    }

    /// The lock held while a change is appended to the alias log.
    pub fn alias_lock(&self) -> PathBuf {
        self.root.join("aliases.lock")
    }

    /// The folder of experiment spec copies.
    pub fn experiments(&self) -> PathBuf {
        self.root.join(Self::EXPERIMENTS_DIR)
    }

    /// The append-only history of one experiment's versions (`experiments/<name>.history.jsonl`):
    /// every distinct spec the registry was given under that name, with when.
    pub fn experiment_history(&self, name: &str) -> PathBuf {
        self.experiments().join(format!("{name}.history.jsonl"))
    }

    /// The registry's copy of one experiment's declarations (`experiments/<name>.declared.jsonl`):
    /// append-only, the committed file beside the spec ([`declarations_beside`]) line for line.
    pub fn experiment_declarations(&self, name: &str) -> PathBuf {
        self.experiments().join(format!("{name}.declared.jsonl"))
    }

    /// The current claims of one experiment, with the runs each reads
    /// (`experiments/<name>.claims.json`), replaced whenever the experiment is recorded.
    pub fn experiment_claims(&self, name: &str) -> PathBuf {
        self.experiments().join(format!("{name}.claims.json"))
    }

    /// The folder of run folders.
    pub fn runs(&self) -> PathBuf {
        self.root.join(Self::RUNS_DIR)
    }

    /// A complete run's folder.
    pub fn run(&self, run_id: &str) -> PathBuf {
        self.runs().join(run_id)
    }

    /// A complete run's trained model (`runs/<run-id>/model/`).
    pub fn run_model(&self, run_id: &str) -> PathBuf {
        self.run(run_id).join(Self::RUN_MODEL_DIR)
    }

    /// The training checkpoints of unfinished runs, a folder per run.
    pub fn checkpoints(&self) -> PathBuf {
        self.root.join(Self::CHECKPOINTS_DIR)
    }

    /// Run `run_id`'s training checkpoints while it runs (removed when it ends).
    pub fn run_checkpoints(&self, run_id: &str) -> PathBuf {
        self.checkpoints().join(run_id)
    }

    /// The temporary folder process `pid` writes run `run_id` into before the rename.
    pub fn run_staging(&self, run_id: &str, pid: u32) -> PathBuf {
        self.runs()
            .join(format!("{}{run_id}-{pid}", Self::TMP_RUN_PREFIX))
    }

    /// The run id and pid of a staging folder's name, if it is one.
    pub fn parse_run_staging(name: &str) -> Option<(&str, u32)> {
        let rest = name.strip_prefix(Self::TMP_RUN_PREFIX)?;
        let (id, pid) = rest.rsplit_once('-')?;
        Some((id, pid.parse().ok()?))
    }

    /// The append-only log of run executions (start, commit, discard; host, pid): what was
    /// computed where, and how often.
    pub fn executions_log(&self) -> PathBuf {
        self.root.join(Self::EXECUTIONS_LOG)
    }

    /// The folder of Slurm submissions (manifest, batch script, task logs).
    pub fn slurm(&self) -> PathBuf {
        self.root.join(Self::SLURM_DIR)
    }

    /// The folder of run claims.
    pub fn claims(&self) -> PathBuf {
        self.root.join(Self::CLAIMS_DIR)
    }

    /// The claim file of one run.
    pub fn claim(&self, run_id: &str) -> PathBuf {
        self.claims().join(run_id)
    }

    /// The folder of queued specs.
    pub fn queue(&self) -> PathBuf {
        self.root.join(Self::QUEUE_DIR)
    }

    /// The folder of suit replays.
    pub fn suit_evals(&self) -> PathBuf {
        self.root.join(Self::SUIT_EVALS_DIR)
    }

    /// One suit replay's folder.
    pub fn suit_eval(&self, id: &str) -> PathBuf {
        self.suit_evals().join(id)
    }

    /// One suit replay's record (`suit-evals/<id>/eval.json`).
    pub fn suit_eval_json(&self, id: &str) -> PathBuf {
        self.suit_eval(id).join(Self::EVAL_JSON)
    }

    /// The temporary folder process `pid` writes suit replay `id` into before the rename (the
    /// same `.tmp-<id>-<pid>` form as a run's, so [`Self::parse_run_staging`] reads it too).
    pub fn suit_eval_staging(&self, id: &str, pid: u32) -> PathBuf {
        self.suit_evals()
            .join(format!("{}{id}-{pid}", Self::TMP_RUN_PREFIX))
    }

    /// The folder of what runs share (day-0 models, ...).
    pub fn shared(&self) -> PathBuf {
        self.root.join(Self::SHARED_DIR)
    }

    /// The store of shared day-0 models of the self-labelling runs (one folder per key).
    pub fn shared_day0(&self) -> PathBuf {
        self.shared().join("day0")
    }

    /// The store of shared later-day trainings of the self-labelling runs (one folder per key).
    pub fn shared_days(&self) -> PathBuf {
        self.shared().join("days")
    }

    /// The folder of per-suit lab state.
    pub fn suits(&self) -> PathBuf {
        self.root.join(Self::SUITS_DIR)
    }

    /// The lab's state for one suit.
    pub fn suit(&self, device: &str) -> PathBuf {
        self.suits().join(device)
    }

    /// The bundle bytes last published to a suit (served to late joiners).
    pub fn suit_current_bundle(&self, device: &str) -> PathBuf {
        self.suit(device).join("current.bundle")
    }

    /// The last bundle sequence number issued to a suit (a decimal integer, replaced
    /// atomically); outside the catalog, so a rebuild never resets it.
    pub fn suit_sequence(&self, device: &str) -> PathBuf {
        self.suit(device).join("sequence")
    }

    /// The lock taken while a suit's next sequence number is issued.
    pub fn suit_sequence_lock(&self, device: &str) -> PathBuf {
        self.suit(device).join("sequence.lock")
    }

    /// The suit's enrolled public key (`gaitcast keys enroll`): the only key whose signature
    /// makes the lab record an ack as accepted.
    pub fn suit_public_key(&self, device: &str) -> PathBuf {
        self.suit(device).join("suit.pub")
    }

    /// The lab's trust folder: `roots/`, `timestamp.json`, `counter`.
    pub fn trust(&self) -> PathBuf {
        self.root.join(Self::TRUST_DIR)
    }

    /// The folder of every root the lab signed, `<version>.json`, never removed (suits walk
    /// the chain from the version they have).
    pub fn trust_roots(&self) -> PathBuf {
        self.trust().join("roots")
    }

    /// Root number `version`.
    pub fn trust_root(&self, version: u64) -> PathBuf {
        self.trust_roots().join(format!("{version}.json"))
    }

    /// The newest timestamp statement the lab issued.
    pub fn trust_timestamp(&self) -> PathBuf {
        self.trust().join("timestamp.json")
    }

    /// The timestamp counter's lock (statements are numbered one at a time).
    pub fn trust_lock(&self) -> PathBuf {
        self.trust().join("timestamp.lock")
    }
}

/// The layout of a suit's state folder.
///
/// Drawn in ARCHITECTURE.md's *On disk*, the one drawing of the layout.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SuitLayout {
    root: PathBuf,
}

impl SuitLayout {
    /// The pointer file's name.
    pub const CURRENT: &'static str = "current.json";
    /// The file of the highest accepted sequence number.
    pub const SEQUENCE: &'static str = "sequence.json";
    /// The trusted root document (root mode).
    pub const ROOT: &'static str = "root.json";
    /// The last accepted timestamp statement (root mode).
    pub const TIMESTAMP: &'static str = "timestamp.json";
    /// The lab CA's revocation list the suit's TLS connections check (root mode with TLS).
    pub const CRL: &'static str = "crl.pem";
    /// The folder of installed models.
    pub const MODELS_DIR: &'static str = "models";
    /// The staging folder.
    pub const STAGING_DIR: &'static str = "staging";
    /// A bundle's file name inside its model folder.
    pub const BUNDLE_FILE: &'static str = "bundle";

    /// The suit state rooted at `root`.
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self { root: root.into() }
    }

    /// The root folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// The pointer to the served model.
    pub fn current(&self) -> PathBuf {
        self.root.join(Self::CURRENT)
    }

    /// The folder of installed models.
    pub fn models(&self) -> PathBuf {
        self.root.join(Self::MODELS_DIR)
    }

    /// The highest bundle sequence number the suit accepted: lower or equal ones are refused.
    pub fn sequence(&self) -> PathBuf {
        self.root.join(Self::SEQUENCE)
    }

    /// The root the suit trusts now (replaced atomically at every accepted update).
    pub fn root_doc(&self) -> PathBuf {
        self.root.join(Self::ROOT)
    }

    /// The last timestamp statement the suit accepted: its counter is the floor for the next.
    pub fn timestamp_doc(&self) -> PathBuf {
        self.root.join(Self::TIMESTAMP)
    }

    /// The revocation list the suit's TLS connections check, each at its handshake: the newest
    /// one the lab's CA signed that reached the suit.
    pub fn crl(&self) -> PathBuf {
        self.root.join(Self::CRL)
    }

    /// The folder name (relative to the root) of the model whose bundle has this sha256.
    pub fn model_folder(sha256_hex: &str) -> String {
        let short = sha256_hex.get(..16).unwrap_or(sha256_hex);
        format!("{}/{short}", Self::MODELS_DIR)
    }

    /// A folder relative to the root, as stored in `current.json`; `None` unless it is
    /// `models/<safe name>` (a pointer file cannot send the suit elsewhere).
    pub fn resolve_model_folder(&self, folder: &str) -> Option<PathBuf> {
        let (dir, name) = folder.split_once('/')?;
        (dir == Self::MODELS_DIR && is_safe_name(name)).then(|| self.models().join(name))
    }

    /// The staging folder called `name`.
    pub fn staging(&self, name: &str) -> PathBuf {
        self.root.join(Self::STAGING_DIR).join(name)
    }
}

/// The committed declaration file beside an experiment spec: `<dir>/<stem>.declared.jsonl` for
/// `<dir>/<stem>.yaml`. It travels with a clone; the registry keeps a copy.
pub fn declarations_beside(spec: &Path) -> PathBuf {
    let stem = spec
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    spec.with_file_name(format!("{stem}.declared.jsonl"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn safe_names() {
        for good in ["p01", "suit-7", "a_b.c", "f03ec72304f8f829"] {
            assert!(is_safe_name(good), "{good}");
        }
        for bad in [
            "",
            ".",
            "..",
            ".tmp-x",
            "a/b",
            "a\\b",
            "é",
            &"x".repeat(129),
        ] {
            assert!(!is_safe_name(bad), "{bad}");
        }
    }

    #[test]
    fn shared_day0_is_under_the_root() {
        let layout = RegistryLayout::new("/r");
        assert_eq!(layout.shared_day0(), Path::new("/r/shared/day0"));
        assert_eq!(layout.shared_days(), Path::new("/r/shared/days"));
    }

    #[test]
    fn staging_names_round_trip() {
        let layout = RegistryLayout::new("/r");
        let staged = layout.run_staging("abc123", 42);
        assert_eq!(staged, Path::new("/r/runs/.tmp-abc123-42"));
        let name = staged.file_name().and_then(|n| n.to_str()).expect("name");
        assert_eq!(
            RegistryLayout::parse_run_staging(name),
            Some(("abc123", 42))
        );
        assert_eq!(RegistryLayout::parse_run_staging("abc123"), None);
        let eval = layout.suit_eval_staging("e1", 7);
        assert_eq!(eval, Path::new("/r/suit-evals/.tmp-e1-7"));
        assert_eq!(
            RegistryLayout::parse_run_staging(".tmp-e1-7"),
            Some(("e1", 7))
        );
        assert_eq!(layout.claim("abc"), Path::new("/r/claims/abc"));
        assert_eq!(layout.queue(), Path::new("/r/queue"));
        assert_eq!(
            layout.db_rebuild(9),
            Path::new("/r/.gaitcast.duckdb.rebuild-9")
        );
        assert_eq!(RegistryLayout::parse_run_staging(".tmp-abc-x"), None);
    }

    #[test]
    fn a_pointer_cannot_leave_the_models_folder() {
        let suit = SuitLayout::new("/s");
        assert_eq!(
            suit.resolve_model_folder("models/0123abcd"),
            Some(PathBuf::from("/s/models/0123abcd"))
        );
        for bad in [
            "../etc",
            "models/..",
            "models/../x",
            "staging/x",
            "models/a/b",
            "/etc",
        ] {
            assert_eq!(suit.resolve_model_folder(bad), None, "{bad}");
        }
        assert_eq!(
            SuitLayout::model_folder("0123456789abcdef0123"),
            "models/0123456789abcdef"
        );
    }
}
