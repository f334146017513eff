//! The trainings of the self-labelling days, each computed once and shared by every run that
//! needs it: the day-0 model of a new user, and every later day whose training inputs two runs
//! have in common.
//!
//! # Why day 0 can be shared
//!
//! Day 0 of a self-labelling run ([`crate::execute`]) trains from scratch on the *other* users'
//! sequences only, with the validation split of those users drawn from the plan's seed; no
//! sequence of the new user, no label of an arm and nothing of the ordering has been added yet,
//! and with `update: fine-tune` day 0 is still a training from scratch. So the day-0 model of
//! one new user is the same computation for every arm, every ordering, either update rule and
//! any number of days: with six orderings and three arms it used to be trained 18 times. The
//! ordering only decides which of the new user's sequences day 0 *scores* and labels, which each
//! run still does itself.
//!
//! # Day 0 from a cross-validation run
//!
//! A leave-one-user-out run that holds out the new user trains the same thing: from scratch,
//! on the other users' sequences in the dataset's order, with its validation split drawn from
//! them by its seed. When the registry has such a run done with the same recipe, seed, window,
//! features, dataset content and code version ([`cross_validation_inputs`] equal to
//! [`day0_inputs`]), day 0 takes its model and log instead of training again, and commits them
//! to the store like a trained day 0 (its manifest names the run). `paper-target-window`'s TCN
//! stands in for every day 0 of `paper-self-labelling` this way (same recipe, seed 0).
//!
//! # When a later day can be shared
//!
//! Day `d ≥ 1` trains on the same other users and validation split as day 0, plus the new
//! user's sequences tested on days `0..d`, in that order, each with labels that depend on the
//! arm only: the truth (`ground-truth`), or the estimates at δ of the model of the day that
//! tested it (`self-label`), kept where their probability reaches the threshold
//! (`thresholded`) or where the truth has a walking label (`self-label-walking`). δ is an
//! offset, or `day0-validation` (chosen by the day-0 model, which its key names). With `update: fine-tune` it also starts from day `d − 1`'s model with the
//! fine-tune's epochs and learning rate. Its inputs ([`day_trainings`]) are exactly that:
//!
//! ```text
//! { days-format, day0: <day-0 key>,
//!   added: [ { sequence: <the sequence's id, from the plan's day groups>,
//!              labels: "truth" | { model: <key of the day that labelled it>, delta[, threshold | only] } }, … ],
//!   fine-tune: null | { model: <key of day d − 1>, epochs, lr } }
//! ```
//!
//! The day-0 key already holds the dataset fingerprint, the new user, the model, window, seed,
//! validation rule and code version, and a labelling model is named by its own key, so two
//! runs get the same key only when every input of the training is the same. Orderings that
//! begin with the same group share day 1 in every arm (orderings 0 = (0, 1, 2) and
//! 1 = (0, 2, 1)); the ground-truth arm's days do not depend on δ or the threshold; the
//! self-label and thresholded arms differ from day 1 on (their labels differ); day 2 of three
//! days adds two groups in an order only one ordering has. `paper-self-labelling` on HuGaDB:
//! 504 trainings planned, 350 with day 0 shared, 266 distinct.
//!
//! # Identity
//!
//! [`day0_inputs`] is the run's resolved config (see `gaitcast_spec::plan`) with what day 0 does
//! not read taken out — the protocol's arm, ordering, δ, threshold, update, days and
//! sequences per day, the stored predictions, the external test dataset and the model's name —
//! and the new user and the validation rule of the days kept. Its key is
//!
//! ```text
//! sha256( "gaitcast-day0\0" ‖ len ‖ canonical JSON of the inputs
//!                           ‖ len ‖ dataset fingerprint ‖ len ‖ code version )
//! key = the first 32 hex digits
//! ```
//!
//! so another seed, user, model parameter, window, feature set, dataset content or code version
//! is another model, and two experiments asking for the same day 0 share it. A later day's key
//! is `sha256("gaitcast-day\0" ‖ len ‖ canonical JSON of its inputs)`, first 32 hex digits.
//!
//! # On disk
//!
//! ```text
//! registry/shared/day0/<key>/model/              the fitted model (Predictor::save)
//! registry/shared/day0/<key>/train_log.parquet   its training log (the registry's row contract)
//! registry/shared/day0/<key>/day0.json           key, inputs, sha256 of every file; written last
//! registry/shared/day0/.tmp-<key>-<pid>/         while being written
//! registry/shared/day0/.damaged-<key>-<pid>/     a folder that failed its check, kept for a look
//! registry/claims/day0-<key>                     who is training it (a lease, as for runs)
//! registry/shared/days/<key>/…, day.json         a later day's training, the same contract
//! registry/claims/day-<key>                      who is training that
//! ```
//!
//! A folder is committed whole (`commit_dir`) while its trainer holds the claim, like a run
//! folder. A reader trusts it only when every file the manifest lists has the sha256 recorded
//! at commit and the model loads; a missing, damaged or unreadable folder is moved aside (under
//! the claim, so no worker moves aside what another just committed) and the model trained
//! again. A worker that finds the claim held by a live worker waits for its folder; a dead
//! worker's lease goes stale and the next one takes it over.
//!
//! A model that was loaded predicts exactly what it predicted before saving (the models crate's
//! contract), so a run that reuses a shared training writes the same rows as one that trained
//! it (`tests/self_labelling.rs` checks the Parquet files byte for byte).

