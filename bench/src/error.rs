//! What can go wrong while benchmarking.

use std::path::PathBuf;

/// A benchmark failure; each message names the transport or file and the problem.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An iceoryx2 call of the raw transport failed.
    #[error("{transport}: {action}: {detail}")]
    Iceoryx {
        transport: &'static str,
        action: &'static str,
        /// iceoryx2's error, formatted.
        detail: String,
    },
    /// The stage runtime failed (its message names the stage and service).
    #[error("{transport}: {source}")]
    Runtime {
        transport: &'static str,
        source: myoflow_runtime::Error,
    },
    /// A system call or file operation failed.
    #[error("{what}: {source}")]
    Io {
        what: String,
        source: std::io::Error,
    },
    /// No message arrived for too long: the other side stalled or died.
    #[error("{transport}: no message for {seconds} s (the other side stalled or died)")]
    Stalled {
        transport: &'static str,
        seconds: u64,
    },
    /// A message was not the one expected (sequence, length or content).
    #[error("{transport}: {problem}")]
    Protocol {
        transport: &'static str,
        problem: String,
    },
    /// The pong side failed to start or exited with an error.
    #[error("{transport}: pong side: {problem}")]
    Peer {
        transport: &'static str,
        problem: String,
    },
    /// SIGINT or SIGTERM arrived.
    #[error("interrupted")]
    Interrupted,
    /// A command-line value is unusable.
    #[error("{0}")]
    Usage(String),
    /// A histogram could not be created or written.
    #[error("histogram {what}: {detail}")]
    Histogram { what: String, detail: String },
    /// A `myoflow run` report is missing something the pipeline benchmark needs.
    #[error("pipeline report: {problem}")]
    Report { problem: String },
    /// An SVG plot could not be drawn.
    #[error("plot {file}: {detail}")]
    Plot { file: PathBuf, detail: String },
}

impl Error {
    pub(crate) fn iox(
        transport: &'static str,
        action: &'static str,
        detail: impl core::fmt::Debug,
    ) -> Self {
        Error::Iceoryx {
            transport,
            action,
            detail: format!("{detail:?}"),
        }
    }

    pub fn io(what: impl Into<String>, source: std::io::Error) -> Self {
        Error::Io {
            what: what.into(),
            source,
        }
    }
}
