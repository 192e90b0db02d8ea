//! The CPU renderer: one ray per pixel against the table, the floor, the objects' and the
//! arm's primitives, with Lambert + Blinn-Phong shading, shadows from one directional light,
//! procedural textures, and exact depth and instance-id images.
//!
//! Speed: primitives are binned into 16×16-pixel tiles by their projected bounds (and the
//! bounds of their shadows), so a pixel tests only what can cover it. Rows render in parallel
//! with rayon; the output is identical for any thread count. [`Background`] keeps a scene's
//! arm-free layer so that later frames re-render only the tiles the arm can reach.

use super::catalog::{silver, Material, Pattern};
use super::{BoxPx, Scene};
use crate::geometry::{Shape, ShapeKind};

use crate::robot::Robot;
use crate::types::JointTarget;
use image::RgbImage;
use k::nalgebra::{Matrix3, Point3, Vector3};
use rayon::prelude::*;

/// Instance id of the robot's links in [`Frame::ids`]. 0 is the table/background; object `i`
/// of the scene is `i + 1`.
pub const ROBOT_ID: u16 = 1000;

const TILE: usize = 16;
const FLOOR_Z: f64 = -0.75;

/// What to draw.
#[derive(Debug, Clone)]
pub struct RenderOptions {
    /// Draw the arm.
    pub draw_robot: bool,
    /// Arm configuration; `None` = the robot's home pose.
    pub joints: Option<JointTarget>,
    /// Gripper opening, metres.
    pub gripper_opening: f64,
    /// Objects not to draw (by index), e.g. to see one object unoccluded.
    pub hidden: Vec<usize>,
}

impl Default for RenderOptions {
    fn default() -> Self {
        RenderOptions {
            draw_robot: true,
            joints: None,
            gripper_opening: 0.06,
            hidden: Vec::new(),
        }
    }
}

/// A rendered frame: RGB, depth (camera z in metres, row-major) and instance ids.
#[derive(Debug, Clone)]
pub struct Frame {
    pub rgb: RgbImage,
    pub depth: Vec<f32>,
    pub ids: Vec<u16>,
}

impl Frame {
    pub fn width(&self) -> u32 {
        self.rgb.width()
    }

    pub fn height(&self) -> u32 {
        self.rgb.height()
    }

    /// Instance id at pixel (x, y).
    pub fn id_at(&self, x: u32, y: u32) -> u16 {
        self.ids[(y * self.width() + x) as usize]
    }

    /// Depth at pixel (x, y).
    pub fn depth_at(&self, x: u32, y: u32) -> f32 {
        self.depth[(y * self.width() + x) as usize]
    }

    /// Box of the pixels with instance id `id`, and their count.
    pub fn id_box(&self, id: u16) -> Option<(BoxPx, usize)> {
        let w = self.width() as usize;
        let mut b = [usize::MAX, usize::MAX, 0, 0];
        let mut n = 0;
        for (i, &v) in self.ids.iter().enumerate() {
            if v == id {
                let (x, y) = (i % w, i / w);
                b[0] = b[0].min(x);
                b[1] = b[1].min(y);
                b[2] = b[2].max(x + 1);
                b[3] = b[3].max(y + 1);
                n += 1;
            }
        }
        (n > 0).then(|| ([b[0] as f64, b[1] as f64, b[2] as f64, b[3] as f64], n))
    }

    /// Instance ids as a 16-bit grey image.
    pub fn ids_image(&self) -> image::ImageBuffer<image::Luma<u16>, Vec<u16>> {
        image::ImageBuffer::from_raw(self.width(), self.height(), self.ids.clone())
            .expect("sizes match")
    }

    /// Depth as 16-bit millimetres (0 = nothing), the usual depth-PNG convention.
    pub fn depth_mm_image(&self) -> image::ImageBuffer<image::Luma<u16>, Vec<u16>> {
        let mm = self
            .depth
            .iter()
            .map(|&d| {
                if d.is_finite() {
                    (d * 1000.0).round().clamp(0.0, 65535.0) as u16
                } else {
                    0
                }
            })
            .collect();
        image::ImageBuffer::from_raw(self.width(), self.height(), mm).expect("sizes match")
    }
}

#[derive(Clone, Copy)]
struct Prim {
    shape: Shape,
    material: Material,
    id: u16,
    /// Bounding sphere (centre, radius²) for a cheap rejection before the exact test.
    center: Point3<f64>,
    radius2: f64,
    /// Rotation world → shape as a matrix (cheaper per ray than the quaternion).
    shape_from_world: Matrix3<f64>,
}

