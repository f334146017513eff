//! Training checkpoints: after every epoch a training can write down everything its next epoch
//! reads, so that a training that was interrupted (a killed worker, the end of a session, a
//! cluster's pre-emption) continues after its last finished epoch and ends bit for bit as the
//! uninterrupted training would have: the same weights, the same log (up to `seconds`).
//!
//! What a checkpoint holds: the stepper's state (the weights and AdamW's moments and step
//! count, in the stepper's own layout), the random generator's position, the best epoch's
//! weights and loss, early stopping's count of epochs without improvement, and the log.
//!
//! **Which training a file belongs to.** The file is `<key>.ckpt` in the caller's folder, where
//! the key is a SHA-256 over everything the training depends on: this crate's version, the
//! architecture, the training configuration (seed included), the features, the input
//! normalisation, every training and validation sequence's samples and targets, the
//! validation users and a fine-tune's starting weights. Another training never reads it, and
//! two trainings of the same inputs (which compute the same) share it.
//!
//! **The file.** A magic line, a JSON header, length-prefixed binary blobs and a SHA-256 over
//! all of it; written to a temporary sibling, fsynced and renamed, so a crash leaves the
//! previous checkpoint or the new one. A file that fails any check (truncated, another
//! format, a digest or key that does not match, a state that does not fit the network) is not
//! used: the training starts from its beginning and says why through the notice. A checkpoint
//! that cannot be written is said once and training goes on without them: a checkpoint only
//! saves time, it never changes a result.

use std::path::PathBuf;

use rand::SeedableRng;
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use super::TrainLog;
use crate::batch::Prepared;
use crate::error::{ModelError, Result};
use crate::init::ModelRng;

const MAGIC: &[u8] = b"gaitcast training checkpoint\n";
const FORMAT: u32 = 1;
const EXT: &str = "ckpt";

/// Where a training keeps its checkpoints, and whom it tells what they did.
pub struct Checkpoints<'a> {
    dir: PathBuf,
    notice: &'a mut dyn FnMut(&str),
    /// Set once a write failed: no more are tried.
    broken: bool,
}

impl<'a> Checkpoints<'a> {
    /// Checkpoints in `dir` (created at the first write); `notice` hears, in words, that a
    /// training continues from a checkpoint, that one could not be used (and why), or that one
    /// could not be written.
    pub fn new(dir: impl Into<PathBuf>, notice: &'a mut dyn FnMut(&str)) -> Self {
        Self {
            dir: dir.into(),
            notice,
            broken: false,
        }
    }

    /// The file of the training whose key is `key`.
    pub fn path_of(&self, key: &str) -> PathBuf {
        self.dir.join(format!("{key}.{EXT}"))
    }
}

/// The training loop's state after an epoch (the stepper's own state travels beside it as
/// bytes, [`super::stepper::Stepper::save_state`]).
pub(super) struct State<N> {
    /// The last finished epoch (0: only a fine-tune's baseline was evaluated).
    pub epoch: usize,
    pub rng: ModelRng,
    pub since_best: usize,
    pub best: Option<(f64, N)>,
    pub log: TrainLog,
}

#[derive(Serialize, Deserialize)]
struct Header {
    format: u32,
    key: String,
    epoch: usize,
    /// The generator: its seed (hex), stream and word position (decimal: a u128).
    rng_seed: String,
    rng_stream: u64,
    rng_word_pos: String,
    since_best: usize,
    /// The best epoch's validation loss as f64 bits (it may be ±∞); `None`: no best yet.
    best_loss_bits: Option<u64>,
    log: TrainLog,
}

/// The checkpoint key of a training: see the module docs for what it covers.
pub(super) struct KeyInputs<'k> {
    pub arch_json: String,
    pub cfg_json: String,
    pub features: &'k [String],
    pub mean: &'k [f32],
    pub std: &'k [f32],
    pub train: &'k [Prepared],
    pub val: &'k [Prepared],
    pub val_user: &'k [usize],
    /// A fine-tune's starting weights (their record bytes).
    pub start: Option<Vec<u8>>,
}

