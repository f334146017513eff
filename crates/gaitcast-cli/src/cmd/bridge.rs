//! The lab side of the suit bridge (the workflows are `gaitcast-lab`'s; this parses and prints): `gaitcast keys generate`, `gaitcast publish`,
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

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Result;
use clap::{Args, Subcommand};
use gaitcast_bridge::keys;
use gaitcast_bridge::tls::{self, Holder};
use gaitcast_bridge::{Access, Lab, LabKey, NetConfig, Security, SuitKey, TlsIdentity};
use gaitcast_lab::publish::{Event, Publication};
use gaitcast_lab::suits::Enrolled;
use gaitcast_layout::KeysLayout;
use gaitcast_registry::{DeviceName, ModelEntry, ModelRef};

use super::registry::open_read;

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

    /// The TLS identity the flags name for the suit `device` ([`TlsIdentity::suit_from_flags`]).
    pub fn suit_tls(&self, device: &str) -> Result<Option<TlsIdentity>> {
        Ok(TlsIdentity::suit_from_flags(
            self.tls_dir.as_deref(),
            self.tls_ca.as_deref(),
            self.tls_cert.as_deref(),
            self.tls_key.as_deref(),
            device,
        )?)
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
            crl: None,
        })
    }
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
        /// With a root of trust, the new root listing the suit is signed with these.
        #[command(flatten)]
        root: super::trust::RootKeysArgs,
    },
    /// Withdraw a TLS certificate: the CA signs a new revocation list (<DIR>/crl.pem) naming
    /// it, which every TLS session of the lab checks at each handshake and suits with a root
    /// receive with the next bundle or timestamp push. Then issue the holder a new certificate.
    RevokeCert {
        /// The lab's certificate.
        #[arg(long, conflicts_with = "suit")]
        lab: bool,
        /// A suit's certificate, for the suit named.
        #[arg(long, value_name = "DEVICE")]
        suit: Option<String>,
        /// The TLS folder (with the CA).
        #[arg(long, default_value = tls::DEFAULT_TLS_DIR)]
        dir: PathBuf,
    },
    /// The root of trust (after TUF): offline root keys with a threshold, the publish and
    /// timestamp roles, the suits of the lab (docs/trust.md).
    #[command(subcommand)]
    Root(super::trust::RootCommand),
    /// Replace a role's keys with new ones: a new root signed by the old and the new root
    /// keys. Rotating the publish key also recovers suits from a fast-forward attack.
    Rotate(super::trust::RotateArgs),
    /// Remove a key from every role (a new root): bundles or statements it signs are refused.
    Revoke(super::trust::RevokeArgs),
    /// Withdraw a suit (a new root that no longer lists it): the lab counts none of its acks.
    Unenroll(super::trust::UnenrollArgs),
    /// Issue the next timestamp statement (the newest bundle per suit); with --push, send it
    /// and the root chain to every suit the root lists.
    Timestamp(super::trust::TimestampArgs),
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
    /// A model id (or unique prefix), `@alias`, `experiment:model`, or `best`.
    pub model: String,
    /// The suit's device name; repeat it (or separate names with commas) for a group of suits,
    /// published one after another.
    #[arg(long, required = true, value_delimiter = ',')]
    pub suit: Vec<String>,
    /// A staged rollout over the group: this share of the suits first (at least one), then the
    /// rest only when every one of them accepted with a fresh, authenticated ack.
    #[arg(long, value_parser = share)]
    pub stage: Option<f64>,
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
    #[arg(long, default_value = KeysLayout::DEFAULT_LAB_SECRET)]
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

/// A share of a group: above 0 and below 1.
fn share(text: &str) -> std::result::Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(v) if v > 0.0 && v < 1.0 => Ok(v),
        _ => Err(format!("`{text}`: a share above 0 and below 1, e.g. 0.25")),
    }
}

/// A span such as `30s`, `1h` or `1d`, in seconds, above 0.
fn span(text: &str) -> std::result::Result<u64, String> {
    gaitcast_bridge::suit::unit_seconds(text)
        .filter(|&s| s > 0)
        .ok_or_else(|| {
            format!("`{text}`: expected a whole number above 0 with s, m, h or d, e.g. 1h")
        })
}

