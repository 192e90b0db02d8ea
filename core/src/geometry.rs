//! Solid primitives shared by the robot's collision model, the scene's objects and the
//! renderer: boxes, (elliptic) cylinders and spheres, each with a pose. One implementation of
//! ray intersection, signed distance and surface sampling serves all three users.

use k::nalgebra::{Isometry3, Point3, Vector3};

/// The shape of a primitive in its own frame (centred at the origin).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum ShapeKind {
    /// Axis-aligned box with the given half extents.
    Box { half: Vector3<f64> },
    /// Cylinder along local z with elliptic cross-section radii `rx`, `ry` and half length
    /// `half_len` (circular when `rx == ry`).
    Cylinder { rx: f64, ry: f64, half_len: f64 },
    /// Sphere of radius `r`.
    Sphere { r: f64 },
}

/// A primitive placed in some frame: `frame_from_shape` maps shape coordinates to that frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Shape {
    pub kind: ShapeKind,
    pub frame_from_shape: Isometry3<f64>,
}

/// Where a ray hits a shape.
#[derive(Debug, Clone, Copy)]
pub struct Hit {
    /// Ray parameter (distance along a unit direction).
    pub t: f64,
    /// Unit surface normal in the ray's frame.
    pub normal: Vector3<f64>,
    /// Hit point in the shape's own frame (for texturing).
    pub local: Point3<f64>,
}

impl ShapeKind {
    /// Half extents of the local bounding box.
    pub fn half_extents(&self) -> Vector3<f64> {
        match *self {
            ShapeKind::Box { half } => half,
            ShapeKind::Cylinder { rx, ry, half_len } => Vector3::new(rx, ry, half_len),
            ShapeKind::Sphere { r } => Vector3::new(r, r, r),
        }
    }

    /// Radius of the bounding sphere.
    pub fn bounding_radius(&self) -> f64 {
        self.half_extents().norm()
    }

    /// Signed distance from a local point (negative inside). Exact for boxes, spheres and
    /// circular cylinders; for elliptic cylinders the radial part is scaled by the smaller
    /// radius (the sign is exact, the magnitude a bound).
    pub fn sdf_local(&self, p: &Point3<f64>) -> f64 {
        match *self {
            ShapeKind::Box { half } => {
                let q = p.coords.abs() - half;
                let outside = q.sup(&Vector3::zeros()).norm();
                let inside = q.x.max(q.y).max(q.z).min(0.0);
                outside + inside
            }
            ShapeKind::Sphere { r } => p.coords.norm() - r,
            ShapeKind::Cylinder { rx, ry, half_len } => {
                let radial = if (rx - ry).abs() < 1e-12 {
                    (p.x * p.x + p.y * p.y).sqrt() - rx
                } else {
                    let e = ((p.x / rx).powi(2) + (p.y / ry).powi(2)).sqrt();
                    (e - 1.0) * rx.min(ry)
                };
                let axial = p.z.abs() - half_len;
                let outside = (radial.max(0.0).powi(2) + axial.max(0.0).powi(2)).sqrt();
                outside + radial.max(axial).min(0.0)
            }
        }
    }

    /// First intersection of the local ray `o + t d` (d unit) with `t` in `(t_min, t_max)`.
    pub fn ray_local(
        &self,
        o: &Point3<f64>,
        d: &Vector3<f64>,
        t_min: f64,
        t_max: f64,
    ) -> Option<(f64, Vector3<f64>)> {
        match *self {
            ShapeKind::Box { half } => ray_box(o, d, &half, t_min, t_max),
            ShapeKind::Sphere { r } => {
                let b = o.coords.dot(d);
                let c = o.coords.norm_squared() - r * r;
                let disc = b * b - c;
                if disc < 0.0 {
                    return None;
                }
                let s = disc.sqrt();
                let t = if -b - s > t_min { -b - s } else { -b + s };
                (t > t_min && t < t_max).then(|| (t, (o.coords + d * t) / r))
            }
            ShapeKind::Cylinder { rx, ry, half_len } => {
                ray_cylinder(o, d, rx, ry, half_len, t_min, t_max)
            }
        }
    }

