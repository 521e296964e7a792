//! The modifier stage's core on experiment 1's reach (3451 cycles, all 32 muscles, the
//! default internal-force law with its two torque-neutral passes):
//! `cargo bench -p myoflow-bench --bench modifier` (add `-- --warm-up-time 1
//! --measurement-time 5` for a quick run).
//!
//! * One muscle state in mid-motion: its law row and the stages behind it (role edges,
//!   smoothing, both compensation passes), what the stage does per state at 1 kHz.
//! * The state after a reference 100 cycles late: the law rows from its cycle are computed
//!   again, at most `LAW_ROWS_PER_STATE` of them per state (the modifier's
//!   `modifier/antagonist.rs`), the rest with the next states and at the end.
//! * The end of a motion: the last state after ENDED, which finishes the trial and makes
//!   the next one's corrections; the stages left are the last cycles', so this is what
//!   the next motion's corrections wait for and the supervisor's heartbeat must outlast.
//!
//! The states are synthetic: tensions of 10-90 N that change every cycle, springs engaged
//! at them against the plan's references, roles that change every 200 cycles.

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use myoflow_model::kinematics::muscle_lengths_along;
use myoflow_model::{Motion, Robot};
use myoflow_modifier::{Modifier, ModifierParams};
use myoflow_schema::{Header, MotionEvent, MotionEventKind, MuscleRef, MuscleState};
use std::hint::black_box;
use std::path::PathBuf;

const PERIOD_NS: u64 = 1_000_000;

fn workspace(rel: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("..")
        .join(rel)
}

/// One trial's inputs, cycle by cycle.
struct Trial {
    states: Vec<MuscleState>,
    refs: Vec<MuscleRef>,
}

fn trial(robot: &Robot, motion: &Motion, cycles: usize) -> Trial {
    let m = robot.muscle_count();
    let plan = muscle_lengths_along(robot, motion, cycles, PERIOD_NS);
    let (mut states, mut refs) = (Vec::new(), Vec::new());
    for c in 0..cycles {
        let mut s = MuscleState::zeroed();
        let mut r = MuscleRef::zeroed();
        (s.trial, s.cycle, s.count) = (1, c as u64, m as u32);
        (r.trial, r.cycle, r.count) = (1, c as u64, m as u32);
        s.header.publish_ns = (c as u64 + 1) * PERIOD_NS;
        s.antagonist_mask = if (c / 200) % 2 == 0 {
            0x5555_5555
        } else {
            0xaaaa_aaaa
        } & (u32::MAX >> (32 - m));
        for (i, mu) in robot.muscles.iter().enumerate() {
            let t = 10.0 + 80.0 * (((c * 7 + i * 13) % 101) as f64 / 100.0);
            r.length_ref_m[i] = plan[c * m + i];
            s.length_m[i] = r.length_ref_m[i] + (t - mu.t_offset) / mu.k;
            s.tension_n[i] = t;
        }
        states.push(s);
        refs.push(r);
    }
    Trial { states, refs }
}

fn event(kind: MotionEventKind, cycles: usize, publish_ns: u64) -> MotionEvent {
    MotionEvent {
        header: Header {
            publish_ns,
            ..Header::ZERO
        },
        kind,
        trial: 1,
        cycles: cycles as u64,
        period_ns: PERIOD_NS,
    }
}

/// A modifier that has been given the trial's first `upto` cycles.
fn fed(md: &Modifier, t: &Trial, from: usize, upto: usize) -> Modifier {
    let mut md = md.clone();
    for c in from..upto {
        md.on_ref(&t.refs[c]);
        black_box(md.on_state(&t.states[c]));
    }
    md
}

fn modifier(c: &mut Criterion) {
    let robot =
        Robot::load(workspace("config/robots/kengoro-right-arm.toml")).expect("the shipped robot");
    let motion = Motion::load(workspace("config/motions/reach.toml"), &robot).expect("the reach");
    let params = ModifierParams {
        agonist_enabled: false,
        ..ModifierParams::default()
    };
    let mut md = Modifier::new(&robot, &motion, params).expect("the reach fits the robot");
    let cycles = md.cycles() as usize;
    let t = trial(&robot, &motion, cycles);
    md.on_event(&event(MotionEventKind::STARTED, cycles, 0))
        .expect("the reach's event");
    let mid = fed(&md, &t, 0, cycles / 2);
    let mut group = c.benchmark_group("modifier");
    group.sample_size(20);
    group.bench_function(
        "one muscle state mid-motion: law row + stages (reach, 32 muscles, 2 passes)",
        |b| {
            b.iter_batched(
                || mid.clone(),
                |mut md| {
                    let k = cycles / 2;
                    md.on_ref(&t.refs[k]);
                    black_box(md.on_state(&t.states[k]));
                    md
                },
                BatchSize::LargeInput,
            )
        },
    );
    // A reference that comes 100 cycles late puts the law rows back to its cycle.
    group.bench_function(
        "the state after a reference 100 cycles late (reach, 32 muscles, 2 passes)",
        |b| {
            b.iter_batched(
                || mid.clone(),
                |mut md| {
                    let k = cycles / 2;
                    md.on_ref(&t.refs[k - 100]);
                    md.on_ref(&t.refs[k]);
                    black_box(md.on_state(&t.states[k]));
                    md
                },
                BatchSize::LargeInput,
            )
        },
    );
    let mut last = fed(&mid, &t, cycles / 2, cycles - 1);
    last.on_event(&event(
        MotionEventKind::ENDED,
        cycles,
        cycles as u64 * PERIOD_NS,
    ))
    .expect("the reach's event");
    group.bench_function(
        "end of a motion: the last state after ENDED (reach, 32 muscles, 2 passes)",
        |b| {
            b.iter_batched(
                || last.clone(),
                |mut md| {
                    md.on_ref(&t.refs[cycles - 1]);
                    let report = md.on_state(&t.states[cycles - 1]);
                    assert!(report.is_some(), "the last state finishes the trial");
                    md
                },
                BatchSize::LargeInput,
            )
        },
    );
    group.finish();
}

criterion_group!(benches, modifier);
criterion_main!(benches);
