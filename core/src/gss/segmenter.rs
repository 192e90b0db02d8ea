//! Instance segmentation for GSS: the [`Segmenter`] trait and the built-in classical
//! segmenter, which needs no model file.
//!
//! The classical segmenter works on tabletop images seen from a head camera:
//! 1. **Table model**, fitted to each image: the table is the surface that fills most of the
//!    frame, so its chromaticity is the mode of the image's chromaticity histogram (linear RGB
//!    normalised by brightness, which shading and shadows leave unchanged). A pixel is table when
//!    its chromaticity is within a few spreads of that mode and it is no brighter than the table
//!    gets, or when it shows the table's fine texture.
//! 2. **Foreground** = not table; cleaned with a 3×3 opening; regions touching the top border
//!    (the floor beyond the far table edge) are dropped.
//! 3. **Arm removal**: the arm enters the frame from the bottom edge and is grey/white. Its
//!    pixels are the neutral foreground pixels flood-filled from the bottom row, kept inside the
//!    columns where the arm crosses the bottom edge and stopped where the region, after
//!    narrowing at the arm's end, widens again, or where it steps up into a neutral brighter
//!    than the table (a white or silver object behind it; the arm's greys are darker). A
//!    component left over that lies mostly along the arm (a highlight on a link's edge) joins
//!    the arm.
//! 4. **Instances** = 8-connected components of what is left, holes filled, small ones dropped;
//!    objects that touch in the image are split at the neck between them
//!    ([`split_at_necks`]). With a depth image, objects that overlap in the image (one in front
//!    of the other) are first cut apart where the depth jumps ([`split_at_depth_jumps`]); from
//!    RGB alone such a pair stays one instance.

use super::grounder::classify_colour;
use super::mask::{
    connected_components, dilate3, erode3, fill_holes, relabel, split_at_depth_jumps,
    split_at_necks, Component, Mask,
};
use crate::scene::BoxPx;
use image::RgbImage;
use rayon::prelude::*;
use serde::Serialize;

/// One segmented object.
#[derive(Debug, Clone, Serialize)]
pub struct Instance {
    pub mask: Mask,
    /// Tight box of the mask, `[x1, y1, x2, y2]`, x2/y2 exclusive.
    pub bbox_px: BoxPx,
    /// Detector confidence (1 for the classical segmenter).
    pub score: f32,
    /// A class name when the segmenter has one (YOLO); `None` for the classical segmenter.
    pub class: Option<String>,
}

impl Instance {
    pub fn new(mask: Mask, score: f32, class: Option<String>) -> Self {
        Instance {
            bbox_px: mask.bbox_px(),
            mask,
            score,
            class,
        }
    }
}

/// A segmenter's output for one image.
#[derive(Debug, Clone, Serialize)]
pub struct Segmentation {
    pub instances: Vec<Instance>,
    /// The robot's own pixels when the segmenter finds them (not an instance).
    pub robot: Option<Mask>,
    /// The fitted table model, for the classical segmenter.
    pub table: Option<TableModel>,
}

/// Why segmentation failed.
#[derive(Debug, thiserror::Error)]
pub enum SegmentError {
    #[error("image is {width}x{height}; the segmenter needs at least 16x16")]
    TooSmall { width: u32, height: u32 },
    #[error(
        "no table found: the most common colour covers only {fraction:.0}% of the image \
         (the classical segmenter needs a tabletop filling most of the frame)"
    )]
    NoTable { fraction: f64 },
    #[cfg(feature = "yolo")]
    #[error(transparent)]
    Yolo(#[from] super::yolo::YoloError),
}

/// Image → instance masks. `roi`, when given, limits the output to instances inside that box
/// (each clipped to it).
pub trait Segmenter: Send + Sync {
    /// Short name for traces (`classical`, `yolov8-seg`).
    fn name(&self) -> &str;
    fn segment(&self, image: &RgbImage, roi: Option<&BoxPx>) -> Result<Segmentation, SegmentError>;
    /// [`Segmenter::segment`] with a depth image (camera z in metres, row-major, one value a
    /// pixel of `image`) that a segmenter may use to separate objects that overlap in the
    /// image; the default ignores it.
    fn segment_with_depth(
        &self,
        image: &RgbImage,
        depth: Option<&[f32]>,
        roi: Option<&BoxPx>,
    ) -> Result<Segmentation, SegmentError> {
        let _ = depth;
        self.segment(image, roi)
    }
}