impl KeyInputs<'_> {
    pub fn key(&self) -> String {
        let mut h = Sha256::new();
        let mut field = |bytes: &[u8]| {
            h.update((bytes.len() as u64).to_le_bytes());
            h.update(bytes);
        };
        field(MAGIC);
        field(concat!("gaitcast-models ", env!("CARGO_PKG_VERSION")).as_bytes());
        field(self.arch_json.as_bytes());
        field(self.cfg_json.as_bytes());
        for f in self.features {
            field(f.as_bytes());
        }
        field(&f32_bytes(self.mean));
        field(&f32_bytes(self.std));
        for (name, set) in [("train", self.train), ("val", self.val)] {
            field(name.as_bytes());
            for p in set {
                field(&(p.len as u64).to_le_bytes());
                for column in &p.raw {
                    field(&f32_bytes(column));
                }
                let targets: Vec<u8> = p.targets.iter().map(|&t| t as u8).collect();
                field(&targets);
            }
        }
        let users: Vec<u8> = self
            .val_user
            .iter()
            .flat_map(|&u| (u as u64).to_le_bytes())
            .collect();
        field(&users);
        match &self.start {
            Some(w) => field(w),
            None => field(b"from scratch"),
        }
        hex::encode(h.finalize())
    }
}

pub(super) fn f32_bytes(v: &[f32]) -> Vec<u8> {
    v.iter().flat_map(|x| x.to_le_bytes()).collect()
}

/// The f32s of `bytes` (little-endian, as [`f32_bytes`] writes them); `None` when its length
/// is not a multiple of 4.
pub(super) fn f32s(bytes: &[u8]) -> Option<Vec<f32>> {
    let (words, rest) = bytes.as_chunks::<4>();
    rest.is_empty()
        .then(|| words.iter().map(|w| f32::from_le_bytes(*w)).collect())
}

/// Length-prefixed blobs: what the file and the steppers' states are made of.
#[derive(Default)]
pub(super) struct Blobs(pub Vec<u8>);

impl Blobs {
    pub fn put(&mut self, bytes: &[u8]) {
        self.0
            .extend_from_slice(&(bytes.len() as u64).to_le_bytes());
        self.0.extend_from_slice(bytes);
    }
}

/// Reads [`Blobs`] back in order.
pub(super) struct BlobReader<'b> {
    rest: &'b [u8],
}

impl<'b> BlobReader<'b> {
    pub fn new(bytes: &'b [u8]) -> Self {
        Self { rest: bytes }
    }

    /// The next blob, or why there is none.
    pub fn next_blob(&mut self) -> std::result::Result<&'b [u8], String> {
        if self.rest.len() < 8 {
            return Err("it ends inside a length".into());
        }
        let (len, rest) = self.rest.split_at(8);
        let len = u64::from_le_bytes(len.try_into().expect("8 bytes")) as usize;
        if rest.len() < len {
            return Err(format!(
                "a blob of {len} bytes has only {} left",
                rest.len()
            ));
        }
        let (blob, rest) = rest.split_at(len);
        self.rest = rest;
        Ok(blob)
    }

    pub fn is_empty(&self) -> bool {
        self.rest.is_empty()
    }
}

impl Checkpoints<'_> {
    /// Says `message` through the notice.
    pub(super) fn say(&mut self, message: &str) {
        (self.notice)(message);
    }

    /// Writes `state` and the stepper's state `stepper` of the training `key` (replacing its
    /// previous checkpoint). `net_bytes` encodes the best network. A failure is said once;
    /// later calls do nothing.
    pub(super) fn save<N>(
        &mut self,
        key: &str,
        state: &State<N>,
        stepper: &[u8],
        net_bytes: impl Fn(&N) -> Result<Vec<u8>>,
    ) {
        if self.broken {
            return;
        }
        let path = self.path_of(key);
        let written = encode(key, state, stepper, net_bytes).and_then(|bytes| {
            std::fs::create_dir_all(&self.dir).map_err(|e| ModelError::io(&self.dir, e))?;
            gaitcast_layout::fs::write_atomic(&path, &bytes).map_err(|e| ModelError::Record {
                path: path.clone(),
                message: e.to_string(),
            })
        });
        if let Err(e) = written {
            self.broken = true;
            let message = format!(
                "cannot write the training checkpoint {}: {e}; training goes on without \
                 checkpoints",
                path.display()
            );
            self.say(&message);
        }
    }

    /// The checkpoint of the training `key`, when there is one that can be used: `None` when
    /// there is no file, and when it cannot be used (said through the notice, with why).
    /// `restore_net` rebuilds the best network from its bytes; `restore_stepper` restores the
    /// stepper's state, last, once everything else has loaded (so a checkpoint that cannot be
    /// used leaves the stepper as it was).
    pub(super) fn load<N>(
        &mut self,
        key: &str,
        restore_net: impl Fn(&[u8]) -> Result<N>,
        restore_stepper: impl FnOnce(&[u8]) -> Result<()>,
    ) -> Option<State<N>> {
        let path = self.path_of(key);
        let bytes = match std::fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return None,
            Err(e) => {
                let message = format!(
                    "cannot read the training checkpoint {}: {e}; training from its first epoch",
                    path.display()
                );
                self.say(&message);
                return None;
            }
        };
        match decode(key, &bytes, restore_net, restore_stepper) {
            Ok(state) => Some(state),
            Err(why) => {
                let message = format!(
                    "the training checkpoint {} cannot be used ({why}); training from its first \
                     epoch",
                    path.display()
                );
                self.say(&message);
                None
            }
        }
    }
}

