//! CDR (XCDR1, little-endian) encoding and decoding of the ROS 2 messages rgmp records:
//! `sensor_msgs/msg/{CompressedImage, Image, JointState, CameraInfo}` and
//! `tf2_msgs/msg/TFMessage`, plus their `ros2msg` schema texts.
//!
//! A payload starts with the 4-byte encapsulation header `00 01 00 00` (CDR, little-endian);
//! every primitive is then aligned to its own size, counted from the end of that header. Like
//! Fast-CDR, a sequence of 8-byte values aligns only when it has elements.
//!
//! ```
//! use rgmp::record::cdr::{Header, JointState, Time};
//! let msg = JointState {
//!     header: Header { stamp: Time { sec: 1, nanosec: 2 }, frame_id: String::new() },
//!     name: vec!["shoulder_pan".into()],
//!     position: vec![0.5],
//!     velocity: vec![-0.25],
//!     effort: vec![],
//! };
//! let bytes = msg.encode();
//! assert_eq!(&bytes[..4], &[0, 1, 0, 0]);
//! assert_eq!(JointState::decode(&bytes).unwrap(), msg);
//! ```

/// The encapsulation header of a little-endian plain-CDR payload.
pub const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// A payload that does not decode as the expected message.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{message}: {what} at payload byte {offset}")]
pub struct CdrError {
    /// The ROS 2 message type being decoded.
    pub message: &'static str,
    /// Byte offset in the payload (including the 4-byte header) where decoding failed.
    pub offset: usize,
    /// What was wrong.
    pub what: String,
}

/// Appends CDR-encoded values to a buffer that starts with [`CDR_LE_HEADER`].
pub struct CdrWriter {
    buf: Vec<u8>,
}

impl Default for CdrWriter {
    fn default() -> Self {
        Self::with_capacity(64)
    }
}

impl CdrWriter {
    /// A writer whose buffer can hold `capacity` bytes before growing.
    pub fn with_capacity(capacity: usize) -> Self {
        let mut buf = Vec::with_capacity(capacity.max(4));
        buf.extend_from_slice(&CDR_LE_HEADER);
        CdrWriter { buf }
    }

    fn align(&mut self, n: usize) {
        let pos = self.buf.len() - 4;
        let pad = (n - pos % n) % n;
        self.buf.resize(self.buf.len() + pad, 0);
    }

    pub fn u8(&mut self, v: u8) {
        self.buf.push(v);
    }

    pub fn bool(&mut self, v: bool) {
        self.buf.push(v as u8);
    }

