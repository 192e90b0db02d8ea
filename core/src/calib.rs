//! The head camera's mounting error, measured from the table's edges in each image, and the
//! warp that shows the image as the calibrated camera would have taken it.
//!
//! A camera on a robot's head is never exactly where its calibration says: the simulated world
//! moves it by up to 0.6° about each axis and 5 mm sideways in every scene (`Jitter::camera_shake`),
//! which is 10–15 px at the table and 1–2 cm at the grasp point. Nothing that reads only the
//! target's pixels can undo that (the `label_ceiling` example: 3–10 of 20 side grasps lift from
//! the true pixel through a shaken camera, 15–20 from the true position). The table's top edges
//! are fixed in the world, so their image gives the error back:
//!
//! 1. [`measure_edges`] samples each visible table edge through the nominal camera and searches
//!    along its image normal for the wood-to-floor transition;
//! 2. [`estimate`] fits the camera-frame correction (three small rotations and two
//!    translations across the optical axis, the shake's degrees of freedom) by Gauss–Newton on
//!    the distances of those points to the edges projected by the corrected camera, dropping
//!    outliers (an object or the arm in front of an edge) once;
//! 3. [`warp_to_nominal`] resamples the image (and depth, from the same pixels) through the homography the plane
//!    `z = WARP_PLANE_Z` induces between the corrected and the nominal camera.
//!
//! The pipeline and the training data both go through [`stabilize`], so the networks and GSS
//! see every scene as the nominal camera would.
//!
//! ```
//! use rgmp::calib::{stabilize, TableEdges};
//! use rgmp::robot::Robot;
//! use rgmp::scene::{Camera, RenderOptions, Scene, SceneConfig};
//! let robot = Robot::default_arm().unwrap();
//! let scene = Scene::generate(&SceneConfig::new(5, &["fanta"]), &robot).unwrap();
//! let frame = scene.render(&robot, &RenderOptions::default());
//! let nominal = Camera::head(640, 480);
//! let s = stabilize(&frame.rgb, None, &nominal, &TableEdges::SIMULATED).unwrap();
//! assert!(s.stabilization.rms_px < 1.5);
//! ```

use crate::scene::Camera;
use image::{Rgb, RgbImage};
use k::nalgebra::{
    Isometry3, Matrix3, Point3, SMatrix, SVector, Translation3, UnitQuaternion, Vector3,
};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

/// The table top's rectangle in the world frame (metres), whose edges are the landmarks.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TableEdges {
    pub x: [f64; 2],
    pub y: [f64; 2],
    pub z: f64,
}

impl TableEdges {
    /// The simulated world's table ([`crate::scene::Table::SIMULATED`]).
    pub const SIMULATED: TableEdges = TableEdges {
        x: crate::scene::Table::SIMULATED.x,
        y: crate::scene::Table::SIMULATED.y,
        z: 0.0,
    };

    /// The far edge and the two side edges: end points and the outward direction.
    fn edges(&self) -> [(Point3<f64>, Point3<f64>, Vector3<f64>); 3] {
        let [x0, x1] = self.x;
        let [y0, y1] = self.y;
        let z = self.z;
        [
            (Point3::new(x1, y0, z), Point3::new(x1, y1, z), Vector3::x()),
            (Point3::new(x0, y1, z), Point3::new(x1, y1, z), Vector3::y()),
            (
                Point3::new(x0, y0, z),
                Point3::new(x1, y0, z),
                -Vector3::y(),
            ),
        ]
    }
}

/// Height of the plane whose homography the warp uses (about the middle of the grasp points).
pub const WARP_PLANE_Z: f64 = 0.05;

/// How far along an edge's normal the transition is searched for, pixels (at 640×480; scaled
/// with the image width).
const SEARCH_PX: f64 = 30.0;

/// The fit's prior on the mounting error: its rotations (rad) and translations (m), and the
/// noise of a measured edge point (px).
const PRIOR_ROTATION_RAD: f64 = 0.0105;
const PRIOR_TRANSLATION_M: f64 = 0.0025;
const EDGE_NOISE_PX: f64 = 0.3;