/// Keep the instances that overlap `roi`, clipped to it.
pub(crate) fn restrict_to_roi(
    instances: Vec<Instance>,
    roi: &BoxPx,
    min_area: usize,
) -> Vec<Instance> {
    instances
        .into_iter()
        .filter_map(|inst| {
            let m = inst.mask.clipped(roi);
            (m.area() >= min_area).then(|| Instance::new(m, inst.score, inst.class))
        })
        .collect()
}

/// The table's colour model fitted to one image.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct TableModel {
    /// Mean chromaticity `(r, b) / (r + g + b)` of the table, linear RGB.
    pub chroma: [f32; 2],
    /// Spread (standard deviation) of the chromaticity.
    pub chroma_sigma: f32,
    /// Brightest the table gets (linear `r + g + b`), a high percentile of its pixels.
    pub max_brightness: f32,
    /// Fraction of the image the table model claims.
    pub fraction: f32,
}

/// Tunables of the classical segmenter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClassicalParams {
    /// A pixel is table when its chromaticity is within this many spreads of the table's.
    pub chroma_sigmas: f32,
    /// Chromaticity tolerance floor (absolute).
    pub chroma_floor: f32,
    /// Pixels brighter than the table's maximum times this are foreground even with table
    /// chromaticity (e.g. a lit cardboard top).
    pub brightness_margin: f32,
    /// Neutral (grey/white) when both `|r/s − 1/3|` and `|b/s − 1/3|` are below this.
    pub neutral_tolerance: f32,
    /// Instances smaller than this fraction of the image are dropped.
    pub min_area_fraction: f64,
    /// Extra columns either side of where the arm crosses the bottom edge.
    pub arm_margin_px: u32,
    /// The arm's flood climbs into a brighter neutral pixel (the gripper's grey above the
    /// wrist's shaded top) when it is darker than this fraction of the table's brightest:
    /// the arm's grey parts are darker than the table, a lit white or silver object behind the
    /// arm is far brighter.
    pub arm_grey_ceiling: f32,
    /// A component whose outline lies at least this fraction along the arm (within 2 px) is a
    /// piece of the arm the flood did not enter (a highlight on a link's edge, a link seen
    /// beside another), not an object: an object behind or beside the arm meets it along one
    /// side only.
    pub arm_enclosed_fraction: f32,
    /// Touching objects are split where the blob's neck is narrower than this fraction of the
    /// parts' widths (see [`split_at_necks`]).
    pub neck_ratio: f32,
    /// Each part of a split has a distance-transform peak of at least this, pixels.
    pub min_peak_px: f32,
    /// Each part of a split has at least this many pixels.
    pub min_part_area: usize,
    /// With depth: neighbouring pixels whose depths differ by more than this (metres) lie on
    /// different surfaces, one occluding the other; objects are cut apart there.
    pub depth_jump_m: f32,
    /// Pieces cut apart at a depth jump are one object seen partly behind itself (a wrist
    /// behind the palm) when their colour histograms intersect at least this much.
    pub rejoin_colour_overlap: f32,
}

impl Default for ClassicalParams {
    fn default() -> Self {
        ClassicalParams {
            chroma_sigmas: 4.0,
            chroma_floor: 0.008,
            brightness_margin: 1.06,
            neutral_tolerance: 0.035,
            min_area_fraction: 0.0006,
            arm_margin_px: 3,
            arm_grey_ceiling: 1.0,
            arm_enclosed_fraction: 0.6,
            neck_ratio: 0.55,
            min_peak_px: 6.0,
            min_part_area: 350,
            depth_jump_m: 0.02,
            rejoin_colour_overlap: 0.6,
        }
    }
}

