//! The lab side of the suit bridge: `gaitcast keys generate`, `gaitcast publish`,
//! `gaitcast suits`, `gaitcast rollback` and `gaitcast bridge serve`.
//!
//! Models are named as the registry knows them: a model id (or a unique prefix of one),
//! `experiment:model` (the best fold of that model in that experiment, by mean macro AUROC at
//! offset 0 on its held-out users), or `best` (the best TCN in the registry by the same
//! measure); [`gaitcast_registry::ModelRef`] parses the reference and the registry resolves it,
//! chooses δ and the rollback target. Every publication is recorded in the registry's deployment log with its outcome;
//! the bytes last published to each suit are kept under `registry/suits/<device>/` so that
//! `gaitcast bridge serve` can hand them to suits that join later.
//!
//! Every bundle names its suit, expires (`--valid-for`, seven days by default) and carries
//! the suit's next sequence number, issued by the registry
//! ([`Registry::next_sequence`], a counter under `registry/suits/<device>/`): a suit refuses
//! any bundle not above the highest it accepted, so `gaitcast rollback` publishes the earlier
//! model as a new, higher-numbered bundle, and a captured old bundle cannot be replayed.
//!
//! A deployment is recorded `accepted` only on an ack signed by the suit's enrolled key over
//! the sha256 and sequence published (`gaitcast keys generate --suit <device>` on the suit's
//! side, `gaitcast keys enroll --suit <device> <suit.pub>` at the lab, into
//! `registry/suits/<device>/suit.pub`). Any other answer (unsigned, another key, another
//! bundle or sequence) is recorded `unverified-ack` with the reason in its detail, and never
//! counts: not for what a suit serves, not for `rollback`. Without an enrolled key, `publish`
//! and `rollback` refuse to start and say how to enroll one; `--allow-unenrolled` publishes
//! anyway (to a suit that cannot sign yet), and its answer is then recorded `unverified-ack`
//! too, never `accepted`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result};
use clap::{Args, Subcommand};
use gaitcast_bridge::bundle::{self, Bundle, BundleSource};
use gaitcast_bridge::keys::{self, VerifyingKey};
use gaitcast_bridge::tls::{self, Holder};
use gaitcast_bridge::{
    Access, Lab, LabKey, NetConfig, PublishOutcome, Security, SuitKey, SuitKeys, TlsIdentity,
};
use gaitcast_layout::RegistryLayout;
use gaitcast_registry::{DeviceName, ModelEntry, ModelRef, NewDeployment, Registry};

use super::registry::{open_read, say_warnings};

/// Where a session listens and connects, and how it is secured; the defaults are the
/// loopback ones, without TLS.
#[derive(Args, Clone, Debug, Default)]
pub struct NetArgs {
    /// A zenoh endpoint to listen on (repeatable), e.g. tcp/127.0.0.1:7447; off loopback
    /// tls/<host>:<port> with a TLS identity.
    #[arg(long = "listen", value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// A zenoh endpoint to connect to (repeatable).
    #[arg(long = "connect", value_name = "ENDPOINT")]
    pub connect: Vec<String>,
    /// The folder of the TLS files (from `gaitcast keys tls-ca` and `tls-cert`): ca.crt and
    /// this side's certificate and key (lab.crt/.key, or suits/<device>.crt/.key for a suit);
    /// mutual TLS and zenoh access control for tls/ endpoints.
    #[arg(long, value_name = "DIR")]
    pub tls_dir: Option<PathBuf>,
    /// The lab's CA certificate (instead of <tls-dir>/ca.crt).
    #[arg(long, value_name = "PEM")]
    pub tls_ca: Option<PathBuf>,
    /// This side's certificate (instead of the one under --tls-dir).
    #[arg(long, value_name = "PEM")]
    pub tls_cert: Option<PathBuf>,
    /// This side's certificate key (instead of the one under --tls-dir).
    #[arg(long, value_name = "PEM")]
    pub tls_key: Option<PathBuf>,
    /// Accept plain tcp endpoints off loopback: unencrypted and unauthenticated (warned about
    /// at every start).
    #[arg(long)]
    pub insecure_plain_tcp: bool,
}