    pub fn u32(&mut self, v: u32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub fn i32(&mut self, v: i32) {
        self.align(4);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    pub fn f64(&mut self, v: f64) {
        self.align(8);
        self.buf.extend_from_slice(&v.to_le_bytes());
    }

    fn len_prefix(&mut self, n: usize) {
        self.u32(u32::try_from(n).expect("CDR sequences hold at most u32::MAX elements"));
    }

    /// A `string`: length including the terminating NUL, the bytes, the NUL.
    pub fn string(&mut self, s: &str) {
        self.len_prefix(s.len() + 1);
        self.buf.extend_from_slice(s.as_bytes());
        self.buf.push(0);
    }

    /// A fixed-size `float64[N]` array (no length prefix).
    pub fn f64_array(&mut self, v: &[f64]) {
        for &x in v {
            self.f64(x);
        }
    }

    /// A `float64[]` sequence.
    pub fn f64_seq(&mut self, v: &[f64]) {
        self.len_prefix(v.len());
        self.f64_array(v);
    }

    /// A `string[]` sequence.
    pub fn string_seq<S: AsRef<str>>(&mut self, v: &[S]) {
        self.len_prefix(v.len());
        for s in v {
            self.string(s.as_ref());
        }
    }

    /// A `uint8[]` sequence.
    pub fn bytes_seq(&mut self, v: &[u8]) {
        self.len_prefix(v.len());
        self.buf.extend_from_slice(v);
    }

    /// A `uint8[]` sequence whose bytes `fill` appends straight into the payload (no copy of,
    /// say, an encoded PNG). The length prefix is patched afterwards.
    pub fn bytes_seq_with<E>(
        &mut self,
        fill: impl FnOnce(&mut Vec<u8>) -> Result<(), E>,
    ) -> Result<(), E> {
        self.align(4);
        let at = self.buf.len();
        self.buf.extend_from_slice(&[0; 4]);
        fill(&mut self.buf)?;
        let n = self.buf.len() - at - 4;
        let n = u32::try_from(n).expect("CDR sequences hold at most u32::MAX bytes");
        self.buf[at..at + 4].copy_from_slice(&n.to_le_bytes());
        Ok(())
    }

    /// The finished payload.
    pub fn finish(self) -> Vec<u8> {
        self.buf
    }
}

/// Reads CDR values from a payload, checking every length against the bytes left.
pub struct CdrReader<'a> {
    data: &'a [u8],
    pos: usize,
    message: &'static str,
}

impl<'a> CdrReader<'a> {
    /// Checks the encapsulation header; `message` names the type in errors.
    pub fn new(data: &'a [u8], message: &'static str) -> Result<Self, CdrError> {
        let r = CdrReader {
            data,
            pos: 0,
            message,
        };
        match data {
            [0x00, 0x01, _, _, ..] => Ok(CdrReader { pos: 4, ..r }),
            [0x00, 0x00, _, _, ..] => Err(r.err("big-endian CDR is not supported")),
            d if d.len() < 4 => Err(r.err("payload shorter than the 4-byte CDR header")),
            d => Err(r.err(format!(
                "not a little-endian CDR header (starts {:02x?})",
                &d[..4]
            ))),
        }
    }

    fn err(&self, what: impl Into<String>) -> CdrError {
        CdrError {
            message: self.message,
            offset: self.pos,
            what: what.into(),
        }
    }

    fn align(&mut self, n: usize) -> Result<(), CdrError> {
        let rel = self.pos - 4;
        let pad = (n - rel % n) % n;
        if self.data.len() - self.pos < pad {
            return Err(self.err("payload ends inside alignment padding"));
        }
        self.pos += pad;
        Ok(())
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], CdrError> {
        if self.data.len() - self.pos < n {
            return Err(self.err(format!(
                "payload ends inside {what} ({n} bytes needed, {} left)",
                self.data.len() - self.pos
            )));
        }
        let s = &self.data[self.pos..self.pos + n];
        self.pos += n;
        Ok(s)
    }

    pub fn u8(&mut self) -> Result<u8, CdrError> {
        Ok(self.take(1, "uint8")?[0])
    }

    pub fn bool(&mut self) -> Result<bool, CdrError> {
        match self.u8()? {
            0 => Ok(false),
            1 => Ok(true),
            v => Err(self.err(format!("bool byte is {v}"))),
        }
    }

    pub fn u32(&mut self) -> Result<u32, CdrError> {
        self.align(4)?;
        let b = self.take(4, "uint32")?;
        Ok(u32::from_le_bytes(b.try_into().expect("4 bytes")))
    }

    pub fn i32(&mut self) -> Result<i32, CdrError> {
        self.align(4)?;
        let b = self.take(4, "int32")?;
        Ok(i32::from_le_bytes(b.try_into().expect("4 bytes")))
    }

    pub fn f64(&mut self) -> Result<f64, CdrError> {
        self.align(8)?;
        let b = self.take(8, "float64")?;
        Ok(f64::from_le_bytes(b.try_into().expect("8 bytes")))
    }

