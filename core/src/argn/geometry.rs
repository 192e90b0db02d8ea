//! The target's geometry as GSS measured it, a named input of the readout: where the target
//! stands on the table, how tall it is and which way its footprint runs, from the mask and the
//! depth in the (stabilised) nominal camera.
//!
//! ARGN's readout is a ridge fit over the network's features; with [`TargetGeometry`] it reads
//! these numbers beside them (their columns take the target mask's ridge strength), and the
//! `mask-poly` baseline reads them beside the mask's moments. The network then has to supply
//! what the geometry does not say: where on the object the grasp goes and how the tool turns,
//! which depend on the object's shape and pose. The weights live in the skill's
//! [`ReadoutFit`](super::ReadoutFit) (in label units), so a checkpoint's network is unchanged.
//!
//! ```
//! use rgmp::argn::geometry::TargetGeometry;
//! let g = TargetGeometry::from_parts([0.4, 0.1], 0.12, Some([0.5, 0.0]));
//! // Bearing features are a unit vector.
//! assert!((g.features[3].hypot(g.features[4]) - 1.0).abs() < 1e-12);
//! ```

use crate::gss::Cues;
use crate::types::DOF;
use serde::{Deserialize, Serialize};

/// Elongations over which the footprint's axis fades in ([`TargetGeometry`]).
pub const AXIS_FADE: [f64; 2] = [0.1, 0.2];

/// Number of geometry features.
pub const GEOMETRY_FEATURES: usize = 16;

/// The smallest scale each feature is standardised by before the ridge fit: 1 cm for the
/// lengths (centre, height, the cylinder's offset, the near-reach depth), 0.1 for the unit
/// vectors, the flag and the turn (radians). A feature that barely varies over the
/// demonstrations (a Fanta can's height: ±1 mm) would otherwise be scaled up a hundredfold, any
/// label noise it happens to explain would become a large weight, and an object of another
/// height (a spray bottle, 9 cm taller) would move the grasp by that weight times 90 σ: the
/// paper's Table 2 protocol put the bottle's grasp 45 mm low. With the floor the ridge
/// penalty sees the feature in physical units and gives it no weight unless it varies.
pub const FEATURE_SCALE_FLOOR: [f64; GEOMETRY_FEATURES] = [
    0.01, 0.01, 0.01, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.1, 0.01, 0.01, 0.1, 0.1, 0.01,
];

/// How far from the robot base a target stands before a side grasp's straight approach stops
/// being the expert's, metres ([`TargetGeometry`]'s last feature).
pub const NEAR_REACH_M: f64 = 0.40;

/// The features that say the footprint's axis in the bearing frame (`a∥`, `a⊥`), which the
/// readout of a world-frame position leaves out ([`super::TrainConfig::world_xy_outputs`]).
pub const BEARING_AXIS: [usize; 2] = [5, 6];

/// `[x, y, height, cos b, sin b, a∥, a⊥, a∥ cos b, a∥ sin b, −a⊥ sin b, a⊥ cos b, x_b − x,
/// y_b − y, c, t, n]`: the footprint centre on the table (m), the height (m), the bearing `b` of the
/// centre from the robot base, and the footprint's elongated axis ([`Cues::axis_world`])
/// turned into the bearing frame (a doubled-angle unit vector, faded out for round footprints
/// ([`AXIS_FADE`]): `a∥ = 1` for an object lying along the line of sight, `−1` across it), then
/// that axis's components along the line of sight and across it in the world frame. In the
/// bearing frame a grasp's tool pose is nearly the same wherever the
/// object stands, so a linear readout can use these: a grasp point set off along or across an
/// elongated object (a hand's fingers) moves the world position by those four. Last, for an
/// upright cylinder (`c = 1`: GSS found its side points on a circle,
/// [`Cues::body_center_world`]) the offset of its axis from the footprint centre, which its
/// grasp point sits on; the axis features are then 0 (a bottle's head makes its footprint
/// elongated, but the grasp does not turn with it). For anything else `c = 0` and no offset.
/// Last, `t`: the turn of a side grasp's approach from radial that GSS finds free of the other
/// objects ([`Cues::approach_turn_deg`], radians; 0 when unknown). The scripted expert turns
/// the same way when a neighbour blocks the straight way in, and a readout without it
/// averages the turned grasps with the straight ones. And `n = max(0, NEAR_REACH_M − r)`, how
/// far inside [`NEAR_REACH_M`] of the robot base the footprint centre stands (metres): there the
/// expert's straight approach folds the arm onto itself and it turns 10–20° instead, with no
/// neighbour in the way (9 of the 28 turned Fanta grasps in 150 probe scenes, every one at
/// 352–377 mm: `cargo run -p rgmp --example turn_probe` with `SHOW=1`), a kink in the distance
/// that a linear readout of `x, y` cannot draw.
///
/// Beside the features, GSS's grasp anchor ([`Cues::grasp_anchor_world`]), which is not a
/// readout feature but the point an anchored tool label is measured from
/// ([`crate::tool_space::LabelFrame`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TargetGeometry {
    /// The readout's features, in the order above.
    pub features: [f64; GEOMETRY_FEATURES],
    /// [`Cues::grasp_anchor_world`], world frame (m); `None` when GSS measured none.
    pub anchor: Option<[f64; 3]>,
    /// [`Cues::approach_pitch_deg`], radians (0 when GSS measured none).
    pub pitch: f64,
}

