//! What one demonstration holds ([`Episode`]) and rgmp's own per-episode JSON record, the
//! message on [`topics::EPISODE`](super::topics::EPISODE) that closes each episode in a file.

use crate::scene::Camera;
use crate::types::DOF;
use crate::{JointTarget, Skill};
use image::{ImageBuffer, Luma, RgbImage};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};
use std::time::{SystemTime, UNIX_EPOCH};

/// Depth in metres along the camera's z axis, one `f32` per pixel.
pub type DepthImage = ImageBuffer<Luma<f32>, Vec<f32>>;

/// The revolute joints of `robots/arm6.urdf`, in the order a [`JointTarget`] holds them.
pub const ARM_JOINT_NAMES: [&str; DOF] = [
    "shoulder_pan",
    "shoulder_lift",
    "elbow",
    "wrist_roll",
    "wrist_pitch",
    "tool_roll",
];

/// A capture time: nanoseconds since the UNIX epoch (the MCAP `log_time`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
#[serde(transparent)]
pub struct Timestamp(pub u64);

impl Timestamp {
    /// The wall clock now.
    pub fn now() -> Self {
        Self::from_system_time(SystemTime::now())
    }

    /// A system time (clamped to the epoch if earlier).
    pub fn from_system_time(t: SystemTime) -> Self {
        let ns = t
            .duration_since(UNIX_EPOCH)
            .map(|d| d.as_nanos())
            .unwrap_or(0);
        Timestamp(u64::try_from(ns).unwrap_or(u64::MAX))
    }

    /// Nanoseconds since the epoch.
    pub fn nanos(self) -> u64 {
        self.0
    }

    /// This time plus `secs` seconds (saturating at the ends of the range).
    pub fn add_secs(self, secs: f64) -> Self {
        let ns = secs * 1e9;
        if ns >= 0.0 {
            Timestamp(self.0.saturating_add(ns as u64))
        } else {
            Timestamp(self.0.saturating_sub((-ns) as u64))
        }
    }
}

/// An RGB frame taken during the motion.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    pub stamp: Timestamp,
    pub rgb: RgbImage,
}

/// One joint-state sample of the arm: radians and radians per second.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointSample {
    pub stamp: Timestamp,
    pub position: [f64; DOF],
    pub velocity: [f64; DOF],
}

/// Which subset an episode belongs to (robomimic's "filter keys").
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Split {
    Train,
    Valid,
}

impl Split {
    pub fn as_str(self) -> &'static str {
        match self {
            Split::Train => "train",
            Split::Valid => "valid",
        }
    }

    /// The split of episode `index` when a fraction `valid_fraction` of episodes is held out:
    /// validation episodes are spread evenly (for 0.1: indices 9, 19, 29, ...), so the split
    /// of an episode never changes as more are recorded.
    ///
    /// ```
    /// use rgmp::record::Split;
    /// let valid: Vec<usize> = (0..40).filter(|&i| Split::for_index(i, 0.1) == Split::Valid).collect();
    /// assert_eq!(valid, [9, 19, 29, 39]);
    /// assert_eq!(Split::for_index(3, 0.0), Split::Train);
    /// ```
    pub fn for_index(index: usize, valid_fraction: f64) -> Split {
        let f = valid_fraction.clamp(0.0, 1.0);
        let before = (index as f64 * f).floor();
        let after = ((index + 1) as f64 * f).floor();
        if after > before {
            Split::Valid
        } else {
            Split::Train
        }
    }
}

/// Where a demonstration came from.
#[derive(Debug, Clone, PartialEq)]
pub struct Provenance {
    /// Version of the rgmp crate that recorded it.
    pub rgmp_version: String,
    /// Source revision of rgmp, when known (`RGMP_GIT_COMMIT` at build time).
    pub git_commit: Option<String>,
    /// SHA-256 (hex) of the robot's URDF text, when known.
    pub urdf_sha256: Option<String>,
    /// The camera calibration (stored as `CameraInfo` + a TF message), when known.
    pub camera: Option<Camera>,
}

