//! Each stage library driven as its `main.rs` drives it, with in-process inboxes instead of
//! iceoryx2 ports. Every step here must publish the same bytes in the same order as the
//! stage binary's loop body: the lockstep tests compare the log hashes of both.

use super::inbox::{Inbox, Slice};
use super::{Msg, Schedule};
use crate::pipeline::StageKind;
use anyhow::{Context, Result};
use clap::Parser;
use myoflow_camera::{CaptureStatus, FrameLayout, FrameSource, open};
use myoflow_converter::Converter;
#[cfg(feature = "fake")]
use myoflow_fake_hardware::FakeHardware;
use myoflow_model::{Motion, Robot};
use myoflow_modifier::Modifier;
use myoflow_motor_driver::{MotorDriver, Pace, ReadingWatch};
use myoflow_runtime::{Keep, Qos, Schedule as RtSchedule, zeroed};
use myoflow_schema::{
    CorrectionsHeader, FrameHeader, Header, MotionEvent, MotorCommand, MuscleRef, MuscleState,
    SensorReading, Service, Targets, WorldState,
};
use myoflow_triangulation::{Triangulator, TriangulatorParams};
use serde_json::Value;

/// One stage in the in-process run.
pub trait Node {
    /// Whether the stage steps at `tick` (its schedule, or queued inputs it wakes on).
    fn due(&mut self, tick: u64, sim_ns: u64) -> bool;
    /// One step: what the binary does after `Stage::wait` returned.
    fn step(&mut self, tick: u64, now_ns: u64, out: &mut Vec<Msg>) -> Result<()>;
    /// A message published by any stage (each node keeps what it subscribes to).
    fn deliver(&mut self, msg: &Msg);
    /// What the binary prints in its summary line (trial outcomes for the fake hardware).
    fn summary(&self) -> Value {
        Value::Null
    }
}

fn inbox<T: super::inbox::Stamped + Clone>(service: Service, keep: Keep) -> Inbox<T> {
    Inbox::new(Qos::of(service).lockstep_buffer_for(keep))
}

/// A stage's arguments parsed as its binary parses them.
pub(crate) fn parse<A: Parser>(binary: &str, args: &[String]) -> Result<A> {
    A::try_parse_from(std::iter::once(binary.to_owned()).chain(args.iter().cloned()))
        .with_context(|| format!("{binary}: arguments {args:?}"))
}

fn schedule(
    stage: &myoflow_runtime::StageArgs,
    name: &str,
    default: RtSchedule,
) -> Result<Schedule> {
    let config = stage.config(name, default)?;
    Ok(Schedule::new(config.schedule))
}

/// The binary's file name (pipeline files may give a path).
pub(crate) fn base_name(binary: &str) -> &str {
    std::path::Path::new(binary)
        .file_name()
        .and_then(|f| f.to_str())
        .unwrap_or(binary)
}

/// The services a stage binary publishes (each service has one producer in a pipeline).
pub fn outputs_of(binary: &str) -> &'static [Service] {
    match StageKind::of_binary(binary) {
        Some(StageKind::FakeHardware) => &[Service::SensorReading, Service::WorldState],
        Some(StageKind::Camera) => &[Service::StereoFrame],
        Some(StageKind::Triangulation) => &[Service::Targets],
        Some(StageKind::Modifier) => &[Service::Corrections],
        Some(StageKind::Converter) => &[Service::MuscleRef, Service::MotionEvent],
        Some(StageKind::MotorDriver) => &[Service::MotorCommand, Service::MuscleState],
        None => &[],
    }
}

