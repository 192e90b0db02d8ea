//! Grounding: instruction + image → the target's box. The [`Grounder`] trait, the offline
//! grounder (the default), the instruction parser and the appearance measurements it matches
//! against.
//!
//! The offline grounder parses the instruction into a [`TargetQuery`] — an object name from a
//! small lexicon (brand names, synonyms, paraphrases: "Fanta", "orange soda", "the crushed
//! can", "a napkin"), colour words, posture words ("crushed", "flat", "standing") and a
//! relative position ("the one on the left", "the nearest") — and scores every segmented
//! instance by appearance: the colour histogram of its pixels against the lexicon entry's
//! colours, its posture from the shape cues against the entry's, and the requested colours.
//! The position word then picks among the candidates that fit. It reads only the RGB image
//! (through the segmenter's masks) and the cues; it never sees a renderer's ground truth.

use super::segmenter::Instance;
use super::shape::{Cues, Posture};
use crate::scene::BoxPx;
use crate::types::Skill;
use image::RgbImage;
use serde::Serialize;

/// Named colours the offline grounder measures and understands.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum Colour {
    Red,
    Orange,
    Yellow,
    Green,
    Cyan,
    Blue,
    Purple,
    Pink,
    Brown,
    Skin,
    White,
    Grey,
    Black,
}

impl Colour {
    pub const ALL: [Colour; 13] = [
        Colour::Red,
        Colour::Orange,
        Colour::Yellow,
        Colour::Green,
        Colour::Cyan,
        Colour::Blue,
        Colour::Purple,
        Colour::Pink,
        Colour::Brown,
        Colour::Skin,
        Colour::White,
        Colour::Grey,
        Colour::Black,
    ];

    pub fn as_str(self) -> &'static str {
        match self {
            Colour::Red => "red",
            Colour::Orange => "orange",
            Colour::Yellow => "yellow",
            Colour::Green => "green",
            Colour::Cyan => "cyan",
            Colour::Blue => "blue",
            Colour::Purple => "purple",
            Colour::Pink => "pink",
            Colour::Brown => "brown",
            Colour::Skin => "skin",
            Colour::White => "white",
            Colour::Grey => "grey",
            Colour::Black => "black",
        }
    }

    fn index(self) -> usize {
        self as usize
    }

    /// Colour words of instructions.
    fn from_word(w: &str) -> Option<Colour> {
        Some(match w {
            "red" | "crimson" | "scarlet" => Colour::Red,
            "orange" => Colour::Orange,
            "yellow" | "golden" => Colour::Yellow,
            "green" | "lime" => Colour::Green,
            "cyan" | "turquoise" => Colour::Cyan,
            "blue" | "navy" => Colour::Blue,
            "purple" | "violet" | "lilac" => Colour::Purple,
            "pink" | "magenta" => Colour::Pink,
            "brown" | "tan" | "beige" | "cardboard" => Colour::Brown,
            "white" => Colour::White,
            "grey" | "gray" | "silver" | "metallic" => Colour::Grey,
            "black" | "dark" => Colour::Black,
            _ => return None,
        })
    }
}

/// Hue (degrees) and saturation of the chromatic colour prototypes, measured on linear RGB,
/// where shading scales all channels alike and leaves both unchanged.
const PROTOTYPES: [(Colour, f32, f32); 11] = [
    (Colour::Red, 0.0, 0.95),
    (Colour::Orange, 25.0, 0.97),
    (Colour::Yellow, 55.0, 0.75),
    (Colour::Green, 140.0, 0.9),
    (Colour::Cyan, 185.0, 0.8),
    (Colour::Blue, 222.0, 0.9),
    (Colour::Purple, 295.0, 0.65),
    (Colour::Pink, 330.0, 0.6),
    (Colour::Brown, 31.0, 0.55),
    (Colour::Brown, 41.0, 0.4),
    (Colour::Skin, 19.0, 0.42),
];

/// Below this saturation a pixel is white, grey or black.
const NEUTRAL_SATURATION: f32 = 0.25;

/// The named colour of a linear-RGB pixel.
pub fn classify_colour(r: f32, g: f32, b: f32) -> Colour {
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    if max < 0.02 {
        return Colour::Black;
    }
    let s = (max - min) / max;
    if s < NEUTRAL_SATURATION {
        return if max > 0.45 {
            Colour::White
        } else if max > 0.06 {
            Colour::Grey
        } else {
            Colour::Black
        };
    }
    let d = max - min;
    let h = if max == r {
        60.0 * ((g - b) / d)
    } else if max == g {
        60.0 * (2.0 + (b - r) / d)
    } else {
        60.0 * (4.0 + (r - g) / d)
    };
    let h = h.rem_euclid(360.0).to_radians();
    let (px, py) = (s * h.cos(), s * h.sin());
    let mut best = (f32::MAX, Colour::Red);
    for &(c, qx, qy) in prototype_points() {
        let dist = (px - qx).powi(2) + (py - qy).powi(2);
        if dist < best.0 {
            best = (dist, c);
        }
    }
    best.1
}