impl Provenance {
    /// This build of rgmp, with the given camera and robot description.
    ///
    /// ```
    /// use rgmp::record::Provenance;
    /// let p = Provenance::current(None, Some(b"<robot name='r'/>"));
    /// assert_eq!(p.rgmp_version, env!("CARGO_PKG_VERSION"));
    /// assert_eq!(p.urdf_sha256.as_deref().map(str::len), Some(64));
    /// ```
    pub fn current(camera: Option<Camera>, urdf: Option<&[u8]>) -> Self {
        Provenance {
            rgmp_version: env!("CARGO_PKG_VERSION").to_string(),
            git_commit: option_env!("RGMP_GIT_COMMIT").map(str::to_string),
            urdf_sha256: urdf.map(sha256_hex),
            camera,
        }
    }
}

/// Lower-case hex SHA-256 of `bytes`.
pub fn sha256_hex(bytes: &[u8]) -> String {
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

/// What a demonstration is about, known when it starts.
#[derive(Debug, Clone, PartialEq)]
pub struct EpisodeMeta {
    pub skill: Skill,
    /// The natural-language instruction (may be empty, e.g. for imported data).
    pub instruction: String,
    /// Name of the target object, when known.
    pub object: Option<String>,
    /// The target's box `[x1, y1, x2, y2]` in pixels of the observation image, when known.
    pub box_px: Option<[f64; 4]>,
    /// Seed of the simulated scene, for simulated demonstrations.
    pub scene_seed: Option<u64>,
    /// Names of the six joints in [`JointSample`] and the label (URDF order).
    pub joint_names: [String; DOF],
    pub provenance: Provenance,
}

impl EpisodeMeta {
    /// A demonstration of `skill` with the default arm's joint names and this build's provenance.
    pub fn new(skill: Skill, instruction: impl Into<String>) -> Self {
        EpisodeMeta {
            skill,
            instruction: instruction.into(),
            object: None,
            box_px: None,
            scene_seed: None,
            joint_names: ARM_JOINT_NAMES.map(str::to_string),
            provenance: Provenance::current(None, None),
        }
    }
}

/// One demonstration: the image before the motion, what happened during it, and the label.
#[derive(Debug, Clone, PartialEq)]
pub struct Episode {
    pub meta: EpisodeMeta,
    /// Capture time of the observation.
    pub stamp: Timestamp,
    /// The RGB image taken before the motion (the network's input).
    pub rgb: RgbImage,
    /// Depth taken with it, where available.
    pub depth: Option<DepthImage>,
    /// Frames taken during the motion (teleoperation), in time order.
    pub frames: Vec<Frame>,
    /// The joint trajectory, in time order.
    pub joints: Vec<JointSample>,
    /// The final joint target (the training label), radians.
    pub label: JointTarget,
}

/// An episode read from a file, with its place there.
#[derive(Debug, Clone, PartialEq)]
pub struct StoredEpisode {
    /// Index the recorder gave it (0-based, in recording order).
    pub index: usize,
    pub split: Split,
    pub episode: Episode,
}

/// The JSON message that closes an episode (schema: [`EPISODE_JSON_SCHEMA`]).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub(crate) struct EpisodeRecord {
    pub format: u32,
    pub index: usize,
    pub split: Split,
    pub skill: Skill,
    pub instruction: String,
    pub object: Option<String>,
    pub box_px: Option<[f64; 4]>,
    pub scene_seed: Option<u64>,
    pub label: JointTarget,
    pub joint_names: [String; DOF],
    pub rgmp_version: String,
    pub git_commit: Option<String>,
    pub urdf_sha256: Option<String>,
    pub start_ns: u64,
    pub end_ns: u64,
    pub frames: usize,
    pub joint_states: usize,
    pub depth: bool,
    pub camera: bool,
}

/// Version of [`EpisodeRecord`]'s layout.
pub(crate) const RECORD_FORMAT: u32 = 1;

