//! Reading recordings: a sequential scanner over the MCAP records that groups messages into
//! episodes and reports every problem with its offset, and on top of it the episode iterator
//! ([`EpisodeReader`]), [`read_episodes`] and [`inspect`].
//!
//! The scanner needs no summary or index: it reads records in file order, checks every chunk's
//! CRC (and the data-section and summary CRCs when the file has them), and keeps an episode only
//! when all its messages arrived intact and its closing record agrees with what arrived. A
//! damaged chunk costs the episode it belongs to; reading goes on after it. A torn record ends
//! the scan.

use super::episode::{
    Episode, EpisodeMeta, EpisodeRecord, Frame, Provenance, Split, StoredEpisode, Timestamp,
    RECORD_FORMAT,
};
use super::messages::{self, Topic};
use super::RecordError;
use crate::{JointTarget, Skill};
use mcap::records::{op, Record};
use rayon::prelude::*;
use serde::Serialize;
use std::collections::{BTreeMap, HashMap, VecDeque};
use std::fs::File;
use std::io::{BufReader, Read};
use std::path::{Path, PathBuf};

/// Name of the MCAP metadata record rgmp writes first (version, format, creation time).
pub const FILE_METADATA: &str = "rgmp";
/// Name of the MCAP metadata record holding the filter keys: split name → JSON array of
/// episode indices (robomimic's "filter keys").
pub const FILTER_KEYS_METADATA: &str = "rgmp.filter_keys";

/// Which episodes to read; the default takes all.
///
/// ```
/// use rgmp::record::{EpisodeFilter, Split};
/// use rgmp::Skill;
/// let f = EpisodeFilter::default().skill(Skill::LiftUp).object("fanta").split(Split::Train);
/// assert_eq!(f.object.as_deref(), Some("fanta"));
/// ```
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EpisodeFilter {
    pub skill: Option<Skill>,
    pub object: Option<String>,
    pub split: Option<Split>,
}

impl EpisodeFilter {
    pub fn skill(mut self, skill: Skill) -> Self {
        self.skill = Some(skill);
        self
    }

    pub fn object(mut self, object: impl Into<String>) -> Self {
        self.object = Some(object.into());
        self
    }

    pub fn split(mut self, split: Split) -> Self {
        self.split = Some(split);
        self
    }

    fn matches(&self, r: &EpisodeRecord) -> bool {
        self.skill.is_none_or(|s| s == r.skill)
            && self
                .object
                .as_deref()
                .is_none_or(|o| r.object.as_deref() == Some(o))
            && self.split.is_none_or(|s| s == r.split)
    }
}

/// A summary of one episode, read without decoding its images.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EpisodeInfo {
    pub index: usize,
    pub split: Split,
    pub skill: Skill,
    pub object: Option<String>,
    pub instruction: String,
    /// RGB images: the observation plus the frames during the motion.
    pub frames: usize,
    pub joint_states: usize,
    pub depth: bool,
    pub camera: bool,
    /// From the observation to the latest message, seconds.
    pub duration_s: f64,
    pub start_ns: u64,
    pub label: JointTarget,
    pub box_px: Option<[f64; 4]>,
    pub scene_seed: Option<u64>,
    /// Byte offset of the episode's first record.
    pub offset: u64,
}

/// What [`inspect`] found in a file: its episodes and its problems.
#[derive(Debug)]
pub struct RecordingInfo {
    pub path: PathBuf,
    /// Complete, intact episodes, in file order.
    pub episodes: Vec<EpisodeInfo>,
    /// Everything wrong with the file; empty for a healthy, finished recording.
    pub problems: Vec<RecordError>,
    /// The MCAP header's profile (`ros2`), if the header was read.
    pub profile: Option<String>,
    /// The `rgmp` file metadata.
    pub metadata: BTreeMap<String, String>,
    /// The `rgmp.filter_keys` metadata, if the file has it (finished recordings do).
    pub filter_keys: Option<BTreeMap<String, Vec<usize>>>,
    /// Whether the file ends with a valid footer and end magic.
    pub finished: bool,
}

/// A message of one of rgmp's channels, as stored.
pub(crate) struct RawMessage {
    pub topic: Topic,
    pub log_time: u64,
    pub offset: u64,
    pub data: Vec<u8>,
}

/// A complete episode as stored: its messages and its closing record.
pub(crate) struct RawEpisode {
    pub record: EpisodeRecord,
    pub record_json: Vec<u8>,
    pub record_time: u64,
    pub offset: u64,
    pub messages: Vec<RawMessage>,
}

pub(crate) enum Item {
    Episode(Box<RawEpisode>),
    Problem(RecordError),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    Data,
    Summary,
    Done,
}

