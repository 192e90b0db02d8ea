//! Writing recordings: [`Recorder`] (episodes in, crash-safe MCAP out) on top of the
//! channel-level [`Sink`] that [`recover`](super::recover) shares.

use super::episode::{
    DepthImage, Episode, EpisodeMeta, EpisodeRecord, JointSample, Split, Timestamp, RECORD_FORMAT,
};
use super::messages::{self, Topic};
use super::reader::{FILE_METADATA, FILTER_KEYS_METADATA};
use super::RecordError;
use crate::JointTarget;
use image::codecs::png::CompressionType;
use image::RgbImage;
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::fs::{File, OpenOptions};
use std::io::BufWriter;
use std::path::{Path, PathBuf};

/// How a [`Recorder`] writes.
#[derive(Debug, Clone, Copy)]
pub struct RecorderOptions {
    /// PNG compression of RGB images. `Fast` keeps 640×480 at 30 Hz well within one core
    /// (see `examples/record_bench.rs`).
    pub png_compression: CompressionType,
    /// Fraction of episodes assigned to the validation split ([`Split::for_index`]).
    pub valid_fraction: f64,
    /// `fsync` the file after each episode, so a finished episode also survives power loss
    /// (a killed process loses nothing finished either way).
    pub sync: bool,
    /// Target size of an MCAP chunk in bytes; an episode's last chunk is always closed when the
    /// episode ends.
    pub chunk_size: u64,
}

impl Default for RecorderOptions {
    fn default() -> Self {
        RecorderOptions {
            png_compression: CompressionType::Fast,
            valid_fraction: 0.1,
            sync: true,
            chunk_size: 4 << 20,
        }
    }
}

/// One MCAP file with rgmp's channels: raw messages in, chunks and summary out.
pub(crate) struct Sink {
    path: PathBuf,
    writer: mcap::Writer<BufWriter<File>>,
    file: File,
    channels: [u16; Topic::ALL.len()],
    sequence: [u32; Topic::ALL.len()],
}

