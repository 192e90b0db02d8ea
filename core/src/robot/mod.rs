//! The robot: URDF loading (urdf-rs), the kinematic chain (k), forward kinematics for every
//! link, the geometric Jacobian, joint limits, and the link collision model.
//!
//! A [`Robot`] is one 6-DoF arm: the movable joints on the path from the URDF's root to a tool
//! link (`tcp` by default). Other joints (the gripper fingers, a second arm) are held at fixed
//! positions: the fingers follow the gripper opening, anything else stays at zero.

mod collision;
mod ik;

pub use collision::{Collision, CollisionWorld, Obstacle};
pub use ik::{IkError, IkOptions, IkSolution};

use crate::geometry::{Shape, ShapeKind};
use crate::types::{JointTarget, DOF};
use k::nalgebra::{Isometry3, Matrix6, Vector3};
use std::path::Path;
use std::sync::Mutex;

/// The embedded default robot: a 6-DoF arm with a parallel gripper (robots/arm6.urdf).
pub const ARM6_URDF: &str = include_str!("../../../robots/arm6.urdf");
/// The paper's desktop dual-arm robot: two arms on one torso (robots/dual_arm.urdf).
pub const DUAL_ARM_URDF: &str = include_str!("../../../robots/dual_arm.urdf");

/// Why a robot could not be loaded.
#[derive(Debug, thiserror::Error)]
pub enum RobotError {
    #[error("cannot parse URDF {source_name}: {message}")]
    Parse {
        source_name: String,
        message: String,
    },
    #[error("URDF {source_name}: no link named {link:?} (the tool frame)")]
    MissingLink { source_name: String, link: String },
    #[error(
        "URDF {source_name}: the path from the root to {tool:?} has {found} movable joints ({names}); \
         rgmp needs exactly 6 revolute arm joints"
    )]
    WrongDof {
        source_name: String,
        tool: String,
        found: usize,
        names: String,
    },
    #[error("URDF {source_name}: joint {joint:?} {problem}")]
    BadJoint {
        source_name: String,
        joint: String,
        problem: String,
    },
    #[error(
        "URDF {source_name}: link {link:?} uses a mesh; rgmp's collision model needs primitives"
    )]
    MeshGeometry { source_name: String, link: String },
    #[error("URDF {source_name}: link {link:?} collision geometry {problem}")]
    BadGeometry {
        source_name: String,
        link: String,
        problem: String,
    },
}

/// Largest size of a link's collision primitive, metres: the collision model samples each
/// surface every 8 mm, so a mistyped size (5.07 m for 0.07 m, found by fuzzing) would
/// otherwise cost seconds to load and to check.
pub const MAX_PRIMITIVE_SIZE_M: f64 = 2.0;

/// Surface sample spacing of the links' collision primitives, metres.
const LINK_SPACING_M: f64 = 0.008;

/// Limits of one arm joint.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimit {
    pub lower: f64,
    pub upper: f64,
    /// rad/s
    pub velocity: f64,
}

/// One link's geometry for collision checks and drawing.
#[derive(Debug, Clone)]
pub struct LinkGeometry {
    pub name: String,
    /// Primitives in the link frame.
    pub shapes: Vec<Shape>,
    /// Display colour (linear RGB, 0..1) from the URDF material, grey when absent.
    pub color: [f32; 3],
    /// True for the gripper fingers (allowed to touch the grasped object).
    pub is_finger: bool,
    /// True for links on the arm's serial chain (or carried by it).
    pub moves_with_arm: bool,
    /// Each primitive with its surface samples, in the link frame (collision).
    pub(crate) parts: Vec<collision::SampledShape>,
}

/// Poses of every link for one configuration.
#[derive(Debug, Clone)]
pub struct LinkPoses {
    /// `world_from_link`, in the order of [`Robot::links`].
    pub world_from_link: Vec<Isometry3<f64>>,
    /// The tool centre point.
    pub world_from_tcp: Isometry3<f64>,
}

/// A loaded robot arm. Thread-safe: kinematic queries lock the underlying chain.
pub struct Robot {
    name: String,
    source_name: String,
    urdf_text: String,
    chain: Mutex<Kin>,
    joint_names: [String; DOF],
    limits: [JointLimit; DOF],
    links: Vec<LinkGeometry>,
    gripper_max_opening: f64,
    /// Index into `links` of the link the fingers slide on (the gripper's palm).
    palm_link: Option<usize>,
    /// Link pairs (indices into `links`) checked for self-collision.
    self_pairs: Vec<(usize, usize)>,
    home: JointTarget,
    /// Position of the second joint (shoulder) at zero configuration, world frame.
    shoulder: Vector3<f64>,
    max_reach: f64,
}

