//! Shape cues of a segmented object: what the geometric-prior rules reason over.
//!
//! Image cues come from the mask: area, perimeter (outer contour), circularity 4πA/P², the
//! aspect ratio of the minimum-area rectangle, solidity (area / convex-hull area) and extent
//! (area / box area).
//!
//! Metric cues come from the calibrated camera and the table plane z = 0 (world frame: origin
//! at the robot base, z up). Without depth, the lowest mask pixel of each column is taken as a
//! point where the object meets the table; the leftmost and rightmost of those bound the
//! footprint across the view, their midpoint is its centre (exact for footprints symmetric
//! about their centre: circles, rectangles, ellipses), and the nearest one gives half its depth
//! along the view. The height is where the ray through the topmost mask pixel crosses the
//! vertical plane at the footprint's far side. With a depth image, the mask's pixels are
//! back-projected instead and the cues are measured on the 3D points.
//!
//! Posture follows from the metric size: `flat` (a sheet), `lying` (low and wide) or
//! `upright`. Clearance is the free distance on the robot-facing side: the nearest other object
//! tall enough to meet the gripper in the corridor from the robot base to the target, surface
//! to surface, for the best of the approach directions a side grasp may take (±30°).

use super::mask::{chain_length, convex_hull, min_area_rect, polygon_area, Mask};
use crate::scene::Camera;
use image::RgbImage;
use k::nalgebra::{Point3, Vector2, Vector3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// How an object stands on the table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Posture {
    /// Taller than it is wide: side access at mid-height.
    Upright,
    /// Low and wide (a can on its side, a crushed can).
    Lying,
    /// A sheet: almost no height.
    Flat,
    /// No metric estimate.
    Unknown,
}

impl Posture {
    pub fn as_str(self) -> &'static str {
        match self {
            Posture::Upright => "upright",
            Posture::Lying => "lying",
            Posture::Flat => "flat",
            Posture::Unknown => "unknown",
        }
    }
}

/// Where the metric cues came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MetricSource {
    /// Camera calibration + the table plane (RGB only).
    TablePlane,
    /// Back-projected depth.
    Depth,
    /// The mask was too small or the camera could not see the table.
    None,
}

/// Tunables of the cue extraction.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct ShapeParams {
    /// Below this height an object is `flat`, metres.
    pub flat_height_m: f64,
    /// Below this height / footprint ratio a non-flat object is `lying`.
    pub lying_ratio: f64,
    /// With depth: an object at least this many times as tall as its footprint's short side
    /// stands on edge (`upright`) however long it is.
    pub upright_thickness_ratio: f64,
    /// RGB only: a surface whose [`Cues::shading_variation`] is below this, and whose far-side
    /// and edge heights are below the next two ratios of its width, is a sheet lying face up.
    pub flat_shading: f64,
    pub flat_far_ratio: f64,
    pub flat_edge_ratio: f64,
    /// RGB only: a far-side height of at least this ratio of the width makes an object upright.
    pub upright_far_ratio: f64,
    /// RGB only: so do vertical edges at both ends of at least this ratio of the width.
    pub upright_edge_ratio: f64,
    /// RGB only: so does a width below this, for an object that is not a sheet, metres.
    pub narrow_width_m: f64,
    /// The robot base on the table, world frame (the corridor's start), metres.
    pub robot_base_xy: [f64; 2],
    /// Half width of the approach corridor (half the open gripper plus the fingers), metres.
    /// 65 mm: with it GSS's turn is the scripted expert's in 982 of 1042 scenes of a can, a
    /// spray bottle, a hand or Fanta standing 38 cm or more from the base (`examples/turn_probe`,
    /// where a turn is the neighbours' doing), against 977 with 60 mm and 975 with 70 mm.
    pub corridor_half_width_m: f64,
    /// How far in front of the target's robot-facing surface the corridor reaches (the
    /// gripper base and wrist behind the fingers), metres.
    pub corridor_length_m: f64,
    /// Half the gripper's height: neighbours lower than the target's mid-height minus this
    /// are passed over, metres.
    pub gripper_half_height_m: f64,
}

impl Default for ShapeParams {
    fn default() -> Self {
        ShapeParams {
            flat_height_m: 0.012,
            lying_ratio: 0.6,
            upright_thickness_ratio: 1.3,
            flat_shading: 0.05,
            flat_far_ratio: 0.6,
            flat_edge_ratio: 0.3,
            upright_far_ratio: 0.9,
            upright_edge_ratio: 0.45,
            narrow_width_m: 0.09,
            robot_base_xy: [0.0, 0.0],
            corridor_half_width_m: 0.065,
            corridor_length_m: 0.12,
            gripper_half_height_m: 0.025,
        }
    }
}