impl Sink {
    /// Creates `path` (never overwriting) with every channel and the file metadata, and syncs it.
    pub fn create(
        path: &Path,
        chunk_size: u64,
        file_metadata: BTreeMap<String, String>,
    ) -> Result<Self, RecordError> {
        let file = OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(path)
            .map_err(|source| match source.kind() {
                std::io::ErrorKind::AlreadyExists => RecordError::Exists {
                    path: path.to_path_buf(),
                },
                _ => RecordError::Io {
                    path: path.to_path_buf(),
                    source,
                },
            })?;
        let io = |source| RecordError::Io {
            path: path.to_path_buf(),
            source,
        };
        let mc = |source| RecordError::Write {
            path: path.to_path_buf(),
            source,
        };
        let sync_handle = file.try_clone().map_err(io)?;
        let mut writer = mcap::WriteOptions::new()
            .profile("ros2")
            .library(format!("rgmp {}", env!("CARGO_PKG_VERSION")))
            .compression(None)
            .chunk_size(Some(chunk_size))
            .create(BufWriter::with_capacity(1 << 20, file))
            .map_err(mc)?;
        let mut channels = [0u16; Topic::ALL.len()];
        for topic in Topic::ALL {
            let schema = writer
                .add_schema(
                    topic.schema_name(),
                    topic.schema_encoding(),
                    &topic.schema_data(),
                )
                .map_err(mc)?;
            channels[topic.slot()] = writer
                .add_channel(
                    schema,
                    topic.name(),
                    topic.message_encoding(),
                    &BTreeMap::new(),
                )
                .map_err(mc)?;
        }
        writer
            .write_metadata(&mcap::records::Metadata {
                name: FILE_METADATA.into(),
                metadata: file_metadata,
            })
            .map_err(mc)?;
        let mut sink = Sink {
            path: path.to_path_buf(),
            writer,
            file: sync_handle,
            channels,
            sequence: [0; Topic::ALL.len()],
        };
        sink.commit(true)?;
        Ok(sink)
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    fn mcap_err(&self, source: mcap::McapError) -> RecordError {
        RecordError::Write {
            path: self.path.clone(),
            source,
        }
    }

    pub fn write(&mut self, topic: Topic, log_time: u64, data: &[u8]) -> Result<(), RecordError> {
        let slot = topic.slot();
        let header = mcap::records::MessageHeader {
            channel_id: self.channels[slot],
            sequence: self.sequence[slot],
            log_time,
            publish_time: log_time,
        };
        self.sequence[slot] = self.sequence[slot].wrapping_add(1);
        self.writer
            .write_to_known_channel(&header, data)
            .map_err(|e| self.mcap_err(e))
    }

    /// Finishes the open chunk, flushes, and (with `sync`) waits for the disk.
    pub fn commit(&mut self, sync: bool) -> Result<(), RecordError> {
        self.writer.flush().map_err(|e| self.mcap_err(e))?;
        if sync {
            self.file.sync_data().map_err(|source| RecordError::Io {
                path: self.path.clone(),
                source,
            })?;
        }
        Ok(())
    }

    /// Writes the filter keys, the summary and the footer.
    pub fn finish(mut self, splits: &[(usize, Split)], sync: bool) -> Result<(), RecordError> {
        let mut keys: BTreeMap<String, Vec<usize>> = BTreeMap::new();
        for split in [Split::Train, Split::Valid] {
            keys.insert(split.as_str().into(), Vec::new());
        }
        for &(index, split) in splits {
            keys.entry(split.as_str().into()).or_default().push(index);
        }
        let metadata = keys
            .into_iter()
            .map(|(k, v)| (k, serde_json::to_string(&v).expect("indices serialise")))
            .collect();
        self.writer
            .write_metadata(&mcap::records::Metadata {
                name: FILTER_KEYS_METADATA.into(),
                metadata,
            })
            .map_err(|e| self.mcap_err(e))?;
        // finish() flushes the buffered writer; the mcap writer takes no calls after it.
        self.writer.finish().map_err(|e| self.mcap_err(e))?;
        if sync {
            self.file.sync_data().map_err(|source| RecordError::Io {
                path: self.path.clone(),
                source,
            })?;
        }
        Ok(())
    }
}

/// The metadata rgmp writes at the start of every recording.
pub(crate) fn file_metadata() -> BTreeMap<String, String> {
    let mut m = BTreeMap::new();
    m.insert("rgmp_version".into(), env!("CARGO_PKG_VERSION").into());
    m.insert("format".into(), RECORD_FORMAT.to_string());
    m.insert("created_ns".into(), Timestamp::now().nanos().to_string());
    if let Some(commit) = option_env!("RGMP_GIT_COMMIT") {
        m.insert("git_commit".into(), commit.into());
    }
    m
}

/// The episode in progress, encoded, in memory until it ends.
struct Pending {
    meta: EpisodeMeta,
    start: Timestamp,
    end: Timestamp,
    messages: Vec<(Topic, u64, Vec<u8>)>,
    frames: usize,
    joint_states: usize,
    depth: bool,
    camera: bool,
}

impl Pending {
    fn push(&mut self, topic: Topic, stamp: Timestamp, data: Vec<u8>) {
        self.end = self.end.max(stamp);
        self.messages.push((topic, stamp.nanos(), data));
    }
}

/// Records demonstrations into one MCAP file, one episode at a time.
///
/// An episode lives in memory from [`begin_episode`](Self::begin_episode) until
/// [`end_episode`](Self::end_episode), which writes it, finishes its chunk and syncs the file:
/// from then on it survives anything short of disk failure. Until then it can be dropped with
/// [`discard_episode`](Self::discard_episode) (e.g. to re-record it).
///
/// ```
/// use rgmp::record::{EpisodeMeta, JointSample, Recorder, Timestamp};
/// use rgmp::{JointTarget, Skill};
/// # let dir = tempfile::tempdir().unwrap();
/// let mut rec = Recorder::create(dir.path().join("teleop.mcap")).unwrap();
/// let t0 = Timestamp::now();
/// let rgb = image::RgbImage::new(4, 4);
/// rec.begin_episode(EpisodeMeta::new(Skill::TopPinch, "pick the tissue"), t0, &rgb, None).unwrap();
/// rec.push_joint_state(&JointSample { stamp: t0.add_secs(0.01), position: [0.0; 6], velocity: [0.0; 6] }).unwrap();
/// rec.discard_episode(); // a bad take: record it again
/// rec.begin_episode(EpisodeMeta::new(Skill::TopPinch, "pick the tissue"), t0.add_secs(5.0), &rgb, None).unwrap();
/// rec.push_frame(t0.add_secs(5.03), &rgb).unwrap();
/// assert_eq!(rec.end_episode(JointTarget::default()).unwrap(), 0);
/// assert_eq!(rec.finish().unwrap(), 1);
/// ```
pub struct Recorder {
    sink: Option<Sink>,
    options: RecorderOptions,
    pending: Option<Pending>,
    splits: Vec<(usize, Split)>,
}

impl Recorder {
    /// Creates a new recording at `path` with default options; fails if the file exists.
    pub fn create(path: impl AsRef<Path>) -> Result<Self, RecordError> {
        Self::create_with(path, RecorderOptions::default())
    }

