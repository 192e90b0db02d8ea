//! What the default demo's labels allow: how consistent the expert's targets are, and how well
//! a regressor from *perfect* target features does on new scenes, per skill and object.
//!
//! The demonstrations are the default build's (`rgmp demo`: seed 1, 40 per skill, up to two
//! random distractors, 640×480); the test scenes are new (20 per object). For each skill it
//! prints the expert's choices per object (tool pitch, approach yaw offset) and how often the
//! expert's own target lifts, then fits ridge cubics from these inputs and executes them in
//! physics:
//!
//! - `world`: the grasp point on the table (a perfect 3-D localiser) and the object's class;
//! - `pixel`: the grasp point's pixel in the (shaken) image and the class;
//! - `pixel + landmarks`: that, plus the pixels of fixed points of the scene;
//! - `stabilised pixel`: the pixel in the image `rgmp::calib` warps to the nominal camera's view.
//!
//! each to the joints directly, and to the tool pose that `rgmp::tool_space` regresses (then
//! IK). No image model can beat the `pixel` rows without undoing the camera's mounting error,
//! so they bound ARGN; the `stabilised` row is what the pipeline's correction leaves.
//!
//! `cargo run --release -p rgmp --no-default-features --example label_ceiling`

use k::nalgebra::{DMatrix, Point3, Vector3};
use rgmp::calib::{self, TableEdges};
use rgmp::collect::distractors_for;
use rgmp::collect::Distractors;
use rgmp::library::skill_targets;
use rgmp::robot::Robot;
use rgmp::scene::{catalog::OBJECT_NAMES, Scene, SceneConfig};
use rgmp::scene::{Camera, RenderOptions};
use rgmp::tool_space::TargetSpace;
use rgmp::{expert, physics, JointTarget, Skill};
use std::collections::BTreeMap;

fn monomials(u: f64, v: f64) -> Vec<f64> {
    let mut f = Vec::new();
    for d in 0..=3 {
        for i in 0..=d {
            f.push(u.powi(d - i) * v.powi(i));
        }
    }
    f
}

fn pixel(scene: &Scene, p: &Point3<f64>) -> [f64; 2] {
    let [u, v] = scene.camera.project(p).unwrap_or([0.0, 0.0]);
    let (w, h) = (
        scene.camera.intrinsics.width as f64,
        scene.camera.intrinsics.height as f64,
    );
    [2.0 * u / w - 1.0, 2.0 * v / h - 1.0]
}

#[derive(Clone, Copy, PartialEq)]
enum Input {
    World,
    Pixel,
    Landmarks,
    /// The pixel in the image stabilised by the table's edges (`rgmp::calib`).
    Stabilized,
}

struct Case {
    scene: Scene,
    /// The camera `rgmp::calib` measures from the rendered image.
    measured: Camera,
    object: String,
    joints: JointTarget,
    pitch_deg: f64,
    yaw_deg: f64,
}

fn grasp_point(c: &Case, skill: Skill) -> Point3<f64> {
    let spec = expert::grasp_spec(&c.scene, 0, skill);
    c.scene.objects[0].world_from_object * spec.point
}

fn row(c: &Case, skill: Skill, classes: &[String], kind: Input) -> Vec<f64> {
    let p = grasp_point(c, skill);
    let [u, v] = match kind {
        Input::World => [(p.x - 0.425) * 8.0, p.y * 4.0],
        Input::Stabilized => {
            // Where the stabilised image shows it: the nominal pixel, moved by what the
            // measured camera gets wrong about the true one.
            let nominal = Camera::head(640, 480);
            let [tu, tv] = c.scene.camera.project(&p).unwrap_or([0.0, 0.0]);
            let [mu, mv] = c.measured.project(&p).unwrap_or([0.0, 0.0]);
            let [nu, nv] = nominal.project(&p).unwrap_or([0.0, 0.0]);
            [
                2.0 * (nu + tu - mu) / 640.0 - 1.0,
                2.0 * (nv + tv - mv) / 480.0 - 1.0,
            ]
        }
        _ => pixel(&c.scene, &p),
    };
    let mut f = monomials(u, v);
    for k in classes {
        let one = f64::from(u8::from(*k == c.object));
        f.extend([one, one * u, one * v]);
    }
    if skill == Skill::LiftUp {
        // A lying can's axis, as the mask's elongation would show it (mod π).
        let a = c.scene.objects[0].world_from_object.rotation * Vector3::x();
        let t = 2.0 * a.y.atan2(a.x);
        f.extend([t.cos(), t.sin()]);
    }
    if kind == Input::Landmarks {
        for l in [
            Point3::new(0.0, 0.0, 0.30),
            Point3::new(1.05, 0.35, 0.0),
            Point3::new(1.05, -0.35, 0.0),
        ] {
            f.extend(pixel(&c.scene, &l));
        }
    }
    f
}

