//! Claims: which worker computes a run, safe across processes and hosts that share the registry.
//!
//! A claim is the file `claims/<run-id>`, holding who made it ([`ClaimInfo`]: host, pid, a random
//! token, when). It is *created whole*: written and fsynced under a temporary name, then
//! hard-linked into place, which fails if the name exists, so no reader ever sees a half-written
//! claim and at most one creator wins. It is a *lease*: the holder refreshes the file's mtime
//! every quarter of the lease ([`lease`], `GAITCAST_LEASE_S`, default 120 s); a claim whose mtime
//! is older than the lease is stale (its worker died, was killed or lost the filesystem) and
//! the next worker moves it aside and claims the run. Liveness never looks at pids, which mean
//! nothing on another host.
//!
//! Exactly-once commit does not rest on the lease alone: a worker commits a run folder only if
//! the claim file still holds its token ([`Claim::still_held`]) and the run is not already done,
//! so a worker that was suspended past its lease and overtaken discards its work.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, SystemTime};

use gaitcast_layout::{RegistryLayout, fs};
use serde::{Deserialize, Serialize};

use crate::error::RunnerError;
use crate::runner::layout_error;

/// The default lease.
pub const DEFAULT_LEASE: Duration = Duration::from_secs(120);

/// How long a claim lives without a heartbeat: `GAITCAST_LEASE_S` seconds, or 120.
pub fn lease() -> Duration {
    std::env::var("GAITCAST_LEASE_S")
        .ok()
        .and_then(|s| s.trim().parse::<f64>().ok())
        .filter(|s| s.is_finite() && *s > 0.0)
        .map_or(DEFAULT_LEASE, Duration::from_secs_f64)
}

/// What a claim file holds.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ClaimInfo {
    pub host: String,
    pub pid: u32,
    pub token: String,
    pub since: String,
}

/// This machine's name (for claims and the execution log).
pub fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .ok()
        .or_else(|| std::env::var("HOSTNAME").ok())
        .map(|h| h.trim().to_string())
        .filter(|h| !h.is_empty())
        .unwrap_or_else(|| "unknown-host".to_string())
}

fn token() -> String {
    use rand::Rng;
    let bytes: [u8; 12] = rand::rng().random();
    hex::encode(bytes)
}

/// A held claim; dropping it stops the heartbeat and removes the claim (if still ours).
pub struct Claim {
    path: PathBuf,
    info: ClaimInfo,
    stop: Arc<AtomicBool>,
    heartbeat: Option<std::thread::JoinHandle<()>>,
}

impl std::fmt::Debug for Claim {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Claim")
            .field("path", &self.path)
            .field("info", &self.info)
            .finish_non_exhaustive()
    }
}

/// Who holds run `id`'s live claim, if it has one ([`is_claimed`] with the default lease).
pub fn live_claim(layout: &RegistryLayout, id: &str) -> Option<ClaimInfo> {
    is_claimed(layout, id, lease())
        .then(|| read_info(&layout.claim(id)))
        .flatten()
}

fn read_info(path: &Path) -> Option<ClaimInfo> {
    let text = std::fs::read_to_string(path).ok()?;
    serde_json::from_str(&text).ok()
}

fn age(path: &Path) -> Option<Duration> {
    let modified = std::fs::metadata(path).ok()?.modified().ok()?;
    // A clock a little behind another host's reads as age zero, never as negative.
    Some(
        SystemTime::now()
            .duration_since(modified)
            .unwrap_or_default(),
    )
}

/// True while run `id` has a live claim: one whose lease runs and whose holder is not known
/// to be gone.
pub fn is_claimed(layout: &RegistryLayout, id: &str, lease: Duration) -> bool {
    let path = layout.claim(id);
    age(&path).is_some_and(|age| age < lease) && !holder_gone(&path)
}

/// True when the claim was made on this host by a process that no longer exists: its lease
/// need not run out (a killed local worker's run resumes at once). On another host a pid
/// means nothing, and there only the lease decides.
fn holder_gone(path: &Path) -> bool {
    read_info(path).is_some_and(|info| {
        info.host == host_name() && cfg!(target_os = "linux") && process_gone(info.pid)
    })
}

/// Whether process `pid` of this host has ended: no `/proc/<pid>`, or a zombie (it has exited
/// and only waits for its parent to reap it; in a container whose first process does not reap,
/// a killed worker stays one for a while).
fn process_gone(pid: u32) -> bool {
    match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
        // `pid (comm) state …`: the state follows the last `)` (comm may hold one).
        Ok(stat) => stat
            .rsplit_once(')')
            .and_then(|(_, rest)| rest.trim_start().chars().next())
            .is_some_and(|state| matches!(state, 'Z' | 'X')),
        Err(_) => !Path::new(&format!("/proc/{pid}")).exists(),
    }
}

