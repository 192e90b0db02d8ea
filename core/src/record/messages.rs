//! What goes on which MCAP channel, and the one mapping between rgmp values (images, depth,
//! joint samples, the camera) and their ROS 2 messages, in both directions.

use super::cdr::{
    self, CameraInfo, CdrError, CompressedImage, Header, Image, JointState, RegionOfInterest,
    TfMessage, Time, TransformStamped,
};
use super::episode::{DepthImage, JointSample, Timestamp};
use crate::scene::{Camera, Intrinsics};
use crate::types::DOF;
use image::codecs::png::{CompressionType, FilterType, PngEncoder};
use image::{ImageEncoder, RgbImage};
use k::nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion};

/// Channel topics of an rgmp recording.
pub mod topics {
    /// `sensor_msgs/msg/CompressedImage` (PNG): the RGB image before the motion.
    pub const OBSERVATION: &str = "/camera/observation/compressed";
    /// `sensor_msgs/msg/Image` (`32FC1`, metres): depth taken with the observation.
    pub const DEPTH: &str = "/camera/depth/image";
    /// `sensor_msgs/msg/CompressedImage` (PNG): frames during the motion.
    pub const FRAMES: &str = "/camera/color/compressed";
    /// `sensor_msgs/msg/CameraInfo`: the intrinsics.
    pub const CAMERA_INFO: &str = "/camera/camera_info";
    /// `tf2_msgs/msg/TFMessage`: `world` → camera optical frame.
    pub const TF_STATIC: &str = "/tf_static";
    /// `sensor_msgs/msg/JointState`: the arm's joint trajectory.
    pub const JOINT_STATES: &str = "/joint_states";
    /// rgmp's JSON episode record; closes each episode.
    pub const EPISODE: &str = "/rgmp/episode";
}

/// The world frame of the TF message.
pub const WORLD_FRAME: &str = "world";
/// The camera's optical frame (x right, y down, z forward).
pub const CAMERA_FRAME: &str = "camera_optical";
/// Schema name of the JSON episode record.
pub const EPISODE_SCHEMA_NAME: &str = "rgmp.EpisodeRecord";

/// The channels rgmp writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub(crate) enum Topic {
    Observation,
    Depth,
    Frames,
    CameraInfo,
    TfStatic,
    JointStates,
    Episode,
}

impl Topic {
    pub const ALL: [Topic; 7] = [
        Topic::Observation,
        Topic::Depth,
        Topic::Frames,
        Topic::CameraInfo,
        Topic::TfStatic,
        Topic::JointStates,
        Topic::Episode,
    ];

    pub fn slot(self) -> usize {
        self as usize
    }

    pub fn name(self) -> &'static str {
        match self {
            Topic::Observation => topics::OBSERVATION,
            Topic::Depth => topics::DEPTH,
            Topic::Frames => topics::FRAMES,
            Topic::CameraInfo => topics::CAMERA_INFO,
            Topic::TfStatic => topics::TF_STATIC,
            Topic::JointStates => topics::JOINT_STATES,
            Topic::Episode => topics::EPISODE,
        }
    }

    pub fn schema_name(self) -> &'static str {
        match self {
            Topic::Observation | Topic::Frames => CompressedImage::NAME,
            Topic::Depth => Image::NAME,
            Topic::CameraInfo => CameraInfo::NAME,
            Topic::TfStatic => TfMessage::NAME,
            Topic::JointStates => JointState::NAME,
            Topic::Episode => EPISODE_SCHEMA_NAME,
        }
    }

    pub fn schema_encoding(self) -> &'static str {
        match self {
            Topic::Episode => "jsonschema",
            _ => "ros2msg",
        }
    }

    pub fn message_encoding(self) -> &'static str {
        match self {
            Topic::Episode => "json",
            _ => "cdr",
        }
    }

    pub fn schema_data(self) -> Vec<u8> {
        match self {
            Topic::Episode => super::episode::EPISODE_JSON_SCHEMA.as_bytes().to_vec(),
            t => cdr::schema::definition(t.schema_name())
                .expect("every CDR topic has a schema text")
                .into_bytes(),
        }
    }

    /// The topic a channel carries, `None` for channels rgmp does not use, or an error when an
    /// rgmp topic has the wrong schema or encoding.
    pub fn of_channel(
        topic: &str,
        schema_name: &str,
        message_encoding: &str,
    ) -> Option<Result<Topic, String>> {
        let t = Topic::ALL.into_iter().find(|t| t.name() == topic)?;
        if schema_name != t.schema_name() || message_encoding != t.message_encoding() {
            return Some(Err(format!(
                "channel {topic} has schema {schema_name:?} ({message_encoding}), expected {:?} ({})",
                t.schema_name(),
                t.message_encoding()
            )));
        }
        Some(Ok(t))
    }
}

