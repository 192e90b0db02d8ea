//! The space a skill's networks regress in: joint angles (the paper), or the grasp's tool pose
//! (the default), which inverse kinematics turns back into the joint target.
//!
//! A joint target is a strongly non-linear function of where the object is: the base turns
//! with its bearing, the shoulder and elbow trade off with its distance. From ~40
//! demonstrations no regressor fits that well: the `label_ceiling` example fits cubics from the
//! grasp point's *true* position to the expert's joints and lifts 4–12 of 20 objects per class
//! with them, against 15–20 of 20 when the same cubic predicts the tool pose and IK solves for
//! the joints. A [`ToolPose`] is the TCP position (metres, world frame) and the tool's rotation
//! in the *bearing frame* (the world turned by the TCP's bearing `atan2(y, x)` about z) as a
//! rotation vector relative to the skill's reference orientation, fitted on its
//! demonstrations. In that frame a side grasp's approach is nearly the same wherever the object
//! stands, so the rotation part is small and smooth. The fingers are mirror images, so a tool
//! turned by π about its axis is the same grasp: the label takes the one nearer the reference,
//! and the decoding picks the wrist roll nearer the demonstrations'. A side grasp's label is
//! measured in the frame GSS saw in its image ([`LabelFrame`]): the rotation in the bearing
//! frame turned by the approach turn and pitched down by the approach pitch (45° for a grasp
//! point too low for a level gripper), and the position as the offset from GSS's grasp anchor
//! (the target's near face at mid-height), which is nearly one offset for every shape.
//!
//! ```
//! use rgmp::robot::Robot;
//! use rgmp::tool_space::TargetSpace;
//! use rgmp::JointTarget;
//! let robot = Robot::default_arm().unwrap();
//! let demos = [
//!     JointTarget([0.3, 0.5, 1.0, 0.0, 0.8, 0.1]),
//!     JointTarget([-0.2, 0.6, 0.9, 0.0, 0.9, -0.1]),
//! ];
//! let space = TargetSpace::fit_tool(&robot, &demos);
//! let label = space.label(&robot, &demos[0]).unwrap();
//! let back = space.joints(&robot, &label).unwrap();
//! let (a, b) = (robot.tcp(&demos[0]), robot.tcp(&back));
//! assert!((a.translation.vector - b.translation.vector).norm() < 2e-3);
//! ```

use crate::expert::wrap;
use crate::robot::{IkError, IkOptions, Robot};
use crate::types::{JointTarget, DOF};
use k::nalgebra::{Isometry3, Translation3, UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use std::f64::consts::PI;

/// What a skill's network regresses (recorded in `skill.json`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum TargetSpace {
    /// The six joint angles, radians (the paper's output).
    Joints,
    /// An overhead grasp (every demonstration's tool points straight down): the TCP position
    /// and the *doubled* angle of the closing axis in the bearing frame, `[x, y, z, cos 2φ,
    /// sin 2φ, 0]`. The closing axis is a line, not a direction (the fingers are mirror
    /// images), so φ and φ + π are one grasp; any single angle for it jumps by π somewhere (a
    /// can lying across the line of sight), and a regressor smooths across the jump. The
    /// doubled angle has no jump.
    Overhead {
        /// As in [`TargetSpace::Tool`].
        wrist_roll: f64,
        /// The position is measured from the top of the target as GSS measured it
        /// ([`LabelFrame::top`]: its footprint centre at its height), in the bearing frame of
        /// that point, `[along, across, up]`, metres; the closing axis's angle is measured in
        /// the same frame. Where the target stands is then GSS's, and how the tool sits on it
        /// is the network's. `false` (skills written before): the world position.
        #[serde(default)]
        anchored: bool,
        /// With `anchored`: the closing axis's angle is measured from GSS's footprint axis
        /// ([`LabelFrame::axis`]) instead of the bearing, chosen when the demonstrations'
        /// closing axes line up with it better (a lying can: the fingers close across its
        /// body). `false` (skills written before): from the bearing.
        #[serde(default)]
        axis_framed: bool,
    },
    /// The tool pose ([`ToolPose`]): IK gives the joints.
    Tool {
        /// The reference tool orientation in the bearing frame, a unit quaternion `[w, i, j, k]`.
        reference: [f64; 4],
        /// The demonstrations' mean wrist roll, radians: of the two wrist rolls a symmetric
        /// gripper can grasp with, decoding picks the nearer.
        wrist_roll: f64,
        /// The rotation is relative to the *approach frame*: the bearing frame turned about z
        /// by the approach turn GSS found free of the other objects
        /// ([`crate::gss::Cues::approach_turn_deg`]), passed to [`TargetSpace::label_at`] and
        /// [`TargetSpace::joints_at`]. The scripted expert turns its whole grasp about the
        /// vertical through the grasp point when a neighbour blocks the straight way in; in
        /// this frame a turn GSS sees is no longer something the readout must learn from the
        /// few turned demonstrations (a skill with none had a weight of 0 on the turn and
        /// went straight into the neighbour). `false` (skills written before): the bearing
        /// frame, the turn ignored.
        #[serde(default)]
        turned: bool,
        /// The position is measured from GSS's grasp anchor ([`crate::gss::Cues::grasp_anchor_world`],
        /// in [`LabelFrame::anchor`]) in the approach frame: `[along, across, up]`, metres, the
        /// approach frame here turned by the anchor's bearing. A side grasp is then nearly a
        /// constant: a fixed depth past the near face at mid-height, on a can, a bottle or a
        /// hand's fingers alike. In the world frame the readout must learn from the shapes it
        /// saw where each one's grasp point lies, and a skill trained on Fanta alone grasps a
        /// spray bottle or a hand where a can's centre would be (the paper's Table 2: 0 of 40).
        /// `false` (skills written before, or demonstrations without depth): the world position.
        #[serde(default)]
        anchored: bool,
        /// The rotation is relative to the approach frame pitched down about its closing axis
        /// by GSS's approach pitch ([`crate::gss::Cues::approach_pitch_deg`], in
        /// [`LabelFrame::pitch`]): level for a grasp point high enough for a level gripper,
        /// 45° down for a low one (a hand's fingers). A skill trained on cans alone, all
        /// level, then grasps a hand 45° down as the expert does rather than level with its
        /// wrist on the table. Set with `anchored` (the pitch is read from the anchor's
        /// height). `false` (skills written before): not pitched.
        #[serde(default)]
        pitched: bool,
    },
}