/// Builds the node for a stage binary, from the arguments the pipeline file gives it.
pub fn build(name: &str, binary: &str, args: &[String]) -> Result<Box<dyn Node>> {
    let Some(kind) = StageKind::of_binary(binary) else {
        let known: Vec<&str> = StageKind::ALL.iter().map(|k| k.binary()).collect();
        anyhow::bail!(
            "stage '{name}': binary '{}' has no in-process form (known: {})",
            base_name(binary),
            known.join(", ")
        );
    };
    let base = kind.binary();
    Ok(match kind {
        #[cfg(not(feature = "fake"))]
        StageKind::FakeHardware => anyhow::bail!("{}", crate::preflight::FAKE_NOT_BUILT),
        #[cfg(feature = "fake")]
        StageKind::FakeHardware => {
            let a: myoflow_fake_hardware::Args = parse(base, args)?;
            let robot = Robot::load(&a.robot)?;
            let motion = Motion::load(&a.motion, &robot)?;
            let scene = a.scene()?;
            let mut hw = FakeHardware::new(robot.clone(), scene, a.seed)?;
            hw.settle_at_start_of(&motion)?;
            Box::new(Hardware {
                schedule: schedule(&a.stage, name, myoflow_fake_hardware::DEFAULT_SCHEDULE)?,
                hw,
                commands: inbox(Service::MotorCommand, Keep::Latest),
                events: inbox(Service::MotionEvent, Keep::All(16)),
                seq: 0,
                sample_due: false,
            })
        }
        StageKind::Camera => {
            let a: myoflow_camera::Args = parse(base, args)?;
            let source = open(&a.source_config()?)?;
            let layout = source.layout();
            Box::new(Camera {
                schedule: schedule(&a.stage, name, myoflow_camera::DEFAULT_SCHEDULE)?,
                wants_world: source.wants_world(),
                source,
                layout,
                world: inbox(Service::WorldState, Keep::Latest),
                buffer: vec![0; layout.frame_bytes()],
                seq: 0,
                ended: false,
            })
        }
        StageKind::Triangulation => {
            let a: myoflow_triangulation::Args = parse(base, args)?;
            let tri =
                Triangulator::from_files(&a.calibration, &a.robot, TriangulatorParams::default())?;
            Box::new(Triangulation {
                schedule: schedule(&a.stage, name, myoflow_triangulation::DEFAULT_SCHEDULE)?,
                tri,
                frames: inbox(Service::StereoFrame, Keep::Latest),
                seq: 0,
            })
        }
        StageKind::Modifier => {
            let a: myoflow_modifier::Args = parse(base, args)?;
            let robot = Robot::load(&a.robot)?;
            let motion = Motion::load(&a.motion, &robot)?;
            Box::new(ModifierNode {
                schedule: schedule(&a.stage, name, myoflow_modifier::DEFAULT_SCHEDULE)?,
                modifier: Modifier::new(&robot, &motion, a.params(&robot)?)?,
                states: inbox(Service::MuscleState, myoflow_modifier::STATE_QUEUE),
                targets: inbox(Service::Targets, Keep::All(16)),
                events: inbox(Service::MotionEvent, Keep::All(16)),
                seq: 0,
            })
        }
        StageKind::Converter => {
            let a: myoflow_converter::Args = parse(base, args)?;
            let robot = Robot::load(&a.robot)?;
            let motion = Motion::load(&a.motion, &robot)?;
            let converter = Converter::new(&robot, &motion, a.params())?;
            Box::new(ConverterNode {
                schedule: schedule(&a.stage, name, myoflow_converter::DEFAULT_SCHEDULE)?,
                converter,
                states: inbox(Service::MuscleState, Keep::Latest),
                corrections: inbox(Service::Corrections, Keep::All(4)),
                seq: 0,
                event_seq: 0,
            })
        }
        StageKind::MotorDriver => {
            let a: myoflow_motor_driver::Args = parse(base, args)?;
            let robot = Robot::load(&a.robot)?;
            let driver_params = a.params();
            let driver = MotorDriver::new(&robot, driver_params)?;
            Box::new(Driver {
                schedule: schedule(&a.stage, name, myoflow_motor_driver::DEFAULT_SCHEDULE)?,
                driver,
                refs: inbox(Service::MuscleRef, Keep::Latest),
                readings_in: inbox(Service::SensorReading, Keep::Latest),
                readings: SensorReading::zeroed(),
                no_reading: SensorReading::zeroed(),
                cmd: MotorCommand::zeroed(),
                watch: ReadingWatch::new(driver_params.reading_timeout_ns),
                seq: 0,
            })
        }
    })
}

#[cfg(feature = "fake")]
struct Hardware {
    schedule: Schedule,
    hw: FakeHardware,
    commands: Inbox<MotorCommand>,
    events: Inbox<MotionEvent>,
    seq: u64,
    /// Whether the step `due` granted is a sample (a deadline), not only a command.
    sample_due: bool,
}

#[cfg(feature = "fake")]
impl Node for Hardware {
    fn due(&mut self, tick: u64, sim_ns: u64) -> bool {
        // As the binary: a sample at each deadline, and a wake-up on each command.
        self.sample_due = self.schedule.periodic_due(sim_ns);
        self.sample_due | self.commands.pending(tick)
    }

