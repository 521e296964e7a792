//! One supervisor per namespace, from its check to its end.
//!
//! Why: [`super::stale::clear_namespace`] refuses a namespace whose supervisor node is alive,
//! but two runs started together both look before either has a node. They then share
//! services and fail on whichever limit comes first: the second of two `myoflow experiment
//! antagonist` started at once stopped with "create slice subscriber on service
//! Corrections: ExceedsMaxSupportedSubscribers", which names neither the cause nor the fix.
//! An exclusive lock on a file named for the namespace, taken before the check and held
//! for the whole run, makes the second one refuse at once and name the first. The kernel
//! drops the lock when its process ends, however it ends (SIGKILL too), so it never goes
//! stale; the file is removed when the claim is dropped.

use crate::InputError;
use anyhow::{Context, Result, anyhow};
use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, Write};
use std::os::fd::AsRawFd;
use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};

/// A namespace held by this process until dropped.
#[derive(Debug)]
pub struct NamespaceClaim {
    path: PathBuf,
    /// Holds the lock (released when the file is closed).
    _file: File,
}

/// The folder of the claim files: beside iceoryx2's own, one per machine.
fn claims_dir() -> PathBuf {
    std::env::temp_dir().join("myoflow-namespaces")
}

/// Claims namespace `ns` for this process (an input error if another process holds it).
pub fn claim(ns: &str) -> Result<NamespaceClaim> {
    claim_in(&claims_dir(), ns)
}

fn claim_in(dir: &Path, ns: &str) -> Result<NamespaceClaim> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let path = dir.join(format!("{ns}.lock"));
    loop {
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .with_context(|| format!("opening {}", path.display()))?;
        // SAFETY: flock on the descriptor of a file this function owns.
        if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
            let err = std::io::Error::last_os_error();
            if err.kind() != std::io::ErrorKind::WouldBlock {
                return Err(err).with_context(|| format!("locking {}", path.display()));
            }
            let mut holder = String::new();
            let _ = file.read_to_string(&mut holder);
            let holder = holder.trim();
            return Err(InputError(anyhow!(
                "namespace '{ns}' is in use by another pipeline{}, which is starting or \
                 running ({} is locked); stop it or choose another with --namespace",
                if holder.is_empty() {
                    String::new()
                } else {
                    format!(" (myoflow pid {holder})")
                },
                path.display()
            ))
            .into());
        }
        // The holder before us may have removed the file between our open and our lock:
        // then we hold a lock on a file nobody else can find. Only the file at the path
        // counts.
        let same = std::fs::metadata(&path)
            .ok()
            .zip(file.metadata().ok())
            .is_some_and(|(at_path, ours)| at_path.ino() == ours.ino());
        if !same {
            continue;
        }
        file.set_len(0)
            .and_then(|()| file.rewind())
            .and_then(|()| write!(file, "{}", std::process::id()))
            .with_context(|| format!("writing {}", path.display()))?;
        return Ok(NamespaceClaim { path, _file: file });
    }
}

impl Drop for NamespaceClaim {
    /// Removes the file while still holding its lock, so a waiting claimant re-checks it.
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_claimed_namespace_is_refused_until_its_claim_ends() {
        let dir = std::env::temp_dir().join(format!("myoflow-claims-test-{}", std::process::id()));
        let first = claim_in(&dir, "lab").unwrap();
        let second = claim_in(&dir, "lab").unwrap_err();
        let text = format!("{second:#}");
        assert!(
            text.contains("namespace 'lab' is in use by another pipeline")
                && text.contains(&format!("myoflow pid {}", std::process::id()))
                && text.contains("--namespace"),
            "{text}"
        );
        assert!(
            second.downcast_ref::<InputError>().is_some(),
            "an input error"
        );
        // Another namespace is free meanwhile.
        let other = claim_in(&dir, "lab-2").unwrap();
        drop(first);
        assert!(
            !dir.join("lab.lock").exists(),
            "the file goes with the claim"
        );
        let again = claim_in(&dir, "lab").unwrap();
        drop((again, other));
        assert_eq!(std::fs::read_dir(&dir).unwrap().count(), 0);
        let _ = std::fs::remove_dir(&dir);
    }
}
