//! Rebuilding a damaged or unfinished recording: every complete, intact episode is copied
//! byte for byte into a new, finished file; the torn tail and damaged episodes are dropped.

use super::reader::{Item, Scanner, FILE_METADATA};
use super::writer::{file_metadata, Sink};
use super::RecordError;
use super::{episode::Split, messages::Topic};
use std::path::{Path, PathBuf};

/// What [`recover`] kept and dropped.
#[derive(Debug)]
pub struct RecoverReport {
    pub output: PathBuf,
    /// Indices of the episodes kept, in file order.
    pub kept: Vec<usize>,
    /// The problems found in the input (what was dropped, and why).
    pub problems: Vec<RecordError>,
}

/// Reads `input` sequentially (no summary or index needed) and writes its complete episodes to
/// `output`, a new, finished recording with a summary. Fails if `input` is not MCAP at all or
/// `output` exists.
///
/// ```
/// use rgmp::record::{recover, EpisodeMeta, Recorder, Timestamp, RecordError};
/// use rgmp::{JointTarget, Skill};
/// # let dir = tempfile::tempdir().unwrap();
/// let path = dir.path().join("killed.mcap");
/// let mut rec = Recorder::create(&path).unwrap();
/// let rgb = image::RgbImage::new(4, 4);
/// rec.begin_episode(EpisodeMeta::new(Skill::LiftUp, "lift"), Timestamp::now(), &rgb, None).unwrap();
/// rec.end_episode(JointTarget::default()).unwrap();
/// std::mem::forget(rec); // as if the process died: no summary, no footer
///
/// let report = recover(&path, dir.path().join("fixed.mcap")).unwrap();
/// assert_eq!(report.kept, [0]);
/// assert!(matches!(report.problems[..], [RecordError::Unfinished { .. }]));
/// ```
pub fn recover(
    input: impl AsRef<Path>,
    output: impl AsRef<Path>,
) -> Result<RecoverReport, RecordError> {
    let (input, output) = (input.as_ref(), output.as_ref());
    let same = match (input.canonicalize(), output.canonicalize()) {
        (Ok(a), Ok(b)) => a == b,
        _ => false,
    };
    if same || output.exists() {
        return Err(RecordError::Exists {
            path: output.to_path_buf(),
        });
    }
    let mut scanner = Scanner::open(input)?;
    let mut sink: Option<Sink> = None;
    let mut kept = Vec::new();
    let mut splits: Vec<(usize, Split)> = Vec::new();
    let mut problems = Vec::new();
    while let Some(item) = scanner.next_item() {
        match item {
            Item::Problem(e) => problems.push(e),
            Item::Episode(raw) => {
                let sink = match &mut sink {
                    Some(s) => s,
                    None => sink.insert(Sink::create(
                        output,
                        4 << 20,
                        source_metadata(&scanner, input),
                    )?),
                };
                for m in &raw.messages {
                    sink.write(m.topic, m.log_time, &m.data)?;
                }
                sink.write(Topic::Episode, raw.record_time, &raw.record_json)?;
                sink.commit(false)?;
                kept.push(raw.record.index);
                splits.push((raw.record.index, raw.record.split));
            }
        }
    }
    let sink = match sink {
        Some(s) => s,
        None => Sink::create(output, 4 << 20, source_metadata(&scanner, input))?,
    };
    sink.finish(&splits, true)?;
    Ok(RecoverReport {
        output: output.to_path_buf(),
        kept,
        problems,
    })
}

/// The input's `rgmp` metadata (or fresh metadata), noting where it was recovered from.
fn source_metadata<R: std::io::Read>(
    scanner: &Scanner<R>,
    input: &Path,
) -> std::collections::BTreeMap<String, String> {
    let mut m = scanner
        .metadata
        .iter()
        .find(|(_, m)| m.name == FILE_METADATA)
        .map(|(_, m)| m.metadata.clone())
        .unwrap_or_else(file_metadata);
    m.insert("recovered_from".into(), input.display().to_string());
    m.insert(
        "recovered_ns".into(),
        super::Timestamp::now().nanos().to_string(),
    );
    m
}