use crate::claims;
use crate::error::RunnerError;
use crate::results::{TrainLogRow, rows_error};
use crate::runner::layout_error;
use gaitcast_layout::{RegistryLayout, fs};
use gaitcast_models::Predictor;
use gaitcast_registry::rows;
use gaitcast_spec::{Arm, RunPlan, RunProtocol, Update};
use serde::{Deserialize, Serialize};
use serde_json::{Value as Json, json};
use sha2::{Digest, Sha256};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Version of [`day0_inputs`]' format; part of every key.
pub const DAY0_FORMAT: u32 = 1;

/// Version of a later day's inputs ([`day_trainings`]); part of every later day's key.
///
/// 2: the added sequences are named by id (the plan's day groups), not by their position in
/// the user's sorted list, so no day model of another grouping rule is ever reused.
pub const DAYS_FORMAT: u32 = 2;

/// Hex digits of a day-0 key.
pub const KEY_LEN: usize = 32;

const MANIFEST: &str = "day0.json";
/// A later day's manifest (the same contract as `day0.json`).
const DAY_MANIFEST: &str = "day.json";
const MODEL_DIR: &str = "model";
const LOG_FILE: &str = "train_log.parquet";

/// What the day-0 model of `plan` depends on, or `None` when `plan` is not a self-labelling
/// run. `dataset` is the dataset's name (the validation split keys users by it).
pub fn day0_inputs(plan: &RunPlan, dataset: &str) -> Option<Json> {
    let RunProtocol::SelfLabellingDays { external, .. } = plan.protocol else {
        return None;
    };
    // How the days validate (a split of the other users, drawn once): a different rule would
    // be a different day 0.
    let validation = plan
        .config
        .get("protocol")
        .and_then(|p| p.get("self-labelling-days"))
        .and_then(|d| d.get("validation-from"))
        .cloned()
        .unwrap_or(Json::Null);
    let mut inputs = training_inputs(&plan.config, dataset, validation)?;
    if external && let Json::Object(m) = &mut inputs {
        // New users of the test dataset: day 0 trains on every user of the dataset, whichever
        // the new user is, so one day 0 serves them all.
        m.insert("fold".into(), Json::from("all-users"));
    }
    Some(inputs)
}

/// The day-0 inputs a cross-validation run's training equals, from its resolved `config`, or
/// `None` when it is not a leave-one-user-out run. Such a run trains from scratch on every
/// user but its test user, in the dataset's order, with the validation split drawn from those
/// users by its seed (`validation_split` over the same sequences): exactly what day 0 of that
/// user as the new user trains (other users only, split drawn once, `other-users-fixed`), so a
/// finished run of the same recipe and seed stands in for it ([`Day0Store::obtain`]).
pub fn cross_validation_inputs(config: &Json, dataset: &str) -> Option<Json> {
    if config.get("protocol").and_then(Json::as_str) != Some("cross-validation")
        || config.get("fold")?.get("leave-one-user-out").is_none()
    {
        return None;
    }
    training_inputs(config, dataset, Json::from(OTHER_USERS_FIXED))
}

/// The self-labelling days' validation rule (`gaitcast_spec::plan`'s `validation-from`).
const OTHER_USERS_FIXED: &str = "other-users-fixed";