/// The messages since the last episode record, or since the last damage.
#[derive(Default)]
struct Run {
    messages: Vec<RawMessage>,
    /// Where and how data was lost since the last episode record.
    damage: Option<(u64, String)>,
}

/// Reads MCAP records in order and emits episodes and problems.
pub(crate) struct Scanner<R> {
    path: PathBuf,
    src: R,
    len: u64,
    offset: u64,
    state: State,
    data_crc: crc32fast::Hasher,
    summary_crc: crc32fast::Hasher,
    summary_start: u64,
    seen_header: bool,
    buf: Vec<u8>,
    schemas: HashMap<u16, (String, String)>,
    channels: HashMap<u16, Option<Topic>>,
    run: Run,
    next_index: usize,
    out: VecDeque<Item>,
    pub profile: Option<String>,
    pub metadata: Vec<(u64, mcap::records::Metadata)>,
    pub finished: bool,
}

fn op_name(opcode: u8) -> &'static str {
    match opcode {
        op::HEADER => "header",
        op::FOOTER => "footer",
        op::SCHEMA => "schema",
        op::CHANNEL => "channel",
        op::MESSAGE => "message",
        op::CHUNK => "chunk",
        op::MESSAGE_INDEX => "message index",
        op::CHUNK_INDEX => "chunk index",
        op::ATTACHMENT => "attachment",
        op::ATTACHMENT_INDEX => "attachment index",
        op::STATISTICS => "statistics",
        op::METADATA => "metadata",
        op::METADATA_INDEX => "metadata index",
        op::SUMMARY_OFFSET => "summary offset",
        op::DATA_END => "data end",
        _ => "unknown",
    }
}

impl Scanner<BufReader<File>> {
    pub fn open(path: &Path) -> Result<Self, RecordError> {
        let io = |source| RecordError::Io {
            path: path.to_path_buf(),
            source,
        };
        let file = File::open(path).map_err(io)?;
        let meta = file.metadata().map_err(io)?;
        if meta.is_dir() {
            return Err(io(std::io::Error::other("is a directory, not a file")));
        }
        Scanner::new(
            path.to_path_buf(),
            BufReader::with_capacity(1 << 20, file),
            meta.len(),
        )
    }
}

impl<R: Read> Scanner<R> {
    /// Checks the start magic of a `len`-byte source.
    pub fn new(path: PathBuf, mut src: R, len: u64) -> Result<Self, RecordError> {
        let mut magic = [0u8; 8];
        if len < 8 {
            return Err(RecordError::NotMcap { path });
        }
        src.read_exact(&mut magic)
            .map_err(|source| RecordError::Io {
                path: path.clone(),
                source,
            })?;
        if magic != mcap::MAGIC {
            return Err(RecordError::NotMcap { path });
        }
        let mut data_crc = crc32fast::Hasher::new();
        data_crc.update(&magic);
        Ok(Scanner {
            path,
            src,
            len,
            offset: 8,
            state: State::Data,
            data_crc,
            summary_crc: crc32fast::Hasher::new(),
            summary_start: 0,
            seen_header: false,
            buf: Vec::new(),
            schemas: HashMap::new(),
            channels: HashMap::new(),
            run: Run::default(),
            next_index: 0,
            out: VecDeque::new(),
            profile: None,
            metadata: Vec::new(),
            finished: false,
        })
    }

    pub fn path(&self) -> &Path {
        &self.path
    }

    pub fn next_item(&mut self) -> Option<Item> {
        loop {
            if let Some(item) = self.out.pop_front() {
                return Some(item);
            }
            if self.state == State::Done {
                return None;
            }
            self.step();
        }
    }

    fn problem(&mut self, e: RecordError) {
        self.out.push_back(Item::Problem(e));
    }

    fn corrupt(&mut self, offset: u64, what: impl Into<String>) {
        let e = RecordError::Corrupt {
            path: self.path.clone(),
            offset,
            what: what.into(),
        };
        self.problem(e);
    }

    fn truncated(&mut self, offset: u64, what: impl Into<String>) {
        self.close_dangling_run();
        let e = RecordError::Truncated {
            path: self.path.clone(),
            offset,
            what: what.into(),
        };
        self.problem(e);
        self.state = State::Done;
    }

    fn io_failure(&mut self, source: std::io::Error) {
        let e = RecordError::Io {
            path: self.path.clone(),
            source,
        };
        self.problem(e);
        self.state = State::Done;
    }

    /// Messages that no episode record closed: an episode cut off by a crash or damage.
    fn close_dangling_run(&mut self) {
        let run = std::mem::take(&mut self.run);
        if let Some(offset) = run
            .messages
            .first()
            .map(|m| m.offset)
            .or(run.damage.as_ref().map(|d| d.0))
        {
            let e = RecordError::BadEpisode {
                path: self.path.clone(),
                offset,
                episode: None,
                what: format!(
                    "{} messages are not closed by an episode record (the episode was cut off); dropped",
                    run.messages.len()
                ),
            };
            self.problem(e);
        }
    }