/// What GSS measured in an image that a tool label is relative to ([`TargetSpace::Tool`]'s
/// `turned` and `anchored`).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct LabelFrame {
    /// The approach turn GSS found free of the other objects, radians.
    pub turn: f64,
    /// GSS's grasp anchor, world frame (m).
    pub anchor: Option<[f64; 3]>,
    /// GSS's approach pitch, radians down from level.
    pub pitch: f64,
    /// The top of the target as GSS measured it: its footprint centre at its height, world
    /// frame (m); what an anchored overhead label is measured from.
    pub top: Option<[f64; 3]>,
    /// The world angle of the target's footprint axis as GSS measured it (radians, a line),
    /// when its footprint is elongated; what an `axis_framed` overhead label's closing axis
    /// is measured from.
    pub axis: Option<f64>,
}

impl Default for TargetSpace {
    /// Joint angles: what skill libraries written before the tool space was added regress.
    fn default() -> Self {
        TargetSpace::Joints
    }
}

/// A grasp's tool pose: TCP position `[x, y, z]` (m; in an `anchored` space its offset from
/// GSS's grasp anchor in the approach frame) and the rotation vector (rad) of the tool in the
/// bearing (or approach) frame relative to the skill's reference.
pub type ToolPose = [f64; DOF];

/// Why a predicted label has no joint target.
#[derive(Debug, Clone, thiserror::Error)]
pub enum ToolSpaceError {
    #[error("the predicted tool pose is not finite: {0:?}")]
    NonFinite(ToolPose),
    #[error("inverse kinematics of the predicted tool pose: {0}")]
    Ik(IkError),
    #[error(
        "the skill's tool labels are measured from GSS's grasp anchor (side grasps: it needs \
         depth and the target's side points at mid-height) or its top of the target (overhead \
         grasps: its footprint and height, and the footprint's axis when the closing axis is \
         measured from it), and GSS measured none for this image"
    )]
    NoAnchor,
}

fn turn_z(angle: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), angle)
}

/// The approach turn a tool space applies: `turn` when its labels are `turned`, else none.
fn applied(turned: bool, turn: f64) -> f64 {
    if turned {
        turn
    } else {
        0.0
    }
}

fn bearing(p: &Vector3<f64>) -> f64 {
    p.y.atan2(p.x)
}

/// What an overhead label at world position `p` is measured from: GSS's top of the target
/// and its bearing when `anchored`, else the world origin and the bearing of `p`.
fn overhead_origin(
    p: &Vector3<f64>,
    frame: &LabelFrame,
    anchored: bool,
) -> Result<(Vector3<f64>, f64), ToolSpaceError> {
    if !anchored {
        return Ok((Vector3::zeros(), bearing(p)));
    }
    let top = Vector3::from(frame.top.ok_or(ToolSpaceError::NoAnchor)?);
    Ok((top, bearing(&top)))
}

/// The angle an overhead label's closing axis is measured from: GSS's footprint axis when
/// `axis_framed`, else the bearing `b`.
fn closing_reference(b: f64, frame: &LabelFrame, axis_framed: bool) -> Result<f64, ToolSpaceError> {
    if axis_framed {
        frame.axis.ok_or(ToolSpaceError::NoAnchor)
    } else {
        Ok(b)
    }
}

/// The yaw of a tool label's frame: the bearing of the anchor (anchored) or of the TCP at `p`,
/// plus the approach turn when the space is `turned`.
fn approach_yaw(p: &Vector3<f64>, frame: &LabelFrame, turned: bool, anchored: bool) -> f64 {
    let b = match (anchored, frame.anchor) {
        (true, Some(a)) => a[1].atan2(a[0]),
        _ => bearing(p),
    };
    b + applied(turned, frame.turn)
}

/// The rotation of a tool label's approach frame: turned to [`approach_yaw`], then pitched
/// down about its closing axis (y) by the frame's pitch when the space is `pitched`.
fn approach_frame(yaw: f64, frame: &LabelFrame, pitched: bool) -> UnitQuaternion<f64> {
    let pitch = if pitched { frame.pitch } else { 0.0 };
    turn_z(yaw) * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), pitch)
}