/// The cues of one instance.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Cues {
    pub area_px: f64,
    pub perimeter_px: f64,
    /// 4πA/P²: 1 for a disc, lower for elongated or ragged shapes.
    pub circularity: f64,
    /// Long / short side of the minimum-area rectangle (≥ 1).
    pub aspect_ratio: f64,
    /// Area / convex-hull area.
    pub solidity: f64,
    /// Area / box area.
    pub extent: f64,
    /// Footprint across the line of sight, metres.
    pub width_m: Option<f64>,
    /// Footprint along the line of sight, metres.
    pub depth_m: Option<f64>,
    /// Height above the table, metres.
    pub height_m: Option<f64>,
    /// RGB only: heights of the vertical silhouette edges at the left and right ends (the
    /// height of a prism standing on the table), metres.
    pub edge_heights_m: Option<[f64; 2]>,
    /// RGB only: height of the topmost pixel's ray over the far side of a footprint as deep as
    /// it is wide: about 0 for a sheet, at least the height for an upright object, metres.
    pub far_height_m: Option<f64>,
    /// Relief in the shading inside the mask (within-level brightness deviation over the mean,
    /// after splitting lit from shadowed): near 0 for a flat surface lying face up, high for
    /// curved, crumpled or many-faced ones.
    pub shading_variation: f64,
    /// Larger of width and depth, metres.
    pub footprint_m: Option<f64>,
    /// Footprint centre on the table, world frame.
    pub center_world: Option<[f64; 3]>,
    /// The footprint's long axis on the table as a doubled-angle vector scaled by its
    /// elongation, `e · [cos 2θ, sin 2θ]`: θ the axis's angle from world x (an axis is a
    /// line, so θ and θ + π are one), `e = (λ₁ − λ₂)/(λ₁ + λ₂)` of the visible points' x-y
    /// covariance, 0 for a disc and 1 for a line. Depth only (older traces: `None`).
    #[serde(default)]
    pub axis_world: Option<[f64; 2]>,
    /// Centre of the circle through the visible side points 20–60 % of the height up, on the
    /// table (world x, y): an upright cylinder's axis, which the footprint's box centre misses
    /// by up to half a radius when only the near side is seen (a bottle under a narrow head).
    /// Depth only; `None` when the points are not on a circle (RMS off it over 2 mm: not a
    /// cylinder) or the fit is degenerate (older traces: `None`).
    #[serde(default)]
    pub body_center_world: Option<[f64; 2]>,
    /// Horizontal distance of the footprint centre from the robot base, metres.
    pub distance_m: Option<f64>,
    pub posture: Posture,
    /// Free distance on the robot-facing side to the nearest object in the approach corridor
    /// (the best of the approach directions a side grasp may take), metres; `None` when a
    /// direction is clear.
    pub clearance_m: Option<f64>,
    /// Index of that nearest object among the instances.
    pub blocker: Option<usize>,
    /// How far a side grasp's approach turns from radial to find a free corridor, degrees:
    /// the first direction in the scripted expert's order (0°, +10°, −10°, +20°, … ±30°)
    /// whose corridor is clear, or the widest one's when none is. `None` without a metric
    /// footprint (older traces: `None`).
    #[serde(default)]
    pub approach_turn_deg: Option<f64>,
    /// Where a side grasp takes hold, measured on the target's own surface (world x, y, z;
    /// after the approach turn is known): with depth, in the band of visible points
    /// [`ANCHOR_BAND`] of the height up, the point nearest the robot along the (turned)
    /// approach, centred across it between the outermost of the band's points up to
    /// [`ANCHOR_DEPTH_M`] behind it, at half the height of the *near face*: of all the visible
    /// points up to [`ANCHOR_DEPTH_M`] behind it (a hand's fingertips, 8 cm high, not its
    /// thumb on top, 10 cm).
    /// A grasp that closes a fixed depth past an object's near face at mid-height is the same
    /// grasp on a can, a bottle and a hand's fingers: a tool pose measured from this point
    /// carries over between shapes ([`crate::tool_space::TargetSpace::Tool`]'s `anchored`).
    /// Without depth (or with too few points in the band), the table-plane footprint's near
    /// edge instead, at half the object's height: its centre less half its depth along the
    /// approach. `None` without a metric footprint or a turn (older traces: `None`).
    #[serde(default)]
    pub grasp_anchor_world: Option<[f64; 3]>,
    /// How far a side grasp's tool pitches down from level, degrees: the first pitch the
    /// scripted expert tries for a grasp point at the anchor's height
    /// ([`crate::expert::side_pitches_deg`]). Below [`crate::expert::LOW_GRASP_M`] a level
    /// gripper puts its wrist on the table, and the grasp comes in 45° down; higher up, level.
    /// It is the same rule because both stand for the gripper's geometry; here it reads the
    /// height GSS measured. `None` without an anchor (older traces: `None`).
    #[serde(default)]
    pub approach_pitch_deg: Option<f64>,
    /// The mask's lower edge touches the arm or another object: the table contact is hidden
    /// and the metric cues are less reliable.
    pub occluded: bool,
    pub metric_source: MetricSource,
}

/// Image-only cues and the table contact of one mask (before the corridor is known).
#[derive(Debug, Clone)]
struct Metric {
    width: f64,
    depth: f64,
    height: f64,
    center: Point3<f64>,
    /// Height of the vertical silhouette edges at the left and right ends (table plane only).
    edge_heights: Option<[f64; 2]>,
    /// Height of the top pixel's ray over the far side of a footprint as deep as it is wide
    /// (table plane only): ~0 for a sheet, the height for an upright object.
    far_height: Option<f64>,
    /// Short and long side of the footprint's minimum-area rectangle on the table, whatever
    /// its yaw (depth only).
    footprint_sides: Option<[f64; 2]>,
    /// See [`Cues::axis_world`] (depth only).
    axis: Option<[f64; 2]>,
    /// See [`Cues::body_center_world`] (depth only).
    body_center: Option<[f64; 2]>,
    /// The visible points, world frame (depth only; [`Cues::grasp_anchor_world`] is measured
    /// on them once the approach turn is known).
    points: Vec<[f64; 3]>,
}

/// Cues for every instance (clearance needs them all). `occluders` marks pixels that hide
/// what is behind them (the arm, other objects): `occluded` is measured against it.
pub fn cues_for_all(
    image: &RgbImage,
    masks: &[&Mask],
    camera: &Camera,
    depth: Option<&[f32]>,
    robot: Option<&Mask>,
    params: &ShapeParams,
) -> Vec<Cues> {
    // Each instance's own cues, then the corridors (which read the others' positions and
    // sizes only), then the grasp anchors (which read the instance's corridor): each step
    // over the instances in parallel.
    let (mut out, points): (Vec<Cues>, Vec<Vec<[f64; 3]>>) = masks
        .par_iter()
        .enumerate()
        .map(|(i, m)| {
            let others = |x: i64, y: i64| {
                robot.is_some_and(|r| r.contains_i(x, y))
                    || masks
                        .iter()
                        .enumerate()
                        .any(|(j, o)| j != i && o.contains_i(x, y))
            };
            single_cues(image, m, camera, depth, &others, params)
        })
        .unzip();
    let corridors: Vec<Corridor> = (0..out.len())
        .into_par_iter()
        .map(|i| clearance(i, &out, params))
        .collect();
    for (c, corridor) in out.iter_mut().zip(corridors) {
        c.clearance_m = corridor.gap;
        c.blocker = corridor.blocker;
        c.approach_turn_deg = corridor.turn_deg;
    }
    out.par_iter_mut().zip(&points).for_each(|(c, points)| {
        c.grasp_anchor_world = grasp_anchor(c, points, params);
        c.approach_pitch_deg = c
            .grasp_anchor_world
            .map(|a| crate::expert::side_pitches_deg(a[2])[0]);
    });
    out
}

