//! Writing results so that a kill, a full disk or a second run cannot lose or garble them
//! (guide: "Results under faults").
//!
//! - [`write_atomic`]: a whole file through a temporary in the same folder, synced and
//!   renamed, so a reader sees the old file or the new one, never a part; the temporary is
//!   removed when the write fails.
//! - [`Sink`]: the writer the stores use, so a test can make the disk fail on demand.
//! - [`FolderLock`]: one run per output folder; a lock left by a dead process is taken over, a
//!   lock of another machine's process (a shared filesystem) is not; a signal that ends the
//!   process removes its locks ([`release_held_locks`]).
//! - [`seal`] / [`unseal`]: a content checksum on a JSON record, so an edited or corrupted
//!   record is recognised and recomputed instead of reused.

use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::Serialize;
use serde::de::DeserializeOwned;

/// A failed write, with the file it was writing and what the failure costs.
#[derive(Debug)]
pub struct WriteError {
    /// The file that could not be written.
    pub path: PathBuf,
    /// Bytes that were to be written.
    pub bytes: usize,
    /// The operating system's error.
    pub source: std::io::Error,
}

impl WriteError {
    /// Whether the disk (or the quota) is full.
    pub fn is_disk_full(&self) -> bool {
        is_disk_full(&self.source)
    }
}

/// Whether `e` says the disk or the quota is full.
pub fn is_disk_full(e: &std::io::Error) -> bool {
    matches!(
        e.kind(),
        std::io::ErrorKind::StorageFull | std::io::ErrorKind::QuotaExceeded
    ) || matches!(e.raw_os_error(), Some(28) | Some(122))
}

impl fmt::Display for WriteError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let dir = self.path.parent().unwrap_or(Path::new("."));
        if self.is_disk_full() {
            write!(
                f,
                "the disk holding {} is full: writing {} ({} bytes) failed; free some space \
                 there and run again (what is already written is kept)",
                dir.display(),
                self.path.display(),
                self.bytes
            )
        } else {
            write!(f, "writing {}: {}", self.path.display(), self.source)
        }
    }
}

impl std::error::Error for WriteError {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        Some(&self.source)
    }
}

/// An io::Error of the same kind whose message is the [`WriteError`]'s (it names the file),
/// for writers whose error type carries an io::Error.
impl From<WriteError> for std::io::Error {
    fn from(e: WriteError) -> Self {
        std::io::Error::new(e.source.kind(), e.to_string())
    }
}

/// The name of the temporary `path` is written through: hidden, in the same folder (so the
/// rename is atomic), and unique to this process.
pub fn temporary_of(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy())
        .unwrap_or_default();
    path.with_file_name(format!(".{name}.tmp{}", std::process::id()))
}

/// The file a temporary named `name` is written for, and the pid writing it
/// ([`temporary_of`]'s `.NAME.tmpPID`); `None` for any other name.
pub fn temporary_owner(name: &str) -> Option<(&str, u32)> {
    let (file, pid) = name.strip_prefix('.')?.rsplit_once(".tmp")?;
    Some((file, pid.parse().ok()?))
}

/// Writes `bytes` to `path` atomically: into a temporary in the same folder, synced, then
/// renamed over `path`. On failure the temporary is removed and `path` is as it was.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
    let tmp = temporary_of(path);
    let err = |source| WriteError {
        path: path.to_path_buf(),
        bytes: bytes.len(),
        source,
    };
    let result = (|| {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if let Err(e) = result {
        let _ = std::fs::remove_file(&tmp);
        return Err(err(e));
    }
    Ok(())
}

/// Removes the temporaries in `dir` left by processes that are gone (a run killed while it
/// wrote); returns how many. Temporaries of live processes are theirs and are kept.
pub fn sweep_temporaries(dir: &Path) -> usize {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return 0;
    };
    let mut removed = 0;
    for e in entries.filter_map(Result::ok) {
        let name = e.file_name().to_string_lossy().into_owned();
        let Some((_, pid)) = temporary_owner(&name) else {
            continue;
        };
        if (pid == std::process::id() || !alive(pid)) && std::fs::remove_file(e.path()).is_ok() {
            removed += 1;
        }
    }
    removed
}

/// Where stores write their files: the disk, or in tests a disk that fails on demand.
pub trait Sink: Send + Sync + fmt::Debug {
    /// Writes `bytes` to `path` atomically (see [`write_atomic`]).
    fn write(&self, path: &Path, bytes: &[u8]) -> Result<(), WriteError>;
}

