//! What the supervisor sees on the data services: the newest sample of each, for rates.

use anyhow::Result;
use myoflow_runtime::{Keep, Stage};
use myoflow_schema::{
    CorrectionsHeader, FrameHeader, Header, MotorCommand, MuscleRef, MuscleState, SensorReading,
    Service, Targets, WorldState,
};
use serde_json::{Value, json};
use std::collections::BTreeMap;

/// First and last (sequence, publish time) seen on one service: its rate without counting
/// every sample (the supervisor only peeks at the newest one).
#[derive(Default, Clone, Copy)]
struct Flow {
    first: Option<(u64, u64)>,
    last: Option<(u64, u64)>,
}

impl Flow {
    fn see(&mut self, h: &Header) {
        if h.seq == 0 {
            return;
        }
        let v = (h.seq, h.publish_ns);
        self.first.get_or_insert(v);
        self.last = Some(v);
    }

    fn report(&self) -> Value {
        match (self.first, self.last) {
            (Some((s0, t0)), Some((s1, t1))) if t1 > t0 => json!({
                "messages": s1 - s0 + 1,
                "rate_hz": (s1 - s0) as f64 / ((t1 - t0) as f64 * 1e-9),
            }),
            (Some(_), Some(_)) => json!({"messages": 1, "rate_hz": null}),
            _ => json!({"messages": 0, "rate_hz": null}),
        }
    }
}

/// Peeks at the newest sample of every data service.
pub struct Monitor {
    muscle_ref: myoflow_runtime::Subscriber<MuscleRef>,
    muscle_state: myoflow_runtime::Subscriber<MuscleState>,
    motor_command: myoflow_runtime::Subscriber<MotorCommand>,
    sensor_reading: myoflow_runtime::Subscriber<SensorReading>,
    world_state: myoflow_runtime::Subscriber<WorldState>,
    targets: myoflow_runtime::Subscriber<Targets>,
    frames: myoflow_runtime::SliceSubscriber<u8, FrameHeader>,
    corrections: myoflow_runtime::SliceSubscriber<f64, CorrectionsHeader>,
    flows: BTreeMap<&'static str, Flow>,
}

impl Monitor {
    pub fn new(me: &Stage) -> Result<Self> {
        Ok(Self {
            muscle_ref: me.subscriber(Service::MuscleRef, Keep::Latest)?,
            muscle_state: me.subscriber(Service::MuscleState, Keep::Latest)?,
            motor_command: me.subscriber(Service::MotorCommand, Keep::Latest)?,
            sensor_reading: me.subscriber(Service::SensorReading, Keep::Latest)?,
            world_state: me.subscriber(Service::WorldState, Keep::Latest)?,
            targets: me.subscriber(Service::Targets, Keep::Latest)?,
            frames: me.slice_subscriber(Service::StereoFrame, Keep::Latest)?,
            corrections: me.slice_subscriber(Service::Corrections, Keep::Latest)?,
            flows: [
                "muscle_ref",
                "muscle_state",
                "motor_command",
                "sensor_reading",
                "world_state",
                "targets",
                "stereo_frame",
                "corrections",
            ]
            .into_iter()
            .map(|n| (n, Flow::default()))
            .collect(),
        })
    }

    pub fn poll(&mut self) -> Result<()> {
        for (name, h) in [
            (
                "muscle_ref",
                self.muscle_ref.take_latest()?.map(|x| x.header),
            ),
            (
                "muscle_state",
                self.muscle_state.take_latest()?.map(|x| x.header),
            ),
            (
                "motor_command",
                self.motor_command.take_latest()?.map(|x| x.header),
            ),
            (
                "sensor_reading",
                self.sensor_reading.take_latest()?.map(|x| x.header),
            ),
            (
                "world_state",
                self.world_state.take_latest()?.map(|x| x.header),
            ),
            ("targets", self.targets.take_latest()?.map(|x| x.header)),
            (
                "stereo_frame",
                self.frames.take_latest()?.map(|x| x.header().header),
            ),
            (
                "corrections",
                self.corrections.take_latest()?.map(|x| x.header().header),
            ),
        ] {
            if let Some(h) = h {
                self.flows.entry(name).or_default().see(&h);
            }
        }
        Ok(())
    }

    pub fn report(&self) -> Value {
        Value::Object(
            self.flows
                .iter()
                .map(|(k, f)| (k.to_string(), f.report()))
                .collect(),
        )
    }
}
