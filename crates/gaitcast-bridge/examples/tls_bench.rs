//! The cost of TLS on publish time: the same model published N times to a suit node
//! over loopback, once over plain tcp and once over mutual TLS with access control, measured
//! in the same run. Prints the median and the minimum of each and their ratio; asserts
//! nothing about speed.
//!
//! ```text
//! cargo run --example tls_bench -- [--reps N]      (default 20)
//! ```
//!
//! What a publication measures: `Lab::publish` from the first put to the suit's signed ack,
//! verified by the lab (the suit verifies each new bundle's signature and freshness, finds the
//! model it already serves, persists the sequence and answers `already-serving`). Every
//! bundle is a new one (a higher sequence), built before the clock starts. The session setup
//! (open, connect, the TLS handshake) is measured apart: the first publication after the
//! suit starts, to accepted.

#[path = "../../gaitcast-bundle/tests/common/mod.rs"]
mod common;
mod shared;

use shared::{free_port, stats};

use std::time::{Duration, Instant};

use gaitcast_bridge::bundle::Bundle;
use gaitcast_bridge::node::{NodeConfig, SuitNode};
use gaitcast_bridge::tls::{self, Holder};
use gaitcast_bridge::{
    Access, Lab, NetConfig, PublishOutcome, Security, SuitKey, SuitKeys, TlsIdentity,
};

struct Run {
    setup_ms: f64,
    publish_ms: Vec<f64>,
}

fn run(
    tls_dir: Option<&std::path::Path>,
    dir: &std::path::Path,
    bundles: &[Bundle],
    suit_key: &SuitKey,
) -> Run {
    let port = free_port();
    let protocol = if tls_dir.is_some() { "tls" } else { "tcp" };
    let endpoint = format!("{protocol}/127.0.0.1:{port}");
    let (lab_security, suit_security) = match tls_dir {
        Some(t) => (
            Security::tls(
                TlsIdentity::lab(t),
                Access::Lab {
                    suits: vec!["suit-1".into()],
                },
            ),
            Security::tls(
                TlsIdentity::suit(
                    t,
                    &gaitcast_bridge::DeviceName::new("suit-1").expect("device"),
                ),
                Access::Suit {
                    device: "suit-1".into(),
                },
            ),
        ),
        None => (Security::default(), Security::default()),
    };
    let keys = SuitKeys::new("suit-1").expect("keys");
    let enrolled = suit_key.public();
    let started = Instant::now();
    let lab = Lab::open_with(
        &NetConfig {
            listen: vec![endpoint.clone()],
            connect: vec![],
        },
        &lab_security,
    )
    .expect("lab");
    let _suit = SuitNode::start(NodeConfig {
        device: "suit-1".into(),
        net: NetConfig {
            listen: vec![],
            connect: vec![endpoint],
        },
        security: suit_security,
        policy: common::policy(&common::lab_key()),
        state_dir: dir.join(format!("state-{protocol}")),
        pipeline: Default::default(),
        identity: Some(suit_key.clone()),
        root: None,
        freshness_window: None,
    })
    .expect("suit");
    let timeout = Duration::from_secs(30);
    let outcome = lab
        .publish(&keys, &bundles[0], Some(&enrolled), timeout)
        .expect("publish");
    assert!(
        matches!(outcome, PublishOutcome::Accepted(_)),
        "{protocol}: {outcome:?}"
    );
    let setup_ms = started.elapsed().as_secs_f64() * 1e3;
    let publish_ms = bundles[1..]
        .iter()
        .map(|b| {
            let t = Instant::now();
            let outcome = lab
                .publish(&keys, b, Some(&enrolled), timeout)
                .expect("publish");
            assert!(
                matches!(outcome, PublishOutcome::Accepted(_)),
                "{protocol}: {outcome:?}"
            );
            t.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    Run {
        setup_ms,
        publish_ms,
    }
}

fn main() {
    let reps = shared::reps();
    let dir = tempfile::tempdir().expect("tempdir");
    let tls_dir = dir.path().join("tls");
    tls::create_ca(&tls_dir, 2).expect("ca");
    tls::issue(&tls_dir, &Holder::Lab, &[], 2).expect("lab certificate");
    tls::issue(
        &tls_dir,
        &Holder::Suit(gaitcast_bridge::DeviceName::new("suit-1").expect("device")),
        &[],
        2,
    )
    .expect("suit certificate");
    let model = common::model_dir(dir.path(), "model", 1);
    let suit_key = SuitKey::from_seed([77; 32]);
    // One series of bundles per transport, each newer than the last (one counter per process).
    let series = |_: &str| -> Vec<Bundle> {
        (0..=reps)
            .map(|_| common::build(&model, "model-a", &common::lab_key()))
            .collect()
    };
    let (tcp_bundles, tls_bundles) = (series("tcp"), series("tls"));
    println!(
        "publishing one model ({} bytes a bundle) {reps} times to a suit node on loopback, \
         after one first publication",
        tcp_bundles[0].bytes.len()
    );
    let tcp = run(None, dir.path(), &tcp_bundles, &suit_key);
    let tls = run(Some(&tls_dir), dir.path(), &tls_bundles, &suit_key);
    let (tcp_med, tcp_min) = stats(tcp.publish_ms.clone());
    let (tls_med, tls_min) = stats(tls.publish_ms.clone());
    println!("transport   setup+first (ms)   publish median (ms)   publish min (ms)");
    println!(
        "tcp         {:>16.1}   {tcp_med:>19.2}   {tcp_min:>16.2}",
        tcp.setup_ms
    );
    println!(
        "tls (mTLS)  {:>16.1}   {tls_med:>19.2}   {tls_min:>16.2}",
        tls.setup_ms
    );
    println!(
        "ratio tls/tcp: setup {:.2}, median {:.2}, min {:.2}",
        tls.setup_ms / tcp.setup_ms,
        tls_med / tcp_med,
        tls_min / tcp_min
    );
}