impl NetArgs {
    fn or(&self, default: NetConfig) -> NetConfig {
        if self.listen.is_empty() && self.connect.is_empty() {
            default
        } else {
            NetConfig {
                listen: self.listen.clone(),
                connect: self.connect.clone(),
            }
        }
    }

    /// The lab's configuration (default: listen on tcp/127.0.0.1:7447).
    pub fn lab(&self) -> NetConfig {
        self.or(NetConfig::lab())
    }

    /// A suit's configuration (default: connect to tcp/127.0.0.1:7447).
    pub fn suit(&self) -> NetConfig {
        self.or(NetConfig::suit())
    }

    /// The TLS identity the flags name for `holder` (`None`: no TLS).
    pub fn tls(&self, holder: &Holder) -> Result<Option<TlsIdentity>> {
        Ok(TlsIdentity::from_flags(
            self.tls_dir.as_deref(),
            self.tls_ca.as_deref(),
            self.tls_cert.as_deref(),
            self.tls_key.as_deref(),
            holder,
        )?)
    }

    /// The lab's security: with a TLS identity, access control for the `suits` named (only
    /// they may say anything, each about itself).
    pub fn lab_security(&self, suits: Vec<String>) -> Result<Security> {
        let tls = self.tls(&Holder::Lab)?;
        Ok(Security {
            access: tls.as_ref().map(|_| Access::Lab { suits }),
            tls,
            insecure_plain_tcp: self.insecure_plain_tcp,
        })
    }
}

/// The suits enrolled in the registry (those with `registry/suits/<device>/suit.pub`).
fn enrolled_suits(root: &Path) -> Vec<String> {
    let layout = RegistryLayout::new(root);
    let mut out: Vec<String> = std::fs::read_dir(layout.suits())
        .map(|entries| {
            entries
                .flatten()
                .filter_map(|e| e.file_name().to_str().map(str::to_string))
                .filter(|d| gaitcast_layout::is_safe_name(d))
                .filter(|d| layout.suit_public_key(d).exists())
                .collect()
        })
        .unwrap_or_default();
    out.sort();
    out
}

#[derive(Subcommand)]
pub enum KeysCommand {
    /// Generate the lab's ed25519 key pair: <OUT>.key (secret, mode 0600) and <OUT>.pub; with
    /// --suit, a suit's own key pair (default keys/suits/<device>.key and .pub).
    Generate {
        /// Where to write the pair (default keys/lab, or keys/suits/<device> with --suit).
        #[arg(long)]
        out: Option<PathBuf>,
        /// A suit's key pair, for the suit named: its secret key signs the suit's acks
        /// (`gaitcast-suit --key`), its public key is enrolled at the lab.
        #[arg(long, value_name = "DEVICE")]
        suit: Option<String>,
    },
    /// Enroll a suit's public key at the lab (registry/suits/<device>/suit.pub): only acks
    /// signed by it are recorded as accepted.
    Enroll {
        /// The suit's device name.
        #[arg(long, value_name = "DEVICE")]
        suit: String,
        /// The suit's public key file (from `gaitcast keys generate --suit <device>`).
        public: PathBuf,
        /// Replace a different key already enrolled for the suit.
        #[arg(long)]
        replace: bool,
    },
    /// Create the lab's TLS certificate authority: <DIR>/ca.crt (copy it to every suit) and
    /// <DIR>/ca.key (mode 0600; it stays in the lab).
    TlsCa {
        /// The TLS folder.
        #[arg(long, default_value = tls::DEFAULT_TLS_DIR)]
        dir: PathBuf,
        /// Days the CA certificate is valid.
        #[arg(long, default_value_t = tls::DEFAULT_CA_DAYS, value_parser = clap::value_parser!(u32).range(1..=36500))]
        valid_days: u32,
    },
    /// Sign a TLS certificate with the lab's CA: --lab writes <DIR>/lab.crt and .key (common
    /// name gaitcast-lab), --suit <device> writes <DIR>/suits/<device>.crt and .key (common
    /// name gaitcast-suit-<device>; copy them and ca.crt to the suit). Both name localhost,
    /// 127.0.0.1 and ::1, and every --san.
    TlsCert {
        /// The lab's certificate.
        #[arg(long, conflicts_with = "suit")]
        lab: bool,
        /// A suit's certificate, for the suit named.
        #[arg(long, value_name = "DEVICE")]
        suit: Option<String>,
        /// Another name or IP address the certificate holds (repeatable): the host a suit
        /// connects to, e.g. the lab's name or address on its network.
        #[arg(long = "san", value_name = "NAME")]
        san: Vec<String>,
        /// The TLS folder (with the CA from `gaitcast keys tls-ca`).
        #[arg(long, default_value = tls::DEFAULT_TLS_DIR)]
        dir: PathBuf,
        /// Days the certificate is valid.
        #[arg(long, default_value_t = tls::DEFAULT_CERT_DAYS, value_parser = clap::value_parser!(u32).range(1..=3650))]
        valid_days: u32,
    },
}