/// Samples per edge.
const SAMPLES: usize = 48;

/// Why the mounting error could not be measured.
#[derive(Debug, Clone, thiserror::Error)]
pub enum CalibError {
    #[error("the image is {image:?} but the camera's calibration is for {camera:?}")]
    Size { image: [u32; 2], camera: [u32; 2] },
    #[error(
        "the table's edges were found at {found} points (needs {needed} on at least two edges): \
         is the table in view?"
    )]
    TooFewEdgePoints { found: usize, needed: usize },
}

/// One measured edge point: which edge, and where the transition is in the image.
#[derive(Debug, Clone, Copy)]
struct EdgePoint {
    edge: usize,
    pixel: [f64; 2],
}

/// The measured correction: the camera is `nominal.perturbed(&delta)`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Stabilization {
    /// Rotation of the correction about the camera's x, y, z axes, degrees.
    pub rotation_deg: [f64; 3],
    /// Translation of the correction along the camera's x and y axes, millimetres.
    pub translation_mm: [f64; 2],
    /// Edge points the fit used.
    pub points: usize,
    /// Their RMS distance to the corrected edges, pixels.
    pub rms_px: f64,
}

impl Stabilization {
    /// A box `[x1, y1, x2, y2]` of the corrected view as a box of the image as taken: the
    /// bounding box of its corners there (exact on the plane [`WARP_PLANE_Z`]), to compare a
    /// box found in the corrected view with one in the original. `None` when the corners do
    /// not map (a degenerate correction).
    pub fn raw_box(&self, nominal: &Camera, b: &[f64; 4]) -> Option<[f64; 4]> {
        let h = plane_homography(nominal, &nominal.perturbed(&self.delta()), WARP_PLANE_Z)?;
        let mut out = [f64::MAX, f64::MAX, f64::MIN, f64::MIN];
        for [u, v] in [[b[0], b[1]], [b[2], b[1]], [b[2], b[3]], [b[0], b[3]]] {
            let z = h[(2, 0)] * u + h[(2, 1)] * v + h[(2, 2)];
            let x = (h[(0, 0)] * u + h[(0, 1)] * v + h[(0, 2)]) / z;
            let y = (h[(1, 0)] * u + h[(1, 1)] * v + h[(1, 2)]) / z;
            if !(x.is_finite() && y.is_finite()) {
                return None;
            }
            out = [out[0].min(x), out[1].min(y), out[2].max(x), out[3].max(y)];
        }
        Some(out)
    }

    /// The camera-frame correction as an isometry.
    pub fn delta(&self) -> Isometry3<f64> {
        delta_of(&SVector::<f64, 5>::new(
            self.rotation_deg[0].to_radians(),
            self.rotation_deg[1].to_radians(),
            self.rotation_deg[2].to_radians(),
            self.translation_mm[0] * 1e-3,
            self.translation_mm[1] * 1e-3,
        ))
    }
}

/// An image (and depth) as the nominal camera would have taken it, and the correction used.
#[derive(Debug, Clone)]
pub struct Stabilized {
    pub rgb: RgbImage,
    pub depth: Option<Vec<f32>>,
    pub stabilization: Stabilization,
}

fn delta_of(p: &SVector<f64, 5>) -> Isometry3<f64> {
    Isometry3::from_parts(
        Translation3::new(p[3], p[4], 0.0),
        UnitQuaternion::from_euler_angles(p[0], p[1], p[2]),
    )
}

/// How much a pixel looks like the table's wood: its red-minus-blue chroma (the floor and the
/// arm are grey, the wood is orange-brown at any brightness).
fn woodness(img: &RgbImage, x: f64, y: f64) -> f64 {
    let (w, h) = img.dimensions();
    let xi = (x.floor() as i64).clamp(0, w as i64 - 1) as u32;
    let yi = (y.floor() as i64).clamp(0, h as i64 - 1) as u32;
    let Rgb([r, g, b]) = *img.get_pixel(xi, yi);
    let (r, g, b) = (r as f64, g as f64, b as f64);
    (r - b) / (r + g + b + 1.0)
}