/// The real disk.
#[derive(Clone, Copy, Debug, Default)]
pub struct Disk;

impl Sink for Disk {
    fn write(&self, path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
        write_atomic(path, bytes)
    }
}

/// A disk that fills up after `capacity` bytes (for tests): writes beyond it fail with the
/// operating system's "No space left on device" and leave no file behind.
#[derive(Debug)]
pub struct FillingDisk {
    left: std::sync::Mutex<usize>,
}

impl FillingDisk {
    /// A disk with room for `capacity` more bytes.
    pub fn new(capacity: usize) -> Self {
        FillingDisk {
            left: std::sync::Mutex::new(capacity),
        }
    }
}

impl Sink for FillingDisk {
    fn write(&self, path: &Path, bytes: &[u8]) -> Result<(), WriteError> {
        let mut left = self.left.lock().unwrap_or_else(|e| e.into_inner());
        if bytes.len() > *left {
            *left = 0;
            return Err(WriteError {
                path: path.to_path_buf(),
                bytes: bytes.len(),
                source: std::io::Error::from_raw_os_error(28),
            });
        }
        *left -= bytes.len();
        write_atomic(path, bytes)
    }
}

/// A record with the checksum of its content, as stored on disk.
#[derive(Serialize)]
struct Sealed<'a, T> {
    checksum: String,
    #[serde(flatten)]
    record: &'a T,
}

/// The checksum of a record's content: FNV-1a 64 of its compact JSON.
fn checksum_of(value: &serde_json::Value) -> String {
    let json = serde_json::to_vec(value).expect("a JSON value serialises");
    format!("{:016x}", crate::drum::fill::stable_hash(&json))
}

/// `record` as pretty JSON with a `checksum` field over the rest of its content.
pub fn seal<T: Serialize>(record: &T) -> serde_json::Result<Vec<u8>> {
    let value = serde_json::to_value(record)?;
    let sealed = Sealed {
        checksum: checksum_of(&value),
        record,
    };
    serde_json::to_vec_pretty(&sealed)
}

/// Why a sealed record could not be taken.
#[derive(Debug, thiserror::Error)]
pub enum Unseal {
    /// Not JSON, or not a record of this kind (truncated, foreign).
    #[error("not a readable record: {0}")]
    Unreadable(String),
    /// Readable, but its content does not match its checksum (edited or corrupted), or it
    /// has no checksum (written before checksums, or by hand).
    #[error("its content does not match its checksum (edited or corrupted)")]
    Tampered,
}

/// The record in `bytes` if its checksum matches its content.
pub fn unseal<T: DeserializeOwned>(bytes: &[u8]) -> Result<T, Unseal> {
    let mut value: serde_json::Value =
        serde_json::from_slice(bytes).map_err(|e| Unseal::Unreadable(e.to_string()))?;
    let Some(obj) = value.as_object_mut() else {
        return Err(Unseal::Unreadable("not a JSON object".into()));
    };
    let stated = obj.remove("checksum");
    let record: T =
        serde_json::from_value(value.clone()).map_err(|e| Unseal::Unreadable(e.to_string()))?;
    match stated {
        Some(serde_json::Value::String(s)) if s == checksum_of(&value) => Ok(record),
        _ => Err(Unseal::Tampered),
    }
}

/// The lock file's name inside a locked folder.
pub const LOCK_FILE: &str = ".drumcal.lock";

/// One run per output folder: a lock file naming the process that holds it and its machine
/// (`pid`, the command, the host name: a line each), removed when the lock is dropped or
/// when a signal ends the process. A lock whose process is gone (killed) is taken over; one
/// of another machine, whose processes cannot be seen from here, is not.
#[derive(Debug)]
pub struct FolderLock {
    path: PathBuf,
    /// False for a lock this process already held when it was acquired again (a study's
    /// run inside the study's own lock): dropping it leaves the outer lock in place.
    owned: bool,
    /// Its slot among the locks a signal removes ([`release_held_locks`]).
    slot: Option<usize>,
}