    /// Creates a new recording at `path`; fails if the file exists.
    pub fn create_with(
        path: impl AsRef<Path>,
        options: RecorderOptions,
    ) -> Result<Self, RecordError> {
        let sink = Sink::create(path.as_ref(), options.chunk_size, file_metadata())?;
        Ok(Recorder {
            sink: Some(sink),
            options,
            pending: None,
            splits: Vec::new(),
        })
    }

    /// The file being written.
    pub fn path(&self) -> &Path {
        self.sink().path()
    }

    /// Episodes written (ended) so far; the next one gets this index.
    pub fn episodes_written(&self) -> usize {
        self.splits.len()
    }

    /// Whether an episode is in progress.
    pub fn in_episode(&self) -> bool {
        self.pending.is_some()
    }

    fn sink(&self) -> &Sink {
        self.sink.as_ref().expect("the sink lives until finish()")
    }

    /// Starts an episode with the image taken before the motion (and depth, if any).
    pub fn begin_episode(
        &mut self,
        meta: EpisodeMeta,
        stamp: Timestamp,
        rgb: &RgbImage,
        depth: Option<&DepthImage>,
    ) -> Result<(), RecordError> {
        if self.pending.is_some() {
            return Err(RecordError::EpisodeInProgress);
        }
        validate_meta(&meta)?;
        if rgb.width() == 0 || rgb.height() == 0 {
            return Err(invalid("rgb", "the observation image is empty"));
        }
        let mut p = Pending {
            start: stamp,
            end: stamp,
            messages: Vec::with_capacity(64),
            frames: 0,
            joint_states: 0,
            depth: depth.is_some(),
            camera: meta.provenance.camera.is_some(),
            meta,
        };
        if let Some(camera) = &p.meta.provenance.camera {
            let (info, tf) = messages::encode_camera(camera, stamp)
                .map_err(|why| invalid("provenance.camera", why))?;
            p.push(Topic::CameraInfo, stamp, info);
            p.push(Topic::TfStatic, stamp, tf);
        }
        let obs = messages::encode_png(rgb, stamp, self.options.png_compression)
            .map_err(|why| invalid("rgb", why))?;
        p.push(Topic::Observation, stamp, obs);
        if let Some(depth) = depth {
            let d = messages::encode_depth(depth, stamp).map_err(|why| invalid("depth", why))?;
            p.push(Topic::Depth, stamp, d);
        }
        self.pending = Some(p);
        Ok(())
    }

    fn pending(&mut self) -> Result<&mut Pending, RecordError> {
        self.pending.as_mut().ok_or(RecordError::NoEpisode)
    }

    /// Adds a frame taken during the motion (PNG-encoded now, on this thread).
    pub fn push_frame(&mut self, stamp: Timestamp, rgb: &RgbImage) -> Result<(), RecordError> {
        let compression = self.options.png_compression;
        let p = self.pending()?;
        let data =
            messages::encode_png(rgb, stamp, compression).map_err(|why| invalid("frame", why))?;
        p.push(Topic::Frames, stamp, data);
        p.frames += 1;
        Ok(())
    }

    /// Adds a joint-state sample.
    pub fn push_joint_state(&mut self, sample: &JointSample) -> Result<(), RecordError> {
        let p = self.pending()?;
        let data = messages::encode_joints(sample, &p.meta.joint_names)
            .map_err(|why| invalid("joint_state", why))?;
        p.push(Topic::JointStates, sample.stamp, data);
        p.joint_states += 1;
        Ok(())
    }

    /// Drops the episode in progress; returns whether there was one.
    pub fn discard_episode(&mut self) -> bool {
        self.pending.take().is_some()
    }

    /// Ends the episode with its label and writes it durably; returns its index. The split
    /// comes from [`RecorderOptions::valid_fraction`].
    pub fn end_episode(&mut self, label: JointTarget) -> Result<usize, RecordError> {
        let index = self.splits.len();
        self.end_episode_with_split(label, Split::for_index(index, self.options.valid_fraction))
    }