/// Finds the wood-to-floor transition near each sample of each visible edge.
fn measure_edges(img: &RgbImage, nominal: &Camera, table: &TableEdges) -> Vec<EdgePoint> {
    let (w, h) = img.dimensions();
    let scale = w as f64 / 640.0;
    let search = SEARCH_PX * scale;
    // Samples near the border are kept: outside the image the search reads the border pixel,
    // and the table's far edge is near the top.
    let margin = 2.0;
    let mut out = Vec::new();
    for (e, (a, b, outward)) in table.edges().into_iter().enumerate() {
        for i in 0..SAMPLES {
            let t = (i as f64 + 0.5) / SAMPLES as f64;
            let p = a + (b - a) * t;
            let (Some(pp), Some(po)) =
                (nominal.project(&p), nominal.project(&(p + outward * 0.02)))
            else {
                continue;
            };
            if pp[0] < margin
                || pp[1] < margin
                || pp[0] > w as f64 - margin
                || pp[1] > h as f64 - margin
            {
                continue;
            }
            let n = Vector3::new(po[0] - pp[0], po[1] - pp[1], 0.0);
            if n.norm() < 1e-9 {
                continue;
            }
            let n = n.normalize();
            // The profile from inside the table (s < 0) to outside, half-pixel steps.
            let steps = (2.0 * search / 0.5) as usize + 1;
            let profile: Vec<f64> = (0..steps)
                .map(|k| {
                    let s = -search + 0.5 * k as f64;
                    woodness(img, pp[0] + n.x * s, pp[1] + n.y * s)
                })
                .collect();
            // The step (inside wood, outside not) that best splits the profile.
            let win = (6.0 * scale / 0.5).max(4.0) as usize;
            let mut best: Option<(f64, usize)> = None;
            for k in win..steps.saturating_sub(win) {
                let inside = profile[k - win..k].iter().sum::<f64>() / win as f64;
                let outside = profile[k..k + win].iter().sum::<f64>() / win as f64;
                let c = inside - outside;
                if best.is_none_or(|(bc, _)| c > bc) {
                    best = Some((c, k));
                }
            }
            let Some((contrast, k)) = best else { continue };
            if contrast < 0.12 {
                continue;
            }
            let s = -search + 0.5 * k as f64 - 0.25;
            out.push(EdgePoint {
                edge: e,
                pixel: [pp[0] + n.x * s, pp[1] + n.y * s],
            });
        }
    }
    out
}

/// Signed distances of the points to their edges as `camera` projects them.
fn residuals(camera: &Camera, table: &TableEdges, points: &[EdgePoint]) -> Vec<f64> {
    let lines: Vec<Option<([f64; 2], [f64; 2])>> = table
        .edges()
        .iter()
        .map(|(a, b, _)| {
            let (pa, pb) = (camera.project(a)?, camera.project(b)?);
            let d = [pb[0] - pa[0], pb[1] - pa[1]];
            let len = (d[0] * d[0] + d[1] * d[1]).sqrt().max(1e-9);
            Some((pa, [-d[1] / len, d[0] / len]))
        })
        .collect();
    points
        .iter()
        .map(|p| match lines[p.edge] {
            Some((a, n)) => (p.pixel[0] - a[0]) * n[0] + (p.pixel[1] - a[1]) * n[1],
            None => 1e3,
        })
        .collect()
}

