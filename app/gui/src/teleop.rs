//! The simulated arm under teleoperation: joint and Cartesian jog, minimum-jerk moves to a
//! target, the gripper, and the e-stop. It advances in fixed 10 ms ticks on a simulated clock
//! (100 Hz joint states), never commands past a joint limit, and refuses (stops, with a
//! message) any tick whose pose would collide with the table, an object or itself.

use rgmp::robot::{CollisionWorld, IkOptions, Robot};
use rgmp::types::DOF;
use rgmp::JointTarget;
use std::f64::consts::PI;

/// Length of one simulation tick, seconds (100 Hz).
pub const TICK_S: f64 = 0.01;
/// At most this much simulated time per UI frame; the rest of a long frame is dropped (and
/// counted), so one slow frame never turns into a big jump.
pub const MAX_FRAME_S: f64 = 0.1;
/// Gripper openings, metres.
pub const GRIPPER_OPEN: f64 = 0.07;
pub const GRIPPER_CLOSED: f64 = 0.0;

/// What the operator holds down this frame (each in -1..=1).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Jog {
    /// Direction of the selected joint.
    pub joint: f64,
    /// TCP velocity direction in the world frame (x, y, z).
    pub cart: [f64; 3],
    /// Yaw of the TCP about world z.
    pub yaw: f64,
}

impl Jog {
    pub fn is_zero(&self) -> bool {
        self.joint == 0.0 && self.cart == [0.0; 3] && self.yaw == 0.0
    }
}

/// A minimum-jerk move in joint space.
#[derive(Debug, Clone, PartialEq)]
pub struct Move {
    pub name: String,
    pub from: JointTarget,
    pub to: JointTarget,
    pub duration: f64,
    pub t: f64,
}

/// One joint-state sample produced by a tick (simulated time, position, velocity).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sample {
    pub t: f64,
    pub position: JointTarget,
    pub velocity: [f64; DOF],
    pub opening: f64,
}

/// The arm's teleop state.
#[derive(Debug, Clone, PartialEq)]
pub struct Teleop {
    pub joints: JointTarget,
    pub opening: f64,
    /// Joint the +/- keys move (0-based).
    pub selected: usize,
    pub joint_speed_deg_s: f64,
    pub cart_speed_mm_s: f64,
    pub yaw_speed_deg_s: f64,
    /// Frozen until reset.
    pub estop: bool,
    pub path: Option<Move>,
    /// The last refusal or limit hit, for the panel.
    pub message: Option<String>,
    /// Joint at its limit after the last tick, if any.
    pub at_limit: Option<usize>,
    /// Simulated clock, seconds.
    pub sim_time: f64,
    /// Simulated time dropped because a frame was longer than [`MAX_FRAME_S`].
    pub dropped_s: f64,
    /// Carry of frame time shorter than a tick.
    carry: f64,
    /// Whether the last tick moved the arm.
    pub moving: bool,
    /// Refused ticks so far.
    pub refusals: usize,
}

impl Teleop {
    pub fn new(robot: &Robot) -> Self {
        Teleop {
            joints: robot.home(),
            opening: GRIPPER_OPEN,
            selected: 0,
            joint_speed_deg_s: 30.0,
            cart_speed_mm_s: 80.0,
            yaw_speed_deg_s: 30.0,
            estop: false,
            path: None,
            message: None,
            at_limit: None,
            sim_time: 0.0,
            dropped_s: 0.0,
            carry: 0.0,
            moving: false,
            refusals: 0,
        }
    }

    /// Engages the e-stop: every motion stops and stays stopped until [`reset`](Self::reset).
    pub fn stop(&mut self) {
        self.estop = true;
        self.path = None;
        self.moving = false;
        self.message = Some("E-STOP: every motion is frozen until reset".into());
    }

    pub fn reset(&mut self) {
        self.estop = false;
        self.message = None;
    }

