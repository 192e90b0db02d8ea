//! Binary masks and the pixel geometry GSS runs on them: connected components, 3×3
//! morphology, hole filling, outer-contour tracing, convex hull and the minimum-area rectangle.
//!
//! A [`Mask`] covers a window of an image (its tight box), so a mask of a small object stays
//! small; full-image scratch buffers (`&[u8]`, one byte a pixel, row-major) are used inside the
//! segmenters.

use crate::scene::BoxPx;
use rayon::prelude::*;
use serde::Serialize;

/// A binary mask over a window `[x0, x0 + w) × [y0, y0 + h)` of an image of `image_size`.
///
/// ```
/// use rgmp::gss::Mask;
/// let m = Mask::from_fn([8, 6], [2, 1, 5, 4], |x, y| x + y < 7);
/// assert_eq!(m.area(), 8); // all of the 3×3 window but (4, 3)
/// assert_eq!(m.bbox_px(), [2.0, 1.0, 5.0, 4.0]);
/// assert!(m.contains(2, 1) && !m.contains(4, 3));
/// ```
#[derive(Clone, PartialEq, Eq)]
pub struct Mask {
    image_size: [u32; 2],
    x0: u32,
    y0: u32,
    w: u32,
    h: u32,
    bits: Vec<u8>,
    area: usize,
}

impl std::fmt::Debug for Mask {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "Mask {{ window: [{}, {}, {}, {}], area: {} }}",
            self.x0,
            self.y0,
            self.x0 + self.w,
            self.y0 + self.h,
            self.area
        )
    }
}

/// What a [`Mask`] serialises to: the image size, the tight window, the area and the window's
/// pixels run-length encoded row-major (COCO's uncompressed RLE, but by rows and over the
/// window only): counts of alternating unset / set pixels, starting with unset (so the first
/// count may be 0). A 100×60 object takes a few hundred numbers, not 6,000 flags.
#[derive(serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
struct MaskRle {
    image_size: [u32; 2],
    /// `[x1, y1, x2, y2]`, x2/y2 exclusive.
    window: [u32; 4],
    area_px: usize,
    rle: Vec<u32>,
}

impl Serialize for Mask {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        MaskRle {
            image_size: self.image_size,
            window: self.window(),
            area_px: self.area,
            rle: self.rle(),
        }
        .serialize(s)
    }
}

impl<'de> serde::Deserialize<'de> for Mask {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Mask, D::Error> {
        let r = MaskRle::deserialize(d)?;
        Mask::from_rle(r.image_size, r.window, &r.rle)
            .and_then(|m| {
                if m.area == r.area_px {
                    Ok(m)
                } else {
                    Err(format!(
                        "area_px is {} but the runs set {} pixels",
                        r.area_px, m.area
                    ))
                }
            })
            .map_err(serde::de::Error::custom)
    }
}

impl Mask {
    /// A mask of an image of `image_size` = `[width, height]` whose pixels in the window
    /// `[x1, y1, x2, y2)` (clamped to the image) are set where `f(x, y)` holds; the window is
    /// then shrunk to the tight box of the set pixels.
    pub fn from_fn(
        image_size: [u32; 2],
        window: [u32; 4],
        mut f: impl FnMut(u32, u32) -> bool,
    ) -> Mask {
        let x1 = window[0].min(image_size[0]);
        let y1 = window[1].min(image_size[1]);
        let x2 = window[2].min(image_size[0]).max(x1);
        let y2 = window[3].min(image_size[1]).max(y1);
        let (w, h) = (x2 - x1, y2 - y1);
        let mut bits = vec![0u8; (w * h) as usize];
        for y in 0..h {
            for x in 0..w {
                if f(x1 + x, y1 + y) {
                    bits[(y * w + x) as usize] = 1;
                }
            }
        }
        Mask {
            image_size,
            x0: x1,
            y0: y1,
            w,
            h,
            area: 0,
            bits,
        }
        .tightened()
    }

    /// The pixels of a full-image byte buffer equal to `value`, within `window`.
    pub fn from_labels(image_size: [u32; 2], labels: &[u32], value: u32, window: [u32; 4]) -> Mask {
        let iw = image_size[0] as usize;
        Mask::from_fn(image_size, window, |x, y| {
            labels[y as usize * iw + x as usize] == value
        })
    }

    /// An empty mask.
    pub fn empty(image_size: [u32; 2]) -> Mask {
        Mask {
            image_size,
            x0: 0,
            y0: 0,
            w: 0,
            h: 0,
            bits: Vec::new(),
            area: 0,
        }
    }

    /// Run lengths of the window's pixels, row-major, alternating unset / set, starting with
    /// unset (see [`Mask::from_rle`]).
    ///
    /// ```
    /// use rgmp::gss::Mask;
    /// let m = Mask::from_fn([8, 6], [2, 1, 5, 4], |x, y| x + y < 7);
    /// let rle = m.rle();
    /// assert_eq!(rle, [0, 8, 1]); // eight set, then (4, 3) unset
    /// assert_eq!(Mask::from_rle([8, 6], m.window(), &rle).unwrap(), m);
    /// ```
    pub fn rle(&self) -> Vec<u32> {
        let mut out = Vec::new();
        let (mut cur, mut run) = (0u8, 0u32);
        for &b in &self.bits {
            if b != cur {
                out.push(run);
                cur = b;
                run = 0;
            }
            run += 1;
        }
        if run > 0 || out.is_empty() {
            out.push(run);
        }
        out
    }

