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
use k::nalgebra::{Point3, Vector2, Vector3};
use serde::Serialize;

/// How an object stands on the table.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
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
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize)]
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
    /// The robot base on the table, world frame (the corridor's start), metres.
    pub robot_base_xy: [f64; 2],
    /// Half width of the approach corridor (half the open gripper plus the fingers), metres.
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
            robot_base_xy: [0.0, 0.0],
            corridor_half_width_m: 0.06,
            corridor_length_m: 0.12,
            gripper_half_height_m: 0.025,
        }
    }
}

/// The cues of one instance.
#[derive(Debug, Clone, PartialEq, Serialize)]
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
    /// Larger of width and depth, metres.
    pub footprint_m: Option<f64>,
    /// Footprint centre on the table, world frame.
    pub center_world: Option<[f64; 3]>,
    /// Horizontal distance of the footprint centre from the robot base, metres.
    pub distance_m: Option<f64>,
    pub posture: Posture,
    /// Free distance on the robot-facing side to the nearest object in the approach corridor
    /// (the best of the approach directions a side grasp may take), metres; `None` when a
    /// direction is clear.
    pub clearance_m: Option<f64>,
    /// Index of that nearest object among the instances.
    pub blocker: Option<usize>,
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
}

/// Cues for every instance (clearance needs them all). `occluders` marks pixels that hide
/// what is behind them (the arm, other objects): `occluded` is measured against it.
pub fn cues_for_all(
    masks: &[&Mask],
    camera: &Camera,
    depth: Option<&[f32]>,
    robot: Option<&Mask>,
    params: &ShapeParams,
) -> Vec<Cues> {
    let mut out: Vec<Cues> = masks
        .iter()
        .enumerate()
        .map(|(i, m)| {
            let others = |x: i64, y: i64| {
                robot.is_some_and(|r| r.contains_i(x, y))
                    || masks
                        .iter()
                        .enumerate()
                        .any(|(j, o)| j != i && o.contains_i(x, y))
            };
            single_cues(m, camera, depth, &others, params)
        })
        .collect();
    for i in 0..out.len() {
        let (c, b) = clearance(i, &out, params);
        out[i].clearance_m = c;
        out[i].blocker = b;
    }
    out
}

