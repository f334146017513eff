//! How the CLI shows the runner's [`Progress`] events and an import's files: live bars with an
//! ETA on a terminal, plain lines otherwise.
//!
//! - **Bars** (indicatif, on standard error) when both standard output and standard error are
//!   terminals (`--progress auto`, the default) or when asked (`--progress always`): one overall
//!   bar over the runs of an execution (done / to run, the ETA from the finished runs and the
//!   epochs of the running ones) and one bar per running job with its epochs. Every finished run
//!   still prints its one-line summary, above the bars, on standard output.
//! - **Plain lines** when output goes to a file or a pipe (logs, CI, the tests' snapshots) or
//!   with `--progress never`: a line when a run starts, one per epoch and self-labelling day,
//!   and the summary line with the ETA when it ends. No escape codes.
//!
//! The mode is process-wide ([`set_mode`], from the global `--progress` flag); a Slurm task
//! always writes plain lines ([`Reporter::plain`]): its output is a log.

use clap::ValueEnum;
use gaitcast_runner::{EpochProgress, Progress, RunEvent, RunSummary};
use gaitcast_spec::{FoldSpec, RunPlan};
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle, TermLike};
use std::collections::HashMap;
use std::io::{IsTerminal, Write};
use std::sync::{Mutex, OnceLock};
use std::time::{Duration, Instant};

/// When to draw progress bars.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, ValueEnum)]
pub enum ProgressMode {
    /// Bars when standard output and standard error are terminals, plain lines otherwise.
    #[default]
    Auto,
    /// Never bars: plain lines, as in a log.
    Never,
    /// Bars on standard error even when it is not a terminal.
    Always,
}

static MODE: OnceLock<ProgressMode> = OnceLock::new();

/// Sets the process's mode (once, from the command line; later calls are ignored).
pub fn set_mode(mode: ProgressMode) {
    let _ = MODE.set(mode);
}

fn mode() -> ProgressMode {
    MODE.get().copied().unwrap_or_default()
}

/// Whether this process draws bars (see the module docs).
pub fn bars_enabled() -> bool {
    match mode() {
        ProgressMode::Never => false,
        ProgressMode::Always => true,
        // A dumb terminal cannot move the cursor: indicatif would hide the bars, and the plain
        // lines would be missing too.
        ProgressMode::Auto => {
            std::io::stdout().is_terminal()
                && std::io::stderr().is_terminal()
                && std::env::var("TERM").ok().is_none_or(|t| t != "dumb")
        }
    }
}

/// Where bars draw: standard error, forced (`always`) or when it is a terminal.
fn draw_target() -> ProgressDrawTarget {
    if !bars_enabled() {
        return ProgressDrawTarget::hidden();
    }
    match mode() {
        // indicatif hides bars on a non-terminal; `always` writes them regardless.
        ProgressMode::Always => ProgressDrawTarget::term_like_with_hz(Box::new(Stderr), 10),
        _ => ProgressDrawTarget::stderr_with_hz(10),
    }
}

/// Standard error as indicatif's terminal, with ANSI cursor codes, whatever it is connected to.
#[derive(Debug)]
struct Stderr;

impl Stderr {
    fn put(&self, s: &str) -> std::io::Result<()> {
        std::io::stderr().lock().write_all(s.as_bytes())
    }
}

impl TermLike for Stderr {
    fn width(&self) -> u16 {
        std::env::var("COLUMNS")
            .ok()
            .and_then(|c| c.parse().ok())
            .unwrap_or(100)
    }

    fn move_cursor_up(&self, n: usize) -> std::io::Result<()> {
        if n == 0 {
            return Ok(());
        }
        self.put(&format!("\x1b[{n}A"))
    }

    fn move_cursor_down(&self, n: usize) -> std::io::Result<()> {
        if n == 0 {
            return Ok(());
        }
        self.put(&format!("\x1b[{n}B"))
    }

    fn move_cursor_right(&self, n: usize) -> std::io::Result<()> {
        if n == 0 {
            return Ok(());
        }
        self.put(&format!("\x1b[{n}C"))
    }

    fn move_cursor_left(&self, n: usize) -> std::io::Result<()> {
        if n == 0 {
            return Ok(());
        }
        self.put(&format!("\x1b[{n}D"))
    }

    fn write_line(&self, s: &str) -> std::io::Result<()> {
        self.put(&format!("{s}\n"))
    }

