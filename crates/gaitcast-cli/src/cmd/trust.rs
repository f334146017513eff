//! `gaitcast keys root …`, `keys rotate`, `keys revoke`, `keys unenroll`, `keys timestamp`:
//! the root of trust (the workflows are `gaitcast-lab::trust`'s; this parses and prints). The
//! operator's guide is docs/trust.md.

use std::path::PathBuf;
use std::time::Duration;

use anyhow::Result;
use clap::{Args, Subcommand};
use gaitcast_bridge::trust::{RoleName, TrustedRoot};
use gaitcast_lab::trust;
use gaitcast_layout::KeysLayout;
use gaitcast_registry::DeviceName;

use super::bridge::NetArgs;

/// Where the root keys are read (they belong offline: a removable disk, an air-gapped
/// machine's folder), and how long a new root is valid.
#[derive(Args, Clone, Debug)]
pub struct RootKeysArgs {
    /// The folder of the root keys (`<key id>.key`); default keys/root.
    #[arg(long, value_name = "DIR")]
    pub root_keys: Option<PathBuf>,
    /// Days the new root is valid (the lab refuses to sign with an expired root; a suit with a
    /// clock refuses one as a new root).
    #[arg(long, default_value_t = 365, value_parser = clap::value_parser!(u64).range(1..=3650))]
    pub root_valid_days: u64,
}

impl RootKeysArgs {
    pub fn dir(&self) -> PathBuf {
        self.root_keys
            .clone()
            .unwrap_or_else(|| KeysLayout::relative().role_keys(RoleName::Root.name()))
    }

    pub fn valid_for_s(&self) -> u64 {
        self.root_valid_days * 86_400
    }
}

#[derive(Subcommand)]
pub enum RootCommand {
    /// Create the lab's root v1: N root keys of which K sign (into --root-keys; move them
    /// offline afterwards), a publish key (keys/publish/) and a timestamp key
    /// (keys/timestamp/); every suit already enrolled is listed. Suits are then started with
    /// --root registry/trust/roots/1.json.
    Init {
        /// How many root keys.
        #[arg(long, default_value_t = 3)]
        keys: usize,
        /// How many of them must sign a root.
        #[arg(long, default_value_t = 2)]
        threshold: u32,
        #[command(flatten)]
        root: RootKeysArgs,
    },
    /// Show the current root: version, expiry, roles, suits.
    Show,
    /// Sign the same root again as the next version, valid for --root-valid-days from now
    /// (the lab signs nothing with an expired root).
    Renew {
        #[command(flatten)]
        root: RootKeysArgs,
    },
}

#[derive(Args)]
pub struct RotateArgs {
    /// The role whose keys are replaced: root, publish or timestamp.
    #[arg(long, value_parser = parse_role)]
    pub role: RoleName,
    /// How many new keys.
    #[arg(long, default_value_t = 1)]
    pub keys: usize,
    /// How many of them must sign.
    #[arg(long, default_value_t = 1)]
    pub threshold: u32,
    #[command(flatten)]
    pub root: RootKeysArgs,
}

#[derive(Args)]
pub struct RevokeArgs {
    /// The id of the key to remove from every role (`gaitcast keys root show`).
    pub key_id: String,
    #[command(flatten)]
    pub root: RootKeysArgs,
}

#[derive(Args)]
pub struct UnenrollArgs {
    /// The suit to withdraw.
    #[arg(long, value_name = "DEVICE")]
    pub suit: String,
    #[command(flatten)]
    pub root: RootKeysArgs,
}

#[derive(Args)]
pub struct TimestampArgs {
    /// Send the new statement with the root chain to every suit the root lists, and wait for
    /// each answer.
    #[arg(long)]
    pub push: bool,
    /// Seconds to wait for each suit's answer with --push.
    #[arg(long, default_value_t = 5.0)]
    pub timeout: f64,
    #[command(flatten)]
    pub net: NetArgs,
}

fn parse_role(text: &str) -> std::result::Result<RoleName, String> {
    RoleName::parse(text).ok_or_else(|| format!("`{text}`: a role is root, publish or timestamp"))
}