#[derive(Args)]
pub struct PublishArgs {
    /// A model id (or unique prefix), `experiment:model`, or `best`.
    pub model: String,
    /// The suit's device name.
    #[arg(long)]
    pub suit: String,
    #[command(flatten)]
    pub lab: LabArgs,
    /// δ in samples to put in the bundle (default: the experiment's best mean offset).
    #[arg(long, allow_hyphen_values = true)]
    pub delta: Option<i64>,
}

/// What every publishing command needs.
#[derive(Args)]
pub struct LabArgs {
    /// The lab's secret key.
    #[arg(long, default_value = "keys/lab.key")]
    pub key: PathBuf,
    /// Seconds to wait for the suit's ack (finite, 0 to 3600).
    #[arg(long, default_value_t = 10.0, value_parser = seconds)]
    pub timeout: f64,
    /// Publish even though no suit key is enrolled for the suit (a suit that cannot sign
    /// yet): its answer is then recorded `unverified-ack`, never `accepted`.
    #[arg(long)]
    pub allow_unenrolled: bool,
    /// How long the bundle stays valid: a number with s, m, h or d (e.g. 12h, 7d; at most
    /// 365d). A suit refuses it afterwards (`expired`).
    #[arg(long = "valid-for", default_value = "7d", value_parser = validity)]
    pub valid_for_s: u64,
    #[command(flatten)]
    pub net: NetArgs,
}

/// A number of seconds a user may ask to wait: finite and within 0..=3600 (a NaN or negative
/// value used to panic inside `Duration::from_secs_f64`).
fn seconds(text: &str) -> std::result::Result<f64, String> {
    let value: f64 = text
        .trim()
        .parse()
        .map_err(|_| format!("`{text}` is not a number of seconds"))?;
    if value.is_finite() && (0.0..=3600.0).contains(&value) {
        Ok(value)
    } else {
        Err(format!(
            "`{text}`: seconds must be a finite number from 0 to 3600"
        ))
    }
}

/// A validity such as `90s`, `30m`, `12h` or `7d`, in seconds: above 0, at most 365 days.
fn validity(text: &str) -> std::result::Result<u64, String> {
    let text = text.trim();
    let (number, unit) = text.split_at(text.len().saturating_sub(1));
    let scale = match unit {
        "s" => 1,
        "m" => 60,
        "h" => 3600,
        "d" => 86_400,
        _ => {
            return Err(format!(
                "`{text}`: expected a number with s, m, h or d, e.g. 7d"
            ));
        }
    };
    let seconds = number
        .parse::<u64>()
        .ok()
        .and_then(|n| n.checked_mul(scale))
        .ok_or_else(|| format!("`{text}`: expected a whole number before the unit"))?;
    if seconds == 0 || seconds > 365 * 86_400 {
        return Err(format!("`{text}`: a validity is above 0 and at most 365d"));
    }
    Ok(seconds)
}