    /// Reads one top-level record (or the end of the file) and handles it.
    fn step(&mut self) {
        let at = self.offset;
        let left = self.len - at;
        if left == 0 {
            match self.state {
                State::Data => {
                    self.close_dangling_run();
                    let e = RecordError::Unfinished {
                        path: self.path.clone(),
                        offset: at,
                    };
                    self.problem(e);
                    self.state = State::Done;
                }
                _ => self.truncated(at, "file ends in the summary section, before the footer"),
            }
            return;
        }
        if left < 9 {
            return self.truncated(
                at,
                format!("file ends inside a record header ({left} bytes)"),
            );
        }
        let mut head = [0u8; 9];
        if let Err(e) = self.src.read_exact(&mut head) {
            return self.io_failure(e);
        }
        let opcode = head[0];
        let rlen = u64::from_le_bytes(head[1..9].try_into().expect("8 bytes"));
        if rlen > left - 9 {
            return self.truncated(
                at,
                format!(
                    "{} record (opcode {opcode:#04x}) of {rlen} bytes, but only {} bytes are left",
                    op_name(opcode),
                    left - 9
                ),
            );
        }
        // rlen <= file length, so the buffer is bounded by what is really there.
        self.buf.clear();
        self.buf.resize(rlen as usize, 0);
        if let Err(e) = self.src.read_exact(&mut self.buf) {
            return self.io_failure(e);
        }
        self.offset = at + 9 + rlen;
        let body = std::mem::take(&mut self.buf);
        match (self.state, opcode) {
            (_, op::DATA_END) => self.data_end(at, &body),
            (_, op::FOOTER) => self.footer(at, &head, &body),
            (State::Data, _) => {
                self.data_crc.update(&head);
                self.data_crc.update(&body);
                self.data_record(at, opcode, &body);
            }
            _ => {
                self.summary_crc.update(&head);
                self.summary_crc.update(&body);
                if opcode == op::CHUNK || opcode == op::MESSAGE {
                    self.corrupt(
                        at,
                        format!("{} record in the summary section", op_name(opcode)),
                    );
                }
            }
        }
        self.buf = body;
    }

    fn data_record(&mut self, at: u64, opcode: u8, body: &[u8]) {
        if opcode == op::HEADER {
            if self.seen_header {
                return self.corrupt(at, "a second header record");
            }
            self.seen_header = true;
            match parse(opcode, body) {
                Ok(Record::Header(h)) => self.profile = Some(h.profile),
                Ok(_) => unreachable!("parse_record keeps the opcode"),
                Err(e) => self.corrupt(at, format!("header record does not parse: {e}")),
            }
            return;
        }
        if !self.seen_header {
            self.seen_header = true;
            self.corrupt(at, "the first record is not a header");
        }
        match opcode {
            op::CHUNK => self.chunk(at, &head_of(op::CHUNK, body.len()), body),
            op::SCHEMA | op::CHANNEL | op::MESSAGE | op::METADATA => match parse(opcode, body) {
                Ok(rec) => self.handle(at, rec),
                Err(e) => {
                    self.damage(
                        at,
                        format!("{} record at offset {at} does not parse", op_name(opcode)),
                    );
                    self.corrupt(
                        at,
                        format!("{} record does not parse: {e}", op_name(opcode)),
                    );
                }
            },
            op::MESSAGE_INDEX
            | op::CHUNK_INDEX
            | op::ATTACHMENT
            | op::ATTACHMENT_INDEX
            | op::STATISTICS
            | op::METADATA_INDEX
            | op::SUMMARY_OFFSET => {}
            0x80..=0xff => {} // private records of other writers
            other => {
                self.damage(
                    at,
                    format!("unknown record opcode {other:#04x} at offset {at}"),
                );
                self.corrupt(at, format!("unknown record opcode {other:#04x} (skipped)"));
            }
        }
    }

    fn chunk(&mut self, at: u64, head: &[u8; 9], body: &[u8]) {
        match chunk_records(head, body) {
            Ok(records) => {
                for rec in records {
                    self.handle(at, rec);
                }
            }
            Err(e) => {
                self.damage(at, format!("chunk at offset {at} is damaged: {e}"));
                self.corrupt(at, format!("chunk is damaged: {e}"));
            }
        }
    }

    /// Data at `at` was lost. The messages gathered so far cannot form a complete episode and
    /// are dropped. rgmp's writer ends every episode at a chunk boundary, so the messages that
    /// follow are either the rest of the damaged episode (whose counts will then not add up) or
    /// a whole later episode (whose will).
    fn damage(&mut self, at: u64, what: String) {
        self.run.messages.clear();
        if self.run.damage.is_none() {
            self.run.damage = Some((at, what));
        }
    }