    /// Ends the episode with its label and an explicit split; returns its index.
    pub fn end_episode_with_split(
        &mut self,
        label: JointTarget,
        split: Split,
    ) -> Result<usize, RecordError> {
        if self.pending.is_none() {
            return Err(RecordError::NoEpisode);
        }
        if !label.is_finite() {
            return Err(invalid("label", format!("not finite: {:?}", label.0)));
        }
        let mut p = self.pending.take().expect("checked above");
        let index = self.splits.len();
        let record = EpisodeRecord {
            format: RECORD_FORMAT,
            index,
            split,
            skill: p.meta.skill,
            instruction: p.meta.instruction,
            object: p.meta.object,
            box_px: p.meta.box_px,
            scene_seed: p.meta.scene_seed,
            label,
            joint_names: p.meta.joint_names,
            rgmp_version: p.meta.provenance.rgmp_version,
            git_commit: p.meta.provenance.git_commit,
            urdf_sha256: p.meta.provenance.urdf_sha256,
            start_ns: p.start.nanos(),
            end_ns: p.end.nanos(),
            frames: p.frames,
            joint_states: p.joint_states,
            depth: p.depth,
            camera: p.camera,
        };
        let json = serde_json::to_vec(&record).expect("an episode record serialises");
        // Time order within the episode; the record closes it at its latest time.
        p.messages.sort_by_key(|(_, t, _)| *t);
        let sync = self.options.sync;
        let sink = self.sink.as_mut().expect("the sink lives until finish()");
        for (topic, t, data) in &p.messages {
            sink.write(*topic, *t, data)?;
        }
        sink.write(Topic::Episode, p.end.nanos(), &json)?;
        sink.commit(sync)?;
        self.splits.push((index, split));
        Ok(index)
    }

    /// Writes a whole episode (frames PNG-encoded in parallel); returns its index.
    pub fn write_episode(&mut self, episode: &Episode) -> Result<usize, RecordError> {
        self.begin_episode(
            episode.meta.clone(),
            episode.stamp,
            &episode.rgb,
            episode.depth.as_ref(),
        )?;
        let compression = self.options.png_compression;
        let frames: Result<Vec<Vec<u8>>, RecordError> = episode
            .frames
            .par_iter()
            .map(|f| {
                messages::encode_png(&f.rgb, f.stamp, compression)
                    .map_err(|why| invalid("frame", why))
            })
            .collect();
        let result = frames.and_then(|frames| {
            let p = self.pending()?;
            for (f, data) in episode.frames.iter().zip(frames) {
                p.push(Topic::Frames, f.stamp, data);
                p.frames += 1;
            }
            for j in &episode.joints {
                self.push_joint_state(j)?;
            }
            self.end_episode(episode.label)
        });
        if result.is_err() {
            self.discard_episode();
        }
        result
    }

    /// Writes the filter keys and the summary; returns the number of episodes written. An
    /// episode still in progress is discarded (it never ended).
    pub fn finish(mut self) -> Result<usize, RecordError> {
        self.finish_inner()
    }

    fn finish_inner(&mut self) -> Result<usize, RecordError> {
        self.pending = None;
        match self.sink.take() {
            Some(sink) => sink.finish(&self.splits, self.options.sync)?,
            None => return Ok(self.splits.len()),
        }
        Ok(self.splits.len())
    }
}

impl Drop for Recorder {
    /// A recorder dropped without [`finish`](Recorder::finish) still closes its file properly
    /// (best effort: errors are ignored; the episodes already ended are on disk anyway).
    fn drop(&mut self) {
        let _ = self.finish_inner();
    }
}

fn invalid(field: &'static str, why: impl Into<String>) -> RecordError {
    RecordError::InvalidEpisode {
        field,
        why: why.into(),
    }
}

fn validate_meta(meta: &EpisodeMeta) -> Result<(), RecordError> {
    if let Some(b) = meta.box_px {
        if b.iter().any(|v| !v.is_finite()) || b[0] > b[2] || b[1] > b[3] {
            return Err(invalid(
                "box_px",
                format!("{b:?} is not a finite [x1, y1, x2, y2] with x1 <= x2, y1 <= y2"),
            ));
        }
    }
    if meta.joint_names.iter().any(|n| n.is_empty()) {
        return Err(invalid("joint_names", "a joint name is empty"));
    }
    Ok(())
}