    /// A sequence length, checked against the bytes left for `elem_size`-byte elements.
    fn seq_len(&mut self, elem_size: usize) -> Result<usize, CdrError> {
        let n = self.u32()? as usize;
        let left = self.data.len() - self.pos;
        if n.saturating_mul(elem_size) > left {
            return Err(self.err(format!(
                "sequence of {n} elements does not fit in the {left} bytes left"
            )));
        }
        Ok(n)
    }

    pub fn string(&mut self) -> Result<String, CdrError> {
        let n = self.seq_len(1)?;
        if n == 0 {
            return Err(self.err("string length 0 (no NUL terminator)"));
        }
        let start = self.pos;
        let b = self.take(n, "string")?;
        let (text, nul) = b.split_at(n - 1);
        if nul != [0] {
            self.pos = start;
            return Err(self.err("string is not NUL-terminated"));
        }
        match std::str::from_utf8(text) {
            Ok(s) => Ok(s.to_owned()),
            Err(e) => {
                self.pos = start;
                Err(self.err(format!("string is not UTF-8: {e}")))
            }
        }
    }

    pub fn f64_array<const N: usize>(&mut self) -> Result<[f64; N], CdrError> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64()?;
        }
        Ok(out)
    }

    pub fn f64_seq(&mut self) -> Result<Vec<f64>, CdrError> {
        let n = self.seq_len(8)?;
        (0..n).map(|_| self.f64()).collect()
    }

    pub fn string_seq(&mut self) -> Result<Vec<String>, CdrError> {
        // Each string takes at least 5 bytes (length + NUL).
        let n = self.seq_len(5)?;
        (0..n).map(|_| self.string()).collect()
    }

    /// A `uint8[]` sequence, borrowed from the payload.
    pub fn bytes_seq(&mut self) -> Result<&'a [u8], CdrError> {
        let n = self.seq_len(1)?;
        self.take(n, "uint8[]")
    }

    /// Fails unless the payload is used up (at most 3 bytes of trailing padding allowed).
    pub fn finish(self) -> Result<(), CdrError> {
        let left = self.data.len() - self.pos;
        if left > 3 {
            return Err(self.err(format!("{left} unexpected bytes after the message")));
        }
        Ok(())
    }
}

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Time {
    pub sec: i32,
    pub nanosec: u32,
}

impl Time {
    /// From nanoseconds since the UNIX epoch; `None` past 2038 (ROS 2's `int32` seconds).
    pub fn from_nanos(ns: u64) -> Option<Time> {
        Some(Time {
            sec: i32::try_from(ns / 1_000_000_000).ok()?,
            nanosec: (ns % 1_000_000_000) as u32,
        })
    }

    /// Nanoseconds since the UNIX epoch; `None` for negative or non-normalised times.
    pub fn to_nanos(self) -> Option<u64> {
        if self.sec < 0 || self.nanosec >= 1_000_000_000 {
            return None;
        }
        Some(self.sec as u64 * 1_000_000_000 + self.nanosec as u64)
    }

    fn write(&self, w: &mut CdrWriter) {
        w.i32(self.sec);
        w.u32(self.nanosec);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Time {
            sec: r.i32()?,
            nanosec: r.u32()?,
        })
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Header {
    pub stamp: Time,
    pub frame_id: String,
}

impl Header {
    fn write(&self, w: &mut CdrWriter) {
        self.stamp.write(w);
        w.string(&self.frame_id);
    }

    fn read(r: &mut CdrReader<'_>) -> Result<Self, CdrError> {
        Ok(Header {
            stamp: Time::read(r)?,
            frame_id: r.string()?,
        })
    }
}

/// `sensor_msgs/msg/CompressedImage`; `data` borrows from the payload it was decoded from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CompressedImage<'a> {
    pub header: Header,
    /// `png` for rgmp's images.
    pub format: String,
    pub data: &'a [u8],
}

impl<'a> CompressedImage<'a> {
    pub const NAME: &'static str = "sensor_msgs/msg/CompressedImage";