/// [`PROTOTYPES`] as points `(s·cos h, s·sin h)` of the hue–saturation disc, computed once
/// (the segmenter classifies every labelled pixel).
fn prototype_points() -> &'static [(Colour, f32, f32); 11] {
    static POINTS: std::sync::OnceLock<[(Colour, f32, f32); 11]> = std::sync::OnceLock::new();
    POINTS.get_or_init(|| {
        PROTOTYPES.map(|(c, ph, ps)| {
            let ph = ph.to_radians();
            (c, ps * ph.cos(), ps * ph.sin())
        })
    })
}

/// Colour statistics of one instance.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Appearance {
    /// Fraction of the mask's pixels of each colour, in [`Colour::ALL`] order.
    pub fractions: [f32; 13],
    /// Most frequent colour.
    pub dominant: Colour,
    /// Mean sRGB colour.
    pub mean_rgb: [u8; 3],
}

impl Appearance {
    /// Measure the colours of `mask`'s pixels in `image`.
    pub fn measure(image: &RgbImage, mask: &super::Mask) -> Appearance {
        let lut = super::segmenter::srgb_to_linear_table();
        let mut counts = [0u32; 13];
        let mut sum = [0u64; 3];
        let mut n = 0u32;
        for (x, y) in mask.pixels() {
            let p = image.get_pixel(x, y).0;
            let c = classify_colour(lut[p[0] as usize], lut[p[1] as usize], lut[p[2] as usize]);
            counts[c.index()] += 1;
            for k in 0..3 {
                sum[k] += p[k] as u64;
            }
            n += 1;
        }
        let n = n.max(1);
        let fractions = counts.map(|c| c as f32 / n as f32);
        let dominant = Colour::ALL
            .into_iter()
            .max_by(|a, b| fractions[a.index()].total_cmp(&fractions[b.index()]))
            .unwrap_or(Colour::Grey);
        Appearance {
            fractions,
            dominant,
            mean_rgb: sum.map(|s| (s / n as u64) as u8),
        }
    }

    pub fn fraction(&self, c: Colour) -> f32 {
        self.fractions[c.index()]
    }
}

/// Kinds of object the lexicon knows; the names-only selector maps a kind to a skill.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Category {
    Can,
    Sheet,
    Bottle,
    Hand,
    Cup,
    Box,
}

impl Category {
    /// The skill a name-only policy gives this kind of object (the paper's Qwen-VL baseline:
    /// a can is side-grasped whatever its shape).
    pub fn name_skill(self) -> Skill {
        match self {
            Category::Sheet => Skill::TopPinch,
            _ => Skill::SideGrasp,
        }
    }

    fn nouns(self) -> &'static [&'static str] {
        match self {
            Category::Can => &[
                "can",
                "cans",
                "soda",
                "drink",
                "beverage",
                "pop",
                "tin",
                "soft drink",
                "cola can",
            ],
            Category::Sheet => &["sheet", "paper", "napkin"],
            Category::Bottle => &["bottle", "sprayer"],
            Category::Hand => &["hand", "palm", "fingers"],
            Category::Cup => &["cup", "mug"],
            Category::Box => &["box", "carton", "package", "parcel", "cube"],
        }
    }

    const ALL: [Category; 6] = [
        Category::Can,
        Category::Sheet,
        Category::Bottle,
        Category::Hand,
        Category::Cup,
        Category::Box,
    ];
}

/// One object the offline grounder can be asked for.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LexEntry {
    /// Canonical name (the label it reports).
    pub key: &'static str,
    pub category: Category,
    /// Names and paraphrases, lower case.
    pub phrases: &'static [&'static str],
    /// Expected colour histogram (weights sum to about 1).
    pub colours: &'static [(Colour, f32)],
    /// Postures it is found in.
    pub postures: &'static [Posture],
    /// The metric sizes it is measured at.
    pub size: Size,
}