impl TargetGeometry {
    /// From a footprint centre, a height and an axis (`None`, e.g. without depth: no axis); not
    /// a cylinder (see [`TargetGeometry::with_body_center`]).
    pub fn from_parts(center: [f64; 2], height: f64, axis: Option<[f64; 2]>) -> Self {
        let b = center[1].atan2(center[0]);
        let (s2, c2) = (2.0 * b).sin_cos();
        let (sb, cb) = b.sin_cos();
        // The axis's direction, faded in between elongations 0.1 and 0.2: an upright can's
        // footprint (e < 0.08) has no axis worth the name, a lying can's (0.3–0.4), a spray
        // bottle's (0.3–0.5) and a hand's (≈ 0.97) have one, and the grasp turns with it
        // whatever the elongation.
        let [a1, a2] = match axis.map(|[x, y]| (x, y, x.hypot(y))) {
            Some((x, y, e)) if e > 0.0 => {
                let gate = ((e - AXIS_FADE[0]) / (AXIS_FADE[1] - AXIS_FADE[0])).clamp(0.0, 1.0);
                [x / e * gate, y / e * gate]
            }
            _ => [0.0, 0.0],
        };
        let along = a1 * c2 + a2 * s2;
        let across = -a1 * s2 + a2 * c2;
        let features = [
            center[0],
            center[1],
            height,
            cb,
            sb,
            along,
            across,
            along * cb,
            along * sb,
            -across * sb,
            across * cb,
            0.0,
            0.0,
            0.0,
            0.0,
            (NEAR_REACH_M - center[0].hypot(center[1])).max(0.0),
        ];
        TargetGeometry {
            features,
            anchor: None,
            pitch: 0.0,
        }
    }

    /// The same for an upright cylinder whose axis stands at `body` (world x, y).
    pub fn with_body_center(mut self, body: [f64; 2]) -> Self {
        let f = &mut self.features;
        f[5..11].fill(0.0);
        f[11] = body[0] - f[0];
        f[12] = body[1] - f[1];
        f[13] = 1.0;
        self
    }

    /// The same with the approach turned by `turn` (radians) to find a free way in.
    pub fn with_turn(mut self, turn: f64) -> Self {
        self.features[14] = turn;
        self
    }

    /// The same with GSS's grasp anchor ([`TargetGeometry::anchor`]).
    pub fn with_anchor(mut self, anchor: [f64; 3]) -> Self {
        self.anchor = Some(anchor);
        self
    }

    /// The same with GSS's approach pitch ([`TargetGeometry::pitch`], radians).
    pub fn with_pitch(mut self, pitch: f64) -> Self {
        self.pitch = pitch;
        self
    }

    /// The approach turn ([`TargetGeometry::with_turn`]), radians.
    pub fn approach_turn(&self) -> f64 {
        self.features[14]
    }

    /// The frame an anchored or turned tool label of this image is measured in.
    pub fn label_frame(&self) -> crate::tool_space::LabelFrame {
        crate::tool_space::LabelFrame {
            turn: self.approach_turn(),
            anchor: self.anchor,
            pitch: self.pitch,
            top: Some([self.features[0], self.features[1], self.features[2]]),
            axis: self.footprint_axis(),
        }
    }

    /// The world angle of the footprint's elongated axis (radians; a line, so ψ and ψ + π are
    /// one), when the footprint is elongated enough for its axis to be in full
    /// ([`AXIS_FADE`]); `None` for a round one and for an upright cylinder.
    pub fn footprint_axis(&self) -> Option<f64> {
        let f = &self.features;
        let (along, across) = (f[5], f[6]);
        let b = f[4].atan2(f[3]);
        (along.hypot(across) > 0.999).then(|| 0.5 * (across.atan2(along) + 2.0 * b))
    }

    /// From GSS's cues of the target; `None` when GSS measured no metric footprint.
    pub fn from_cues(cues: &Cues) -> Option<Self> {
        let c = cues.center_world?;
        let h = cues.height_m?;
        let mut g = Self::from_parts([c[0], c[1]], h, cues.axis_world);
        if let (crate::gss::Posture::Upright, Some(b)) = (cues.posture, cues.body_center_world) {
            g = g.with_body_center(b);
        }
        if let Some(t) = cues.approach_turn_deg {
            g = g.with_turn(t.to_radians());
        }
        if let Some(a) = cues
            .grasp_anchor_world
            .filter(|a| a.iter().all(|v| v.is_finite()))
        {
            g = g.with_anchor(a);
        }
        if let Some(p) = cues.approach_pitch_deg.filter(|p| p.is_finite()) {
            g = g.with_pitch(p.to_radians());
        }
        g.features.iter().all(|v| v.is_finite()).then_some(g)
    }
}