/// A validity such as `90s`, `30m`, `12h` or `7d`, in seconds: above 0, at most 365 days.
fn validity(text: &str) -> std::result::Result<u64, String> {
    let text = text.trim();
    let seconds = gaitcast_bridge::suit::unit_seconds(text)
        .ok_or_else(|| format!("`{text}`: expected a whole number with s, m, h or d, e.g. 7d"))?;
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
        /// With a root of trust: issue a timestamp statement this often (e.g. 1h, 30s) and push
        /// it with the root chain to every suit the root lists, so that none goes stale.
        #[arg(long, value_name = "SPAN", value_parser = span)]
        renew_every: Option<u64>,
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
            let stem = out
                .clone()
                .unwrap_or_else(|| KeysLayout::relative().lab_stem());
            let (secret, public) = key.write(&stem)?;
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
        KeysCommand::Root(c) => super::trust::root(c),
        KeysCommand::RevokeCert { lab, suit, dir } => {
            let holder = match (suit, lab) {
                (Some(device), _) => Holder::Suit(DeviceName::new(device.as_str())?),
                (None, true) => Holder::Lab,
                (None, false) => anyhow::bail!("whose certificate? give --lab or --suit <device>"),
            };
            let cert = TlsIdentity::of(dir, &holder).cert;
            let r = gaitcast_bridge::crl::revoke(dir, &cert)?;
            println!(
                "certificate {} ({}, serial {}) {}; {} names {} certificate(s): sessions refuse \
                 them from their next handshake (suits with a root get the list with the next \
                 bundle or `keys timestamp --push`; copy it beside ca.crt on the others); issue \
                 a new one after removing {}",
                cert.display(),
                r.common_name,
                r.serial,
                if r.already {
                    "was revoked already"
                } else {
                    "revoked"
                },
                r.crl.display(),
                r.count,
                cert.display()
            );
            Ok(())
        }
        KeysCommand::Rotate(a) => super::trust::rotate(a),
        KeysCommand::Revoke(a) => super::trust::revoke(a),
        KeysCommand::Unenroll(a) => super::trust::unenroll(a),
        KeysCommand::Timestamp(a) => super::trust::timestamp(a),
        KeysCommand::Enroll {
            suit,
            public,
            replace,
            root: root_keys,
        } => {
            let device = DeviceName::new(suit)?;
            let root = super::registry::root()?;
            match gaitcast_lab::suits::enroll(&root, &device, public, *replace)? {
                Enrolled::Already { key_id } => {
                    println!("suit key {key_id} is already enrolled for {device}");
                }
                Enrolled::Now { key_id, path, .. } => println!(
                    "enrolled suit key {key_id} for {device} ({}): acks signed by it can be \
                     recorded as accepted",
                    path.display()
                ),
            }
            super::trust::enroll_in_root(&device, public, root_keys)
        }
    }
}

/// Publishes, waits, records (`gaitcast_lab::publish`), printing as it goes; true when the
/// suit accepted.
pub(super) fn publish_and_record(
    device: &DeviceName,
    entry: &ModelEntry,
    delta: i64,
    lab: &LabArgs,
    note: &str,
) -> Result<gaitcast_lab::publish::Published> {
    let root = super::registry::root()?;
    let net = lab.net.lab();
    let security = lab.net.lab_security(vec![device.to_string()])?;
    let publication = Publication {
        root: &root,
        device,
        entry,
        delta,
        key: &lab.key,
        keys: &KeysLayout::relative(),
        net: &net,
        security: &security,
        timeout: Duration::from_secs_f64(lab.timeout),
        valid_for_s: lab.valid_for_s,
        allow_unenrolled: lab.allow_unenrolled,
        note,
    };
    let published = gaitcast_lab::publish::publish(&publication, &mut print_event)?;
    println!(
        "deployment {}: {} — {}",
        published.deployment, published.outcome, published.said
    );
    Ok(published)
}

