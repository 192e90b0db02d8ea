//! Vocabulary shared by every stage: skills and joint targets.

use serde::{Deserialize, Serialize};
use std::fmt;
use std::str::FromStr;

/// Number of arm joints a [`JointTarget`] holds.
pub const DOF: usize = 6;

/// The three manipulation primitives of the paper's skill library.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Skill {
    /// Horizontal approach at mid-height, fingers closing around an upright object.
    SideGrasp,
    /// Overhead approach to an object lying flat (e.g. a squashed can), then lift.
    LiftUp,
    /// Overhead pinch of a thin, soft object (e.g. a tissue).
    TopPinch,
}

impl Skill {
    /// Every skill, in a fixed order.
    pub const ALL: [Skill; 3] = [Skill::SideGrasp, Skill::LiftUp, Skill::TopPinch];

    /// The serialised name (`side_grasp`, `lift_up`, `top_pinch`).
    pub fn as_str(self) -> &'static str {
        match self {
            Skill::SideGrasp => "side_grasp",
            Skill::LiftUp => "lift_up",
            Skill::TopPinch => "top_pinch",
        }
    }
}

impl fmt::Display for Skill {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

/// A skill name that is not one of `side_grasp`, `lift_up`, `top_pinch`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown skill {0:?} (expected side_grasp, lift_up or top_pinch)")]
pub struct UnknownSkill(pub String);

impl FromStr for Skill {
    type Err = UnknownSkill;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "side_grasp" => Ok(Skill::SideGrasp),
            "lift_up" => Ok(Skill::LiftUp),
            "top_pinch" => Ok(Skill::TopPinch),
            other => Err(UnknownSkill(other.to_string())),
        }
    }
}

/// Six arm joint angles in radians, in the URDF's joint order.
///
/// ```
/// use rgmp::JointTarget;
/// let q = JointTarget([0.1, -0.2, 0.3, 0.0, 0.5, 0.0]);
/// assert!(q.is_finite());
/// assert_eq!(q.to_degrees()[2], 0.3f64.to_degrees());
/// ```
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(transparent)]
pub struct JointTarget(pub [f64; DOF]);

impl JointTarget {
    /// All angles finite.
    pub fn is_finite(&self) -> bool {
        self.0.iter().all(|v| v.is_finite())
    }

    /// The angles in degrees.
    pub fn to_degrees(&self) -> [f64; DOF] {
        self.0.map(f64::to_degrees)
    }

    /// From angles in degrees.
    pub fn from_degrees(deg: [f64; DOF]) -> Self {
        JointTarget(deg.map(f64::to_radians))
    }

    /// Largest absolute joint difference, radians.
    pub fn max_abs_diff(&self, other: &JointTarget) -> f64 {
        self.0
            .iter()
            .zip(other.0.iter())
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    }
}

impl From<[f64; DOF]> for JointTarget {
    fn from(v: [f64; DOF]) -> Self {
        JointTarget(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn skill_names_round_trip() {
        for s in Skill::ALL {
            assert_eq!(s.as_str().parse::<Skill>().unwrap(), s);
            assert_eq!(serde_json::to_string(&s).unwrap(), format!("\"{s}\""));
        }
        assert!("grasp".parse::<Skill>().is_err());
    }
}
