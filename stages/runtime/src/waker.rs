//! The stage's wake-up multiplexer: one epoll over the iceoryx2 listeners' file descriptors,
//! an absolute periodic timerfd on CLOCK_MONOTONIC, a per-stage stop eventfd and the
//! process-wide signal eventfd.
//!
//! Why not iceoryx2's `WaitSet`: in 0.10 it allocates two `Vec`s on every wake-up, rounds
//! every timeout up to whole milliseconds (epoll's resolution, far too coarse for a 1 kHz
//! loop), and its guards borrow the listeners, so a stage struct owning both would be
//! self-referential. The same listener file descriptors in our own epoll give the same
//! event-driven wake-ups with none of these; the periodic deadline comes from a timerfd, which
//! the kernel fires with hrtimer precision and which counts missed expirations for us.

use crate::Error;
use std::os::fd::{AsRawFd, FromRawFd, OwnedFd};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

/// epoll data of the listener at index `i` is `i`; these are the others.
pub(crate) const TOKEN_TIMER: u64 = 1 << 40;
pub(crate) const TOKEN_STOP: u64 = 1 << 41;
pub(crate) const TOKEN_SIGNAL: u64 = 1 << 42;
pub(crate) const TOKEN_LOCKSTEP: u64 = 1 << 43;

const MAX_EVENTS: usize = 32;

/// Now on CLOCK_MONOTONIC, ns: the pipeline clock in real-time mode, the same in every process.
pub fn monotonic_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: valid pointer; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