/// The built-in segmenter: table model, connected components, arm removal, cleanup.
///
/// ```
/// use rgmp::gss::{ClassicalSegmenter, Segmenter};
/// use rgmp::robot::Robot;
/// use rgmp::scene::{RenderOptions, Scene, SceneConfig};
/// let robot = Robot::default_arm().unwrap();
/// let scene = Scene::generate(&SceneConfig::new(7, &["fanta", "tissue"]), &robot).unwrap();
/// let frame = scene.render(&robot, &RenderOptions::default());
/// let seg = ClassicalSegmenter::default().segment(&frame.rgb, None).unwrap();
/// assert_eq!(seg.instances.len(), 2);
/// assert!(seg.robot.is_some());
/// ```
#[derive(Debug, Clone, Default)]
pub struct ClassicalSegmenter {
    pub params: ClassicalParams,
}

/// sRGB byte → linear, tabulated.
pub(crate) fn srgb_to_linear_table() -> &'static [f32; 256] {
    static T: std::sync::OnceLock<[f32; 256]> = std::sync::OnceLock::new();
    T.get_or_init(|| {
        let mut t = [0f32; 256];
        for (i, v) in t.iter_mut().enumerate() {
            let c = i as f32 / 255.0;
            *v = if c <= 0.04045 {
                c / 12.92
            } else {
                ((c + 0.055) / 1.055).powf(2.4)
            };
        }
        t
    })
}

/// Per-pixel colour features of an image, computed on demand from its bytes (tabulated
/// sRGB → linear; no per-frame buffers).
pub(crate) struct PixelFeatures<'a> {
    pub w: usize,
    pub h: usize,
    raw: &'a [u8],
    lut: &'static [f32; 256],
}

impl<'a> PixelFeatures<'a> {
    pub fn new(image: &'a RgbImage) -> Self {
        PixelFeatures {
            w: image.width() as usize,
            h: image.height() as usize,
            raw: image.as_raw(),
            lut: srgb_to_linear_table(),
        }
    }

    /// Linear `[r, g, b]` of pixel `i`.
    #[inline]
    pub fn linear(&self, i: usize) -> [f32; 3] {
        let p = &self.raw[3 * i..3 * i + 3];
        [
            self.lut[p[0] as usize],
            self.lut[p[1] as usize],
            self.lut[p[2] as usize],
        ]
    }

    /// `[r / s, b / s, s]` (linear, `s = r + g + b`; grey chromaticity for black).
    #[inline]
    pub fn feat(&self, i: usize) -> [f32; 3] {
        let [r, g, b] = self.linear(i);
        let sum = r + g + b;
        if sum > 1e-4 {
            let inv = 1.0 / sum;
            [r * inv, b * inv, sum]
        } else {
            [1.0 / 3.0, 1.0 / 3.0, sum]
        }
    }

    #[inline]
    pub fn s(&self, i: usize) -> f32 {
        let [r, g, b] = self.linear(i);
        r + g + b
    }
}

