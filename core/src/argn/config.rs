//! ARGN's architecture configuration: presets, input, ablation switches; saved as JSON beside
//! the weights.

use super::ArgnError;
use serde::{Deserialize, Serialize};
use std::fmt;
use std::path::Path;
use std::str::FromStr;

/// How the joint target is read out of the fused map.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Head {
    /// Paper Eq. 7: a strided 3×3 conv, flattened, then a linear layer (keeps where things are).
    Spatial,
    /// The same conv, then global average pooling and a linear layer (an ablation).
    Pooled,
    /// A 3×3 conv to `head_channels` heat maps at the fused map's resolution, a spatial
    /// soft-argmax per map (its expected image coordinates: a keypoint), then a two-layer MLP
    /// plus a linear skip from the keypoints' monomials up to degree 3 (and, with
    /// `target_channel`, those of the target mask's centroid and its extent) to the joints;
    /// training refits that linear readout in closed form. Where things are stays explicit in a
    /// few numbers, which is what a regressor from ~40 demonstrations can fit (as in Levine et
    /// al.'s visuomotor policies).
    Keypoints,
}

impl Head {
    /// Every head, in a fixed order.
    pub const ALL: [Head; 3] = [Head::Spatial, Head::Pooled, Head::Keypoints];

    /// The serialised name.
    pub fn as_str(self) -> &'static str {
        match self {
            Head::Spatial => "spatial",
            Head::Pooled => "pooled",
            Head::Keypoints => "keypoints",
        }
    }
}

impl fmt::Display for Head {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Head {
    type Err = ArgnError;
    fn from_str(s: &str) -> Result<Self, ArgnError> {
        Head::ALL
            .into_iter()
            .find(|h| h.as_str() == s)
            .ok_or_else(|| ArgnError::Config {
                field: "head".into(),
                problem: format!("unknown head {s:?} (expected spatial, pooled or keypoints)"),
            })
    }
}

/// Named sizes of the network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Preset {
    /// Widths 64/128/256, 128² input (the paper's network).
    Paper,
    /// Widths 32/64/128, 128² input.
    Small,
    /// Widths 8/16/32, 64² input: for tests.
    Tiny,
}

impl Preset {
    /// Every preset, in a fixed order.
    pub const ALL: [Preset; 3] = [Preset::Paper, Preset::Small, Preset::Tiny];

    /// The serialised name.
    pub fn as_str(self) -> &'static str {
        match self {
            Preset::Paper => "paper",
            Preset::Small => "small",
            Preset::Tiny => "tiny",
        }
    }
}

impl fmt::Display for Preset {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.as_str())
    }
}

impl FromStr for Preset {
    type Err = ArgnError;
    fn from_str(s: &str) -> Result<Self, ArgnError> {
        Preset::ALL
            .into_iter()
            .find(|p| p.as_str() == s)
            .ok_or_else(|| ArgnError::Config {
                field: "preset".into(),
                problem: format!("unknown preset {s:?} (expected paper, small or tiny)"),
            })
    }
}

/// The architecture of one ARGN network.
///
/// ```
/// use rgmp::argn::{ArgnConfig, Preset};
/// let mut cfg = ArgnConfig::preset(Preset::Small);
/// cfg.adm = false; // ablation: a learned constant decay per channel
/// let json = serde_json::to_string(&cfg).unwrap();
/// let back: ArgnConfig = serde_json::from_str(&json).unwrap();
/// assert_eq!(back, cfg);
/// back.validate().unwrap();
/// ```
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ArgnConfig {
    /// Side S of the square network input; images are resized to S×S. A multiple of 16.
    pub input_size: usize,
    /// Channel widths C1, C2, C3 of the three stages; multiples of 4.
    pub widths: [usize; 3],
    /// ARGN blocks per stage (the paper uses 2).
    pub blocks_per_stage: usize,
    /// Output channels of the head's 3×3 conv.
    pub head_channels: usize,
    /// Spatial (paper) or pooled head.
    pub head: Head,
    /// A fourth input channel with the target mask from GSS.
    pub target_channel: bool,
    /// 2-D axial rotary embedding before the key and value projections.
    pub rope: bool,
    /// Spatial Mixing Blocks (the WKV recurrence).
    pub smb: bool,
    /// Channel Mixing Blocks.
    pub cmb: bool,
    /// Adaptive Decay Mechanism (Eq. 2); off = a learned constant decay per channel.
    pub adm: bool,
}

