//! GMM components drawn in end-effector space: the demonstrations' tool positions as points
//! and each component as an ellipsoid at [`GMM_SIGMA`] standard deviations, one of them
//! highlighted (the component the refinement chose).

use k::nalgebra::{Matrix3, Rotation3, UnitQuaternion};
use rerun::components::FillMode;
use rerun::{Color, Ellipsoids3D, Points3D, Quaternion, RecordingStream};

use crate::error::log_at;
use crate::RerunError;

/// How many standard deviations the ellipsoids' half axes span.
pub const GMM_SIGMA: f64 = 2.0;

/// One Gaussian component in a 3-D space (e.g. tool positions), as plain numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct EeComponent {
    pub mean: [f64; 3],
    /// Symmetric positive semi-definite, row-major.
    pub covariance: [[f64; 3]; 3],
    /// Mixture weight, 0..=1.
    pub weight: f64,
    pub label: String,
}

const POINT_COLOUR: [u8; 4] = [170, 170, 170, 255];
const COMPONENT_COLOUR: [u8; 4] = [60, 130, 230, 255];
const HIGHLIGHT_COLOUR: [u8; 4] = [255, 40, 40, 255];

/// Logs `points` at `{entity}/points` and the components at `{entity}/components` (labelled
/// with label and weight); `highlight` (an index into `components`) is drawn red and thicker.
pub fn log_gmm_ee(
    rec: &RecordingStream,
    entity: &str,
    points: &[[f64; 3]],
    components: &[EeComponent],
    highlight: Option<usize>,
) -> Result<(), RerunError> {
    let points_path = format!("{entity}/points");
    if let Some(p) = points.iter().find(|p| !p.iter().all(|v| v.is_finite())) {
        return Err(RerunError::data(
            &points_path,
            format!("non-finite point {p:?}"),
        ));
    }
    let components_path = format!("{entity}/components");
    if let Some(h) = highlight.filter(|&h| h >= components.len()) {
        return Err(RerunError::data(
            &components_path,
            format!("highlighted component {h} of {}", components.len()),
        ));
    }
    let mut centres = Vec::with_capacity(components.len());
    let mut halves = Vec::with_capacity(components.len());
    let mut rotations = Vec::with_capacity(components.len());
    let mut labels = Vec::with_capacity(components.len());
    for (i, c) in components.iter().enumerate() {
        let fail = |reason: String| {
            RerunError::data(
                &components_path,
                format!("component {i} ({}): {reason}", c.label),
            )
        };
        if !c.mean.iter().all(|v| v.is_finite()) {
            return Err(fail(format!("non-finite mean {:?}", c.mean)));
        }
        if !(0.0..=1.0).contains(&c.weight) {
            return Err(fail(format!("weight {} is not in 0..=1", c.weight)));
        }
        let (half, rotation) = ellipsoid_axes(&c.covariance, GMM_SIGMA).map_err(fail)?;
        centres.push(c.mean.map(|v| v as f32));
        halves.push(half.map(|v| v as f32));
        let q = rotation.coords;
        rotations.push(Quaternion::from_xyzw([
            q.x as f32, q.y as f32, q.z as f32, q.w as f32,
        ]));
        labels.push(format!("{} (w={:.2})", c.label, c.weight));
    }
    let rgba = |[r, g, b, a]: [u8; 4]| Color::from_unmultiplied_rgba(r, g, b, a);
    log_at(
        rec,
        &points_path,
        &Points3D::new(points.iter().map(|p| p.map(|v| v as f32)))
            .with_radii([0.004])
            .with_colors([rgba(POINT_COLOUR)]),
    )?;
    let chosen = |i: usize| highlight == Some(i);
    log_at(
        rec,
        &components_path,
        &Ellipsoids3D::from_centers_and_half_sizes(centres, halves)
            .with_quaternions(rotations)
            .with_labels(labels)
            .with_fill_mode(FillMode::MajorWireframe)
            .with_colors((0..components.len()).map(|i| {
                rgba(if chosen(i) {
                    HIGHLIGHT_COLOUR
                } else {
                    COMPONENT_COLOUR
                })
            }))
            .with_line_radii(
                (0..components.len()).map(|i| if chosen(i) { 0.003_f32 } else { 0.001 }),
            ),
    )
}