struct Kin {
    full: k::Chain<f64>,
    arm: k::SerialChain<f64>,
    /// Index into `full`'s dof vector for each arm joint.
    arm_dof_index: [usize; DOF],
    /// dof indices of finger joints (prismatic, set to opening / 2).
    finger_dof_index: Vec<usize>,
    /// For each link in `Robot::links`, the k node that carries it.
    link_nodes: Vec<k::Node<f64>>,
    tcp_node: k::Node<f64>,
    dof: usize,
}

impl std::fmt::Debug for Robot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Robot")
            .field("name", &self.name)
            .field("joints", &self.joint_names)
            .finish()
    }
}

impl Robot {
    /// The embedded default arm.
    pub fn default_arm() -> Result<Robot, RobotError> {
        Robot::from_urdf_str(ARM6_URDF, "arm6.urdf (embedded)", "tcp")
    }

    /// One arm of the embedded dual-arm robot (`left` or `right`).
    pub fn dual_arm(side: &str) -> Result<Robot, RobotError> {
        Robot::from_urdf_str(
            DUAL_ARM_URDF,
            "dual_arm.urdf (embedded)",
            &format!("{side}_tcp"),
        )
    }

    /// Load from a URDF file, with the arm ending at `tool_link`.
    pub fn from_urdf_file(path: &Path, tool_link: &str) -> Result<Robot, RobotError> {
        let text = std::fs::read_to_string(path).map_err(|e| RobotError::Parse {
            source_name: path.display().to_string(),
            message: e.to_string(),
        })?;
        Robot::from_urdf_str(&text, &path.display().to_string(), tool_link)
    }