    /// Encodes a message whose image bytes `fill` writes straight into the payload.
    pub fn encode_with<E>(
        header: &Header,
        format: &str,
        capacity: usize,
        fill: impl FnOnce(&mut Vec<u8>) -> Result<(), E>,
    ) -> Result<Vec<u8>, E> {
        let mut w = CdrWriter::with_capacity(capacity + 64 + header.frame_id.len());
        header.write(&mut w);
        w.string(format);
        w.bytes_seq_with(fill)?;
        Ok(w.finish())
    }

    pub fn encode(&self) -> Vec<u8> {
        Self::encode_with(&self.header, &self.format, self.data.len(), |buf| {
            buf.extend_from_slice(self.data);
            Ok::<(), std::convert::Infallible>(())
        })
        .unwrap_or_else(|never| match never {})
    }

    pub fn decode(payload: &'a [u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(payload, Self::NAME)?;
        let msg = CompressedImage {
            header: Header::read(&mut r)?,
            format: r.string()?,
            data: r.bytes_seq()?,
        };
        r.finish()?;
        Ok(msg)
    }
}

/// `sensor_msgs/msg/Image`; `data` borrows from the payload it was decoded from.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Image<'a> {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    /// e.g. `32FC1` for depth in metres.
    pub encoding: String,
    pub is_bigendian: u8,
    /// Bytes per row.
    pub step: u32,
    pub data: &'a [u8],
}

impl<'a> Image<'a> {
    pub const NAME: &'static str = "sensor_msgs/msg/Image";

    pub fn encode(&self) -> Vec<u8> {
        let mut w = CdrWriter::with_capacity(self.data.len() + 96 + self.header.frame_id.len());
        self.header.write(&mut w);
        w.u32(self.height);
        w.u32(self.width);
        w.string(&self.encoding);
        w.u8(self.is_bigendian);
        w.u32(self.step);
        w.bytes_seq(self.data);
        w.finish()
    }

    pub fn decode(payload: &'a [u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(payload, Self::NAME)?;
        let msg = Image {
            header: Header::read(&mut r)?,
            height: r.u32()?,
            width: r.u32()?,
            encoding: r.string()?,
            is_bigendian: r.u8()?,
            step: r.u32()?,
            data: r.bytes_seq()?,
        };
        r.finish()?;
        Ok(msg)
    }
}

/// `sensor_msgs/msg/JointState`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct JointState {
    pub header: Header,
    pub name: Vec<String>,
    pub position: Vec<f64>,
    pub velocity: Vec<f64>,
    pub effort: Vec<f64>,
}

impl JointState {
    pub const NAME: &'static str = "sensor_msgs/msg/JointState";

    pub fn encode(&self) -> Vec<u8> {
        let mut w = CdrWriter::with_capacity(
            64 + 16 * self.name.len() + 8 * (self.position.len() + self.velocity.len()),
        );
        self.header.write(&mut w);
        w.string_seq(&self.name);
        w.f64_seq(&self.position);
        w.f64_seq(&self.velocity);
        w.f64_seq(&self.effort);
        w.finish()
    }

    pub fn decode(payload: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(payload, Self::NAME)?;
        let msg = JointState {
            header: Header::read(&mut r)?,
            name: r.string_seq()?,
            position: r.f64_seq()?,
            velocity: r.f64_seq()?,
            effort: r.f64_seq()?,
        };
        r.finish()?;
        Ok(msg)
    }
}

/// `sensor_msgs/msg/RegionOfInterest`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RegionOfInterest {
    pub x_offset: u32,
    pub y_offset: u32,
    pub height: u32,
    pub width: u32,
    pub do_rectify: bool,
}

/// `sensor_msgs/msg/CameraInfo`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct CameraInfo {
    pub header: Header,
    pub height: u32,
    pub width: u32,
    pub distortion_model: String,
    pub d: Vec<f64>,
    /// Row-major 3×3 intrinsic matrix.
    pub k: [f64; 9],
    /// Row-major 3×3 rectification rotation.
    pub r: [f64; 9],
    /// Row-major 3×4 projection matrix.
    pub p: [f64; 12],
    pub binning_x: u32,
    pub binning_y: u32,
    pub roi: RegionOfInterest,
}