/// The fraction of the height, from below, of the points [`Cues::grasp_anchor_world`] is
/// measured on: a side grasp's fingers close around the middle, and the band leaves out a
/// bottle's head and the table.
pub const ANCHOR_BAND: [f64; 2] = [0.3, 0.7];

/// How deep past the near face the points are that centre [`Cues::grasp_anchor_world`]
/// across the approach, metres.
pub const ANCHOR_DEPTH_M: f64 = 0.03;

/// [`Cues::grasp_anchor_world`] from the target's visible points. The extremes are the 2nd
/// and 98th percentiles, so a few stray points at the mask's edge do not move it.
fn grasp_anchor(c: &Cues, points: &[[f64; 3]], params: &ShapeParams) -> Option<[f64; 3]> {
    let (centre, height, turn) = (c.center_world?, c.height_m?, c.approach_turn_deg?);
    let centre = Vector2::new(centre[0], centre[1]);
    let outward = centre - Vector2::from(params.robot_base_xy);
    if outward.norm() < 1e-6 {
        return None;
    }
    let b = outward.y.atan2(outward.x) + turn.to_radians();
    let (along, across) = (
        Vector2::new(b.cos(), b.sin()),
        Vector2::new(-b.sin(), b.cos()),
    );
    let in_band = |z: f64| z >= ANCHOR_BAND[0] * height && z <= ANCHOR_BAND[1] * height;
    if points.iter().filter(|p| in_band(p[2])).count() < 12 {
        // Without depth (or too few points): the footprint's near edge, its centre less half
        // its depth along the approach.
        let p = centre - along * (c.depth_m? / 2.0);
        return Some([p.x, p.y, height / 2.0]);
    }
    // Each point's offset from the centre along the approach and across it, and its height.
    let offsets: Vec<[f64; 3]> = points
        .iter()
        .map(|p| {
            let v = Vector2::new(p[0], p[1]) - centre;
            [v.dot(&along), v.dot(&across), p[2]]
        })
        .collect();
    let pct = |v: &mut [f64], q: f64| {
        let k = ((v.len() - 1) as f64 * q).round() as usize;
        *v.select_nth_unstable_by(k, f64::total_cmp).1
    };
    let mut a: Vec<f64> = offsets
        .iter()
        .filter(|o| in_band(o[2]))
        .map(|o| o[0])
        .collect();
    let near = pct(&mut a, 0.02);
    let face = |o: &&[f64; 3]| o[0] <= near + ANCHOR_DEPTH_M;
    // Across: the middle of the band's points within [`ANCHOR_DEPTH_M`] of the near face, so
    // that for an object turned from the approach (a hand) it is the middle of what the
    // fingers first close on, not of the whole object.
    let mut x: Vec<f64> = offsets
        .iter()
        .filter(|o| in_band(o[2]) && face(o))
        .map(|o| o[1])
        .collect();
    // Up: half the near face's height, of all its points.
    let mut z: Vec<f64> = offsets.iter().filter(face).map(|o| o[2]).collect();
    if x.is_empty() || z.is_empty() {
        return None;
    }
    let mid = (pct(&mut x, 0.02) + pct(&mut x, 0.98)) / 2.0;
    let top = pct(&mut z, 0.98).clamp(0.0, height);
    let p = centre + along * near + across * mid;
    Some([p.x, p.y, top / 2.0])
}

/// Cues of one mask, and its visible points for the grasp anchor; `clearance_m`, the approach
/// turn and the anchor are left empty (see [`cues_for_all`]).
fn single_cues(
    image: &RgbImage,
    m: &Mask,
    camera: &Camera,
    depth: Option<&[f32]>,
    occluder: &dyn Fn(i64, i64) -> bool,
    params: &ShapeParams,
) -> (Cues, Vec<[f64; 3]>) {
    let area = m.area() as f64;
    let contour = m.outer_contour();
    let perimeter = chain_length(&contour).max(1.0);
    // Hull of the pixel squares' corners: the shape's outline, not its pixel centres.
    let mut corners: Vec<[f64; 2]> = Vec::with_capacity(contour.len() * 4);
    for p in &contour {
        let (x, y) = (p[0] as f64, p[1] as f64);
        corners.extend_from_slice(&[[x, y], [x + 1.0, y], [x, y + 1.0], [x + 1.0, y + 1.0]]);
    }
    let hull = convex_hull(&corners);
    let hull_area = polygon_area(&hull).max(1.0);
    let rect = min_area_rect(&hull);
    let b = m.bbox_px();
    let box_area = ((b[2] - b[0]) * (b[3] - b[1])).max(1.0);
    let occluded = lower_edge_occluded(m, occluder);
    let (metric, source) = match depth {
        Some(d) => (metric_from_depth(m, camera, d), MetricSource::Depth),
        None => (metric_from_table(m, camera), MetricSource::TablePlane),
    };
    let metric_source = if metric.is_some() {
        source
    } else {
        MetricSource::None
    };
    let shading_variation = shading_variation(image, m);
    let posture = match (&metric, source) {
        (None, _) => Posture::Unknown,
        (Some(mm), MetricSource::Depth) => posture_from_depth(mm, params),
        (Some(mm), _) => posture_from_silhouette(mm, shading_variation, params),
    };
    let metric = metric.map(|mut mm| {
        if source == MetricSource::TablePlane {
            mm.height = rgb_height(&mm, posture);
        }
        mm
    });
    let base = Vector2::from(params.robot_base_xy);
    let cues = Cues {
        area_px: area,
        perimeter_px: perimeter,
        circularity: 4.0 * std::f64::consts::PI * area / (perimeter * perimeter),
        aspect_ratio: if rect.size[1] > 0.0 {
            rect.size[0] / rect.size[1]
        } else {
            1.0
        },
        solidity: (area / hull_area).min(1.0),
        extent: area / box_area,
        width_m: metric.as_ref().map(|mm| mm.width),
        depth_m: metric.as_ref().map(|mm| mm.depth),
        height_m: metric.as_ref().map(|mm| mm.height),
        edge_heights_m: metric.as_ref().and_then(|mm| mm.edge_heights),
        far_height_m: metric.as_ref().and_then(|mm| mm.far_height),
        shading_variation,
        footprint_m: metric.as_ref().map(|mm| mm.width.max(mm.depth)),
        center_world: metric
            .as_ref()
            .map(|mm| [mm.center.x, mm.center.y, mm.center.z]),
        axis_world: metric.as_ref().and_then(|mm| mm.axis),
        body_center_world: metric.as_ref().and_then(|mm| mm.body_center),
        distance_m: metric
            .as_ref()
            .map(|mm| (mm.center.coords.xy() - base).norm()),
        posture,
        clearance_m: None,
        blocker: None,
        approach_turn_deg: None,
        grasp_anchor_world: None,
        approach_pitch_deg: None,
        occluded,
        metric_source,
    };
    (cues, metric.map(|mm| mm.points).unwrap_or_default())
}

