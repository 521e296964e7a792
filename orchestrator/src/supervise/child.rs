//! One stage process: how it is started, how its closing summary is collected, how it is
//! stopped and reaped.

use myoflow_runtime::SUMMARY_PREFIX;
use serde_json::Value;
use std::io::{BufRead, BufReader};
use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// A started stage process (not yet reaped while `exit` is `None`).
pub struct StageProcess {
    child: Child,
    pub pid: u32,
    /// The `MYOFLOW-SUMMARY` object the stage printed when it stopped, if it did.
    summary: Arc<Mutex<Option<Value>>>,
    pub exit: Option<ExitStatus>,
    pub started: Instant,
}

/// Makes a child die with the supervisor and keeps it out of the terminal's process group.
///
/// * `PR_SET_PDEATHSIG(SIGTERM)`: if the supervisor is SIGKILLed its stages stop (cleanly,
///   removing their resources) instead of running on as orphans. The signal follows the
///   *thread* that forked: spawn from the thread that lives as long as the supervisor.
/// * `setpgid(0, 0)`: Ctrl-C in a terminal signals the whole foreground process group; the
///   stages must instead be stopped by the supervisor, in stop order.
pub fn die_with_supervisor(cmd: &mut Command) {
    let parent = std::process::id() as libc::pid_t;
    // SAFETY: the closure only makes async-signal-safe syscalls (prctl, getppid, setpgid)
    // and allocates nothing, as required between fork and exec.
    unsafe {
        cmd.pre_exec(move || {
            if libc::prctl(
                libc::PR_SET_PDEATHSIG,
                libc::SIGTERM as libc::c_ulong,
                0,
                0,
                0,
            ) != 0
            {
                return Err(std::io::Error::last_os_error());
            }
            // The supervisor died between fork and prctl: the signal will never come.
            if libc::getppid() != parent {
                return Err(std::io::Error::other("the supervisor exited"));
            }
            libc::setpgid(0, 0);
            Ok(())
        });
    }
}

impl StageProcess {
    /// Starts `bin args…` with stdout piped (summary line; other lines are passed to stderr
    /// prefixed with `[name]`) and stderr inherited.
    pub fn spawn(name: &str, bin: &Path, args: &[String]) -> std::io::Result<StageProcess> {
        let mut cmd = Command::new(bin);
        cmd.args(args).stdout(Stdio::piped()).stdin(Stdio::null());
        die_with_supervisor(&mut cmd);
        let mut child = cmd.spawn()?;
        let pid = child.id();
        let summary = Arc::new(Mutex::new(None));
        if let Some(out) = child.stdout.take() {
            let (name, slot) = (name.to_owned(), Arc::clone(&summary));
            std::thread::spawn(move || {
                for line in BufReader::new(out).lines().map_while(Result::ok) {
                    if let Some(js) = line.strip_prefix(SUMMARY_PREFIX) {
                        if let (Ok(v), Ok(mut s)) = (serde_json::from_str::<Value>(js), slot.lock())
                        {
                            *s = Some(v);
                        }
                    } else {
                        eprintln!("[{name}] {line}");
                    }
                }
            });
        }
        Ok(StageProcess {
            child,
            pid,
            summary,
            exit: None,
            started: Instant::now(),
        })
    }

    /// Reaps the process if it ended (never blocks). Reaping matters: until then its pid
    /// stays taken and its node cannot be told from a live one by pid.
    pub fn try_reap(&mut self) -> Option<ExitStatus> {
        if self.exit.is_none()
            && let Ok(Some(s)) = self.child.try_wait()
        {
            self.exit = Some(s);
        }
        self.exit
    }

    pub fn signal(&self, signal: libc::c_int) {
        if self.exit.is_none() {
            // SAFETY: kill(2) on our own child, not reaped yet, so its pid is not reused.
            unsafe { libc::kill(self.pid as libc::pid_t, signal) };
        }
    }

    /// SIGKILL and reap (for a hung stage, or one that ignored SIGTERM).
    pub fn kill(&mut self) -> Option<ExitStatus> {
        if self.exit.is_none() {
            let _ = self.child.kill();
            self.exit = self.child.wait().ok();
        }
        self.exit
    }

    /// SIGTERM, then SIGKILL if it has not ended within `grace`; reaped either way.
    /// Returns true when SIGKILL was needed.
    pub fn stop(&mut self, grace: Duration) -> bool {
        if self.try_reap().is_some() {
            return false;
        }
        self.signal(libc::SIGTERM);
        let deadline = Instant::now() + grace;
        while Instant::now() < deadline {
            if self.try_reap().is_some() {
                return false;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        self.kill();
        true
    }

    /// The closing summary, once the reader thread has seen it.
    pub fn summary(&self) -> Option<Value> {
        self.summary.lock().ok().and_then(|s| s.clone())
    }
}

/// `exit status: 0`, `signal: 9 (SIGKILL)`, as std prints them.
pub fn describe(status: Option<ExitStatus>) -> String {
    status.map_or_else(|| "unknown status".to_owned(), |s| s.to_string())
}