    /// The mask whose window `[x1, y1, x2, y2)` of an image of `image_size` holds the runs
    /// `rle` (as [`Mask::rle`] writes them). The runs must cover the window exactly and the
    /// window must lie in the image; the result is tightened.
    pub fn from_rle(image_size: [u32; 2], window: [u32; 4], rle: &[u32]) -> Result<Mask, String> {
        let [x1, y1, x2, y2] = window;
        if x1 > x2 || y1 > y2 || x2 > image_size[0] || y2 > image_size[1] {
            return Err(format!(
                "window {window:?} is not inside the {}x{} image",
                image_size[0], image_size[1]
            ));
        }
        let (w, h) = (x2 - x1, y2 - y1);
        let n = w as u64 * h as u64;
        let total: u64 = rle.iter().map(|&r| r as u64).sum();
        if total != n {
            return Err(format!(
                "the runs cover {total} pixels but the {w}x{h} window has {n}"
            ));
        }
        let mut bits = Vec::with_capacity(n as usize);
        for (k, &r) in rle.iter().enumerate() {
            bits.resize(bits.len() + r as usize, (k % 2) as u8);
        }
        Ok(Mask {
            image_size,
            x0: x1,
            y0: y1,
            w,
            h,
            bits,
            area: 0,
        }
        .tightened())
    }

    fn tightened(mut self) -> Mask {
        let (mut bx1, mut by1, mut bx2, mut by2) = (u32::MAX, u32::MAX, 0, 0);
        let mut area = 0;
        for y in 0..self.h {
            for x in 0..self.w {
                if self.bits[(y * self.w + x) as usize] != 0 {
                    area += 1;
                    bx1 = bx1.min(x);
                    by1 = by1.min(y);
                    bx2 = bx2.max(x + 1);
                    by2 = by2.max(y + 1);
                }
            }
        }
        if area == 0 {
            return Mask::empty(self.image_size);
        }
        if (bx1, by1, bx2, by2) == (0, 0, self.w, self.h) {
            self.area = area;
            return self;
        }
        let (nw, nh) = (bx2 - bx1, by2 - by1);
        let mut bits = vec![0u8; (nw * nh) as usize];
        for y in 0..nh {
            let src = ((y + by1) * self.w + bx1) as usize;
            bits[(y * nw) as usize..((y + 1) * nw) as usize]
                .copy_from_slice(&self.bits[src..src + nw as usize]);
        }
        Mask {
            image_size: self.image_size,
            x0: self.x0 + bx1,
            y0: self.y0 + by1,
            w: nw,
            h: nh,
            bits,
            area,
        }
    }

    /// `[width, height]` of the image the mask belongs to.
    pub fn image_size(&self) -> [u32; 2] {
        self.image_size
    }

    /// Number of set pixels.
    pub fn area(&self) -> usize {
        self.area
    }

    pub fn is_empty(&self) -> bool {
        self.area == 0
    }

    /// Tight box `[x1, y1, x2, y2]` (x2/y2 exclusive), all zero when empty.
    pub fn bbox_px(&self) -> BoxPx {
        [
            self.x0 as f64,
            self.y0 as f64,
            (self.x0 + self.w) as f64,
            (self.y0 + self.h) as f64,
        ]
    }

    /// The tight window as integers `[x1, y1, x2, y2)`.
    pub fn window(&self) -> [u32; 4] {
        [self.x0, self.y0, self.x0 + self.w, self.y0 + self.h]
    }

    /// Whether pixel (x, y) of the image is set.
    #[inline]
    pub fn contains(&self, x: u32, y: u32) -> bool {
        x >= self.x0
            && y >= self.y0
            && x < self.x0 + self.w
            && y < self.y0 + self.h
            && self.bits[((y - self.y0) * self.w + (x - self.x0)) as usize] != 0
    }

    /// Whether pixel (x, y) (possibly outside the image) is set.
    #[inline]
    pub fn contains_i(&self, x: i64, y: i64) -> bool {
        x >= 0 && y >= 0 && self.contains(x as u32, y as u32)
    }