/// The lock files this process holds, for a signal's handler to remove (no destructor runs
/// when a signal or `process::exit` ends the process). Fixed slots of leaked C strings: the
/// handler may only read them and call `unlink`.
#[cfg(unix)]
static HELD: [std::sync::atomic::AtomicPtr<libc::c_char>; 16] =
    [const { std::sync::atomic::AtomicPtr::new(std::ptr::null_mut()) }; 16];

/// Puts `path` among the locks a signal removes: its slot (`None` when all are taken).
fn hold(path: &Path) -> Option<usize> {
    #[cfg(unix)]
    {
        use std::os::unix::ffi::OsStrExt;
        use std::sync::atomic::Ordering;
        let c = std::ffi::CString::new(path.as_os_str().as_bytes()).ok()?;
        let ptr = c.into_raw();
        for (i, slot) in HELD.iter().enumerate() {
            if slot
                .compare_exchange(
                    std::ptr::null_mut(),
                    ptr,
                    Ordering::SeqCst,
                    Ordering::SeqCst,
                )
                .is_ok()
            {
                return Some(i);
            }
        }
        // SAFETY: `ptr` came from `into_raw` above and was stored nowhere.
        drop(unsafe { std::ffi::CString::from_raw(ptr) });
        None
    }
    #[cfg(not(unix))]
    {
        let _ = path;
        None
    }
}

/// Takes a lock out of the signal's list (its string is left allocated: a handler running on
/// another thread may be reading it).
fn unhold(slot: usize) {
    #[cfg(unix)]
    HELD[slot].store(std::ptr::null_mut(), std::sync::atomic::Ordering::SeqCst);
    #[cfg(not(unix))]
    let _ = slot;
}

/// Removes every lock file this process holds: for a signal's handler (async-signal-safe:
/// atomic loads and `unlink` only) or just before `process::exit`.
pub fn release_held_locks() {
    #[cfg(unix)]
    for slot in &HELD {
        let p = slot.swap(std::ptr::null_mut(), std::sync::atomic::Ordering::SeqCst);
        if !p.is_null() {
            // SAFETY: a NUL-terminated path leaked by `hold`, never freed.
            unsafe {
                libc::unlink(p);
            }
        }
    }
}

/// This machine's name (empty when it cannot be read).
fn host_name() -> String {
    #[cfg(unix)]
    {
        let mut buf = [0u8; 256];
        // SAFETY: the buffer is writable for its length; the name is NUL-terminated within it
        // on success (the last byte is kept 0).
        let r = unsafe { libc::gethostname(buf.as_mut_ptr().cast(), buf.len() - 1) };
        if r == 0 {
            let end = buf.iter().position(|&b| b == 0).unwrap_or(buf.len());
            return String::from_utf8_lossy(&buf[..end]).trim().to_string();
        }
    }
    String::new()
}

/// A folder that another live run holds.
#[derive(Debug, thiserror::Error)]
pub enum LockError {
    /// Another drumcal process holds the folder.
    #[error(
        "{dir} is in use by another drumcal run (pid {pid}{host}{what}); wait for it to finish \
         or give another --out. If no such process is running, delete {lock}"
    )]
    Busy {
        /// The folder.
        dir: String,
        /// The holder's pid.
        pid: u32,
        /// The holder's machine when it is another one, with a leading ", on ".
        host: String,
        /// The holder's command, with a leading ", ".
        what: String,
        /// The lock file.
        lock: String,
    },
    /// The lock file could not be created or read.
    #[error("locking {path}: {source}")]
    Io {
        /// The lock file.
        path: String,
        /// The operating system's error.
        source: std::io::Error,
    },
}

