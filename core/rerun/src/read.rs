//! Reading a recording back (feature `read`): which entities an `.rrd` holds, for tests and
//! checks of what was logged.

use std::collections::BTreeSet;
use std::io::BufRead;
use std::path::Path;

use rerun::external::re_log_encoding::DecoderApp;
use rerun::log::{Chunk, LogMsg};
use rerun::StoreKind;

use crate::RerunError;

/// The entity paths (without the leading `/`) of the recording's data in an `.rrd` file,
/// leaving out the blueprint and recording properties (`__properties`).
pub fn entity_paths(rrd: &Path) -> Result<BTreeSet<String>, RerunError> {
    let file = std::fs::File::open(rrd).map_err(|e| RerunError::Read {
        file: rrd.display().to_string(),
        reason: e.to_string(),
    })?;
    let len = file_len(&file, rrd)?;
    paths_of_kind(
        std::io::BufReader::new(file),
        len,
        StoreKind::Recording,
        &rrd.display().to_string(),
    )
}

/// [`entity_paths`] of an in-memory `.rrd` (what [`crate::Logger::finish`] returns for
/// [`crate::Sink::Memory`]).
pub fn entity_paths_from_bytes(rrd: &[u8]) -> Result<BTreeSet<String>, RerunError> {
    paths_of_kind(
        rrd,
        rrd.len() as u64,
        StoreKind::Recording,
        "in-memory recording",
    )
}

/// The entity paths of the blueprint stored in an `.rrd` file (`viewport`, `container/..`,
/// `view/..`), empty when none was sent.
pub fn blueprint_entity_paths(rrd: &Path) -> Result<BTreeSet<String>, RerunError> {
    let file = std::fs::File::open(rrd).map_err(|e| RerunError::Read {
        file: rrd.display().to_string(),
        reason: e.to_string(),
    })?;
    let len = file_len(&file, rrd)?;
    paths_of_kind(
        std::io::BufReader::new(file),
        len,
        StoreKind::Blueprint,
        &rrd.display().to_string(),
    )
}

fn file_len(file: &std::fs::File, path: &Path) -> Result<u64, RerunError> {
    file.metadata()
        .map(|m| m.len())
        .map_err(|e| RerunError::Read {
            file: path.display().to_string(),
            reason: e.to_string(),
        })
}

/// Decodes every message; fails on a decoding error and on trailing bytes the decoder could
/// not use (a truncated or partly corrupt file, which the decoder itself skips silently).
fn paths_of_kind(
    reader: impl BufRead,
    len: u64,
    kind: StoreKind,
    name: &str,
) -> Result<BTreeSet<String>, RerunError> {
    let fail = |reason: String| RerunError::Read {
        file: name.to_owned(),
        reason,
    };
    let mut paths = BTreeSet::new();
    let mut messages = 0usize;
    let mut decoder = DecoderApp::decode_lazy(reader);
    for msg in &mut decoder {
        let msg = msg.map_err(|e| fail(format!("not a valid .rrd: {e}")))?;
        messages += 1;
        let LogMsg::ArrowMsg(store, arrow) = &msg else {
            continue;
        };
        if store.kind() != kind {
            continue;
        }
        let chunk = Chunk::from_arrow_msg(arrow).map_err(|e| fail(format!("bad chunk: {e}")))?;
        let path = chunk.entity_path();
        if path.is_reserved() {
            continue;
        }
        paths.insert(path.to_string().trim_start_matches('/').to_owned());
    }
    if messages == 0 {
        return Err(fail("no Rerun messages (empty or not an .rrd)".into()));
    }
    let used = decoder.num_bytes_processed();
    if used != len {
        return Err(fail(format!(
            "truncated or corrupt: only the first {used} of {len} bytes decode"
        )));
    }
    Ok(paths)
}
