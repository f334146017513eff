//! The session configuration, the endpoint rules and the access rules.

use gaitcast_bundle::TlsIdentity;

use super::*;

#[test]
fn sessions_are_peers_without_scouting_on_loopback() {
    for net in [NetConfig::lab(), NetConfig::suit()] {
        let config = net.zenoh_config().expect("config");
        let get = |key: &str| config.get_json(key).expect(key);
        assert_eq!(get("mode"), "\"peer\"");
        assert_eq!(get("scouting/multicast/enabled"), "false");
        assert_eq!(get("scouting/gossip/enabled"), "false");
        let endpoints = format!("{}{}", get("listen/endpoints"), get("connect/endpoints"));
        assert!(endpoints.contains("tcp/127.0.0.1:7447"), "{endpoints}");
    }
    let lab = NetConfig::lab().zenoh_config().expect("lab");
    assert_eq!(lab.get_json("connect/endpoints").expect("connect"), "[]");
    // A suit's session reassembles no message over its limit (zenoh's key, checked here
    // against the zenoh version built; its default is 1 GiB).
    let key = "transport/link/rx/max_message_size";
    assert_eq!(lab.get_json(key).expect(key), (1usize << 30).to_string());
    let suit = NetConfig::suit()
        .zenoh_config_with(Some(16 << 20))
        .expect("suit");
    assert_eq!(suit.get_json(key).expect(key), (16usize << 20).to_string());
}

#[test]
fn plain_tcp_off_loopback_needs_the_flag_and_tls_needs_an_identity() {
    let net = |e: &str| NetConfig {
        listen: vec![e.to_string()],
        connect: vec![],
    };
    let plain = Security::default();
    for loopback in [
        "tcp/127.0.0.1:7447",
        "tcp/127.3.4.5:1",
        "tcp/localhost:7447",
        "tcp/[::1]:7447",
        "tcp/127.0.0.1:7447#iface=lo",
    ] {
        net(loopback).check_with(&plain).expect(loopback);
        assert!(net(loopback).warnings(&plain).is_empty(), "{loopback}");
    }
    let insecure = Security {
        insecure_plain_tcp: true,
        ..Security::default()
    };
    for off in [
        "tcp/0.0.0.0:7447",
        "tcp/10.0.0.2:7447",
        "tcp/lab.example:7447",
        "tcp/[::]:1",
    ] {
        let e = net(off).check_with(&plain).expect_err(off).to_string();
        assert!(e.contains(off) && e.contains("--insecure-plain-tcp"), "{e}");
        net(off).check_with(&insecure).expect(off);
        let warnings = net(off).warnings(&insecure);
        assert_eq!(warnings.len(), 1, "{off}");
        assert!(warnings[0].starts_with("warning:"), "{warnings:?}");
    }
    let e = net("tls/10.0.0.2:7447")
        .check_with(&plain)
        .expect_err("tls");
    assert!(e.to_string().contains("--tls-dir"), "{e}");
    let with_tls = Security {
        tls: Some(TlsIdentity::lab(std::path::Path::new("keys/tls"))),
        ..Security::default()
    };
    net("tls/10.0.0.2:7447").check_with(&with_tls).expect("tls");
    assert!(net("tls/10.0.0.2:7447").warnings(&with_tls).is_empty());
}

#[test]
fn access_rules_are_zenoh_configuration_and_name_each_suit() {
    for access in [
        Access::Lab {
            suits: vec!["suit-1".into(), "suit-2".into()],
        },
        Access::Suit {
            device: "suit-1".into(),
        },
    ] {
        let json = access.zenoh_json();
        let mut config = zenoh::Config::default();
        config
            .insert_json5("access_control", &json)
            .unwrap_or_else(|e| panic!("{json}: {e}"));
        let back = config.get_json("access_control").expect("read back");
        assert!(back.contains("\"default_permission\":\"deny\""), "{back}");
        assert!(back.contains("gaitcast-lab"), "{back}");
    }
    let lab = Access::Lab {
        suits: vec!["suit-1".into(), "suit-2".into()],
    }
    .zenoh_json();
    for cn in ["gaitcast-suit-suit-1", "gaitcast-suit-suit-2"] {
        assert!(lab.contains(cn), "{lab}");
    }
    // suit-2 may say things on its own keys only.
    assert!(lab.contains("gaitcast/suits/suit-2/ack"), "{lab}");
    let suit = Access::Suit {
        device: "suit-1".into(),
    }
    .zenoh_json();
    assert!(!suit.contains("suit-2"), "{suit}");
    assert!(suit.contains("gaitcast/suits/suit-1/model"), "{suit}");
}

#[test]
fn bad_endpoints_and_device_names_are_refused() {
    let bad = NetConfig {
        listen: vec!["udp/127.0.0.1:1".into()],
        connect: vec![],
    };
    assert!(
        bad.check()
            .expect_err("udp")
            .to_string()
            .contains("udp/127.0.0.1:1")
    );
    let bad = NetConfig {
        listen: vec!["tcp/127.0.0.1".into()],
        connect: vec![],
    };
    assert!(bad.check().is_err());
    let none = NetConfig {
        listen: vec![],
        connect: vec![],
    };
    assert!(none.check().is_err());
    for name in ["", "a/b", "suit*", "x?y", &"x".repeat(65)] {
        assert!(SuitKeys::new(name).is_err(), "{name:?}");
    }
    let keys = SuitKeys::new("suit-01").expect("ok");
    assert_eq!(keys.model(), "gaitcast/suits/suit-01/model");
    assert_eq!(keys.ack(), "gaitcast/suits/suit-01/ack");
}
