//! Experiment specs: YAML files under `experiments/` become validated [`Spec`]s, and a `Spec`
//! on a dataset becomes [`RunPlan`]s with content ids.
//!
//! The stages, each with its own type:
//!
//! 1. **Parse** ([`Spec::parse`], [`Spec::load`]): serde structs with `deny_unknown_fields`
//!    and kebab-case keys; a syntax or type error names the file, line, column and field path.
//! 2. **Validate** (inside `parse`): ranges, lengths, sweep keys and protocol settings; every
//!    problem is reported at once, each located like
//!    `experiments/x.yaml:12:5: models.tcn.kernel: kernel must be >= 1, got 0`.
//! 3. **Check against the data** ([`Spec::validate_against`]) with [`DatasetFacts`] from the
//!    dataset manifest: features, users, sequence counts and lengths.
//! 4. **Plan** ([`Spec::plan`]): sweeps × models × seeds × folds (or new users × orderings ×
//!    arms for the self-labelling days), each run with its resolved config as canonical JSON
//!    and a [`RunId`] hashed from it, the dataset fingerprint and the code version.
//!
//! ```
//! use gaitcast_spec::{DatasetFacts, PlanContext, SequenceFacts, Spec};
//!
//! let yaml = r#"
//! name: demo
//! dataset: { path: data/synthetic, features: [left_thigh_angle, right_thigh_angle] }
//! window: { target-half: 60 }
//! folds: leave-one-user-out
//! seeds: [0]
//! models:
//!   tcn: { arch: tcn, epochs: 2 }
//!   rf: { arch: random-forest, trees: 10 }
//! sweep:
//!   grid: { tcn.lr: [1.0e-3, 3.0e-4] }
//! "#;
//! let spec = Spec::parse(yaml, "experiments/demo.yaml")?;
//! let users: Vec<String> = ["u01", "u02", "u03"].map(String::from).to_vec();
//! let facts = DatasetFacts {
//!     fingerprint: "abc".into(),
//!     features: vec!["left_thigh_angle".into(), "right_thigh_angle".into()],
//!     users: users.clone(),
//!     min_sequence_len: 3000,
//!     sequences_per_user: users.iter().map(|u| (u.clone(), 6)).collect(),
//!     sequences: SequenceFacts::numbered(&users, 6),
//! };
//! let runs = spec.plan(&PlanContext::new(&facts, "gaitcast 0.1.0"))?;
//! assert_eq!(runs.len(), (2 + 1) * 3); // (2 TCN learning rates + 1 forest) × 3 folds
//!
//! let bad = Spec::parse(&yaml.replace("epochs: 2", "kernel: 0"), "experiments/demo.yaml");
//! assert_eq!(
//!     bad.unwrap_err().to_string(),
//!     "experiments/demo.yaml:8:21: models.tcn.kernel: kernel must be >= 1, got 0"
//! );
//! # Ok::<(), gaitcast_spec::SpecError>(())
//! ```

mod check;
pub mod claims;
pub mod compare;
pub mod days_tests;
mod de;
pub mod error;
pub mod model;
pub mod path;
pub mod plan;
mod raw;
pub mod select;
pub mod source;
pub mod spec;
pub mod sweep;

pub use claims::Claim;
pub use compare::{Alternative, CompareMetric, Comparison};
pub use error::{Diagnostic, Diagnostics, SpecError};
pub use model::{
    Arch, Augment, ForestSpec, MaxFeatures, ModelSpec, TcnSpec, Training, TransformerSpec,
    Validation, WindowStat,
};
pub use path::FieldPath;
pub use plan::{
    Arm, DeltaRule, FoldSpec, PlanContext, RUN_ID_LEN, RunId, RunPlan, RunProtocol, SPEC_FORMAT,
};
pub use spec::{
    ArmKind, DatasetFacts, DatasetRef, DayGroups, DaysProtocol, DeltaSource, Edge, Folds, Halving,
    MAX_TARGET_HALF, Model, Protocol, Resources, SequenceFacts, SequenceSelection, Spec,
    StorePredictions, TestDatasetRef, Update, Window,
};
pub use sweep::Variant;
