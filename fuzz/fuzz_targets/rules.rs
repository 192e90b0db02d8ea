//! Fuzzes the skill-selection rules loader (TOML + the `when` condition language): any text
//! must load or give an error naming the source, never panic or overflow the stack; a loaded
//! rule set evaluates without panicking and fires at most one of its rules.
//! Seeds: `fuzz/corpus/rules/` (the shipped rules.toml and variants).
#![no_main]

use libfuzzer_sys::fuzz_target;
use rgmp::gss::rules::{CueValue, CueValues, CUE_NAMES};
use rgmp::gss::RuleSet;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    match RuleSet::from_toml(text, "fuzz.toml") {
        Ok(rules) => {
            assert!(!rules.rules.is_empty());
            // Every numeric cue at 0.05, strings and flags set, one cue missing.
            let mut values = CueValues(Default::default());
            for (name, _) in CUE_NAMES {
                values.0.insert(name, CueValue::Num(0.05));
            }
            values.0.insert("posture", CueValue::Str("upright".into()));
            values.0.insert("label", CueValue::Str("fanta".into()));
            values.0.insert("category", CueValue::Missing);
            values.0.insert("occluded", CueValue::Bool(false));
            values.0.insert("metric", CueValue::Bool(true));
            values.0.insert("depth_sensed", CueValue::Bool(false));
            let (fired, trace) = rules.evaluate(&values);
            if let Some(i) = fired {
                assert!(i < rules.rules.len());
            }
            assert!(trace.len() <= rules.rules.len());
        }
        Err(e) => assert!(e.to_string().contains("fuzz.toml"), "{e}"),
    }
});