/// Cues of one mask; `clearance_m` is left empty (see [`cues_for_all`]).
fn single_cues(
    m: &Mask,
    camera: &Camera,
    depth: Option<&[f32]>,
    occluder: &dyn Fn(i64, i64) -> bool,
    params: &ShapeParams,
) -> Cues {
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
    let posture = match &metric {
        None => Posture::Unknown,
        Some(mm) if mm.height < params.flat_height_m => Posture::Flat,
        Some(mm) if mm.height < params.lying_ratio * mm.width.max(mm.depth) => Posture::Lying,
        Some(_) => Posture::Upright,
    };
    let base = Vector2::from(params.robot_base_xy);
    Cues {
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
        footprint_m: metric.as_ref().map(|mm| mm.width.max(mm.depth)),
        center_world: metric
            .as_ref()
            .map(|mm| [mm.center.x, mm.center.y, mm.center.z]),
        distance_m: metric
            .as_ref()
            .map(|mm| (mm.center.coords.xy() - base).norm()),
        posture,
        clearance_m: None,
        blocker: None,
        occluded,
        metric_source,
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

fn highest_in_column(m: &Mask, x: u32) -> Option<u32> {
    let [_, y1, _, y2] = m.window();
    (y1..y2).find(|&y| m.contains(x, y))
}

/// Horizontal unit vector along the line of sight from the camera to `p`.
fn view_dir(camera: &Camera, p: &Point3<f64>) -> Option<Vector2<f64>> {
    let eye = camera.world_from_camera.translation.vector;
    let d = Vector2::new(p.x - eye.x, p.y - eye.y);
    let n = d.norm();
    (n > 1e-9).then(|| d / n)
}

/// Metric size from the table plane (see the module doc).
fn metric_from_table(m: &Mask, camera: &Camera) -> Option<Metric> {
    let [x1, _, x2, _] = m.window();
    if x2 <= x1 + 1 || m.area() < 12 {
        return None;
    }
    // Table contacts: the bottom edge of the lowest pixel of each column.
    let mut contacts: Vec<Point3<f64>> = Vec::with_capacity((x2 - x1) as usize);
    for x in x1..x2 {
        let Some(y) = lowest_in_column(m, x) else {
            continue;
        };
        let u = if x == x1 {
            x as f64
        } else if x + 1 == x2 {
            x as f64 + 1.0
        } else {
            x as f64 + 0.5
        };
        contacts.push(camera.unproject_to_plane(u, y as f64 + 1.0, 0.0)?);
    }
    let (left, right) = (*contacts.first()?, *contacts.last()?);
    let mid = Point3::from((left.coords + right.coords) / 2.0);
    let dir = view_dir(camera, &mid)?;
    let across = Vector2::new(-dir.y, dir.x);
    let width = ((right - left).xy().dot(&across)).abs();
    let nearest = contacts
        .iter()
        .map(|p| (p - mid).xy().dot(&dir))
        .fold(f64::INFINITY, f64::min);
    let depth = (-2.0 * nearest).max(0.0);
    // Far side of the footprint and the topmost pixel.
    let far = mid.coords.xy() + dir * (depth / 2.0);
    let mut top: Option<(u32, u32)> = None;
    for x in x1..x2 {
        if let Some(y) = highest_in_column(m, x) {
            if top.is_none_or(|(_, ty)| y < ty) {
                top = Some((x, y));
            }
        }
    }
    let (tx, ty) = top?;
    // Centre of the topmost run of pixels.
    let mut tx2 = tx;
    while tx2 + 1 < x2 && m.contains(tx2 + 1, ty) {
        tx2 += 1;
    }
    let (o, d) = camera.ray_through((tx + tx2 + 1) as f64 / 2.0, ty as f64);
    let denom = d.xy().dot(&dir);
    if denom.abs() < 1e-9 {
        return None;
    }
    let t = (far - o.coords.xy()).dot(&dir) / denom;
    let height = (o + d * t).z.max(0.0);
    Some(Metric {
        width,
        depth,
        height,
        center: mid,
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
    })
}

/// Free gap on the robot-facing side of instance `i` and the object that limits it.
///
/// A side grasp comes in horizontally from the robot at the target's mid-height; like the
/// scripted expert it may turn the approach up to ±30° from radial. For each approach
/// direction (0°, ±10°, ±20°, ±30°) the corridor is the strip as wide as the gripper leading
/// to the target; an object inside it is an obstacle when it reaches up to the gripper
/// (taller than the target's mid-height minus half the gripper's height). The clearance is the
/// best direction's gap to its nearest obstacle; `None` when some direction has no obstacle
/// within the corridor's length.
fn clearance(i: usize, all: &[Cues], params: &ShapeParams) -> (Option<f64>, Option<usize>) {
    const YAWS_DEG: [f64; 7] = [0.0, 10.0, -10.0, 20.0, -20.0, 30.0, -30.0];
    let t = &all[i];
    let (Some(ct), Some(ft), Some(ht)) = (t.center_world, t.footprint_m, t.height_m) else {
        return (None, None);
    };
    let base = Vector2::from(params.robot_base_xy);
    let ct = Vector2::new(ct[0], ct[1]);
    let to_robot = base - ct;
    let dist = to_robot.norm();
    if dist < 1e-6 {
        return (None, None);
    }
    let radial = to_robot / dist;
    let rt = ft / 2.0;
    let reach_height = ht / 2.0 - params.gripper_half_height_m;
    let mut best: Option<(f64, usize)> = None;
    for yaw in YAWS_DEG {
        let (s, c) = yaw.to_radians().sin_cos();
        let a = Vector2::new(c * radial.x - s * radial.y, s * radial.x + c * radial.y);
        let mut nearest: Option<(f64, usize)> = None;
        for (j, o) in all.iter().enumerate() {
            if j == i {
                continue;
            }
            let (Some(co), Some(fo), Some(ho)) = (o.center_world, o.footprint_m, o.height_m)
            else {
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
            None => return (None, None), // a clear way in
            Some((g, j)) => {
                if best.is_none_or(|(bg, _)| g > bg) {
                    best = Some((g, j));
                }
            }
        }
    }
    match best {
        Some((g, j)) => (Some(g), Some(j)),
        None => (None, None),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_disc_mask_is_circular_and_solid() {
        let cam = Camera::head(640, 480);
        let m = Mask::from_fn([640, 480], [0, 0, 640, 480], |x, y| {
            let (dx, dy) = (x as f64 - 320.0, y as f64 - 240.0);
            dx * dx + dy * dy < 900.0
        });
        let c = cues_for_all(&[&m], &cam, None, None, &ShapeParams::default());
        let c = &c[0];
        assert!(c.circularity > 0.85, "{}", c.circularity);
        assert!(c.aspect_ratio < 1.1);
        assert!(c.solidity > 0.95 && c.extent > 0.75 && c.extent < 0.8);
        assert_eq!(c.clearance_m, None);
    }
}