/// The tool rotation in the bearing frame relative to `reference`, of the two mirror-image
/// grasps the one nearer it.
fn relative(reference: &UnitQuaternion<f64>, local: &UnitQuaternion<f64>) -> Vector3<f64> {
    let flipped = local * turn_z(PI);
    let a = (reference.inverse() * local).scaled_axis();
    let b = (reference.inverse() * flipped).scaled_axis();
    if b.norm() < a.norm() {
        b
    } else {
        a
    }
}

impl TargetSpace {
    /// The tool space of a skill's demonstrations: [`TargetSpace::Overhead`] when every one
    /// points the tool within 5° of straight down, else [`TargetSpace::Tool`] with the
    /// reference orientation their mean in the bearing frame (two rounds of averaging rotation
    /// vectors about the first).
    pub fn fit_tool(robot: &Robot, demos: &[JointTarget]) -> TargetSpace {
        Self::fit(robot, demos, None, false)
    }

    /// [`TargetSpace::fit_tool`] in the approach frame ([`TargetSpace::Tool`]'s `turned`), and
    /// measured from GSS's grasp anchor when `anchored` (`anchored`): `frames[i]` is what GSS
    /// measured in demonstration `i`'s image.
    ///
    /// ```
    /// use rgmp::robot::Robot;
    /// use rgmp::tool_space::{LabelFrame, TargetSpace};
    /// use rgmp::JointTarget;
    /// let robot = Robot::default_arm().unwrap();
    /// let q = JointTarget([0.3, 0.5, 1.0, 0.0, 0.8, 0.1]);
    /// let p = robot.tcp(&q).translation.vector;
    /// // GSS's anchor 3 cm nearer the robot base than the tool, on its bearing.
    /// let a = p - p.xy().normalize().push(0.0) * 0.03;
    /// let frame = LabelFrame { turn: 0.2, anchor: Some([a.x, a.y, a.z]), pitch: 0.0, top: None, axis: None };
    /// let space = TargetSpace::fit_tool_framed(&robot, &[q], &[frame], true).unwrap();
    /// // Labelled in the frame and decoded in it: the same tool pose.
    /// let label = space.label_at(&robot, &q, &frame).unwrap();
    /// let back = space.joints_at(&robot, &label, &frame).unwrap();
    /// let (a, b) = (robot.tcp(&q), robot.tcp(&back));
    /// assert!((a.translation.vector - b.translation.vector).norm() < 2e-3);
    /// // 3 cm past the anchor, measured along the approach turned by 0.2 rad.
    /// assert!((label[0] - 0.03 * 0.2f64.cos()).abs() < 1e-9);
    /// assert!((label[1] + 0.03 * 0.2f64.sin()).abs() < 1e-9 && label[2].abs() < 1e-9);
    /// ```
    ///
    /// # Errors
    /// [`ToolSpaceError::NoAnchor`] when `anchored` and a frame has no anchor.
    ///
    /// # Panics
    /// When `frames` and `demos` differ in length.
    pub fn fit_tool_framed(
        robot: &Robot,
        demos: &[JointTarget],
        frames: &[LabelFrame],
        anchored: bool,
    ) -> Result<TargetSpace, ToolSpaceError> {
        assert_eq!(
            frames.len(),
            demos.len(),
            "one label frame per demonstration"
        );
        let space = Self::fit(robot, demos, Some(frames), anchored);
        if matches!(space, TargetSpace::Tool { anchored: true, .. })
            && frames.iter().any(|f| f.anchor.is_none())
        {
            return Err(ToolSpaceError::NoAnchor);
        }
        Ok(space)
    }

    fn fit(
        robot: &Robot,
        demos: &[JointTarget],
        frames: Option<&[LabelFrame]>,
        anchored: bool,
    ) -> TargetSpace {
        let frame = |i: usize| frames.map_or(LabelFrame::default(), |f| f[i]);
        let (s, c) = demos.iter().fold((0.0, 0.0), |(s, c), q| {
            (s + q.0[DOF - 1].sin(), c + q.0[DOF - 1].cos())
        });
        let wrist_roll = f64::atan2(s, c);
        let down = demos.iter().all(|q| {
            let z = robot.tcp(q).rotation * Vector3::z();
            -z.z > 5f64.to_radians().cos()
        });
        if down && !demos.is_empty() {
            // Anchored when every demonstration's image gave a top to measure from; measured
            // from the footprint's axis when every one gave an axis and the closing axes
            // agree better relative to it than to the bearing (the mean length of their
            // doubled-angle unit vectors).
            let anchored = anchored && (0..demos.len()).all(|i| frame(i).top.is_some());
            let agreement = |reference: &dyn Fn(usize, &Vector3<f64>) -> Option<f64>| {
                let (mut c, mut s) = (0.0, 0.0);
                for (i, q) in demos.iter().enumerate() {
                    let t = robot.tcp(q);
                    let y = t.rotation * Vector3::y();
                    let r = reference(i, &t.translation.vector)?;
                    let phi = y.y.atan2(y.x) - r;
                    (c, s) = (c + (2.0 * phi).cos(), s + (2.0 * phi).sin());
                }
                Some(c.hypot(s) / demos.len() as f64)
            };
            let to_axis = agreement(&|i, _| frame(i).axis);
            let to_bearing =
                agreement(&|i, p| Some(frame(i).top.map_or(bearing(p), |a| a[1].atan2(a[0]))));
            let axis_framed =
                anchored && matches!((to_axis, to_bearing), (Some(a), Some(b)) if a > b);
            return TargetSpace::Overhead {
                wrist_roll,
                anchored,
                axis_framed,
            };
        }
        let locals: Vec<UnitQuaternion<f64>> = demos
            .iter()
            .enumerate()
            .map(|(i, q)| {
                let t = robot.tcp(q);
                let yaw =
                    approach_yaw(&t.translation.vector, &frame(i), frames.is_some(), anchored);
                approach_frame(yaw, &frame(i), anchored).inverse() * t.rotation
            })
            .collect();
        let mut reference = locals
            .first()
            .copied()
            .unwrap_or_else(UnitQuaternion::identity);
        for _ in 0..2 {
            let mean = locals
                .iter()
                .map(|l| relative(&reference, l))
                .fold(Vector3::zeros(), |a, r| a + r)
                / locals.len().max(1) as f64;
            reference *= UnitQuaternion::from_scaled_axis(mean);
        }
        let q = reference.quaternion();
        TargetSpace::Tool {
            reference: [q.w, q.i, q.j, q.k],
            wrist_roll,
            turned: frames.is_some(),
            anchored,
            pitched: anchored,
        }
    }