/// Every resolved field a from-scratch training of the other users reads.
fn training_inputs(config: &Json, dataset: &str, validation: Json) -> Option<Json> {
    let config = config.as_object()?;
    let mut m = serde_json::Map::new();
    m.insert("day0-format".into(), Json::from(DAY0_FORMAT));
    m.insert("dataset-name".into(), Json::from(dataset));
    // The others (protocol, store-predictions, test-dataset) change only what is done after
    // the training or with its model.
    for key in ["format", "dataset", "window", "seed", "fold"] {
        if let Some(v) = config.get(key) {
            m.insert(key.into(), v.clone());
        }
    }
    let mut model = config.get("model")?.clone();
    if let Json::Object(fields) = &mut model {
        // The model's name in the spec is a label; its parameters are what trains.
        fields.remove("name");
    }
    m.insert("model".into(), model);
    m.insert("validation-from".into(), validation);
    Some(Json::Object(m))
}

/// The key of day-0 inputs on a dataset with a code version (see the module docs).
pub fn day0_key(inputs: &Json, fingerprint: &str, code_version: &str) -> String {
    let mut h = Sha256::new();
    h.update(b"gaitcast-day0\0");
    let text = gaitcast_spec::plan::canonical_string(inputs);
    for part in [
        text.as_bytes(),
        fingerprint.as_bytes(),
        code_version.as_bytes(),
    ] {
        h.update((part.len() as u64).to_le_bytes());
        h.update(part);
    }
    hex::encode(h.finalize())[..KEY_LEN].to_string()
}

/// The key of a later day's inputs ([`day_trainings`]): the day-0 key in them already holds
/// the dataset fingerprint and the code version.
pub fn day_key(inputs: &Json) -> String {
    let mut h = Sha256::new();
    h.update(b"gaitcast-day\0");
    let text = gaitcast_spec::plan::canonical_string(inputs);
    h.update((text.len() as u64).to_le_bytes());
    h.update(text.as_bytes());
    hex::encode(h.finalize())[..KEY_LEN].to_string()
}

/// One training of a self-labelling run: its day, its key and what the key hashes.
#[derive(Debug, Clone, PartialEq)]
pub struct DayTraining {
    pub day: usize,
    pub key: String,
    pub inputs: Json,
}

/// The training of every day of `plan`, day 0 first, on a dataset with `fingerprint` computed
/// with `code_version`; `None` when `plan` is not a self-labelling run. Two runs share a day's
/// training exactly when its key is the same (see the module docs for what goes in).
///
/// This is the one description of what a day adds: [`crate::execute`] trains under these keys
/// and adds the sequences named here (the same permutation, the same groups), and the plan's
/// count of distinct trainings ([`trainings`]) counts these keys.
pub fn day_trainings(
    plan: &RunPlan,
    dataset: &str,
    fingerprint: &str,
    code_version: &str,
) -> Option<Vec<DayTraining>> {
    let RunProtocol::SelfLabellingDays {
        days,
        groups,
        ordering,
        arm,
        update,
        ..
    } = &plan.protocol
    else {
        return None;
    };
    let inputs = day0_inputs(plan, dataset)?;
    let key0 = day0_key(&inputs, fingerprint, code_version);
    let mut out = vec![DayTraining {
        day: 0,
        key: key0.clone(),
        inputs,
    }];
    let order = crate::execute::permutation(*days, *ordering);
    let mut added: Vec<Json> = Vec::new();
    for day in 1..*days {
        let previous = out[day - 1].key.clone();
        // The sequences day − 1 tested join today's training set, labelled by the arm (with
        // the estimates of day − 1's model for the self-labelling arms).
        let group = groups.get(*order.get(day - 1)?)?;
        for id in group {
            // δ as the arm's rule says (an offset, or `day0-validation`: a function of the
            // day-0 model, whose key is in `day0`).
            let labels = match arm {
                Arm::GroundTruth => Json::from("truth"),
                Arm::Unlabelled => Json::from("none"),
                Arm::SelfLabel { delta } => {
                    json!({ "model": previous, "delta": delta.to_json() })
                }
                Arm::SelfLabelWalking { delta } => json!({
                    "model": previous,
                    "delta": delta.to_json(),
                    "only": "walking-labelled",
                }),
                Arm::Thresholded { delta, threshold } => json!({
                    "model": previous,
                    "delta": delta.to_json(),
                    "threshold": threshold,
                }),
            };
            added.push(json!({ "sequence": id, "labels": labels }));
        }
        // A retrain starts from scratch: what it starts from is not an input.
        let start = match update {
            Update::Retrain => Json::Null,
            Update::FineTune {
                epochs,
                lr,
                keep_last: false,
            } => json!({ "model": previous, "epochs": epochs, "lr": lr }),
            Update::FineTune {
                epochs,
                lr,
                keep_last: true,
            } => json!({ "model": previous, "epochs": epochs, "lr": lr, "keep": "last" }),
        };
        let inputs = json!({
            "days-format": DAYS_FORMAT,
            "day0": key0,
            "added": added,
            "fine-tune": start,
        });
        out.push(DayTraining {
            day,
            key: day_key(&inputs),
            inputs,
        });
    }
    Some(out)
}