/// Brightness variation over the mask's interior (pixels whose neighbours two pixels away are
/// in the mask too, so edges do not count): the within-level standard deviation over the mean
/// after splitting the brightness into two levels (Otsu), so that a shadow falling across a
/// flat sheet does not count as relief.
fn shading_variation(image: &RgbImage, m: &Mask) -> f64 {
    let lut = super::segmenter::srgb_to_linear_table();
    let mut vals: Vec<f32> = Vec::with_capacity(m.area());
    for (x, y) in m.pixels() {
        let (xi, yi) = (x as i64, y as i64);
        if !(m.contains_i(xi - 2, yi)
            && m.contains_i(xi + 2, yi)
            && m.contains_i(xi, yi - 2)
            && m.contains_i(xi, yi + 2))
        {
            continue;
        }
        let p = image.get_pixel(x, y).0;
        vals.push(lut[p[0] as usize] + lut[p[1] as usize] + lut[p[2] as usize]);
    }
    if vals.len() < 8 {
        return 0.0;
    }
    let n = vals.len() as f64;
    let mean = vals.iter().map(|&v| v as f64).sum::<f64>() / n;
    if mean <= 0.0 {
        return 0.0;
    }
    // Otsu on a 64-bin histogram of brightness (0..3).
    const B: usize = 64;
    let mut hist = [0f64; B];
    for &v in &vals {
        hist[((v / 3.0 * B as f32) as usize).min(B - 1)] += 1.0;
    }
    let centre = |k: usize| (k as f64 + 0.5) * 3.0 / B as f64;
    let total_mu: f64 = (0..B).map(|k| hist[k] * centre(k)).sum();
    let (mut w0, mut mu0, mut best, mut split) = (0.0, 0.0, -1.0, 0.0);
    for (k, &count) in hist.iter().enumerate().take(B - 1) {
        w0 += count;
        mu0 += count * centre(k);
        let w1 = n - w0;
        if w0 == 0.0 || w1 == 0.0 {
            continue;
        }
        let (m0, m1) = (mu0 / w0, (total_mu - mu0) / w1);
        let between = w0 * w1 * (m0 - m1) * (m0 - m1);
        if between > best {
            best = between;
            split = (k + 1) as f64 * 3.0 / B as f64;
        }
    }
    let (mut s, mut ss, mut c) = ([0f64; 2], [0f64; 2], [0f64; 2]);
    for &v in &vals {
        let k = (v as f64 >= split) as usize;
        s[k] += v as f64;
        ss[k] += (v as f64) * (v as f64);
        c[k] += 1.0;
    }
    let within: f64 = (0..2)
        .filter(|&k| c[k] > 0.0)
        .map(|k| ss[k] - s[k] * s[k] / c[k])
        .sum::<f64>()
        .max(0.0);
    (within / n).sqrt() / mean
}

/// Posture from measured 3D points: a sheet is under [`ShapeParams::flat_height_m`] tall; an
/// object stands when it is tall against its footprint's long side
/// ([`ShapeParams::lying_ratio`]) or against its short side
/// ([`ShapeParams::upright_thickness_ratio`]: a hand or a book on its edge, thin across and
/// long along the table); otherwise it lies (a crushed can, a can on its side, whose height is
/// about its short side).
fn posture_from_depth(m: &Metric, params: &ShapeParams) -> Posture {
    let [short, long] = m
        .footprint_sides
        .unwrap_or([m.width.min(m.depth), m.width.max(m.depth)]);
    if m.height < params.flat_height_m {
        Posture::Flat
    } else if m.height >= params.lying_ratio * long
        || m.height >= params.upright_thickness_ratio * short
    {
        Posture::Upright
    } else {
        Posture::Lying
    }
}

/// [`Cues::body_center_world`]: an algebraic (Kåsa) circle fit in x-y to the points between 20
/// and 60 % of `height`; `None` with fewer than 12 of them, a singular fit, a radius over
/// 15 cm, or points more than [`BODY_FIT_RMS_M`] off the circle (no cylinder there).
fn body_center(pts: &[Point3<f64>], height: f64) -> Option<[f64; 2]> {
    let band: Vec<&Point3<f64>> = pts
        .iter()
        .filter(|p| p.z >= 0.2 * height && p.z <= 0.6 * height)
        .collect();
    if band.len() < 12 {
        return None;
    }
    // x² + y² + D x + E y + F = 0 in least squares, about the points' mean for conditioning.
    let n = band.len() as f64;
    let [mx, my] = xy_mean(band.iter().copied());
    let mut a = k::nalgebra::Matrix3::<f64>::zeros();
    let mut b = k::nalgebra::Vector3::<f64>::zeros();
    for p in &band {
        let (x, y) = (p.x - mx, p.y - my);
        let row = k::nalgebra::Vector3::new(x, y, 1.0);
        a += row * row.transpose();
        b -= row * (x * x + y * y);
    }
    let s = a.lu().solve(&b)?;
    let (cx, cy) = (-s.x / 2.0, -s.y / 2.0);
    let r2 = cx * cx + cy * cy - s.z;
    if !(r2 > 0.0 && r2.sqrt() < 0.15 && cx.is_finite() && cy.is_finite()) {
        return None;
    }
    let r = r2.sqrt();
    let rms = (band
        .iter()
        .map(|p| ((p.x - mx - cx).hypot(p.y - my - cy) - r).powi(2))
        .sum::<f64>()
        / n)
        .sqrt();
    (rms <= BODY_FIT_RMS_M).then_some([cx + mx, cy + my])
}

