//! Tests of model entries: defaults, located errors, the canonical round trip.

use super::*;
use serde_yaml::Value as Yaml;

fn parse(yaml: &str) -> Result<ModelSpec, Vec<(String, String)>> {
    let v: Yaml = serde_yaml::from_str(yaml).expect("yaml");
    ModelSpec::parse(&v).map_err(|p| {
        p.into_vec()
            .into_iter()
            .map(|(path, m)| (path.to_string(), m))
            .collect()
    })
}

#[test]
fn defaults_are_the_papers() {
    let ModelSpec::Tcn(t) = parse("arch: tcn").expect("tcn") else {
        panic!("not a tcn")
    };
    assert_eq!(t, TcnSpec::default());
    assert_eq!(t.channels, vec![16, 32, 64]);
    assert_eq!(t.kernel, 5);
    assert_eq!(t.dilations, vec![1, 2, 4]);
    assert_eq!(t.receptive_field(), 57);
    let ModelSpec::RandomForest(f) = parse("arch: random-forest").expect("rf") else {
        panic!("not a forest")
    };
    assert_eq!((f.trees, f.window, f.min_samples_leaf), (100, 60, 5));
    assert_eq!(f.features, WindowStat::ALL.to_vec());
    assert!(parse("arch: transformer").is_ok());
}

#[test]
fn canonical_form_reads_back_as_the_same_spec() {
    let specs = [
        parse("arch: tcn\nchannels: [8, 8]\ndilations: [1, 3]\ncrop: 200\npatience: 3\nval-users: 0\ngrad-clip: 1.5\nmax-steps-per-epoch: 9\naugment: {gain: 0.1}").expect("tcn"),
        parse("arch: transformer\nd-model: 16\nheads: 2\nlr: 3.0e-4").expect("tf"),
        parse("arch: random-forest\nmax-depth: 12\nmax-features: 4\nfeatures: [mean, std]").expect("rf"),
        parse("arch: random-forest\nmax-features: log2").expect("rf"),
    ];
    for spec in specs {
        let back: Yaml = serde_yaml::to_value(spec.to_json()).expect("to yaml");
        assert_eq!(ModelSpec::parse(&back).expect("reads back"), spec);
    }
}

#[test]
fn impossible_values_are_named() {
    let e = parse("arch: tcn\nkernel: 0\nchannels: []\nlr: 0").expect_err("bad");
    assert!(e.contains(&("kernel".into(), "kernel must be >= 1, got 0".into())));
    assert!(e.contains(&("channels".into(), "channels must not be empty".into())));
    assert!(e.contains(&("lr".into(), "lr must be > 0, got 0".into())));
    let e = parse("arch: tcn\nchannels: [16, 0]\ndilations: [1]").expect_err("bad");
    assert!(e.contains(&(
        "channels[1]".into(),
        "channels[1] must be >= 1, got 0".into()
    )));
    assert!(e.contains(&(
        "dilations".into(),
        "dilations has 1 entries but channels has 2 (one dilation per residual block)".into()
    )));
    let e = parse("arch: transformer\nd-model: 30\nheads: 4").expect_err("bad");
    assert_eq!(
        e,
        vec![(
            "heads".into(),
            "d-model (30) must be a multiple of heads (4)".into()
        )]
    );
    let e =
        parse("arch: random-forest\nfeatures: [mean, mean]\nmax-features: half").expect_err("bad");
    assert!(e.contains(&(
        "features[1]".into(),
        "statistic `mean` is listed twice".into()
    )));
    let e = parse("arch: tcn\npatience: 0\ncrop: 0\ngrad-clip: -1").expect_err("bad");
    assert_eq!(
        e,
        vec![
            ("crop".into(), "crop must be >= 1, got 0".into()),
            ("grad-clip".into(), "grad-clip must be > 0, got -1".into()),
            ("patience".into(), "patience must be >= 1, got 0".into()),
        ]
    );
}

#[test]
fn arch_problems() {
    assert_eq!(
        parse("kernel: 5").expect_err("no arch"),
        vec![(
            "".into(),
            "missing field `arch` (one of `tcn`, `transformer`, `random-forest`)".into()
        )]
    );
    assert_eq!(
        parse("arch: lstm").expect_err("unknown arch"),
        vec![(
            "arch".into(),
            "unknown arch `lstm`, expected one of `tcn`, `transformer`, `random-forest`".into()
        )]
    );
    let e = parse("arch: random-forest\nkernel: 5").expect_err("tcn field on a forest");
    assert_eq!(e[0].0, "kernel");
    assert!(e[0].1.starts_with("unknown field `kernel`"), "{}", e[0].1);
}