    /// What the network regresses, for tables and panels.
    ///
    /// ```
    /// assert_eq!(rgmp::tool_space::TargetSpace::Joints.describe(), "the joint angles");
    /// ```
    pub fn describe(&self) -> &'static str {
        match self {
            TargetSpace::Joints => "the joint angles",
            TargetSpace::Overhead {
                anchored: false, ..
            } => "the tool position and doubled closing-axis angle (IK gives the joints)",
            TargetSpace::Overhead {
                anchored: true,
                axis_framed: false,
                ..
            } => {
                "the tool position and doubled closing-axis angle from GSS's top of the target, \
                 in its bearing frame (IK gives the joints)"
            }
            TargetSpace::Overhead {
                anchored: true,
                axis_framed: true,
                ..
            } => {
                "the tool position from GSS's top of the target and the closing axis from its \
                 footprint axis (IK gives the joints)"
            }
            TargetSpace::Tool { turned: false, .. } => "the tool pose (IK gives the joints)",
            TargetSpace::Tool {
                turned: true,
                anchored: false,
                ..
            } => "the tool pose, turned by GSS's approach turn (IK gives the joints)",
            TargetSpace::Tool {
                anchored: true,
                pitched: false,
                ..
            } => {
                "the tool pose from GSS's grasp anchor, in the approach frame (IK gives the joints)"
            }
            TargetSpace::Tool {
                anchored: true,
                pitched: true,
                ..
            } => {
                "the tool pose from GSS's grasp anchor, in the approach frame GSS turned and \
                 pitched (IK gives the joints)"
            }
        }
    }

    fn reference(reference: &[f64; 4]) -> UnitQuaternion<f64> {
        UnitQuaternion::from_quaternion(k::nalgebra::Quaternion::new(
            reference[0],
            reference[1],
            reference[2],
            reference[3],
        ))
    }

    /// The label a network is trained to regress for the joint target `q`
    /// ([`TargetSpace::label_at`] with no turn and no anchor).
    pub fn label(&self, robot: &Robot, q: &JointTarget) -> Result<[f64; DOF], ToolSpaceError> {
        self.label_at(robot, q, &LabelFrame::default())
    }

    /// The label of `q` for an image in which GSS measured `frame` (its turn used only by a
    /// `turned` tool space, its anchor only, and then needed, by an `anchored` one).
    pub fn label_at(
        &self,
        robot: &Robot,
        q: &JointTarget,
        frame: &LabelFrame,
    ) -> Result<[f64; DOF], ToolSpaceError> {
        Ok(match self {
            TargetSpace::Joints => q.0,
            TargetSpace::Overhead {
                anchored,
                axis_framed,
                ..
            } => {
                let t = robot.tcp(q);
                let p = t.translation.vector;
                let (origin, b) = overhead_origin(&p, frame, *anchored)?;
                let r = closing_reference(b, frame, *axis_framed)?;
                let y = turn_z(-r) * (t.rotation * Vector3::y());
                let phi = y.y.atan2(y.x);
                let p = if *anchored {
                    turn_z(-b) * (p - origin)
                } else {
                    p
                };
                [p.x, p.y, p.z, (2.0 * phi).cos(), (2.0 * phi).sin(), 0.0]
            }
            TargetSpace::Tool {
                reference,
                turned,
                anchored,
                pitched,
                ..
            } => {
                let t = robot.tcp(q);
                let p = t.translation.vector;
                let yaw = approach_yaw(&p, frame, *turned, *anchored);
                let local = approach_frame(yaw, frame, *pitched).inverse() * t.rotation;
                let r = relative(&Self::reference(reference), &local);
                let p = match (anchored, frame.anchor) {
                    (false, _) => p,
                    (true, Some(a)) => turn_z(-yaw) * (p - Vector3::from(a)),
                    (true, None) => return Err(ToolSpaceError::NoAnchor),
                };
                [p.x, p.y, p.z, r.x, r.y, r.z]
            }
        })
    }

    /// The tool frame a label stands for (`None` for joint labels, and for an anchored label
    /// without its anchor).
    pub fn tool_frame(&self, label: &[f64; DOF]) -> Option<Isometry3<f64>> {
        self.tool_frame_at(label, &LabelFrame::default())
    }

    /// The tool frame a label stands for, predicted for an image in which GSS measured
    /// `frame` (see [`TargetSpace::label_at`]).
    pub fn tool_frame_at(&self, label: &[f64; DOF], frame: &LabelFrame) -> Option<Isometry3<f64>> {
        match self {
            TargetSpace::Joints => None,
            TargetSpace::Overhead {
                anchored,
                axis_framed,
                ..
            } => {
                let l = Vector3::new(label[0], label[1], label[2]);
                let (p, b) = if *anchored {
                    let (origin, b) = overhead_origin(&l, frame, true).ok()?;
                    (origin + turn_z(b) * l, b)
                } else {
                    (l, bearing(&l))
                };
                let r = closing_reference(b, frame, *axis_framed).ok()?;
                let phi = label[4].atan2(label[3]) / 2.0;
                let y = turn_z(r) * Vector3::new(phi.cos(), phi.sin(), 0.0);
                Some(crate::expert::frame(p.into(), -Vector3::z(), y))
            }
            TargetSpace::Tool {
                reference,
                turned,
                anchored,
                pitched,
                ..
            } => {
                let l = Vector3::new(label[0], label[1], label[2]);
                let yaw = approach_yaw(&l, frame, *turned, *anchored);
                let p = match (anchored, frame.anchor) {
                    (false, _) => l,
                    (true, Some(a)) => Vector3::from(a) + turn_z(yaw) * l,
                    (true, None) => return None,
                };
                let rot = approach_frame(yaw, frame, *pitched)
                    * Self::reference(reference)
                    * UnitQuaternion::from_scaled_axis(Vector3::new(label[3], label[4], label[5]));
                Some(Isometry3::from_parts(Translation3::from(p), rot))
            }
        }
    }

    /// The joint target of a predicted label. A tool pose is solved by IK from the analytic
    /// seed, with the wrist roll nearer the demonstrations'; a pose beyond the arm's reach is
    /// pulled back onto it, and one IK cannot reach within the joint limits gives IK's nearest
    /// configuration: the arm goes as near as it can and execution decides.
    pub fn joints(&self, robot: &Robot, label: &[f64; DOF]) -> Result<JointTarget, ToolSpaceError> {
        self.joints_at(robot, label, &LabelFrame::default())
    }

    /// [`TargetSpace::joints`] of a label predicted for an image in which GSS measured `frame`
    /// (see [`TargetSpace::label_at`]).
    pub fn joints_at(
        &self,
        robot: &Robot,
        label: &[f64; DOF],
        frame: &LabelFrame,
    ) -> Result<JointTarget, ToolSpaceError> {
        if !label.iter().all(|v| v.is_finite()) {
            return Err(ToolSpaceError::NonFinite(*label));
        }
        if matches!(self, TargetSpace::Tool { anchored: true, .. }) && frame.anchor.is_none()
            || matches!(self, TargetSpace::Overhead { anchored: true, .. }) && frame.top.is_none()
            || matches!(
                self,
                TargetSpace::Overhead {
                    axis_framed: true,
                    ..
                }
            ) && frame.axis.is_none()
        {
            return Err(ToolSpaceError::NoAnchor);
        }
        let (
            TargetSpace::Tool { wrist_roll, .. } | TargetSpace::Overhead { wrist_roll, .. },
            Some(mut tcp),
        ) = (self, self.tool_frame_at(label, frame))
        else {
            return Ok(JointTarget(*label));
        };
        let shoulder = robot.shoulder();
        let from_shoulder = tcp.translation.vector - shoulder;
        let reach = robot.max_reach() * 0.995;
        if from_shoulder.norm() > reach {
            tcp.translation.vector = shoulder + from_shoulder.normalize() * reach;
        }
        let flipped = Isometry3::from_parts(tcp.translation, tcp.rotation * turn_z(PI));
        let (sa, sb) = (
            crate::expert::seed_for(robot, &tcp),
            crate::expert::seed_for(robot, &flipped),
        );
        let off = |q: &JointTarget| wrap(q.0[DOF - 1] - wrist_roll).abs();
        let (tcp, seed) = if off(&sb) < off(&sa) {
            (flipped, sb)
        } else {
            (tcp, sa)
        };
        let opts = IkOptions {
            restarts: 4,
            ..IkOptions::default()
        };
        match robot.ik(&tcp, &seed, &opts) {
            Ok(s) => Ok(s.joints),
            Err(IkError::NotConverged { best, .. }) => Ok(best),
            Err(e) => Err(ToolSpaceError::Ik(e)),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::scene::{Scene, SceneConfig};
    use crate::{expert, Skill};

    /// `label`, decoded in `frame`, is `q`'s tool position again (to 2 mm).
    fn assert_decodes_to(
        robot: &Robot,
        space: &TargetSpace,
        q: &JointTarget,
        label: &[f64; DOF],
        frame: &LabelFrame,
    ) {
        let back = space.joints_at(robot, label, frame).unwrap();
        let d = robot.tcp(&back).translation.vector - robot.tcp(q).translation.vector;
        assert!(d.norm() < 2e-3, "{} m", d.norm());
    }

    /// Without what an anchored space measures from, `q` has no label and `label` no joints.
    fn assert_needs_its_anchor(
        robot: &Robot,
        space: &TargetSpace,
        q: &JointTarget,
        label: &[f64; DOF],
    ) {
        let bare = LabelFrame::default();
        assert!(matches!(
            space.label_at(robot, q, &bare),
            Err(ToolSpaceError::NoAnchor)
        ));
        assert!(matches!(
            space.joints_at(robot, label, &bare),
            Err(ToolSpaceError::NoAnchor)
        ));
    }

    /// The expert's targets of every skill, labelled and decoded again, put the tool where
    /// they did: the label loses nothing IK cannot give back.
    #[test]
    fn labels_of_expert_targets_decode_to_the_same_grasp() {
        let robot = Robot::default_arm().unwrap();
        for (skill, object) in [
            (Skill::SideGrasp, "fanta"),
            (Skill::SideGrasp, "hand"),
            (Skill::LiftUp, "squashed_coke"),
            (Skill::TopPinch, "tissue"),
        ] {
            let targets: Vec<JointTarget> = (0..12u64)
                .filter_map(|s| {
                    let scene =
                        Scene::generate(&SceneConfig::new(4_400 + s, &[object]), &robot).ok()?;
                    expert::plan(&scene, &robot, 0, skill)
                        .ok()
                        .map(|p| p.joints)
                })
                .collect();
            assert!(targets.len() >= 10, "{object}: {} plans", targets.len());
            let space = TargetSpace::fit_tool(&robot, &targets);
            for q in &targets {
                let label = space.label(&robot, q).unwrap();
                match (skill, space) {
                    // Overhead grasps: the doubled angle is a unit vector.
                    (Skill::LiftUp | Skill::TopPinch, TargetSpace::Overhead { .. }) => {
                        let n = (label[3].powi(2) + label[4].powi(2)).sqrt();
                        assert!((n - 1.0).abs() < 1e-9 && label[5] == 0.0, "{label:?}");
                    }
                    // In the bearing frame a side grasp's rotation stays small (under 60°).
                    (Skill::SideGrasp, TargetSpace::Tool { .. }) => {
                        let r = Vector3::new(label[3], label[4], label[5]).norm();
                        assert!(
                            r < 60f64.to_radians(),
                            "{object}: rotation {r} in {label:?}"
                        );
                    }
                    other => panic!("{object}: {other:?}"),
                }
                let back = space.joints(&robot, &label).unwrap();
                let (a, b) = (robot.tcp(q), robot.tcp(&back));
                let dp = (a.translation.vector - b.translation.vector).norm();
                // The same grasp, or its mirror image (turned by π about the tool axis).
                let angle = (a.rotation.inverse() * b.rotation).angle();
                let mirrored = (a.rotation.inverse() * b.rotation * turn_z(PI)).angle();
                assert!(dp < 2e-3, "{object}: {dp} m");
                assert!(
                    angle.min(mirrored) < 1f64.to_radians(),
                    "{object}: {angle} rad"
                );
            }
        }
    }

    /// A side grasp turned about the vertical through its grasp point (as the expert turns
    /// around a neighbour) has, in the approach frame of that turn, the rotation label of the
    /// straight grasp; decoded with the turn it is the turned grasp again.
    #[test]
    fn a_turned_grasp_in_its_approach_frame_is_the_straight_grasp() {
        let robot = Robot::default_arm().unwrap();
        let scene = Scene::generate(&SceneConfig::new(4_400, &["fanta"]), &robot).unwrap();
        let straight = expert::plan(&scene, &robot, 0, Skill::SideGrasp)
            .unwrap()
            .joints;
        let at = |turn: f64| LabelFrame {
            turn,
            anchor: None,
            pitch: 0.0,
            top: None,
            axis: None,
        };
        let space = TargetSpace::fit_tool_framed(&robot, &[straight], &[at(0.0)], false).unwrap();
        let tcp = robot.tcp(&straight);
        for turn in [-20f64.to_radians(), 15f64.to_radians()] {
            let turned_tcp = Isometry3::from_parts(tcp.translation, turn_z(turn) * tcp.rotation);
            let seed = expert::seed_for(&robot, &turned_tcp);
            let turned = robot
                .ik(&turned_tcp, &seed, &IkOptions::default())
                .unwrap()
                .joints;
            let (a, b) = (
                space.label_at(&robot, &straight, &at(0.0)).unwrap(),
                space.label_at(&robot, &turned, &at(turn)).unwrap(),
            );
            for k in 3..DOF {
                assert!((a[k] - b[k]).abs() < 1e-3, "turn {turn}: {a:?} vs {b:?}");
            }
            // Without the turn the label differs by it.
            let plain = space.label_at(&robot, &turned, &at(0.0)).unwrap();
            let d = Vector3::new(plain[3] - a[3], plain[4] - a[4], plain[5] - a[5]).norm();
            assert!((d - turn.abs()).abs() < 0.05, "turn {turn}: {d}");
            let back = space.joints_at(&robot, &b, &at(turn)).unwrap();
            let angle = (robot.tcp(&back).rotation.inverse() * turned_tcp.rotation).angle();
            let mirrored =
                (robot.tcp(&back).rotation.inverse() * turned_tcp.rotation * turn_z(PI)).angle();
            assert!(
                angle.min(mirrored) < 1f64.to_radians(),
                "turn {turn}: {angle}"
            );
        }
        // A space fitted without turns ignores them.
        let plain = TargetSpace::fit_tool(&robot, &[straight]);
        assert_eq!(
            plain.label_at(&robot, &straight, &at(0.3)).unwrap(),
            plain.label(&robot, &straight).unwrap()
        );
    }

    /// A lying can's closing axis measured from its footprint's axis: the demonstrations line
    /// up with it (the fingers close across the body), so the space picks it, and every label's
    /// doubled angle is then the same; decoded, the same grasp.
    #[test]
    fn a_lying_cans_closing_axis_is_measured_from_its_footprint_axis() {
        let robot = Robot::default_arm().unwrap();
        let (mut demos, mut frames) = (Vec::new(), Vec::new());
        for s in 0..8 {
            let scene =
                Scene::generate(&SceneConfig::new(4_800 + s, &["squashed_coke"]), &robot).unwrap();
            let Ok(plan) = expert::plan(&scene, &robot, 0, Skill::LiftUp) else {
                continue;
            };
            let o = &scene.objects[0];
            let body = o.world_from_object.rotation * Vector3::x();
            let p = o.position();
            demos.push(plan.joints);
            frames.push(LabelFrame {
                top: Some([p.x, p.y, o.top()]),
                axis: Some(body.y.atan2(body.x)),
                ..LabelFrame::default()
            });
        }
        assert!(demos.len() >= 5);
        let space = TargetSpace::fit_tool_framed(&robot, &demos, &frames, true).unwrap();
        assert!(
            matches!(
                space,
                TargetSpace::Overhead {
                    anchored: true,
                    axis_framed: true,
                    ..
                }
            ),
            "{space:?}"
        );
        for (q, f) in demos.iter().zip(&frames) {
            let label = space.label_at(&robot, q, f).unwrap();
            // Across the body: 90° from the axis, a doubled angle of 180°.
            assert!((label[3] + 1.0).abs() < 1e-3, "{label:?}");
            assert_decodes_to(&robot, &space, q, &label, f);
        }
        let no_axis = LabelFrame {
            axis: None,
            ..frames[0]
        };
        assert!(matches!(
            space.joints_at(&robot, &[0.0, 0.0, 0.0, -1.0, 0.0, 0.0], &no_axis),
            Err(ToolSpaceError::NoAnchor)
        ));
    }

    /// An overhead grasp measured from GSS's top of the target: the offset in the top's
    /// bearing frame (the same for the same grasp of a can wherever it lies), the closing
    /// axis in that frame, and back to the same grasp; without a top, an error.
    #[test]
    fn an_anchored_overhead_label_is_measured_from_the_top_in_its_bearing_frame() {
        let robot = Robot::default_arm().unwrap();
        let mut demos = Vec::new();
        let mut frames = Vec::new();
        for s in 0..6 {
            let scene =
                Scene::generate(&SceneConfig::new(4_700 + s, &["squashed_coke"]), &robot).unwrap();
            let Ok(plan) = expert::plan(&scene, &robot, 0, Skill::LiftUp) else {
                continue;
            };
            let p = robot.tcp(&plan.joints).translation.vector;
            // A top 1 cm above the tool and 2 cm farther out along its bearing.
            let b = p.y.atan2(p.x);
            let top = p + Vector3::new(b.cos(), b.sin(), 0.0) * 0.02 + Vector3::z() * 0.01;
            demos.push(plan.joints);
            frames.push(LabelFrame {
                top: Some([top.x, top.y, top.z]),
                ..LabelFrame::default()
            });
        }
        assert!(demos.len() >= 4);
        let space = TargetSpace::fit_tool_framed(&robot, &demos, &frames, true).unwrap();
        assert!(matches!(
            space,
            TargetSpace::Overhead { anchored: true, .. }
        ));
        for (q, f) in demos.iter().zip(&frames) {
            let label = space.label_at(&robot, q, f).unwrap();
            assert!(
                (label[0] + 0.02).abs() < 1e-3 && label[1].abs() < 1e-3,
                "{label:?}"
            );
            assert!((label[2] + 0.01).abs() < 1e-9, "{label:?}");
            assert!((label[3].hypot(label[4]) - 1.0).abs() < 1e-9);
            assert_decodes_to(&robot, &space, q, &label, f);
        }
        assert_needs_its_anchor(&robot, &space, &demos[0], &[0.0; DOF]);
        let bare = LabelFrame::default();
        // Without a top in every image: the world position, as before.
        let unanchored =
            TargetSpace::fit_tool_framed(&robot, &demos, &vec![bare; demos.len()], true);
        assert!(matches!(
            unanchored,
            Ok(TargetSpace::Overhead {
                anchored: false,
                ..
            })
        ));
    }

    /// An anchored label is the tool's offset from the anchor in the approach frame: decoded
    /// in the same frame it is the same grasp, and without an anchor it is an error, not a
    /// world position.
    #[test]
    fn an_anchored_label_is_measured_from_the_anchor_in_the_approach_frame() {
        let robot = Robot::default_arm().unwrap();
        let mut demos = Vec::new();
        let mut frames = Vec::new();
        for s in 0..6u64 {
            let scene = Scene::generate(&SceneConfig::new(4_500 + s, &["fanta"]), &robot).unwrap();
            let q = expert::plan(&scene, &robot, 0, Skill::SideGrasp)
                .unwrap()
                .joints;
            let p = robot.tcp(&q).translation.vector;
            // The near face 33 mm before the tool, turned by a made-up approach turn.
            let turn = 0.05 * s as f64 - 0.1;
            let yaw = p.y.atan2(p.x) + turn;
            let a = p - Vector3::new(yaw.cos(), yaw.sin(), 0.0) * 0.033;
            demos.push(q);
            frames.push(LabelFrame {
                turn,
                anchor: Some([a.x, a.y, a.z]),
                pitch: 0.0,
                top: None,
                axis: None,
            });
        }
        let space = TargetSpace::fit_tool_framed(&robot, &demos, &frames, true).unwrap();
        assert!(matches!(space, TargetSpace::Tool { anchored: true, .. }));
        for (q, f) in demos.iter().zip(&frames) {
            let label = space.label_at(&robot, q, f).unwrap();
            // 33 mm along the approach, none across it or up (to within the difference of
            // the anchor's bearing, which the frame uses, and the tool's, which placed it).
            assert!((label[0] - 0.033).abs() < 1e-4, "{label:?}");
            assert!(label[1].abs() < 1e-3 && label[2].abs() < 1e-9, "{label:?}");
            assert_decodes_to(&robot, &space, q, &label, f);
        }
        assert_needs_its_anchor(&robot, &space, &demos[0], &[0.033, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let bare = LabelFrame::default();
        assert!(matches!(
            TargetSpace::fit_tool_framed(&robot, &demos[..1], &[bare], true),
            Err(ToolSpaceError::NoAnchor)
        ));
    }

    /// A space fitted on level can grasps labels the expert's 45° grasp of a hand's fingers,
    /// in a frame GSS pitched by 45°, with the rotation of a level grasp; decoded in that
    /// frame it is the pitched grasp again. Without the pitch its label is 45° off.
    #[test]
    fn a_pitched_grasp_in_its_pitched_frame_has_the_level_grasps_label() {
        let robot = Robot::default_arm().unwrap();
        // The approach turn is the tool's own heading from the anchor's bearing, as GSS's
        // turn stands for the expert's; the anchor 33 mm before the tool along it.
        let frame_of = |q: &JointTarget, pitch: f64| {
            let t = robot.tcp(q);
            let p = t.translation.vector;
            let z = t.rotation * Vector3::z();
            let yaw = z.y.atan2(z.x);
            let a = p - Vector3::new(yaw.cos(), yaw.sin(), 0.0) * 0.033;
            LabelFrame {
                turn: wrap(yaw - a.y.atan2(a.x)),
                anchor: Some([a.x, a.y, a.z]),
                pitch,
                top: None,
                axis: None,
            }
        };
        let plan = |name: &str, seed: u64| {
            let scene = Scene::generate(&SceneConfig::new(seed, &[name]), &robot).unwrap();
            expert::plan(&scene, &robot, 0, Skill::SideGrasp)
                .unwrap()
                .joints
        };
        let cans: Vec<JointTarget> = (0..6).map(|s| plan("fanta", 4_600 + s)).collect();
        let frames: Vec<LabelFrame> = cans.iter().map(|q| frame_of(q, 0.0)).collect();
        let space = TargetSpace::fit_tool_framed(&robot, &cans, &frames, true).unwrap();
        assert!(matches!(space, TargetSpace::Tool { pitched: true, .. }));
        let mut checked = 0;
        for s in 0..6 {
            let q = plan("hand", 4_700 + s);
            let down = -(robot.tcp(&q).rotation * Vector3::z()).z;
            if (down.asin().to_degrees() - 45.0).abs() > 1.0 {
                continue; // not the expert's 45° grasp
            }
            let f = frame_of(&q, 45f64.to_radians());
            let label = space.label_at(&robot, &q, &f).unwrap();
            let r = Vector3::new(label[3], label[4], label[5]).norm();
            assert!(r < 0.05, "rotation label {r} rad in the pitched frame");
            let level = space.label_at(&robot, &q, &frame_of(&q, 0.0)).unwrap();
            let r0 = Vector3::new(level[3], level[4], level[5]).norm();
            assert!((r0 - 45f64.to_radians()).abs() < 0.05, "{r0} rad unpitched");
            let back = space.joints_at(&robot, &label, &f).unwrap();
            let (a, b) = (robot.tcp(&back), robot.tcp(&q));
            assert!((a.translation.vector - b.translation.vector).norm() < 2e-3);
            assert!(a.rotation.angle_to(&b.rotation) < 0.02);
            checked += 1;
        }
        assert!(checked >= 3, "{checked} hands grasped 45° down");
    }

    #[test]
    fn a_non_finite_label_is_an_error_and_joint_labels_pass_through() {
        let robot = Robot::default_arm().unwrap();
        let q = JointTarget([0.3, 0.5, 1.0, 0.0, 0.8, 0.1]);
        let space = TargetSpace::fit_tool(&robot, &[q]);
        let mut label = space.label(&robot, &q).unwrap();
        label[2] = f64::NAN;
        assert!(matches!(
            space.joints(&robot, &label),
            Err(ToolSpaceError::NonFinite(_))
        ));
        assert_eq!(TargetSpace::Joints.label(&robot, &q).unwrap(), q.0);
        assert_eq!(TargetSpace::Joints.joints(&robot, &q.0).unwrap(), q);
    }
}