/// Mean x and y of points (0 for none).
fn xy_mean<'a>(pts: impl ExactSizeIterator<Item = &'a Point3<f64>>) -> [f64; 2] {
    let n = pts.len().max(1) as f64;
    let (x, y) = pts.fold((0.0, 0.0), |(x, y), p| (x + p.x / n, y + p.y / n));
    [x, y]
}

/// How far (RMS) side points may lie off their circle for [`Cues::body_center_world`], metres.
const BODY_FIT_RMS_M: f64 = 0.002;

/// The long axis of points' x-y spread, as [`Cues::axis_world`] gives it.
fn footprint_axis(pts: &[Point3<f64>]) -> [f64; 2] {
    let [mx, my] = xy_mean(pts.iter());
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for p in pts {
        let (dx, dy) = (p.x - mx, p.y - my);
        sxx += dx * dx;
        syy += dy * dy;
        sxy += dx * dy;
    }
    // For a 2×2 covariance, (sxx − syy, 2 sxy) points along the doubled long-axis angle and
    // its length over the trace is the elongation.
    let trace = sxx + syy;
    if trace <= 0.0 {
        return [0.0, 0.0];
    }
    [(sxx - syy) / trace, 2.0 * sxy / trace]
}

/// Short and long side of the minimum-area rectangle around points' table positions.
fn footprint_sides(pts: &[Point3<f64>]) -> [f64; 2] {
    // On a 2 mm grid: the hull of thousands of scattered points has hundreds of vertices
    // (and the rectangle search is quadratic in them); of grid points far fewer.
    const GRID: f64 = 0.002;
    let xy: Vec<[f64; 2]> = pts
        .iter()
        .map(|p| [(p.x / GRID).round() * GRID, (p.y / GRID).round() * GRID])
        .collect();
    let hull = convex_hull(&xy);
    let r = min_area_rect(&hull);
    [r.size[1], r.size[0]]
}

/// Posture from a single RGB view.
///
/// The silhouette alone cannot tell a sheet from a low object of the same outline, so shading
/// decides that: a sheet lying face up is evenly lit. An object stands upright when its top
/// rises high over the far side of its footprint, or when the vertical edges at both ends of
/// its silhouette are tall, relative to its width; a narrow object that is not a sheet is taken
/// as standing too (its edges are short only when its sides are hidden or camouflaged). The
/// thresholds are in [`ShapeParams`]; with depth, posture is measured instead.
fn posture_from_silhouette(m: &Metric, shading: f64, params: &ShapeParams) -> Posture {
    let edges = m.edge_heights.unwrap_or([0.0, 0.0]);
    // Both ends: an overhang (a spray head, a cup handle, a crumpled end) raises only one.
    let edge = edges[0].min(edges[1]) / m.width.max(1e-3);
    let far = m.far_height.unwrap_or(m.height) / m.width.max(1e-3);
    if shading < params.flat_shading && far < params.flat_far_ratio && edge < params.flat_edge_ratio
    {
        Posture::Flat
    } else if far >= params.upright_far_ratio
        || edge >= params.upright_edge_ratio
        || m.width < params.narrow_width_m
    {
        Posture::Upright
    } else {
        Posture::Lying
    }
}

/// The height reported for an RGB-only estimate, by posture: a sheet's far-side height (about
/// 0), a lying object's lower end edge, an upright object's highest estimate.
fn rgb_height(m: &Metric, posture: Posture) -> f64 {
    let edges = m.edge_heights.unwrap_or([0.0, 0.0]);
    let edge = edges[0].min(edges[1]);
    let far = m.far_height.unwrap_or(m.height);
    match posture {
        Posture::Flat => far,
        Posture::Lying => edge,
        Posture::Upright | Posture::Unknown => far.max(edges[0]).max(edges[1]),
    }
}

/// Whether a fifth or more of the mask's bottom boundary sits on an occluder.
fn lower_edge_occluded(m: &Mask, occluder: &dyn Fn(i64, i64) -> bool) -> bool {
    let [x1, _, x2, _] = m.window();
    let (mut cols, mut hidden) = (0, 0);
    for x in x1..x2 {
        let Some(y) = lowest_in_column(m, x) else {
            continue;
        };
        cols += 1;
        if (y as i64 + 1..=y as i64 + 2).any(|yy| occluder(x as i64, yy)) {
            hidden += 1;
        }
    }
    cols > 0 && hidden * 5 >= cols
}

fn lowest_in_column(m: &Mask, x: u32) -> Option<u32> {
    let [_, y1, _, y2] = m.window();
    (y1..y2).rev().find(|&y| m.contains(x, y))
}

/// Horizontal unit vector along the line of sight from the camera to `p`.
fn view_dir(camera: &Camera, p: &Point3<f64>) -> Option<Vector2<f64>> {
    let eye = camera.world_from_camera.translation.vector;
    let d = Vector2::new(p.x - eye.x, p.y - eye.y);
    let n = d.norm();
    (n > 1e-9).then(|| d / n)
}

/// How world-vertical lines look in the image: they all pass through the nadir's vanishing
/// point (the image of the direction straight down), or are parallel when the camera looks
/// horizontally.
#[derive(Debug, Clone, Copy)]
enum Verticals {
    /// Lines through this point (pixels); "down" is towards it.
    Through([f64; 2]),
    /// Parallel lines along this unit direction (pointing down).
    Parallel([f64; 2]),
}

impl Verticals {
    fn of(camera: &Camera) -> Option<Verticals> {
        let k = &camera.intrinsics;
        let d = camera.world_from_camera.rotation.inverse() * Vector3::new(0.0, 0.0, -1.0);
        if d.z > 1e-6 {
            Some(Verticals::Through([
                k.fx * d.x / d.z + k.cx,
                k.fy * d.y / d.z + k.cy,
            ]))
        } else if d.z > -1e-6 {
            let v = Vector2::new(k.fx * d.x, k.fy * d.y);
            let n = v.norm();
            (n > 1e-12).then(|| Verticals::Parallel([v.x / n, v.y / n]))
        } else {
            None // looking up: the table is not below the objects in the image
        }
    }