/// Gauss–Newton on the five correction parameters.
fn fit(nominal: &Camera, table: &TableEdges, points: &[EdgePoint]) -> SVector<f64, 5> {
    // A prior toward no error: the edges are far and nearly one plane, so a sideways
    // translation and a pan explain them almost alike; the prior (a few mm, under a degree,
    // against edge points good to about 0.3 px) settles that direction.
    let prior = SMatrix::<f64, 5, 5>::from_diagonal(&SVector::<f64, 5>::from_fn(|k, _| {
        let sigma = if k < 3 {
            PRIOR_ROTATION_RAD
        } else {
            PRIOR_TRANSLATION_M
        };
        (EDGE_NOISE_PX / sigma).powi(2)
    }));
    let mut p = SVector::<f64, 5>::zeros();
    for _ in 0..8 {
        let r0 = residuals(&nominal.perturbed(&delta_of(&p)), table, points);
        let mut jtj = SMatrix::<f64, 5, 5>::zeros();
        let mut jtr = SVector::<f64, 5>::zeros();
        let cols: Vec<Vec<f64>> = (0..5)
            .map(|k| {
                let h = 1e-5;
                let mut q = p;
                q[k] += h;
                let r = residuals(&nominal.perturbed(&delta_of(&q)), table, points);
                r.iter().zip(&r0).map(|(a, b)| (a - b) / h).collect()
            })
            .collect();
        for i in 0..points.len() {
            let j = SVector::<f64, 5>::from_fn(|k, _| cols[k][i]);
            jtj += j * j.transpose();
            jtr += j * r0[i];
        }
        jtj += prior;
        jtr += prior * p;
        let Some(step) = jtj.lu().solve(&(-jtr)) else {
            break;
        };
        p += step;
        if step.norm() < 1e-9 {
            break;
        }
    }
    p
}

fn rms(r: &[f64]) -> f64 {
    (r.iter().map(|v| v * v).sum::<f64>() / r.len().max(1) as f64).sqrt()
}

/// Measures the camera's mounting error from the table's edges in `img` (taken by a camera
/// calibrated as `nominal`).
pub fn estimate(
    img: &RgbImage,
    nominal: &Camera,
    table: &TableEdges,
) -> Result<Stabilization, CalibError> {
    let (w, h) = img.dimensions();
    let k = &nominal.intrinsics;
    if (w, h) != (k.width, k.height) {
        return Err(CalibError::Size {
            image: [w, h],
            camera: [k.width, k.height],
        });
    }
    let needed = 12;
    let enough = |pts: &[EdgePoint]| {
        let edges = (0..3).filter(|e| pts.iter().any(|p| p.edge == *e)).count();
        pts.len() >= needed && edges >= 2
    };
    let mut points = measure_edges(img, nominal, table);
    if !enough(&points) {
        return Err(CalibError::TooFewEdgePoints {
            found: points.len(),
            needed,
        });
    }
    let mut p = fit(nominal, table, &points);
    // Once: drop the points an object or the arm hid, and fit again.
    let r = residuals(&nominal.perturbed(&delta_of(&p)), table, &points);
    let mut abs: Vec<f64> = r.iter().map(|v| v.abs()).collect();
    abs.sort_by(f64::total_cmp);
    let cut = (3.0 * abs[abs.len() / 2]).max(1.5 * w as f64 / 640.0);
    let kept: Vec<EdgePoint> = points
        .iter()
        .zip(&r)
        .filter(|(_, r)| r.abs() <= cut)
        .map(|(p, _)| *p)
        .collect();
    if enough(&kept) && kept.len() < points.len() {
        points = kept;
        p = fit(nominal, table, &points);
    }
    let r = residuals(&nominal.perturbed(&delta_of(&p)), table, &points);
    Ok(Stabilization {
        rotation_deg: [p[0].to_degrees(), p[1].to_degrees(), p[2].to_degrees()],
        translation_mm: [p[3] * 1e3, p[4] * 1e3],
        points: points.len(),
        rms_px: rms(&r),
    })
}