/// The features that describe the target's shape rather than where it stands: the height,
/// the footprint's axis (both frames), the cylinder's offset and flag. A readout does not
/// extrapolate in them ([`GeometryReadout::range`]); the placement features (centre, bearing,
/// turn, near reach) it does, as a grasp follows its object across the table.
pub const SHAPE_FEATURES: [usize; 10] = [2, 5, 6, 7, 8, 9, 10, 11, 12, 13];

/// The geometry part of a fitted readout: `label += Σ_k weights[k] · g_k`, in the label's own
/// units (the network's standardisation undone).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct GeometryReadout {
    /// One row of six per feature of [`TargetGeometry`].
    pub weights: Vec<[f64; DOF]>,
    /// The range `[lo, hi]` of each feature over the demonstrations the readout was fitted
    /// on. The [`SHAPE_FEATURES`] of an image are clamped to it: a weight fitted on one shape
    /// says nothing about another, and a skill trained on Fanta cans alone (height 122 ± 1
    /// mm: the weight on it fits the anchor's measurement noise) otherwise put a spray
    /// bottle's grasp, 9 cm taller, 45 mm low. Empty (skills written before): no clamping.
    #[serde(default)]
    pub range: Vec<[f64; 2]>,
}

impl GeometryReadout {
    /// What the geometry adds to the network's label.
    pub fn contribution(&self, g: &TargetGeometry) -> [f64; DOF] {
        let mut out = [0.0; DOF];
        for (k, (row, v)) in self.weights.iter().zip(g.features).enumerate() {
            let v = match self.range.get(k) {
                Some(&[lo, hi]) if SHAPE_FEATURES.contains(&k) => v.clamp(lo, hi),
                _ => v,
            };
            for j in 0..DOF {
                out[j] += row[j] * v;
            }
        }
        out
    }

    /// Whether it has a row per feature and only finite weights (and, when it has ranges, one
    /// ordered range per feature).
    pub fn is_valid(&self) -> bool {
        self.weights.len() == GEOMETRY_FEATURES
            && self.weights.iter().flatten().all(|v| v.is_finite())
            && (self.range.is_empty()
                || (self.range.len() == GEOMETRY_FEATURES
                    && self.range.iter().all(|[lo, hi]| lo <= hi)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_axis_is_measured_from_the_line_of_sight() {
        // A can lying along the line of sight at bearing 45°: its axis at 45° too.
        let b = std::f64::consts::FRAC_PI_4;
        let along = TargetGeometry::from_parts(
            [0.3, 0.3],
            0.03,
            Some([0.8 * (2.0 * b).cos(), 0.8 * (2.0 * b).sin()]),
        );
        assert!((along.features[5] - 1.0).abs() < 1e-12 && along.features[6].abs() < 1e-12);
        // Across it.
        let across = TargetGeometry::from_parts(
            [0.3, 0.3],
            0.03,
            Some([-0.8 * (2.0 * b).cos(), -0.8 * (2.0 * b).sin()]),
        );
        assert!((across.features[5] + 1.0).abs() < 1e-12);
        // A round footprint has no axis.
        let round = TargetGeometry::from_parts([0.3, 0.3], 0.12, Some([0.05, 0.0]));
        assert_eq!(&round.features[5..], &[0.0; 11]);
        // Near the base: how far inside the near reach.
        let near = TargetGeometry::from_parts([0.3, 0.0], 0.12, None);
        assert!((near.features[15] - (NEAR_REACH_M - 0.3)).abs() < 1e-12);
        // A cylinder: its axis's offset, no footprint axis.
        let bottle = along.with_body_center([0.31, 0.29]);
        assert!(
            (bottle.features[11] - 0.01).abs() < 1e-12
                && (bottle.features[12] + 0.01).abs() < 1e-12
        );
        assert_eq!(
            (&bottle.features[5..11], bottle.features[13]),
            (&[0.0; 6][..], 1.0)
        );
        assert_eq!(bottle.with_turn(0.35).features[14], 0.35);
        let mut r = GeometryReadout {
            weights: vec![[1.0, 0.0, 0.0, 0.0, 0.0, 0.0]; GEOMETRY_FEATURES],
            range: Vec::new(),
        };
        assert!(r.is_valid());
        let sum: f64 = along.features.iter().sum();
        assert!((r.contribution(&along)[0] - sum).abs() < 1e-12);
        // Fitted on 12 cm tall objects only: a taller one counts as 12 cm tall, but one that
        // stands further out still moves the grasp.
        r.range = along.features.map(|v| [v, v]).to_vec();
        assert!(r.is_valid());
        let mut tall = along;
        tall.features[2] = 0.21;
        tall.features[0] += 0.1;
        assert!((r.contribution(&tall)[0] - (sum + 0.1)).abs() < 1e-12);
        let bad = GeometryReadout {
            weights: vec![[f64::NAN; DOF]; GEOMETRY_FEATURES],
            range: Vec::new(),
        };
        assert!(!bad.is_valid());
    }
}
