//! The pong side of a measurement: a child process (this executable, hidden `pong`
//! subcommand) or a thread, started after the ping side's endpoint exists and stopped after
//! the ping side's last message.

use super::{Endpoint, HopSpec, PeerMode, RunConfig, pin_current_thread, session};
use crate::Error;
use std::io::{BufRead, BufReader};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::sync::mpsc::{Receiver, Sender, channel};
use std::thread::JoinHandle;
use std::time::Duration;

/// How long a pong side may take to build its endpoint.
const START_TIMEOUT: Duration = Duration::from_secs(30);

pub(crate) struct Peer {
    transport: &'static str,
    inner: Inner,
}

enum Inner {
    Process {
        child: Child,
        stdin: Option<ChildStdin>,
        stdout: BufReader<ChildStdout>,
    },
    Thread {
        handle: JoinHandle<Result<(), Error>>,
        ready: Receiver<Result<(), String>>,
        release: Sender<()>,
    },
    Done,
}

impl Peer {
    /// Starts the pong side where `cfg` says; `make` builds its endpoint when it is a thread.
    pub(crate) fn start<E, F>(
        spec: &HopSpec,
        cfg: &RunConfig,
        cpu: Option<usize>,
        make: F,
    ) -> Result<Peer, Error>
    where
        E: Endpoint,
        F: FnOnce() -> Result<E, Error> + Send + 'static,
    {
        match &cfg.peer {
            PeerMode::Process(exe) => Peer::process(exe, spec, cpu),
            PeerMode::Thread => Peer::thread(spec, cpu, make),
        }
    }

    fn process(exe: &std::path::Path, spec: &HopSpec, cpu: Option<usize>) -> Result<Peer, Error> {
        let transport = spec.kind.name();
        let mut cmd = Command::new(exe);
        cmd.args([
            "pong",
            "--kind",
            transport,
            "--size",
            &spec.size.to_string(),
            "--tag",
            &spec.tag,
            "--port",
            &spec.port.to_string(),
        ]);
        if spec.verify {
            cmd.arg("--verify");
        }
        if let Some(c) = cpu {
            cmd.args(["--cpu", &c.to_string()]);
        }
        let mut child = cmd
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .spawn()
            .map_err(|e| Error::io(format!("starting the pong process {}", exe.display()), e))?;
        let (Some(stdin), Some(stdout)) = (child.stdin.take(), child.stdout.take()) else {
            let _ = child.kill();
            let _ = child.wait();
            return Err(Error::Peer {
                transport,
                problem: "no pipes to the pong process".into(),
            });
        };
        Ok(Peer {
            transport,
            inner: Inner::Process {
                child,
                stdin: Some(stdin),
                stdout: BufReader::new(stdout),
            },
        })
    }

    /// A pong thread; `make` runs on it (iceoryx2 ports and stages stay on their thread).
    pub(crate) fn thread<E, F>(spec: &HopSpec, cpu: Option<usize>, make: F) -> Result<Peer, Error>
    where
        E: Endpoint,
        F: FnOnce() -> Result<E, Error> + Send + 'static,
    {
        let transport = spec.kind.name();
        let (ready_tx, ready) = channel::<Result<(), String>>();
        let (release, release_rx) = channel::<()>();
        let spec = spec.clone();
        let handle = std::thread::Builder::new()
            .name(format!("pong-{transport}"))
            .spawn(move || {
                let ep = cpu.map_or(Ok(()), pin_current_thread).and_then(|()| make());
                let ep = match ep {
                    Ok(ep) => ep,
                    Err(e) => {
                        let _ = ready_tx.send(Err(e.to_string()));
                        return Err(e);
                    }
                };
                session(
                    ep,
                    &spec,
                    || {
                        let _ = ready_tx.send(Ok(()));
                    },
                    || {
                        let _ = release_rx.recv();
                    },
                )
            })
            .map_err(|e| Error::io(format!("{transport}: starting the pong thread"), e))?;
        Ok(Peer {
            transport,
            inner: Inner::Thread {
                handle,
                ready,
                release,
            },
        })
    }

    /// Blocks until the pong side's endpoint exists.
    pub(crate) fn wait_ready(&mut self) -> Result<(), Error> {
        let transport = self.transport;
        let problem = match &mut self.inner {
            Inner::Process { stdout, .. } => {
                let mut line = String::new();
                match stdout.read_line(&mut line) {
                    Ok(_) if line.trim() == "ready" => return Ok(()),
                    Ok(0) => "exited before it was ready".to_owned(),
                    Ok(_) => format!("said {:?} instead of \"ready\"", line.trim()),
                    Err(e) => format!("reading its stdout: {e}"),
                }
            }
            Inner::Thread { ready, .. } => match ready.recv_timeout(START_TIMEOUT) {
                Ok(Ok(())) => return Ok(()),
                Ok(Err(e)) => e,
                Err(_) => format!("not ready within {} s", START_TIMEOUT.as_secs()),
            },
            Inner::Done => "already stopped".to_owned(),
        };
        // Collect how it ended, if it did.
        let ended = self.finish().err().map(|e| e.to_string());
        Err(Error::Peer {
            transport,
            problem: match ended {
                Some(end) => format!("{problem} ({end})"),
                None => problem,
            },
        })
    }

    /// Lets the pong side go (after the stop message) and waits for it; its failure if it failed.
    pub(crate) fn finish(&mut self) -> Result<(), Error> {
        let transport = self.transport;
        match std::mem::replace(&mut self.inner, Inner::Done) {
            Inner::Process {
                mut child, stdin, ..
            } => {
                drop(stdin);
                let status = child.wait().map_err(|e| {
                    Error::io(format!("{transport}: waiting for the pong process"), e)
                })?;
                if status.success() {
                    Ok(())
                } else {
                    Err(Error::Peer {
                        transport,
                        problem: format!("the pong process ended with {status}"),
                    })
                }
            }
            Inner::Thread {
                handle, release, ..
            } => {
                drop(release);
                match handle.join() {
                    Ok(r) => r,
                    Err(_) => Err(Error::Peer {
                        transport,
                        problem: "the pong thread panicked".into(),
                    }),
                }
            }
            Inner::Done => Ok(()),
        }
    }
}

impl Drop for Peer {
    /// An unfinished pong process is killed (a thread ends on its own by its stall timeout).
    fn drop(&mut self) {
        if let Inner::Process { child, .. } = &mut self.inner {
            let _ = child.kill();
        }
        let _ = self.finish();
    }
}
