//! `myoflow model …`: check, evaluate and export a robot description.

use crate::InputError;
use anyhow::{Context, Result, anyhow};
use clap::Subcommand;
use myoflow_model::{Kinematics, Robot, mjcf};
use nalgebra::DMatrix;
use serde::Serialize;
use std::path::{Path, PathBuf};

#[derive(Subcommand)]
pub enum ModelCommand {
    /// Validate a description and print a summary of its joints, muscles and racket.
    Check { file: PathBuf },
    /// Muscle lengths, muscle Jacobian G, racket position and Jacobian J at a pose.
    Eval {
        file: PathBuf,
        /// Joint angles in rad, comma separated, in the description's joint order.
        #[arg(long, allow_hyphen_values = true)]
        q: String,
        /// Print one JSON object instead of a table.
        #[arg(long)]
        json: bool,
    },
    /// Write the robot as a MuJoCo model (bodies, hinges, via-point sites, spatial tendons).
    ExportMjcf {
        file: PathBuf,
        #[arg(short, long)]
        output: PathBuf,
    },
}

pub fn run(cmd: ModelCommand) -> Result<()> {
    match cmd {
        ModelCommand::Check { file } => check(&file),
        ModelCommand::Eval { file, q, json } => eval(&file, &q, json),
        ModelCommand::ExportMjcf { file, output } => {
            let robot = load(&file)?;
            std::fs::write(&output, mjcf::export(&robot))
                .with_context(|| format!("cannot write {}", output.display()))?;
            println!(
                "wrote {} ({} bodies, {} tendons, site racket_face)",
                output.display(),
                robot.links.len(),
                robot.muscle_count()
            );
            Ok(())
        }
    }
}

/// Loads a description; its problems are the user's input errors.
pub fn load(file: &Path) -> Result<Robot> {
    Robot::load(file).map_err(|e| InputError(anyhow!(e)).into())
}

fn check(file: &Path) -> Result<()> {
    let robot = load(file)?;
    let mut kin = Kinematics::new(&robot);
    let zero = vec![0.0; robot.dof()];
    kin.update(&robot, &zero);
    let mut g = DMatrix::zeros(0, 0);
    kin.muscle_jacobian(&robot, &mut g);
    println!("{}: robot '{}' is valid", file.display(), robot.name);
    println!(
        "  {} links, {} joints, {} muscles",
        robot.links.len(),
        robot.dof(),
        robot.muscle_count()
    );
    println!("  joints (limits rad; muscles pulling - / + at q = 0):");
    for (j, joint) in robot.joints.iter().enumerate() {
        let neg = (0..robot.muscle_count())
            .filter(|&i| g[(i, j)] < -1e-3)
            .count();
        let pos = (0..robot.muscle_count())
            .filter(|&i| g[(i, j)] > 1e-3)
            .count();
        println!(
            "    {:2} {:20} [{:+.2}, {:+.2}]  {neg} / {pos}",
            j, joint.name, joint.lower, joint.upper
        );
    }
    println!("  muscles (via points, k N/mm, T_offset N, T_max N, joints crossed):");
    for (i, m) in robot.muscles.iter().enumerate() {
        let crossed = (0..robot.dof()).filter(|&j| g[(i, j)].abs() > 1e-3).count();
        println!(
            "    {:2} {:24} {} pts  k {:4.1}  offset {:4.1}  max {:5.1}  {crossed} joint(s)",
            i,
            m.name,
            m.path.len(),
            m.k / 1000.0,
            m.t_offset,
            m.t_max
        );
    }
    let r = &robot.racket;
    let face = kin.racket_face_center(&robot);
    println!(
        "  racket on '{}': face {:.2} x {:.2} m semi-axes, centre at q = 0 ({:.3}, {:.3}, {:.3}) m; marker {} id {} size {} m",
        robot.links[r.link].name,
        r.face_semi_axes[0],
        r.face_semi_axes[1],
        face.x,
        face.y,
        face.z,
        r.marker.dictionary,
        r.marker.id,
        r.marker.size
    );
    Ok(())
}

/// Parses `v1,v2,…` into exactly `dof` finite angles.
fn parse_q(text: &str, robot: &Robot) -> Result<Vec<f64>> {
    let q: Vec<f64> = text
        .split(',')
        .map(|s| {
            let s = s.trim();
            s.parse::<f64>()
                .ok()
                .filter(|v| v.is_finite())
                .ok_or_else(|| InputError(anyhow!("--q: '{s}' is not a finite number")))
        })
        .collect::<Result<_, _>>()?;
    if q.len() != robot.dof() {
        return Err(InputError(anyhow!(
            "--q: {} values given, robot '{}' has {} joints ({})",
            q.len(),
            robot.name,
            robot.dof(),
            robot.joint_names().collect::<Vec<_>>().join(", ")
        ))
        .into());
    }
    for (v, j) in q.iter().zip(&robot.joints) {
        if *v < j.lower || *v > j.upper {
            eprintln!(
                "warning: {} = {v} rad is outside its limits [{}, {}]",
                j.name, j.lower, j.upper
            );
        }
    }
    Ok(q)
}

#[derive(Serialize)]
struct Evaluation {
    joints: Vec<String>,
    muscles: Vec<String>,
    /// m
    lengths: Vec<f64>,
    /// m/rad, one row per muscle
    #[serde(rename = "G")]
    g: Vec<Vec<f64>>,
    /// m
    racket_position: [f64; 3],
    /// m/rad, 3 rows
    #[serde(rename = "J")]
    j: Vec<Vec<f64>>,
}

fn rows(m: &DMatrix<f64>) -> Vec<Vec<f64>> {
    m.row_iter().map(|r| r.iter().copied().collect()).collect()
}

fn eval(file: &Path, q_text: &str, json: bool) -> Result<()> {
    let robot = load(file)?;
    let q = parse_q(q_text, &robot)?;
    let mut kin = Kinematics::new(&robot);
    kin.update(&robot, &q);
    let mut lengths = vec![0.0; robot.muscle_count()];
    kin.muscle_lengths(&robot, &mut lengths);
    let (mut g, mut j) = (DMatrix::zeros(0, 0), DMatrix::zeros(0, 0));
    kin.muscle_jacobian(&robot, &mut g);
    kin.racket_jacobian(&robot, &mut j);
    let e = Evaluation {
        joints: robot.joint_names().map(str::to_owned).collect(),
        muscles: robot.muscle_names().map(str::to_owned).collect(),
        lengths,
        g: rows(&g),
        racket_position: kin.racket_face_center(&robot).to_array(),
        j: rows(&j),
    };
    if json {
        println!("{}", serde_json::to_string(&e)?);
        return Ok(());
    }
    println!(
        "racket face centre: ({:.4}, {:.4}, {:.4}) m",
        e.racket_position[0], e.racket_position[1], e.racket_position[2]
    );
    println!(
        "{:24} {:>9}  moment arms G (mm) per joint",
        "muscle", "length m"
    );
    for (i, name) in e.muscles.iter().enumerate() {
        let arms: Vec<String> = e.g[i]
            .iter()
            .map(|v| format!("{:6.1}", v * 1000.0))
            .collect();
        println!("{name:24} {:9.5}  {}", e.lengths[i], arms.join(" "));
    }
    Ok(())
}