/// Ranges of the metric cues an object is measured at (from RGB or depth: the ranges cover
/// both estimators' spread over rendered scenes, see the `gss_debug`-style calibration in the
/// grounder tests), metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Size {
    /// [`Cues::height_m`].
    pub height_m: [f64; 2],
    /// [`Cues::width_m`]: across the line of sight.
    pub width_m: [f64; 2],
    /// [`Cues::footprint_m`] when measured on depth (from RGB alone it is the width).
    pub footprint_m: [f64; 2],
}

impl Size {
    /// 1 inside the ranges, falling linearly to 0 at [`SIZE_TOLERANCE`] (relative) outside
    /// either; 1 when the cues have no metric estimate.
    pub fn factor(&self, cues: &Cues) -> f32 {
        let one = |v: Option<f64>, [lo, hi]: [f64; 2]| -> f64 {
            let Some(v) = v else { return 1.0 };
            let excess = if v > hi {
                v / hi - 1.0
            } else if v < lo {
                (lo - v) / lo.max(1e-3)
            } else {
                0.0
            };
            (1.0 - excess / SIZE_TOLERANCE).clamp(0.0, 1.0)
        };
        // A sheet's height is about 0 by definition: an object taken for one (a wrong posture,
        // which the posture factor weighs) is not judged by it.
        let height = if cues.posture == Posture::Flat {
            1.0
        } else {
            one(cues.height_m, self.height_m)
        };
        let footprint = if cues.metric_source == super::shape::MetricSource::Depth {
            one(cues.footprint_m, self.footprint_m)
        } else {
            1.0
        };
        (height * one(cues.width_m, self.width_m) * footprint) as f32
    }
}

/// How far (relative) outside its [`Size`] range a measurement may lie before the object can
/// no longer be that entry.
pub const SIZE_TOLERANCE: f64 = 0.3;

/// The offline grounder's lexicon.
pub const LEXICON: [LexEntry; 9] = [
    LexEntry {
        key: "fanta",
        category: Category::Can,
        phrases: &[
            "fanta",
            "orange soda",
            "orange drink",
            "orange pop",
            "fanta can",
        ],
        colours: &[
            (Colour::Orange, 0.35),
            (Colour::Blue, 0.2),
            (Colour::White, 0.38),
            (Colour::Green, 0.04),
            (Colour::Grey, 0.03),
        ],
        postures: &[Posture::Upright],
        size: Size {
            height_m: [0.08, 0.2],
            width_m: [0.045, 0.11],
            footprint_m: [0.045, 0.12],
        },
    },
    LexEntry {
        key: "sprite",
        category: Category::Can,
        phrases: &[
            "sprite",
            "lemon soda",
            "lemon lime soda",
            "lemon-lime soda",
            "lemonade",
            "sprite can",
        ],
        colours: &[
            (Colour::Green, 0.35),
            (Colour::Yellow, 0.2),
            (Colour::White, 0.38),
            (Colour::Blue, 0.04),
            (Colour::Grey, 0.03),
        ],
        postures: &[Posture::Upright],
        size: Size {
            height_m: [0.08, 0.2],
            width_m: [0.045, 0.11],
            footprint_m: [0.045, 0.12],
        },
    },
    LexEntry {
        key: "squashed_coke",
        category: Category::Can,
        phrases: &[
            "squashed coke",
            "crushed coke",
            "flattened coke",
            "crumpled coke",
            "squashed coke can",
            "crushed coke can",
            "squashed can",
            "crushed can",
            "flattened can",
            "crumpled can",
            "dented can",
            "flat can",
            "squashed_coke",
            "crushed coca cola",
            "squashed cola",
            "crushed cola",
        ],
        colours: &[
            (Colour::Red, 0.85),
            (Colour::White, 0.1),
            (Colour::Black, 0.05),
        ],
        postures: &[Posture::Lying, Posture::Flat],
        size: Size {
            height_m: [0.0, 0.16],
            width_m: [0.06, 0.17],
            footprint_m: [0.06, 0.17],
        },
    },
    LexEntry {
        key: "coke",
        category: Category::Can,
        phrases: &[
            "coke",
            "coca cola",
            "coca-cola",
            "cola",
            "coke can",
            "coca cola can",
        ],
        colours: &[
            (Colour::Red, 0.5),
            (Colour::White, 0.45),
            (Colour::Grey, 0.05),
        ],
        postures: &[Posture::Upright],
        size: Size {
            height_m: [0.08, 0.2],
            width_m: [0.045, 0.11],
            footprint_m: [0.045, 0.12],
        },
    },
    LexEntry {
        key: "tissue",
        category: Category::Sheet,
        phrases: &[
            "tissue",
            "tissue paper",
            "tissues",
            "napkin",
            "paper towel",
            "kleenex",
            "serviette",
            "piece of paper",
            "paper",
        ],
        colours: &[(Colour::White, 0.95), (Colour::Grey, 0.05)],
        postures: &[Posture::Flat],
        size: Size {
            height_m: [0.0, 0.08],
            width_m: [0.09, 0.3],
            footprint_m: [0.09, 0.3],
        },
    },
    LexEntry {
        key: "spray",
        category: Category::Bottle,
        phrases: &[
            "spray bottle",
            "spray",
            "sprayer",
            "spray can",
            "cleaning spray",
            "cleaner",
            "bottle",
            "blue bottle",
        ],
        colours: &[
            (Colour::Blue, 0.5),
            (Colour::White, 0.4),
            (Colour::Grey, 0.1),
        ],
        postures: &[Posture::Upright],
        size: Size {
            height_m: [0.12, 0.32],
            width_m: [0.04, 0.16],
            footprint_m: [0.04, 0.16],
        },
    },
    LexEntry {
        key: "hand",
        category: Category::Hand,
        phrases: &["human hand", "hand", "palm", "fingers"],
        colours: &[(Colour::Skin, 0.95), (Colour::Brown, 0.05)],
        postures: &[Posture::Upright, Posture::Lying],
        size: Size {
            height_m: [0.07, 0.36],
            width_m: [0.025, 0.2],
            footprint_m: [0.15, 0.3],
        },
    },
    LexEntry {
        key: "cup",
        category: Category::Cup,
        phrases: &[
            "coffee cup",
            "coffee mug",
            "tea cup",
            "teacup",
            "cup",
            "mug",
        ],
        // the dark inside of the cup reads as skin-coloured brown
        colours: &[
            (Colour::White, 0.45),
            (Colour::Skin, 0.35),
            (Colour::Purple, 0.08),
            (Colour::Grey, 0.08),
            (Colour::Brown, 0.04),
        ],
        postures: &[Posture::Upright],
        size: Size {
            height_m: [0.06, 0.18],
            width_m: [0.05, 0.13],
            footprint_m: [0.05, 0.13],
        },
    },
    LexEntry {
        key: "box",
        category: Category::Box,
        phrases: &[
            "cardboard box",
            "box",
            "carton",
            "package",
            "parcel",
            "cube",
        ],
        colours: &[
            (Colour::Brown, 0.9),
            (Colour::Skin, 0.05),
            (Colour::White, 0.05),
        ],
        postures: &[Posture::Upright, Posture::Lying],
        size: Size {
            height_m: [0.04, 0.2],
            width_m: [0.04, 0.12],
            footprint_m: [0.04, 0.12],
        },
    },
];