impl Prim {
    fn new(shape: Shape, material: Material, id: u16) -> Self {
        let r = shape.kind.bounding_radius();
        Prim {
            shape,
            material,
            id,
            center: shape.center(),
            radius2: r * r,
            shape_from_world: shape
                .frame_from_shape
                .rotation
                .to_rotation_matrix()
                .matrix()
                .transpose(),
        }
    }

    /// Exact intersection: (t, world normal, local point).
    #[inline]
    fn ray(
        &self,
        o: &Point3<f64>,
        d: &Vector3<f64>,
        t_max: f64,
    ) -> Option<(f64, Vector3<f64>, Point3<f64>)> {
        let lo = Point3::from(self.shape_from_world * (o - self.center));
        let ld = self.shape_from_world * d;
        let (t, n) = self.shape.kind.ray_local(&lo, &ld, 1e-6, t_max)?;
        Some((t, self.shape_from_world.transpose() * n, lo + ld * t))
    }

    /// Whether the ray `o + t d` (d unit, t in (0, t_max)) can touch the bounding sphere.
    #[inline]
    fn may_hit(&self, o: &Point3<f64>, d: &Vector3<f64>, t_max: f64) -> bool {
        let v = self.center - o;
        let tca = v.dot(d);
        let d2 = v.norm_squared() - tca * tca;
        if d2 > self.radius2 {
            return false;
        }
        let half = (self.radius2 - d2).sqrt();
        tca + half > 0.0 && tca - half < t_max
    }
}

enum Surface {
    Table,
    Floor,
    Prim(usize, Point3<f64>),
}

/// Render a scene (see [`Scene::render`]).
pub fn render(scene: &Scene, robot: &Robot, opts: &RenderOptions) -> Frame {
    render_layered(scene, robot, opts, None)
}

/// A scene's static layer (table, floor and objects, without the arm) rendered once, so that
/// frames of the same scene with the arm elsewhere re-render only the 16×16 tiles the arm or
/// its shadow can reach and copy the rest. The frames are identical to a full [`render`]: a
/// pixel's value depends only on the primitives binned to its tile, and a tile the arm's
/// bounds miss has the same ones. What a teleop recorder needs at 30 Hz.
///
/// ```
/// use rgmp::robot::Robot;
/// use rgmp::scene::{render::Background, RenderOptions, Scene, SceneConfig};
/// use std::sync::Arc;
/// let robot = Robot::default_arm().unwrap();
/// let mut cfg = SceneConfig::new(3, &["fanta"]);
/// (cfg.width, cfg.height) = (160, 120);
/// let scene = Arc::new(Scene::generate(&cfg, &robot).unwrap());
/// let background = Background::new(Arc::clone(&scene), &robot, Vec::new());
/// let q = robot.home();
/// let fast = background.render(&robot, q, 0.04);
/// let opts = RenderOptions { joints: Some(q), gripper_opening: 0.04, ..Default::default() };
/// assert_eq!(fast.rgb, scene.render(&robot, &opts).rgb);
/// ```
#[derive(Debug, Clone)]
pub struct Background {
    scene: std::sync::Arc<Scene>,
    hidden: Vec<usize>,
    frame: Frame,
}

impl Background {
    /// Renders `scene` without the arm (and without the objects in `hidden`).
    pub fn new(scene: std::sync::Arc<Scene>, robot: &Robot, hidden: Vec<usize>) -> Self {
        let opts = RenderOptions {
            draw_robot: false,
            hidden: hidden.clone(),
            ..RenderOptions::default()
        };
        let frame = render(&scene, robot, &opts);
        Background {
            scene,
            hidden,
            frame,
        }
    }

    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The scene with the arm at `joints` and the gripper `gripper_opening` metres open.
    pub fn render(&self, robot: &Robot, joints: JointTarget, gripper_opening: f64) -> Frame {
        let opts = RenderOptions {
            draw_robot: true,
            joints: Some(joints),
            gripper_opening,
            hidden: self.hidden.clone(),
        };
        render_layered(&self.scene, robot, &opts, Some(&self.frame))
    }
}