    /// Points on the surface, roughly `spacing` apart, in the local frame.
    pub fn surface_points(&self, spacing: f64) -> Vec<Point3<f64>> {
        let n = |len: f64| ((len / spacing).ceil() as usize).max(1);
        let mut pts = Vec::new();
        match *self {
            ShapeKind::Box { half } => {
                // Each of the 6 faces as a grid.
                let axes = [(0usize, 1usize, 2usize), (1, 2, 0), (2, 0, 1)];
                for &(a, b, c) in &axes {
                    let (na, nb) = (n(2.0 * half[a]), n(2.0 * half[b]));
                    for sign in [-1.0, 1.0] {
                        for i in 0..=na {
                            for j in 0..=nb {
                                let mut p = Vector3::zeros();
                                p[a] = -half[a] + 2.0 * half[a] * i as f64 / na as f64;
                                p[b] = -half[b] + 2.0 * half[b] * j as f64 / nb as f64;
                                p[c] = sign * half[c];
                                pts.push(Point3::from(p));
                            }
                        }
                    }
                }
            }
            ShapeKind::Sphere { r } => {
                let rings = n(std::f64::consts::PI * r);
                for i in 0..=rings {
                    let th = std::f64::consts::PI * i as f64 / rings as f64;
                    let around = n(2.0 * std::f64::consts::PI * r * th.sin()).max(1);
                    for j in 0..around {
                        let ph = 2.0 * std::f64::consts::PI * j as f64 / around as f64;
                        pts.push(Point3::new(
                            r * th.sin() * ph.cos(),
                            r * th.sin() * ph.sin(),
                            r * th.cos(),
                        ));
                    }
                }
            }
            ShapeKind::Cylinder { rx, ry, half_len } => {
                let around = n(2.0 * std::f64::consts::PI * rx.max(ry)).max(8);
                let along = n(2.0 * half_len);
                for j in 0..around {
                    let ph = 2.0 * std::f64::consts::PI * j as f64 / around as f64;
                    let (c, s) = (ph.cos(), ph.sin());
                    for i in 0..=along {
                        let z = -half_len + 2.0 * half_len * i as f64 / along as f64;
                        pts.push(Point3::new(rx * c, ry * s, z));
                    }
                    // caps: concentric rings
                    let rings = n(rx.max(ry));
                    for k in 0..rings {
                        let f = k as f64 / rings as f64;
                        pts.push(Point3::new(rx * c * f, ry * s * f, half_len));
                        pts.push(Point3::new(rx * c * f, ry * s * f, -half_len));
                    }
                }
            }
        }
        pts
    }
}

impl Shape {
    pub fn new(kind: ShapeKind, frame_from_shape: Isometry3<f64>) -> Self {
        Shape {
            kind,
            frame_from_shape,
        }
    }

    /// The same shape expressed in another frame: `other_from_frame * self`.
    pub fn transformed(&self, other_from_frame: &Isometry3<f64>) -> Shape {
        Shape {
            kind: self.kind,
            frame_from_shape: other_from_frame * self.frame_from_shape,
        }
    }

    /// Signed distance of a point given in the shape's parent frame.
    pub fn sdf(&self, p: &Point3<f64>) -> f64 {
        self.kind
            .sdf_local(&self.frame_from_shape.inverse_transform_point(p))
    }

    /// Ray intersection in the parent frame (`d` unit).
    pub fn ray(&self, o: &Point3<f64>, d: &Vector3<f64>, t_min: f64, t_max: f64) -> Option<Hit> {
        let lo = self.frame_from_shape.inverse_transform_point(o);
        let ld = self.frame_from_shape.inverse_transform_vector(d);
        let (t, n_local) = self.kind.ray_local(&lo, &ld, t_min, t_max)?;
        Some(Hit {
            t,
            normal: (self.frame_from_shape.rotation * n_local).normalize(),
            local: lo + ld * t,
        })
    }

    /// The 8 corners of the bounding box, in the parent frame.
    pub fn corners(&self) -> [Point3<f64>; 8] {
        let h = self.kind.half_extents();
        let mut out = [Point3::origin(); 8];
        for (i, c) in out.iter_mut().enumerate() {
            let s = |bit: usize| if i & (1 << bit) != 0 { 1.0 } else { -1.0 };
            *c = self.frame_from_shape * Point3::new(s(0) * h.x, s(1) * h.y, s(2) * h.z);
        }
        out
    }

    /// Centre in the parent frame.
    pub fn center(&self) -> Point3<f64> {
        Point3::from(self.frame_from_shape.translation.vector)
    }

    /// Surface points in the parent frame.
    pub fn surface_points(&self, spacing: f64) -> Vec<Point3<f64>> {
        self.kind
            .surface_points(spacing)
            .into_iter()
            .map(|p| self.frame_from_shape * p)
            .collect()
    }

    /// Lowest z of the shape (parent frame) — exact for spheres and boxes, bounding for cylinders.
    pub fn min_z(&self) -> f64 {
        self.corners()
            .iter()
            .map(|c| c.z)
            .fold(f64::INFINITY, f64::min)
    }
}

fn ray_box(
    o: &Point3<f64>,
    d: &Vector3<f64>,
    half: &Vector3<f64>,
    t_min: f64,
    t_max: f64,
) -> Option<(f64, Vector3<f64>)> {
    let mut t0 = t_min;
    let mut t1 = t_max;
    let mut axis0 = usize::MAX;
    let mut sign0 = 0.0;
    for a in 0..3 {
        if d[a].abs() < 1e-15 {
            if o[a].abs() > half[a] {
                return None;
            }
            continue;
        }
        let inv = 1.0 / d[a];
        let mut ta = (-half[a] - o[a]) * inv;
        let mut tb = (half[a] - o[a]) * inv;
        let mut s = -1.0;
        if ta > tb {
            std::mem::swap(&mut ta, &mut tb);
            s = 1.0;
        }
        if ta > t0 {
            t0 = ta;
            axis0 = a;
            sign0 = s;
        }
        t1 = t1.min(tb);
        if t0 > t1 {
            return None;
        }
    }
    if axis0 == usize::MAX {
        return None; // origin inside the box
    }
    let mut n = Vector3::zeros();
    n[axis0] = sign0;
    Some((t0, n))
}