#[derive(Args)]
pub struct SuitsArgs {
    /// Also ask the suits on the network for their status.
    #[arg(long)]
    pub live: bool,
    /// Seconds to wait for live answers (finite, 0 to 3600).
    #[arg(long, default_value_t = 2.0, value_parser = seconds)]
    pub timeout: f64,
    #[command(flatten)]
    pub net: NetArgs,
}

#[derive(Args)]
pub struct RollbackArgs {
    #[arg(long)]
    pub suit: String,
    #[command(flatten)]
    pub lab: LabArgs,
}

#[derive(Subcommand)]
pub enum BridgeCommand {
    /// Serve each suit's last published bundle to suits that join (runs until stopped, or
    /// for --for seconds).
    Serve {
        #[arg(long = "for")]
        for_s: Option<f64>,
        #[command(flatten)]
        net: NetArgs,
    },
}

pub fn keys(c: &KeysCommand) -> Result<()> {
    match c {
        KeysCommand::TlsCa { dir, valid_days } => {
            let (cert, key) = tls::create_ca(dir, *valid_days)?;
            println!(
                "TLS CA: certificate {} (copy it to every suit), key {} (mode 0600; keep it in \
                 the lab), valid {valid_days} days",
                cert.display(),
                key.display()
            );
            Ok(())
        }
        KeysCommand::TlsCert {
            lab,
            suit,
            san,
            dir,
            valid_days,
        } => {
            let holder = match (suit, lab) {
                (Some(device), _) => Holder::Suit(DeviceName::new(device.as_str())?),
                (None, true) => Holder::Lab,
                (None, false) => anyhow::bail!("whose certificate? give --lab or --suit <device>"),
            };
            let identity = tls::issue(dir, &holder, san, *valid_days)?;
            let info = identity.check()?;
            println!(
                "TLS certificate for {}: {} and key {} (mode 0600), signed by {}, names {}, \
                 valid {valid_days} days",
                info.common_name,
                identity.cert.display(),
                identity.key.display(),
                identity.ca.display(),
                info.names.join(", ")
            );
            if matches!(holder, Holder::Suit(_)) {
                println!(
                    "copy {}, {} and {} to the suit and run it with --tls-dir (or --tls-ca, \
                     --tls-cert, --tls-key) and --connect tls/<lab host>:<port>",
                    identity.ca.display(),
                    identity.cert.display(),
                    identity.key.display()
                );
            }
            Ok(())
        }
        KeysCommand::Generate { out, suit: None } => {
            let key = LabKey::generate();
            let (secret, public) = key.write(out.as_deref().unwrap_or("keys/lab".as_ref()))?;
            println!(
                "key {}: secret {} (keep it in the lab), public {} (give it to the suits)",
                key.id(),
                secret.display(),
                public.display()
            );
            Ok(())
        }
        KeysCommand::Generate {
            out,
            suit: Some(device),
        } => {
            let device = DeviceName::new(device)?;
            let stem = out
                .clone()
                .unwrap_or_else(|| keys::default_suit_key_stem(&device));
            let key = SuitKey::generate();
            let (secret, public) = key.write(&stem)?;
            println!(
                "suit key {} for {device}: secret {} (keep it on the suit: gaitcast-suit --key), \
                 public {} (enroll it at the lab: gaitcast keys enroll --suit {device} {})",
                key.id(),
                secret.display(),
                public.display(),
                public.display()
            );
            Ok(())
        }
        KeysCommand::Enroll {
            suit,
            public,
            replace,
        } => {
            let device = DeviceName::new(suit)?;
            let key = keys::read_public(public)?;
            let layout = RegistryLayout::new(super::registry::root()?);
            let path = layout.suit_public_key(device.as_ref());
            if let Ok(old) = keys::read_public(&path) {
                if old == key {
                    println!(
                        "suit key {} is already enrolled for {device}",
                        keys::key_id(&key)
                    );
                    return Ok(());
                }
                if !replace {
                    anyhow::bail!(
                        "{}: {device} already has suit key {} enrolled; give --replace to \
                         enroll {} instead",
                        path.display(),
                        keys::key_id(&old),
                        keys::key_id(&key)
                    );
                }
            }
            gaitcast_layout::fs::create_dir_all(&layout.suit(device.as_ref()))?;
            let text =
                std::fs::read(public).with_context(|| format!("reading {}", public.display()))?;
            gaitcast_layout::fs::write_atomic(&path, &text)?;
            println!(
                "enrolled suit key {} for {device} ({}): acks signed by it can be recorded as \
                 accepted",
                keys::key_id(&key),
                path.display()
            );
            Ok(())
        }
    }
}