impl CameraInfo {
    pub const NAME: &'static str = "sensor_msgs/msg/CameraInfo";

    pub fn encode(&self) -> Vec<u8> {
        let mut w = CdrWriter::with_capacity(384);
        self.header.write(&mut w);
        w.u32(self.height);
        w.u32(self.width);
        w.string(&self.distortion_model);
        w.f64_seq(&self.d);
        w.f64_array(&self.k);
        w.f64_array(&self.r);
        w.f64_array(&self.p);
        w.u32(self.binning_x);
        w.u32(self.binning_y);
        w.u32(self.roi.x_offset);
        w.u32(self.roi.y_offset);
        w.u32(self.roi.height);
        w.u32(self.roi.width);
        w.bool(self.roi.do_rectify);
        w.finish()
    }

    pub fn decode(payload: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(payload, Self::NAME)?;
        let msg = CameraInfo {
            header: Header::read(&mut r)?,
            height: r.u32()?,
            width: r.u32()?,
            distortion_model: r.string()?,
            d: r.f64_seq()?,
            k: r.f64_array()?,
            r: r.f64_array()?,
            p: r.f64_array()?,
            binning_x: r.u32()?,
            binning_y: r.u32()?,
            roi: RegionOfInterest {
                x_offset: r.u32()?,
                y_offset: r.u32()?,
                height: r.u32()?,
                width: r.u32()?,
                do_rectify: r.bool()?,
            },
        };
        r.finish()?;
        Ok(msg)
    }
}

/// `geometry_msgs/msg/TransformStamped`: the pose of `child_frame_id` in `header.frame_id`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TransformStamped {
    pub header: Header,
    pub child_frame_id: String,
    pub translation: [f64; 3],
    /// Quaternion `x, y, z, w`.
    pub rotation: [f64; 4],
}

/// `tf2_msgs/msg/TFMessage`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct TfMessage {
    pub transforms: Vec<TransformStamped>,
}

impl TfMessage {
    pub const NAME: &'static str = "tf2_msgs/msg/TFMessage";

    pub fn encode(&self) -> Vec<u8> {
        let mut w = CdrWriter::with_capacity(16 + 128 * self.transforms.len());
        w.len_prefix(self.transforms.len());
        for t in &self.transforms {
            t.header.write(&mut w);
            w.string(&t.child_frame_id);
            w.f64_array(&t.translation);
            w.f64_array(&t.rotation);
        }
        w.finish()
    }

    pub fn decode(payload: &[u8]) -> Result<Self, CdrError> {
        let mut r = CdrReader::new(payload, Self::NAME)?;
        // Each transform takes at least 8 + 5 + 5 + 56 bytes.
        let n = r.seq_len(74)?;
        let transforms = (0..n)
            .map(|_| {
                Ok(TransformStamped {
                    header: Header::read(&mut r)?,
                    child_frame_id: r.string()?,
                    translation: r.f64_array()?,
                    rotation: r.f64_array()?,
                })
            })
            .collect::<Result<_, CdrError>>()?;
        r.finish()?;
        Ok(TfMessage { transforms })
    }
}

/// `ros2msg` schema texts: each message's definition followed by the definitions it uses.
pub mod schema {
    const SEP: &str =
        "================================================================================";