/// Half axes (`sigma` standard deviations along each principal direction) and the rotation
/// whose columns are those directions, for a symmetric positive semi-definite covariance.
pub fn ellipsoid_axes(
    covariance: &[[f64; 3]; 3],
    sigma: f64,
) -> Result<([f64; 3], UnitQuaternion<f64>), String> {
    let m = Matrix3::from_fn(|r, c| covariance[r][c]);
    if !m.iter().all(|v| v.is_finite()) {
        return Err("non-finite covariance".into());
    }
    let scale = m.abs().max().max(f64::MIN_POSITIVE);
    if (m - m.transpose()).abs().max() > 1e-9 * scale {
        return Err(format!("covariance {covariance:?} is not symmetric"));
    }
    let eigen = m.symmetric_eigen();
    if eigen.eigenvalues.min() < -1e-9 * scale {
        return Err(format!(
            "covariance has a negative eigenvalue {:.3e}",
            eigen.eigenvalues.min()
        ));
    }
    let mut axes = eigen.eigenvectors;
    if axes.determinant() < 0.0 {
        axes.set_column(2, &(-axes.column(2)));
    }
    let half = std::array::from_fn(|i| sigma * eigen.eigenvalues[i].max(0.0).sqrt());
    let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(axes));
    Ok((half, rotation))
}

#[cfg(test)]
mod tests {
    use super::*;
    use k::nalgebra::Vector3;

    #[test]
    fn ellipsoid_axes_rebuild_the_covariance() {
        // A rotated, anisotropic covariance: R diag(4, 1, 0.25) R^T.
        let r = Rotation3::from_euler_angles(0.3, -0.7, 1.1);
        let cov = r.matrix()
            * Matrix3::from_diagonal(&Vector3::new(4.0, 1.0, 0.25))
            * r.matrix().transpose();
        let rows = std::array::from_fn(|i| std::array::from_fn(|j| cov[(i, j)]));
        let (half, q) = ellipsoid_axes(&rows, 2.0).unwrap();
        let mut sorted = half;
        sorted.sort_by(f64::total_cmp);
        for (got, want) in sorted.iter().zip([1.0, 2.0, 4.0]) {
            assert!((got - want).abs() < 1e-9, "{half:?}");
        }
        let axes = q.to_rotation_matrix();
        let d = Matrix3::from_diagonal(&Vector3::from(half.map(|h| (h / 2.0).powi(2))));
        let rebuilt = axes.matrix() * d * axes.matrix().transpose();
        assert!((rebuilt - cov).abs().max() < 1e-9, "{rebuilt} vs {cov}");
    }

    #[test]
    fn ellipsoid_axes_reject_bad_covariances() {
        let asym = [[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        assert!(ellipsoid_axes(&asym, 2.0)
            .unwrap_err()
            .contains("symmetric"));
        let neg = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]];
        assert!(ellipsoid_axes(&neg, 2.0).unwrap_err().contains("negative"));
        let nan = [[f64::NAN, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        assert!(ellipsoid_axes(&nan, 2.0)
            .unwrap_err()
            .contains("non-finite"));
        // Degenerate (rank 1) is fine: a flat ellipsoid.
        let flat = [[1.0, 0.0, 0.0], [0.0, 0.0, 0.0], [0.0, 0.0, 0.0]];
        let (half, _) = ellipsoid_axes(&flat, 2.0).unwrap();
        assert_eq!(half.iter().filter(|&&h| h == 0.0).count(), 2);
    }
}