/// The suit key enrolled for `device`, or `None` when `allow_unenrolled` lets a publication
/// go ahead without one; otherwise an error that says how to enroll.
fn enrolled_key(
    root: &Path,
    device: &DeviceName,
    allow_unenrolled: bool,
) -> Result<Option<VerifyingKey>> {
    let path = RegistryLayout::new(root).suit_public_key(device.as_ref());
    if path.exists() {
        return Ok(Some(
            keys::read_public(&path)
                .with_context(|| format!("the suit key enrolled for {device}"))?,
        ));
    }
    if allow_unenrolled {
        eprintln!(
            "warning: no suit key is enrolled for {device} ({}); publishing anyway \
             (--allow-unenrolled): its answer will be recorded unverified-ack, never accepted",
            path.display()
        );
        return Ok(None);
    }
    anyhow::bail!(
        "no suit key is enrolled for {device} ({}), so its ack could not be authenticated and \
         nothing would be recorded as accepted: on the suit, `gaitcast keys generate --suit \
         {device}` and run it with `--key keys/suits/{device}.key`; at the lab, `gaitcast keys \
         enroll --suit {device} <suit.pub>` (or give --allow-unenrolled to publish anyway, \
         recorded unverified-ack)",
        path.display()
    )
}

fn build(
    entry: &ModelEntry,
    delta: i64,
    key: &LabKey,
    device: &DeviceName,
    sequence: u64,
    valid_for_s: u64,
) -> Result<Bundle> {
    Ok(bundle::build(
        &BundleSource {
            dir: &entry.dir,
            model_id: &entry.model_id,
            experiment: &entry.experiment,
            model: &entry.model,
            delta,
            devices: &[device.to_string()],
            sequence,
            valid_for_s,
        },
        key,
    )?)
}

/// Keeps the bytes last published to a suit, for `gaitcast bridge serve`.
fn keep_bundle(root: &Path, device: &DeviceName, bundle: &Bundle) -> Result<()> {
    let layout = RegistryLayout::new(root);
    let dir = layout.suit(device);
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    gaitcast_layout::fs::write_atomic(&layout.suit_current_bundle(device), &bundle.bytes)?;
    Ok(())
}