/// [`render`], copying from `background` (the same scene without the arm) every tile that no
/// arm primitive or arm shadow is binned to.
fn render_layered(
    scene: &Scene,
    robot: &Robot,
    opts: &RenderOptions,
    background: Option<&Frame>,
) -> Frame {
    let cam = &scene.camera;
    let (w, h) = (
        cam.intrinsics.width as usize,
        cam.intrinsics.height as usize,
    );
    let mut prims: Vec<Prim> = Vec::new();
    for (i, o) in scene.objects.iter().enumerate() {
        if opts.hidden.contains(&i) {
            continue;
        }
        for p in &o.parts {
            prims.push(Prim::new(p.shape, p.material, (i + 1) as u16));
        }
    }
    if opts.draw_robot {
        let q = opts.joints.unwrap_or_else(|| robot.home());
        let poses = robot.fk(&q, opts.gripper_opening);
        for (li, s) in robot.world_shapes(&poses) {
            let c = robot.links()[li].color;
            let material = Material {
                color: c,
                pattern: Pattern::Plain,
                specular: 0.25,
            };
            prims.push(Prim::new(s, material, ROBOT_ID));
        }
    }
    let light = scene.lighting;
    let to_light = light.to_light.normalize();

    // Tile bins: primitives that may cover a tile, and those whose shadow may fall in it.
    let (tw, th) = (w.div_ceil(TILE), h.div_ceil(TILE));
    let mut cover: Vec<Vec<u32>> = vec![Vec::new(); tw * th];
    let mut shade: Vec<Vec<u32>> = vec![Vec::new(); tw * th];
    for (pi, p) in prims.iter().enumerate() {
        let corners = p.shape.corners();
        let own = screen_rect(cam, corners.iter().copied(), w, h);
        let on_table = corners.iter().map(|c| {
            let z = c.z.max(0.0);
            c - to_light * (z / to_light.z.max(1e-3))
        });
        let shadow = screen_rect(cam, corners.iter().copied().chain(on_table), w, h);
        for (rect, bins) in [(own, &mut cover), (shadow, &mut shade)] {
            let Some([x0, y0, x1, y1]) = rect else {
                continue;
            };
            for ty in y0 / TILE..=y1.min(h - 1) / TILE {
                for tx in x0 / TILE..=x1.min(w - 1) / TILE {
                    bins[ty * tw + tx].push(pi as u32);
                }
            }
        }
    }

    // Tiles an arm primitive (or its shadow) may touch: the only ones that differ from the
    // background layer.
    let arm = |bins: &[u32]| bins.iter().any(|&pi| prims[pi as usize].id == ROBOT_ID);
    let dirty: Vec<bool> = match background {
        Some(bg) if bg.width() as usize == w && bg.height() as usize == h => cover
            .iter()
            .zip(&shade)
            .map(|(c, s)| arm(c) || arm(s))
            .collect(),
        _ => vec![true; tw * th],
    };
    let cam_forward = cam.world_from_camera.rotation * Vector3::z();
    // The table top is the plane z = 0 within its extent. Its edge faces point away from the
    // head camera (which is above the table), so the top is all it shows.
    let table = scene.table;

    let srgb = srgb_table();
    let wood_tex = WoodTexture::get();
    let mut rgb = vec![0u8; w * h * 3];
    let mut depth = vec![f32::INFINITY; w * h];
    let mut ids = vec![0u16; w * h];
    rgb.par_chunks_mut(w * 3)
        .zip(depth.par_chunks_mut(w))
        .zip(ids.par_chunks_mut(w))
        .enumerate()
        .for_each(|(y, ((rgb_row, depth_row), id_row))| {
            let ty = y / TILE;
            // d(x) = normalize(row_base + x * col_step): the camera ray without a per-pixel
            // matrix product.
            let k = &cam.intrinsics;
            let rot = cam.world_from_camera.rotation.to_rotation_matrix();
            let o = Point3::from(cam.world_from_camera.translation.vector);
            let row_base =
                rot * Vector3::new((0.5 - k.cx) / k.fx, (y as f64 + 0.5 - k.cy) / k.fy, 1.0);
            let col_step = rot * Vector3::new(1.0 / k.fx, 0.0, 0.0);
            for x in 0..w {
                if let Some(bg) = background.filter(|_| !dirty[ty * tw + x / TILE]) {
                    let i = y * w + x;
                    rgb_row[x * 3..x * 3 + 3].copy_from_slice(&bg.rgb.as_raw()[i * 3..i * 3 + 3]);
                    depth_row[x] = bg.depth[i];
                    id_row[x] = bg.ids[i];
                    continue;
                }
                let d = row_base + col_step * x as f64;
                let d = d * (1.0 / d.norm_squared().sqrt());
                let tile = ty * tw + x / TILE;
                let mut best_t = f64::INFINITY;
                let mut surf = Surface::Floor;
                let mut normal = Vector3::z();
                if d.z < 0.0 {
                    let t = -o.z / d.z;
                    let (px, py) = (o.x + d.x * t, o.y + d.y * t);
                    if o.z > 0.0
                        && px >= table.x[0]
                        && px <= table.x[1]
                        && py >= table.y[0]
                        && py <= table.y[1]
                    {
                        best_t = t;
                        surf = Surface::Table;
                    } else {
                        best_t = (FLOOR_Z - o.z) / d.z;
                    }
                }
                let mut id = 0u16;
                for &pi in &cover[tile] {
                    let p = &prims[pi as usize];
                    if !p.may_hit(&o, &d, best_t) {
                        continue;
                    }
                    if let Some((t, n, local)) = p.ray(&o, &d, best_t) {
                        best_t = t;
                        normal = n;
                        surf = Surface::Prim(pi as usize, local);
                        id = p.id;
                    }
                }
                let color = if best_t.is_finite() {
                    let pos = o + d * best_t;
                    let (base, spec, self_idx) = match &surf {
                        Surface::Table => (
                            wood_tex.sample(pos.x, pos.y, light.grain_offset),
                            0.0,
                            usize::MAX,
                        ),
                        Surface::Floor => ([0.32, 0.32, 0.34], 0.0, usize::MAX),
                        Surface::Prim(pi, local) => {
                            let p = &prims[*pi];
                            (
                                texture(&p.material, &p.shape.kind, local),
                                p.material.specular,
                                *pi,
                            )
                        }
                    };
                    let lit = {
                        let ndl = normal.dot(&to_light);
                        if ndl <= 0.0 {
                            0.0
                        } else {
                            let origin = pos + normal * 1e-4;
                            let blocked = shade[tile].iter().any(|&pi| {
                                let p = &prims[pi as usize];
                                pi as usize != self_idx
                                    && p.may_hit(&origin, &to_light, 10.0)
                                    && p.ray(&origin, &to_light, 10.0).is_some()
                            });
                            if blocked {
                                0.0
                            } else {
                                ndl
                            }
                        }
                    };
                    let s = if lit > 0.0 && spec > 0.0 {
                        let half = (to_light - d).normalize();
                        spec as f64 * normal.dot(&half).max(0.0).powi(40)
                    } else {
                        0.0
                    };
                    let k = light.ambient + light.intensity * lit as f32;
                    [
                        base[0] * k + (s as f32) * light.intensity,
                        base[1] * k + (s as f32) * light.intensity,
                        base[2] * k + (s as f32) * light.intensity,
                    ]
                } else {
                    [0.2, 0.2, 0.22]
                };
                for c in 0..3 {
                    rgb_row[x * 3 + c] =
                        srgb[(color[c].clamp(0.0, 1.0) * SRGB_STEPS as f32) as usize];
                }
                depth_row[x] = if best_t.is_finite() {
                    (best_t * d.dot(&cam_forward)) as f32
                } else {
                    f32::INFINITY
                };
                id_row[x] = id;
            }
        });
    Frame {
        rgb: RgbImage::from_raw(w as u32, h as u32, rgb).expect("sizes match"),
        depth,
        ids,
    }
}