    /// Set pixels, row by row.
    pub fn pixels(&self) -> impl Iterator<Item = (u32, u32)> + '_ {
        (0..self.h).flat_map(move |y| {
            (0..self.w).filter_map(move |x| {
                (self.bits[(y * self.w + x) as usize] != 0).then_some((self.x0 + x, self.y0 + y))
            })
        })
    }

    /// Intersection over union of the set pixels.
    pub fn iou(&self, other: &Mask) -> f64 {
        let inter = self.intersection_area(other);
        let union = self.area + other.area - inter;
        if union == 0 {
            0.0
        } else {
            inter as f64 / union as f64
        }
    }

    /// Number of pixels set in both.
    pub fn intersection_area(&self, other: &Mask) -> usize {
        let [ax1, ay1, ax2, ay2] = self.window();
        let [bx1, by1, bx2, by2] = other.window();
        let (x1, y1, x2, y2) = (ax1.max(bx1), ay1.max(by1), ax2.min(bx2), ay2.min(by2));
        let mut n = 0;
        for y in y1..y2.max(y1) {
            for x in x1..x2.max(x1) {
                if self.contains(x, y) && other.contains(x, y) {
                    n += 1;
                }
            }
        }
        n
    }

    /// The pixels of this mask inside the box.
    pub fn clipped(&self, b: &BoxPx) -> Mask {
        let win = box_window(b, self.image_size);
        Mask::from_fn(self.image_size, win, |x, y| self.contains(x, y))
    }

    /// A grey image of the whole frame: 255 where set.
    pub fn to_image(&self) -> image::GrayImage {
        let [w, h] = self.image_size;
        image::GrayImage::from_fn(w, h, |x, y| {
            image::Luma([if self.contains(x, y) { 255 } else { 0 }])
        })
    }

    /// The outer boundary as a closed chain of pixel centres, clockwise in image coordinates
    /// (Moore-neighbour tracing from the top-left set pixel). Holes are ignored; for a mask of
    /// several pieces only the piece holding the top-left pixel is traced.
    pub fn outer_contour(&self) -> Vec<[i32; 2]> {
        let Some(start) = self.pixels().next() else {
            return Vec::new();
        };
        let start = [start.0 as i32, start.1 as i32];
        // 8 neighbours clockwise starting at west.
        const DIRS: [[i32; 2]; 8] = [
            [-1, 0],
            [-1, -1],
            [0, -1],
            [1, -1],
            [1, 0],
            [1, 1],
            [0, 1],
            [-1, 1],
        ];
        let set = |p: [i32; 2]| self.contains_i(p[0] as i64, p[1] as i64);
        let dir_of = |d: [i32; 2]| DIRS.iter().position(|v| *v == d).unwrap_or(0);
        // One Moore step from `p`, whose background neighbour in direction `back` is where
        // the scan starts: the next boundary pixel and its own backtrack direction.
        let step = |p: [i32; 2], back: usize| -> Option<([i32; 2], usize)> {
            for k in 1..=8 {
                let d = (back + k) % 8;
                let q = [p[0] + DIRS[d][0], p[1] + DIRS[d][1]];
                if set(q) {
                    let prev = (back + k - 1) % 8;
                    let b = [p[0] + DIRS[prev][0], p[1] + DIRS[prev][1]];
                    return Some((q, dir_of([b[0] - q[0], b[1] - q[1]])));
                }
            }
            None
        };
        // The start is the first set pixel in raster order: its west neighbour is background.
        let mut contour = vec![start];
        let Some((second, mut back)) = step(start, 0) else {
            return contour; // a single isolated pixel
        };
        let mut cur = second;
        for _ in 0..4 * self.area + 8 {
            let Some((next, nb)) = step(cur, back) else {
                break;
            };
            if cur == start && next == second {
                break; // Jacob's stopping criterion: the walk repeats
            }
            contour.push(cur);
            cur = next;
            back = nb;
        }
        contour
    }
}

/// Integer window `[x1, y1, x2, y2)` covering a box, clamped to the image.
pub fn box_window(b: &BoxPx, image_size: [u32; 2]) -> [u32; 4] {
    let cl = |v: f64, hi: u32| -> u32 {
        if v.is_finite() {
            v.clamp(0.0, hi as f64) as u32
        } else {
            0
        }
    };
    [
        cl(b[0].floor(), image_size[0]),
        cl(b[1].floor(), image_size[1]),
        cl(b[2].ceil(), image_size[0]),
        cl(b[3].ceil(), image_size[1]),
    ]
}

/// Intersection over union of two boxes.
///
/// ```
/// assert_eq!(rgmp::gss::box_iou(&[0.0, 0.0, 2.0, 2.0], &[1.0, 0.0, 3.0, 2.0]), 1.0 / 3.0);
/// ```
pub fn box_iou(a: &BoxPx, b: &BoxPx) -> f64 {
    let ix = (a[2].min(b[2]) - a[0].max(b[0])).max(0.0);
    let iy = (a[3].min(b[3]) - a[1].max(b[1])).max(0.0);
    let inter = ix * iy;
    let area = |r: &BoxPx| (r[2] - r[0]).max(0.0) * (r[3] - r[1]).max(0.0);
    let union = area(a) + area(b) - inter;
    if union <= 0.0 {
        0.0
    } else {
        inter / union
    }
}

/// Length of a closed pixel chain (1 per axis step, √2 per diagonal step).
pub fn chain_length(chain: &[[i32; 2]]) -> f64 {
    if chain.len() < 2 {
        return 0.0;
    }
    let mut len = 0.0;
    for i in 0..chain.len() {
        let a = chain[i];
        let b = chain[(i + 1) % chain.len()];
        let (dx, dy) = ((a[0] - b[0]).abs(), (a[1] - b[1]).abs());
        len += if dx + dy == 2 {
            std::f64::consts::SQRT_2
        } else {
            (dx + dy) as f64
        };
    }
    len
}

/// Convex hull (counter-clockwise in a y-up frame, i.e. clockwise on screen), Andrew's
/// monotone chain. Collinear points are dropped.
pub fn convex_hull(points: &[[f64; 2]]) -> Vec<[f64; 2]> {
    let mut p: Vec<[f64; 2]> = points.to_vec();
    p.sort_by(|a, b| a[0].total_cmp(&b[0]).then(a[1].total_cmp(&b[1])));
    p.dedup();
    if p.len() < 3 {
        return p;
    }
    let cross = |o: [f64; 2], a: [f64; 2], b: [f64; 2]| {
        (a[0] - o[0]) * (b[1] - o[1]) - (a[1] - o[1]) * (b[0] - o[0])
    };
    let mut hull: Vec<[f64; 2]> = Vec::with_capacity(p.len() * 2);
    for &q in &p {
        while hull.len() >= 2 && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0 {
            hull.pop();
        }
        hull.push(q);
    }
    let lower = hull.len() + 1;
    for &q in p.iter().rev().skip(1) {
        while hull.len() >= lower && cross(hull[hull.len() - 2], hull[hull.len() - 1], q) <= 0.0 {
            hull.pop();
        }
        hull.push(q);
    }
    hull.pop();
    hull
}