/// The lexicon entry called `key`.
pub fn lex_entry(key: &str) -> Option<&'static LexEntry> {
    LEXICON.iter().find(|e| e.key == key)
}

/// Where the target is relative to the other candidates (from the robot's point of view,
/// which is the head camera's: left in the image is the robot's left).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum RelPosition {
    Left,
    Right,
    Middle,
    Nearest,
    Farthest,
}

/// What the instruction asks for.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TargetQuery {
    /// A named object (lexicon key).
    pub entry: Option<&'static str>,
    /// A kind of object without a name ("the can", "a bottle").
    pub category: Option<Category>,
    pub colours: Vec<Colour>,
    pub posture: Option<Posture>,
    pub position: Option<RelPosition>,
}

impl TargetQuery {
    /// Whether the instruction said anything the grounder can use.
    pub fn is_empty(&self) -> bool {
        self.entry.is_none()
            && self.category.is_none()
            && self.colours.is_empty()
            && self.posture.is_none()
            && self.position.is_none()
    }
}

fn tokens(text: &str) -> Vec<String> {
    text.to_lowercase()
        .replace(['\'', '’'], " ")
        .split(|c: char| !(c.is_alphanumeric() || c == '_'))
        .filter(|s| !s.is_empty())
        .map(|s| s.to_string())
        .collect()
}

/// Words after which "hand" is a verb ("hand me", "hand over the cup").
const HAND_VERB_NEXT: [&str; 11] = [
    "me", "us", "over", "him", "her", "them", "it", "the", "a", "an", "that",
];
/// Words before which "hand" is a noun ("my hand", "the hand").
const HAND_NOUN_PREV: [&str; 10] = [
    "the", "my", "your", "a", "his", "her", "human", "their", "our", "person",
];

