//! How well can *any* regressor from the target's position do on ARGN's learning check?
//!
//! The check of `core/tests/argn_learning.rs` trains on 40 side-grasp demonstrations of the
//! fanta can and scores the execution check (Acc_t) on 100 new scenes. This example replaces the
//! network by a least-squares polynomial (degree 1–3) from the can's *true* position to the
//! expert's joints, fitted on the same 40 demonstrations, in three inputs:
//!
//! - `world`: the can's position on the table (what a perfect 3-D localiser gives),
//! - `image`: the pixel the can's base projects to (what a perfect 2-D detector gives, through
//!   the jittered camera), and
//! - `image + landmarks`: that pixel plus (linearly) those of fixed points of the scene (the
//!   arm's shoulder, two points of the table's far edge), which undo most of a camera shake,
//!
//! each with the scene jitter on and with the camera shake off. An image regressor cannot beat
//! the `image` rows without using other landmarks in view, so they bound what ARGN can reach
//! from the target alone; the `image + landmarks` rows show what using the landmarks is worth.
//!
//! `cargo run --release -p rgmp --no-default-features --example argn_ceiling`

use k::nalgebra::{DMatrix, DVector, Point3};
use rgmp::robot::Robot;
use rgmp::scene::{Jitter, Scene, SceneConfig};
use rgmp::{eval, expert, physics, JointTarget, Skill};

/// Polynomial features of a 2-D input up to `degree`.
fn features(u: f64, v: f64, degree: usize) -> Vec<f64> {
    let mut f = Vec::new();
    for d in 0..=degree {
        for i in 0..=d {
            f.push(u.powi((d - i) as i32) * v.powi(i as i32));
        }
    }
    f
}

/// Where a world point lands in the image, roughly in [-1, 1].
fn pixel(scene: &Scene, p: &Point3<f64>) -> [f64; 2] {
    let [u, v] = scene.camera.project(p).expect("the point is in view");
    let (w, h) = (
        scene.camera.intrinsics.width as f64,
        scene.camera.intrinsics.height as f64,
    );
    [2.0 * u / w - 1.0, 2.0 * v / h - 1.0]
}

/// Fixed points of the world an image regressor could use to undo the camera shake: the arm's
/// shoulder and two points on the table's far edge.
fn landmarks() -> [Point3<f64>; 3] {
    [
        Point3::new(0.0, 0.0, 0.30),
        Point3::new(1.05, 0.35, 0.0),
        Point3::new(1.05, -0.35, 0.0),
    ]
}

/// The 2-D input of a scene, roughly in [-1, 1].
fn input(scene: &Scene, image: bool) -> [f64; 2] {
    let p = scene.objects[0].position();
    if image {
        pixel(scene, &p)
    } else {
        [(p.x - 0.425) * 8.0, p.y * 4.0]
    }
}

#[derive(Clone, Copy)]
enum Input {
    World,
    Image,
    /// The can's pixel plus the landmarks' pixels (linearly: the shake is small).
    Landmarks,
}

/// The regressor's features of one scene.
fn row(scene: &Scene, kind: Input, degree: usize) -> Vec<f64> {
    let [u, v] = input(scene, !matches!(kind, Input::World));
    let mut f = features(u, v, degree);
    if matches!(kind, Input::Landmarks) {
        for l in landmarks() {
            f.extend(pixel(scene, &l));
        }
    }
    f
}

fn scenes(robot: &Robot, count: u64, seed: u64, jitter: Jitter) -> Vec<(Scene, JointTarget)> {
    (0..count)
        .map(|i| {
            let mut cfg = SceneConfig::new(seed * 10_000 + i, &["fanta"]).with_size(320, 240);
            cfg.jitter = jitter;
            let scene = Scene::generate(&cfg, robot).expect("scene");
            let joints = expert::plan(&scene, robot, 0, Skill::SideGrasp)
                .expect("expert")
                .joints;
            (scene, joints)
        })
        .collect()
}

fn main() {
    let robot = Robot::default_arm().expect("embedded arm");
    println!("| jitter | input | degree | Acc_t | median error | p90 error |");
    println!("|---|---|---|---|---|---|");
    let no_shake = Jitter {
        camera_shake: false,
        ..Jitter::ALL
    };
    for (jitter_name, jitter) in [("all", Jitter::ALL), ("no camera shake", no_shake)] {
        // The test's seeds: demonstrations from 11, new scenes from 12.
        let train = scenes(&robot, 40, 11, jitter);
        let test = scenes(&robot, 100, 12, jitter);
        for (input_name, kind) in [
            ("world", Input::World),
            ("image", Input::Image),
            ("image + landmarks", Input::Landmarks),
        ] {
            for degree in 1..=3 {
                let rows: Vec<Vec<f64>> = train.iter().map(|(s, _)| row(s, kind, degree)).collect();
                let n = rows[0].len();
                let x = DMatrix::from_fn(rows.len(), n, |r, c| rows[r][c]);
                let normal = x.transpose() * &x + DMatrix::identity(n, n) * 1e-8;
                let lu = normal.lu();
                let weights: Vec<DVector<f64>> = (0..6)
                    .map(|j| {
                        let y = DVector::from_fn(train.len(), |r, _| train[r].1 .0[j]);
                        lu.solve(&(x.transpose() * y)).expect("full-rank fit")
                    })
                    .collect();
                let mut passed = 0;
                let mut errors: Vec<f64> = test
                    .iter()
                    .map(|(scene, _)| {
                        let f = DVector::from_vec(row(scene, kind, degree));
                        let q = JointTarget(std::array::from_fn(|j| weights[j].dot(&f)));
                        let run = physics::execute(
                            scene,
                            &robot,
                            0,
                            Skill::SideGrasp,
                            &q,
                            &physics::PhysicsOptions::default(),
                        )
                        .expect("finite joints");
                        passed += usize::from(run.success);
                        let c = eval::explain(scene, &robot, 0, Skill::SideGrasp, &q);
                        c.position_error_m * 1e3
                    })
                    .collect();
                errors.sort_by(f64::total_cmp);
                println!(
                    "| {jitter_name} | {input_name} | {degree} | {:.2} | {:.1} mm | {:.1} mm |",
                    passed as f64 / test.len() as f64,
                    errors[errors.len() / 2],
                    errors[errors.len() * 9 / 10],
                );
            }
        }
    }
}
