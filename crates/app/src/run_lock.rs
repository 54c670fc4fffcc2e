//! One writer per run folder: the lock file `RUN/.lock` ([`LOCK_FILE`]).
//!
//! `bipose train` and `bipose train --resume` take the lock before they read or write anything
//! in the run folder and hold it until they return ([`RunLock`] removes the file on drop:
//! normal exit, error and panic unwinding alike). The file is created with `O_EXCL`
//! (`create_new`), so of two processes that race for it exactly one wins; it holds
//! `pid=<pid>`, `host=<host>` and `started_unix=<seconds>`, one per line.
//!
//! A second process that finds the file reads it and:
//! - **held**: the owner is alive → [`AppError::Locked`], one line naming the owner's pid;
//! - **stale**: the owner is gone → the lock is taken over and [`Acquired::TookOver`] says whose
//!   it was (the caller reports it).
//!
//! "Gone" is decided conservatively: on Linux the owner is alive while `/proc/<pid>` exists and
//! it ran on this host; a lock of another host, or any lock on a system without `/proc`, counts
//! as held (remove the file by hand when you know that process is gone). A pid reused by an
//! unrelated process also counts as held: the error then names that pid, so the lock can be
//! checked and removed. An unreadable or half-written lock (its owner died between creating and
//! writing it) is stale once it is older than [`HALF_WRITTEN_GRACE_S`] seconds.
//!
//! A second Ctrl-C (`bipose train` exits at once) or `kill -9` leaves the file behind; the next
//! run finds its pid dead and takes it over.
//!
//! ```
//! let dir = std::env::temp_dir().join(format!("bipose-lock-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir).unwrap();
//! let (lock, how) = bipose_app::run_lock::RunLock::acquire(&dir).unwrap();
//! assert_eq!(how, bipose_app::run_lock::Acquired::Fresh);
//! assert!(bipose_app::run_lock::RunLock::acquire(&dir).is_err()); // held by this process
//! drop(lock);
//! assert!(!dir.join(".lock").exists());
//! # std::fs::remove_dir_all(&dir).unwrap();
//! ```

use crate::error::{AppError, AppResult};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime, UNIX_EPOCH};

/// File name of the lock inside a run folder.
pub const LOCK_FILE: &str = ".lock";

/// A lock file that cannot be parsed is left alone for this many seconds after its last
/// modification (its owner may be writing it right now), and is stale after that.
pub const HALF_WRITTEN_GRACE_S: u64 = 5;

/// The owner recorded in a lock file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LockOwner {
    /// Process id.
    pub pid: u32,
    /// Host name (empty when unknown).
    pub host: String,
    /// Start of the owner, seconds since the Unix epoch.
    pub started_unix: u64,
}

impl LockOwner {
    fn current() -> Self {
        Self {
            pid: std::process::id(),
            host: host_name(),
            started_unix: now_unix(),
        }
    }

    fn to_text(&self) -> String {
        format!(
            "pid={}\nhost={}\nstarted_unix={}\n",
            self.pid, self.host, self.started_unix
        )
    }

    /// Parses the file's text; `None` when a field is missing or malformed.
    pub fn parse(text: &str) -> Option<Self> {
        let mut pid = None;
        let mut host = None;
        let mut started = None;
        for line in text.lines() {
            match line.split_once('=') {
                Some(("pid", v)) => pid = v.trim().parse().ok(),
                Some(("host", v)) => host = Some(v.trim().to_string()),
                Some(("started_unix", v)) => started = v.trim().parse().ok(),
                _ => {}
            }
        }
        Some(Self {
            pid: pid?,
            host: host?,
            started_unix: started?,
        })
    }
}

/// How a lock was obtained.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Acquired {
    /// There was no lock file.
    Fresh,
    /// A stale lock was taken over: its owner (`None`: the file was unreadable) is not running.
    TookOver(Option<LockOwner>),
}

impl Acquired {
    /// The line to report for a takeover (`None` for a fresh lock).
    pub fn report(&self, path: &Path) -> Option<String> {
        match self {
            Acquired::Fresh => None,
            Acquired::TookOver(Some(o)) => Some(format!(
                "took over the stale lock {} of process {} (no longer running)",
                path.display(),
                o.pid
            )),
            Acquired::TookOver(None) => Some(format!(
                "took over the unreadable stale lock {}",
                path.display()
            )),
        }
    }
}

