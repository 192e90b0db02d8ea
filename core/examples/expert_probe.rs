//! Probe: the scripted expert's targets executed in physics on new scenes of one object, with
//! every failure and the route taken. Env: OBJ (default tissue), N (15), FORCE, ITERS, SEED0.
//!
//! `cargo run -p rgmp --example expert_probe`

use rgmp::expert;
use rgmp::physics::{self, PhysicsOptions};
use rgmp::robot::Robot;
use rgmp::scene::{Scene, SceneConfig};

mod probe;
use probe::env;

fn main() {
    let robot = Robot::default_arm().expect("robot");
    let obj: String = env("OBJ", "tissue".to_string());
    let n: u64 = env("N", 15);
    let seed0: u64 = env("SEED0", 7_050_000);
    let distract: u64 = env("DISTRACT", 0);
    let mut opts = PhysicsOptions::default();
    opts.grip_force_n = env("FORCE", opts.grip_force_n);
    opts.pinch_force_n = env("PINCH", opts.pinch_force_n);
    opts.solver_iterations = env("ITERS", opts.solver_iterations);
    opts.rate_hz = env("RATE", opts.rate_hz);
    let pool = ["cup", "box", "sprite", "fanta"];
    let mut ok = 0;
    for k in 0..n {
        let mut names = vec![obj.as_str()];
        for d in 0..(k % (distract + 1)) as usize {
            let c = pool[(k as usize + d) % pool.len()];
            if c != obj && !rgmp::collect::confusable(c, &obj) {
                names.push(c);
            }
        }
        let sc = Scene::generate(&SceneConfig::new(seed0 + k, &names), &robot).expect("scene");
        let skill = sc.objects[0].skill;
        let t_plan = std::time::Instant::now();
        let plan = match expert::plan(&sc, &robot, 0, skill) {
            Ok(p) => p,
            Err(e) => {
                println!("seed {}: no plan: {e}", sc.seed);
                continue;
            }
        };
        let plan_ms = t_plan.elapsed().as_secs_f64() * 1e3;
        let t = std::time::Instant::now();
        let run = physics::execute(&sc, &robot, 0, skill, &plan.joints, &opts).expect("run");
        let ms = t.elapsed().as_secs_f64() * 1e3;
        ok += usize::from(run.success);
        let z = plan.world_from_tcp.rotation * k::nalgebra::Vector3::z();
        println!(
            "seed {} {:?} pitch={:.0} yaw={:.0} ok={} lift={:.1}mm held={} slip={:?} route={:?} blocked={:?} plan {:.0}ms physics {:.0}ms {}",
            sc.seed,
            names,
            (-z.z).asin().to_degrees(),
            plan.yaw_offset_deg,
            run.success,
            run.lift_m * 1e3,
            run.held,
            run.slip_m.map(|s| (s * 1e4).round() / 10.0),
            run.route,
            run.route_blocked,
            plan_ms,
            ms,
            run.reasons().join("; ")
        );
    }
    println!("{obj}: {ok}/{n}");
}