    fn write_str(&self, s: &str) -> std::io::Result<()> {
        self.put(s)
    }

    fn clear_line(&self) -> std::io::Result<()> {
        self.put("\r\x1b[2K")
    }

    fn flush(&self) -> std::io::Result<()> {
        std::io::stderr().lock().flush()
    }
}

fn style(template: &str) -> ProgressStyle {
    ProgressStyle::with_template(template)
        .unwrap_or_else(|_| ProgressStyle::default_bar())
        .progress_chars("=> ")
}

/// A bar over the files of an import, with the elapsed time and an ETA (hidden without bars:
/// the import prints its summary either way).
pub fn file_bar(what: &str) -> ProgressBar {
    let bar = ProgressBar::with_draw_target(Some(0), draw_target());
    bar.set_style(style(
        "{prefix} [{bar:30}] {pos}/{len} files, {elapsed} elapsed, ETA {eta} {wide_msg}",
    ));
    bar.set_prefix(what.to_string());
    bar
}

/// `1m05s` or `42s`.
pub fn duration_text(s: f64) -> String {
    let s = s.max(0.0);
    if s >= 3600.0 {
        format!(
            "{}h{:02}m",
            (s / 3600.0) as u64,
            ((s % 3600.0) / 60.0) as u64
        )
    } else if s >= 60.0 {
        format!("{}m{:02}s", (s / 60.0) as u64, (s % 60.0) as u64)
    } else {
        format!("{s:.0}s")
    }
}

/// A run's fold in words: `user 3`, `fold 1/5`, `explicit split`.
pub fn fold_name(plan: &RunPlan) -> String {
    match &plan.fold {
        FoldSpec::LeaveOneUserOut { test_user } => format!("user {test_user}"),
        FoldSpec::KFold { k, index, .. } => format!("fold {index}/{k}"),
        FoldSpec::Explicit { .. } => "explicit split".into(),
    }
}

/// The summary line of a finished run, as every mode prints it: `[2/5] done <summary>`.
pub fn finished_line(done: usize, pending: usize, summary: &RunSummary) -> String {
    format!("[{done}/{pending}] done {summary}")
}

/// A running run: its bar (with bars) and how far it is, for the overall ETA.
struct Active {
    bar: Option<ProgressBar>,
    /// The self-labelling day it is in, of how many (0 of 1 for cross-validation).
    day: usize,
    days: usize,
    /// The share of the current fit's epochs done.
    epochs: f64,
}

impl Active {
    /// The share of the run done, by epochs (a forest stays at 0 until it finishes).
    fn fraction(&self) -> f64 {
        ((self.day as f64 + self.epochs) / self.days.max(1) as f64).clamp(0.0, 1.0)
    }
}

/// What the reporter knows of the execution under way.
struct State {
    started: Instant,
    pending: usize,
    finished: usize,
    active: HashMap<String, Active>,
}

impl State {
    fn new(pending: usize) -> Self {
        Self {
            started: Instant::now(),
            pending,
            finished: 0,
            active: HashMap::new(),
        }
    }

    /// From the finished runs only: the time per run so far times the runs left (at `--jobs N`
    /// the time per run is the throughput, so N jobs are accounted for).
    fn eta_from_finished(&self) -> f64 {
        let elapsed = self.started.elapsed().as_secs_f64();
        elapsed / self.finished.max(1) as f64 * self.pending.saturating_sub(self.finished) as f64
    }

    /// The share of the execution done, counting the running runs' epochs.
    fn fraction(&self) -> f64 {
        let partial: f64 = self.active.values().map(Active::fraction).sum();
        ((self.finished as f64 + partial) / self.pending.max(1) as f64).clamp(0.0, 1.0)
    }

    fn overall_message(&self) -> String {
        let elapsed = self.started.elapsed().as_secs_f64();
        let fraction = self.fraction();
        let eta = if fraction > 0.0 {
            duration_text(elapsed * (1.0 - fraction) / fraction)
        } else {
            "after the first epoch".to_string()
        };
        format!(
            "{}/{} runs, {} running, {} elapsed, ETA {eta}",
            self.finished,
            self.pending,
            self.active.len(),
            duration_text(elapsed)
        )
    }
}

/// The bars of an execution.
struct Bars {
    multi: MultiProgress,
    overall: ProgressBar,
}