fn ray_cylinder(
    o: &Point3<f64>,
    d: &Vector3<f64>,
    rx: f64,
    ry: f64,
    half_len: f64,
    t_min: f64,
    t_max: f64,
) -> Option<(f64, Vector3<f64>)> {
    let mut best: Option<(f64, Vector3<f64>)> = None;
    // Side: (ox + t dx)^2/rx^2 + (oy + t dy)^2/ry^2 = 1
    let (ox, oy, dx, dy) = (o.x / rx, o.y / ry, d.x / rx, d.y / ry);
    let a = dx * dx + dy * dy;
    if a > 1e-18 {
        let b = ox * dx + oy * dy;
        let c = ox * ox + oy * oy - 1.0;
        let disc = b * b - a * c;
        if disc >= 0.0 {
            let s = disc.sqrt();
            for t in [(-b - s) / a, (-b + s) / a] {
                if t > t_min && t < t_max {
                    let z = o.z + t * d.z;
                    if z.abs() <= half_len {
                        let p = o + d * t;
                        let n = Vector3::new(p.x / (rx * rx), p.y / (ry * ry), 0.0).normalize();
                        best = Some((t, n));
                        break;
                    }
                }
            }
        }
    }
    // Caps
    if d.z.abs() > 1e-15 {
        for zc in [-half_len, half_len] {
            let t = (zc - o.z) / d.z;
            if t > t_min && t < t_max && best.is_none_or(|(bt, _)| t < bt) {
                let p = o + d * t;
                if (p.x / rx).powi(2) + (p.y / ry).powi(2) <= 1.0 {
                    best = Some((t, Vector3::new(0.0, 0.0, zc.signum())));
                }
            }
        }
    }
    best
}

#[cfg(test)]
mod tests {
    use super::*;
    use k::nalgebra::{Translation3, UnitQuaternion};

    #[test]
    fn ray_hits_match_sdf_zero() {
        let shapes = [
            ShapeKind::Box {
                half: Vector3::new(0.1, 0.2, 0.3),
            },
            ShapeKind::Cylinder {
                rx: 0.1,
                ry: 0.05,
                half_len: 0.2,
            },
            ShapeKind::Sphere { r: 0.15 },
        ];
        let pose = Isometry3::from_parts(
            Translation3::new(0.3, -0.1, 0.2),
            UnitQuaternion::from_euler_angles(0.3, -0.2, 0.7),
        );
        for kind in shapes {
            let s = Shape::new(kind, pose);
            let mut hits = 0;
            for i in 0..200 {
                let a = i as f64 * 0.37;
                let o = Point3::new(0.3 + a.cos(), -0.1 + a.sin(), 0.2 + (a * 0.3).sin() * 0.5);
                let target =
                    s.center() + Vector3::new((a * 1.7).sin(), (a * 2.3).cos(), a.sin()) * 0.08;
                let d = (target - o).normalize();
                if let Some(h) = s.ray(&o, &d, 0.0, 10.0) {
                    hits += 1;
                    let p = o + d * h.t;
                    assert!(s.sdf(&p).abs() < 1e-6, "{kind:?}: sdf at hit {}", s.sdf(&p));
                    assert!(h.normal.dot(&d) < 0.0, "normal faces the ray");
                }
            }
            assert!(hits > 100, "{kind:?}: only {hits} hits");
        }
    }

    #[test]
    fn surface_points_lie_on_surface() {
        for kind in [
            ShapeKind::Box {
                half: Vector3::new(0.1, 0.02, 0.3),
            },
            ShapeKind::Cylinder {
                rx: 0.03,
                ry: 0.03,
                half_len: 0.06,
            },
            ShapeKind::Sphere { r: 0.05 },
        ] {
            let pts = kind.surface_points(0.005);
            assert!(pts.len() > 50);
            for p in pts {
                assert!(kind.sdf_local(&p).abs() < 1e-9, "{kind:?} {p:?}");
            }
        }
    }

    #[test]
    fn sdf_sign() {
        let c = ShapeKind::Cylinder {
            rx: 0.05,
            ry: 0.05,
            half_len: 0.1,
        };
        assert!(c.sdf_local(&Point3::origin()) < 0.0);
        assert!((c.sdf_local(&Point3::new(0.1, 0.0, 0.0)) - 0.05).abs() < 1e-12);
        assert!((c.sdf_local(&Point3::new(0.0, 0.0, 0.15)) - 0.05).abs() < 1e-12);
    }
}