/// Area of a simple polygon (shoelace, absolute value).
pub fn polygon_area(poly: &[[f64; 2]]) -> f64 {
    let n = poly.len();
    if n < 3 {
        return 0.0;
    }
    let mut s = 0.0;
    for i in 0..n {
        let a = poly[i];
        let b = poly[(i + 1) % n];
        s += a[0] * b[1] - a[1] * b[0];
    }
    s.abs() / 2.0
}

/// A rotated rectangle: centre, side lengths (`size[0]` ≥ `size[1]`) and the angle of the long
/// side, radians.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RotatedRect {
    pub center: [f64; 2],
    pub size: [f64; 2],
    pub angle: f64,
}

/// The minimum-area rectangle around a convex hull (rotating calipers over the hull's edges).
pub fn min_area_rect(hull: &[[f64; 2]]) -> RotatedRect {
    match hull.len() {
        0 => {
            return RotatedRect {
                center: [0.0, 0.0],
                size: [0.0, 0.0],
                angle: 0.0,
            }
        }
        1 => {
            return RotatedRect {
                center: hull[0],
                size: [0.0, 0.0],
                angle: 0.0,
            }
        }
        _ => {}
    }
    let mut best: Option<(f64, RotatedRect)> = None;
    for i in 0..hull.len() {
        let a = hull[i];
        let b = hull[(i + 1) % hull.len()];
        let (dx, dy) = (b[0] - a[0], b[1] - a[1]);
        let len = (dx * dx + dy * dy).sqrt();
        if len < 1e-12 {
            continue;
        }
        let (ux, uy) = (dx / len, dy / len);
        let (mut lo_u, mut hi_u, mut lo_v, mut hi_v) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
        for p in hull {
            let u = p[0] * ux + p[1] * uy;
            let v = -p[0] * uy + p[1] * ux;
            lo_u = lo_u.min(u);
            hi_u = hi_u.max(u);
            lo_v = lo_v.min(v);
            hi_v = hi_v.max(v);
        }
        let (su, sv) = (hi_u - lo_u, hi_v - lo_v);
        let area = su * sv;
        if best.as_ref().is_none_or(|(a, _)| area < *a) {
            let (cu, cv) = ((hi_u + lo_u) / 2.0, (hi_v + lo_v) / 2.0);
            let center = [cu * ux - cv * uy, cu * uy + cv * ux];
            let (size, angle) = if su >= sv {
                ([su, sv], uy.atan2(ux))
            } else {
                ([sv, su], ux.atan2(-uy))
            };
            best = Some((
                area,
                RotatedRect {
                    center,
                    size,
                    angle,
                },
            ));
        }
    }
    best.map(|b| b.1).unwrap_or(RotatedRect {
        center: hull[0],
        size: [0.0, 0.0],
        angle: 0.0,
    })
}

/// Statistics of one connected component of a label image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Component {
    pub label: u32,
    pub area: usize,
    /// `[x1, y1, x2, y2)` in pixels.
    pub window: [u32; 4],
}

/// 8-connected components of the non-zero pixels of `fg` (w × h). Returns the label image
/// (0 = background, components numbered from 1 in raster order of their first pixel) and each
/// component's statistics.
///
/// Works on runs: each row's runs of set pixels are linked to the runs of the row above that
/// they touch (union-find), so the cost grows with the number of runs, not of pixels.
pub fn connected_components(fg: &[u8], w: usize, h: usize) -> (Vec<u32>, Vec<Component>) {
    // (y, x0, x1) with x1 exclusive, in raster order.
    let mut runs: Vec<(u32, u32, u32)> = Vec::new();
    let mut parent: Vec<u32> = Vec::new();
    fn find(p: &mut [u32], mut i: u32) -> u32 {
        while p[i as usize] != i {
            let g = p[p[i as usize] as usize];
            p[i as usize] = g;
            i = g;
        }
        i
    }
    let mut prev = 0..0; // the runs of the row above
    for (y, row) in fg.chunks_exact(w.max(1)).take(h).enumerate() {
        let start = runs.len();
        let mut x = 0;
        while x < w {
            if row[x] == 0 {
                x += 1;
                continue;
            }
            let x0 = x;
            while x < w && row[x] != 0 {
                x += 1;
            }
            let id = runs.len() as u32;
            runs.push((y as u32, x0 as u32, x as u32));
            parent.push(id);
        }
        // Link to the touching runs above (8-connectivity: [a0, a1) and [b0, b1) touch when
        // a0 <= b1 and b0 <= a1).
        let mut k = prev.start;
        for j in start..runs.len() {
            let (_, b0, b1) = runs[j];
            while k < prev.end && runs[k].2 < b0 {
                k += 1;
            }
            let mut m = k;
            while m < prev.end && runs[m].1 <= b1 {
                let (ra, rb) = (find(&mut parent, m as u32), find(&mut parent, j as u32));
                if ra != rb {
                    let (lo, hi) = (ra.min(rb), ra.max(rb));
                    parent[hi as usize] = lo;
                }
                m += 1;
            }
        }
        prev = start..runs.len();
    }
    let mut labels = vec![0u32; w * h];
    let mut comps: Vec<Component> = Vec::new();
    let mut label_of_root: Vec<u32> = vec![0; runs.len()];
    for (j, &(y, x0, x1)) in runs.iter().enumerate() {
        let r = find(&mut parent, j as u32) as usize;
        if label_of_root[r] == 0 {
            comps.push(Component {
                label: comps.len() as u32 + 1,
                area: 0,
                window: [u32::MAX, u32::MAX, 0, 0],
            });
            label_of_root[r] = comps.len() as u32;
        }
        let l = label_of_root[r];
        let row = y as usize * w;
        labels[row + x0 as usize..row + x1 as usize].fill(l);
        let c = &mut comps[l as usize - 1];
        c.area += (x1 - x0) as usize;
        c.window = [
            c.window[0].min(x0),
            c.window[1].min(y),
            c.window[2].max(x1),
            c.window[3].max(y + 1),
        ];
    }
    (labels, comps)
}