    /// Load from URDF text; `source_name` names it in errors.
    pub fn from_urdf_str(
        text: &str,
        source_name: &str,
        tool_link: &str,
    ) -> Result<Robot, RobotError> {
        let sn = || source_name.to_string();
        let urdf = urdf_rs::read_from_string(text).map_err(|e| RobotError::Parse {
            source_name: sn(),
            message: e.to_string(),
        })?;
        // Every joint must name links that exist; k would silently drop them.
        let link_names: std::collections::HashSet<&str> =
            urdf.links.iter().map(|l| l.name.as_str()).collect();
        for j in &urdf.joints {
            for (role, l) in [("parent", &j.parent.link), ("child", &j.child.link)] {
                if !link_names.contains(l.as_str()) {
                    return Err(RobotError::BadJoint {
                        source_name: sn(),
                        joint: j.name.clone(),
                        problem: format!("names {role} link {l:?}, which does not exist"),
                    });
                }
            }
        }
        // Every link but the root must be some joint's child (a "missing joint").
        let children: std::collections::HashSet<&str> =
            urdf.joints.iter().map(|j| j.child.link.as_str()).collect();
        let roots: Vec<&str> = urdf
            .links
            .iter()
            .map(|l| l.name.as_str())
            .filter(|l| !children.contains(l))
            .collect();
        if roots.len() != 1 {
            return Err(RobotError::BadJoint {
                source_name: sn(),
                joint: "(none)".into(),
                problem: format!(
                    "is missing: links {roots:?} have no parent joint (a URDF is one tree with one root)"
                ),
            });
        }
        let colors: std::collections::HashMap<String, [f32; 3]> = urdf
            .materials
            .iter()
            .filter_map(|m| {
                m.color.as_ref().map(|c| {
                    (
                        m.name.clone(),
                        [c.rgba[0] as f32, c.rgba[1] as f32, c.rgba[2] as f32],
                    )
                })
            })
            .collect();
        let mut link_colors = std::collections::HashMap::new();
        for l in &urdf.links {
            let c = l
                .visual
                .first()
                .and_then(|v| v.material.as_ref())
                .and_then(|m| {
                    m.color
                        .as_ref()
                        .map(|c| [c.rgba[0] as f32, c.rgba[1] as f32, c.rgba[2] as f32])
                        .or_else(|| colors.get(&m.name).copied())
                })
                .unwrap_or([0.6, 0.6, 0.6]);
            link_colors.insert(l.name.clone(), c);
        }

        // A tree: no joint is its own child, no link has two parent joints, and every link is
        // reached from the root (k would build reference cycles, and leak, otherwise).
        let mut parent_of: std::collections::HashMap<&str, &str> = Default::default();
        for j in &urdf.joints {
            let (p, c) = (j.parent.link.as_str(), j.child.link.as_str());
            let problem = if p == c {
                Some(format!("has link {c:?} as both parent and child"))
            } else if parent_of.insert(c, p).is_some() {
                Some(format!("makes link {c:?} the child of a second joint"))
            } else {
                None
            };
            if let Some(problem) = problem {
                return Err(RobotError::BadJoint {
                    source_name: sn(),
                    joint: j.name.clone(),
                    problem,
                });
            }
        }
        for l in &urdf.links {
            let (mut at, mut steps) = (l.name.as_str(), 0);
            while let Some(p) = parent_of.get(at) {
                at = p;
                steps += 1;
                if steps > urdf.links.len() {
                    return Err(RobotError::BadJoint {
                        source_name: sn(),
                        joint: "(a cycle)".into(),
                        problem: format!("link {:?} is in a loop of joints, not a tree", l.name),
                    });
                }
            }
        }
        // k turns every joint's limits into a range and panics when lower > upper (or NaN).
        for j in &urdf.joints {
            let (lo, hi) = (j.limit.lower, j.limit.upper);
            if lo.is_nan() || hi.is_nan() || lo > hi {
                return Err(RobotError::BadJoint {
                    source_name: sn(),
                    joint: j.name.clone(),
                    problem: format!("has limit lower {lo} above upper {hi}"),
                });
            }
        }
        let full: k::Chain<f64> = k::Chain::from(&urdf);
        let tcp_node =
            full.find_link(tool_link)
                .cloned()
                .ok_or_else(|| RobotError::MissingLink {
                    source_name: sn(),
                    link: tool_link.to_string(),
                })?;
        let arm = k::SerialChain::from_end(&tcp_node);
        let arm_joint_names: Vec<String> = arm.iter_joints().map(|j| j.name.clone()).collect();
        if arm_joint_names.len() != DOF {
            return Err(RobotError::WrongDof {
                source_name: sn(),
                tool: tool_link.to_string(),
                found: arm_joint_names.len(),
                names: arm_joint_names.join(", "),
            });
        }
        let all_joint_names: Vec<String> = full.iter_joints().map(|j| j.name.clone()).collect();
        let mut arm_dof_index = [0usize; DOF];
        let mut limits = [JointLimit {
            lower: 0.0,
            upper: 0.0,
            velocity: 0.0,
        }; DOF];
        for (i, name) in arm_joint_names.iter().enumerate() {
            arm_dof_index[i] = all_joint_names
                .iter()
                .position(|n| n == name)
                .expect("arm joint in chain");
            let uj = urdf
                .joints
                .iter()
                .find(|j| &j.name == name)
                .expect("joint in urdf");
            if !matches!(uj.joint_type, urdf_rs::JointType::Revolute) {
                return Err(RobotError::BadJoint {
                    source_name: sn(),
                    joint: name.clone(),
                    problem: format!(
                        "is {:?}; arm joints must be revolute with limits",
                        uj.joint_type
                    ),
                });
            }
            let (lo, hi) = (uj.limit.lower, uj.limit.upper);
            if !(lo.is_finite() && hi.is_finite() && lo < hi) || uj.limit.velocity <= 0.0 {
                return Err(RobotError::BadJoint {
                    source_name: sn(),
                    joint: name.clone(),
                    problem: format!(
                        "has invalid limits (lower {lo}, upper {hi}, velocity {})",
                        uj.limit.velocity
                    ),
                });
            }
            limits[i] = JointLimit {
                lower: lo,
                upper: hi,
                velocity: uj.limit.velocity,
            };
        }
        // Finger joints: prismatic joints below the tool's parent link (the gripper).
        let arm_set: std::collections::HashSet<&String> = arm_joint_names.iter().collect();
        let mut finger_dof_index = Vec::new();
        let mut gripper_max_opening = 0.0f64;
        let tcp_parent_link = urdf
            .joints
            .iter()
            .find(|j| j.child.link == tool_link)
            .map(|j| j.parent.link.clone());
        for (idx, name) in all_joint_names.iter().enumerate() {
            if arm_set.contains(name) {
                continue;
            }
            let uj = urdf
                .joints
                .iter()
                .find(|j| &j.name == name)
                .expect("joint in urdf");
            if matches!(uj.joint_type, urdf_rs::JointType::Prismatic)
                && Some(&uj.parent.link) == tcp_parent_link.as_ref()
            {
                finger_dof_index.push(idx);
                gripper_max_opening = gripper_max_opening.max(2.0 * uj.limit.upper);
            }
        }

        // Links: geometry and the node that carries each.
        let mut links = Vec::new();
        let mut link_nodes = Vec::new();
        let arm_nodes: Vec<String> = arm.iter().map(|n| n.joint().name.clone()).collect();
        for node in full.iter() {
            let Some(link) = node.link().clone() else {
                continue;
            };
            let mut shapes = Vec::new();
            for c in &link.collisions {
                let kind = match c.geometry {
                    k::link::Geometry::Box {
                        depth,
                        width,
                        height,
                    } => ShapeKind::Box {
                        half: Vector3::new(depth / 2.0, width / 2.0, height / 2.0),
                    },
                    k::link::Geometry::Cylinder { radius, length } => ShapeKind::Cylinder {
                        rx: radius,
                        ry: radius,
                        half_len: length / 2.0,
                    },
                    k::link::Geometry::Sphere { radius } => ShapeKind::Sphere { r: radius },
                    k::link::Geometry::Capsule { radius, length } => ShapeKind::Cylinder {
                        rx: radius,
                        ry: radius,
                        half_len: length / 2.0 + radius,
                    },
                    k::link::Geometry::Mesh { .. } => {
                        return Err(RobotError::MeshGeometry {
                            source_name: sn(),
                            link: link.name.clone(),
                        })
                    }
                };
                let dims: &[(&str, f64)] = match c.geometry {
                    k::link::Geometry::Box {
                        depth,
                        width,
                        height,
                    } => &[
                        ("box size x", depth),
                        ("box size y", width),
                        ("box size z", height),
                    ],
                    k::link::Geometry::Cylinder { radius, length }
                    | k::link::Geometry::Capsule { radius, length } => {
                        &[("radius", radius), ("length", length)]
                    }
                    k::link::Geometry::Sphere { radius } => &[("radius", radius)],
                    k::link::Geometry::Mesh { .. } => &[],
                };
                if let Some((what, v)) = dims
                    .iter()
                    .find(|(_, v)| !v.is_finite() || *v < 0.0 || *v > MAX_PRIMITIVE_SIZE_M)
                {
                    return Err(RobotError::BadGeometry {
                        source_name: sn(),
                        link: link.name.clone(),
                        problem: format!(
                            "has {what} {v}: sizes must be finite, at least 0 and at most \
                             {MAX_PRIMITIVE_SIZE_M} m"
                        ),
                    });
                }
                shapes.push(Shape::new(kind, *c.origin()));
            }
            if shapes.is_empty() {
                continue;
            }
            let is_finger = {
                let jn = node.joint().name.clone();
                finger_dof_index.iter().any(|&i| all_joint_names[i] == jn)
            };
            let moves_with_arm = std::iter::once(node.clone())
                .chain(node.iter_ancestors())
                .any(|a| a.joint().is_movable() && arm_nodes.iter().any(|n| n == &a.joint().name));
            let parts = shapes
                .iter()
                .map(|s| collision::SampledShape::new(*s, LINK_SPACING_M))
                .collect();
            links.push(LinkGeometry {
                name: link.name.clone(),
                color: link_colors
                    .get(&link.name)
                    .copied()
                    .unwrap_or([0.6, 0.6, 0.6]),
                shapes,
                is_finger,
                moves_with_arm,
                parts,
            });
            link_nodes.push(node.clone());
        }
        // Tree distance between links, for self-collision pairs: skip neighbours (≤ 2 apart).
        // (Names are read one lock at a time: k's nodes are mutexes.)
        let link_node_names: Vec<String> =
            link_nodes.iter().map(|m| m.joint().name.clone()).collect();
        let link_of_node = |n: &k::Node<f64>| {
            let name = n.joint().name.clone();
            link_node_names.iter().position(|m| *m == name)
        };
        // The link that carries the fingers (the palm), via the first finger's parent node.
        let palm_link = links
            .iter()
            .position(|l| l.is_finger)
            .and_then(|f| link_nodes[f].parent())
            .and_then(|p| link_of_node(&p));
        let ancestors: Vec<Vec<usize>> = link_nodes
            .iter()
            .map(|n| {
                n.iter_ancestors()
                    .filter_map(|a| link_of_node(&a))
                    .collect()
            })
            .collect();
        let mut self_pairs = Vec::new();
        for a in 0..link_nodes.len() {
            for b in (a + 1)..link_nodes.len() {
                let dist = |x: usize, y: usize| -> usize {
                    // generations from x up to the common ancestor plus from y up to it
                    let ax = std::iter::once(x)
                        .chain(ancestors[x].iter().copied())
                        .collect::<Vec<_>>();
                    let ay = std::iter::once(y)
                        .chain(ancestors[y].iter().copied())
                        .collect::<Vec<_>>();
                    ax.iter()
                        .enumerate()
                        .filter_map(|(i, l)| ay.iter().position(|m| m == l).map(|j| i + j))
                        .min()
                        .unwrap_or(usize::MAX)
                };
                let both_move = links[a].moves_with_arm || links[b].moves_with_arm;
                if both_move && dist(a, b) >= 3 {
                    self_pairs.push((a, b));
                }
            }
        }

        let dof = full.dof();
        let kin = Kin {
            full,
            arm,
            arm_dof_index,
            finger_dof_index,
            link_nodes,
            tcp_node,
            dof,
        };
        let mut robot = Robot {
            name: urdf.name.clone(),
            source_name: sn(),
            urdf_text: text.to_string(),
            chain: Mutex::new(kin),
            joint_names: arm_joint_names.clone().try_into().expect("6 names"),
            limits,
            links,
            gripper_max_opening,
            palm_link,
            self_pairs,
            home: JointTarget::default(),
            shoulder: Vector3::zeros(),
            max_reach: 0.0,
        };
        // Shoulder = the second arm joint's origin at zero; reach = its distance to the TCP
        // with the arm stretched (all zero).
        let zero = JointTarget::default();
        let (shoulder, tcp) = {
            let kin = robot.chain.lock().expect("chain lock");
            robot.set_kin(&kin, &zero, 0.0);
            let shoulder_node = kin
                .arm
                .iter_joints()
                .nth(1)
                .map(|j| j.name.clone())
                .expect("2nd joint");
            let node = kin.full.find(&shoulder_node).expect("node").clone();
            (
                node.world_transform()
                    .expect("transform")
                    .translation
                    .vector,
                kin.tcp_node
                    .world_transform()
                    .expect("tcp")
                    .translation
                    .vector,
            )
        };
        robot.shoulder = shoulder;
        robot.max_reach = (tcp - shoulder).norm();
        robot.home = robot.clamp(&JointTarget(HOME_POSE));
        Ok(robot)
    }

