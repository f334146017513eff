//! The cost of the root of trust on publish time: the same model published N times to a suit
//! node over loopback tcp, once in key mode (one lab key, as without a root) and once in root
//! mode (a chain of three roots, each signed by 2 of 3 root keys, and a fresh timestamp
//! statement in every bundle), in the same run. Prints medians and minima and their ratio, and
//! the CPU cost of checking the chain from the first root; asserts nothing about speed.
//!
//! ```text
//! cargo run -p gaitcast-bridge --example trust_bench -- [--reps N]      (default 20)
//! ```
//!
//! A publication is timed from building the bundle (signing included: the lab signs every
//! bundle it publishes) to the suit's signed ack, verified by the lab; the suit checks the
//! header's roots and timestamp, the signatures and freshness, finds the model it serves and
//! answers `already-serving`. The first publication after the suit starts (session setup, and
//! in root mode the whole chain walked from v1) is timed apart.

#[path = "../../gaitcast-bundle/tests/common/mod.rs"]
mod common;
mod shared;

use shared::{free_port, stats};

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{Duration, Instant};

use gaitcast_bridge::bundle::{self, Bundle, BundleSource};
use gaitcast_bridge::node::{NodeConfig, SuitNode};
use gaitcast_bridge::trust::{
    Announced, RoleKeys, RoleName, Root, SignedDoc, Timestamp, TrustMaterial, TrustedRoot, sign_doc,
};
use gaitcast_bridge::{Lab, LabKey, NetConfig, PublishOutcome, SuitKey, SuitKeys};

/// The lab's root chain: v1 → v3, root keys 2 of 3, the publish key rotated at v2 and v3.
struct Chain {
    docs: Vec<SignedDoc>,
    publish: LabKey,
    timestamp: LabKey,
}

fn chain(suit: &SuitKey) -> Chain {
    let root_keys: Vec<LabKey> = (1..=3u8).map(|i| LabKey::from_seed([i; 32])).collect();
    let timestamp = LabKey::from_seed([21; 32]);
    let role = |keys: &[&LabKey], threshold| RoleKeys {
        keys: keys.iter().map(|k| k.public()).collect(),
        threshold,
    };
    let mut root = Root::first_version(
        &role(&root_keys.iter().collect::<Vec<_>>(), 2),
        &role(&[&LabKey::from_seed([11; 32])], 1),
        &role(&[&timestamp], 1),
        u64::MAX,
    );
    root.enroll_suit("suit-1", &suit.public());
    let mut docs = vec![sign_doc(&root, &[&root_keys[0], &root_keys[1]])];
    let mut publish = LabKey::from_seed([11; 32]);
    for seed in [12u8, 13] {
        root = root.next_version(u64::MAX);
        publish = LabKey::from_seed([seed; 32]);
        root.set_role(RoleName::Publish, &[publish.public()], 1);
        docs.push(sign_doc(&root, &[&root_keys[1], &root_keys[2]]));
    }
    Chain {
        docs,
        publish,
        timestamp,
    }
}

fn build(model: &Path, sequence: u64, chain: Option<&Chain>) -> Bundle {
    let devices = ["suit-1".to_string()];
    let source = BundleSource {
        dir: model,
        model_id: "model-a",
        experiment: "bench",
        model: "tcn",
        delta: -27,
        devices: &devices,
        sequence,
        valid_for_s: bundle::DEFAULT_VALID_FOR_S,
    };
    match chain {
        None => bundle::build(&source, &common::lab_key()).expect("build"),
        Some(c) => {
            let announced = BTreeMap::from([(
                "suit-1".to_string(),
                Announced {
                    sequence,
                    model_id: "model-a".into(),
                },
            )]);
            let t = Timestamp::new(3, sequence, announced, gaitcast_layout::now_rfc3339());
            let material = TrustMaterial {
                roots: c.docs.clone(),
                timestamp: Some(sign_doc(&t, &[&c.timestamp])),
                crl: None,
            };
            bundle::build_signed(&source, &[&c.publish], Some(material)).expect("build")
        }
    }
}

