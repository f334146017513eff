//! `gaitcast report`: the HTML report of an experiment (and its sweep page, when it sweeps), or
//! a page comparing items side by side, from the registry alone.

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use gaitcast_analysis::compare::{
    Alternative, compare_index_entries, compare_slug, gather_compare, gather_sweep,
    sweep_index_entry,
};
use gaitcast_analysis::report::{experiments, gather, index_entry, open};
use gaitcast_layout::Checkout;
use std::path::PathBuf;

/// The direction of the paired tests of `--compare`, about the earlier item minus the later.
#[derive(Clone, Copy, Default, ValueEnum)]
pub enum AlternativeArg {
    /// No direction: the default.
    #[default]
    TwoSided,
    /// The earlier item scores higher.
    Greater,
    /// The earlier item scores lower.
    Less,
}

impl From<AlternativeArg> for Alternative {
    fn from(a: AlternativeArg) -> Self {
        match a {
            AlternativeArg::TwoSided => Self::TwoSided,
            AlternativeArg::Greater => Self::Greater,
            AlternativeArg::Less => Self::Less,
        }
    }
}

/// `gaitcast report`'s arguments: an experiment's page (or `--all`), or `--compare`.
#[derive(Args)]
pub struct ReportCmd {
    #[command(flatten)]
    pub pages: ReportArgs,
    /// Compare two or more items side by side: experiments (`name`), models of experiments
    /// (`experiment:model`) or runs (an id or a prefix of one).
    #[arg(long, num_args = 2.., value_name = "ITEM", conflicts_with_all = ["experiment", "all"])]
    pub compare: Vec<String>,
    /// The direction of the paired tests of --compare, about each earlier item minus each
    /// later one in the order given.
    #[arg(long, value_enum, default_value_t)]
    pub alternative: AlternativeArg,
}

#[derive(Args)]
pub struct ReportArgs {
    /// The experiment (its name in the registry).
    #[arg(required_unless_present_any = ["all", "compare"])]
    pub experiment: Option<String>,
    /// Output folder; default reports/<experiment> (reports/compare-<items> with --compare).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Refresh every experiment's report, its sweep page, and the index page under reports/.
    #[arg(long)]
    pub all: bool,
}

/// Renders what the command asks for; returns the pages written.
pub fn run_cmd(c: &ReportCmd) -> Result<Vec<PathBuf>> {
    if c.compare.is_empty() {
        return run(&c.pages);
    }
    let checkout = Checkout::new(std::env::current_dir().context("the current folder")?);
    let reg = open(&checkout.registry())?;
    super::registry::say_warnings(reg.warnings().iter().cloned());
    let data = gather_compare(checkout.root(), &reg, &c.compare, c.alternative.into())?;
    let html = gaitcast_report::render_compare(&data)?;
    let dir = c
        .pages
        .out
        .clone()
        .unwrap_or_else(|| checkout.compare_reports(&compare_slug(&c.compare)));
    let page = gaitcast_report::write_report(&dir, &html)?;
    println!("compare: {}", page.display());
    Ok(vec![page])
}

/// Renders the requested experiment pages (and their sweep pages); returns the pages written.
pub fn run(a: &ReportArgs) -> Result<Vec<PathBuf>> {
    let checkout = Checkout::new(std::env::current_dir().context("the current folder")?);
    let reg = open(&checkout.registry())?;
    super::registry::say_warnings(reg.warnings().iter().cloned());
    let base = checkout.reports();
    let names = if a.all {
        experiments(&reg)?
    } else {
        a.experiment.clone().into_iter().collect()
    };
    let mut pages = Vec::new();
    let mut entries = Vec::new();
    for name in &names {
        let data = gather(checkout.root(), &reg, name, &mut |w| eprintln!("{w}"))?;
        let html = gaitcast_report::render_experiment(&data)?;
        let dir = match (&a.out, a.all) {
            (Some(o), false) => o.clone(),
            _ => checkout.experiment_reports(name),
        };
        let page = gaitcast_report::write_report(&dir, &html)?;
        println!("report: {}", page.display());
        // The declared tests of the days, as the page shows them: the answer at a glance.
        for t in &data.days_tests {
            let num = |v: Option<f64>| v.map_or("—".to_string(), |v| format!("{v:+.4}"));
            let p = t.p.map_or("—".to_string(), |p| format!("{p:.2e}"));
            println!(
                "  {}: n = {}, {} higher, HL {} [{}, {}], p = {p}{}: {}",
                t.label,
                t.n,
                t.a_higher,
                num(t.hl_estimate),
                num(t.hl_low),
                num(t.hl_high),
                t.p_holm
                    .map_or(String::new(), |h| format!(" (Holm {h:.2e})")),
                t.verdict
            );
        }
        entries.push(index_entry(&data));
        pages.push(page);
        if let Some(sweep) = gather_sweep(checkout.root(), &reg, name)? {
            let html = gaitcast_report::render_sweep(&sweep)?;
            let page = gaitcast_report::write_page(&dir, "sweep.html", &html)?;
            println!("sweep: {}", page.display());
            entries.push(sweep_index_entry(&sweep));
            pages.push(page);
        }
    }
    if a.all {
        // The deployment page, when something was published or an alias set.
        let fleet = gaitcast_analysis::fleet::gather(&reg)?;
        if !fleet.suits.is_empty() || !fleet.aliases.is_empty() {
            let html = gaitcast_report::render_fleet(&fleet)?;
            let page = gaitcast_report::write_page(&base, "deployments.html", &html)?;
            println!("deployments: {}", page.display());
            entries.push(gaitcast_report::IndexEntry {
                name: "deployments".to_owned(),
                href: "deployments.html".to_owned(),
                description: Some(format!(
                    "which model each of {} suit(s) serves, with the aliases ({}) and every deployment",
                    fleet.suits.len(),
                    fleet.aliases.iter().filter(|a| a.current).count()
                )),
                ..Default::default()
            });
            pages.push(page);
        }
        entries.extend(compare_index_entries(&base));
        let html = gaitcast_report::render_index(&entries)?;
        let page = gaitcast_report::write_report(&base, &html)?;
        println!("index: {}", page.display());
        pages.push(page);
    }
    Ok(pages)
}