/// Connected components of `fg` (w × h, non-zero = set) after cutting it where the depth
/// jumps: two 4-neighbours whose depths (`depth`, metres, same layout) differ by more than
/// `jump` lie on different surfaces, one in front of the other, and both are taken out; the
/// rest falls apart into pieces (8-connected). Pieces smaller than `min_piece` pixels (specks
/// at creases, thin rims) and the cut pixels then join the neighbouring piece whose depth is
/// closest and within `jump`; what joins nothing forms pieces of its own, so every set pixel
/// gets a label. Returns what [`connected_components`] returns.
///
/// ```
/// use rgmp::gss::mask::split_at_depth_jumps;
/// // A 6×2 strip: a near surface (0.5 m) on the left, a far one (0.6 m) on the right.
/// let fg = [1u8; 12];
/// let d: Vec<f32> = (0..12).map(|i| if i % 6 < 3 { 0.5 } else { 0.6 }).collect();
/// let (labels, comps) = split_at_depth_jumps(&fg, &d, 6, 2, 0.02, 1);
/// assert_eq!(comps.len(), 2);
/// assert_ne!(labels[0], labels[5]);
/// assert_eq!(labels[0], labels[2]);
/// ```
pub fn split_at_depth_jumps(
    fg: &[u8],
    depth: &[f32],
    w: usize,
    h: usize,
    jump: f32,
    min_piece: usize,
) -> (Vec<u32>, Vec<Component>) {
    let n = w * h;
    let far_apart = |i: usize, j: usize| {
        let (a, b) = (depth[i], depth[j]);
        !(a.is_finite() && b.is_finite()) || (a - b).abs() > jump
    };
    // A set pixel is cut out when a set 4-neighbour lies across a jump (rows in parallel).
    let mut keep = vec![0u8; n];
    keep.par_chunks_mut(w.max(1))
        .enumerate()
        .for_each(|(y, row)| {
            for (x, k) in row.iter_mut().enumerate() {
                let i = y * w + x;
                if fg[i] == 0 {
                    continue;
                }
                let cut = |j: usize| fg[j] != 0 && far_apart(i, j);
                let cut = (x > 0 && cut(i - 1))
                    || (x + 1 < w && cut(i + 1))
                    || (y > 0 && cut(i - w))
                    || (y + 1 < h && cut(i + w));
                *k = (!cut) as u8;
            }
        });
    let (mut labels, comps) = connected_components(&keep, w, h);
    // Small pieces are not objects of their own: free their pixels.
    let small: Vec<bool> = comps.iter().map(|c| c.area < min_piece).collect();
    let mut free: Vec<usize> = Vec::new();
    for i in 0..n {
        if fg[i] == 0 {
            continue;
        }
        let l = labels[i];
        if l == 0 || small[l as usize - 1] {
            labels[i] = 0;
            free.push(i);
        }
    }
    // Grow the pieces into the free pixels, each taking the 4-neighbour of closest depth.
    loop {
        let before = free.len();
        free.retain(|&i| {
            let mut best: Option<(f32, u32)> = None;
            let consider = |j: usize| {
                let l = labels[j];
                if l != 0 {
                    let d = (depth[i] - depth[j]).abs();
                    // Only across a continuous surface: a speck floating in front of or
                    // behind its neighbours (what is left of the arm) stays apart.
                    if d.is_finite() && d <= jump && best.is_none_or(|(bd, _)| d < bd) {
                        best = Some((d, l));
                    }
                }
            };
            for_each_neighbour(i, w, h, consider);
            match best {
                Some((_, l)) => {
                    labels[i] = l;
                    false
                }
                None => true,
            }
        });
        if free.is_empty() || free.len() == before {
            break;
        }
    }
    // What no piece reached (a blob made only of small pieces) is one piece per component.
    if !free.is_empty() {
        let mut rest = vec![0u8; n];
        for &i in &free {
            rest[i] = 1;
        }
        let (rl, _) = connected_components(&rest, w, h);
        for &i in &free {
            labels[i] = comps.len() as u32 + rl[i];
        }
    }
    relabel(fg, labels, w, h)
}