fn header(stamp: Timestamp, frame_id: &str) -> Result<Header, String> {
    Ok(Header {
        stamp: Time::from_nanos(stamp.nanos())
            .ok_or_else(|| format!("time {} ns does not fit ROS 2's int32 seconds", stamp.0))?,
        frame_id: frame_id.to_string(),
    })
}

fn cdr_err(e: CdrError) -> String {
    e.to_string()
}

/// A `CompressedImage` payload holding `rgb` as PNG, encoded straight into the payload.
pub(crate) fn encode_png(
    rgb: &RgbImage,
    stamp: Timestamp,
    compression: CompressionType,
) -> Result<Vec<u8>, String> {
    let h = header(stamp, CAMERA_FRAME)?;
    let raw = rgb.as_raw().len();
    CompressedImage::encode_with(&h, "png", raw / 2, |buf| {
        PngEncoder::new_with_quality(buf, compression, FilterType::Adaptive)
            .write_image(
                rgb.as_raw(),
                rgb.width(),
                rgb.height(),
                image::ExtendedColorType::Rgb8,
            )
            .map_err(|e| format!("PNG encoding failed: {e}"))
    })
}

/// The RGB image of a `CompressedImage` payload (PNG, any colour type PNG allows).
pub(crate) fn decode_png(payload: &[u8]) -> Result<RgbImage, String> {
    let msg = CompressedImage::decode(payload).map_err(cdr_err)?;
    if !msg.format.to_ascii_lowercase().contains("png") {
        return Err(format!("image format {:?} is not png", msg.format));
    }
    image::load_from_memory_with_format(msg.data, image::ImageFormat::Png)
        .map(|im| im.into_rgb8())
        .map_err(|e| format!("PNG does not decode: {e}"))
}

/// A `32FC1` `Image` payload of `depth`.
pub(crate) fn encode_depth(depth: &DepthImage, stamp: Timestamp) -> Result<Vec<u8>, String> {
    let bytes: Vec<u8> = depth
        .as_raw()
        .iter()
        .flat_map(|v| v.to_le_bytes())
        .collect();
    Ok(Image {
        header: header(stamp, CAMERA_FRAME)?,
        height: depth.height(),
        width: depth.width(),
        encoding: "32FC1".into(),
        is_bigendian: 0,
        step: depth.width() * 4,
        data: &bytes,
    }
    .encode())
}

pub(crate) fn decode_depth(payload: &[u8]) -> Result<DepthImage, String> {
    let msg = Image::decode(payload).map_err(cdr_err)?;
    if msg.encoding != "32FC1" || msg.is_bigendian != 0 {
        return Err(format!(
            "depth encoding {:?} (big-endian: {}) is not little-endian 32FC1",
            msg.encoding, msg.is_bigendian
        ));
    }
    let (w, h) = (msg.width as usize, msg.height as usize);
    if msg.step as usize != w * 4 || msg.data.len() != w * h * 4 {
        return Err(format!(
            "depth image {w}x{h} with step {} has {} data bytes",
            msg.step,
            msg.data.len()
        ));
    }
    let values = msg
        .data
        .chunks_exact(4)
        .map(|b| f32::from_le_bytes([b[0], b[1], b[2], b[3]]))
        .collect();
    DepthImage::from_raw(msg.width, msg.height, values)
        .ok_or_else(|| "depth buffer does not match its size".to_string())
}

