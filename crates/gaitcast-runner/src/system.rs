//! What a run costs the machine: CPU time, peak memory, threads, host ([`RunSystem`] in
//! `run.json` and the registry's `run_system` table).
//!
//! A [`Meter`] is started where a run starts and read where it ends, on the thread that runs
//! it. Runs of one execution share a process (`--jobs N` runs N at once), so the process-wide
//! figures are the process's: `cpu_s` is the CPU time of all its threads while the run ran
//! (the run's own when `shared_runs` is 0), and `peak_rss_mb` the process's peak so far.
//! `thread_cpu_s` is the run's own thread's, without the helper threads its parallel kernels
//! use. `shared_runs` counts the runs of this process that overlapped it: those running when
//! it started and those started before it ended. Figures a platform cannot give are `None`
//! (they are read from Linux's `/proc`).

use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};

use gaitcast_registry::RunSystem;

/// Runs being executed in this process now.
static RUNNING: AtomicUsize = AtomicUsize::new(0);
/// Runs started in this process so far.
static STARTED: AtomicU64 = AtomicU64::new(0);

/// A run's measurement, from its start to [`Meter::read`]. Dropping it (however the run ended)
/// takes the run off the process's count.
pub struct Meter {
    process_cpu: Option<f64>,
    thread_cpu: Option<f64>,
    /// Other runs executing when this one started.
    running_before: usize,
    /// Runs started in this process before this one.
    started_before: u64,
}

impl Meter {
    /// Starts measuring on the calling thread.
    pub fn start() -> Self {
        let running_before = RUNNING.fetch_add(1, Ordering::SeqCst);
        let started_before = STARTED.fetch_add(1, Ordering::SeqCst);
        Self {
            process_cpu: cpu_seconds(Who::Process),
            thread_cpu: cpu_seconds(Who::Thread),
            running_before,
            started_before,
        }
    }

    /// The run's figures so far; call it on the thread that started the meter.
    pub fn read(&self) -> RunSystem {
        let started_since = STARTED
            .load(Ordering::SeqCst)
            .saturating_sub(self.started_before + 1);
        let shared = self.running_before as u64 + started_since;
        RunSystem {
            host: Some(crate::claims::host_name()),
            pid: Some(std::process::id()),
            cores: std::thread::available_parallelism()
                .ok()
                .and_then(|n| u32::try_from(n.get()).ok()),
            threads: thread_count(),
            cpu_s: delta(cpu_seconds(Who::Process), self.process_cpu),
            thread_cpu_s: delta(cpu_seconds(Who::Thread), self.thread_cpu),
            peak_rss_mb: peak_rss_mb(),
            shared_runs: u32::try_from(shared).ok(),
        }
    }
}

impl Drop for Meter {
    fn drop(&mut self) {
        RUNNING.fetch_sub(1, Ordering::SeqCst);
    }
}

fn delta(now: Option<f64>, then: Option<f64>) -> Option<f64> {
    Some((now? - then?).max(0.0))
}

#[derive(Clone, Copy)]
enum Who {
    Process,
    Thread,
}

/// CPU time, seconds, read from `/proc` (Linux; `None` elsewhere): the process's user +
/// system time from `/proc/self/stat` (fields 14 and 15, in ticks of `USER_HZ`, which Linux
/// fixes at 100 for user space), the calling thread's time on a CPU from
/// `/proc/thread-self/schedstat` (nanoseconds).
fn cpu_seconds(who: Who) -> Option<f64> {
    match who {
        Who::Process => {
            let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
            // The command name (field 2) may hold spaces: fields are counted after its ')'.
            let rest = &stat[stat.rfind(')')? + 1..];
            let fields: Vec<&str> = rest.split_whitespace().collect();
            // `rest` starts at field 3 (state): utime is field 14, stime 15.
            let ticks = |field: usize| fields.get(field - 3)?.parse::<u64>().ok();
            Some((ticks(14)? + ticks(15)?) as f64 / USER_HZ)
        }
        Who::Thread => {
            let sched = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
            let ns: u64 = sched.split_whitespace().next()?.parse().ok()?;
            Some(ns as f64 * 1e-9)
        }
    }
}

/// Linux's clock ticks per second as `/proc` reports them to user space.
const USER_HZ: f64 = 100.0;

/// A `Key:   value kB` line of `/proc/self/status`.
fn status_field(key: &str) -> Option<String> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    status
        .lines()
        .find_map(|line| line.strip_prefix(key)?.strip_prefix(':'))
        .map(|v| v.trim().to_owned())
}

/// The process's peak resident set, MiB (`VmHWM`).
fn peak_rss_mb() -> Option<f64> {
    let kib: f64 = status_field("VmHWM")?
        .strip_suffix("kB")?
        .trim()
        .parse()
        .ok()?;
    Some(kib / 1024.0)
}

/// The process's threads now (`Threads`).
fn thread_count() -> Option<u32> {
    status_field("Threads")?.parse().ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_busy_run_measures_its_cpu_time_memory_and_overlap() {
        let meter = Meter::start();
        // Work the thread for a while, and hold 64 MiB resident.
        let mut block = vec![1u8; 64 << 20];
        let mut acc = 0u64;
        for round in 0..40u64 {
            for (i, b) in block.iter_mut().enumerate().step_by(64) {
                *b = b.wrapping_add((i as u64 ^ round) as u8);
                acc = acc.wrapping_add(*b as u64);
            }
        }
        assert!(acc > 0);
        let other = Meter::start();
        let read = meter.read();
        drop(other);
        let own = read
            .thread_cpu_s
            .expect("Linux gives the thread's CPU time");
        let all = read.cpu_s.expect("the process's CPU time");
        assert!(own > 0.0, "{read:?}");
        assert!(all + 1e-3 >= own, "{read:?}");
        assert!(read.peak_rss_mb.expect("peak memory") >= 64.0, "{read:?}");
        assert!(read.threads.expect("thread count") >= 1);
        assert!(read.host.is_some() && read.pid == Some(std::process::id()));
        // The meter started while it ran overlaps it (other tests' meters may too).
        assert!(read.shared_runs.expect("count") >= 1, "{read:?}");
    }
}