    const TIME: (&str, &str) = ("builtin_interfaces/Time", "int32 sec\nuint32 nanosec\n");
    const HEADER: (&str, &str) = (
        "std_msgs/Header",
        "builtin_interfaces/Time stamp\nstring frame_id\n",
    );
    const ROI: (&str, &str) = (
        "sensor_msgs/RegionOfInterest",
        "uint32 x_offset\nuint32 y_offset\nuint32 height\nuint32 width\nbool do_rectify\n",
    );
    const VECTOR3: (&str, &str) = ("geometry_msgs/Vector3", "float64 x\nfloat64 y\nfloat64 z\n");
    const QUATERNION: (&str, &str) = (
        "geometry_msgs/Quaternion",
        "float64 x 0\nfloat64 y 0\nfloat64 z 0\nfloat64 w 1\n",
    );
    const TRANSFORM: (&str, &str) = (
        "geometry_msgs/Transform",
        "Vector3 translation\nQuaternion rotation\n",
    );
    const TRANSFORM_STAMPED: (&str, &str) = (
        "geometry_msgs/TransformStamped",
        "std_msgs/Header header\nstring child_frame_id\nTransform transform\n",
    );

    fn join(main: &str, deps: &[(&str, &str)]) -> String {
        let mut s = String::from(main);
        for (name, text) in deps {
            s.push_str(SEP);
            s.push_str("\nMSG: ");
            s.push_str(name);
            s.push('\n');
            s.push_str(text);
        }
        s
    }

