//! The modifier process: records tensions and vision over each motion; when it ends,
//! publishes the antagonist (Eq. 1) and agonist (Eqs. 3-4) corrections for the next trial.

use anyhow::{Context, Result};
use clap::Parser;
use myoflow_model::{Motion, Robot};
use myoflow_modifier::Args;
use myoflow_modifier::{Modifier, TrialReport};
use myoflow_runtime::{Keep, SlicePublisher, Stage, print_summary};
use myoflow_schema::{CorrectionsHeader, MotionEvent, MuscleState, Service, Targets};

fn publish(
    robot: &Robot,
    modifier: &Modifier,
    out: &SlicePublisher<f64, CorrectionsHeader>,
    report: &TrialReport,
    now_ns: u64,
    tick: u64,
    seq: u64,
) -> Result<()> {
    let mut loan = out.loan(modifier.corrections_len())?;
    let (header, payload) = loan.parts_mut();
    modifier.fill_corrections(header, payload)?;
    header.header.tick = tick;
    header.header.seq = seq;
    header.header.publish_ns = now_ns;
    loan.send()?;
    eprintln!(
        "modifier: trial {} ended: {} of {} cycles had a muscle state ({:.2} %{}); antagonist peak {:.1} N, mean {:.1} N; {}; {}; corrections for trial {}",
        report.trial,
        report.recorded_cycles,
        report.cycles,
        report.coverage() * 100.0,
        if report.watchdog_samples > 0 {
            format!(
                ", {} states during the driver's watchdog left out",
                report.watchdog_samples
            )
        } else {
            String::new()
        },
        report.peak_antagonist_tension_n,
        report.mean_antagonist_tension_n,
        report.antagonist.describe(),
        report.agonist.describe(robot.joint_names()),
        report.for_trial
    );
    Ok(())
}

fn main() -> Result<()> {
    let args = Args::parse();
    let robot = Robot::load(&args.robot)?;
    let motion = Motion::load(&args.motion, &robot)?;
    let mut modifier = Modifier::new(&robot, &motion, args.params(&robot)?)?;
    let config = args
        .stage
        .config("modifier", myoflow_modifier::DEFAULT_SCHEDULE)?;
    let mut stage = Stage::new(config).context("starting the stage")?;
    let states =
        stage.subscriber::<MuscleState>(Service::MuscleState, myoflow_modifier::STATE_QUEUE)?;
    let targets = stage.subscriber::<Targets>(Service::Targets, Keep::All(16))?;
    let events = stage.subscriber::<MotionEvent>(Service::MotionEvent, Keep::All(16))?;
    stage.wake_on(&states)?;
    stage.wake_on(&targets)?;
    stage.wake_on(&events)?;
    let out = stage.slice_publisher::<f64, CorrectionsHeader>(
        Service::Corrections,
        modifier.corrections_len(),
    )?;
    let mut seq = 0u64;
    let mut reports = Vec::new();
    while let Some(wake) = stage.wait()? {
        let mut finished = Vec::new();
        while let Some(t) = targets.take()? {
            modifier.on_targets(&t);
        }
        while let Some(s) = states.take()? {
            finished.extend(modifier.on_state(&s));
        }
        while let Some(e) = events.take()? {
            match modifier.on_event(&e) {
                Ok(r) => finished.extend(r),
                Err(err) => eprintln!("modifier: {err}"),
            }
        }
        finished.extend(modifier.poll(wake.now_ns));
        for r in finished {
            seq += 1;
            let tick = stage
                .lockstep_tick()
                .or(wake.tick.map(|t| t.index))
                .unwrap_or(0);
            publish(&robot, &modifier, &out, &r, stage.now_ns(), tick, seq)?;
            reports.push(format!(
                "{{\"trial\":{},\"cycles\":{},\"recorded_cycles\":{},\"watchdog_samples\":{},\"coverage\":{},\"antagonist_peak_N\":{},\"antagonist_mean_N\":{},\"agonist_valid\":{}}}",
                r.trial,
                r.cycles,
                r.recorded_cycles,
                r.watchdog_samples,
                r.coverage(),
                r.peak_antagonist_tension_n,
                r.mean_antagonist_tension_n,
                r.agonist_valid
            ));
        }
    }
    print_summary(&stage, &format!("{{\"reports\":[{}]}}", reports.join(",")));
    Ok(())
}