    /// (position across the verticals, height along them: larger = higher) of a pixel point,
    /// relative to a reference direction so angles do not wrap.
    fn coords(&self, p: [f64; 2], reference: [f64; 2]) -> (f64, f64) {
        match *self {
            Verticals::Through(v) => {
                let (ax, ay) = (p[0] - v[0], p[1] - v[1]);
                let (rx, ry) = (reference[0] - v[0], reference[1] - v[1]);
                let rn = (rx * rx + ry * ry).sqrt().max(1e-9);
                let (rx, ry) = (rx / rn, ry / rn);
                let along = ax * rx + ay * ry;
                let across = ax * ry - ay * rx;
                // angle scaled to pixels at the reference distance: ≈ pixels across
                (across.atan2(along) * rn, (ax * ax + ay * ay).sqrt())
            }
            Verticals::Parallel(d) => (p[0] * d[1] - p[1] * d[0], -(p[0] * d[0] + p[1] * d[1])),
        }
    }

    /// Unit image direction pointing down the vertical through `p`.
    fn down_at(&self, p: [f64; 2]) -> [f64; 2] {
        match *self {
            Verticals::Through(v) => {
                let (ax, ay) = (v[0] - p[0], v[1] - p[1]);
                let n = (ax * ax + ay * ay).sqrt().max(1e-9);
                [ax / n, ay / n]
            }
            Verticals::Parallel(d) => d,
        }
    }
}

/// Metric size from the table plane (see the module doc). Each world-vertical line through
/// the object is an image line through the nadir's vanishing point; along each, the lowest
/// mask pixel is where the object meets the table and the highest is its top.
fn metric_from_table(m: &Mask, camera: &Camera) -> Option<Metric> {
    if m.area() < 12 {
        return None;
    }
    let vert = Verticals::of(camera)?;
    let (mut sx, mut sy) = (0.0, 0.0);
    for (x, y) in m.pixels() {
        sx += x as f64 + 0.5;
        sy += y as f64 + 0.5;
    }
    let n = m.area() as f64;
    let centroid = [sx / n, sy / n];
    // Bin the mask's pixels by their vertical line (1 px wide bins), keeping per bin the
    // lowest and the highest pixel.
    let coords: Vec<((f64, f64), [f64; 2])> = m
        .pixels()
        .map(|(x, y)| {
            let p = [x as f64 + 0.5, y as f64 + 0.5];
            (vert.coords(p, centroid), p)
        })
        .collect();
    let lo = coords.iter().map(|c| c.0 .0).fold(f64::INFINITY, f64::min);
    let hi = coords
        .iter()
        .map(|c| c.0 .0)
        .fold(f64::NEG_INFINITY, f64::max);
    let bins = ((hi - lo).floor() as usize + 1).min(4096);
    if bins < 2 {
        return None;
    }
    let mut lowest: Vec<Option<(f64, [f64; 2])>> = vec![None; bins];
    let mut highest: Vec<Option<(f64, [f64; 2])>> = vec![None; bins];
    for ((a, up), p) in &coords {
        let b = ((a - lo).floor() as usize).min(bins - 1);
        if lowest[b].is_none_or(|(u, _)| *up < u) {
            lowest[b] = Some((*up, *p));
        }
        if highest[b].is_none_or(|(u, _)| *up > u) {
            highest[b] = Some((*up, *p));
        }
    }
    // Table contacts: the lower edge of each bin's lowest pixel, on z = 0.
    let mut contacts: Vec<Point3<f64>> = Vec::with_capacity(bins);
    for (_, p) in lowest.iter().flatten() {
        let d = vert.down_at(*p);
        contacts.push(camera.unproject_to_plane(p[0] + 0.5 * d[0], p[1] + 0.5 * d[1], 0.0)?);
    }
    let (left, right) = (*contacts.first()?, *contacts.last()?);
    let mid0 = Point3::from((left.coords + right.coords) / 2.0);
    let dir = view_dir(camera, &mid0)?;
    let across = Vector2::new(-dir.y, dir.x);
    // The extreme bins are half a pixel inside the silhouette: add one pixel's width.
    let eye = Point3::from(camera.world_from_camera.translation.vector);
    let px_m = (mid0 - eye).norm() / camera.intrinsics.fx;
    let width = ((right - left).xy().dot(&across)).abs() + px_m;
    // The nearest contact is the footprint's robot-facing side. A single view does not show
    // how deep the footprint is: take it as deep as it is wide (a round or square footprint).
    let nearest = contacts.iter().min_by(|a, b| {
        (*a - mid0)
            .xy()
            .dot(&dir)
            .total_cmp(&(*b - mid0).xy().dot(&dir))
    })?;
    let n_along = (nearest - mid0).xy().dot(&dir);
    let depth = width;
    let mid = Point3::new(
        mid0.x + dir.x * (n_along + depth / 2.0),
        mid0.y + dir.y * (n_along + depth / 2.0),
        0.0,
    );
    // Height: the top of the vertical through the footprint's far side.
    let far = Point3::new(
        mid.x + dir.x * depth / 2.0,
        mid.y + dir.y * depth / 2.0,
        0.0,
    );
    let far_px = camera.project(&far)?;
    let (fa, _) = vert.coords(far_px, centroid);
    let fb = ((fa - lo).floor().max(0.0) as usize).min(bins - 1);
    // The bin of the far side, or the nearest non-empty one.
    let top = (0..bins)
        .filter_map(|k| highest[k].map(|h| (k.abs_diff(fb), h)))
        .min_by_key(|(dist, _)| *dist)
        .map(|(_, h)| h.1)?;
    let up = vert.down_at(top);
    let (o, d) = camera.ray_through(top[0] - 0.5 * up[0], top[1] - 0.5 * up[1]);
    let denom = d.xy().dot(&dir);
    if denom.abs() < 1e-9 {
        return None;
    }
    let t = (far.coords.xy() - o.coords.xy()).dot(&dir) / denom;
    let far_height = (o + d * t).z.max(0.0);
    // The silhouette's ends: on a prism they are vertical edges from the table to the top.
    let filled: Vec<usize> = (0..bins).filter(|&k| lowest[k].is_some()).collect();
    let edge = |ks: &[usize]| -> f64 {
        ks.iter()
            .filter_map(|&k| {
                let (_, b) = lowest[k]?;
                let (_, t) = highest[k]?;
                let db = vert.down_at(b);
                let g = camera.unproject_to_plane(b[0] + 0.5 * db[0], b[1] + 0.5 * db[1], 0.0)?;
                let dt = vert.down_at(t);
                let (o, d) = camera.ray_through(t[0] - 0.5 * dt[0], t[1] - 0.5 * dt[1]);
                // closest approach of the ray to the vertical line through g
                let dh = d.xy();
                let denom = dh.norm_squared();
                if denom < 1e-12 {
                    return None;
                }
                let s = (g.coords.xy() - o.coords.xy()).dot(&dh) / denom;
                Some((o + d * s).z.max(0.0))
            })
            .fold(0.0, f64::max)
    };
    let e = 2.min(filled.len());
    let edges = [edge(&filled[..e]), edge(&filled[filled.len() - e..])];
    let height = edges[0].max(edges[1]).max(far_height);
    Some(Metric {
        width,
        depth,
        height,
        center: mid,
        edge_heights: Some(edges),
        far_height: Some(far_height),
        footprint_sides: None,
        axis: None,
        body_center: None,
        points: Vec::new(),
    })
}

