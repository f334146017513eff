//! The lab side of the suit bridge: `gaitcast keys generate`, `gaitcast publish`,
//! `gaitcast suits`, `gaitcast rollback` and `gaitcast bridge serve`.
//!
//! Models are named as the registry knows them: a model id (or a unique prefix of one),
//! `experiment:model` (the best fold of that model in that experiment, by mean macro AUROC at
//! offset 0 on its held-out users), or `best` (the best TCN in the registry by the same
//! measure). Every publication is recorded in the registry's deployment log with its outcome;
//! the bytes last published to each suit are kept under `registry/suits/<device>/` so that
//! `gaitcast bridge serve` can hand them to suits that join later.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Duration;

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use gaitcast_bridge::bundle::{self, Bundle, BundleSource};
use gaitcast_bridge::{Lab, LabKey, NetConfig, PublishOutcome, SuitKeys};
use gaitcast_registry::{ModelEntry, NewDeployment, Registry};

use super::registry::open_read;

/// Where a session listens and connects; the defaults are the loopback ones.
#[derive(Args, Clone, Debug, Default)]
pub struct NetArgs {
    /// A zenoh endpoint to listen on (repeatable), e.g. tcp/127.0.0.1:7447.
    #[arg(long = "listen", value_name = "ENDPOINT")]
    pub listen: Vec<String>,
    /// A zenoh endpoint to connect to (repeatable).
    #[arg(long = "connect", value_name = "ENDPOINT")]
    pub connect: Vec<String>,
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
}

#[derive(Subcommand)]
pub enum KeysCommand {
    /// Generate the lab's ed25519 key pair: <OUT>.key (secret, mode 0600) and <OUT>.pub.
    Generate {
        #[arg(long, default_value = "keys/lab")]
        out: PathBuf,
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
    /// Seconds to wait for the suit's ack.
    #[arg(long, default_value_t = 10.0)]
    pub timeout: f64,
    #[command(flatten)]
    pub net: NetArgs,
}

#[derive(Args)]
pub struct SuitsArgs {
    /// Also ask the suits on the network for their status.
    #[arg(long)]
    pub live: bool,
    /// Seconds to wait for live answers.
    #[arg(long, default_value_t = 2.0)]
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
        KeysCommand::Generate { out } => {
            let key = LabKey::generate();
            let (secret, public) = key.write(out)?;
            println!(
                "key {}: secret {} (keep it in the lab), public {} (give it to the suits)",
                key.id(),
                secret.display(),
                public.display()
            );
            Ok(())
        }
    }
}

pub(crate) fn quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', "''"))
}

/// The SQL for the models whose id starts with `prefix`.
pub(crate) fn by_id_prefix(prefix: &str) -> String {
    format!(
        "SELECT model_id FROM models WHERE starts_with(model_id, {}) ORDER BY 1",
        quote(prefix)
    )
}

/// The first column of `sql`'s rows, as model ids.
pub(crate) fn model_ids(reg: &Registry, sql: &str) -> Result<Vec<String>> {
    Ok(reg
        .query(sql)?
        .rows
        .iter()
        .filter_map(|row| row[0].as_str().map(str::to_string))
        .collect())
}

/// A model resolved from the registry, with the δ its bundle carries.
struct Resolved {
    entry: ModelEntry,
    delta: i64,
    how: String,
}