/// Publishes, waits, records; true when the suit accepted.
fn publish_and_record(
    device: &DeviceName,
    entry: &ModelEntry,
    delta: i64,
    lab: &LabArgs,
    note: &str,
) -> Result<bool> {
    let keys = SuitKeys::new(device)?;
    let key = LabKey::read(&lab.key)
        .with_context(|| "the lab key (create one with `gaitcast keys generate`)".to_string())?;
    let root = super::registry::root()?;
    // Before any number is issued or anything is sent: the endpoints and the TLS files, and
    // the suit's enrolled key.
    let net = lab.net.lab();
    let security = lab.net.lab_security(vec![device.to_string()])?;
    net.zenoh_config_secure(&security, None)?;
    let suit_key = enrolled_key(&root, device, lab.allow_unenrolled)?;
    // A fresh number for every bundle built, published or not: numbers are never reused.
    let sequence = Registry::next_sequence(&root, device)?;
    let bundle = build(entry, delta, &key, device, sequence, lab.valid_for_s)?;
    println!(
        "bundle of {} ({} {}, δ = {delta}) for {device}, sequence {sequence}, valid for {} s: \
         {} bytes, sha256 {}…, signed by {}",
        entry.model_id,
        entry.experiment,
        entry.model,
        lab.valid_for_s,
        bundle.bytes.len(),
        &bundle.sha256[..16],
        key.id()
    );
    let session = open_lab(&net, &security)?;
    println!(
        "publishing to {} (listen {:?}, connect {:?}, {}); waiting up to {} s for the ack",
        keys.model(),
        net.listen,
        net.connect,
        if security.tls.is_some() {
            "mutual TLS, access control on"
        } else {
            "no TLS"
        },
        lab.timeout
    );
    let outcome = session.publish(
        &keys,
        &bundle,
        suit_key.as_ref(),
        Duration::from_secs_f64(lab.timeout),
    )?;
    drop(session);
    let detail = match &outcome {
        PublishOutcome::Unverified { ack, why } => format!(
            "{note}sequence={sequence}; sha256={}; not authenticated: {why}; the ack claimed \
             {} (accepted={}): {}",
            bundle.sha256, ack.code, ack.accepted, ack.reason
        ),
        _ => match outcome.ack() {
            Some(ack) => format!(
                "{note}sequence={sequence}; sha256={}; {}: {}",
                bundle.sha256, ack.code, ack.reason
            ),
            None => format!(
                "{note}sequence={sequence}; sha256={}; no ack within {} s",
                bundle.sha256, lab.timeout
            ),
        },
    };
    // The log first, without the catalog: what the suit now serves is recorded even when a
    // `query` holds the catalog; the next writable open indexes it.
    let (recorded, warnings) = gaitcast_registry::append_deployment(
        &root,
        NewDeployment {
            suit: device,
            model_id: &entry.model_id,
            outcome: outcome.name(),
            detail: Some(&detail),
        },
    )?;
    say_warnings(warnings);
    match Registry::open(&root) {
        Ok(mut reg) => say_warnings(reg.take_warnings()),
        Err(e) => eprintln!(
            "deployment {} is in {} but not in the catalog yet ({e}); the next open of the catalog indexes it",
            recorded.id,
            gaitcast_layout::RegistryLayout::new(&root)
                .deployment_log()
                .display()
        ),
    }
    if matches!(outcome, PublishOutcome::Accepted(_)) {
        keep_bundle(&root, device, &bundle)?;
    }
    let said = match &outcome {
        PublishOutcome::Unverified { why, .. } => format!("not counted: {why}"),
        _ => outcome
            .ack()
            .map_or("no answer".to_string(), |a| a.reason.clone()),
    };
    println!("deployment {}: {} — {said}", recorded.id, outcome.name());
    Ok(matches!(outcome, PublishOutcome::Accepted(_)))
}

pub fn publish(a: &PublishArgs) -> Result<bool> {
    let device = DeviceName::new(&a.suit)?;
    let reference: ModelRef = a.model.parse()?;
    let (resolved, delta) = {
        let reg = open_read()?;
        let resolved = reg.resolve_model(&reference)?;
        let delta = match a.delta {
            Some(delta) => delta,
            None => reg.delta_of_model(&resolved)?.offset,
        };
        (resolved, delta)
    };
    println!("model {}: {}", resolved.entry.model_id, resolved.how);
    publish_and_record(&device, &resolved.entry, delta, &a.lab, "")
}