/// Metric size from back-projected depth (camera z, metres, row-major, full image).
fn metric_from_depth(m: &Mask, camera: &Camera, depth: &[f32]) -> Option<Metric> {
    let w = camera.intrinsics.width as usize;
    let eye = Point3::from(camera.world_from_camera.translation.vector);
    let forward = camera.world_from_camera.rotation * Vector3::z();
    let mut pts: Vec<Point3<f64>> = Vec::with_capacity(m.area());
    for (x, y) in m.pixels() {
        let z = *depth.get(y as usize * w + x as usize)? as f64;
        if !z.is_finite() || z <= 0.0 {
            continue;
        }
        let (_, d) = camera.ray_through(x as f64 + 0.5, y as f64 + 0.5);
        let t = z / d.dot(&forward);
        pts.push(eye + d * t);
    }
    if pts.len() < 12 {
        return None;
    }
    let mut zs: Vec<f64> = pts.iter().map(|p| p.z).collect();
    let k = ((zs.len() as f64) * 0.98) as usize;
    let k = k.min(zs.len() - 1);
    let (_, top, _) = zs.select_nth_unstable_by(k, f64::total_cmp);
    let height = top.max(0.0);
    let (mut lo_x, mut hi_x, mut lo_y, mut hi_y) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for p in &pts {
        lo_x = lo_x.min(p.x);
        hi_x = hi_x.max(p.x);
        lo_y = lo_y.min(p.y);
        hi_y = hi_y.max(p.y);
    }
    let center = Point3::new((lo_x + hi_x) / 2.0, (lo_y + hi_y) / 2.0, 0.0);
    let dir = view_dir(camera, &center)?;
    let across = Vector2::new(-dir.y, dir.x);
    let (mut a_lo, mut a_hi, mut d_lo, mut d_hi) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for p in &pts {
        let v = (p - center).xy();
        a_lo = a_lo.min(v.dot(&across));
        a_hi = a_hi.max(v.dot(&across));
        d_lo = d_lo.min(v.dot(&dir));
        d_hi = d_hi.max(v.dot(&dir));
    }
    Some(Metric {
        width: a_hi - a_lo,
        depth: d_hi - d_lo,
        height,
        center,
        edge_heights: None,
        far_height: None,
        footprint_sides: Some(footprint_sides(&pts)),
        axis: Some(footprint_axis(&pts)),
        body_center: body_center(&pts, height),
        points: pts.iter().map(|p| [p.x, p.y, p.z]).collect(),
    })
}

/// What the approach corridor of one instance leaves free ([`clearance`]).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Corridor {
    /// The best direction's gap to its nearest obstacle; `None` when some direction is clear.
    gap: Option<f64>,
    /// The object that limits that gap.
    blocker: Option<usize>,
    /// The first clear direction's turn from radial (the widest's when none is clear).
    turn_deg: Option<f64>,
}