fn resolve(reg: &Registry, reference: &str, delta: Option<i64>) -> Result<Resolved> {
    let ranked = |filter: &str| -> Result<Option<(String, f64)>> {
        let sql = format!(
            "SELECT m.model_id, avg(x.value) AS auroc FROM models AS m \
             JOIN run_metrics AS x ON x.run_id = m.run_id \
             WHERE x.metric = 'auroc' AND x.class = 'macro' AND x.\"offset\" = 0 {filter} \
             GROUP BY m.model_id ORDER BY auroc DESC, m.model_id LIMIT 1"
        );
        let r = reg.query(&sql)?;
        Ok(r.rows.first().and_then(|row| {
            Some((
                row[0].as_str()?.to_string(),
                row[1].as_f64().unwrap_or(f64::NAN),
            ))
        }))
    };
    let (model_id, how) = if reference == "best" {
        let (id, auroc) =
            ranked("AND m.arch = 'tcn'")?.context("no TCN model with metrics in the registry")?;
        (
            id,
            format!("best TCN in the registry (AUROC {auroc:.3} at offset 0)"),
        )
    } else if let Some((experiment, model)) = reference.split_once(':') {
        let filter = format!(
            "AND m.model = {} AND m.run_id IN (SELECT run_id FROM experiment_runs \
             WHERE experiment = {})",
            quote(model),
            quote(experiment)
        );
        let (id, auroc) = ranked(&filter)?.with_context(|| {
            format!("no model {model:?} with metrics in experiment {experiment:?}")
        })?;
        (
            id,
            format!("best fold of {reference} (AUROC {auroc:.3} at offset 0)"),
        )
    } else {
        let ids = model_ids(reg, &by_id_prefix(reference))?;
        match ids.as_slice() {
            [id] => (id.clone(), "by id".to_string()),
            [] => bail!(
                "no model {reference:?} in the registry (try `gaitcast query \"SELECT * FROM models\"`)"
            ),
            _ => bail!(
                "{reference:?} matches {} models: {}",
                ids.len(),
                ids.join(", ")
            ),
        }
    };
    let entry = reg
        .model(&model_id)?
        .with_context(|| format!("model {model_id} vanished from the catalog"))?;
    let delta = match delta {
        Some(d) => d,
        None => experiment_delta(reg, &entry)?,
    };
    Ok(Resolved { entry, delta, how })
}

/// δ of the model's experiment: the offset with the best mean macro AUROC over its users.
fn experiment_delta(reg: &Registry, entry: &ModelEntry) -> Result<i64> {
    let r = reg.query(&format!(
        "SELECT \"offset\", avg(value) FROM experiment_metrics WHERE experiment = {} \
         AND model = {} AND metric = 'auroc' AND class = 'macro' GROUP BY 1 ORDER BY 1",
        quote(&entry.experiment),
        quote(&entry.model)
    ))?;
    let offsets: Vec<i32> = r
        .rows
        .iter()
        .filter_map(|row| row[0].as_i64().map(|o| o as i32))
        .collect();
    let auroc: Vec<Option<f64>> = r.rows.iter().map(|row| row[1].as_f64()).collect();
    if offsets.is_empty() {
        return Ok(0);
    }
    Ok(i64::from(
        gaitcast_eval::select_delta(&offsets, &auroc)?.offset,
    ))
}

fn build(entry: &ModelEntry, delta: i64, key: &LabKey) -> Result<Bundle> {
    Ok(bundle::build(
        &BundleSource {
            dir: &entry.dir,
            model_id: &entry.model_id,
            experiment: &entry.experiment,
            model: &entry.model,
            delta,
        },
        key,
    )?)
}

/// Keeps the bytes last published to a suit, for `gaitcast bridge serve`.
fn keep_bundle(root: &Path, device: &str, bundle: &Bundle) -> Result<()> {
    let dir = root.join("suits").join(device);
    std::fs::create_dir_all(&dir).with_context(|| format!("creating {}", dir.display()))?;
    gaitcast_data::store::write_atomic(&dir.join("current.bundle"), &bundle.bytes)?;
    Ok(())
}

/// Publishes, waits, records; true when the suit accepted.
fn publish_and_record(
    device: &str,
    entry: &ModelEntry,
    delta: i64,
    lab: &LabArgs,
    note: &str,
) -> Result<bool> {
    let keys = SuitKeys::new(device)?;
    let key = LabKey::read(&lab.key)
        .with_context(|| "the lab key (create one with `gaitcast keys generate`)".to_string())?;
    let bundle = build(entry, delta, &key)?;
    println!(
        "bundle of {} ({} {}, δ = {delta}): {} bytes, sha256 {}…, signed by {}",
        entry.model_id,
        entry.experiment,
        entry.model,
        bundle.bytes.len(),
        &bundle.sha256[..16],
        key.id()
    );
    let net = lab.net.lab();
    let session = Lab::open(&net)?;
    println!(
        "publishing to {} (listen {:?}, connect {:?}); waiting up to {} s for the ack",
        keys.model(),
        net.listen,
        net.connect,
        lab.timeout
    );
    let outcome = session.publish(&keys, &bundle, Duration::from_secs_f64(lab.timeout))?;
    drop(session);
    let detail = match outcome.ack() {
        Some(ack) => format!(
            "{note}sha256={}; {}: {}",
            bundle.sha256, ack.code, ack.reason
        ),
        None => format!(
            "{note}sha256={}; no ack within {} s",
            bundle.sha256, lab.timeout
        ),
    };
    let root = super::registry::root()?;
    let mut reg = Registry::open(&root)?;
    let recorded = reg.record_deployment(NewDeployment {
        suit: device,
        model_id: &entry.model_id,
        outcome: outcome.name(),
        detail: Some(&detail),
    })?;
    if matches!(outcome, PublishOutcome::Accepted(_)) {
        keep_bundle(&root, device, &bundle)?;
    }
    println!(
        "deployment {}: {} — {}",
        recorded.id,
        outcome.name(),
        outcome.ack().map_or("no answer", |a| a.reason.as_str())
    );
    Ok(matches!(outcome, PublishOutcome::Accepted(_)))
}