impl ClassicalSegmenter {
    /// Join pieces that touch across a depth cut and have the same colours: a depth jump
    /// inside one object (self-occlusion) rather than between two.
    fn rejoin_same_colour(
        &self,
        f: &PixelFeatures,
        mut labels: Vec<u32>,
        comps: Vec<Component>,
    ) -> (Vec<u32>, Vec<Component>) {
        let (w, h) = (f.w, f.h);
        let k = comps.len();
        if k < 2 {
            return (labels, comps);
        }
        // Per piece, the histogram of its pixels' colours; per pair of pieces, the number of
        // 4-neighbour pixel pairs where they touch (rows in parallel, then summed).
        type Contacts = std::collections::HashMap<(u32, u32), u32>;
        let (hist, contacts) = (0..h)
            .into_par_iter()
            .fold(
                || (vec![[0u32; 13]; k], Contacts::default()),
                |(mut hist, mut contacts), y| {
                    for x in 0..w {
                        let i = y * w + x;
                        let l = labels[i];
                        if l == 0 {
                            continue;
                        }
                        let [r, g, b] = f.linear(i);
                        hist[l as usize - 1][classify_colour(r, g, b) as usize] += 1;
                        for j in [(x + 1 < w).then_some(i + 1), (y + 1 < h).then_some(i + w)]
                            .into_iter()
                            .flatten()
                        {
                            let m = labels[j];
                            if m != 0 && m != l {
                                *contacts.entry((l.min(m), l.max(m))).or_default() += 1;
                            }
                        }
                    }
                    (hist, contacts)
                },
            )
            .reduce(
                || (vec![[0u32; 13]; k], Contacts::default()),
                |(mut hist, mut contacts), (other_hist, other_contacts)| {
                    for (a, b) in hist.iter_mut().zip(&other_hist) {
                        a.iter_mut().zip(b).for_each(|(a, b)| *a += b);
                    }
                    for (pair, n) in other_contacts {
                        *contacts.entry(pair).or_default() += n;
                    }
                    (hist, contacts)
                },
            );
        let overlap = |a: usize, b: usize| -> f32 {
            let (na, nb) = (comps[a].area.max(1) as f32, comps[b].area.max(1) as f32);
            (0..13)
                .map(|c| (hist[a][c] as f32 / na).min(hist[b][c] as f32 / nb))
                .sum()
        };
        let mut parent: Vec<usize> = (0..k).collect();
        fn root(p: &mut [usize], mut i: usize) -> usize {
            while p[i] != i {
                p[i] = p[p[i]];
                i = p[i];
            }
            i
        }
        let mut joined = false;
        let mut pairs: Vec<_> = contacts.into_iter().collect();
        pairs.sort_unstable();
        for ((a, b), n) in pairs {
            let (a, b) = (a as usize - 1, b as usize - 1);
            if n >= 4 && overlap(a, b) >= self.params.rejoin_colour_overlap {
                let (ra, rb) = (root(&mut parent, a), root(&mut parent, b));
                if ra != rb {
                    parent[ra.max(rb)] = ra.min(rb);
                    joined = true;
                }
            }
        }
        if !joined {
            return (labels, comps);
        }
        let fg: Vec<u8> = labels.iter().map(|&l| (l != 0) as u8).collect();
        for l in labels.iter_mut().filter(|l| **l != 0) {
            *l = root(&mut parent, *l as usize - 1) as u32 + 1;
        }
        relabel(&fg, labels, w, h)
    }

    /// Fit the table model: mode of the chromaticity histogram, then the mean, spread and
    /// brightness range of the pixels near it.
    fn fit_table(&self, f: &PixelFeatures) -> Result<TableModel, SegmentError> {
        const BINS: usize = 128;
        let n = f.w * f.h;
        let stride = 3;
        // Every third pixel: (chromaticity r, b, brightness) of the pixels bright enough. The
        // samples are read straight from the image twice (their histogram, then those near
        // its mode), in chunks of consecutive samples.
        const CHUNK: usize = 8192;
        let samples = n.div_ceil(stride);
        let chunks = samples.div_ceil(CHUNK);
        let chunk = |c: usize| {
            (c * CHUNK..((c + 1) * CHUNK).min(samples))
                .map(|k| f.feat(k * stride))
                .filter(|v| v[2] >= 0.05)
        };
        let bin = |v: &[f32; 3]| {
            let a = ((v[0] * BINS as f32) as usize).min(BINS - 1);
            let b = ((v[1] * BINS as f32) as usize).min(BINS - 1);
            a * BINS + b
        };
        let (hist, counted) = (0..chunks)
            .into_par_iter()
            .fold(
                || (vec![0u32; BINS * BINS], 0usize),
                |(mut h, mut counted), c| {
                    for v in chunk(c) {
                        h[bin(&v)] += 1;
                        counted += 1;
                    }
                    (h, counted)
                },
            )
            .reduce(
                || (vec![0u32; BINS * BINS], 0),
                |(mut h, a), (other, b)| {
                    h.iter_mut().zip(&other).for_each(|(x, y)| *x += y);
                    (h, a + b)
                },
            );
        // Mode over 3×3 bin neighbourhoods.
        let mut best = (0u32, 0usize, 0usize);
        for a in 1..BINS - 1 {
            for b in 1..BINS - 1 {
                let mut sum = 0;
                for da in 0..3 {
                    for db in 0..3 {
                        sum += hist[(a + da - 1) * BINS + (b + db - 1)];
                    }
                }
                if sum > best.0 {
                    best = (sum, a, b);
                }
            }
        }
        let mode = [
            (best.1 as f32 + 0.5) / BINS as f32,
            (best.2 as f32 + 0.5) / BINS as f32,
        ];
        // Refine: mean and spread of the samples within 2.5 bins of the mode (in sample order,
        // so the sums do not depend on the thread count).
        let r0 = 2.5 / BINS as f32;
        let near: Vec<[f32; 3]> = (0..chunks)
            .into_par_iter()
            .map(|c| {
                chunk(c)
                    .filter(|v| {
                        let (da, db) = (v[0] - mode[0], v[1] - mode[1]);
                        da * da + db * db <= r0 * r0
                    })
                    .collect::<Vec<_>>()
            })
            .collect::<Vec<_>>()
            .concat();
        let cnt = near.len();
        let fraction = cnt as f64 / counted.max(1) as f64;
        if fraction < 0.25 {
            return Err(SegmentError::NoTable {
                fraction: fraction * 100.0,
            });
        }
        let (sa, sb) = near.iter().fold((0f64, 0f64), |(sa, sb), v| {
            (sa + v[0] as f64, sb + v[1] as f64)
        });
        let mean = [(sa / cnt as f64) as f32, (sb / cnt as f64) as f32];
        let var = near.iter().fold(0f64, |var, v| {
            let (da, db) = (v[0] - mean[0], v[1] - mean[1]);
            var + (da * da + db * db) as f64
        });
        let mut bright: Vec<f32> = near.iter().map(|v| v[2]).collect();
        let sigma = ((var / cnt as f64 / 2.0).sqrt() as f32).max(0.002);
        let k = (bright.len() as f64 * 0.995) as usize;
        let k = k.min(bright.len() - 1);
        let (_, max_b, _) = bright.select_nth_unstable_by(k, f32::total_cmp);
        Ok(TableModel {
            chroma: mean,
            chroma_sigma: sigma,
            max_brightness: *max_b,
            fraction: fraction as f32,
        })
    }