#[test]
fn the_transformer_design_defaults_to_per_window_and_keeps_old_ids() {
    let ModelSpec::Transformer(t) = parse("arch: transformer").expect("tf") else {
        panic!("not a transformer")
    };
    assert_eq!(t.design, TransformerDesign::PerWindow);
    assert_eq!((t.training.batch, t.training.crop), (8, 64));
    // The canonical form of a spec without `design` has no such key: its run ids are what
    // they were before the key existed; saying `per-window` is the same spec.
    let plain = parse("arch: transformer").expect("tf").to_json();
    assert!(plain.get("design").is_none(), "{plain}");
    assert_eq!(
        parse("arch: transformer\ndesign: per-window")
            .expect("tf")
            .to_json(),
        plain
    );
}

fn json_of(yaml: &str) -> serde_json::Value {
    parse(yaml).expect("valid").to_json()
}

#[test]
fn the_banded_design_trains_at_the_tcn_shape_unless_told() {
    let ModelSpec::Transformer(t) = parse("arch: transformer\ndesign: banded").expect("tf") else {
        panic!("not a transformer")
    };
    assert_eq!(t.design, TransformerDesign::Banded);
    let tcn = Training::tcn();
    assert_eq!((t.training.batch, t.training.crop), (tcn.batch, tcn.crop));
    assert_eq!(t.decoder_layers, 1);
    assert_eq!(json_of("arch: transformer")["decoder-layers"], 2);
    let json = ModelSpec::Transformer(t).to_json();
    assert_eq!(json["design"], "banded");
    assert_ne!(json, parse("arch: transformer").expect("tf").to_json());
    let ModelSpec::Transformer(t) =
        parse("arch: transformer\ndesign: banded\nbatch: 4\ncrop: 100\ndecoder-layers: 2")
            .expect("tf")
    else {
        panic!("not a transformer")
    };
    assert_eq!((t.training.batch, t.training.crop), (4, 100));
    assert_eq!(t.decoder_layers, 2);
    // Reads back as the same spec.
    let spec = ModelSpec::Transformer(t);
    let back: Yaml = serde_yaml::to_value(spec.to_json()).expect("to yaml");
    assert_eq!(ModelSpec::parse(&back).expect("reads back"), spec);
    assert_eq!(
        parse("arch: transformer\ndesign: sliding").expect_err("bad"),
        vec![(
            "design".into(),
            "design must be `per-window` or `banded`, got `sliding`".into()
        )]
    );
}

/// The spec's `train-kernel`, whatever the network says it is.
fn train_kernel_of(spec: &ModelSpec) -> TrainKernel {
    match spec {
        ModelSpec::Tcn(t) => t.train_kernel,
        ModelSpec::Transformer(t) => t.train_kernel,
        ModelSpec::RandomForest(_) => panic!("a forest has no train kernel"),
    }
}

#[test]
fn the_train_kernel_defaults_to_fused_and_only_burn_changes_the_identity() {
    for base in [
        "arch: tcn",
        "arch: transformer\ndesign: banded",
        "arch: transformer",
    ] {
        let spec = parse(base).expect("valid");
        assert_eq!(train_kernel_of(&spec), TrainKernel::Fused, "{base}");
        // The default is not written into the canonical form (the run's identity), so specs
        // from before the key keep their ids; saying `fused` is the same spec.
        let plain = spec.to_json();
        assert!(plain.get("train-kernel").is_none(), "{plain}");
        assert_eq!(
            parse(&format!("{base}\ntrain-kernel: fused"))
                .expect("fused")
                .to_json(),
            plain
        );
        let burn = parse(&format!("{base}\ntrain-kernel: burn")).expect("burn");
        assert_eq!(train_kernel_of(&burn), TrainKernel::Burn, "{base}");
        let json = burn.to_json();
        assert_eq!(json["train-kernel"], "burn");
        assert_ne!(json, plain);
        // Reads back as the same spec.
        let back: Yaml = serde_yaml::to_value(json).expect("to yaml");
        assert_eq!(ModelSpec::parse(&back).expect("reads back"), burn);
        assert_eq!(
            parse(&format!("{base}\ntrain-kernel: autodiff")).expect_err("bad"),
            vec![(
                "train-kernel".into(),
                "train-kernel must be `fused` or `burn`, got `autodiff`".into()
            )]
        );
    }
    // A Random Forest has no such key.
    let e = parse("arch: random-forest\ntrain-kernel: burn").expect_err("not a forest key");
    assert_eq!(e[0].0, "train-kernel");
}