    fn handle(&mut self, at: u64, rec: Record<'_>) {
        match rec {
            Record::Schema { header, .. } => {
                self.schemas
                    .insert(header.id, (header.name, header.encoding));
            }
            Record::Channel(c) => {
                let schema = self
                    .schemas
                    .get(&c.schema_id)
                    .map(|(name, _)| name.as_str())
                    .unwrap_or("");
                let topic = match Topic::of_channel(&c.topic, schema, &c.message_encoding) {
                    None => None,
                    Some(Ok(t)) => Some(t),
                    Some(Err(why)) => {
                        self.corrupt(at, why);
                        None
                    }
                };
                self.channels.insert(c.id, topic);
            }
            Record::Message { header, data } => match self.channels.get(&header.channel_id) {
                None => self.damage(
                    at,
                    format!(
                        "message at offset {at} is on undeclared channel {}",
                        header.channel_id
                    ),
                ),
                Some(None) => {}
                Some(Some(Topic::Episode)) => self.close_run(at, header.log_time, &data),
                Some(Some(topic)) => {
                    let topic = *topic;
                    self.run.messages.push(RawMessage {
                        topic,
                        log_time: header.log_time,
                        offset: at,
                        data: data.into_owned(),
                    });
                }
            },
            Record::Metadata(m) => self.metadata.push((at, m)),
            _ => {}
        }
    }

    fn close_run(&mut self, at: u64, log_time: u64, json: &[u8]) {
        let run = std::mem::take(&mut self.run);
        let start = run.messages.first().map_or(at, |m| m.offset);
        let path = self.path.clone();
        let bad = |episode, what: String| RecordError::BadEpisode {
            path: path.clone(),
            offset: start,
            episode,
            what,
        };
        let record: EpisodeRecord = match serde_json::from_slice(json) {
            Ok(r) => r,
            Err(e) => {
                let e = bad(None, format!("episode record does not parse: {e}; dropped"));
                return self.problem(e);
            }
        };
        let index = Some(record.index);
        if record.format != RECORD_FORMAT {
            let e = bad(
                index,
                format!("episode record format {} is not supported", record.format),
            );
            return self.problem(e);
        }
        let expected_index = self.next_index;
        self.next_index = record.index + 1;
        let damage = run.damage.map(|(_, what)| what);
        if let Some(what) = &damage {
            if record.index > expected_index {
                let e = RecordError::BadEpisode {
                    path: path.clone(),
                    offset: start,
                    episode: Some(expected_index),
                    what: format!("episodes {expected_index}..{} lost: {what}", record.index),
                };
                self.problem(e);
            }
        }
        let count = |t: Topic| run.messages.iter().filter(|m| m.topic == t).count();
        let expected = [
            (Topic::Observation, 1),
            (Topic::Depth, record.depth as usize),
            (Topic::Frames, record.frames),
            (Topic::JointStates, record.joint_states),
            (Topic::CameraInfo, record.camera as usize),
            (Topic::TfStatic, record.camera as usize),
        ];
        for (topic, want) in expected {
            let got = count(topic);
            if got != want {
                let what = match &damage {
                    Some(d) => format!("{d}; episode dropped"),
                    None => format!(
                        "{} has {got} messages, its record says {want}; dropped",
                        topic.name()
                    ),
                };
                return self.problem(bad(index, what));
            }
        }
        let obs_time = run
            .messages
            .iter()
            .find(|m| m.topic == Topic::Observation)
            .map(|m| m.log_time);
        if obs_time != Some(record.start_ns) {
            let what = format!(
                "observation time {obs_time:?} differs from the record's start {}; dropped",
                record.start_ns
            );
            return self.problem(bad(index, what));
        }
        self.out.push_back(Item::Episode(Box::new(RawEpisode {
            record,
            record_json: json.to_vec(),
            record_time: log_time,
            offset: start,
            messages: run.messages,
        })));
    }

    fn data_end(&mut self, at: u64, body: &[u8]) {
        if self.state != State::Data {
            return self.corrupt(at, "a second data end record");
        }
        self.close_dangling_run();
        let computed = std::mem::take(&mut self.data_crc).finalize();
        match mcap::parse_record(op::DATA_END, body) {
            Ok(Record::DataEnd(d)) => {
                if d.data_section_crc != 0 && d.data_section_crc != computed {
                    self.corrupt(
                        at,
                        format!(
                            "data section CRC mismatch (stored {:08x}, computed {computed:08x}): \
                             a byte before this offset changed",
                            d.data_section_crc
                        ),
                    );
                }
            }
            Ok(_) => unreachable!("parse_record keeps the opcode"),
            Err(e) => self.corrupt(at, format!("data end record does not parse: {e}")),
        }
        self.state = State::Summary;
        self.summary_start = self.offset;
    }