    fn step(&mut self, tick: u64, now_ns: u64, out: &mut Vec<Msg>) -> Result<()> {
        if !self.sample_due {
            if self.commands.refresh(tick)
                && let Some(c) = self.commands.last()
                && let Err(e) = self.hw.latch(c)
            {
                eprintln!("fake hardware: {e}");
            }
            return Ok(());
        }
        while let Some(e) = self.events.take(tick) {
            self.hw.on_motion_event(&e);
        }
        self.commands.refresh(tick);
        let mut s: SensorReading = zeroed();
        let mut w: WorldState = zeroed();
        if let Err(e) = self.hw.step(now_ns, self.commands.last(), &mut s, &mut w) {
            eprintln!("fake hardware: {e}");
        }
        self.seq += 1;
        for h in [&mut s.header, &mut w.header] {
            *h = Header {
                tick,
                seq: self.seq,
                publish_ns: now_ns,
                trace: h.trace,
            };
        }
        out.push(Msg::SensorReading(s));
        out.push(Msg::WorldState(w));
        Ok(())
    }

    fn deliver(&mut self, msg: &Msg) {
        match msg {
            Msg::MotorCommand(m) => self.commands.push(*m),
            Msg::MotionEvent(m) => self.events.push(*m),
            _ => {}
        }
    }

    fn summary(&self) -> Value {
        serde_json::json!({ "trials": self.hw.outcomes(), "last_command": self.hw.last_command() })
    }
}

struct Camera {
    schedule: Schedule,
    source: Box<dyn FrameSource>,
    layout: FrameLayout,
    wants_world: bool,
    world: Inbox<WorldState>,
    buffer: Vec<u8>,
    seq: u64,
    ended: bool,
}

impl Node for Camera {
    fn due(&mut self, _tick: u64, sim_ns: u64) -> bool {
        self.schedule.periodic_due(sim_ns) && !self.ended
    }

    fn step(&mut self, tick: u64, now_ns: u64, out: &mut Vec<Msg>) -> Result<()> {
        if self.wants_world {
            self.world.refresh(tick);
            match self.world.last() {
                Some(state) => self.source.set_world(state),
                None => return Ok(()),
            }
        }
        self.buffer.fill(0);
        let mut header: FrameHeader = zeroed();
        match self.source.capture(now_ns, &mut self.buffer, &mut header) {
            Ok(CaptureStatus::Frame) => {
                self.seq += 1;
                header.header.tick = tick;
                header.header.seq = self.seq;
                header.header.publish_ns = now_ns;
                out.push(Msg::Frame(Slice {
                    header,
                    payload: self.buffer.clone(),
                }));
            }
            Ok(CaptureStatus::Waiting) => {}
            Ok(CaptureStatus::EndOfStream) => self.ended = true,
            Err(e) => eprintln!("camera: {e}"),
        }
        debug_assert_eq!(self.buffer.len(), self.layout.frame_bytes());
        Ok(())
    }

    fn deliver(&mut self, msg: &Msg) {
        if let Msg::WorldState(m) = msg {
            self.world.push(*m);
        }
    }
}

struct Triangulation {
    schedule: Schedule,
    tri: Triangulator,
    frames: Inbox<Slice<u8, FrameHeader>>,
    seq: u64,
}

impl Node for Triangulation {
    fn due(&mut self, tick: u64, sim_ns: u64) -> bool {
        // Evaluated like the runtime: the deadline first, then the inputs it wakes on.
        self.schedule.periodic_due(sim_ns) | self.frames.pending(tick)
    }

    fn step(&mut self, tick: u64, now_ns: u64, out: &mut Vec<Msg>) -> Result<()> {
        let Some(frame) = self.frames.take_latest(tick) else {
            return Ok(());
        };
        let mut t: Targets = zeroed();
        if let Err(e) = self.tri.step_payload(&frame.header, &frame.payload, &mut t) {
            eprintln!("triangulation: {e}");
        }
        self.seq += 1;
        t.header.tick = tick;
        t.header.seq = self.seq;
        t.header.publish_ns = now_ns;
        out.push(Msg::Targets(t));
        Ok(())
    }

    fn deliver(&mut self, msg: &Msg) {
        if let Msg::Frame(f) = msg {
            self.frames.push(f.clone());
        }
    }
}

struct ModifierNode {
    schedule: Schedule,
    modifier: Modifier,
    states: Inbox<MuscleState>,
    targets: Inbox<Targets>,
    events: Inbox<MotionEvent>,
    seq: u64,
}

impl Node for ModifierNode {
    fn due(&mut self, tick: u64, sim_ns: u64) -> bool {
        self.schedule.periodic_due(sim_ns)
            | self.states.pending(tick)
            | self.targets.pending(tick)
            | self.events.pending(tick)
    }