/// Units of the overall bar per run: the running runs' epochs move it between runs.
const UNITS: u64 = 1000;

/// Shows the runner's events (safe to call from its worker threads): bars or plain lines.
pub struct Reporter {
    bars: Option<Bars>,
    /// Whether a `Planned` event prints a line (a worker's experiments are not described
    /// beforehand; `run` describes its plan itself).
    announce_plans: bool,
    state: Mutex<State>,
}

impl Reporter {
    /// Bars or plain lines, by the process's mode.
    pub fn new() -> Self {
        if bars_enabled() {
            let multi = MultiProgress::with_draw_target(draw_target());
            let overall = multi.add(ProgressBar::new(0));
            overall.set_style(style("{prefix:>14} [{bar:30}] {msg}"));
            overall.enable_steady_tick(Duration::from_millis(500));
            Self::with_bars(Some(Bars { multi, overall }))
        } else {
            Self::plain()
        }
    }

    /// Plain lines whatever the mode (a Slurm task's log).
    pub fn plain() -> Self {
        Self::with_bars(None)
    }

    fn with_bars(bars: Option<Bars>) -> Self {
        Self {
            bars,
            announce_plans: false,
            state: Mutex::new(State::new(0)),
        }
    }

    /// Also prints a line when an experiment's execution is planned (the worker's log).
    pub fn announcing_plans(mut self) -> Self {
        self.announce_plans = true;
        self
    }

    /// Prints `line` on standard output, above the bars when there are any.
    pub fn println(&self, line: &str) {
        match &self.bars {
            Some(b) => b.multi.suspend(|| println!("{line}")),
            None => println!("{line}"),
        }
    }

    fn eprintln(&self, line: &str) {
        match &self.bars {
            Some(b) => b.multi.suspend(|| eprintln!("{line}")),
            None => eprintln!("{line}"),
        }
    }

    /// Shows one event.
    pub fn event(&self, e: Progress<'_>) {
        let mut state = self.state.lock().unwrap_or_else(|p| p.into_inner());
        match e {
            Progress::Planned {
                experiment,
                total,
                done,
                pending,
            } => {
                *state = State::new(pending);
                if self.announce_plans {
                    self.println(&format!(
                        "{experiment}: {total} runs, {done} done, {pending} to run"
                    ));
                }
                if let Some(b) = &self.bars {
                    b.overall.set_prefix(experiment.to_string());
                    b.overall.set_length(pending as u64 * UNITS);
                    b.overall.set_position(0);
                }
            }
            Progress::RunStarted {
                plan,
                index,
                pending,
            } => {
                let bar = match &self.bars {
                    Some(b) => {
                        let bar = b.multi.add(ProgressBar::new_spinner());
                        bar.set_style(style("{prefix:>14} {spinner} {msg} ({elapsed})"));
                        bar.set_prefix(format!("{} {}", plan.model, fold_name(plan)));
                        bar.set_message("fitting");
                        bar.enable_steady_tick(Duration::from_millis(200));
                        Some(bar)
                    }
                    None => {
                        self.println(&format!(
                            "[{}/{pending}] {} {} seed {} {} …",
                            index + 1,
                            plan.model,
                            fold_name(plan),
                            plan.seed,
                            plan.id
                        ));
                        None
                    }
                };
                state.active.insert(
                    plan.id.to_string(),
                    Active {
                        bar,
                        day: 0,
                        days: 1,
                        epochs: 0.0,
                    },
                );
            }
            Progress::Epoch { plan, epoch } => {
                if let Some(a) = state.active.get_mut(plan.id.as_str()) {
                    a.epochs = epoch.epoch as f64 / epoch.max_epochs.max(1) as f64;
                    if let Some(bar) = &a.bar {
                        show_epoch(bar, &epoch);
                    }
                }
                if self.bars.is_none() {
                    self.println(&format!(
                        "        {} {}: {}",
                        plan.model,
                        fold_name(plan),
                        RunEvent::Epoch(epoch)
                    ));
                }
            }
            Progress::Note { plan, event } => {
                if let RunEvent::Day { day, days, .. } = event
                    && let Some(a) = state.active.get_mut(plan.id.as_str())
                {
                    a.day = day;
                    a.days = days;
                    a.epochs = 0.0;
                    if let Some(bar) = &a.bar {
                        bar.set_prefix(format!(
                            "{} {} day {}/{days}",
                            plan.model,
                            fold_name(plan),
                            day + 1
                        ));
                    }
                }
                // A notice (a training continued from its checkpoint) is printed above the
                // bars too: it says why a run's bar starts part-way.
                if self.bars.is_none() || matches!(event, RunEvent::Notice(_)) {
                    self.println(&format!(
                        "        {} {}: {event}",
                        plan.model,
                        fold_name(plan)
                    ));
                }
            }
            Progress::RunFinished {
                plan,
                pending,
                summary,
                ..
            } => {
                let line = finished_line(state.finished + 1, pending, summary);
                self.end_run(&mut state, plan, line);
            }
            Progress::RunFailed {
                plan,
                pending,
                error,
                seconds,
                ..
            } => {
                let line = format!(
                    "[{}/{pending}] FAILED {} {} {} seed {} in {seconds:.1} s: {error}",
                    state.finished + 1,
                    plan.id.as_str().get(..8).unwrap_or(plan.id.as_str()),
                    plan.model,
                    fold_name(plan),
                    plan.seed
                );
                self.end_run(&mut state, plan, line);
            }
            Progress::RunSkipped {
                plan,
                pending,
                reason,
                ..
            } => {
                let line = format!(
                    "[{}/{pending}] {} {}: {reason}",
                    state.finished + 1,
                    plan.model,
                    fold_name(plan)
                );
                self.end_run(&mut state, plan, line);
            }
            Progress::Warning { message, .. } => self.eprintln(message),
        }
        if let Some(b) = &self.bars {
            let done = state.fraction() * state.pending as f64 * UNITS as f64;
            b.overall.set_position(done as u64);
            b.overall.set_message(state.overall_message());
        }
    }