impl ArgnConfig {
    /// The configuration of a preset, every component on, RGB input.
    pub fn preset(preset: Preset) -> Self {
        let (input_size, widths, head_channels) = match preset {
            Preset::Paper => (128, [64, 128, 256], 32),
            Preset::Small => (128, [32, 64, 128], 16),
            Preset::Tiny => (64, [8, 16, 32], 8),
        };
        ArgnConfig {
            input_size,
            widths,
            blocks_per_stage: 2,
            head_channels,
            head: Head::Spatial,
            target_channel: false,
            rope: true,
            smb: true,
            cmb: true,
            adm: true,
        }
    }

    /// Number of input channels (3, or 4 with the target mask).
    pub fn input_channels(&self) -> usize {
        3 + usize::from(self.target_channel)
    }

    /// Checks the sizes fit together; names the offending field.
    pub fn validate(&self) -> Result<(), ArgnError> {
        let bad = |field: &str, problem: String| {
            Err(ArgnError::Config {
                field: field.into(),
                problem,
            })
        };
        if self.input_size < 32 || !self.input_size.is_multiple_of(16) {
            return bad(
                "input_size",
                format!(
                    "{} must be a multiple of 16 and at least 32",
                    self.input_size
                ),
            );
        }
        if let Some(w) = self
            .widths
            .iter()
            .find(|&&w| w == 0 || !w.is_multiple_of(4))
        {
            return bad("widths", format!("{w} is not a positive multiple of 4"));
        }
        if self.blocks_per_stage == 0 {
            return bad("blocks_per_stage", "must be at least 1".into());
        }
        if self.head_channels == 0 {
            return bad("head_channels", "must be at least 1".into());
        }
        Ok(())
    }

    /// Reads and validates a JSON config file.
    pub fn from_json_file(path: &Path) -> Result<Self, ArgnError> {
        let text = std::fs::read_to_string(path).map_err(|source| ArgnError::Io {
            path: path.to_owned(),
            source,
        })?;
        ArgnConfig::from_json_str(&text, path)
    }

    /// Parses and validates the text of a config file; `path` names it in errors.
    pub fn from_json_str(text: &str, path: &Path) -> Result<Self, ArgnError> {
        let cfg: ArgnConfig = serde_json::from_str(text).map_err(|source| ArgnError::Json {
            path: path.to_owned(),
            source,
        })?;
        cfg.validate()?;
        Ok(cfg)
    }
}

impl Default for ArgnConfig {
    fn default() -> Self {
        ArgnConfig::preset(Preset::Paper)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_validate_and_parse() {
        for p in Preset::ALL {
            ArgnConfig::preset(p).validate().unwrap();
            assert_eq!(p.as_str().parse::<Preset>().unwrap(), p);
        }
        assert!("huge".parse::<Preset>().is_err());
        for h in Head::ALL {
            assert_eq!(h.as_str().parse::<Head>().unwrap(), h);
            let json = serde_json::to_string(&h).unwrap();
            assert_eq!(json, format!("\"{h}\""));
        }
        assert!("argmax"
            .parse::<Head>()
            .unwrap_err()
            .to_string()
            .contains("head"));
    }

    #[test]
    fn bad_sizes_name_their_field() {
        let mut cfg = ArgnConfig::preset(Preset::Tiny);
        cfg.input_size = 50;
        assert!(cfg
            .validate()
            .unwrap_err()
            .to_string()
            .contains("input_size"));
        let mut cfg = ArgnConfig::preset(Preset::Tiny);
        cfg.widths[1] = 6;
        assert!(cfg.validate().unwrap_err().to_string().contains("widths"));
    }

    #[test]
    fn unknown_json_field_is_rejected() {
        let mut v = serde_json::to_value(ArgnConfig::preset(Preset::Tiny)).unwrap();
        v["ropee"] = serde_json::Value::Bool(true);
        let err = serde_json::from_value::<ArgnConfig>(v)
            .unwrap_err()
            .to_string();
        assert!(err.contains("ropee"), "{err}");
    }
}