impl FolderLock {
    /// Takes the lock on `dir` (which must exist) for a run described by `what` (e.g.
    /// "calibrate demo.toml").
    pub fn acquire(dir: &Path, what: &str) -> Result<FolderLock, LockError> {
        let path = dir.join(LOCK_FILE);
        let io = |source| LockError::Io {
            path: path.display().to_string(),
            source,
        };
        let me = host_name();
        let body = format!(
            "{}\n{}\n{me}\n",
            std::process::id(),
            what.replace('\n', " ")
        );
        for _ in 0..3 {
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(mut f) => {
                    f.write_all(body.as_bytes()).map_err(io)?;
                    let slot = hold(&path);
                    return Ok(FolderLock {
                        path,
                        owned: true,
                        slot,
                    });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let text = match std::fs::read_to_string(&path) {
                        Ok(t) => t,
                        // Removed between our try and this read: try again.
                        Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
                        Err(e) => return Err(io(e)),
                    };
                    let mut lines = text.lines();
                    let pid = lines.next().and_then(|l| l.trim().parse::<u32>().ok());
                    let what = lines.next().unwrap_or("").trim();
                    // A lock written before host names were kept is of this machine.
                    let host = lines.next().map(str::trim).unwrap_or("");
                    let elsewhere = !host.is_empty() && host != me;
                    match pid {
                        // Held by this process already: a nested acquire, which must not
                        // release the outer lock when it is dropped.
                        Some(pid) if pid == std::process::id() && !elsewhere => {
                            return Ok(FolderLock {
                                path,
                                owned: false,
                                slot: None,
                            });
                        }
                        // Another machine's process cannot be checked from here: held.
                        Some(pid) if elsewhere || alive(pid) => {
                            return Err(LockError::Busy {
                                dir: dir.display().to_string(),
                                pid,
                                host: if elsewhere {
                                    format!(
                                        ", on {host}, another machine whose processes cannot \
                                         be checked from here"
                                    )
                                } else {
                                    String::new()
                                },
                                what: if what.is_empty() {
                                    String::new()
                                } else {
                                    format!(", {what}")
                                },
                                lock: path.display().to_string(),
                            });
                        }
                        // A lock of a process that is gone, or an empty one from a process
                        // killed while it wrote it: take it over.
                        _ => match std::fs::remove_file(&path) {
                            Ok(()) => continue,
                            Err(e) if e.kind() == std::io::ErrorKind::NotFound => continue,
                            Err(e) => return Err(io(e)),
                        },
                    }
                }
                Err(e) => return Err(io(e)),
            }
        }
        Err(io(std::io::Error::other(
            "another process keeps taking and releasing the lock",
        )))
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

impl Drop for FolderLock {
    fn drop(&mut self) {
        if let Some(slot) = self.slot {
            unhold(slot);
        }
        // Only a lock that is still ours: never one another run has taken over meanwhile.
        let ours = self.owned
            && std::fs::read_to_string(&self.path).is_ok_and(|t| {
                let mut l = t.lines().map(str::trim);
                l.next() == Some(&std::process::id().to_string())
                    && l.nth(1).is_none_or(|h| h.is_empty() || h == host_name())
            });
        if ours {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

/// Whether a process with this pid exists on this machine.
fn alive(pid: u32) -> bool {
    #[cfg(unix)]
    {
        let Ok(pid) = i32::try_from(pid) else {
            return false;
        };
        // SAFETY: signal 0 only checks that the process exists; it sends nothing.
        let r = unsafe { libc::kill(pid, 0) };
        r == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
    }
    #[cfg(not(unix))]
    {
        let _ = pid;
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[derive(Debug, PartialEq, Serialize, serde::Deserialize)]
    struct R {
        a: f64,
        b: String,
    }

    #[test]
    fn atomic_write_replaces_whole_and_leaves_no_temporary() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("x.json");
        write_atomic(&p, b"old").unwrap();
        write_atomic(&p, b"new content").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"new content");
        let names: Vec<_> = std::fs::read_dir(d.path()).unwrap().collect();
        assert_eq!(names.len(), 1);
    }

    #[test]
    fn failed_write_keeps_old_file_and_removes_temporary() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("x.json");
        write_atomic(&p, b"old").unwrap();
        let disk = FillingDisk::new(4);
        let e = disk.write(&p, b"far too long").unwrap_err();
        assert!(e.is_disk_full());
        let msg = e.to_string();
        assert!(msg.contains("is full") && msg.contains("x.json"), "{msg}");
        assert_eq!(std::fs::read(&p).unwrap(), b"old");
        assert_eq!(std::fs::read_dir(d.path()).unwrap().count(), 1);
        // A write into a missing folder fails with the path named and nothing left behind.
        let q = d.path().join("missing").join("y.json");
        let e = write_atomic(&q, b"z").unwrap_err();
        assert!(!e.is_disk_full());
        assert!(e.to_string().contains("missing"), "{e}");
    }

    #[test]
    fn seal_round_trips_and_detects_edits() {
        let r = R {
            a: 0.37,
            b: "plain 20 rpm".into(),
        };
        let bytes = seal(&r).unwrap();
        assert_eq!(unseal::<R>(&bytes).unwrap(), r);
        let edited = String::from_utf8(bytes.clone())
            .unwrap()
            .replace("0.37", "0.34");
        assert!(matches!(
            unseal::<R>(edited.as_bytes()),
            Err(Unseal::Tampered)
        ));
        let unsealed = serde_json::to_vec(&r).unwrap();
        assert!(matches!(unseal::<R>(&unsealed), Err(Unseal::Tampered)));
        assert!(matches!(
            unseal::<R>(&bytes[..bytes.len() / 2]),
            Err(Unseal::Unreadable(_))
        ));
    }

    #[test]
    fn lock_refuses_a_live_holder_and_takes_over_a_dead_one() {
        let d = tempfile::tempdir().unwrap();
        let lock = FolderLock::acquire(d.path(), "calibrate a.toml").unwrap();
        // Our own pid counts as ours (re-entrant within one process is not refused), so
        // pose as a live other process: pid 1 always exists.
        std::fs::write(lock.path(), "1\nsimulate s.toml\n").unwrap();
        let e = FolderLock::acquire(d.path(), "calibrate b.toml").unwrap_err();
        let msg = e.to_string();
        assert!(
            msg.contains("pid 1") && msg.contains("simulate s.toml"),
            "{msg}"
        );
        // A pid that cannot be alive (beyond pid_max) is a stale lock: taken over.
        std::fs::write(lock.path(), "4294967\nkilled run\n").unwrap();
        let again = FolderLock::acquire(d.path(), "calibrate b.toml").unwrap();
        let text = std::fs::read_to_string(again.path()).unwrap();
        assert!(text.starts_with(&std::process::id().to_string()), "{text}");
        // Acquired again in the same process (nested): the inner guard leaves the lock.
        let inner = FolderLock::acquire(d.path(), "nested").unwrap();
        drop(inner);
        assert!(d.path().join(LOCK_FILE).exists(), "the outer lock is kept");
        drop(lock);
        drop(again);
        assert!(!d.path().join(LOCK_FILE).exists());
        // An empty lock (a process killed while writing it) is taken over too.
        std::fs::write(d.path().join(LOCK_FILE), "").unwrap();
        FolderLock::acquire(d.path(), "x").unwrap();
    }

    #[test]
    fn a_lock_names_its_machine_and_another_machines_lock_is_never_taken_over() {
        let d = tempfile::tempdir().unwrap();
        let lock = FolderLock::acquire(d.path(), "calibrate a.toml").unwrap();
        let text = std::fs::read_to_string(lock.path()).unwrap();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(
            lines,
            [
                std::process::id().to_string().as_str(),
                "calibrate a.toml",
                host_name().as_str()
            ]
        );
        assert!(!host_name().is_empty());
        // A process of another machine (a driver on another node of a shared filesystem):
        // its pid means nothing here, dead or not, even our own.
        for pid in ["4294967".to_string(), std::process::id().to_string()] {
            std::fs::write(lock.path(), format!("{pid}\ncalibrate b.toml\nnode-17\n")).unwrap();
            let msg = FolderLock::acquire(d.path(), "calibrate c.toml")
                .unwrap_err()
                .to_string();
            assert!(
                msg.contains(&format!("pid {pid}, on node-17, another machine"))
                    && msg.contains("calibrate b.toml")
                    && msg.contains("delete"),
                "{msg}"
            );
        }
        // Not ours to remove when dropped.
        drop(lock);
        assert!(d.path().join(LOCK_FILE).exists());
        // This machine's dead process: taken over, as a lock without a host line is.
        std::fs::write(
            d.path().join(LOCK_FILE),
            format!("4294967\nkilled\n{}\n", host_name()),
        )
        .unwrap();
        drop(FolderLock::acquire(d.path(), "x").unwrap());
        assert!(!d.path().join(LOCK_FILE).exists());
    }

    #[test]
    fn sweep_removes_temporaries_of_dead_processes_only() {
        let d = tempfile::tempdir().unwrap();
        std::fs::write(d.path().join(".a.json.tmp4294967"), "").unwrap();
        std::fs::write(d.path().join(".b.json.tmp1"), "").unwrap();
        std::fs::write(d.path().join("c.json"), "{}").unwrap();
        assert_eq!(sweep_temporaries(d.path()), 1);
        assert!(d.path().join(".b.json.tmp1").exists());
        assert!(d.path().join("c.json").exists());
    }
}
