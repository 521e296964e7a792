//! Service names, built from a namespace so that pipelines never collide.
//!
//! Every pipeline (a robot, a CI job, each parallel test) picks its own namespace; all of
//! its iceoryx2 services live under `myoflow/<namespace>/`, so two pipelines on one machine
//! cannot read each other's samples.

use std::fmt;

/// The services of the pipeline (one arrow in the data-flow diagram each).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Service {
    /// camera -> triangulation: `[u8]` stereo frame with [`crate::FrameHeader`].
    StereoFrame,
    /// triangulation -> modifier: [`crate::Targets`].
    Targets,
    /// modifier -> converter: `[f64]` with [`crate::CorrectionsHeader`].
    Corrections,
    /// converter -> motor driver: [`crate::MuscleRef`].
    MuscleRef,
    /// motor driver -> hardware: [`crate::MotorCommand`].
    MotorCommand,
    /// hardware -> motor driver: [`crate::SensorReading`].
    SensorReading,
    /// motor driver -> converter, modifier: [`crate::MuscleState`].
    MuscleState,
    /// fake hardware -> fake camera: [`crate::WorldState`].
    WorldState,
    /// converter -> modifier, fake hardware: [`crate::MotionEvent`].
    MotionEvent,
    /// every stage -> supervisor: [`crate::Heartbeat`].
    Heartbeat,
    /// supervisor -> every stage: [`crate::LockstepTick`].
    LockstepTick,
    /// every stage -> supervisor: [`crate::LockstepDone`].
    LockstepDone,
}

impl Service {
    /// Every service, in a fixed order.
    pub const ALL: [Service; 12] = [
        Service::StereoFrame,
        Service::Targets,
        Service::Corrections,
        Service::MuscleRef,
        Service::MotorCommand,
        Service::SensorReading,
        Service::MuscleState,
        Service::WorldState,
        Service::MotionEvent,
        Service::Heartbeat,
        Service::LockstepTick,
        Service::LockstepDone,
    ];

    /// The last path element of the service name.
    pub const fn suffix(self) -> &'static str {
        match self {
            Service::StereoFrame => "stereo_frame",
            Service::Targets => "targets",
            Service::Corrections => "corrections",
            Service::MuscleRef => "muscle_ref",
            Service::MotorCommand => "motor_command",
            Service::SensorReading => "sensor_reading",
            Service::MuscleState => "muscle_state",
            Service::WorldState => "world_state",
            Service::MotionEvent => "motion_event",
            Service::Heartbeat => "heartbeat",
            Service::LockstepTick => "lockstep_tick",
            Service::LockstepDone => "lockstep_done",
        }
    }
}

/// A namespace was rejected.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct NamespaceError {
    pub namespace: String,
    pub problem: &'static str,
}

impl fmt::Display for NamespaceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(
            f,
            "invalid pipeline namespace {:?}: {}",
            self.namespace, self.problem
        )
    }
}

impl std::error::Error for NamespaceError {}

/// Builds the service names of one pipeline.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ServiceName {
    namespace: String,
}

impl ServiceName {
    /// Longest namespace accepted, bytes; keeps service names well inside iceoryx2's limit.
    pub const MAX_NAMESPACE_LEN: usize = 48;

    /// Names under `namespace`: 1 to 48 ASCII letters, digits, `-` or `_`.
    pub fn new(namespace: &str) -> Result<Self, NamespaceError> {
        let err = |problem| NamespaceError {
            namespace: namespace.to_owned(),
            problem,
        };
        if namespace.is_empty() {
            return Err(err("it is empty"));
        }
        if namespace.len() > Self::MAX_NAMESPACE_LEN {
            return Err(err("it is longer than 48 bytes"));
        }
        if !namespace
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'-' || b == b'_')
        {
            return Err(err("only ASCII letters, digits, '-' and '_' are allowed"));
        }
        Ok(Self {
            namespace: namespace.to_owned(),
        })
    }

    /// The namespace.
    pub fn namespace(&self) -> &str {
        &self.namespace
    }

    /// The iceoryx2 service name of `service`, e.g. `myoflow/ci-42/muscle_ref`.
    pub fn of(&self, service: Service) -> String {
        format!("myoflow/{}/{}", self.namespace, service.suffix())
    }

    /// The prefix every service name of this pipeline starts with.
    pub fn prefix(&self) -> String {
        format!("myoflow/{}/", self.namespace)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_are_distinct_per_namespace_and_service() {
        let a = ServiceName::new("a").unwrap();
        let b = ServiceName::new("b").unwrap();
        let mut all: Vec<String> = Service::ALL
            .iter()
            .flat_map(|&s| [a.of(s), b.of(s)])
            .collect();
        let n = all.len();
        all.sort();
        all.dedup();
        assert_eq!(all.len(), n);
        assert!(a.of(Service::MuscleRef).starts_with(&a.prefix()));
    }

    #[test]
    fn bad_namespaces_are_rejected() {
        assert!(ServiceName::new("").is_err());
        assert!(ServiceName::new("a/b").is_err());
        assert!(ServiceName::new(&"x".repeat(49)).is_err());
        assert!(ServiceName::new("ci_run-7").is_ok());
    }
}