fn touch(path: &Path) -> std::io::Result<()> {
    std::fs::OpenOptions::new()
        .write(true)
        .open(path)?
        .set_modified(SystemTime::now())
}

/// Tries to claim run `id`: `Some` when this worker now holds it, `None` when a live lease of
/// another worker does.
pub fn try_claim(
    layout: &RegistryLayout,
    id: &str,
    lease: Duration,
) -> Result<Option<Claim>, RunnerError> {
    let dir = layout.claims();
    fs::create_dir_all(&dir).map_err(layout_error)?;
    let path = layout.claim(id);
    let info = ClaimInfo {
        host: host_name(),
        pid: std::process::id(),
        token: token(),
        since: gaitcast_layout::now_rfc3339(),
    };
    let json = serde_json::to_vec(&info).map_err(|e| RunnerError::Plan(e.to_string()))?;
    let staged = dir.join(format!(".claim-{id}-{}", info.token));
    fs::write_atomic(&staged, &json).map_err(layout_error)?;
    let result = (|| {
        // Two rounds: a stale claim moved aside makes room for exactly one new link.
        for _ in 0..3 {
            match std::fs::hard_link(&staged, &path) {
                Ok(()) => {
                    fs::sync_dir(&dir).map_err(layout_error)?;
                    return Ok(true);
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    match age(&path) {
                        // Vanished between the link and the look (released): try again.
                        None => continue,
                        Some(age) if age < lease && !holder_gone(&path) => return Ok(false),
                        Some(_) => {
                            // Stale: move it aside under a name only we use; whoever loses
                            // this race finds the name gone and tries again.
                            let aside = dir.join(format!(".stale-{id}-{}", info.token));
                            if std::fs::rename(&path, &aside).is_ok() {
                                let _ = std::fs::remove_file(&aside);
                            }
                        }
                    }
                }
                Err(e) => return Err(RunnerError::io(&path, e)),
            }
        }
        Ok(false)
    })();
    let _ = std::fs::remove_file(&staged);
    if !result? {
        return Ok(None);
    }
    let stop = Arc::new(AtomicBool::new(false));
    let heartbeat = {
        let (path, token, stop) = (path.clone(), info.token.clone(), Arc::clone(&stop));
        let period = (lease / 4).max(Duration::from_millis(50));
        std::thread::Builder::new()
            .name(format!("lease {id}"))
            .spawn(move || {
                let tick = Duration::from_millis(50).min(period);
                let mut waited = Duration::ZERO;
                while !stop.load(Ordering::Relaxed) {
                    std::thread::sleep(tick);
                    waited += tick;
                    if waited >= period {
                        waited = Duration::ZERO;
                        if read_info(&path).is_some_and(|i| i.token == token) {
                            let _ = touch(&path);
                        }
                    }
                }
            })
            .ok()
    };
    Ok(Some(Claim {
        path,
        info,
        stop,
        heartbeat,
    }))
}

impl Claim {
    /// Who holds it (this worker).
    pub fn info(&self) -> &ClaimInfo {
        &self.info
    }

    /// True while the claim file still holds this worker's token (no one took it over).
    pub fn still_held(&self) -> bool {
        read_info(&self.path).is_some_and(|i| i.token == self.info.token)
    }
}

impl Drop for Claim {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(h) = self.heartbeat.take() {
            let _ = h.join();
        }
        if self.still_held() {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn layout() -> (tempfile::TempDir, RegistryLayout) {
        let dir = tempfile::tempdir().expect("tempdir");
        let layout = RegistryLayout::new(dir.path().join("registry"));
        (dir, layout)
    }

    /// Writes a claim of `info` for run `id`, as a worker would have left it.
    fn write_claim(layout: &RegistryLayout, id: &str, info: &ClaimInfo) {
        fs::create_dir_all(&layout.claims()).expect("mkdir");
        std::fs::write(layout.claim(id), serde_json::to_vec(info).expect("json")).expect("write");
    }

    fn set_age(path: &Path, age: Duration) {
        std::fs::OpenOptions::new()
            .write(true)
            .open(path)
            .expect("open")
            .set_modified(SystemTime::now() - age)
            .expect("set mtime");
    }

    #[test]
    fn a_claim_is_created_whole_and_exclusive_while_its_lease_lives() {
        let (_dir, layout) = layout();
        let lease = Duration::from_secs(60);
        let first = try_claim(&layout, "run1", lease)
            .expect("claim")
            .expect("free");
        let on_disk = read_info(&layout.claim("run1")).expect("a whole claim");
        assert_eq!(&on_disk, first.info());
        assert_eq!(on_disk.pid, std::process::id());
        assert!(
            try_claim(&layout, "run1", lease).expect("claim").is_none(),
            "held"
        );
        // No temporary names are left behind.
        let names: Vec<String> = std::fs::read_dir(layout.claims())
            .expect("list")
            .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names, vec!["run1".to_string()]);
        drop(first);
        assert!(!layout.claim("run1").exists(), "released");
        assert!(try_claim(&layout, "run1", lease).expect("claim").is_some());
    }