/// Renumber the labels of the set pixels of `fg` 1, 2, … in raster order of each label's
/// first pixel and measure each labelled region.
pub fn relabel(fg: &[u8], mut labels: Vec<u32>, w: usize, h: usize) -> (Vec<u32>, Vec<Component>) {
    // Old label → new label (0 = not seen yet), indexed by the old label.
    let top = (0..w * h)
        .filter(|&i| fg[i] != 0)
        .map(|i| labels[i])
        .max()
        .unwrap_or(0);
    let mut map = vec![0u32; top as usize + 1];
    let mut out: Vec<Component> = Vec::new();
    for i in 0..w * h {
        if fg[i] == 0 {
            continue;
        }
        let slot = &mut map[labels[i] as usize];
        if *slot == 0 {
            *slot = out.len() as u32 + 1;
        }
        let l = *slot;
        labels[i] = l;
        if l as usize > out.len() {
            out.push(Component {
                label: l,
                area: 0,
                window: [u32::MAX, u32::MAX, 0, 0],
            });
        }
        let (x, y) = ((i % w) as u32, (i / w) as u32);
        let c = &mut out[l as usize - 1];
        c.area += 1;
        c.window = [
            c.window[0].min(x),
            c.window[1].min(y),
            c.window[2].max(x + 1),
            c.window[3].max(y + 1),
        ];
    }
    (labels, out)
}

/// 3×3 erosion (a pixel stays set when its whole 3×3 neighbourhood is set; outside = unset).
pub fn erode3(src: &[u8], w: usize, h: usize) -> Vec<u8> {
    morph3(src, w, h, true)
}

/// 3×3 dilation.
pub fn dilate3(src: &[u8], w: usize, h: usize) -> Vec<u8> {
    morph3(src, w, h, false)
}

fn morph3(src: &[u8], w: usize, h: usize, erode: bool) -> Vec<u8> {
    // Separable and branch-free over 0/1 bytes (min = erosion, max = dilation), rows then
    // columns; outside the buffer counts as unset.
    let op = |a: u8, b: u8, c: u8| {
        let (a, b, c) = ((a != 0) as u8, (b != 0) as u8, (c != 0) as u8);
        if erode {
            a & b & c
        } else {
            a | b | c
        }
    };
    let mut tmp = vec![0u8; w * h];
    if w == 0 || h == 0 {
        return tmp;
    }
    for (row, out) in src.chunks_exact(w).zip(tmp.chunks_exact_mut(w)) {
        if w == 1 {
            out[0] = op(0, row[0], 0);
            continue;
        }
        out[0] = op(0, row[0], row[1]);
        out[w - 1] = op(row[w - 2], row[w - 1], 0);
        for (((o, &a), &b), &c) in out[1..w - 1]
            .iter_mut()
            .zip(&row[..w - 2])
            .zip(&row[1..w - 1])
            .zip(&row[2..])
        {
            *o = op(a, b, c);
        }
    }
    let mut out = vec![0u8; w * h];
    let zero = vec![0u8; w];
    for y in 0..h {
        let up = if y > 0 {
            &tmp[(y - 1) * w..y * w]
        } else {
            &zero[..]
        };
        let mid = &tmp[y * w..(y + 1) * w];
        let down = if y + 1 < h {
            &tmp[(y + 1) * w..(y + 2) * w]
        } else {
            &zero[..]
        };
        for (((o, &a), &b), &c) in out[y * w..(y + 1) * w]
            .iter_mut()
            .zip(up)
            .zip(mid)
            .zip(down)
        {
            *o = op(a, b, c);
        }
    }
    out
}

/// Set the pixels of `mask` (w × h) that are unset and not connected (4-neighbourhood) to the
/// image border through unset pixels: fills holes.
pub fn fill_holes(mask: &mut [u8], w: usize, h: usize) {
    let mut outside = vec![0u8; w * h];
    let mut stack = Vec::new();
    for x in 0..w {
        for y in [0, h - 1] {
            let i = y * w + x;
            if mask[i] == 0 && outside[i] == 0 {
                outside[i] = 1;
                stack.push(i);
            }
        }
    }
    for y in 0..h {
        for x in [0, w - 1] {
            let i = y * w + x;
            if mask[i] == 0 && outside[i] == 0 {
                outside[i] = 1;
                stack.push(i);
            }
        }
    }
    while let Some(i) = stack.pop() {
        for_each_neighbour(i, w, h, |j| {
            if mask[j] == 0 && outside[j] == 0 {
                outside[j] = 1;
                stack.push(j);
            }
        });
    }
    for i in 0..w * h {
        if outside[i] == 0 {
            mask[i] = 1;
        }
    }
}

/// Chamfer (3-4) distance to the nearest unset pixel (outside the buffer counts as unset), in
/// pixels (within about 8% of Euclidean).
pub fn distance_transform(mask: &[u8], w: usize, h: usize) -> Vec<f32> {
    const INF: u32 = u32::MAX / 4;
    let mut d: Vec<u32> = mask.iter().map(|&m| if m != 0 { INF } else { 0 }).collect();
    let at = |d: &[u32], x: i64, y: i64| -> u32 {
        if x < 0 || y < 0 || x >= w as i64 || y >= h as i64 {
            0
        } else {
            d[y as usize * w + x as usize]
        }
    };
    for y in 0..h as i64 {
        for x in 0..w as i64 {
            let i = y as usize * w + x as usize;
            if d[i] == 0 {
                continue;
            }
            let v = (at(&d, x - 1, y) + 3)
                .min(at(&d, x, y - 1) + 3)
                .min(at(&d, x - 1, y - 1) + 4)
                .min(at(&d, x + 1, y - 1) + 4);
            d[i] = d[i].min(v);
        }
    }
    for y in (0..h as i64).rev() {
        for x in (0..w as i64).rev() {
            let i = y as usize * w + x as usize;
            if d[i] == 0 {
                continue;
            }
            let v = (at(&d, x + 1, y) + 3)
                .min(at(&d, x, y + 1) + 3)
                .min(at(&d, x + 1, y + 1) + 4)
                .min(at(&d, x - 1, y + 1) + 4);
            d[i] = d[i].min(v);
        }
    }
    d.into_iter().map(|v| v as f32 / 3.0).collect()
}