/// Pixel rect [x0, y0, x1, y1] (inclusive, clamped) covering the projections of `pts`; the
/// whole image when a point is behind the camera, `None` when off-screen.
fn screen_rect(
    cam: &super::Camera,
    pts: impl Iterator<Item = Point3<f64>>,
    w: usize,
    h: usize,
) -> Option<[usize; 4]> {
    let mut b = [
        f64::INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::NEG_INFINITY,
    ];
    for p in pts {
        match cam.project(&p) {
            Some([u, v]) => {
                b[0] = b[0].min(u);
                b[1] = b[1].min(v);
                b[2] = b[2].max(u);
                b[3] = b[3].max(v);
            }
            None => return Some([0, 0, w - 1, h - 1]),
        }
    }
    if b[2] < 0.0 || b[3] < 0.0 || b[0] >= w as f64 || b[1] >= h as f64 {
        return None;
    }
    Some([
        (b[0] - 1.0).max(0.0) as usize,
        (b[1] - 1.0).max(0.0) as usize,
        ((b[2] + 1.0) as usize).min(w - 1),
        ((b[3] + 1.0) as usize).min(h - 1),
    ])
}

const SRGB_STEPS: usize = 4095;

/// Linear → 8-bit sRGB, tabulated (a `powf` per channel per pixel costs more than the rays).
fn srgb_table() -> Vec<u8> {
    (0..=SRGB_STEPS)
        .map(|i| to_srgb8(i as f32 / SRGB_STEPS as f32))
        .collect()
}