pub fn rollback(a: &RollbackArgs) -> Result<bool> {
    let device = DeviceName::new(&a.suit)?;
    let (rollback, delta) = {
        let reg = open_read()?;
        let rollback = reg.rollback_target(&device)?;
        let delta = reg
            .delta(
                &rollback.previous.experiment,
                Some(&rollback.previous.model),
            )?
            .offset;
        (rollback, delta)
    };
    let (current, previous) = (&rollback.current, &rollback.previous.model_id);
    println!("rolling {device} back from {current} to {previous}");
    publish_and_record(
        &device,
        &rollback.previous,
        delta,
        &a.lab,
        &format!("rollback from {current}; "),
    )
}

pub fn suits(a: &SuitsArgs) -> Result<()> {
    let histories = open_read()?.suit_histories()?;
    if histories.is_empty() {
        println!("no deployments yet (gaitcast publish <model> --suit <device>)");
    }
    for history in &histories {
        let serving = history.serving().unwrap_or("nothing accepted yet");
        println!("{}: serves {serving}", history.suit);
        for d in &history.deployments {
            println!(
                "  #{:<3} {}  {:<9} {}  {}",
                d.id,
                d.published_at,
                d.outcome,
                d.model_id,
                d.detail.as_deref().unwrap_or_default()
            );
        }
    }
    if a.live {
        let root = super::registry::root()?;
        let security = a.net.lab_security(enrolled_suits(&root))?;
        let lab = open_lab(&a.net.lab(), &security)?;
        let layout = RegistryLayout::new(&root);
        let enrolled = |device: &str| {
            gaitcast_layout::is_safe_name(device)
                .then(|| keys::read_public(&layout.suit_public_key(device)).ok())
                .flatten()
        };
        let live = lab.suit_status_verified(Duration::from_secs_f64(a.timeout), &enrolled)?;
        println!("live ({} answering):", live.len());
        for (s, check) in live {
            let trust = match check {
                Ok(()) => "authenticated".to_string(),
                Err(why) => format!("NOT AUTHENTICATED ({why})"),
            };
            println!(
                "  {} [{trust}]: model {} since {} — {} samples, {} accepted, {} rejected ({} \
                 oversized), {} dropped unanswered; highest sequence {}",
                s.device,
                s.model_id.as_deref().unwrap_or("none"),
                s.since.as_deref().unwrap_or("-"),
                s.samples,
                s.accepted,
                s.rejected,
                s.oversized,
                s.dropped,
                s.highest_sequence
                    .map_or_else(|| "none".to_string(), |h| h.to_string())
            );
        }
    }
    Ok(())
}

pub fn bridge(c: &BridgeCommand) -> Result<()> {
    match c {
        BridgeCommand::Serve { for_s, net } => {
            let layout = RegistryLayout::new(super::registry::root()?);
            let mut current = BTreeMap::new();
            if let Ok(entries) = std::fs::read_dir(layout.suits()) {
                for entry in entries.flatten() {
                    let Some(device) = entry.file_name().to_str().map(str::to_string) else {
                        continue;
                    };
                    if !gaitcast_layout::is_safe_name(&device) {
                        continue;
                    }
                    if let Ok(bytes) = std::fs::read(layout.suit_current_bundle(&device)) {
                        current.insert(device, bytes);
                    }
                }
            }
            let config = net.lab();
            let lab = open_lab(
                &config,
                &net.lab_security(current.keys().cloned().collect())?,
            )?;
            let _handles = lab.serve(current.clone())?;
            println!(
                "serving the current bundles of {} suits ({}) on {:?}",
                current.len(),
                current.keys().cloned().collect::<Vec<_>>().join(", "),
                config.listen
            );
            match for_s {
                Some(s) => std::thread::sleep(Duration::from_secs_f64(*s)),
                None => loop {
                    std::thread::park();
                },
            }
            Ok(())
        }
    }
}

/// A lab session ([`Lab::open_with`]), its endpoint warnings said on stderr, as at every open.
fn open_lab(net: &NetConfig, security: &Security) -> Result<Lab> {
    let lab = Lab::open_with(net, security)?;
    for warning in lab.warnings() {
        eprintln!("{warning}");
    }
    Ok(lab)
}