/// How many trainings a set of plans asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Trainings {
    /// One per cross-validation run, one per day of a self-labelling run.
    pub planned: usize,
    /// With only day 0 shared (one per distinct day-0 key).
    pub day0_shared: usize,
    /// Each distinct training once (cross-validation runs count one each).
    pub distinct: usize,
}

/// The trainings of `plans`, by planning ([`day_trainings`]'s keys; the fingerprint and code
/// version are the same for one experiment's plans, so they are left out here).
pub fn trainings(plans: &[RunPlan], dataset: &str) -> Trainings {
    let mut day0 = std::collections::BTreeSet::new();
    let mut all = std::collections::BTreeSet::new();
    let mut t = Trainings::default();
    let mut later = 0;
    for plan in plans {
        match day_trainings(plan, dataset, "", "") {
            Some(days) => {
                t.planned += days.len();
                later += days.len().saturating_sub(1);
                for d in days {
                    if d.day == 0 {
                        day0.insert(d.key.clone());
                    }
                    all.insert(d.key);
                }
            }
            None => {
                t.planned += 1;
                later += 1;
            }
        }
    }
    let cross_validation = plans
        .iter()
        .filter(|p| matches!(p.protocol, RunProtocol::CrossValidation))
        .count();
    t.day0_shared = day0.len() + later;
    t.distinct = all.len() + cross_validation;
    t
}

/// What `day0.json` (and a later day's `day.json`) holds.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Manifest {
    key: String,
    /// The day trained (0 in folders written before later days were shared).
    #[serde(default)]
    day: usize,
    inputs: Json,
    dataset_fingerprint: String,
    code_version: String,
    /// Path below the folder (`/`-separated) → sha256 (hex) of the file's bytes.
    files: BTreeMap<String, String>,
    trained_at: String,
    host: String,
    /// The cross-validation run whose model and log these are, when one stood in for the
    /// training ([`cross_validation_inputs`]).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    from_run: Option<String>,
}

/// How a run got a day's model.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Source {
    /// Trained by this run (and shared, unless the commit was said to fail).
    Trained,
    /// Loaded from the registry, trained by an earlier run.
    Reused,
    /// A finished cross-validation run's model: the same training (see
    /// [`cross_validation_inputs`]); shared from it for the next run.
    FromRun,
}

/// A fitted day-0 model with its training log.
pub type Fitted = (Predictor, Vec<TrainLogRow>);

/// The registry's store of shared day-0 models.
#[derive(Debug, Clone)]
pub struct Day0Store {
    layout: RegistryLayout,
    fingerprint: String,
    code_version: String,
    /// How often a worker waiting for another's training looks again.
    poll: Duration,
}

/// The result of looking at a committed folder.
enum Found {
    Missing,
    Valid(Box<Fitted>),
    Damaged(String),
}

fn sha256_file(path: &Path) -> Result<String, RunnerError> {
    let bytes = std::fs::read(path).map_err(|e| RunnerError::io(path, e))?;
    Ok(hex::encode(Sha256::digest(&bytes)))
}

/// Every file below `dir`, as `/`-separated relative paths.
fn files_below(dir: &Path, prefix: &str, out: &mut Vec<String>) -> Result<(), RunnerError> {
    let entries = std::fs::read_dir(dir).map_err(|e| RunnerError::io(dir, e))?;
    for e in entries {
        let e = e.map_err(|e| RunnerError::io(dir, e))?;
        let name = e.file_name().to_string_lossy().into_owned();
        let rel = if prefix.is_empty() {
            name.clone()
        } else {
            format!("{prefix}/{name}")
        };
        let kind = e
            .file_type()
            .map_err(|err| RunnerError::io(e.path(), err))?;
        if kind.is_dir() {
            files_below(&e.path(), &rel, out)?;
        } else {
            out.push(rel);
        }
    }
    Ok(())
}