    /// Per-pixel: 1 = foreground (not table).
    fn foreground(&self, f: &PixelFeatures, t: &TableModel) -> Vec<u8> {
        let p = &self.params;
        let tol = (p.chroma_sigmas * t.chroma_sigma).max(p.chroma_floor);
        let max_b = t.max_brightness * p.brightness_margin;
        let mut fg = vec![0u8; f.w * f.h];
        fg.par_chunks_mut(f.w).enumerate().for_each(|(y, row)| {
            for (x, out) in row.iter_mut().enumerate() {
                let [cr, cb, s] = f.feat(y * f.w + x);
                // Quantisation makes the chromaticity of dark pixels noisy: widen the tolerance.
                let tol_i = tol + 0.002 / s.max(0.02);
                let (da, db) = (cr - t.chroma[0], cb - t.chroma[1]);
                let table = da * da + db * db <= tol_i * tol_i && s <= max_b && s > 0.03;
                *out = (!table) as u8;
            }
        });
        fg
    }

    /// The arm: neutral foreground flood-filled from the bottom row inside the columns where
    /// it crosses the bottom edge. Returns a full-image 0/1 buffer.
    fn arm(&self, f: &PixelFeatures, fg: &[u8], table: &TableModel) -> Vec<u8> {
        let (w, h) = (f.w, f.h);
        let p = &self.params;
        let neutral = |i: usize| {
            let [cr, cb, _] = f.feat(i);
            (cr - 1.0 / 3.0).abs() < p.neutral_tolerance
                && (cb - 1.0 / 3.0).abs() < p.neutral_tolerance * 1.4
        };
        let grey_ceiling = p.arm_grey_ceiling * table.max_brightness;
        let mut arm = vec![0u8; w * h];
        let y = h - 1;
        let mut x = 0;
        let min_run = (w / 40).max(4);
        while x < w {
            if fg[y * w + x] == 0 || !neutral(y * w + x) {
                x += 1;
                continue;
            }
            let start = x;
            while x < w && fg[y * w + x] != 0 && neutral(y * w + x) {
                x += 1;
            }
            if x - start < min_run {
                continue;
            }
            let lo = start.saturating_sub(p.arm_margin_px as usize);
            let hi = (x + p.arm_margin_px as usize).min(w);
            self.flood_arm(f, fg, &neutral, grey_ceiling, lo, hi, start, x, &mut arm);
        }
        arm
    }