/// The homography taking nominal-camera pixels to `actual`-camera pixels of the points on the
/// plane `z = plane_z`.
fn plane_homography(nominal: &Camera, actual: &Camera, plane_z: f64) -> Option<Matrix3<f64>> {
    let k = &nominal.intrinsics;
    let (w, h) = (k.width as f64, k.height as f64);
    let src = [[0.0, 0.0], [w, 0.0], [w, h], [0.0, h]];
    let mut a = SMatrix::<f64, 8, 8>::zeros();
    let mut b = SVector::<f64, 8>::zeros();
    for (i, s) in src.iter().enumerate() {
        let world = nominal.unproject_to_plane(s[0], s[1], plane_z)?;
        let d = actual.project(&world)?;
        let (x, y, u, v) = (s[0], s[1], d[0], d[1]);
        a.set_row(
            2 * i,
            &SVector::<f64, 8>::from_column_slice(&[x, y, 1.0, 0.0, 0.0, 0.0, -u * x, -u * y])
                .transpose(),
        );
        a.set_row(
            2 * i + 1,
            &SVector::<f64, 8>::from_column_slice(&[0.0, 0.0, 0.0, x, y, 1.0, -v * x, -v * y])
                .transpose(),
        );
        b[2 * i] = u;
        b[2 * i + 1] = v;
    }
    let hv = a.lu().solve(&b)?;
    Some(Matrix3::new(
        hv[0], hv[1], hv[2], hv[3], hv[4], hv[5], hv[6], hv[7], 1.0,
    ))
}

/// `img` and `depth` (nearest sample) resampled to the nominal camera's view through the
/// homography of the plane [`WARP_PLANE_Z`], the camera being `nominal.perturbed(delta)`.
/// Pixels that fall outside the original repeat its border.
pub fn warp_to_nominal(
    img: &RgbImage,
    depth: Option<&[f32]>,
    nominal: &Camera,
    delta: &Isometry3<f64>,
) -> (RgbImage, Option<Vec<f32>>) {
    let (w, h) = img.dimensions();
    let actual = nominal.perturbed(delta);
    let Some(hm) = plane_homography(nominal, &actual, WARP_PLANE_Z) else {
        return (img.clone(), depth.map(<[f32]>::to_vec));
    };
    let src = img.as_raw();
    let (wu, hu) = (w as usize, h as usize);
    // Nearest sample, for the image as for depth: each output pixel keeps one source pixel's
    // colour *and* depth, as a camera's registered pair has them (a blended colour at an
    // object's outline beside a depth from the table behind it would be a point that does
    // not exist, and GSS's metric cues read the extremes of a mask's points). The source
    // pixel of each output pixel is found once, for both.
    let c: [f64; 9] = std::array::from_fn(|k| hm[(k / 3, k % 3)]);
    let (xmax, ymax) = (w as f64 - 1.0, h as f64 - 1.0);
    let mut source = vec![0u32; wu * hu];
    source.par_chunks_mut(wu).enumerate().for_each(|(y, row)| {
        let v = y as f64 + 0.5;
        // Numerators and denominator are affine in u: step them along the row.
        let (mut nx, mut ny, mut nz) = (
            c[0] * 0.5 + c[1] * v + c[2],
            c[3] * 0.5 + c[4] * v + c[5],
            c[6] * 0.5 + c[7] * v + c[8],
        );
        for s in row.iter_mut() {
            let inv = 1.0 / nz;
            // Rounded to the nearest pixel centre: + 0.5 − 0.5, then truncation (≥ 0).
            let sx = (nx * inv).clamp(0.0, xmax) as usize;
            let sy = (ny * inv).clamp(0.0, ymax) as usize;
            *s = (sy * wu + sx) as u32;
            nx += c[0];
            ny += c[3];
            nz += c[6];
        }
    });
    let mut out = vec![0u8; src.len()];
    out.par_chunks_mut(3 * wu)
        .zip(source.par_chunks(wu))
        .for_each(|(row, idx)| {
            for (px, &i) in row.chunks_exact_mut(3).zip(idx) {
                let i = i as usize * 3;
                px.copy_from_slice(&src[i..i + 3]);
            }
        });
    let dout = depth.map(|d| {
        source
            .par_iter()
            .map(|&i| d[i as usize])
            .collect::<Vec<f32>>()
    });
    let rgb = RgbImage::from_raw(w, h, out).expect("same size as the input");
    (rgb, dout)
}