fn timespec(ns: u64) -> libc::timespec {
    libc::timespec {
        tv_sec: (ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (ns % 1_000_000_000) as libc::c_long,
    }
}

/// Asks one stage loop to stop, from any thread (a test, a watchdog thread).
#[derive(Debug, Clone)]
pub struct StopHandle(Arc<StopInner>);

#[derive(Debug)]
struct StopInner {
    requested: AtomicBool,
    fd: OwnedFd,
}

impl StopHandle {
    fn new(stage: &str) -> Result<Self, Error> {
        // SAFETY: plain syscall; the fd is owned below.
        let fd = unsafe { libc::eventfd(0, libc::EFD_NONBLOCK | libc::EFD_CLOEXEC) };
        if fd < 0 {
            return Err(Error::last_os(stage, "create stop eventfd"));
        }
        Ok(StopHandle(Arc::new(StopInner {
            requested: AtomicBool::new(false),
            // SAFETY: fresh fd that nobody else owns.
            fd: unsafe { OwnedFd::from_raw_fd(fd) },
        })))
    }

    /// The stage's next `wait()` returns `None` (wakes it if it is blocked).
    pub fn stop(&self) {
        self.0.requested.store(true, Ordering::SeqCst);
        let one: u64 = 1;
        // SAFETY: writing 8 bytes to our own eventfd.
        unsafe { libc::write(self.0.fd.as_raw_fd(), (&one as *const u64).cast(), 8) };
    }

    /// True once `stop` was called.
    pub fn is_stopped(&self) -> bool {
        self.0.requested.load(Ordering::Relaxed)
    }
}

pub(crate) struct Waker {
    epoll: OwnedFd,
    timer: Option<OwnedFd>,
    pub(crate) stop: StopHandle,
    events: [libc::epoll_event; MAX_EVENTS],
    stage: String,
}

impl Waker {
    pub(crate) fn new(stage: &str, signal_fd: i32) -> Result<Self, Error> {
        // SAFETY: plain syscall; the fd is owned below.
        let epoll = unsafe { libc::epoll_create1(libc::EPOLL_CLOEXEC) };
        if epoll < 0 {
            return Err(Error::last_os(stage, "create epoll"));
        }
        let waker = Waker {
            // SAFETY: fresh fd.
            epoll: unsafe { OwnedFd::from_raw_fd(epoll) },
            timer: None,
            stop: StopHandle::new(stage)?,
            events: [libc::epoll_event { events: 0, u64: 0 }; MAX_EVENTS],
            stage: stage.to_owned(),
        };
        waker.add(waker.stop.0.fd.as_raw_fd(), TOKEN_STOP)?;
        if signal_fd >= 0 {
            waker.add(signal_fd, TOKEN_SIGNAL)?;
        }
        Ok(waker)
    }

    /// Watches `fd` for readability; `token` comes back from `wait`.
    pub(crate) fn add(&self, fd: i32, token: u64) -> Result<(), Error> {
        let mut event = libc::epoll_event {
            events: libc::EPOLLIN as u32,
            u64: token,
        };
        // SAFETY: valid epoll fd and event pointer.
        if unsafe { libc::epoll_ctl(self.epoll.as_raw_fd(), libc::EPOLL_CTL_ADD, fd, &mut event) }
            < 0
        {
            return Err(Error::last_os(&self.stage, "add file descriptor to epoll"));
        }
        Ok(())
    }

    /// Starts the periodic timer: first expiry at `first_ns`, then every `period`.
    pub(crate) fn start_timer(&mut self, first_ns: u64, period: Duration) -> Result<(), Error> {
        // SAFETY: plain syscall; the fd is owned below.
        let fd = unsafe {
            libc::timerfd_create(
                libc::CLOCK_MONOTONIC,
                libc::TFD_NONBLOCK | libc::TFD_CLOEXEC,
            )
        };
        if fd < 0 {
            return Err(Error::last_os(&self.stage, "create timerfd"));
        }
        // SAFETY: fresh fd.
        let fd = unsafe { OwnedFd::from_raw_fd(fd) };
        self.arm(&fd, first_ns, period, "arm periodic timerfd")?;
        self.add(fd.as_raw_fd(), TOKEN_TIMER)?;
        self.timer = Some(fd);
        Ok(())
    }

    /// Moves the running periodic timer: next expiry at `first_ns`, then every `period`.
    /// Expirations not yet taken are discarded (the caller has just taken them).
    pub(crate) fn rearm_timer(&mut self, first_ns: u64, period: Duration) -> Result<(), Error> {
        match &self.timer {
            Some(timer) => self.arm(timer, first_ns, period, "re-arm periodic timerfd"),
            None => self.start_timer(first_ns, period),
        }
    }

    /// Sets `timer` to expire at `first_ns` (absolute CLOCK_MONOTONIC), then every `period`.
    fn arm(
        &self,
        timer: &OwnedFd,
        first_ns: u64,
        period: Duration,
        action: &'static str,
    ) -> Result<(), Error> {
        let spec = libc::itimerspec {
            it_interval: timespec(period.as_nanos() as u64),
            it_value: timespec(first_ns),
        };
        // SAFETY: valid timerfd and itimerspec.
        if unsafe {
            libc::timerfd_settime(
                timer.as_raw_fd(),
                libc::TFD_TIMER_ABSTIME,
                &spec,
                core::ptr::null_mut(),
            )
        } < 0
        {
            return Err(Error::last_os(&self.stage, action));
        }
        Ok(())
    }

    /// Expirations of the periodic timer since the last call (0 if none).
    pub(crate) fn take_expirations(&self) -> u64 {
        let Some(timer) = &self.timer else { return 0 };
        let mut count: u64 = 0;
        // SAFETY: reading 8 bytes into a u64 from a non-blocking timerfd.
        let n = unsafe { libc::read(timer.as_raw_fd(), (&mut count as *mut u64).cast(), 8) };
        if n == 8 { count } else { 0 }
    }

    /// Blocks until something is readable or `timeout_ms` passed (0: poll, -1: forever) and
    /// returns the ready tokens; an interrupted wait returns none.
    pub(crate) fn wait(&mut self, timeout_ms: i32) -> Result<&[libc::epoll_event], Error> {
        // SAFETY: valid epoll fd, buffer of MAX_EVENTS entries owned by self.
        let n = unsafe {
            libc::epoll_wait(
                self.epoll.as_raw_fd(),
                self.events.as_mut_ptr(),
                MAX_EVENTS as i32,
                timeout_ms,
            )
        };
        if n < 0 {
            let err = std::io::Error::last_os_error();
            if err.raw_os_error() == Some(libc::EINTR) {
                return Ok(&[]);
            }
            return Err(Error::Os {
                stage: self.stage.clone(),
                action: "epoll_wait",
                source: err,
            });
        }
        Ok(&self.events[..n as usize])
    }
}
