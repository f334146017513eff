//! What the two streaming benchmarks share: `stream` here and `pipeline` in `gaitcast-suit`
//! (which includes this file by path, as a bench cannot depend on another crate's benches). Both
//! time the paper's TCN, untrained, on the thigh angles of one synthetic walking sequence, and
//! both run the same way: criterion's figures, then a `RATIO` line measured side by side.

use std::time::Duration;

use criterion::Criterion;
use gaitcast_data::Sequence;
use gaitcast_data::synth::{SynthConfig, generate};
use gaitcast_models::stream::timing::untrained_paper_tcn;
use gaitcast_models::{Normalization, TrainedModel};

/// The network's inputs.
pub const FEATURES: [&str; 2] = ["left_thigh_angle", "right_thigh_angle"];

/// The paper's TCN over [`FEATURES`], seed 0: thigh angles in degrees, scaled by 20 as a fitted
/// normalisation would roughly do (the cost does not depend on the values).
pub fn paper_tcn() -> TrainedModel {
    let norm = Normalization {
        mean: vec![0.0, 0.0],
        std: vec![20.0, 20.0],
    };
    untrained_paper_tcn(&FEATURES.map(String::from), norm, 0).expect("the paper's TCN")
}

/// The longest sequence of the default synthetic set (it has the angles and their velocities).
pub fn walking_sequence() -> Sequence {
    generate(&SynthConfig::default())
        .expect("synthetic data")
        .into_iter()
        .max_by_key(|s| s.len())
        .expect("a sequence")
}

/// A bench's `main`: criterion's measurements of `bench` on the paper's TCN and `input` (1 s
/// warm-up, 3 s measurement, the command line's options on top, so `-- --test` runs each
/// function once), its summary, then `ratio`'s side-by-side figures.
pub fn run<I: ?Sized>(
    input: &I,
    bench: impl FnOnce(&mut Criterion, &TrainedModel, &I),
    ratio: impl FnOnce(&TrainedModel, &I),
) {
    let model = paper_tcn();
    let mut c = Criterion::default()
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
        .configure_from_args();
    bench(&mut c, &model, input);
    c.final_summary();
    ratio(&model, input);
}
