//! What can go wrong while a stage sets up or runs its ports.

use myoflow_schema::Service;

/// A stage runtime failure; every message names the stage, the item and the problem.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The stage configuration (command line or code) is unusable.
    #[error("stage configuration: {0}")]
    Config(String),
    /// The pipeline namespace was rejected by the schema (its message).
    #[error("{0}")]
    Namespace(String),
    /// An iceoryx2 call failed.
    #[error("stage {stage:?}: {action} on service {service:?}: {detail}")]
    Iceoryx {
        stage: String,
        /// Which service the port belongs to (`None` for node-level calls).
        service: Option<Service>,
        /// What the runtime was doing, e.g. "create publisher".
        action: &'static str,
        /// iceoryx2's error, formatted.
        detail: String,
    },
    /// A real-time setting the stage was required to have (`--require-realtime`) could not
    /// be applied: on the robot, running unpinned or at normal priority must not go unnoticed.
    #[error(
        "stage {stage:?}: real-time settings required (--require-realtime) but not applied: {problems}"
    )]
    Realtime { stage: String, problems: String },
    /// A system call failed.
    #[error("stage {stage:?}: {action}: {source}")]
    Os {
        stage: String,
        action: &'static str,
        source: std::io::Error,
    },
}

impl Error {
    pub(crate) fn iox(
        stage: &str,
        service: Option<Service>,
        action: &'static str,
        detail: impl std::fmt::Debug,
    ) -> Self {
        Error::Iceoryx {
            stage: stage.to_owned(),
            service,
            action,
            detail: format!("{detail:?}"),
        }
    }

    /// The last OS error, for a failed libc call.
    pub(crate) fn last_os(stage: &str, action: &'static str) -> Self {
        Error::Os {
            stage: stage.to_owned(),
            action,
            source: std::io::Error::last_os_error(),
        }
    }
}