    fn footer(&mut self, at: u64, head: &[u8; 9], body: &[u8]) {
        if self.state == State::Data {
            self.close_dangling_run();
            self.corrupt(at, "footer without a data end record");
        }
        self.state = State::Done;
        let mut ok = true;
        if body.len() != 20 {
            self.corrupt(
                at,
                format!("footer record is {} bytes, expected 20", body.len()),
            );
            ok = false;
        } else {
            let summary_start = u64::from_le_bytes(body[0..8].try_into().expect("8 bytes"));
            let stored = u32::from_le_bytes(body[16..20].try_into().expect("4 bytes"));
            let mut crc = std::mem::take(&mut self.summary_crc);
            crc.update(head);
            crc.update(&body[..16]);
            let computed = crc.finalize();
            if stored != 0 && stored != computed {
                self.corrupt(
                    at,
                    format!("summary CRC mismatch (stored {stored:08x}, computed {computed:08x})"),
                );
                ok = false;
            }
            if summary_start != 0 && summary_start != self.summary_start {
                self.corrupt(
                    at,
                    format!(
                        "footer says the summary starts at {summary_start}, it starts at {}",
                        self.summary_start
                    ),
                );
                ok = false;
            }
        }
        let at = self.offset;
        let left = self.len - at;
        if left < 8 {
            return self.truncated(at, "file ends before the end magic");
        }
        let mut magic = [0u8; 8];
        if let Err(e) = self.src.read_exact(&mut magic) {
            return self.io_failure(e);
        }
        if magic != mcap::MAGIC {
            self.corrupt(at, "bad end magic");
            ok = false;
        }
        if left > 8 {
            self.corrupt(at + 8, format!("{} bytes after the end magic", left - 8));
            ok = false;
        }
        self.offset = self.len;
        self.finished = ok;
    }
}

fn head_of(opcode: u8, len: usize) -> [u8; 9] {
    let mut head = [0u8; 9];
    head[0] = opcode;
    head[1..].copy_from_slice(&(len as u64).to_le_bytes());
    head
}

/// `mcap::parse_record` after checking that every length-prefixed field fits in `body`: the
/// parser allocates a string's declared length before reading it, so a corrupt length would
/// otherwise ask for gigabytes.
fn parse(opcode: u8, body: &[u8]) -> Result<Record<'_>, String> {
    check_lengths(opcode, body)?;
    mcap::parse_record(opcode, body).map_err(|e| e.to_string())
}

fn check_lengths(opcode: u8, body: &[u8]) -> Result<(), String> {
    struct Cur<'a>(&'a [u8]);
    impl Cur<'_> {
        fn skip(&mut self, n: usize) -> Result<(), String> {
            if self.0.len() < n {
                return Err(format!("record ends {} bytes early", n - self.0.len()));
            }
            self.0 = &self.0[n..];
            Ok(())
        }
        fn len32(&mut self) -> Result<usize, String> {
            let b: [u8; 4] = self
                .0
                .get(..4)
                .and_then(|b| b.try_into().ok())
                .ok_or("record ends inside a length field")?;
            self.0 = &self.0[4..];
            Ok(u32::from_le_bytes(b) as usize)
        }
        fn string(&mut self) -> Result<(), String> {
            let n = self.len32()?;
            self.skip(n)
                .map_err(|_| format!("a string of {n} bytes does not fit in its record"))
        }
        fn map(&mut self) -> Result<(), String> {
            let n = self.len32()?;
            if self.0.len() < n {
                return Err(format!("a map of {n} bytes does not fit in its record"));
            }
            let mut inner = Cur(&self.0[..n]);
            while !inner.0.is_empty() {
                inner.string()?;
                inner.string()?;
            }
            self.0 = &self.0[n..];
            Ok(())
        }
    }
    let mut c = Cur(body);
    match opcode {
        op::HEADER => {
            c.string()?;
            c.string()
        }
        op::SCHEMA => {
            c.skip(2)?;
            c.string()?;
            c.string()
        }
        op::CHANNEL => {
            c.skip(4)?;
            c.string()?;
            c.string()?;
            c.map()
        }
        op::METADATA => {
            c.string()?;
            c.map()
        }
        op::CHUNK => {
            c.skip(28)?;
            c.string()?;
            c.skip(8)
        }
        op::MESSAGE => c.skip(22),
        op::DATA_END => c.skip(4),
        other => Err(format!("rgmp does not parse {} records", op_name(other))),
    }
}