/// Split a blob (w × h buffer, non-zero = set) of objects that touch in the image at the necks
/// between them: the distance transform has one peak per object, and the set
/// `{distance ≥ t}` falls apart into one core per object once `t` exceeds the neck's
/// half-width. A split is accepted at the lowest `t` where at least two cores have a peak of
/// at least `t / neck_ratio` and `min_peak`, and parts of at least `min_area` pixels; pixels
/// are then assigned to cores by flooding in order of decreasing distance (a watershed), so
/// cuts run along the necks. Parts are split again, up to `depth` times. Returns a label per
/// pixel (0 = unset, parts numbered from 1) and the number of parts.
pub fn split_at_necks(
    mask: &[u8],
    w: usize,
    h: usize,
    neck_ratio: f32,
    min_peak: f32,
    min_area: usize,
    depth: u32,
) -> (Vec<u32>, u32) {
    let mut labels: Vec<u32> = mask.iter().map(|&m| (m != 0) as u32).collect();
    if depth == 0 {
        return (labels, 1);
    }
    let dt = distance_transform(mask, w, h);
    let peak = dt.iter().cloned().fold(0.0, f32::max);
    let mut t = 1.0f32;
    // (labels, per core: (label, distance peak, area))
    type Markers = (Vec<u32>, Vec<(u32, f32, usize)>);
    let mut markers: Option<Markers> = None;
    while t < peak {
        let core: Vec<u8> = dt.iter().map(|&d| (d >= t) as u8).collect();
        let (lab, comps) = connected_components(&core, w, h);
        if comps.len() >= 2 {
            let mut stats: Vec<(u32, f32, usize)> =
                comps.iter().map(|c| (c.label, 0.0, 0)).collect();
            for (i, &l) in lab.iter().enumerate() {
                if l != 0 {
                    let s = &mut stats[l as usize - 1];
                    s.1 = s.1.max(dt[i]);
                }
            }
            let big: Vec<(u32, f32, usize)> = stats
                .into_iter()
                .filter(|s| s.1 >= min_peak && s.1 * neck_ratio >= t)
                .collect();
            if big.len() >= 2 {
                markers = Some((lab, big));
                break;
            }
        }
        t += 1.0;
    }
    let Some((lab, big)) = markers else {
        return (labels, 1);
    };
    // Watershed: seeds are the significant cores; flood by decreasing distance.
    let mut out = vec![0u32; w * h];
    let mut heap = std::collections::BinaryHeap::new();
    for (k, (l, _, _)) in big.iter().enumerate() {
        for (i, &v) in lab.iter().enumerate() {
            if v == *l {
                out[i] = k as u32 + 1;
                heap.push(((dt[i] * 16.0) as u32, i));
            }
        }
    }
    while let Some((_, i)) = heap.pop() {
        let (x, y) = (i % w, i / w);
        let l = out[i];
        for (dx, dy) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
            let (nx, ny) = (x as i64 + dx, y as i64 + dy);
            if nx < 0 || ny < 0 || nx >= w as i64 || ny >= h as i64 {
                continue;
            }
            let j = ny as usize * w + nx as usize;
            if mask[j] != 0 && out[j] == 0 {
                out[j] = l;
                heap.push(((dt[j] * 16.0) as u32, j));
            }
        }
    }
    let mut areas = vec![0usize; big.len() + 1];
    for &l in &out {
        areas[l as usize] += 1;
    }
    if areas[1..].iter().any(|&a| a < min_area) {
        return (labels, 1);
    }
    // Split each part again.
    let mut n = 0u32;
    labels.iter_mut().for_each(|v| *v = 0);
    for part in 1..=big.len() as u32 {
        let sub: Vec<u8> = out.iter().map(|&l| (l == part) as u8).collect();
        let (sl, sn) = split_at_necks(&sub, w, h, neck_ratio, min_peak, min_area, depth - 1);
        for (i, &v) in sl.iter().enumerate() {
            if v != 0 {
                labels[i] = n + v;
            }
        }
        n += sn;
    }
    (labels, n)
}