/// Free gap on the robot-facing side of instance `i`, the object that limits it and the turn
/// that finds a free way in.
///
/// A side grasp comes in horizontally from the robot at the target's mid-height; like the
/// scripted expert it may turn the approach up to ±30° from radial. For each approach
/// direction (0°, +10°, −10°, +20°, −20°, +30°, −30°: the expert's order) the corridor is the
/// strip as wide as the gripper leading to the target; an object inside it is an obstacle when
/// it reaches up to the gripper (taller than the target's mid-height minus half the gripper's
/// height). The clearance is the best direction's gap to its nearest obstacle, `None` when
/// some direction has no obstacle within the corridor's length; the turn is the first such
/// direction's (the best one's when every direction is blocked).
fn clearance(i: usize, all: &[Cues], params: &ShapeParams) -> Corridor {
    const YAWS_DEG: [f64; 7] = [0.0, 10.0, -10.0, 20.0, -20.0, 30.0, -30.0];
    let unknown = Corridor {
        gap: None,
        blocker: None,
        turn_deg: None,
    };
    let t = &all[i];
    let (Some(ct), Some(ft), Some(ht)) = (t.center_world, t.footprint_m, t.height_m) else {
        return unknown;
    };
    let base = Vector2::from(params.robot_base_xy);
    let ct = Vector2::new(ct[0], ct[1]);
    let to_robot = base - ct;
    let dist = to_robot.norm();
    if dist < 1e-6 {
        return unknown;
    }
    let radial = to_robot / dist;
    let rt = ft / 2.0;
    let reach_height = ht / 2.0 - params.gripper_half_height_m;
    let mut best: Option<(f64, usize, f64)> = None;
    for yaw in YAWS_DEG {
        let (s, c) = yaw.to_radians().sin_cos();
        let a = Vector2::new(c * radial.x - s * radial.y, s * radial.x + c * radial.y);
        let mut nearest: Option<(f64, usize)> = None;
        for (j, o) in all.iter().enumerate() {
            if j == i {
                continue;
            }
            let (Some(co), Some(fo), Some(ho)) = (o.center_world, o.footprint_m, o.height_m) else {
                continue;
            };
            if ho < reach_height {
                continue; // the gripper passes over it
            }
            let ro = fo / 2.0;
            let v = Vector2::new(co[0], co[1]) - ct;
            let along = v.dot(&a);
            let lateral = (v.x * a.y - v.y * a.x).abs();
            let gap = along - rt - ro;
            if along <= 0.0
                || gap > params.corridor_length_m
                || lateral > params.corridor_half_width_m + ro
            {
                continue;
            }
            if nearest.is_none_or(|(g, _)| gap < g) {
                nearest = Some((gap.max(0.0), j));
            }
        }
        match nearest {
            // A clear way in.
            None => {
                return Corridor {
                    turn_deg: Some(yaw),
                    ..unknown
                }
            }
            Some((g, j)) => {
                if best.is_none_or(|(bg, _, _)| g > bg) {
                    best = Some((g, j, yaw));
                }
            }
        }
    }
    match best {
        Some((g, j, yaw)) => Corridor {
            gap: Some(g),
            blocker: Some(j),
            turn_deg: Some(yaw),
        },
        None => unknown,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Only the near half of a can's side is seen: the box of those points is half a radius
    /// short of the axis, the circle through them is not; the long axis of a lying can's top
    /// is along it.
    #[test]
    fn body_centre_and_axis_from_visible_points() {
        let (cx, cy, r) = (0.41, -0.12, 0.033);
        let mut pts = vec![];
        for i in 0..60 {
            // The half facing a camera behind the robot (towards −x).
            let a = std::f64::consts::FRAC_PI_2 + std::f64::consts::PI * i as f64 / 59.0;
            for z in [0.02, 0.04, 0.06] {
                pts.push(Point3::new(cx + r * a.cos(), cy + r * a.sin(), z));
            }
        }
        let [bx, by] = body_center(&pts, 0.1).unwrap();
        assert!(
            (bx - cx).abs() < 1e-6 && (by - cy).abs() < 1e-6,
            "{bx} {by}"
        );
        // Too few points in the band, or a straight wall: no centre.
        assert!(body_center(&pts[..6], 0.1).is_none());
        let wall: Vec<Point3<f64>> = (0..40)
            .map(|i| Point3::new(0.3, -0.1 + 0.005 * i as f64, 0.04))
            .collect();
        assert!(body_center(&wall, 0.1).is_none());
        // A square prism's corner is not a circle.
        let corner: Vec<Point3<f64>> = (0..40)
            .flat_map(|i| {
                let d = 0.0015 * i as f64;
                [Point3::new(0.3 + d, 0.0, 0.04), Point3::new(0.3, d, 0.04)]
            })
            .collect();
        assert!(body_center(&corner, 0.1).is_none());
        // Points along a line at 30° to x: a doubled angle of 60°, elongation 1.
        let t = 30f64.to_radians();
        let line: Vec<Point3<f64>> = (0..40)
            .map(|i| {
                let d = -0.05 + 0.0025 * i as f64;
                Point3::new(0.4 + d * t.cos(), d * t.sin(), 0.01)
            })
            .collect();
        let [a1, a2] = footprint_axis(&line);
        assert!((a1 - (2.0 * t).cos()).abs() < 1e-9 && (a2 - (2.0 * t).sin()).abs() < 1e-9);
    }

    #[test]
    fn a_disc_mask_is_circular_and_solid() {
        let cam = Camera::head(640, 480);
        let m = Mask::from_fn([640, 480], [0, 0, 640, 480], |x, y| {
            let (dx, dy) = (x as f64 - 320.0, y as f64 - 240.0);
            dx * dx + dy * dy < 900.0
        });
        let img = RgbImage::from_pixel(640, 480, image::Rgb([200, 200, 200]));
        let c = cues_for_all(&img, &[&m], &cam, None, None, &ShapeParams::default());
        let c = &c[0];
        assert!(c.circularity > 0.85, "{}", c.circularity);
        assert!(c.aspect_ratio < 1.1);
        assert!(
            c.solidity > 0.95 && c.extent > 0.76 && c.extent < 0.82,
            "{} {}",
            c.solidity,
            c.extent
        );
        assert_eq!(c.clearance_m, None);
        assert!(c.shading_variation < 1e-6, "{}", c.shading_variation);
    }

    /// The approach turns to the first direction, in the expert's order, whose corridor is
    /// free: a can 10 cm in front of the target and 7 cm to its right blocks 0°, ±10° and
    /// +20°, not −20°.
    #[test]
    fn the_approach_turns_to_the_first_free_corridor() {
        let cam = Camera::head(640, 480);
        let m = Mask::from_fn([640, 480], [0, 0, 640, 480], |x, y| {
            (x as f64 - 320.0).hypot(y as f64 - 240.0) < 30.0
        });
        let img = RgbImage::from_pixel(640, 480, image::Rgb([200, 200, 200]));
        let params = ShapeParams::default();
        let can = |x: f64, y: f64| Cues {
            center_world: Some([x, y, 0.0]),
            footprint_m: Some(0.066),
            height_m: Some(0.12),
            ..cues_for_all(&img, &[&m], &cam, None, None, &params)[0].clone()
        };
        let alone = [can(0.4, 0.0)];
        let c = clearance(0, &alone, &params);
        assert_eq!((c.gap, c.turn_deg), (None, Some(0.0)));
        let beside = [can(0.4, 0.0), can(0.3, -0.07)];
        let c = clearance(0, &beside, &params);
        assert_eq!((c.gap, c.blocker, c.turn_deg), (None, None, Some(-20.0)));
        // Boxed in: the widest direction's gap and turn.
        let boxed = [
            can(0.4, 0.0),
            can(0.33, 0.0),
            can(0.35, -0.09),
            can(0.35, 0.09),
        ];
        let c = clearance(0, &boxed, &params);
        assert!(c.gap.is_some() && c.blocker.is_some(), "{c:?}");
        assert!(c.turn_deg.is_some_and(|t| t.abs() <= 30.0));
        // No metric footprint: nothing known.
        let unknown = [Cues {
            center_world: None,
            ..can(0.4, 0.0)
        }];
        assert_eq!(clearance(0, &unknown, &params).turn_deg, None);
    }
}