pub(crate) fn encode_joints(
    sample: &JointSample,
    names: &[String; DOF],
) -> Result<Vec<u8>, String> {
    Ok(JointState {
        header: header(sample.stamp, "")?,
        name: names.to_vec(),
        position: sample.position.to_vec(),
        velocity: sample.velocity.to_vec(),
        effort: Vec::new(),
    }
    .encode())
}

/// A joint sample (stamped `stamp`) from a `JointState` payload that names `names` in order.
pub(crate) fn decode_joints(
    payload: &[u8],
    stamp: Timestamp,
    names: &[String; DOF],
) -> Result<JointSample, String> {
    let msg = JointState::decode(payload).map_err(cdr_err)?;
    if msg.name != names {
        return Err(format!(
            "joint names {:?} differ from the episode's {:?}",
            msg.name, names
        ));
    }
    let position: [f64; DOF] = msg
        .position
        .as_slice()
        .try_into()
        .map_err(|_| format!("{} positions, expected {DOF}", msg.position.len()))?;
    let velocity: [f64; DOF] = msg
        .velocity
        .as_slice()
        .try_into()
        .map_err(|_| format!("{} velocities, expected {DOF}", msg.velocity.len()))?;
    Ok(JointSample {
        stamp,
        position,
        velocity,
    })
}

/// `CameraInfo` (K, R = I, P = [K|0], no distortion) and `/tf_static` payloads of `camera`.
pub(crate) fn encode_camera(
    camera: &Camera,
    stamp: Timestamp,
) -> Result<(Vec<u8>, Vec<u8>), String> {
    let k = &camera.intrinsics;
    let info = CameraInfo {
        header: header(stamp, CAMERA_FRAME)?,
        height: k.height,
        width: k.width,
        distortion_model: "plumb_bob".into(),
        d: vec![0.0; 5],
        k: [k.fx, 0.0, k.cx, 0.0, k.fy, k.cy, 0.0, 0.0, 1.0],
        r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
        p: [
            k.fx, 0.0, k.cx, 0.0, 0.0, k.fy, k.cy, 0.0, 0.0, 0.0, 1.0, 0.0,
        ],
        binning_x: 0,
        binning_y: 0,
        roi: RegionOfInterest::default(),
    };
    let t = camera.world_from_camera.translation.vector;
    let q = camera.world_from_camera.rotation.coords; // x, y, z, w
    let tf = TfMessage {
        transforms: vec![TransformStamped {
            header: header(stamp, WORLD_FRAME)?,
            child_frame_id: CAMERA_FRAME.into(),
            translation: [t.x, t.y, t.z],
            rotation: [q.x, q.y, q.z, q.w],
        }],
    };
    Ok((info.encode(), tf.encode()))
}

/// The camera from its `CameraInfo` and `/tf_static` payloads (exact: no renormalisation).
pub(crate) fn decode_camera(info: &[u8], tf: &[u8]) -> Result<Camera, String> {
    let info = CameraInfo::decode(info).map_err(cdr_err)?;
    let tf = TfMessage::decode(tf).map_err(cdr_err)?;
    let t = tf
        .transforms
        .iter()
        .find(|t| t.header.frame_id == WORLD_FRAME && t.child_frame_id == CAMERA_FRAME)
        .ok_or_else(|| format!("no {WORLD_FRAME} → {CAMERA_FRAME} transform in /tf_static"))?;
    let [x, y, z, w] = t.rotation;
    let q = Quaternion::new(w, x, y, z);
    let norm = q.norm();
    if norm.is_nan() || (norm - 1.0).abs() > 1e-6 || t.translation.iter().any(|v| !v.is_finite()) {
        return Err(format!(
            "camera pose has a non-unit quaternion {:?} or a non-finite translation",
            t.rotation
        ));
    }
    let k = info.k;
    Ok(Camera {
        intrinsics: Intrinsics {
            width: info.width,
            height: info.height,
            fx: k[0],
            fy: k[4],
            cx: k[2],
            cy: k[5],
        },
        world_from_camera: Isometry3::from_parts(
            Translation3::from(t.translation),
            UnitQuaternion::new_unchecked(q),
        ),
    })
}