    /// A run ended (`line` says how): its bar goes, the count and the ETA move on.
    fn end_run(&self, state: &mut State, plan: &RunPlan, line: String) {
        state.finished += 1;
        if let Some(Active { bar: Some(bar), .. }) = state.active.remove(plan.id.as_str()) {
            bar.finish_and_clear();
            if let Some(b) = &self.bars {
                b.multi.remove(&bar);
            }
        }
        if self.bars.is_some() {
            self.println(&line);
        } else {
            // Logs keep today's ETA from the finished runs.
            self.println(&format!(
                "{line} (ETA {})",
                duration_text(state.eta_from_finished())
            ));
        }
    }

    /// Clears the bars (the summary lines stay).
    pub fn finish(&self) {
        if let Some(b) = &self.bars {
            b.overall.finish_and_clear();
            let _ = b.multi.clear();
        }
    }
}

impl Default for Reporter {
    fn default() -> Self {
        Self::new()
    }
}

impl Drop for Reporter {
    fn drop(&mut self) {
        self.finish();
    }
}

/// A job's bar at `epoch`.
fn show_epoch(bar: &ProgressBar, epoch: &EpochProgress) {
    if bar.length() != Some(epoch.max_epochs as u64) {
        bar.set_style(style(
            "{prefix:>14} [{bar:20}] epoch {pos}/{len} {msg} ({elapsed})",
        ));
        bar.set_length(epoch.max_epochs as u64);
    }
    bar.set_position(epoch.epoch as u64);
    let mut msg = format!("loss {:.4}", epoch.train_loss);
    if let Some(v) = epoch.val_loss {
        msg.push_str(&format!(" val {v:.4}"));
    }
    if epoch.best {
        msg.push_str(" (best)");
    }
    bar.set_message(msg);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn durations_read_as_minutes_and_seconds() {
        assert_eq!(duration_text(42.4), "42s");
        assert_eq!(duration_text(65.0), "1m05s");
        assert_eq!(duration_text(3725.0), "1h02m");
        assert_eq!(duration_text(-3.0), "0s");
    }

    #[test]
    fn the_overall_share_counts_running_epochs_and_days() {
        let mut s = State::new(4);
        s.finished = 1;
        s.active.insert(
            "a".into(),
            Active {
                bar: None,
                day: 1,
                days: 2,
                epochs: 0.5,
            },
        );
        // One run done, one three quarters through (day 2 of 2, half its epochs): 1.75 of 4.
        assert!(
            (s.fraction() - 1.75 / 4.0).abs() < 1e-12,
            "{}",
            s.fraction()
        );
        assert!(s.overall_message().starts_with("1/4 runs, 1 running, "));
    }
}
