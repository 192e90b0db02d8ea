//! `rgmp execute`: execute one joint target on a generated scene in physics and print the
//! outcome (success, lift height, slip, contacts, failures) with the geometric explainer's
//! reasons; `--rrd` logs the motion (arm, fingers, objects over time) to Rerun.

use anyhow::{bail, Context, Result};
use rgmp::physics::{self, Execution, PhysicsOptions};
use rgmp::robot::Robot;
use rgmp::scene::{Scene, SceneConfig};
use rgmp::{eval, JointTarget, Skill};
use serde::Serialize;
use std::path::PathBuf;

#[derive(clap::Args, Debug)]
pub struct Args {
    /// Scene seed (the same seed and objects give the scene `rgmp scene` renders).
    #[arg(long)]
    pub seed: u64,
    /// Comma-separated object names on the table.
    #[arg(long, value_delimiter = ',', required = true)]
    pub objects: Vec<String>,
    /// The object to grasp (one of --objects).
    #[arg(long)]
    pub target: String,
    /// Six joint angles in radians, comma-separated, in the URDF's joint order (e.g. an
    /// `expert_target` from `rgmp scene --json`).
    #[arg(
        long,
        value_delimiter = ',',
        required = true,
        allow_hyphen_values = true
    )]
    pub joints: Vec<f64>,
    /// The skill to run (default: the target's own skill).
    #[arg(long)]
    pub skill: Option<Skill>,
    /// Log the motion to this Rerun recording (.rrd).
    #[arg(long)]
    pub rrd: Option<PathBuf>,
    /// Print the outcome as JSON.
    #[arg(long)]
    pub json: bool,
}

#[derive(Serialize)]
struct Outcome<'a> {
    scene_seed: u64,
    objects: &'a [String],
    target: &'a str,
    skill: Skill,
    joints: JointTarget,
    execution: &'a Execution,
    /// The geometric explainer's reasons (empty when the grasp looks right).
    explain: Vec<String>,
    /// CPU time of the physics run, milliseconds.
    physics_ms: f64,
}

pub fn run(args: Args) -> Result<()> {
    let robot = Robot::default_arm().context("loading the embedded robot")?;
    let names: Vec<&str> = args.objects.iter().map(|s| s.trim()).collect();
    let target = names
        .iter()
        .position(|n| *n == args.target.trim())
        .with_context(|| {
            format!(
                "--target {:?} is not one of --objects ({})",
                args.target,
                names.join(", ")
            )
        })?;
    if args.joints.len() != rgmp::types::DOF {
        bail!(
            "--joints needs {} angles (radians, comma-separated), got {}",
            rgmp::types::DOF,
            args.joints.len()
        );
    }
    let joints = JointTarget(std::array::from_fn(|i| args.joints[i]));
    if let Some(i) = joints.0.iter().position(|v| !v.is_finite()) {
        bail!(
            "--joints: value {} ({}) is {}; every angle must be a finite number of radians",
            i + 1,
            robot.joint_names()[i],
            joints.0[i]
        );
    }
    // The scene exactly as `rgmp scene` makes it (its target at index `target`).
    let scene =
        Scene::generate(&SceneConfig::new(args.seed, &names), &robot).with_context(|| {
            format!(
                "making the scene (seed {}, objects {})",
                args.seed,
                names.join(",")
            )
        })?;
    let skill = args.skill.unwrap_or(scene.objects[target].skill);
    let opts = if args.rrd.is_some() {
        PhysicsOptions::with_timeline()
    } else {
        PhysicsOptions::default()
    };
    let started = std::time::Instant::now();
    let execution = physics::execute(&scene, &robot, target, skill, &joints, &opts)
        .context("executing the joint target")?;
    let physics_ms = started.elapsed().as_secs_f64() * 1e3;
    let explain = eval::explain(&scene, &robot, target, skill, &joints).reasons;
    if let Some(path) = &args.rrd {
        log_rrd(path, &scene, &execution)?;
    }
    let outcome = Outcome {
        scene_seed: args.seed,
        objects: &args.objects,
        target: names[target],
        skill,
        joints,
        execution: &execution,
        explain,
        physics_ms,
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&outcome)?);
    } else {
        print_outcome(&outcome);
    }
    Ok(())
}

fn log_rrd(path: &std::path::Path, scene: &Scene, execution: &Execution) -> Result<()> {
    let logger = rgmp_rerun::Logger::new("rgmp_execute", rgmp_rerun::Sink::File(path.into()))
        .with_context(|| format!("creating {}", path.display()))?;
    let run = execution.clone();
    let seed = scene.seed;
    logger.submit(move |rec| {
        rgmp_rerun::log_text(rec, "execution/scene", &format!("scene seed {seed}"))?;
        rgmp_rerun::log_execution(rec, "execution", &run)
    });
    logger
        .finish()
        .with_context(|| format!("writing {}", path.display()))?;
    Ok(())
}

fn print_outcome(o: &Outcome) {
    let e = o.execution;
    println!(
        "{} {} on the {} (scene seed {}): {}",
        if e.success { "SUCCESS" } else { "FAILURE" },
        o.skill,
        o.target,
        o.scene_seed,
        if e.success {
            "lifted and held".to_string()
        } else {
            e.reasons().join("; ")
        }
    );
    println!(
        "  target rose {:.1} mm, held between both fingers: {}, slip {}",
        e.lift_m * 1e3,
        if e.held { "yes" } else { "no" },
        e.slip_m
            .map_or("–".to_string(), |s| format!("{:.1} mm", s * 1e3))
    );
    for c in &e.contacts {
        println!(
            "  contact: {} – {} during {} at {:.2} s{}",
            c.link,
            c.other,
            c.phase.as_str(),
            c.t,
            if c.allowed { "" } else { " (not allowed)" }
        );
    }
    for (name, by) in &e.disturbed {
        println!("  {name} moved {:.1} mm", by * 1e3);
    }
    for r in &o.explain {
        println!("  explainer: {r}");
    }
    println!(
        "  {:.1} s simulated in {} steps, {:.1} ms",
        e.sim_s, e.steps, o.physics_ms
    );
}