    /// Cancels a move in progress (focus lost, a text field took the keyboard).
    pub fn halt(&mut self, why: &str) {
        if self.path.take().is_some() {
            self.message = Some(format!("move stopped: {why}"));
        }
        self.moving = false;
    }

    /// Starts a minimum-jerk move to `to` (clamped to the limits); the duration keeps every
    /// joint under 60 % of its velocity limit.
    pub fn go_to(&mut self, robot: &Robot, name: &str, to: &JointTarget) {
        if self.estop {
            self.message = Some("E-STOP is engaged: reset it first".into());
            return;
        }
        let to = robot.clamp(to);
        let limits = robot.limits();
        let duration = (0..DOF)
            .map(|i| 1.875 * (to.0[i] - self.joints.0[i]).abs() / (0.6 * limits[i].velocity))
            .fold(0.5, f64::max);
        self.path = Some(Move {
            name: name.to_string(),
            from: self.joints,
            to,
            duration,
            t: 0.0,
        });
        self.message = None;
    }

    /// Advances the simulated clock by a frame of `dt` seconds with `jog` held; returns the
    /// 100 Hz samples of the ticks run.
    pub fn advance(
        &mut self,
        dt: f64,
        jog: Jog,
        robot: &Robot,
        world: &CollisionWorld,
        grasped: Option<usize>,
    ) -> Vec<Sample> {
        let dt = if dt.is_finite() { dt.max(0.0) } else { 0.0 };
        if dt > MAX_FRAME_S {
            self.dropped_s += dt - MAX_FRAME_S;
        }
        self.carry += dt.min(MAX_FRAME_S);
        let mut out = Vec::new();
        while self.carry >= TICK_S - 1e-9 {
            self.carry -= TICK_S;
            let before = self.joints;
            self.tick(jog, robot, world, grasped);
            self.sim_time += TICK_S;
            let velocity = std::array::from_fn(|i| (self.joints.0[i] - before.0[i]) / TICK_S);
            out.push(Sample {
                t: self.sim_time,
                position: self.joints,
                velocity,
                opening: self.opening,
            });
        }
        out
    }

    fn tick(&mut self, jog: Jog, robot: &Robot, world: &CollisionWorld, grasped: Option<usize>) {
        self.moving = false;
        if self.estop {
            return;
        }
        let q = self.joints;
        let candidate = if let Some(p) = &mut self.path {
            p.t = (p.t + TICK_S).min(p.duration);
            let s = p.t / p.duration;
            let k = 10.0 * s.powi(3) - 15.0 * s.powi(4) + 6.0 * s.powi(5);
            let next = JointTarget(std::array::from_fn(|i| {
                p.from.0[i] + (p.to.0[i] - p.from.0[i]) * k
            }));
            if p.t >= p.duration {
                self.message = Some(format!("reached {}", p.name));
                self.path = None;
            }
            next
        } else if jog.joint != 0.0 {
            let mut next = q;
            next.0[self.selected] +=
                jog.joint.clamp(-1.0, 1.0) * self.joint_speed_deg_s.to_radians() * TICK_S;
            next
        } else if jog.cart != [0.0; 3] || jog.yaw != 0.0 {
            match self.cartesian(q, jog, robot) {
                Some(next) => next,
                None => {
                    self.message = Some("no IK solution for that Cartesian step".into());
                    return;
                }
            }
        } else {
            return;
        };
        // Never command past a limit.
        let clamped = robot.clamp(&candidate);
        self.at_limit = (0..DOF).find(|&i| {
            let l = robot.limits()[i];
            (clamped.0[i] - l.lower).abs() < 1e-9 || (clamped.0[i] - l.upper).abs() < 1e-9
        });
        if clamped != candidate {
            let i = (0..DOF)
                .find(|&i| clamped.0[i] != candidate.0[i])
                .unwrap_or(0);
            self.message = Some(format!(
                "joint {} at its limit ({:.1}°)",
                i + 1,
                clamped.0[i].to_degrees()
            ));
        }
        if clamped.max_abs_diff(&q) < 1e-12 {
            return;
        }
        if let Some(hit) = robot.first_collision(&robot.fk(&clamped, self.opening), world, grasped)
        {
            self.refusals += 1;
            self.path = None;
            self.message = Some(format!("refused: {hit}"));
            return;
        }
        self.joints = clamped;
        self.moving = true;
    }