/// Calls `f` with each 4-neighbour of pixel `i` in a `w × h` raster.
#[inline]
fn for_each_neighbour(i: usize, w: usize, h: usize, mut f: impl FnMut(usize)) {
    let (x, y) = (i % w, i / w);
    if x > 0 {
        f(i - 1);
    }
    if x + 1 < w {
        f(i + 1);
    }
    if y > 0 {
        f(i - w);
    }
    if y + 1 < h {
        f(i + w);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn disc(r: f64) -> Mask {
        let c = r + 2.0;
        let s = (2.0 * c) as u32 + 1;
        Mask::from_fn([s, s], [0, 0, s, s], |x, y| {
            let (dx, dy) = (x as f64 + 0.5 - c, y as f64 + 0.5 - c);
            dx * dx + dy * dy <= r * r
        })
    }

    #[test]
    fn contour_of_a_rectangle_walks_its_boundary() {
        let m = Mask::from_fn([20, 20], [0, 0, 20, 20], |x, y| {
            (3..13).contains(&x) && (5..9).contains(&y)
        });
        let c = m.outer_contour();
        // boundary pixels of a 10×4 rectangle
        assert_eq!(c.len(), 2 * 10 + 2 * 4 - 4);
        assert!(c.iter().all(|p| m.contains(p[0] as u32, p[1] as u32)));
        assert!((chain_length(&c) - 24.0).abs() < 1e-9);
    }

    #[test]
    fn contour_of_a_disc_has_near_circular_perimeter() {
        let m = disc(30.0);
        let c = m.outer_contour();
        let p = chain_length(&c);
        // the chain through boundary pixel centres of a digital disc of radius r is about
        // 2π(r - 0.5), within a few percent
        let expect = 2.0 * std::f64::consts::PI * 29.5;
        assert!((p - expect).abs() / expect < 0.06, "{p} vs {expect}");
        let circ = 4.0 * std::f64::consts::PI * m.area() as f64 / (p * p);
        assert!(circ > 0.9 && circ < 1.15, "{circ}");
    }

    #[test]
    fn hull_and_min_rect_of_a_rotated_square() {
        let a = 0.5f64;
        let pts: Vec<[f64; 2]> = [
            [-1.0, -1.0],
            [1.0, -1.0],
            [1.0, 1.0],
            [-1.0, 1.0],
            [0.0, 0.0],
        ]
        .iter()
        .map(|p| {
            let (x, y) = (3.0 * p[0], p[1]);
            [
                x * a.cos() - y * a.sin() + 10.0,
                x * a.sin() + y * a.cos() + 5.0,
            ]
        })
        .collect();
        let hull = convex_hull(&pts);
        assert_eq!(hull.len(), 4);
        assert!((polygon_area(&hull) - 12.0).abs() < 1e-9);
        let r = min_area_rect(&hull);
        assert!(
            (r.size[0] - 6.0).abs() < 1e-9 && (r.size[1] - 2.0).abs() < 1e-9,
            "{r:?}"
        );
        assert!((r.center[0] - 10.0).abs() < 1e-9 && (r.center[1] - 5.0).abs() < 1e-9);
        let ang = r.angle.rem_euclid(std::f64::consts::PI);
        assert!((ang - a).abs() < 1e-9, "{}", r.angle);
    }

    #[test]
    fn components_morphology_and_holes() {
        let (w, h) = (12, 8);
        let mut fg = vec![0u8; w * h];
        // a ring (hole inside) and a separate dot
        for y in 1..6 {
            for x in 1..6 {
                fg[y * w + x] = (x == 1 || x == 5 || y == 1 || y == 5) as u8;
            }
        }
        fg[3 * w + 9] = 1;
        let (labels, comps) = connected_components(&fg, w, h);
        assert_eq!(comps.len(), 2);
        assert_eq!(comps[0].area, 16);
        assert_eq!(comps[0].window, [1, 1, 6, 6]);
        assert_eq!(labels[3 * w + 9], 2);
        fill_holes(&mut fg, w, h);
        assert_eq!(fg[3 * w + 3], 1);
        let opened = dilate3(&erode3(&fg, w, h), w, h);
        assert_eq!(opened[3 * w + 9], 0, "opening removes the dot");
        assert_eq!(opened[3 * w + 3], 1, "and keeps the filled square");
    }

    #[test]
    fn touching_discs_split_at_the_neck_and_a_disc_does_not() {
        let (w, h) = (120, 60);
        let disc = |cx: f64, cy: f64, r: f64, x: usize, y: usize| {
            let (dx, dy) = (x as f64 - cx, y as f64 - cy);
            dx * dx + dy * dy <= r * r
        };
        let two: Vec<u8> = (0..w * h)
            .map(|i| {
                (disc(30.0, 30.0, 22.0, i % w, i / w) || disc(72.0, 30.0, 22.0, i % w, i / w)) as u8
            })
            .collect();
        let (labels, n) = split_at_necks(&two, w, h, 0.55, 5.0, 100, 2);
        assert_eq!(n, 2);
        assert_ne!(labels[30 * w + 30], labels[30 * w + 72]);
        let one: Vec<u8> = (0..w * h)
            .map(|i| disc(60.0, 30.0, 25.0, i % w, i / w) as u8)
            .collect();
        assert_eq!(split_at_necks(&one, w, h, 0.55, 5.0, 100, 2).1, 1);
        let dt = distance_transform(&one, w, h);
        assert!((dt[30 * w + 60] - 25.0).abs() < 2.5, "{}", dt[30 * w + 60]);
    }

    #[test]
    fn mask_iou_and_clip() {
        let a = Mask::from_fn([10, 10], [0, 0, 10, 10], |x, _| x < 4);
        let b = Mask::from_fn([10, 10], [0, 0, 10, 10], |x, _| (2..6).contains(&x));
        assert!((a.iou(&b) - 20.0 / 60.0).abs() < 1e-12);
        let c = a.clipped(&[0.0, 0.0, 10.0, 5.0]);
        assert_eq!(c.area(), 20);
        assert_eq!(box_iou(&a.bbox_px(), &[0.0, 0.0, 4.0, 10.0]), 1.0);
    }
}