fn encode<N>(
    key: &str,
    state: &State<N>,
    stepper: &[u8],
    net_bytes: impl Fn(&N) -> Result<Vec<u8>>,
) -> Result<Vec<u8>> {
    let header = Header {
        format: FORMAT,
        key: key.to_string(),
        epoch: state.epoch,
        rng_seed: hex::encode(state.rng.get_seed()),
        rng_stream: state.rng.get_stream(),
        rng_word_pos: state.rng.get_word_pos().to_string(),
        since_best: state.since_best,
        best_loss_bits: state.best.as_ref().map(|(l, _)| l.to_bits()),
        log: state.log.clone(),
    };
    let json = serde_json::to_vec(&header)
        .map_err(|e| ModelError::Training(format!("encoding a checkpoint header: {e}")))?;
    let mut blobs = Blobs::default();
    blobs.0.extend_from_slice(MAGIC);
    blobs.put(&json);
    blobs.put(stepper);
    if let Some((_, net)) = &state.best {
        blobs.put(&net_bytes(net)?);
    }
    let digest = Sha256::digest(&blobs.0);
    blobs.0.extend_from_slice(&digest);
    Ok(blobs.0)
}

fn decode<N>(
    key: &str,
    bytes: &[u8],
    restore_net: impl Fn(&[u8]) -> Result<N>,
    restore_stepper: impl FnOnce(&[u8]) -> Result<()>,
) -> std::result::Result<State<N>, String> {
    let Some(body) = bytes.strip_prefix(MAGIC) else {
        return Err("it is not a gaitcast training checkpoint".into());
    };
    if body.len() < 32 {
        return Err("it is truncated".into());
    }
    let (body, digest) = body.split_at(body.len() - 32);
    let whole = &bytes[..bytes.len() - 32];
    if Sha256::digest(whole).as_slice() != digest {
        return Err("its SHA-256 does not match its contents: truncated or damaged".into());
    }
    let mut blobs = BlobReader::new(body);
    let header: Header = serde_json::from_slice(blobs.next_blob()?)
        .map_err(|e| format!("its header does not parse: {e}"))?;
    if header.format != FORMAT {
        return Err(format!(
            "format {} (this build reads {FORMAT})",
            header.format
        ));
    }
    if header.key != key {
        return Err(format!("it belongs to the training {}", header.key));
    }
    let seed: [u8; 32] = hex::decode(&header.rng_seed)
        .ok()
        .and_then(|s| s.try_into().ok())
        .ok_or("its generator seed is not 32 hex bytes")?;
    let word_pos: u128 = header
        .rng_word_pos
        .parse()
        .map_err(|_| "its generator position is not a number")?;
    let mut rng = ModelRng::from_seed(seed);
    rng.set_stream(header.rng_stream);
    rng.set_word_pos(word_pos);
    let stepper = blobs.next_blob()?;
    let best = match header.best_loss_bits {
        Some(bits) => {
            let net = restore_net(blobs.next_blob()?)
                .map_err(|e| format!("its best weights do not load: {e}"))?;
            Some((f64::from_bits(bits), net))
        }
        None => None,
    };
    if !blobs.is_empty() {
        return Err("it has bytes after its last blob".into());
    }
    restore_stepper(stepper).map_err(|e| format!("its stepper state does not load: {e}"))?;
    Ok(State {
        epoch: header.epoch,
        rng,
        since_best: header.since_best,
        best,
        log: header.log,
    })
}
