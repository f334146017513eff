//! `gaitcast quickstart`: the main job on embedded defaults.
//!
//! Today it prepares the data every experiment reads: the synthetic paper-protocol set, and the
//! real HuGaDB import when the raw files are found beside the checkout. The experiment runner,
//! the registry and the report join this job as they land (see ARCHITECTURE.md).

use super::data::{DefectArg, HugadbArgs, OtherArg, SynthArgs, import_hugadb, synthesize};
use anyhow::Result;
use clap::Args;
use gaitcast_data::{Dataset, describe};
use std::path::PathBuf;
use std::process::ExitCode;

#[derive(Args)]
pub struct QuickstartArgs {
    /// Where the raw HuGaDB v1 files are; skipped when absent.
    #[arg(long, default_value = "../shared/datasets/hugadb-v1")]
    pub hugadb: PathBuf,
    /// Folder for the datasets.
    #[arg(long, default_value = "data")]
    pub data: PathBuf,
}

pub fn run(a: QuickstartArgs) -> Result<ExitCode> {
    let synthetic = a.data.join("synthetic");
    synthesize(&SynthArgs {
        out: synthetic.clone(),
        users: 5,
        seed: 0,
    })?;
    print!(
        "\n{}",
        describe::describe(&Dataset::open(&synthetic)?.manifest)
    );
    let mut code = ExitCode::SUCCESS;
    if a.hugadb.is_dir() {
        let out = a.data.join("hugadb-v1");
        code = import_hugadb(&HugadbArgs {
            src: a.hugadb.clone(),
            out: out.clone(),
            gyro_defect: DefectArg::AccelOnly,
            other_activity: OtherArg::KeepUnscored,
        })?;
        print!("\n{}", describe::describe(&Dataset::open(&out)?.manifest));
    } else {
        println!(
            "\n{} not found: skipping the HuGaDB import",
            a.hugadb.display()
        );
    }
    println!("\ndatasets ready under {}/", a.data.display());
    Ok(code)
}