    /// The robot's name from the URDF.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// Where the URDF came from (a file path or an embedded name).
    pub fn source_name(&self) -> &str {
        &self.source_name
    }

    /// The URDF text this robot was loaded from (for hashing into provenance).
    pub fn urdf_text(&self) -> &str {
        &self.urdf_text
    }

    /// The six arm joints' names, in [`JointTarget`] order.
    pub fn joint_names(&self) -> &[String; DOF] {
        &self.joint_names
    }

    /// Limits of the six arm joints.
    pub fn limits(&self) -> &[JointLimit; DOF] {
        &self.limits
    }

    /// Links with collision geometry.
    pub fn links(&self) -> &[LinkGeometry] {
        &self.links
    }

    /// Largest gripper opening (distance between the fingers), metres.
    pub fn gripper_max_opening(&self) -> f64 {
        self.gripper_max_opening
    }

    /// Index into [`Robot::links`] of the link the fingers slide on (the gripper's palm), when
    /// the robot has fingers.
    pub fn palm_link(&self) -> Option<usize> {
        self.palm_link
    }

    /// Link pairs checked for self-collision (indices into [`Robot::links`]).
    pub fn self_collision_pairs(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        self.self_pairs.iter().copied()
    }

    /// The home (rest) configuration: arm folded back, out of the camera's view of the table.
    pub fn home(&self) -> JointTarget {
        self.home
    }