/// Parse an instruction into a [`TargetQuery`].
///
/// ```
/// use rgmp::gss::{parse_instruction, RelPosition};
/// let q = parse_instruction("Could you hand me the crushed can on the left?");
/// assert_eq!(q.entry, Some("squashed_coke"));
/// assert_eq!(q.position, Some(RelPosition::Left));
/// assert_eq!(parse_instruction("I want Fanta").entry, Some("fanta"));
/// assert_eq!(parse_instruction("shake my hand").entry, Some("hand"));
/// ```
pub fn parse_instruction(text: &str) -> TargetQuery {
    let mut toks = tokens(text);
    // "hand" as a verb is not the object.
    let n = toks.len();
    for i in 0..n {
        if toks[i] == "hand" {
            let prev = if i > 0 { toks[i - 1].as_str() } else { "" };
            let next = toks.get(i + 1).map(String::as_str).unwrap_or("");
            let noun = HAND_NOUN_PREV.contains(&prev);
            if !noun && (HAND_VERB_NEXT.contains(&next) || i == 0) {
                toks[i] = "<verb>".into();
            }
        }
    }
    let mut used = vec![false; toks.len()];
    // Longest lexicon phrase first.
    let mut phrases: Vec<(&'static str, &'static LexEntry)> = LEXICON
        .iter()
        .flat_map(|e| e.phrases.iter().map(move |p| (*p, e)))
        .collect();
    phrases.sort_by_key(|(p, _)| std::cmp::Reverse(p.split([' ', '-']).count()));
    let mut entry = None;
    for (p, e) in &phrases {
        let words: Vec<&str> = p.split([' ', '-']).collect();
        if let Some(at) = find_words(&toks, &used, &words) {
            entry = Some(e.key);
            for u in &mut used[at..at + words.len()] {
                *u = true;
            }
            break;
        }
    }
    let mut category = None;
    if entry.is_none() {
        'outer: for c in Category::ALL {
            for noun in c.nouns() {
                let words: Vec<&str> = noun.split(' ').collect();
                if let Some(at) = find_words(&toks, &used, &words) {
                    category = Some(c);
                    for u in &mut used[at..at + words.len()] {
                        *u = true;
                    }
                    break 'outer;
                }
            }
        }
    }
    let mut colours = Vec::new();
    let mut posture = None;
    let mut position = None;
    for (i, t) in toks.iter().enumerate() {
        if used[i] {
            continue;
        }
        let t = t.as_str();
        if let Some(c) = Colour::from_word(t) {
            if !colours.contains(&c) {
                colours.push(c);
            }
            continue;
        }
        match t {
            "crushed" | "squashed" | "flattened" | "crumpled" | "dented" | "lying" | "fallen"
            | "toppled" | "smashed" => posture = Some(Posture::Lying),
            "flat" | "thin" => posture = Some(Posture::Flat),
            "standing" | "upright" | "tall" => posture = Some(Posture::Upright),
            "left" | "leftmost" => position = Some(RelPosition::Left),
            "right" | "rightmost" => position = Some(RelPosition::Right),
            "middle" | "center" | "centre" | "central" => position = Some(RelPosition::Middle),
            "nearest" | "closest" | "near" | "front" | "nearer" | "closer" => {
                position = Some(RelPosition::Nearest)
            }
            "farthest" | "furthest" | "far" | "back" | "farther" | "further" => {
                position = Some(RelPosition::Farthest)
            }
            _ => {}
        }
    }
    // "the crushed coke": a posture word turns an upright can into its crushed twin.
    if entry == Some("coke") && posture == Some(Posture::Lying) {
        entry = Some("squashed_coke");
    }
    TargetQuery {
        entry,
        category,
        colours,
        posture,
        position,
    }
}

fn find_words(toks: &[String], used: &[bool], words: &[&str]) -> Option<usize> {
    if words.is_empty() || toks.len() < words.len() {
        return None;
    }
    (0..=toks.len() - words.len()).find(|&i| {
        words
            .iter()
            .enumerate()
            .all(|(k, w)| !used[i + k] && toks[i + k] == *w)
    })
}

/// What the grounder found.
#[derive(Debug, Clone, PartialEq, Serialize, serde::Deserialize)]
pub struct Target {
    pub bbox_px: BoxPx,
    pub label: String,
    pub score: f32,
    /// The model's reply, verbatim, for a VLM grounder.
    pub raw_reply: Option<String>,
    /// Index of the matched instance, when the grounder matched one.
    pub instance: Option<usize>,
}

