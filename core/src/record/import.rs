//! Importing the reference implementation's dataset layout: a folder of images, each named by
//! its six joint angles in degrees (`a1,a2,a3,a4,a5,a6.png`), one episode per image. A folder
//! with `train/` and `valid/` subfolders (the reference's split) keeps that split.

use super::episode::{EpisodeMeta, Provenance, Split, Timestamp};
use super::writer::{Recorder, RecorderOptions};
use super::RecordError;
use crate::scene::Camera;
use crate::types::DOF;
use crate::{JointTarget, Skill};
use rayon::prelude::*;
use std::path::{Path, PathBuf};

/// What every imported episode is about.
#[derive(Debug, Clone)]
pub struct ImportOptions {
    pub skill: Skill,
    pub instruction: String,
    pub object: Option<String>,
    /// The camera calibration, if known.
    pub camera: Option<Camera>,
    pub recorder: RecorderOptions,
}

impl ImportOptions {
    pub fn new(skill: Skill) -> Self {
        ImportOptions {
            skill,
            instruction: String::new(),
            object: None,
            camera: None,
            recorder: RecorderOptions::default(),
        }
    }
}

/// What [`import_folder`] did.
#[derive(Debug, Clone, PartialEq)]
pub struct ImportReport {
    pub episodes: usize,
    /// Files that are not PNG images (ignored).
    pub skipped: Vec<PathBuf>,
}

/// The joint target a file stem like `10,-20.5,30,0,45,90` names (degrees → radians).
///
/// ```
/// use rgmp::record::parse_joint_file_name;
/// let q = parse_joint_file_name("90,0,-45.5,0,0,180").unwrap();
/// assert_eq!(q.to_degrees()[0], 90.0);
/// assert!(parse_joint_file_name("1,2,3").is_err());
/// ```
pub fn parse_joint_file_name(stem: &str) -> Result<JointTarget, String> {
    let parts: Vec<&str> = stem.split(',').collect();
    if parts.len() != DOF {
        return Err(format!(
            "name {stem:?} has {} comma-separated values, expected {DOF} joint angles in degrees",
            parts.len()
        ));
    }
    let mut deg = [0.0; DOF];
    for (d, p) in deg.iter_mut().zip(&parts) {
        *d = p
            .trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| format!("{p:?} in name {stem:?} is not a finite number of degrees"))?;
    }
    Ok(JointTarget::from_degrees(deg))
}

fn is_png(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("png"))
}

/// The files of `dir`, sorted by name.
fn list(dir: &Path) -> Result<Vec<PathBuf>, RecordError> {
    let io = |source| RecordError::Io {
        path: dir.to_path_buf(),
        source,
    };
    let mut files = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(io)? {
        let entry = entry.map_err(io)?;
        if entry.file_type().map_err(io)?.is_file() {
            files.push(entry.path());
        }
    }
    files.sort();
    Ok(files)
}

/// Imports `dir` into a new recording at `out` (which must not exist).
///
/// Every `*.png` becomes one episode: the image is the observation and its name the label;
/// the file's modification time is the capture time. Other files are skipped and listed. A PNG
/// whose name is not six angles, or that does not decode, is an error naming it.
pub fn import_folder(
    dir: impl AsRef<Path>,
    out: impl AsRef<Path>,
    options: &ImportOptions,
) -> Result<ImportReport, RecordError> {
    let dir = dir.as_ref();
    let (train, valid) = (dir.join("train"), dir.join("valid"));
    let groups: Vec<(PathBuf, Option<Split>)> = if train.is_dir() && valid.is_dir() {
        vec![(train, Some(Split::Train)), (valid, Some(Split::Valid))]
    } else {
        vec![(dir.to_path_buf(), None)]
    };
    let mut todo = Vec::new();
    let mut skipped = Vec::new();
    for (folder, split) in groups {
        for file in list(&folder)? {
            if is_png(&file) {
                todo.push((file, split));
            } else {
                skipped.push(file);
            }
        }
    }
    if todo.is_empty() {
        return Err(RecordError::Import {
            path: dir.to_path_buf(),
            what: "no PNG images named a1,a2,a3,a4,a5,a6.png found".into(),
        });
    }
    // Check every name before creating the output.
    let labels = todo
        .iter()
        .map(|(file, _)| {
            let stem = file.file_stem().and_then(|s| s.to_str()).unwrap_or("");
            parse_joint_file_name(stem).map_err(|what| RecordError::Import {
                path: file.clone(),
                what,
            })
        })
        .collect::<Result<Vec<_>, _>>()?;

    let out = out.as_ref();
    let mut rec = Recorder::create_with(out, options.recorder)?;
    let meta = EpisodeMeta {
        object: options.object.clone(),
        provenance: Provenance::current(options.camera, None),
        ..EpisodeMeta::new(options.skill, options.instruction.clone())
    };
    // Decode a batch in parallel, write it in order.
    let batch = rayon::current_num_threads().max(1) * 4;
    let written = (|| {
        for (items, labels) in todo.chunks(batch).zip(labels.chunks(batch)) {
            let decoded = items
                .par_iter()
                .map(|(file, _)| load(file))
                .collect::<Result<Vec<_>, _>>()?;
            for (((_, split), label), (rgb, stamp)) in items.iter().zip(labels).zip(decoded) {
                rec.begin_episode(meta.clone(), stamp, &rgb, None)?;
                match split {
                    Some(s) => rec.end_episode_with_split(*label, *s)?,
                    None => rec.end_episode(*label)?,
                };
            }
        }
        Ok(())
    })();
    match written {
        Ok(()) => Ok(ImportReport {
            episodes: rec.finish()?,
            skipped,
        }),
        Err(e) => {
            // A half import is not a recording anyone asked for: remove it.
            drop(rec);
            let _ = std::fs::remove_file(out);
            Err(e)
        }
    }
}

fn load(file: &Path) -> Result<(image::RgbImage, Timestamp), RecordError> {
    let bad = |what: String| RecordError::Import {
        path: file.to_path_buf(),
        what,
    };
    let bytes = std::fs::read(file).map_err(|source| RecordError::Io {
        path: file.to_path_buf(),
        source,
    })?;
    let rgb = image::load_from_memory_with_format(&bytes, image::ImageFormat::Png)
        .map_err(|e| bad(format!("does not decode as PNG: {e}")))?
        .into_rgb8();
    let stamp = std::fs::metadata(file)
        .and_then(|m| m.modified())
        .map(Timestamp::from_system_time)
        .unwrap_or_else(|_| Timestamp::now());
    Ok((rgb, stamp))
}