/// The held lock of one run folder; dropping it removes the file (when it is still ours).
#[derive(Debug)]
pub struct RunLock {
    path: PathBuf,
    owner: LockOwner,
}

impl RunLock {
    /// Takes the lock of the run folder `run_dir` (which must exist): see the module doc.
    ///
    /// # Errors
    /// [`AppError::Locked`] when another live process holds it; [`AppError::Io`] naming the lock
    /// file when it cannot be created, read or removed.
    pub fn acquire(run_dir: &Path) -> AppResult<(Self, Acquired)> {
        let path = run_dir.join(LOCK_FILE);
        let me = LockOwner::current();
        let mut how = Acquired::Fresh;
        // Two rounds: a takeover removes the stale file and tries once more; losing that race
        // to a third process reads its (live) lock and fails.
        for _ in 0..2 {
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(mut f) => {
                    let io = |source| AppError::Io {
                        path: path.clone(),
                        source,
                    };
                    f.write_all(me.to_text().as_bytes()).map_err(io)?;
                    f.sync_all().map_err(io)?;
                    return Ok((Self { path, owner: me }, how));
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {}
                Err(source) => return Err(AppError::Io { path, source }),
            }
            let text = match std::fs::read_to_string(&path) {
                Ok(t) => t,
                // Removed between our create and our read: try again.
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
                Err(_) => String::new(),
            };
            match LockOwner::parse(&text) {
                Some(owner) if is_alive(&owner, &me.host) => {
                    return Err(locked(&path, &owner));
                }
                Some(owner) => how = Acquired::TookOver(Some(owner)),
                None if modified_within(&path, HALF_WRITTEN_GRACE_S) => {
                    return Err(AppError::Locked {
                        path,
                        pid: None,
                        detail:
                            "its lock file is being written (or unreadable); retry in a few seconds"
                                .into(),
                    });
                }
                None => how = Acquired::TookOver(None),
            }
            match std::fs::remove_file(&path) {
                Ok(()) => {}
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => {}
                Err(source) => return Err(AppError::Io { path, source }),
            }
        }
        let text = std::fs::read_to_string(&path).unwrap_or_default();
        match LockOwner::parse(&text) {
            Some(owner) => Err(locked(&path, &owner)),
            None => Err(AppError::Locked {
                path,
                pid: None,
                detail: "another process took the lock at the same time".into(),
            }),
        }
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for RunLock {
    fn drop(&mut self) {
        // Remove only our own lock (it may have been taken over after being removed by hand).
        let ours = std::fs::read_to_string(&self.path)
            .ok()
            .and_then(|t| LockOwner::parse(&t))
            .is_some_and(|o| o == self.owner);
        if ours {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

fn locked(path: &Path, owner: &LockOwner) -> AppError {
    let age = now_unix().saturating_sub(owner.started_unix);
    let host = if owner.host.is_empty() {
        "an unknown host".to_string()
    } else {
        format!("host {}", owner.host)
    };
    AppError::Locked {
        path: path.to_path_buf(),
        pid: Some(owner.pid),
        detail: format!(
            "on {host}, started {age} s ago; wait for it to finish, or remove the lock file if that process is gone"
        ),
    }
}

/// Whether the owner may still be running (conservative: `true` unless known dead).
fn is_alive(owner: &LockOwner, this_host: &str) -> bool {
    if owner.host != this_host {
        return true;
    }
    pid_alive(owner.pid)
}

#[cfg(target_os = "linux")]
fn pid_alive(pid: u32) -> bool {
    let proc_root = Path::new("/proc");
    if !proc_root.join("self").exists() {
        return true; // no procfs mounted: cannot tell
    }
    proc_root.join(pid.to_string()).exists()
}

#[cfg(not(target_os = "linux"))]
fn pid_alive(_pid: u32) -> bool {
    true
}

fn modified_within(path: &Path, secs: u64) -> bool {
    std::fs::metadata(path)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| SystemTime::now().duration_since(t).ok())
        .is_none_or(|age| age < Duration::from_secs(secs))
}

fn now_unix() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

/// This machine's host name (`/proc/sys/kernel/hostname`, `/etc/hostname`, `$HOSTNAME`; empty
/// when none is readable).
fn host_name() -> String {
    for f in ["/proc/sys/kernel/hostname", "/etc/hostname"] {
        if let Ok(t) = std::fs::read_to_string(f) {
            let t = t.trim();
            if !t.is_empty() {
                return t.to_string();
            }
        }
    }
    std::env::var("HOSTNAME").unwrap_or_default()
}

#[cfg(test)]
#[allow(clippy::unwrap_used)]
mod tests {
    use super::*;

    fn dir(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("bipose-lock-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    /// The pid of a process that has exited (a child that was waited for).
    fn dead_pid() -> u32 {
        let mut c = std::process::Command::new("true").spawn().unwrap();
        let pid = c.id();
        c.wait().unwrap();
        pid
    }

    #[test]
    fn second_lock_fails_while_the_first_is_held_and_names_the_pid() {
        let d = dir("held");
        let (first, how) = RunLock::acquire(&d).unwrap();
        assert_eq!(how, Acquired::Fresh);
        let text = std::fs::read_to_string(d.join(LOCK_FILE)).unwrap();
        assert!(
            text.contains(&format!("pid={}", std::process::id())),
            "{text}"
        );
        let err = RunLock::acquire(&d).unwrap_err();
        assert!(
            matches!(&err, AppError::Locked { pid, .. } if *pid == Some(std::process::id())),
            "{err:?}"
        );
        let line = err.to_string();
        assert!(
            line.contains(&format!("process {}", std::process::id())) && !line.contains('\n'),
            "{line}"
        );
        drop(first);
        assert!(!d.join(LOCK_FILE).exists(), "the lock is removed on drop");
        let (again, how) = RunLock::acquire(&d).unwrap();
        assert_eq!(how, Acquired::Fresh);
        drop(again);
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_stale_lock_of_a_dead_pid_is_taken_over_and_reported() {
        let d = dir("stale");
        let dead = LockOwner {
            pid: dead_pid(),
            host: host_name(),
            started_unix: 1,
        };
        std::fs::write(d.join(LOCK_FILE), dead.to_text()).unwrap();
        let (lock, how) = RunLock::acquire(&d).unwrap();
        assert_eq!(how, Acquired::TookOver(Some(dead.clone())));
        let msg = how.report(lock.path()).unwrap();
        assert!(
            msg.contains(&dead.pid.to_string()) && msg.contains("stale"),
            "{msg}"
        );
        let text = std::fs::read_to_string(d.join(LOCK_FILE)).unwrap();
        assert_eq!(LockOwner::parse(&text).unwrap().pid, std::process::id());
        drop(lock);
        assert!(!d.join(LOCK_FILE).exists());
        std::fs::remove_dir_all(&d).unwrap();
    }

    #[test]
    fn a_lock_of_another_host_or_a_fresh_unreadable_one_counts_as_held() {
        let d = dir("other");
        let other = LockOwner {
            pid: dead_pid(),
            host: format!("{}-elsewhere", host_name()),
            started_unix: 1,
        };
        std::fs::write(d.join(LOCK_FILE), other.to_text()).unwrap();
        assert!(matches!(
            RunLock::acquire(&d),
            Err(AppError::Locked { pid, .. }) if pid == Some(other.pid)
        ));
        // Half-written (just created, not yet filled in): left alone.
        std::fs::write(d.join(LOCK_FILE), "pid=").unwrap();
        assert!(matches!(RunLock::acquire(&d), Err(AppError::Locked { .. })));
        // A foreign file at the path is not removed by our drop.
        std::fs::remove_file(d.join(LOCK_FILE)).unwrap();
        let (lock, _) = RunLock::acquire(&d).unwrap();
        std::fs::write(d.join(LOCK_FILE), other.to_text()).unwrap();
        drop(lock);
        assert!(d.join(LOCK_FILE).exists());
        std::fs::remove_dir_all(&d).unwrap();
    }
}