fn to_srgb8(linear: f32) -> u8 {
    let v = linear.clamp(0.0, 1.0);
    let s = if v <= 0.003_130_8 {
        12.92 * v
    } else {
        1.055 * v.powf(1.0 / 2.4) - 0.055
    };
    (s * 255.0 + 0.5) as u8
}

fn hash2(ix: i64, iy: i64) -> f64 {
    let mut h = (ix as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15)
        ^ (iy as u64).wrapping_mul(0xC2B2_AE3D_27D4_EB4F);
    h ^= h >> 29;
    h = h.wrapping_mul(0xBF58_476D_1CE4_E5B9);
    h ^= h >> 32;
    (h >> 11) as f64 / (1u64 << 53) as f64
}

/// Smooth value noise in [0, 1).
fn noise(x: f64, y: f64) -> f64 {
    noise_periodic(x, y, i64::MAX, i64::MAX)
}

/// Value noise whose lattice repeats every `px` × `py` cells.
fn noise_periodic(x: f64, y: f64, px: i64, py: i64) -> f64 {
    let (ix, iy) = (x.floor(), y.floor());
    let (fx, fy) = (x - ix, y - iy);
    let (sx, sy) = (fx * fx * (3.0 - 2.0 * fx), fy * fy * (3.0 - 2.0 * fy));
    let (ix, iy) = (ix as i64, iy as i64);
    let h = |i: i64, j: i64| hash2(i.rem_euclid(px), j.rem_euclid(py));
    let a = h(ix, iy);
    let b = h(ix + 1, iy);
    let c = h(ix, iy + 1);
    let d = h(ix + 1, iy + 1);
    (a + (b - a) * sx) + ((c + (d - c) * sx) - (a + (b - a) * sx)) * sy
}

/// The table's wood grain, tabulated once (1.5 mm texels over a 1.5 m tile that wraps).
struct WoodTexture {
    /// Brightness of the wood colour, x-major (`[u * N + v]`): image rows run along world y,
    /// so a row of pixels reads contiguous memory.
    texels: Vec<f32>,
}

impl WoodTexture {
    const N: usize = 1024;
    const SIZE: f64 = 1.5;

    fn get() -> &'static WoodTexture {
        static TEX: std::sync::OnceLock<WoodTexture> = std::sync::OnceLock::new();
        if let Some(t) = TEX.get() {
            return t;
        }
        // Built outside the lock: a rayon job inside `get_or_init` deadlocks when rayon
        // workers also render (they block on the lock while its holder waits for them).
        // Racing first callers may each build it; one wins.
        let n = Self::N;
        let texels = (0..n * n)
            .into_par_iter()
            .map(|i| {
                let (iy, ix) = (i % n, i / n);
                wood(
                    ix as f64 * Self::SIZE / n as f64,
                    iy as f64 * Self::SIZE / n as f64,
                )
            })
            .collect();
        TEX.get_or_init(|| WoodTexture { texels })
    }

    /// Nearest texel; the tile wraps (N is a power of two, so wrapping is a mask).
    #[inline]
    fn sample(&self, x: f64, y: f64, offset: f64) -> [f32; 3] {
        let k = Self::N as f64 / Self::SIZE;
        let mask = Self::N as i64 - 1;
        // Shift far into the positive range so truncation is floor (no libm call per pixel).
        let shift = (Self::N * 4096) as f64;
        let u = (((x + offset * 0.013) * k + shift) as i64) & mask;
        let v = (((y + offset * 0.007) * k + shift) as i64) & mask;
        let k = self.texels[(u * Self::N as i64 + v) as usize];
        [WOOD[0] * k, WOOD[1] * k, WOOD[2] * k]
    }
}

const WOOD: [f32; 3] = [0.50, 0.34, 0.21];