    /// One Cartesian tick through core's IK, seeded at the current joints.
    fn cartesian(&self, q: JointTarget, jog: Jog, robot: &Robot) -> Option<JointTarget> {
        let tcp = robot.tcp(&q);
        let v = self.cart_speed_mm_s * 1e-3 * TICK_S;
        let mut target = tcp;
        target.translation.vector += k::nalgebra::Vector3::new(
            jog.cart[0].clamp(-1.0, 1.0) * v,
            jog.cart[1].clamp(-1.0, 1.0) * v,
            jog.cart[2].clamp(-1.0, 1.0) * v,
        );
        let yaw = jog.yaw.clamp(-1.0, 1.0) * self.yaw_speed_deg_s.to_radians() * TICK_S;
        let rot =
            k::nalgebra::UnitQuaternion::from_axis_angle(&k::nalgebra::Vector3::z_axis(), yaw);
        target.rotation = rot * target.rotation;
        let opts = IkOptions {
            restarts: 0,
            max_iterations: 30,
            ..IkOptions::default()
        };
        let sol = robot.ik(&target, &q, &opts).ok()?;
        // A step that flips the arm is not a jog.
        (sol.joints.max_abs_diff(&q) < PI / 8.0).then_some(sol.joints)
    }

    /// The gripper: open or closed.
    pub fn set_gripper(&mut self, closed: bool) {
        if self.estop {
            self.message = Some("E-STOP is engaged: reset it first".into());
            return;
        }
        self.opening = if closed { GRIPPER_CLOSED } else { GRIPPER_OPEN };
    }

    pub fn gripper_closed(&self) -> bool {
        self.opening < 0.5 * GRIPPER_OPEN
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rgmp::scene::{Scene, SceneConfig};

    fn setup() -> (Robot, CollisionWorld) {
        let robot = Robot::default_arm().unwrap();
        let scene = Scene::generate(&SceneConfig::new(3, &["fanta"]), &robot).unwrap();
        (robot, scene.collision_world())
    }

    #[test]
    fn ticks_run_at_100_hz_and_long_frames_are_capped() {
        let (robot, world) = setup();
        let mut t = Teleop::new(&robot);
        let s = t.advance(0.05, Jog::default(), &robot, &world, None);
        assert_eq!(s.len(), 5);
        let s = t.advance(1.0, Jog::default(), &robot, &world, None);
        assert_eq!(s.len(), 10);
        assert!((t.dropped_s - 0.9).abs() < 1e-9);
    }

    #[test]
    fn a_minimum_jerk_move_reaches_its_target_and_estop_freezes_it() {
        let (robot, world) = setup();
        let mut t = Teleop::new(&robot);
        let mut to = robot.home();
        to.0[0] += 0.3;
        t.go_to(&robot, "test", &to);
        t.advance(0.05, Jog::default(), &robot, &world, None);
        let mid = t.joints;
        assert!(mid.0[0] > robot.home().0[0]);
        t.stop();
        for _ in 0..10 {
            t.advance(0.05, Jog::default(), &robot, &world, None);
        }
        assert_eq!(t.joints, mid);
        t.reset();
        t.go_to(&robot, "test", &to);
        for _ in 0..100 {
            t.advance(0.05, Jog::default(), &robot, &world, None);
        }
        assert!(t.joints.max_abs_diff(&to) < 1e-9, "{:?}", t.joints);
        assert!(t.path.is_none());
    }
}