pub fn root(c: &RootCommand) -> Result<()> {
    let registry = super::registry::root()?;
    match c {
        RootCommand::Init {
            keys,
            threshold,
            root,
        } => {
            let made = trust::init(
                &registry,
                &KeysLayout::relative(),
                Some(&root.dir()),
                *keys,
                *threshold,
                root.valid_for_s(),
            )?;
            println!(
                "root v1: {} ({} of {} root keys {} in {}: move them offline); publish key {} \
                 (keys/publish), timestamp key {} (keys/timestamp); suits listed: {}",
                made.root.display(),
                made.threshold,
                made.root_keys.len(),
                made.root_keys.join(", "),
                root.dir().display(),
                made.publish_key,
                made.timestamp_key,
                if made.suits.is_empty() {
                    "none yet".to_string()
                } else {
                    made.suits.join(", ")
                }
            );
            println!(
                "start each suit with --root {} (its first root, trusted as installed)",
                made.root.display()
            );
            Ok(())
        }
        RootCommand::Renew { root } => {
            let (trusted, what) =
                trust::update_root(&registry, &root.dir(), root.valid_for_s(), |r| {
                    Ok(format!("renewed until Unix {}", r.expires_at_unix))
                })?;
            said(&trusted, &what);
            Ok(())
        }
        RootCommand::Show => {
            let t = trust::require(&registry)?;
            let r = t.root();
            println!(
                "root v{} (expires at Unix {})",
                r.version, r.expires_at_unix
            );
            for name in RoleName::ALL {
                let role = r.roles.get(name);
                println!("  {name}: {} of {:?}", role.threshold, role.key_ids);
            }
            println!(
                "  suits: {}",
                r.suits.keys().cloned().collect::<Vec<_>>().join(", ")
            );
            Ok(())
        }
    }
}

fn said(trusted: &TrustedRoot, what: &str) {
    println!(
        "root v{}: {what}; suits take it with their next bundle or `gaitcast keys timestamp --push`",
        trusted.version()
    );
}

pub fn rotate(a: &RotateArgs) -> Result<()> {
    let registry = super::registry::root()?;
    let (trusted, what) = trust::rotate(
        &registry,
        &KeysLayout::relative(),
        &a.root.dir(),
        a.role,
        a.keys,
        a.threshold,
        a.root.valid_for_s(),
    )?;
    said(&trusted, &what);
    Ok(())
}

pub fn revoke(a: &RevokeArgs) -> Result<()> {
    let registry = super::registry::root()?;
    let (trusted, what) = trust::revoke(&registry, &a.root.dir(), &a.key_id, a.root.valid_for_s())?;
    said(&trusted, &what);
    Ok(())
}

pub fn unenroll(a: &UnenrollArgs) -> Result<()> {
    let device = DeviceName::new(a.suit.as_str())?;
    let registry = super::registry::root()?;
    let (trusted, what) =
        trust::update_root(&registry, &a.root.dir(), a.root.valid_for_s(), |root| {
            if !root.withdraw_suit(&device) {
                return Err(gaitcast_lab::LabError::Refused(format!(
                    "root v{} does not list {device}",
                    root.version - 1
                )));
            }
            Ok(format!(
                "{device} withdrawn: the lab counts none of its acks, and the suit refuses this \
                 root"
            ))
        })?;
    said(&trusted, &what);
    Ok(())
}

/// In root mode, lists `device` with `public` in a new root (after `keys enroll` wrote the key
/// file); nothing in key mode.
pub fn enroll_in_root(
    device: &DeviceName,
    public: &std::path::Path,
    root: &RootKeysArgs,
) -> Result<()> {
    let registry = super::registry::root()?;
    if trust::load(&registry)?.is_none() {
        return Ok(());
    }
    let key = gaitcast_bridge::keys::read_public(public)?;
    if trust::require(&registry)?.suit_key(device) == Some(key) {
        println!("the root already lists {device} with this key");
        return Ok(());
    }
    let (trusted, what) = trust::update_root(&registry, &root.dir(), root.valid_for_s(), |r| {
        r.enroll_suit(device, &key);
        Ok(format!("{device} enrolled"))
    })?;
    said(&trusted, &what);
    Ok(())
}

pub fn timestamp(a: &TimestampArgs) -> Result<()> {
    let registry = super::registry::root()?;
    if !a.push {
        let t = trust::require(&registry)?;
        let issued = trust::issue_timestamp(&registry, &t, &KeysLayout::relative(), None)?;
        println!(
            "timestamp {} under root v{}: {} suit(s) announced",
            issued.statement.counter,
            issued.statement.root_version,
            issued.statement.devices.len()
        );
        return Ok(());
    }
    let suits: Vec<String> = trust::require(&registry)?
        .root()
        .suits
        .keys()
        .cloned()
        .collect();
    let lab = gaitcast_bridge::Lab::open_with(&a.net.lab(), &a.net.lab_security(suits)?)?;
    for warning in lab.warnings() {
        eprintln!("{warning}");
    }
    renew_and_say(&registry, &lab, Duration::from_secs_f64(a.timeout))
}

/// Renews the timestamp, pushes it to every listed suit over `lab` and prints each answer.
pub fn renew_and_say(
    registry: &std::path::Path,
    lab: &gaitcast_bridge::Lab,
    timeout: Duration,
) -> Result<()> {
    let (counter, answers) = trust::renew(registry, &KeysLayout::relative(), lab, timeout)?;
    println!("timestamp {counter} pushed to {} suit(s)", answers.len());
    for r in answers {
        println!("  {}: {} — {}", r.device, r.outcome, r.said);
    }
    Ok(())
}
