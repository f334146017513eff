//! `gaitcast data …`: import, synth, describe, verify.

use anyhow::{Context, Result};
use clap::{Args, Subcommand, ValueEnum};
use gaitcast_data::hugadb::{self, GyroDefectPolicy, ImportOptions, OtherActivityRule, Processing};
use gaitcast_data::{Dataset, describe, synth};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

#[derive(Subcommand)]
pub enum DataCommand {
    /// Import raw recordings into a canonical dataset folder.
    #[command(subcommand)]
    Import(ImportCommand),
    /// Generate the paper's protocol (Sec. IV-D) as a synthetic dataset.
    Synth(SynthArgs),
    /// Print users, sequences, duration per class per user, features and quality findings.
    Describe {
        /// The dataset folder, e.g. data/hugadb-v1.
        dir: PathBuf,
    },
    /// Re-read every sequence file and check it against the manifest's fingerprint.
    Verify {
        /// The dataset folder.
        dir: PathBuf,
    },
}

#[derive(Subcommand)]
pub enum ImportCommand {
    /// HuGaDB v1 raw files (HuGaDB_v1_*.txt), read exactly as upstream distributes them.
    Hugadb(HugadbArgs),
}

#[derive(Clone, Copy, ValueEnum)]
pub enum DefectArg {
    /// Use the accelerometer-only tilt for a leg whose gyroscope is amplified or clipped.
    AccelOnly,
    /// Leave files with a defective thigh gyroscope out.
    Exclude,
    /// Divide an amplified gyroscope by ten (upstream's figure) and keep the fusion filter.
    Rescale,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum OtherArg {
    /// Keep standing and other activities in the sequence, unscored.
    KeepUnscored,
    /// Cut leading and trailing standing / other activities.
    Trim,
}

#[derive(Clone, Copy, ValueEnum)]
pub enum ProcessingArg {
    /// Centred (zero-phase) resampling and smoothing: no delay, but each sample looks ahead.
    ZeroPhase,
    /// One-sided filters, as on a suit: each sample depends only on the past (about 30 ms of
    /// delay).
    Causal,
}

#[derive(Args)]
pub struct HugadbArgs {
    /// Folder with the raw files.
    pub src: PathBuf,
    /// Output dataset folder.
    #[arg(long, default_value = "data/hugadb-v1")]
    pub out: PathBuf,
    /// What to do with a defective (amplified or clipped) thigh gyroscope.
    #[arg(long, value_enum, default_value = "rescale")]
    pub gyro_defect: DefectArg,
    /// What to do with samples that are none of SA, LG, SD.
    #[arg(long, value_enum, default_value = "keep-unscored")]
    pub other_activity: OtherArg,
    /// The resampling / filtering chain; recorded in the manifest's source settings. `causal`
    /// computes what a suit computes; `zero-phase` looks up to 0.33 s ahead (a reference).
    #[arg(long, value_enum, default_value = "causal")]
    pub processing: ProcessingArg,
    /// The source rate (Hz); the files carry no timestamps. Default: upstream's average.
    #[arg(long, default_value_t = hugadb::SOURCE_RATE_HZ)]
    pub rate_in_hz: f64,
}

#[derive(Args)]
pub struct SynthArgs {
    /// Output dataset folder.
    #[arg(long, default_value = "data/synthetic")]
    pub out: PathBuf,
    /// Number of users (six sequences each).
    #[arg(long, default_value_t = 5)]
    pub users: usize,
    /// Random seed; the same seed gives the same data.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

pub fn run(cmd: DataCommand) -> Result<ExitCode> {
    match cmd {
        DataCommand::Import(ImportCommand::Hugadb(a)) => import_hugadb(&a),
        DataCommand::Synth(a) => {
            synthesize(&a)?;
            Ok(ExitCode::SUCCESS)
        }
        DataCommand::Describe { dir } => {
            let ds = Dataset::open(&dir)?;
            print!("{}", describe::describe(&ds.manifest));
            Ok(ExitCode::SUCCESS)
        }
        DataCommand::Verify { dir } => {
            let ds = Dataset::open(&dir)?;
            ds.verify()?;
            println!(
                "{}: {} sequences match {}",
                dir.display(),
                ds.manifest.sequences.len(),
                ds.manifest.fingerprint
            );
            Ok(ExitCode::SUCCESS)
        }
    }
}

/// Imports HuGaDB; exit status 1 when any file was rejected (the good ones are written). Bad
/// cells and a line cut mid-write are repaired with findings and do not fail the import.
pub fn import_hugadb(a: &HugadbArgs) -> Result<ExitCode> {
    let opts = ImportOptions {
        gyro_defect: match a.gyro_defect {
            DefectArg::AccelOnly => GyroDefectPolicy::AccelOnly,
            DefectArg::Exclude => GyroDefectPolicy::Exclude,
            DefectArg::Rescale => GyroDefectPolicy::Rescale,
        },
        other_activity: match a.other_activity {
            OtherArg::KeepUnscored => OtherActivityRule::KeepUnscored,
            OtherArg::Trim => OtherActivityRule::Trim,
        },
        processing: match a.processing {
            ProcessingArg::ZeroPhase => Processing::ZeroPhase,
            ProcessingArg::Causal => Processing::Causal,
        },
        rate_in: a.rate_in_hz,
        ..ImportOptions::default()
    };
    let name = dataset_name(&a.out)?;
    let bar = crate::progress::file_bar("importing");
    let report = hugadb::import_dir(&a.src, &a.out, &name, &opts, &mut |i, n, p| {
        bar.set_length(n as u64);
        bar.set_position(i as u64);
        bar.set_message(
            p.file_name()
                .map(|f| f.to_string_lossy().to_string())
                .unwrap_or_default(),
        );
    })
    .with_context(|| format!("importing {} into {}", a.src.display(), a.out.display()))?;
    bar.finish_and_clear();
    let m = &report.manifest;
    let findings: usize = m.sequences.iter().map(|s| s.findings.len()).sum();
    println!(
        "imported {} sequences of {} users into {} ({} quality findings, {} files rejected)",
        m.sequences.len(),
        m.users().len(),
        a.out.display(),
        findings,
        m.rejected.len()
    );
    for e in &report.errors {
        eprintln!("rejected: {e}");
    }
    Ok(if report.errors.is_empty() {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

pub fn synthesize(a: &SynthArgs) -> Result<()> {
    let cfg = synth::SynthConfig {
        users: a.users,
        seed: a.seed,
        ..synth::SynthConfig::default()
    };
    let start = std::time::Instant::now();
    let m = synth::write(&a.out, &dataset_name(&a.out)?, &cfg)?;
    println!(
        "generated {} sequences of {} users into {} in {:.2} s (seed {})",
        m.sequences.len(),
        m.users().len(),
        a.out.display(),
        start.elapsed().as_secs_f64(),
        a.seed
    );
    Ok(())
}

fn dataset_name(out: &Path) -> Result<String> {
    out.file_name()
        .map(|n| n.to_string_lossy().to_string())
        .filter(|n| !n.is_empty())
        .with_context(|| format!("{}: cannot name a dataset after this path", out.display()))
}