/// Wood grain brightness over one texture tile, periodic in both axes so the tile wraps
/// seamlessly.
fn wood(x: f64, y: f64) -> f32 {
    let size = WoodTexture::SIZE;
    // Lattice periods (cells per tile) and a ring frequency with a whole number of rings.
    let warp = noise_periodic(x / size * 9.0, y / size * 3.0, 9, 3) * 2.5;
    let freq = 2.0 * std::f64::consts::PI * 13.0 / size;
    let r = (y * freq + warp * 3.0).sin() * 0.5 + 0.5;
    let rings = r * r * r;
    let fine = hash2(
        ((x / size * 1024.0) as i64) % 1024,
        ((y / size * 384.0) as i64) % 384,
    );
    (0.82 + 0.12 * rings + 0.08 * fine) as f32
}

fn mix(a: [f32; 3], b: [f32; 3], t: f32) -> [f32; 3] {
    [
        a[0] + (b[0] - a[0]) * t,
        a[1] + (b[1] - a[1]) * t,
        a[2] + (b[2] - a[2]) * t,
    ]
}

fn scale(a: [f32; 3], k: f32) -> [f32; 3] {
    [a[0] * k, a[1] * k, a[2] * k]
}

/// Surface colour of a material at a point in its shape's frame.
fn texture(m: &Material, kind: &ShapeKind, local: &Point3<f64>) -> [f32; 3] {
    let (hz, angle, on_cap) = match *kind {
        ShapeKind::Cylinder { rx, ry, half_len } => {
            let e = (local.x / rx).powi(2) + (local.y / ry).powi(2);
            (
                local.z / half_len,
                local.y.atan2(local.x),
                local.z.abs() > half_len - 1e-6 && e < 0.999,
            )
        }
        ShapeKind::Box { half } => (local.z / half.z, 0.0, local.z > half.z - 1e-6),
        ShapeKind::Sphere { r } => (local.z / r, local.y.atan2(local.x), false),
    };
    match m.pattern {
        Pattern::Plain => m.color,
        Pattern::Can {
            band,
            lo,
            hi,
            accent,
            wave,
        } => {
            let hz = hz as f32;
            if on_cap || !(-0.92..=0.9).contains(&hz) {
                let ring = if on_cap {
                    let r = (local.x * local.x + local.y * local.y).sqrt() as f32;
                    if (r - 0.026).abs() < 0.002 {
                        0.7
                    } else {
                        1.0
                    }
                } else {
                    0.9
                };
                return scale(silver(), ring);
            }
            let a = angle as f32;
            if wave {
                let center = 0.1 + 0.22 * (2.0 * a).sin();
                if (hz - center).abs() < 0.07 {
                    return accent;
                }
                if hz > lo && hz < hi && (hz - center - 0.16).abs() < 0.02 {
                    return accent;
                }
                return m.color;
            }
            if hz > lo && hz < hi {
                let leaf = (hz - 0.05 - 0.12 * (3.0 * a).sin()).abs() < 0.06;
                if leaf {
                    return accent;
                }
                return band;
            }
            m.color
        }
        Pattern::Crumpled { accent } => {
            let a = angle;
            let crease = (0.72 + 0.28 * noise(a * 4.0, local.z * 70.0)) as f32;
            let center = 0.3 * (local.z * 60.0).sin();
            let base = if (a.sin() - center).abs() < 0.12 {
                accent
            } else {
                m.color
            };
            scale(base, crease)
        }
        Pattern::Quilted => {
            let d = ((local.x * 260.0).sin() * (local.y * 260.0).sin()).abs();
            if d > 0.85 {
                scale(m.color, 0.9)
            } else {
                m.color
            }
        }
        Pattern::Skin => {
            let lines = ((hz + 1.0) * 2.0).fract();
            let k = if !(0.04..=0.96).contains(&lines) {
                0.82
            } else {
                1.0
            };
            scale(m.color, k)
        }
        Pattern::Cardboard => {
            if on_cap && local.y.abs() < 0.012 {
                [0.78, 0.68, 0.47]
            } else {
                scale(
                    m.color,
                    (0.92 + 0.08 * noise(local.x * 150.0, local.z * 150.0)) as f32,
                )
            }
        }
        Pattern::Band { band, lo, hi } => {
            let hz = hz as f32;
            if !on_cap && hz > lo && hz < hi {
                band
            } else {
                m.color
            }
        }
        Pattern::Hollow => mix(m.color, [0.0, 0.0, 0.0], 0.3),
    }
}