impl Day0Store {
    /// The store of the registry at `layout`, for runs on a dataset with `fingerprint` computed
    /// with `code_version`.
    pub fn new(layout: RegistryLayout, fingerprint: &str, code_version: &str) -> Self {
        Self {
            layout,
            fingerprint: fingerprint.to_string(),
            code_version: code_version.to_string(),
            poll: Duration::from_millis(500),
        }
    }

    /// `registry/shared/day0`.
    pub fn dir(&self) -> PathBuf {
        self.layout.shared_day0()
    }

    /// `registry/shared/days`: the shared trainings of the days after day 0.
    pub fn days_dir(&self) -> PathBuf {
        self.layout.shared_days()
    }

    /// The committed folder of the day-0 model `key`.
    pub fn folder(&self, key: &str) -> PathBuf {
        self.dir().join(key)
    }

    /// The committed folder of a day's training.
    pub fn day_folder(&self, day: usize, key: &str) -> PathBuf {
        self.slot_dir(day).join(key)
    }

    /// The key of day-0 inputs ([`day0_inputs`]) on this store's dataset and code version.
    pub fn key(&self, inputs: &Json) -> String {
        day0_key(inputs, &self.fingerprint, &self.code_version)
    }

    /// Every day's training of `plan` on this store's dataset and code version
    /// ([`day_trainings`]).
    pub fn trainings(&self, plan: &RunPlan, dataset: &str) -> Option<Vec<DayTraining>> {
        day_trainings(plan, dataset, &self.fingerprint, &self.code_version)
    }

    /// Whether a folder of this training is committed (not checked: that is done on use).
    pub fn has(&self, t: &DayTraining) -> bool {
        self.day_folder(t.day, &t.key)
            .join(Self::manifest(t.day))
            .is_file()
    }

    fn slot_dir(&self, day: usize) -> PathBuf {
        if day == 0 {
            self.dir()
        } else {
            self.days_dir()
        }
    }