/// The records inside a chunk. The chunk's CRC is checked before any record is parsed.
/// Uncompressed chunks (all rgmp writes) are framed here, each record checked against the
/// chunk's end; compressed ones go through the `mcap` crate's reader with a bounded size.
fn chunk_records(head: &[u8; 9], body: &[u8]) -> Result<Vec<Record<'static>>, String> {
    let Record::Chunk { header, data } = parse(op::CHUNK, body)? else {
        unreachable!("parse_record keeps the opcode")
    };
    if !header.compression.is_empty() {
        // A panic in the decoder of a foreign compressed chunk must not take the reader down.
        return std::panic::catch_unwind(|| compressed_chunk_records(head, body))
            .unwrap_or_else(|_| Err("the compressed chunk could not be decoded".into()));
    }
    if header.uncompressed_size != data.len() as u64 {
        return Err(format!(
            "uncompressed chunk holds {} bytes but says {}",
            data.len(),
            header.uncompressed_size
        ));
    }
    if header.uncompressed_crc != 0 {
        let crc = crc32fast::hash(&data);
        if crc != header.uncompressed_crc {
            return Err(format!(
                "chunk CRC mismatch (stored {:08x}, computed {crc:08x})",
                header.uncompressed_crc
            ));
        }
    }
    let mut records = Vec::new();
    let mut rest: &[u8] = &data;
    while !rest.is_empty() {
        if rest.len() < 9 {
            return Err("the chunk ends inside a record header".into());
        }
        let opcode = rest[0];
        let len = u64::from_le_bytes(rest[1..9].try_into().expect("8 bytes"));
        if len > (rest.len() - 9) as u64 {
            return Err(format!(
                "a {} record of {len} bytes overruns the chunk",
                op_name(opcode)
            ));
        }
        let (rec, tail) = rest[9..].split_at(len as usize);
        if !matches!(opcode, op::SCHEMA | op::CHANNEL | op::MESSAGE) {
            return Err(format!("a {} record inside a chunk", op_name(opcode)));
        }
        records.push(parse(opcode, rec)?.into_owned());
        rest = tail;
    }
    Ok(records)
}

fn compressed_chunk_records(head: &[u8; 9], body: &[u8]) -> Result<Vec<Record<'static>>, String> {
    use mcap::sans_io::linear_reader::{LinearReadEvent, LinearReader, LinearReaderOptions};
    let limit = body
        .len()
        .saturating_mul(256)
        .clamp(16 << 20, 1 << 30)
        .max(body.len());
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default()
            .with_skip_start_magic(true)
            .with_skip_end_magic(true)
            .with_prevalidate_chunk_crcs(true)
            .with_record_length_limit(limit),
    );
    let mut input: &[u8] = head;
    let mut rest: &[u8] = body;
    let mut records = Vec::new();
    while let Some(event) = reader.next_event() {
        match event.map_err(|e| e.to_string())? {
            LinearReadEvent::ReadRequest(need) => {
                if input.is_empty() {
                    input = std::mem::take(&mut rest);
                }
                let n = need.min(input.len());
                reader.insert(n).copy_from_slice(&input[..n]);
                reader.notify_read(n);
                input = &input[n..];
            }
            LinearReadEvent::Record { opcode, data } => {
                if !matches!(opcode, op::SCHEMA | op::CHANNEL | op::MESSAGE) {
                    return Err(format!("a {} record inside a chunk", op_name(opcode)));
                }
                records.push(parse(opcode, data)?.into_owned());
            }
        }
    }
    Ok(records)
}

impl RawEpisode {
    pub fn info(&self) -> EpisodeInfo {
        let r = &self.record;
        EpisodeInfo {
            index: r.index,
            split: r.split,
            skill: r.skill,
            object: r.object.clone(),
            instruction: r.instruction.clone(),
            frames: r.frames + 1,
            joint_states: r.joint_states,
            depth: r.depth,
            camera: r.camera,
            duration_s: r.end_ns.saturating_sub(r.start_ns) as f64 * 1e-9,
            start_ns: r.start_ns,
            label: r.label,
            box_px: r.box_px,
            scene_seed: r.scene_seed,
            offset: self.offset,
        }
    }