    /// Shoulder position (second joint) in the world frame.
    pub fn shoulder(&self) -> Vector3<f64> {
        self.shoulder
    }

    /// Distance from the shoulder to the TCP with the arm stretched out.
    pub fn max_reach(&self) -> f64 {
        self.max_reach
    }

    /// Whether every joint is within its limits (with `tol` radians of slack).
    pub fn within_limits(&self, q: &JointTarget, tol: f64) -> bool {
        self.limit_violations(q, tol).is_empty()
    }

    /// Joints outside their limits: (index, value, lower, upper).
    pub fn limit_violations(&self, q: &JointTarget, tol: f64) -> Vec<(usize, f64, f64, f64)> {
        (0..DOF)
            .filter(|&i| {
                !(q.0[i] >= self.limits[i].lower - tol && q.0[i] <= self.limits[i].upper + tol)
            })
            .map(|i| (i, q.0[i], self.limits[i].lower, self.limits[i].upper))
            .collect()
    }

    /// `q` with every joint clamped into its limits.
    pub fn clamp(&self, q: &JointTarget) -> JointTarget {
        let mut out = *q;
        for i in 0..DOF {
            out.0[i] = q.0[i].clamp(self.limits[i].lower, self.limits[i].upper);
        }
        out
    }

    fn set_kin(&self, kin: &Kin, q: &JointTarget, opening: f64) {
        let mut all = vec![0.0; kin.dof];
        for (i, &di) in kin.arm_dof_index.iter().enumerate() {
            all[di] = q.0[i];
        }
        let half = (opening / 2.0).clamp(0.0, self.gripper_max_opening / 2.0);
        for &fi in &kin.finger_dof_index {
            all[fi] = half;
        }
        // Unchecked: FK of an out-of-limit configuration is still well defined, and the
        // execution check reports limit violations itself.
        kin.full.set_joint_positions_unchecked(&all);
        kin.full.update_transforms();
    }