fn case(robot: &Robot, skill: Skill, target: &str, seed: u64) -> Option<Case> {
    let d = Distractors::Random {
        pool: OBJECT_NAMES.iter().map(|s| s.to_string()).collect(),
        max: 2,
    };
    let mut names = vec![target.to_string()];
    names.extend(distractors_for(&d, target, seed));
    let refs: Vec<&str> = names.iter().map(String::as_str).collect();
    let scene = Scene::generate(&SceneConfig::new(seed, &refs), robot).ok()?;
    let plan = expert::plan(&scene, robot, 0, skill).ok()?;
    let nominal = Camera::head(640, 480);
    let frame = scene.render(robot, &RenderOptions::default());
    let measured = calib::estimate(&frame.rgb, &nominal, &TableEdges::SIMULATED)
        .map(|s| nominal.perturbed(&s.delta()))
        .unwrap_or(nominal);
    let z = plan.world_from_tcp.rotation * Vector3::z();
    Some(Case {
        scene,
        measured,
        object: target.to_string(),
        joints: plan.joints,
        pitch_deg: (-z.z).asin().to_degrees(),
        yaw_deg: plan.yaw_offset_deg,
    })
}

/// How many test scenes per object the joints `predict` gives lift their object in physics.
fn lifted(
    robot: &Robot,
    skill: Skill,
    tests: &[Case],
    predict: impl Fn(&Case) -> JointTarget,
) -> String {
    let mut per: BTreeMap<String, (usize, usize)> = BTreeMap::new();
    for c in tests {
        let ok = physics::execute(
            &c.scene,
            robot,
            0,
            skill,
            &predict(c),
            &physics::PhysicsOptions::default(),
        )
        .map(|r| r.success)
        .unwrap_or(false);
        let e = per.entry(c.object.clone()).or_default();
        e.0 += usize::from(ok);
        e.1 += 1;
    }
    let cells: Vec<String> = per
        .iter()
        .map(|(o, (k, n))| format!("{o} {k}/{n}"))
        .collect();
    cells.join(", ")
}

fn main() {
    let robot = Robot::default_arm().expect("embedded arm");
    for (i, skill) in Skill::ALL.into_iter().enumerate() {
        let targets = skill_targets(skill);
        let base = 100_000 + i as u64 * 10_000;
        let train: Vec<Case> = (0..40)
            .filter_map(|k| case(&robot, skill, &targets[k % targets.len()], base + k as u64))
            .collect();
        println!("\n## {skill}: {} demonstrations", train.len());
        let mut stats: BTreeMap<(String, i64, i64), usize> = BTreeMap::new();
        for c in &train {
            *stats
                .entry((
                    c.object.clone(),
                    c.pitch_deg.round() as i64,
                    c.yaw_deg as i64,
                ))
                .or_default() += 1;
        }
        for ((o, p, y), n) in &stats {
            println!("  {o}: pitch {p}°, yaw offset {y}°: {n}");
        }
        let tests: Vec<Case> = targets
            .iter()
            .enumerate()
            .flat_map(|(oi, t)| {
                let robot = &robot;
                (0..20).filter_map(move |k| {
                    case(
                        robot,
                        skill,
                        t,
                        7_000_000 + i as u64 * 100_000 + oi as u64 * 1000 + k,
                    )
                })
            })
            .collect();
        println!("  expert: {}", lifted(&robot, skill, &tests, |c| c.joints));
        // The label space training ships (`rgmp::tool_space`), fitted on these demonstrations.
        let demos: Vec<JointTarget> = train.iter().map(|c| c.joints).collect();
        let space = TargetSpace::fit_tool(&robot, &demos);
        for (name, kind, task) in [
            ("world", Input::World, false),
            ("pixel", Input::Pixel, false),
            ("pixel + landmarks", Input::Landmarks, false),
            ("world -> pose + IK", Input::World, true),
            ("pixel -> pose + IK", Input::Pixel, true),
            ("pixel + landmarks -> pose + IK", Input::Landmarks, true),
            ("stabilised pixel -> pose + IK", Input::Stabilized, true),
        ] {
            let rows: Vec<Vec<f64>> = train
                .iter()
                .map(|c| row(c, skill, &targets, kind))
                .collect();
            let n = rows[0].len();
            let x = DMatrix::from_fn(rows.len(), n, |r, c| rows[r][c]);
            let labels: Vec<[f64; 6]> = train
                .iter()
                .map(|c| {
                    if task {
                        space.label(&robot, &c.joints).expect("an unanchored space")
                    } else {
                        c.joints.0
                    }
                })
                .collect();
            let y = DMatrix::from_fn(rows.len(), 6, |r, j| labels[r][j]);
            let w = (x.transpose() * &x + DMatrix::identity(n, n) * 1e-4)
                .lu()
                .solve(&(x.transpose() * y))
                .expect("ridge");
            let predict = |c: &Case| {
                let f = DMatrix::from_row_slice(1, n, &row(c, skill, &targets, kind));
                let q = f * &w;
                let v: [f64; 6] = std::array::from_fn(|j| q[(0, j)]);
                if task {
                    space.joints(&robot, &v).unwrap_or(JointTarget(v))
                } else {
                    JointTarget(v)
                }
            };
            println!("  {name}: {}", lifted(&robot, skill, &tests, predict));
        }
    }
}