    /// Decodes every message (images in parallel) into an episode.
    pub fn decode(self, path: &Path) -> Result<StoredEpisode, RecordError> {
        let r = self.record;
        let bad = |m: &RawMessage, what: String| RecordError::BadEpisode {
            path: path.to_path_buf(),
            offset: m.offset,
            episode: Some(r.index),
            what: format!("{}: {what}", m.topic.name()),
        };
        let of = |t: Topic| self.messages.iter().filter(move |m| m.topic == t);
        let obs = of(Topic::Observation).next().expect("counted when read");
        let rgb = messages::decode_png(&obs.data).map_err(|w| bad(obs, w))?;
        let depth = of(Topic::Depth)
            .next()
            .map(|m| messages::decode_depth(&m.data).map_err(|w| bad(m, w)))
            .transpose()?;
        let frame_msgs: Vec<&RawMessage> = of(Topic::Frames).collect();
        let frames = frame_msgs
            .par_iter()
            .map(|m| {
                Ok(Frame {
                    stamp: Timestamp(m.log_time),
                    rgb: messages::decode_png(&m.data).map_err(|w| bad(m, w))?,
                })
            })
            .collect::<Result<Vec<_>, RecordError>>()?;
        let joints = of(Topic::JointStates)
            .map(|m| {
                messages::decode_joints(&m.data, Timestamp(m.log_time), &r.joint_names)
                    .map_err(|w| bad(m, w))
            })
            .collect::<Result<Vec<_>, _>>()?;
        let camera = match (of(Topic::CameraInfo).next(), of(Topic::TfStatic).next()) {
            (Some(info), Some(tf)) => {
                Some(messages::decode_camera(&info.data, &tf.data).map_err(|w| bad(info, w))?)
            }
            _ => None,
        };
        let stamp = Timestamp(obs.log_time);
        Ok(StoredEpisode {
            index: r.index,
            split: r.split,
            episode: Episode {
                meta: EpisodeMeta {
                    skill: r.skill,
                    instruction: r.instruction,
                    object: r.object,
                    box_px: r.box_px,
                    scene_seed: r.scene_seed,
                    joint_names: r.joint_names,
                    provenance: Provenance {
                        rgmp_version: r.rgmp_version,
                        git_commit: r.git_commit,
                        urdf_sha256: r.urdf_sha256,
                        camera,
                    },
                },
                stamp,
                rgb,
                depth,
                frames,
                joints,
                label: r.label,
            },
        })
    }
}

/// Iterates the episodes of a recording, in file order, optionally filtered.
///
/// Each problem found on the way is yielded as an `Err` (iteration goes on past a damaged
/// episode, and ends at a torn record); a recording that was never finished ends with
/// [`RecordError::Unfinished`] after its last complete episode.
pub struct EpisodeReader<R = BufReader<File>> {
    scanner: Scanner<R>,
    filter: EpisodeFilter,
}

impl EpisodeReader<BufReader<File>> {
    /// Opens a recording; fails if it cannot be read or is not MCAP.
    pub fn open(path: impl AsRef<Path>) -> Result<Self, RecordError> {
        Ok(EpisodeReader {
            scanner: Scanner::open(path.as_ref())?,
            filter: EpisodeFilter::default(),
        })
    }
}

impl<'a> EpisodeReader<&'a [u8]> {
    /// Reads a recording held in memory; `name` is used in errors.
    pub fn from_bytes(name: impl Into<PathBuf>, bytes: &'a [u8]) -> Result<Self, RecordError> {
        Ok(EpisodeReader {
            scanner: Scanner::new(name.into(), bytes, bytes.len() as u64)?,
            filter: EpisodeFilter::default(),
        })
    }
}

impl<R: Read> EpisodeReader<R> {
    /// Only yield episodes that match `filter` (others are not decoded).
    pub fn with_filter(mut self, filter: EpisodeFilter) -> Self {
        self.filter = filter;
        self
    }
}

impl<R: Read> Iterator for EpisodeReader<R> {
    type Item = Result<StoredEpisode, RecordError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            match self.scanner.next_item()? {
                Item::Problem(e) => return Some(Err(e)),
                Item::Episode(raw) if self.filter.matches(&raw.record) => {
                    return Some(raw.decode(self.scanner.path()))
                }
                Item::Episode(_) => {}
            }
        }
    }
}

/// All episodes of a recording that match `filter`; the first problem is the error.
pub fn read_episodes(
    path: impl AsRef<Path>,
    filter: &EpisodeFilter,
) -> Result<Vec<StoredEpisode>, RecordError> {
    EpisodeReader::open(path)?
        .with_filter(filter.clone())
        .collect()
}

/// Lists a recording's episodes and problems without decoding images. Never fails: a file
/// that cannot be read at all has that as its one problem.
pub fn inspect(path: impl AsRef<Path>) -> RecordingInfo {
    let path = path.as_ref();
    match Scanner::open(path) {
        Ok(scanner) => summarise(scanner),
        Err(e) => failed(path.to_path_buf(), e),
    }
}

/// [`inspect`] for a recording held in memory; `name` is used in errors.
pub fn inspect_bytes(name: impl Into<PathBuf>, bytes: &[u8]) -> RecordingInfo {
    let name = name.into();
    match Scanner::new(name.clone(), bytes, bytes.len() as u64) {
        Ok(scanner) => summarise(scanner),
        Err(e) => failed(name, e),
    }
}