    /// Forward kinematics: every link's pose and the TCP, with the gripper open by `opening` m.
    ///
    /// ```
    /// use rgmp::{robot::Robot, JointTarget};
    /// let robot = Robot::default_arm().unwrap();
    /// let fk = robot.fk(&JointTarget::default(), 0.0);
    /// // Arm stretched straight up: the TCP is above the base.
    /// let p = fk.world_from_tcp.translation.vector;
    /// assert!(p.x.abs() < 1e-9 && p.y.abs() < 1e-9 && p.z > 0.8);
    /// ```
    pub fn fk(&self, q: &JointTarget, opening: f64) -> LinkPoses {
        let kin = self.chain.lock().expect("chain lock");
        self.set_kin(&kin, q, opening);
        LinkPoses {
            world_from_link: kin
                .link_nodes
                .iter()
                .map(|n| n.world_transform().expect("updated transform"))
                .collect(),
            world_from_tcp: kin.tcp_node.world_transform().expect("tcp transform"),
        }
    }

    /// The TCP pose alone.
    pub fn tcp(&self, q: &JointTarget) -> Isometry3<f64> {
        let kin = self.chain.lock().expect("chain lock");
        self.set_kin(&kin, q, 0.0);
        kin.tcp_node.world_transform().expect("tcp transform")
    }

    /// TCP pose and the geometric Jacobian (rows: linear velocity xyz, angular velocity xyz, in
    /// the world frame; columns: the six arm joints).
    pub fn tcp_and_jacobian(&self, q: &JointTarget) -> (Isometry3<f64>, Matrix6<f64>) {
        let kin = self.chain.lock().expect("chain lock");
        self.set_kin(&kin, q, 0.0);
        let j = k::jacobian(&kin.arm);
        let tcp = kin.tcp_node.world_transform().expect("tcp transform");
        (tcp, Matrix6::from_fn(|r, c| j[(r, c)]))
    }

    /// Link collision shapes placed in the world for a configuration.
    pub fn world_shapes(&self, poses: &LinkPoses) -> Vec<(usize, Shape)> {
        self.links
            .iter()
            .zip(&poses.world_from_link)
            .enumerate()
            .flat_map(|(i, (l, pose))| l.shapes.iter().map(move |s| (i, s.transformed(pose))))
            .collect()
    }
}

/// Home pose (before clamping into the URDF's limits): shoulder leaning far back (the elbow
/// behind the head camera), the forearm about level and the tool pointing 45° down just in
/// front of the base, turned a quarter so the gripper is no wider than the arm in the image.
/// Seen from the head camera the arm is then only about the bottom 140 rows of a 640×480
/// image, below every place an object stands, so it hides no target's near face (the earlier
/// pose, shoulder at −0.55 and the tool straight down 12 cm further forward, hid the near end
/// of objects close to the base: a hand's fingertips, GSS's grasp anchor then on the palm).
/// `tests/world.rs` checks that it hides no object pixel.
const HOME_POSE: [f64; DOF] = [0.0, -1.2, 2.488, 0.0, 1.068, std::f64::consts::FRAC_PI_2];

#[cfg(test)]
mod tests;