    /// The schema text for one of the message names in [`super`], if rgmp writes it.
    pub fn definition(name: &str) -> Option<String> {
        Some(match name {
            super::CompressedImage::NAME => join(
                "std_msgs/Header header\nstring format\nuint8[] data\n",
                &[HEADER, TIME],
            ),
            super::Image::NAME => join(
                "std_msgs/Header header\nuint32 height\nuint32 width\nstring encoding\n\
                 uint8 is_bigendian\nuint32 step\nuint8[] data\n",
                &[HEADER, TIME],
            ),
            super::JointState::NAME => join(
                "std_msgs/Header header\nstring[] name\nfloat64[] position\n\
                 float64[] velocity\nfloat64[] effort\n",
                &[HEADER, TIME],
            ),
            super::CameraInfo::NAME => join(
                "std_msgs/Header header\nuint32 height\nuint32 width\n\
                 string distortion_model\nfloat64[] d\nfloat64[9] k\nfloat64[9] r\n\
                 float64[12] p\nuint32 binning_x\nuint32 binning_y\nRegionOfInterest roi\n",
                &[HEADER, TIME, ROI],
            ),
            super::TfMessage::NAME => join(
                "geometry_msgs/TransformStamped[] transforms\n",
                &[
                    TRANSFORM_STAMPED,
                    HEADER,
                    TIME,
                    TRANSFORM,
                    VECTOR3,
                    QUATERNION,
                ],
            ),
            _ => return None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn header() -> Header {
        Header {
            stamp: Time {
                sec: 1_700_000_000,
                nanosec: 123_456_789,
            },
            frame_id: "camera_optical".into(),
        }
    }

    #[test]
    fn joint_state_layout_matches_hand_encoded_bytes() {
        let msg = JointState {
            header: Header {
                stamp: Time { sec: 3, nanosec: 4 },
                frame_id: "a".into(),
            },
            name: vec!["j".into()],
            position: vec![1.5],
            velocity: vec![],
            effort: vec![],
        };
        let mut want = vec![0, 1, 0, 0];
        want.extend_from_slice(&3i32.to_le_bytes()); // sec       @0
        want.extend_from_slice(&4u32.to_le_bytes()); // nanosec   @4
        want.extend_from_slice(&2u32.to_le_bytes()); // "a\0"     @8
        want.extend_from_slice(b"a\0");
        want.extend_from_slice(&[0, 0]); //            pad to 16
        want.extend_from_slice(&1u32.to_le_bytes()); // names     @16
        want.extend_from_slice(&2u32.to_le_bytes()); // "j\0"     @20
        want.extend_from_slice(b"j\0");
        want.extend_from_slice(&[0, 0]); //            pad to 28
        want.extend_from_slice(&1u32.to_le_bytes()); // positions @28
        want.extend_from_slice(&1.5f64.to_le_bytes()); //         @32 (8-aligned)
        want.extend_from_slice(&0u32.to_le_bytes()); // velocity  @40
        want.extend_from_slice(&0u32.to_le_bytes()); // effort    @44
        assert_eq!(msg.encode(), want);
        assert_eq!(JointState::decode(&want).unwrap(), msg);
    }

    #[test]
    fn every_message_round_trips() {
        let png = [0x89u8, b'P', b'N', b'G', 1, 2, 3];
        let ci = CompressedImage {
            header: header(),
            format: "png".into(),
            data: &png,
        };
        assert_eq!(CompressedImage::decode(&ci.encode()).unwrap(), ci);

        let depth: Vec<u8> = (0..24u8).collect();
        let im = Image {
            header: header(),
            height: 2,
            width: 3,
            encoding: "32FC1".into(),
            is_bigendian: 0,
            step: 12,
            data: &depth[..],
        };
        assert_eq!(Image::decode(&im.encode()).unwrap(), im);

        let info = CameraInfo {
            header: header(),
            height: 480,
            width: 640,
            distortion_model: "plumb_bob".into(),
            d: vec![0.0; 5],
            k: [500.0, 0.0, 320.0, 0.0, 501.0, 240.0, 0.0, 0.0, 1.0],
            r: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0],
            p: [
                500.0, 0.0, 320.0, 0.0, 0.0, 501.0, 240.0, 0.0, 0.0, 0.0, 1.0, 0.0,
            ],
            binning_x: 0,
            binning_y: 0,
            roi: RegionOfInterest {
                do_rectify: true,
                ..Default::default()
            },
        };
        assert_eq!(CameraInfo::decode(&info.encode()).unwrap(), info);

        let tf = TfMessage {
            transforms: vec![TransformStamped {
                header: Header {
                    frame_id: "world".into(),
                    ..header()
                },
                child_frame_id: "camera_optical".into(),
                translation: [-0.22, 0.0, 0.78],
                rotation: [0.1, 0.2, 0.3, (1.0f64 - 0.14).sqrt()],
            }],
        };
        assert_eq!(TfMessage::decode(&tf.encode()).unwrap(), tf);
    }

    #[test]
    fn truncated_and_garbage_payloads_are_errors() {
        let msg = JointState {
            header: header(),
            name: vec!["a".into(), "b".into()],
            position: vec![1.0, 2.0],
            velocity: vec![3.0, 4.0],
            effort: vec![],
        };
        let bytes = msg.encode();
        for n in 0..bytes.len() {
            assert!(
                JointState::decode(&bytes[..n]).is_err(),
                "prefix {n} decoded"
            );
        }
        // A huge sequence length must not allocate or panic.
        // sec, nanosec, "camera_optical" (4 + 15 bytes), padding: the name count is at 28.
        let mut bad = bytes.clone();
        bad[4 + 28..4 + 32].copy_from_slice(&u32::MAX.to_le_bytes());
        let err = JointState::decode(&bad).unwrap_err();
        assert!(err.what.contains("does not fit"), "{err}");
        let err = JointState::decode(&[0, 0, 0, 0, 1]).unwrap_err();
        assert!(err.what.contains("big-endian"), "{err}");
    }

    #[test]
    fn schema_texts_name_their_dependencies() {
        for name in [
            CompressedImage::NAME,
            Image::NAME,
            JointState::NAME,
            CameraInfo::NAME,
            TfMessage::NAME,
        ] {
            let text = schema::definition(name).unwrap();
            assert!(text.contains("MSG: std_msgs/Header"), "{name}");
            assert!(text.contains("MSG: builtin_interfaces/Time"), "{name}");
        }
        assert!(schema::definition(TfMessage::NAME)
            .unwrap()
            .contains("MSG: geometry_msgs/Quaternion"));
        assert!(schema::definition("std_msgs/msg/String").is_none());
    }
}