struct Run {
    first_ms: f64,
    publish_ms: Vec<f64>,
}

fn run(dir: &Path, model: &Path, reps: usize, chain: Option<&Chain>, suit: &SuitKey) -> Run {
    let port = free_port();
    let endpoint = format!("tcp/127.0.0.1:{port}");
    let keys = SuitKeys::new("suit-1").expect("keys");
    let mode = if chain.is_some() { "root" } else { "key" };
    let started = Instant::now();
    let lab = Lab::open(&NetConfig {
        listen: vec![endpoint.clone()],
        connect: vec![],
    })
    .expect("lab");
    let _suit = SuitNode::start(NodeConfig {
        device: "suit-1".into(),
        net: NetConfig {
            listen: vec![],
            connect: vec![endpoint],
        },
        security: Default::default(),
        policy: common::policy(&common::lab_key()),
        state_dir: dir.join(format!("state-{mode}")),
        pipeline: Default::default(),
        identity: Some(suit.clone()),
        root: chain.map(|c| c.docs[0].clone()),
        freshness_window: Some(Duration::from_secs(3600)),
    })
    .expect("suit");
    let timeout = Duration::from_secs(30);
    let enrolled = suit.public();
    let publish = |sequence| {
        let b = build(model, sequence, chain);
        let outcome = lab
            .publish(&keys, &b, Some(&enrolled), timeout)
            .expect("publish");
        assert!(
            matches!(outcome, PublishOutcome::Accepted(_)),
            "{mode}: {outcome:?}"
        );
    };
    publish(1);
    let first_ms = started.elapsed().as_secs_f64() * 1e3;
    let publish_ms = (2..=reps as u64 + 1)
        .map(|sequence| {
            let t = Instant::now();
            publish(sequence);
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    Run {
        first_ms,
        publish_ms,
    }
}

fn main() {
    let reps = shared::reps();
    let dir = tempfile::tempdir().expect("tempdir");
    let model = common::model_dir(dir.path(), "model", 1);
    let suit = SuitKey::from_seed([77; 32]);
    let c = chain(&suit);
    let key_mode = run(dir.path(), &model, reps, None, &suit);
    let root_mode = run(dir.path(), &model, reps, Some(&c), &suit);
    let (key_med, key_min) = stats(key_mode.publish_ms.clone());
    let (root_med, root_min) = stats(root_mode.publish_ms.clone());
    println!(
        "publishing one model {reps} times to a suit node on loopback tcp, after one first \
         publication (build and sign included)"
    );
    println!("mode                  first (ms)   publish median (ms)   publish min (ms)");
    println!(
        "key (one lab key)     {:>10.1}   {key_med:>19.2}   {key_min:>16.2}",
        key_mode.first_ms
    );
    println!(
        "root (3 roots, 2/3)   {:>10.1}   {root_med:>19.2}   {root_min:>16.2}",
        root_mode.first_ms
    );
    println!(
        "ratio root/key: first {:.2}, median {:.2}, min {:.2}",
        root_mode.first_ms / key_mode.first_ms,
        root_med / key_med,
        root_min / key_min
    );
    // The chain check alone: v1 trusted, v2 and v3 applied (each 2 old + 2 new signatures).
    let n = 200;
    let first = TrustedRoot::first(c.docs[0].clone()).expect("v1");
    let t = Instant::now();
    for _ in 0..n {
        let (last, applied, refused) = first.apply_chain(&c.docs, None, Some("suit-1"));
        assert!(refused.is_none() && applied == 2 && last.version() == 3);
    }
    println!(
        "checking the chain v1 → v3 on the suit: {:.1} µs (mean of {n})",
        t.elapsed().as_secs_f64() * 1e6 / n as f64
    );
}