pub fn publish(a: &PublishArgs) -> Result<bool> {
    let resolved = {
        let reg = open_read()?;
        resolve(&reg, &a.model, a.delta)?
    };
    println!("model {}: {}", resolved.entry.model_id, resolved.how);
    publish_and_record(&a.suit, &resolved.entry, resolved.delta, &a.lab, "")
}

/// The model a suit serves now (its last accepted deployment) and the one before it.
fn accepted_history(reg: &Registry, suit: &str) -> Result<Vec<String>> {
    Ok(reg
        .deployments_for(suit)?
        .into_iter()
        .filter(|d| d.outcome == "accepted")
        .map(|d| d.model_id)
        .collect())
}

pub fn rollback(a: &RollbackArgs) -> Result<bool> {
    let reg = open_read()?;
    let history = accepted_history(&reg, &a.suit)?;
    let Some(current) = history.last() else {
        bail!("suit {:?} has no accepted deployment to roll back", a.suit);
    };
    let Some(previous) = history.iter().rev().find(|m| *m != current) else {
        bail!(
            "suit {:?} has only ever accepted {current}: nothing to roll back to",
            a.suit
        );
    };
    let entry = reg
        .model(previous)?
        .with_context(|| format!("the previous model {previous} is no longer in the registry"))?;
    let delta = experiment_delta(&reg, &entry)?;
    drop(reg);
    println!("rolling {} back from {current} to {previous}", a.suit);
    publish_and_record(
        &a.suit,
        &entry,
        delta,
        &a.lab,
        &format!("rollback from {current}; "),
    )
}

pub fn suits(a: &SuitsArgs) -> Result<()> {
    let reg = open_read()?;
    let r = reg.query(
        "SELECT suit, id, model_id, outcome, published_at, detail FROM deployments \
         ORDER BY suit, id",
    )?;
    let mut by_suit: BTreeMap<String, Vec<Vec<String>>> = BTreeMap::new();
    for row in &r.rows {
        let cells: Vec<String> = row
            .iter()
            .map(|v| match v.as_str() {
                Some(s) => s.to_string(),
                None => v.as_i64().map(|i| i.to_string()).unwrap_or_default(),
            })
            .collect();
        by_suit.entry(cells[0].clone()).or_default().push(cells);
    }
    if by_suit.is_empty() {
        println!("no deployments yet (gaitcast publish <model> --suit <device>)");
    }
    for (suit, rows) in &by_suit {
        let serving = rows
            .iter()
            .rev()
            .find(|c| c[3] == "accepted")
            .map_or("nothing accepted yet", |c| c[2].as_str());
        println!("{suit}: serves {serving}");
        for c in rows {
            println!("  #{:<3} {}  {:<9} {}  {}", c[1], c[4], c[3], c[2], c[5]);
        }
    }
    if a.live {
        let lab = Lab::open(&a.net.lab())?;
        let live = lab.suit_status(Duration::from_secs_f64(a.timeout))?;
        println!("live ({} answering):", live.len());
        for s in live {
            println!(
                "  {}: model {} since {} — {} samples, {} accepted, {} rejected",
                s.device,
                s.model_id.as_deref().unwrap_or("none"),
                s.since.as_deref().unwrap_or("-"),
                s.samples,
                s.accepted,
                s.rejected
            );
        }
    }
    Ok(())
}

pub fn bridge(c: &BridgeCommand) -> Result<()> {
    match c {
        BridgeCommand::Serve { for_s, net } => {
            let root = super::registry::root()?.join("suits");
            let mut current = BTreeMap::new();
            if let Ok(entries) = std::fs::read_dir(&root) {
                for entry in entries.flatten() {
                    let file = entry.path().join("current.bundle");
                    if let (Some(device), Ok(bytes)) = (
                        entry.file_name().to_str().map(str::to_string),
                        std::fs::read(&file),
                    ) {
                        current.insert(device, bytes);
                    }
                }
            }
            let config = net.lab();
            let lab = Lab::open(&config)?;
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
