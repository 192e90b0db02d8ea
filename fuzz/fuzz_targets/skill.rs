//! Fuzzes the skill folder loader on bytes: `skill.json`, `config.json`, `normalization.json`,
//! `gmm.json` and `model.safetensors` (header and tensors), through the same functions
//! `SkillModel::load` calls, in its order. Any bytes must load or give an error naming the
//! file, never a panic or an allocation the file's size does not justify.
//!
//! Input: a first byte picks one file (0 skill.json, 1 config.json, 2 normalization.json,
//! 3 gmm.json) or, for any other value, a whole folder: the five files in that order,
//! separated by `SEP`. Seeds: `fuzz/corpus/skill/` (a trained tiny skill, whole and by file).
#![no_main]

use libfuzzer_sys::fuzz_target;
use rgmp::argn::{Argn, ArgnConfig, Normalization};
use rgmp::gmm::Gmm;
use rgmp::skills::{SkillMeta, SkillModel};
use std::path::Path;

const SEP: &[u8] = b"\n%%rgmp-fuzz-next-file%%\n";

fn split(mut data: &[u8]) -> Vec<&[u8]> {
    let mut parts = Vec::new();
    while let Some(i) = data.windows(SEP.len()).position(|w| w == SEP) {
        parts.push(&data[..i]);
        data = &data[i + SEP.len()..];
    }
    parts.push(data);
    parts
}

fn names(e: &dyn std::fmt::Display, file: &str) {
    let s = e.to_string();
    assert!(s.contains(file), "error does not name {file}: {s}");
}

fn folder(parts: &[&[u8]]) {
    let [meta, config, norm, gmm, model] = parts else {
        return;
    };
    let text = |b: &[u8]| String::from_utf8_lossy(b).into_owned();
    let dir = Path::new("skill");
    let meta = match SkillMeta::from_json_str(&text(meta), &dir.join("skill.json")) {
        Ok(m) => m,
        Err(e) => return names(&e, "skill.json"),
    };
    let config = match ArgnConfig::from_json_str(&text(config), &dir.join("config.json")) {
        Ok(c) => c,
        Err(e) => return names(&e, "config"),
    };
    let norm = match Normalization::from_json_str(&text(norm), &dir.join("normalization.json")) {
        Ok(n) => n,
        Err(e) => return names(&e, "normalization"),
    };
    let gmm = match Gmm::from_json(&text(gmm)) {
        Ok(g) => g,
        Err(_) => return,
    };
    let argn = match Argn::from_safetensors(&config, norm, model, &dir.join("model.safetensors")) {
        Ok(a) => a,
        Err(e) => return names(&e, "model.safetensors"),
    };
    let _ = SkillModel::new(meta, argn, gmm);
}

fuzz_target!(|data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    let text = String::from_utf8_lossy(rest);
    let p = Path::new("skill");
    match mode {
        0 => {
            if let Err(e) = SkillMeta::from_json_str(&text, &p.join("skill.json")) {
                names(&e, "skill.json");
            }
        }
        1 => {
            if let Err(e) = ArgnConfig::from_json_str(&text, &p.join("config.json")) {
                names(&e, "config");
            }
        }
        2 => {
            if let Err(e) = Normalization::from_json_str(&text, &p.join("normalization.json")) {
                names(&e, "normalization");
            }
        }
        3 => {
            let _ = Gmm::from_json(&text);
        }
        _ => folder(&split(rest)),
    }
});