    #[allow(clippy::too_many_arguments)]
    fn flood_arm(
        &self,
        f: &PixelFeatures,
        fg: &[u8],
        neutral: &dyn Fn(usize) -> bool,
        grey_ceiling: f32,
        lo: usize,
        hi: usize,
        seed_lo: usize,
        seed_hi: usize,
        arm: &mut [u8],
    ) {
        let (w, h) = (f.w, f.h);
        // Row by row upwards: a pixel joins when it is neutral foreground inside the band and
        // touches (8-neighbourhood) an arm pixel of the row below or a joined pixel of its own
        // row that is not much darker than it. The arm is shaded smoothly, and its parts get
        // darker going up (white upper arm, grey joints); an object behind it shows as a jump
        // up in brightness (a white tissue or cup rim, a can's silver top) and is not entered.
        // A step up into a grey darker than `grey_ceiling` is still the arm (the gripper above
        // the wrist's shaded top).
        let step_ok =
            |from: usize, to: usize| f.s(to) <= f.s(from) * 1.3 + 0.03 || f.s(to) < grey_ceiling;
        let joinable = |i: usize| fg[i] != 0 && neutral(i);
        let mut prev: Vec<u8> = vec![0; w];
        for x in seed_lo..seed_hi {
            prev[x] = 1;
            arm[(h - 1) * w + x] = 1;
        }
        let mut cur = vec![0u8; w];
        for y in (0..h - 1).rev() {
            cur.iter_mut().for_each(|v| *v = 0);
            let below = (y + 1) * w;
            for (x, c) in cur.iter_mut().enumerate().take(hi).skip(lo) {
                let i = y * w + x;
                if !joinable(i) {
                    continue;
                }
                let from_below = (x.saturating_sub(1)..(x + 2).min(w))
                    .any(|bx| prev[bx] != 0 && step_ok(below + bx, i));
                if from_below {
                    *c = 1;
                }
            }
            // Spread sideways along the row within the band.
            for x in lo + 1..hi {
                let i = y * w + x;
                if cur[x] == 0 && cur[x - 1] != 0 && joinable(i) && step_ok(i - 1, i) {
                    cur[x] = 1;
                }
            }
            for x in (lo..hi - 1).rev() {
                let i = y * w + x;
                if cur[x] == 0 && cur[x + 1] != 0 && joinable(i) && step_ok(i + 1, i) {
                    cur[x] = 1;
                }
            }
            if cur[lo..hi].iter().all(|v| *v == 0) {
                break;
            }
            for x in lo..hi {
                if cur[x] != 0 {
                    arm[y * w + x] = 1;
                }
            }
            std::mem::swap(&mut prev, &mut cur);
        }
    }
}

/// The fraction of component `c`'s outline pixels (those with a 4-neighbour outside it) that
/// have an arm pixel within 2 px.
fn arm_outline_fraction(labels: &[u32], arm: &[u8], w: usize, h: usize, c: &Component) -> f32 {
    let [x1, y1, x2, y2] = c.window.map(|v| v as usize);
    let inside = |x: usize, y: usize| labels[y * w + x] == c.label;
    let (mut outline, mut along_arm) = (0usize, 0usize);
    for y in y1..y2 {
        for x in x1..x2 {
            if !inside(x, y) {
                continue;
            }
            let edge = x == 0
                || y == 0
                || x + 1 == w
                || y + 1 == h
                || !inside(x - 1, y)
                || !inside(x + 1, y)
                || !inside(x, y - 1)
                || !inside(x, y + 1);
            if !edge {
                continue;
            }
            outline += 1;
            let near_arm = (y.saturating_sub(2)..(y + 3).min(h))
                .any(|yy| (x.saturating_sub(2)..(x + 3).min(w)).any(|xx| arm[yy * w + xx] != 0));
            along_arm += usize::from(near_arm);
        }
    }
    if outline == 0 {
        0.0
    } else {
        along_arm as f32 / outline as f32
    }
}

impl Segmenter for ClassicalSegmenter {
    fn name(&self) -> &str {
        "classical"
    }