    fn step(&mut self, tick: u64, now_ns: u64, out: &mut Vec<Msg>) -> Result<()> {
        let mut finished = Vec::new();
        while let Some(t) = self.targets.take(tick) {
            self.modifier.on_targets(&t);
        }
        while let Some(s) = self.states.take(tick) {
            finished.extend(self.modifier.on_state(&s));
        }
        while let Some(e) = self.events.take(tick) {
            match self.modifier.on_event(&e) {
                Ok(r) => finished.extend(r),
                Err(err) => eprintln!("modifier: {err}"),
            }
        }
        finished.extend(self.modifier.poll(now_ns));
        for _ in finished {
            self.seq += 1;
            let mut header: CorrectionsHeader = zeroed();
            let mut payload = vec![0.0; self.modifier.corrections_len()];
            self.modifier.fill_corrections(&mut header, &mut payload)?;
            header.header.tick = tick;
            header.header.seq = self.seq;
            header.header.publish_ns = now_ns;
            out.push(Msg::Corrections(Slice { header, payload }));
        }
        Ok(())
    }

    fn deliver(&mut self, msg: &Msg) {
        match msg {
            Msg::MuscleState(m) => self.states.push(*m),
            Msg::Targets(m) => self.targets.push(*m),
            Msg::MotionEvent(m) => self.events.push(*m),
            _ => {}
        }
    }
}

struct ConverterNode {
    schedule: Schedule,
    converter: Converter,
    states: Inbox<MuscleState>,
    corrections: Inbox<Slice<f64, CorrectionsHeader>>,
    seq: u64,
    event_seq: u64,
}

impl Node for ConverterNode {
    fn due(&mut self, _tick: u64, sim_ns: u64) -> bool {
        self.schedule.periodic_due(sim_ns)
    }

    fn step(&mut self, tick: u64, now_ns: u64, out: &mut Vec<Msg>) -> Result<()> {
        while let Some(c) = self.corrections.take(tick) {
            match self.converter.apply_corrections(&c.header, &c.payload) {
                Ok(d) => eprintln!("converter: corrections {d:?}"),
                Err(e) => eprintln!("converter: corrections rejected: {e}"),
            }
        }
        self.states.refresh(tick);
        let mut r: MuscleRef = zeroed();
        let step = self.converter.step(now_ns, self.states.last(), &mut r);
        self.seq += 1;
        r.header.tick = tick;
        r.header.seq = self.seq;
        r.header.publish_ns = now_ns;
        out.push(Msg::MuscleRef(r));
        if let Some(mut e) = step.event {
            self.event_seq += 1;
            e.header.tick = tick;
            e.header.seq = self.event_seq;
            e.header.publish_ns = now_ns;
            out.push(Msg::MotionEvent(e));
        }
        Ok(())
    }

    fn deliver(&mut self, msg: &Msg) {
        match msg {
            Msg::MuscleState(m) => self.states.push(*m),
            Msg::Corrections(c) => self.corrections.push(c.clone()),
            _ => {}
        }
    }
}

struct Driver {
    schedule: Schedule,
    driver: MotorDriver,
    refs: Inbox<MuscleRef>,
    readings_in: Inbox<SensorReading>,
    readings: SensorReading,
    no_reading: SensorReading,
    cmd: MotorCommand,
    watch: ReadingWatch,
    seq: u64,
}

impl Node for Driver {
    fn due(&mut self, tick: u64, sim_ns: u64) -> bool {
        // The binary wakes on every sensor reading, its timer only watches for a gap.
        self.schedule.periodic_due(sim_ns) | self.readings_in.pending(tick)
    }

    fn step(&mut self, tick: u64, now_ns: u64, out: &mut Vec<Msg>) -> Result<()> {
        // The fake backend: the reading, kept when none is new. Lockstep has exactly one per
        // tick (the hardware never falls behind there), so this is the binary's
        // oldest-first queue too.
        let fresh = self.readings_in.refresh(tick);
        if let Some(r) = self.readings_in.last() {
            self.readings = *r;
        }
        let fresh = fresh && self.readings.count > 0;
        let reading = match self.watch.on_wake(now_ns, fresh) {
            Pace::Wait => return Ok(()),
            Pace::Control => &self.readings,
            Pace::SensorTimeout => &self.no_reading,
        };
        self.refs.refresh(tick);
        let mut state: MuscleState = zeroed();
        self.driver
            .step(now_ns, self.refs.last(), reading, &mut self.cmd, &mut state);
        self.seq += 1;
        self.cmd.header.tick = tick;
        self.cmd.header.seq = self.seq;
        state.header = Header {
            tick,
            seq: self.seq,
            publish_ns: now_ns,
            trace: state.header.trace,
        };
        out.push(Msg::MotorCommand(self.cmd));
        out.push(Msg::MuscleState(state));
        Ok(())
    }

    fn deliver(&mut self, msg: &Msg) {
        match msg {
            Msg::MuscleRef(m) => self.refs.push(*m),
            Msg::SensorReading(m) => self.readings_in.push(*m),
            _ => {}
        }
    }
}