/// The JSON Schema of the episode record channel.
pub const EPISODE_JSON_SCHEMA: &str = r#"{
  "$schema": "https://json-schema.org/draft/2020-12/schema",
  "title": "rgmp.EpisodeRecord",
  "description": "Closes one rgmp demonstration: the label, what it was about, and where it came from. The episode's images, joint states and calibration are the messages before it.",
  "type": "object",
  "additionalProperties": false,
  "required": ["format", "index", "split", "skill", "instruction", "object", "box_px", "scene_seed", "label", "joint_names", "rgmp_version", "git_commit", "urdf_sha256", "start_ns", "end_ns", "frames", "joint_states", "depth", "camera"],
  "properties": {
    "format": {"type": "integer", "const": 1},
    "index": {"type": "integer", "minimum": 0, "description": "0-based episode index in recording order"},
    "split": {"enum": ["train", "valid"]},
    "skill": {"enum": ["side_grasp", "lift_up", "top_pinch"]},
    "instruction": {"type": "string"},
    "object": {"type": ["string", "null"], "description": "target object name"},
    "box_px": {"type": ["array", "null"], "items": {"type": "number"}, "minItems": 4, "maxItems": 4, "description": "target box [x1, y1, x2, y2], pixels of the observation image"},
    "scene_seed": {"type": ["integer", "null"], "minimum": 0},
    "label": {"type": "array", "items": {"type": "number"}, "minItems": 6, "maxItems": 6, "description": "final joint target, radians, URDF joint order"},
    "joint_names": {"type": "array", "items": {"type": "string"}, "minItems": 6, "maxItems": 6},
    "rgmp_version": {"type": "string"},
    "git_commit": {"type": ["string", "null"]},
    "urdf_sha256": {"type": ["string", "null"]},
    "start_ns": {"type": "integer", "minimum": 0, "description": "capture time of the observation, ns since the UNIX epoch"},
    "end_ns": {"type": "integer", "minimum": 0, "description": "latest capture time in the episode"},
    "frames": {"type": "integer", "minimum": 0, "description": "RGB frames during the motion (not counting the observation)"},
    "joint_states": {"type": "integer", "minimum": 0},
    "depth": {"type": "boolean"},
    "camera": {"type": "boolean", "description": "whether CameraInfo and /tf_static messages carry the calibration"}
  }
}"#;

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn json_schema_lists_exactly_the_record_fields() {
        let schema: serde_json::Value = serde_json::from_str(EPISODE_JSON_SCHEMA).unwrap();
        let rec = EpisodeRecord {
            format: RECORD_FORMAT,
            index: 3,
            split: Split::Valid,
            skill: Skill::LiftUp,
            instruction: "lift the can".into(),
            object: Some("fanta".into()),
            box_px: Some([1.0, 2.0, 3.0, 4.0]),
            scene_seed: Some(7),
            label: JointTarget([0.1; DOF]),
            joint_names: ARM_JOINT_NAMES.map(str::to_string),
            rgmp_version: "0.1.0".into(),
            git_commit: None,
            urdf_sha256: None,
            start_ns: 1,
            end_ns: 2,
            frames: 0,
            joint_states: 5,
            depth: false,
            camera: true,
        };
        let value = serde_json::to_value(&rec).unwrap();
        let mut fields: Vec<&String> = value.as_object().unwrap().keys().collect();
        let mut props: Vec<&String> = schema["properties"].as_object().unwrap().keys().collect();
        let mut required: Vec<&str> = schema["required"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_str().unwrap())
            .collect();
        fields.sort();
        props.sort();
        required.sort();
        assert_eq!(fields, props);
        assert_eq!(
            fields.iter().map(|s| s.as_str()).collect::<Vec<_>>(),
            required
        );
        let back: EpisodeRecord = serde_json::from_value(value).unwrap();
        assert_eq!(back, rec);
    }

    #[test]
    fn timestamps_add_seconds() {
        let t = Timestamp(1_000_000_000);
        assert_eq!(t.add_secs(0.5), Timestamp(1_500_000_000));
        assert_eq!(t.add_secs(-2.0), Timestamp(0));
    }
}