/// A scored candidate, reported when grounding is not conclusive.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Candidate {
    pub instance: Option<usize>,
    pub bbox_px: BoxPx,
    pub label: String,
    pub score: f32,
}

/// The outcome of grounding.
#[derive(Debug, Clone, PartialEq, Serialize)]
#[serde(tag = "outcome", rename_all = "snake_case")]
pub enum Grounding {
    Found(Target),
    /// Nothing fits the instruction well enough.
    NotFound {
        candidates: Vec<Candidate>,
    },
    /// Several instances fit equally well.
    Ambiguous {
        candidates: Vec<Candidate>,
    },
}

/// What a grounder may look at.
#[derive(Debug, Clone, Copy)]
pub struct GroundingContext<'a> {
    pub image: &'a RgbImage,
    pub instances: &'a [Instance],
    pub cues: &'a [Cues],
    pub appearance: &'a [Appearance],
}

/// Why grounding failed (as opposed to finding nothing).
#[derive(Debug, thiserror::Error)]
pub enum GroundError {
    #[error(
        "the instruction {instruction:?} names no object, colour or position the offline \
         grounder knows (objects: {known})"
    )]
    Unrecognised { instruction: String, known: String },
    #[error(transparent)]
    Vlm(#[from] super::vlm::VlmError),
}

/// Instruction + image (+ the segmenter's instances) → target.
pub trait Grounder: Send + Sync {
    /// Short name for traces (`offline`, `vlm`).
    fn name(&self) -> &str;
    fn ground(&self, instruction: &str, ctx: &GroundingContext) -> Result<Grounding, GroundError>;
}

/// The offline grounder (see the module doc).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OfflineGrounder {
    /// Candidates scoring below this are not the target. Calibrated on 300 rendered scenes
    /// (every catalog name asked for, present or not): at 0.35 about 0.3% of present targets
    /// are lost and half of the absent names that would otherwise match something are refused.
    pub min_score: f32,
    /// Without a position word, a runner-up scoring at least this fraction of the best makes
    /// the instruction ambiguous.
    pub ambiguity_ratio: f32,
    /// An instance whose fit to the asked-for entry is at most this fraction of its fit to
    /// another entry is that other thing, not the target (a Fanta is not "the spray bottle"
    /// although both are blue and white); between this and 1 its score is scaled down.
    pub rival_ratio: f32,
}

impl Default for OfflineGrounder {
    fn default() -> Self {
        OfflineGrounder {
            min_score: 0.35,
            ambiguity_ratio: 0.85,
            rival_ratio: 0.6,
        }
    }
}

/// How well an instance's colours match an expected histogram (histogram intersection, 0..1).
fn colour_match(a: &Appearance, expected: &[(Colour, f32)]) -> f32 {
    let total: f32 = expected.iter().map(|(_, w)| w).sum::<f32>().max(1e-6);
    expected
        .iter()
        .map(|(c, w)| a.fraction(*c).min(w / total))
        .sum()
}

/// How much a posture that is not among the expected ones lowers the match. Postures from one
/// RGB view are estimates, so a mismatch weighs less than a colour mismatch.
fn posture_factor(allowed: &[Posture], observed: Posture) -> f32 {
    if observed == Posture::Unknown {
        0.7
    } else if allowed.contains(&observed) {
        1.0
    } else {
        // Lying and flat are easily confused on low objects; upright versus the others less so.
        let near = |a: Posture, b: Posture| {
            matches!(
                (a, b),
                (Posture::Lying, Posture::Flat) | (Posture::Flat, Posture::Lying)
            )
        };
        if allowed.iter().any(|p| near(*p, observed)) {
            0.7
        } else {
            0.45
        }
    }
}

/// How well instance `i` fits lexicon entry `e` (0..1): colours, posture and size.
pub fn entry_score(e: &LexEntry, appearance: &Appearance, cues: &Cues) -> f32 {
    colour_match(appearance, e.colours)
        * posture_factor(e.postures, cues.posture)
        * e.size.factor(cues)
}

/// The lexicon entry an instance looks most like, and its score.
pub fn best_label(appearance: &Appearance, cues: &Cues) -> (&'static LexEntry, f32) {
    LEXICON
        .iter()
        .map(|e| (e, entry_score(e, appearance, cues)))
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .expect("the lexicon is not empty")
}

