//! SIGINT/SIGTERM: a flag plus an eventfd that wakes every stage loop of the process.
//!
//! iceoryx2 0.10 has its own handler (`iceoryx2_bb_posix::signal::SignalHandler`), but it is
//! installed lazily (on the first shared-memory creation or `termination_requested()` call),
//! reading it takes a mutex, and reading it *consumes* the signal. The runtime therefore
//! forces iceoryx2's handler to install first (so that it can never overwrite ours later) and
//! then installs its own async-signal-safe one, which only stores a flag and writes the
//! eventfd that every stage's epoll watches. No SA_RESTART: a blocked `epoll_wait` returns
//! EINTR at once.

use std::sync::Once;
use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};

static REQUESTED: AtomicBool = AtomicBool::new(false);
static LAST_SIGNAL: AtomicI32 = AtomicI32::new(0);
static WAKE_FD: AtomicI32 = AtomicI32::new(-1);
static INSTALL: Once = Once::new();

extern "C" fn on_termination(signal: libc::c_int) {
    // SAFETY: errno is thread-local; saved and restored so the interrupted code is unaffected.
    let errno = unsafe { *libc::__errno_location() };
    LAST_SIGNAL.store(signal, Ordering::Relaxed);
    REQUESTED.store(true, Ordering::SeqCst);
    let fd = WAKE_FD.load(Ordering::Relaxed);
    if fd >= 0 {
        let one: u64 = 1;
        // SAFETY: write(2) is async-signal-safe; the eventfd lives for the whole process.
        unsafe { libc::write(fd, (&one as *const u64).cast(), 8) };
    }
    // SAFETY: see above.
    unsafe { *libc::__errno_location() = errno };
}

/// Installs the handlers once per process and returns the eventfd that becomes readable on a
/// termination request (-1 if it could not be created; the flag still works then).
pub(crate) fn install() -> i32 {
    INSTALL.call_once(|| {
        // Forces iceoryx2's lazy handler to install now, before ours (see module doc).
        let _ = iceoryx2_bb_posix::signal::SignalHandler::last_signal();
        // SAFETY: plain syscall; the fd is never closed (process lifetime).
        let fd = unsafe { libc::eventfd(0, libc::EFD_NONBLOCK | libc::EFD_CLOEXEC) };
        WAKE_FD.store(fd, Ordering::SeqCst);
        for signal in [libc::SIGINT, libc::SIGTERM] {
            // SAFETY: a zeroed sigaction with an empty mask and our extern "C" handler.
            unsafe {
                let mut action: libc::sigaction = core::mem::zeroed();
                action.sa_sigaction = on_termination as *const () as libc::sighandler_t;
                libc::sigemptyset(&mut action.sa_mask);
                action.sa_flags = 0;
                libc::sigaction(signal, &action, core::ptr::null_mut());
            }
        }
    });
    WAKE_FD.load(Ordering::SeqCst)
}

/// True once SIGINT or SIGTERM arrived (stays true).
pub fn termination_requested() -> bool {
    REQUESTED.load(Ordering::Relaxed)
}

/// The last termination signal received (libc number), if any.
pub fn last_signal() -> Option<i32> {
    match LAST_SIGNAL.load(Ordering::Relaxed) {
        0 => None,
        s => Some(s),
    }
}