/// A publication's progress, as the command prints it.
fn print_event(event: Event) {
    match event {
        Event::Unenrolled { device, path } => eprintln!(
            "warning: no suit key is enrolled for {device} ({}); publishing anyway \
             (--allow-unenrolled): its answer will be recorded unverified-ack, never accepted",
            path.display()
        ),
        Event::Built {
            model_id,
            experiment,
            model,
            delta,
            device,
            sequence,
            valid_for_s,
            bytes,
            sha256,
            key_id,
        } => println!(
            "bundle of {model_id} ({experiment} {model}, δ = {delta}) for {device}, sequence \
             {sequence}, valid for {valid_for_s} s: {bytes} bytes, sha256 {}…, signed by {key_id}",
            &sha256[..16.min(sha256.len())]
        ),
        Event::Publishing {
            key_expr,
            listen,
            connect,
            tls,
            timeout_s,
        } => println!(
            "publishing to {key_expr} (listen {listen:?}, connect {connect:?}, {}); waiting up \
             to {timeout_s} s for the ack",
            if tls {
                "mutual TLS, access control on"
            } else {
                "no TLS"
            }
        ),
        Event::Warning(warning) => eprintln!("{warning}"),
        Event::NotIndexed { id, log, why } => eprintln!(
            "deployment {id} is in {} but not in the catalog yet ({why}); the next open of the \
             catalog indexes it",
            log.display()
        ),
    }
}

pub fn publish(a: &PublishArgs) -> Result<bool> {
    let devices = a
        .suit
        .iter()
        .map(DeviceName::new)
        .collect::<std::result::Result<Vec<_>, _>>()?;
    let mut seen = std::collections::BTreeSet::new();
    if let Some(twice) = devices.iter().find(|d| !seen.insert(d.to_string())) {
        anyhow::bail!("publish: suit {twice} is named twice");
    }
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
    if devices.len() == 1 && a.stage.is_none() {
        return Ok(publish_and_record(&devices[0], &resolved.entry, delta, &a.lab, "")?.accepted);
    }
    super::rollout::rollout(&devices, &resolved.entry, delta, a)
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
    Ok(publish_and_record(
        &device,
        &rollback.previous,
        delta,
        &a.lab,
        &format!("rollback from {current}; "),
    )?
    .accepted)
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
        let security = a
            .net
            .lab_security(gaitcast_lab::suits::enrolled_suits(&root))?;
        let lab = open_lab(&a.net.lab(), &security)?;
        let enrolled = |device: &str| gaitcast_lab::suits::enrolled_key_of(&root, device);
        let live = lab.suit_status_verified(Duration::from_secs_f64(a.timeout), &enrolled)?;
        println!("live ({} answering):", live.len());
        for (s, check) in live {
            let trust = match check {
                Ok(()) => "authenticated".to_string(),
                Err(why) => format!("NOT AUTHENTICATED ({why})"),
            };
            let root = match s.root_version {
                Some(v) => format!(
                    "; root v{v}, announced sequence {}, {}",
                    s.announced_sequence
                        .map_or_else(|| "none".to_string(), |a| a.to_string()),
                    if s.stale {
                        "STALE (no timestamp statement within its window)"
                    } else {
                        "fresh"
                    }
                ),
                None => String::new(),
            };
            println!(
                "  {} [{trust}]: model {} since {} — {} samples, {} accepted, {} rejected ({} \
                 oversized), {} dropped unanswered; highest sequence {}{root}",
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
        BridgeCommand::Serve {
            for_s,
            renew_every,
            net,
        } => {
            let current = gaitcast_lab::suits::current_bundles(&super::registry::root()?);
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
            let root = super::registry::root()?;
            let end = for_s.map(|s| std::time::Instant::now() + Duration::from_secs_f64(s));
            let renew = renew_every.map(Duration::from_secs);
            if renew.is_some() {
                gaitcast_lab::trust::require(&root)?;
            }
            loop {
                let left = end.map(|e| e.saturating_duration_since(std::time::Instant::now()));
                if left == Some(Duration::ZERO) {
                    return Ok(());
                }
                match renew {
                    Some(every) => {
                        let answer_within = every.min(Duration::from_secs(5));
                        super::trust::renew_and_say(&root, &lab, answer_within)?;
                        std::thread::sleep(left.map_or(every, |l| l.min(every)));
                    }
                    None => match left {
                        Some(l) => std::thread::sleep(l),
                        None => std::thread::park(),
                    },
                }
            }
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