    fn segment(&self, image: &RgbImage, roi: Option<&BoxPx>) -> Result<Segmentation, SegmentError> {
        self.segment_with_depth(image, None, roi)
    }

    /// With depth, objects that overlap in the image are cut apart along depth jumps
    /// ([`split_at_depth_jumps`]) before the instances are formed.
    fn segment_with_depth(
        &self,
        image: &RgbImage,
        depth: Option<&[f32]>,
        roi: Option<&BoxPx>,
    ) -> Result<Segmentation, SegmentError> {
        let (w, h) = (image.width() as usize, image.height() as usize);
        if w < 16 || h < 16 {
            return Err(SegmentError::TooSmall {
                width: image.width(),
                height: image.height(),
            });
        }
        let f = PixelFeatures::new(image);
        let table = self.fit_table(&f)?;
        let fg = self.foreground(&f, &table);
        let fg = dilate3(&erode3(&fg, w, h), w, h);
        let mut arm = self.arm(&f, &fg, &table);
        let mut objects: Vec<u8> = fg
            .iter()
            .zip(&arm)
            .map(|(&a, &b)| (a != 0 && b == 0) as u8)
            .collect();
        // Remove slivers left along the arm's edge.
        objects = dilate3(&erode3(&objects, w, h), w, h);
        let min_area = ((w * h) as f64 * self.params.min_area_fraction).ceil() as usize;
        let (labels, comps) = match depth.filter(|d| d.len() == w * h) {
            Some(d) => {
                let p = &self.params;
                let (labels, comps) =
                    split_at_depth_jumps(&objects, d, w, h, p.depth_jump_m, p.min_part_area);
                self.rejoin_same_colour(&f, labels, comps)
            }
            None => connected_components(&objects, w, h),
        };
        let size = [w as u32, h as u32];
        let mut instances = Vec::new();
        for c in comps {
            if c.area < min_area || c.window[1] == 0 {
                continue; // too small, or the floor beyond the table's far edge
            }
            let [x1, y1, x2, y2] = c.window;
            if arm_outline_fraction(&labels, &arm, w, h, &c) >= self.params.arm_enclosed_fraction {
                for y in y1 as usize..y2 as usize {
                    let row = y * w + x1 as usize..y * w + x2 as usize;
                    for (a, &l) in arm[row.clone()].iter_mut().zip(&labels[row]) {
                        if l == c.label {
                            *a = 1;
                        }
                    }
                }
                continue;
            }
            let (cw, ch) = ((x2 - x1) as usize, (y2 - y1) as usize);
            let mut local = vec![0u8; cw * ch];
            for yy in 0..ch {
                for xx in 0..cw {
                    let i = (y1 as usize + yy) * w + x1 as usize + xx;
                    local[yy * cw + xx] = (labels[i] == c.label) as u8;
                }
            }
            fill_holes(&mut local, cw, ch);
            let p = &self.params;
            let (parts, n) = if c.area >= 2 * p.min_part_area {
                split_at_necks(
                    &local,
                    cw,
                    ch,
                    p.neck_ratio,
                    p.min_peak_px,
                    p.min_part_area,
                    3,
                )
            } else {
                (local.iter().map(|&v| v as u32).collect(), 1)
            };
            for part in 1..=n {
                let mask = Mask::from_fn(size, c.window, |x, y| {
                    parts[(y - y1) as usize * cw + (x - x1) as usize] == part
                });
                if mask.area() >= min_area {
                    instances.push(Instance::new(mask, 1.0, None));
                }
            }
        }
        // The arm's rows and columns first: the mask is built over its window only.
        let arm_rows = arm.chunks_exact(w).map(|row| row.contains(&1));
        let y_lo = arm_rows.clone().position(|set| set).unwrap_or(0);
        let y_hi = h - arm_rows.rev().position(|set| set).unwrap_or(h);
        let window = [0, y_lo as u32, size[0], y_hi as u32];
        let robot = Mask::from_fn(size, window, |x, y| arm[y as usize * w + x as usize] != 0);
        if let Some(r) = roi {
            instances = restrict_to_roi(instances, r, min_area);
        }
        Ok(Segmentation {
            instances,
            robot: (!robot.is_empty()).then_some(robot),
            table: Some(table),
        })
    }
}