    #[test]
    fn a_stale_lease_is_taken_over_and_the_old_holder_cannot_commit() {
        let (_dir, layout) = layout();
        let lease = Duration::from_secs(60);
        let old = try_claim(&layout, "run2", Duration::from_secs(3600))
            .expect("claim")
            .expect("free");
        // Its heartbeat would refresh it; stop the clock by ageing it past the lease as a dead
        // host's claim would be.
        old.stop.store(true, Ordering::Relaxed);
        std::thread::sleep(Duration::from_millis(120));
        set_age(&layout.claim("run2"), Duration::from_secs(600));
        let new = try_claim(&layout, "run2", lease)
            .expect("claim")
            .expect("stale: taken over");
        assert!(new.still_held());
        assert!(
            !old.still_held(),
            "the overtaken worker sees it lost the claim"
        );
        drop(old);
        assert!(
            layout.claim("run2").exists(),
            "dropping a lost claim leaves the new one"
        );
        assert!(new.still_held());
    }

    #[test]
    fn the_heartbeat_keeps_a_short_lease_alive() {
        let (_dir, layout) = layout();
        let lease = Duration::from_millis(400);
        let held = try_claim(&layout, "run3", lease)
            .expect("claim")
            .expect("free");
        std::thread::sleep(Duration::from_millis(1200));
        assert!(
            try_claim(&layout, "run3", lease).expect("claim").is_none(),
            "refreshed every quarter lease, so never stale while held"
        );
        assert!(held.still_held());
    }

    #[test]
    fn a_claim_of_a_dead_process_on_this_host_is_taken_over_at_once() {
        let (_dir, layout) = layout();
        let mut info = ClaimInfo {
            host: host_name(),
            pid: u32::MAX, // above Linux's pid_max: no such process
            token: "t".into(),
            since: "now".into(),
        };
        write_claim(&layout, "run5", &info);
        assert!(
            try_claim(&layout, "run5", DEFAULT_LEASE)
                .expect("claim")
                .is_some()
        );
        // The same dead pid on another host: only the lease can tell.
        info.host = "another-host".into();
        write_claim(&layout, "run5", &info);
        assert!(
            try_claim(&layout, "run5", DEFAULT_LEASE)
                .expect("claim")
                .is_none()
        );
    }

    #[cfg(target_os = "linux")]
    #[test]
    fn a_claim_of_a_zombie_process_is_taken_over_at_once() {
        // A child that has exited and is not reaped yet: a zombie, as a SIGKILLed worker is
        // until its parent (or a container's first process) waits for it.
        let mut child = std::process::Command::new("true").spawn().expect("spawn");
        let pid = child.id();
        let state = || {
            std::fs::read_to_string(format!("/proc/{pid}/stat"))
                .ok()
                .and_then(|s| s.rsplit_once(')').map(|(_, r)| r.trim_start().to_string()))
                .and_then(|r| r.chars().next())
        };
        let deadline = std::time::Instant::now() + Duration::from_secs(10);
        while state() != Some('Z') && std::time::Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(10));
        }
        assert_eq!(state(), Some('Z'), "the child is a zombie");
        let (_dir, layout) = layout();
        let info = ClaimInfo {
            host: host_name(),
            pid,
            token: "t".into(),
            since: "now".into(),
        };
        write_claim(&layout, "run6", &info);
        assert!(
            try_claim(&layout, "run6", DEFAULT_LEASE)
                .expect("claim")
                .is_some(),
            "an exited worker's claim is free although its pid is still listed"
        );
        child.wait().expect("reaped");
        // A live process's claim is held (this test's own pid).
        let info = ClaimInfo {
            pid: std::process::id(),
            ..info
        };
        write_claim(&layout, "run7", &info);
        assert!(
            try_claim(&layout, "run7", DEFAULT_LEASE)
                .expect("claim")
                .is_none()
        );
    }

    #[test]
    fn a_garbled_claim_file_is_stale_once_old() {
        let (_dir, layout) = layout();
        fs::create_dir_all(&layout.claims()).expect("mkdir");
        std::fs::write(layout.claim("run4"), b"12345").expect("old-style pid claim");
        assert!(
            try_claim(&layout, "run4", Duration::from_secs(60))
                .expect("claim")
                .is_none(),
            "a fresh file is a live lease whatever it holds"
        );
        set_age(&layout.claim("run4"), Duration::from_secs(61));
        assert!(
            try_claim(&layout, "run4", Duration::from_secs(60))
                .expect("claim")
                .is_some()
        );
    }
}
