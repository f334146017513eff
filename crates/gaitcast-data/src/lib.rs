//! Canonical gait data for gaitcast.
//!
//! Every later stage (models, runner, registry, reports, suit) reads one form of data: a dataset
//! folder `data/<dataset>/` holding a `manifest.yaml` and one Parquet file per sequence under
//! `sequences/`. This crate owns that form and everything that produces or slices it:
//!
//! - [`schema`]: classes, labels, features and the in-memory [`Sequence`];
//! - [`manifest`]: the dataset manifest (features with units, classes, rate, source, per-file
//!   quality findings, fingerprint);
//! - [`store`]: Parquet I/O and [`Dataset`], the opened folder;
//! - [`hugadb`]: the importer for the raw HuGaDB v1 recordings;
//! - [`signal`]: resampling with anti-aliasing and the thigh-angle fusion filter;
//! - [`live`]: the causal import one raw sample at a time, as a suit computes it;
//! - [`synth`]: the paper-protocol synthetic generator;
//! - [`window`]: input windows and target-window labels, with sequence edges;
//! - [`folds`]: splits by user (leave-one-user-out, k-fold, explicit, external);
//! - [`describe`]: the readable summary behind `gaitcast data describe`.
//!
//! ```no_run
//! let ds = gaitcast_data::Dataset::open("data/synthetic")?;
//! for seq in ds.load_all()? {
//!     println!("{} {} samples", seq.id, seq.len());
//! }
//! # Ok::<(), gaitcast_data::DataError>(())
//! ```

pub mod describe;
pub mod error;
pub mod folds;
pub mod hugadb;
pub mod live;
pub mod manifest;
pub mod schema;
pub mod signal;
pub mod store;
pub mod synth;
pub mod window;

pub use error::DataError;
pub use manifest::Manifest;
pub use store::Dataset;

pub use schema::{Class, Label, Sequence, UserId};