/// Measures the mounting error and warps the image (and depth) to the nominal camera's view.
pub fn stabilize(
    img: &RgbImage,
    depth: Option<&[f32]>,
    nominal: &Camera,
    table: &TableEdges,
) -> Result<Stabilized, CalibError> {
    let stabilization = estimate(img, nominal, table)?;
    let (rgb, depth) = warp_to_nominal(img, depth, nominal, &stabilization.delta());
    Ok(Stabilized {
        rgb,
        depth,
        stabilization,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::robot::Robot;
    use crate::scene::{RenderOptions, Scene, SceneConfig};

    /// Over 40 scenes with random objects, the measured correction maps the table's corners
    /// and the workspace to within a pixel or two of where the true (shaken) camera sees them,
    /// where the nominal calibration is off by up to 10–15 px.
    #[test]
    fn the_mounting_error_is_measured_from_the_table_edges() {
        let robot = Robot::default_arm().unwrap();
        let nominal = Camera::head(640, 480);
        let probes = [
            Point3::new(0.35, 0.0, 0.05),
            Point3::new(0.5, 0.25, 0.05),
            Point3::new(0.5, -0.25, 0.05),
            Point3::new(0.65, 0.0, 0.1),
        ];
        let (mut before, mut after) = (0f64, 0f64);
        for seed in 0..40u64 {
            let names: &[&str] = match seed % 3 {
                0 => &["fanta", "coke"],
                1 => &["spray", "hand", "tissue"],
                _ => &["squashed_coke"],
            };
            let scene = Scene::generate(&SceneConfig::new(9_100 + seed, names), &robot).unwrap();
            let frame = scene.render(&robot, &RenderOptions::default());
            let s = estimate(&frame.rgb, &nominal, &TableEdges::SIMULATED).unwrap();
            let corrected = nominal.perturbed(&s.delta());
            for p in &probes {
                let t = scene.camera.project(p).unwrap();
                let n = nominal.project(p).unwrap();
                let c = corrected.project(p).unwrap();
                before = before.max(((t[0] - n[0]).powi(2) + (t[1] - n[1]).powi(2)).sqrt());
                after = after.max(((t[0] - c[0]).powi(2) + (t[1] - c[1]).powi(2)).sqrt());
            }
            assert!(s.rms_px < 1.5, "seed {seed}: {s:?}");
        }
        assert!(
            before > 6.0,
            "the scenes' cameras are shaken: {before:.1} px"
        );
        assert!(
            after < 2.0,
            "worst error after the correction {after:.2} px (before {before:.1})"
        );
    }

    #[test]
    fn a_view_without_the_table_is_an_error() {
        let nominal = Camera::head(640, 480);
        let grey = RgbImage::from_pixel(640, 480, Rgb([90, 90, 95]));
        assert!(matches!(
            estimate(&grey, &nominal, &TableEdges::SIMULATED),
            Err(CalibError::TooFewEdgePoints { .. })
        ));
        let small = RgbImage::from_pixel(64, 48, Rgb([90, 90, 95]));
        assert!(matches!(
            estimate(&small, &nominal, &TableEdges::SIMULATED),
            Err(CalibError::Size { .. })
        ));
    }

    #[test]
    fn no_correction_is_the_identity_warp() {
        let nominal = Camera::head(64, 48);
        let img = RgbImage::from_fn(64, 48, |x, y| Rgb([(x * 4) as u8, (y * 5) as u8, 7]));
        let depth: Vec<f32> = (0..64 * 48).map(|i| i as f32).collect();
        let (out, d) = warp_to_nominal(&img, Some(&depth), &nominal, &Isometry3::identity());
        // Nearest sample: every pixel (and its depth) is its own.
        assert_eq!(out, img);
        assert_eq!(d.unwrap(), depth);
    }
}