    fn manifest(day: usize) -> &'static str {
        if day == 0 { MANIFEST } else { DAY_MANIFEST }
    }

    fn claim_id(day: usize, key: &str) -> String {
        if day == 0 {
            format!("day0-{key}")
        } else {
            format!("day-{key}")
        }
    }

    /// Reads and checks the committed folder of a day's training.
    fn look(&self, day: usize, key: &str) -> Found {
        let dir = self.day_folder(day, key);
        let manifest_path = dir.join(Self::manifest(day));
        if !dir.exists() {
            return Found::Missing;
        }
        let text = match std::fs::read_to_string(&manifest_path) {
            Ok(t) => t,
            Err(e) => return Found::Damaged(format!("{}: {e}", manifest_path.display())),
        };
        let manifest: Manifest = match serde_json::from_str(&text) {
            Ok(m) => m,
            Err(e) => return Found::Damaged(format!("{}: {e}", manifest_path.display())),
        };
        if manifest.key != key || manifest.day != day || manifest.files.is_empty() {
            return Found::Damaged(format!(
                "{}: names key {:?}, day {} and {} files",
                manifest_path.display(),
                manifest.key,
                manifest.day,
                manifest.files.len()
            ));
        }
        for (rel, want) in &manifest.files {
            let path = dir.join(rel);
            match sha256_file(&path) {
                Ok(got) if &got == want => {}
                Ok(got) => {
                    return Found::Damaged(format!(
                        "{}: sha256 {got}, {} recorded {want}",
                        path.display(),
                        Self::manifest(day)
                    ));
                }
                Err(e) => return Found::Damaged(e.to_string()),
            }
        }
        match read_fitted(&dir) {
            Ok(fitted) => Found::Valid(Box::new(fitted)),
            Err(why) => Found::Damaged(why),
        }
    }

    /// Moves a folder that failed its check aside (kept for a look), with the store's claim held.
    fn move_aside(&self, day: usize, key: &str) -> Result<(), RunnerError> {
        let from = self.day_folder(day, key);
        let to = self
            .slot_dir(day)
            .join(format!(".damaged-{key}-{}", std::process::id()));
        if to.exists() {
            std::fs::remove_dir_all(&to).map_err(|e| RunnerError::io(&to, e))?;
        }
        std::fs::rename(&from, &to).map_err(|e| RunnerError::io(&from, e))
    }

    /// Writes `fitted` as the folder of `t` and commits it, with the claim held.
    fn commit(
        &self,
        t: &DayTraining,
        fitted: &Fitted,
        from_run: Option<&str>,
        claim: &claims::Claim,
    ) -> Result<bool, RunnerError> {
        let (day, key) = (t.day, t.key.as_str());
        let dir = self.slot_dir(day);
        fs::create_dir_all(&dir).map_err(layout_error)?;
        // A staging folder of this key left by a worker that died in it is nobody's now (its
        // claim is ours).
        let stale = format!(".tmp-{key}-");
        if let Ok(entries) = std::fs::read_dir(&dir) {
            for e in entries.flatten() {
                if e.file_name().to_string_lossy().starts_with(&stale) {
                    let _ = std::fs::remove_dir_all(e.path());
                }
            }
        }
        let tmp = dir.join(format!("{stale}{}", std::process::id()));
        std::fs::create_dir_all(&tmp).map_err(|e| RunnerError::io(&tmp, e))?;
        let written = (|| {
            let (model, log) = fitted;
            model.save(tmp.join(MODEL_DIR))?;
            rows::write_file(
                &tmp.join(LOG_FILE),
                &[Self::claim_id(day, key).as_str()],
                log,
            )
            .map_err(rows_error)?;
            let mut names = Vec::new();
            files_below(&tmp, "", &mut names)?;
            let files = names
                .into_iter()
                .map(|rel| Ok((rel.clone(), sha256_file(&tmp.join(&rel))?)))
                .collect::<Result<BTreeMap<_, _>, RunnerError>>()?;
            let manifest = Manifest {
                key: key.to_string(),
                day,
                inputs: t.inputs.clone(),
                dataset_fingerprint: self.fingerprint.clone(),
                code_version: self.code_version.clone(),
                files,
                trained_at: gaitcast_layout::now_rfc3339(),
                host: claims::host_name(),
                from_run: from_run.map(str::to_owned),
            };
            let json = serde_json::to_vec_pretty(&manifest)
                .map_err(|e| RunnerError::Plan(e.to_string()))?;
            fs::write_atomic(&tmp.join(Self::manifest(day)), &json).map_err(layout_error)
        })();
        let dest = self.day_folder(day, key);
        // Exactly one commit per key: not if another worker took the claim over (this one was
        // suspended past its lease) or a folder is there.
        if written.is_err() || !claim.still_held() || dest.exists() {
            let _ = std::fs::remove_dir_all(&tmp);
            return written.map(|()| false);
        }
        fs::commit_dir(&tmp, &dest).map_err(layout_error)?;
        Ok(true)
    }

    /// The model of the day-0 training `key` ([`Day0Store::obtain_day`] for day 0).
    pub fn obtain<P: ?Sized>(
        &self,
        key: &str,
        inputs: &Json,
        progress: &mut P,
        say: impl Fn(&mut P, &str),
        train: impl FnOnce(&mut P) -> Result<Fitted, RunnerError>,
    ) -> Result<(Fitted, Source), RunnerError> {
        let t = DayTraining {
            day: 0,
            key: key.to_string(),
            inputs: inputs.clone(),
        };
        self.obtain_day(&t, progress, say, train)
    }

    /// The model of the training `t`: loaded when a checked folder is there, else trained with
    /// `train` (once per key across workers and processes: under the claim `day0-<key>`, or
    /// `day-<key>` for a later day) and committed for the next run. `t.inputs` is recorded in
    /// the folder for a reader; `say` tells `progress` what happened (waiting, moved aside,
    /// shared).
    pub fn obtain_day<P: ?Sized>(
        &self,
        t: &DayTraining,
        progress: &mut P,
        say: impl Fn(&mut P, &str),
        train: impl FnOnce(&mut P) -> Result<Fitted, RunnerError>,
    ) -> Result<(Fitted, Source), RunnerError> {
        let (day, key) = (t.day, t.key.as_str());
        let mut said_waiting = false;
        let claim = loop {
            if let Found::Valid(f) = self.look(day, key) {
                let f = *f;
                return Ok((f, Source::Reused));
            }
            let claim_id = Self::claim_id(day, key);
            if let Some(claim) = claims::try_claim(&self.layout, &claim_id, claims::lease())? {
                break claim;
            }
            if !said_waiting {
                say(
                    progress,
                    &format!(
                        "waiting for another worker training the shared day-{day} model {key}"
                    ),
                );
                said_waiting = true;
            }
            std::thread::sleep(self.poll);
        };
        // Under the claim: committed meanwhile, or damaged (moved aside now, so no worker moves
        // aside a folder another one just committed).
        match self.look(day, key) {
            Found::Valid(f) => return Ok((*f, Source::Reused)),
            Found::Missing => {}
            Found::Damaged(why) => {
                say(
                    progress,
                    &format!(
                        "the shared day-{day} model {key} fails its check ({why}): moved aside, training it again"
                    ),
                );
                self.move_aside(day, key)?;
            }
        }
        // Day 0 may be a finished cross-validation run's training.
        let stand_in = if day == 0 {
            self.cross_validation_stand_in(&t.inputs)
        } else {
            None
        };
        let (fitted, source, from_run) = match stand_in {
            Some((run, fitted)) => {
                say(
                    progress,
                    &format!(
                        "the day-0 model {key} is the training of cross-validation run {run} \
                         (same recipe, seed, users and validation split): taken from it"
                    ),
                );
                (fitted, Source::FromRun, Some(run))
            }
            None => (train(progress)?, Source::Trained, None),
        };
        match self.commit(t, &fitted, from_run.as_deref(), &claim) {
            Ok(true) => say(progress, &format!("shared as day-{day} model {key}")),
            Ok(false) => {}
            // Sharing is an economy: a run whose model could not be shared is still right.
            Err(e) => say(
                progress,
                &format!(
                    "the day-{day} model {key} could not be shared ({e}); the next run trains it again"
                ),
            ),
        }
        drop(claim);
        Ok((fitted, source))
    }

    /// The done cross-validation runs of this store's dataset and code version, in id order,
    /// each with the day-0 inputs its training equals ([`cross_validation_inputs`]).
    fn cross_validation_runs<'a>(
        &'a self,
        dataset: &'a str,
    ) -> impl Iterator<Item = (String, Json)> + 'a {
        gaitcast_registry::done_runs(&self.layout)
            .into_iter()
            .filter_map(move |id| {
                let record = gaitcast_registry::RunRecord::read(&self.layout.run(&id)).ok()?;
                if record.dataset_fingerprint.as_deref() != Some(self.fingerprint.as_str())
                    || record.code_version.as_deref() != Some(self.code_version.as_str())
                {
                    return None;
                }
                let inputs = cross_validation_inputs(&record.params, dataset)?;
                Some((id, inputs))
            })
    }

    /// The first of [`Self::cross_validation_runs`] whose training is the day-0 training
    /// `inputs`, with its model and log; a run whose files do not load is passed over.
    fn cross_validation_stand_in(&self, inputs: &Json) -> Option<(String, Fitted)> {
        let dataset = inputs.get("dataset-name")?.as_str()?;
        self.cross_validation_runs(dataset)
            .filter(|(_, of_run)| of_run == inputs)
            .find_map(|(id, _)| {
                let fitted = read_fitted(&self.layout.run(&id)).ok()?;
                Some((id, fitted))
            })
    }

    /// The day-0 keys of this store that done cross-validation runs stand in for, each with
    /// the first such run (for `gaitcast check`'s count of trainings still to run).
    pub fn cross_validation_keys(&self, dataset: &str) -> BTreeMap<String, String> {
        let mut keys = BTreeMap::new();
        for (id, inputs) in self.cross_validation_runs(dataset) {
            keys.entry(self.key(&inputs)).or_insert(id);
        }
        keys
    }
}

/// The model (`model/`) and training log (`train_log.parquet`) in `dir`: a store folder or a
/// run folder, which name them alike; the error says which file failed and why.
fn read_fitted(dir: &Path) -> Result<Fitted, String> {
    let model = Predictor::load(dir.join(MODEL_DIR))
        .map_err(|e| format!("{}: {e}", dir.join(MODEL_DIR).display()))?;
    let log = rows::read_file::<TrainLogRow>(&dir.join(LOG_FILE))
        .map_err(|e| format!("{}: {}", e.path.display(), e.message))?;
    Ok((model, log.into_iter().map(|(_, r)| r).collect()))
}

#[cfg(test)]
mod tests;