fn failed(path: PathBuf, e: RecordError) -> RecordingInfo {
    RecordingInfo {
        path,
        episodes: Vec::new(),
        problems: vec![e],
        profile: None,
        metadata: BTreeMap::new(),
        filter_keys: None,
        finished: false,
    }
}

fn summarise<R: Read>(mut scanner: Scanner<R>) -> RecordingInfo {
    let mut episodes = Vec::new();
    let mut problems = Vec::new();
    while let Some(item) = scanner.next_item() {
        match item {
            Item::Episode(raw) => episodes.push(raw.info()),
            Item::Problem(e) => problems.push(e),
        }
    }
    let mut metadata = BTreeMap::new();
    let mut filter_keys = None;
    for (at, m) in std::mem::take(&mut scanner.metadata) {
        match m.name.as_str() {
            FILE_METADATA => metadata = m.metadata,
            FILTER_KEYS_METADATA => {
                let parsed: Result<BTreeMap<String, Vec<usize>>, String> = m
                    .metadata
                    .iter()
                    .map(|(k, v)| {
                        serde_json::from_str(v)
                            .map(|ids| (k.clone(), ids))
                            .map_err(|e| format!("filter key {k:?} is not a JSON index list: {e}"))
                    })
                    .collect();
                match parsed {
                    Ok(keys) => filter_keys = Some(keys),
                    Err(what) => problems.push(RecordError::Corrupt {
                        path: scanner.path().to_path_buf(),
                        offset: at,
                        what,
                    }),
                }
            }
            _ => {}
        }
    }
    RecordingInfo {
        path: scanner.path().to_path_buf(),
        episodes,
        problems,
        profile: scanner.profile.take(),
        metadata,
        filter_keys,
        finished: scanner.finished,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::record::writer::{file_metadata, Sink};

    fn record(frames: usize) -> EpisodeRecord {
        EpisodeRecord {
            format: RECORD_FORMAT,
            index: 0,
            split: Split::Train,
            skill: Skill::SideGrasp,
            instruction: String::new(),
            object: None,
            box_px: None,
            scene_seed: None,
            label: JointTarget::default(),
            joint_names: crate::record::ARM_JOINT_NAMES.map(str::to_string),
            rgmp_version: "0".into(),
            git_commit: None,
            urdf_sha256: None,
            start_ns: 1,
            end_ns: 1,
            frames,
            joint_states: 0,
            depth: false,
            camera: false,
        }
    }

    #[test]
    fn a_record_that_disagrees_with_its_messages_drops_the_episode() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("counts.mcap");
        let mut sink = Sink::create(&path, 1 << 20, file_metadata()).unwrap();
        let rgb = image::RgbImage::new(2, 2);
        let obs = messages::encode_png(&rgb, Timestamp(1), Default::default()).unwrap();
        // Episode 0 claims two frames but has none; the next one is fine.
        for frames in [2, 0] {
            sink.write(Topic::Observation, 1, &obs).unwrap();
            let json = serde_json::to_vec(&record(frames)).unwrap();
            sink.write(Topic::Episode, 1, &json).unwrap();
            sink.commit(false).unwrap();
        }
        // A message that no record closes.
        sink.write(Topic::Observation, 2, &obs).unwrap();
        sink.finish(&[], false).unwrap();

        let info = inspect(&path);
        assert_eq!(info.episodes.len(), 1);
        let text: Vec<String> = info.problems.iter().map(|p| p.to_string()).collect();
        assert_eq!(text.len(), 2, "{text:?}");
        assert!(
            text[0].contains("has 0 messages, its record says 2"),
            "{text:?}"
        );
        assert!(
            text[1].contains("not closed by an episode record"),
            "{text:?}"
        );
    }
}

#[cfg(test)]
mod length_tests {
    use super::*;

    #[test]
    fn a_corrupt_string_length_is_an_error_not_a_huge_allocation() {
        // Found by the fuzzer: a chunk header whose compression string claims ~4 GB.
        let mut body = vec![0u8; 28];
        body.extend_from_slice(&0xf573_9abd_u32.to_le_bytes());
        body.extend_from_slice(b"zstd");
        body.extend_from_slice(&[0; 8]);
        let err = parse(op::CHUNK, &body).unwrap_err();
        assert!(err.contains("does not fit"), "{err}");
        let err = chunk_records(&head_of(op::CHUNK, body.len()), &body).unwrap_err();
        assert!(err.contains("does not fit"), "{err}");
        // A channel whose metadata map overruns its record.
        let mut ch = vec![1, 0, 1, 0];
        for s in ["/t", "cdr"] {
            ch.extend_from_slice(&(s.len() as u32).to_le_bytes());
            ch.extend_from_slice(s.as_bytes());
        }
        ch.extend_from_slice(&u32::MAX.to_le_bytes());
        assert!(parse(op::CHANNEL, &ch).unwrap_err().contains("map"));
    }
}