impl OfflineGrounder {
    /// Score of instance `i` for the query and the label it would get.
    fn score(&self, q: &TargetQuery, a: &Appearance, c: &Cues) -> (f32, &'static str) {
        // How much better the instance fits the asked-for entries than the best other entry:
        // an object that looks more like something else is not the target.
        // The score falls from `fit` (when no other entry fits the colours better) to 0 when
        // another entry fits `1 / rival_ratio` times better. The rival must fit in colour and
        // posture (a white tissue lies flat; the white top of a can that the arm hides
        // stands); the size estimate does not enter the comparison.
        let relative = |fit: f32, keys: &[&str]| {
            let own = LEXICON
                .iter()
                .filter(|e| keys.contains(&e.key))
                .map(|e| colour_match(a, e.colours))
                .fold(0.0f32, f32::max);
            let other = LEXICON
                .iter()
                .filter(|e| !keys.contains(&e.key))
                .map(|e| colour_match(a, e.colours) * posture_factor(e.postures, c.posture))
                .fold(0.0f32, f32::max);
            let r = (own / other.max(1e-3)).min(1.0);
            fit * ((r - self.rival_ratio) / (1.0 - self.rival_ratio)).clamp(0.0, 1.0)
        };
        let (mut score, label) = if let Some(key) = q.entry {
            let e = lex_entry(key).expect("parser returns lexicon keys");
            (relative(entry_score(e, a, c), &[e.key]), e.key)
        } else if let Some(cat) = q.category {
            let keys: Vec<&str> = LEXICON
                .iter()
                .filter(|e| e.category == cat)
                .map(|e| e.key)
                .collect();
            let (fit, key) = LEXICON
                .iter()
                .filter(|e| e.category == cat)
                .map(|e| (entry_score(e, a, c), e.key))
                .max_by(|x, y| x.0.total_cmp(&y.0))
                .unwrap_or((0.0, "object"));
            (relative(fit, &keys), key)
        } else {
            let (e, s) = best_label(a, c);
            // Without a name any object qualifies; the label still says what it looks like.
            (
                if q.colours.is_empty() {
                    1.0
                } else {
                    s.max(0.5)
                },
                e.key,
            )
        };
        for col in &q.colours {
            // A requested colour must cover a fair part of the object.
            let f = a.fraction(*col);
            score *= (f / 0.25).min(1.0);
        }
        if let Some(p) = q.posture {
            score *= posture_factor(&[p], c.posture);
        }
        (score, label)
    }

    fn position_key(p: RelPosition, c: &Cues, inst: &Instance) -> f64 {
        let cx = (inst.bbox_px[0] + inst.bbox_px[2]) / 2.0;
        match p {
            // World y grows to the robot's left; fall back to the image column.
            RelPosition::Left => c.center_world.map(|w| -w[1]).unwrap_or(cx),
            RelPosition::Right => c.center_world.map(|w| w[1]).unwrap_or(-cx),
            RelPosition::Middle => c.center_world.map(|w| w[1].abs()).unwrap_or(cx),
            RelPosition::Nearest => c.distance_m.unwrap_or(-inst.bbox_px[3]),
            RelPosition::Farthest => c.distance_m.map(|d| -d).unwrap_or(inst.bbox_px[3]),
        }
    }
}

impl Grounder for OfflineGrounder {
    fn name(&self) -> &str {
        "offline"
    }

    fn ground(&self, instruction: &str, ctx: &GroundingContext) -> Result<Grounding, GroundError> {
        let q = parse_instruction(instruction);
        if q.is_empty() {
            return Err(GroundError::Unrecognised {
                instruction: instruction.to_string(),
                known: LEXICON.iter().map(|e| e.key).collect::<Vec<_>>().join(", "),
            });
        }
        let mut cands: Vec<Candidate> = ctx
            .instances
            .iter()
            .enumerate()
            .map(|(i, inst)| {
                let (score, label) = self.score(&q, &ctx.appearance[i], &ctx.cues[i]);
                Candidate {
                    instance: Some(i),
                    bbox_px: inst.bbox_px,
                    label: label.to_string(),
                    score,
                }
            })
            .collect();
        cands.sort_by(|a, b| b.score.total_cmp(&a.score));
        let Some(best) = cands.first().cloned() else {
            return Ok(Grounding::NotFound { candidates: cands });
        };
        if best.score < self.min_score {
            // None is what was asked for: each candidate is named by what it looks like.
            for c in &mut cands {
                if let Some(i) = c.instance {
                    c.label = best_label(&ctx.appearance[i], &ctx.cues[i])
                        .0
                        .key
                        .to_string();
                }
            }
            return Ok(Grounding::NotFound { candidates: cands });
        }
        let chosen = if let Some(p) = q.position {
            // Among the candidates that fit nearly as well as the best, the position decides.
            let fit: Vec<&Candidate> = cands
                .iter()
                .filter(|c| c.score >= best.score * 0.6 && c.score >= self.min_score)
                .collect();
            let i = fit
                .iter()
                .min_by(|a, b| {
                    let ia = a.instance.expect("offline candidates are instances");
                    let ib = b.instance.expect("offline candidates are instances");
                    Self::position_key(p, &ctx.cues[ia], &ctx.instances[ia])
                        .total_cmp(&Self::position_key(p, &ctx.cues[ib], &ctx.instances[ib]))
                })
                .copied()
                .expect("the best candidate fits");
            i.clone()
        } else {
            // "a can" with nothing else said: every instance that looks most like a can fits,
            // however well each matches its own can's colours.
            let kind_only = q.entry.is_none() && q.colours.is_empty() && q.posture.is_none();
            let of_kind = |c: &Candidate| {
                let i = c.instance.expect("offline candidates are instances");
                c.score >= self.min_score
                    && q.category.is_some_and(|cat| {
                        best_label(&ctx.appearance[i], &ctx.cues[i]).0.category == cat
                    })
            };
            if kind_only && cands.iter().filter(|c| of_kind(c)).count() >= 2 {
                return Ok(Grounding::Ambiguous { candidates: cands });
            }
            if cands
                .get(1)
                .is_some_and(|c| c.score >= best.score * self.ambiguity_ratio)
            {
                return Ok(Grounding::Ambiguous { candidates: cands });
            }
            best
        };
        Ok(Grounding::Found(Target {
            bbox_px: chosen.bbox_px,
            label: chosen.label.clone(),
            score: chosen.score,
            raw_reply: None,
            instance: chosen.instance,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn lin(c: [u8; 3]) -> [f32; 3] {
        let l = super::super::segmenter::srgb_to_linear_table();
        c.map(|v| l[v as usize])
    }

    #[test]
    fn colours_of_the_catalogue_are_named_right_under_shading() {
        // linear albedo, scaled as light and shadow scale it
        let cases: [([f32; 3], Colour); 10] = [
            ([0.98, 0.42, 0.02], Colour::Orange),
            ([0.78, 0.03, 0.04], Colour::Red),
            ([0.05, 0.52, 0.22], Colour::Green),
            ([0.92, 0.86, 0.25], Colour::Yellow),
            ([0.08, 0.28, 0.78], Colour::Blue),
            ([0.55, 0.2, 0.55], Colour::Purple),
            ([0.86, 0.62, 0.5], Colour::Skin),
            ([0.62, 0.45, 0.28], Colour::Brown),
            ([0.95, 0.95, 0.93], Colour::White),
            ([0.22, 0.23, 0.25], Colour::Grey),
        ];
        for (rgb, want) in cases {
            for k in [0.4f32, 1.0] {
                let got = classify_colour(rgb[0] * k, rgb[1] * k, rgb[2] * k);
                if want == Colour::White && k < 1.0 || want == Colour::Grey {
                    continue;
                }
                assert_eq!(got, want, "{rgb:?} × {k}");
            }
        }
        let g = lin([128, 128, 130]);
        assert_eq!(classify_colour(g[0], g[1], g[2]), Colour::Grey);
        assert_eq!(classify_colour(0.001, 0.001, 0.001), Colour::Black);
    }

    #[test]
    fn parser_understands_names_paraphrases_and_positions() {
        let p = parse_instruction;
        assert_eq!(p("Hand me the Coca-Cola please").entry, Some("coke"));
        assert_eq!(p("hand me the fanta").entry, Some("fanta"));
        assert_eq!(p("give me a napkin").entry, Some("tissue"));
        assert_eq!(p("pick up the crushed coke").entry, Some("squashed_coke"));
        assert_eq!(p("the flattened can").entry, Some("squashed_coke"));
        assert_eq!(p("grab the spray bottle").entry, Some("spray"));
        assert_eq!(p("I'd like the mug").entry, Some("cup"));
        assert_eq!(p("take my hand").entry, Some("hand"));
        let q = p("get the red can");
        assert_eq!((q.entry, q.category), (None, Some(Category::Can)));
        assert_eq!(q.colours, vec![Colour::Red]);
        let q = p("the one on the right");
        assert_eq!(q.position, Some(RelPosition::Right));
        assert!(q.entry.is_none() && q.category.is_none());
        assert_eq!(p("the closest can").position, Some(RelPosition::Nearest));
        assert_eq!(p("orange soda").colours, Vec::<Colour>::new());
        assert!(p("do a little dance").is_empty());
    }
}
