//! YOLOv8-seg as a [`Segmenter`]: an ONNX file the user points to, run with `tract-onnx`
//! (pure Rust, CPU).
//!
//! Layout (Ultralytics export): input `[1, 3, H, W]` RGB in 0..1, letterboxed (aspect kept,
//! padded with grey 114 to H × W, 640 × 640 by default); `output0` `[1, 4 + nc + nm, N]` — per
//! anchor the box (cx, cy, w, h in input pixels), `nc` class scores (already sigmoided) and `nm`
//! mask coefficients; `output1` protos `[1, nm, H/4, W/4]`. Decoding: confidence filter, NMS per
//! class (IoU 0.45), then each kept detection's mask = sigmoid(coefficients · protos) > 0.5,
//! sampled bilinearly at every image pixel inside its box (the crop), mapped back through the
//! letterbox. Models whose tensors do not have this layout are rejected when loaded, naming the
//! file and the shapes.

use super::mask::{box_iou, Mask};
use super::segmenter::{restrict_to_roi, Instance, SegmentError, Segmentation, Segmenter};
use crate::scene::BoxPx;
use image::RgbImage;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use tract_onnx::prelude::*;
use tract_onnx::tract_hir::infer::Factoid;

/// Why a YOLO model could not be loaded or run.
#[derive(Debug, thiserror::Error)]
pub enum YoloError {
    #[error("loading YOLO model {path}: {message}")]
    Load { path: PathBuf, message: String },
    #[error(
        "YOLO model {path}: input {name:?} has shape {shape}; YOLOv8-seg expects [1, 3, H, W] \
         (RGB, batch 1)"
    )]
    InputShape {
        path: PathBuf,
        name: String,
        shape: String,
    },
    #[error(
        "YOLO model {path}: outputs have shapes {shapes}; YOLOv8-seg expects output0 \
         [1, 4 + classes + masks, anchors] and protos [1, masks, H/4, W/4]"
    )]
    OutputShape { path: PathBuf, shapes: String },
    #[error("running YOLO model {path}: {message}")]
    Run { path: PathBuf, message: String },
}

/// Decoding thresholds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct YoloOptions {
    /// Minimum class score.
    pub confidence: f32,
    /// NMS IoU threshold (per class).
    pub iou: f32,
    pub max_detections: usize,
}

impl Default for YoloOptions {
    fn default() -> Self {
        YoloOptions {
            confidence: 0.25,
            iou: 0.45,
            max_detections: 300,
        }
    }
}

/// One decoded detection.
#[derive(Debug, Clone, PartialEq)]
pub struct Detection {
    /// Box in pixels of the original image.
    pub bbox_px: BoxPx,
    pub class: usize,
    pub score: f32,
    pub mask: Mask,
}

/// A loaded YOLOv8-seg model.
#[derive(Debug, Clone)]
pub struct YoloSegmenter {
    path: PathBuf,
    model: Arc<TypedRunnableModel>,
    input_hw: [usize; 2],
    classes: usize,
    mask_dim: usize,
    proto_hw: [usize; 2],
    /// Class names (from the model's `names` metadata when present).
    pub names: Vec<String>,
    pub options: YoloOptions,
}

fn dims_of(f: &InferenceFact) -> Option<Vec<Option<i64>>> {
    if f.shape.is_open() {
        return None;
    }
    Some(
        f.shape
            .dims()
            .map(|d| d.concretize().and_then(|t| t.to_i64().ok()))
            .collect(),
    )
}

fn shape_text(d: &Option<Vec<Option<i64>>>) -> String {
    match d {
        None => "unknown".into(),
        Some(v) => format!(
            "[{}]",
            v.iter()
                .map(|x| x.map(|n| n.to_string()).unwrap_or_else(|| "?".into()))
                .collect::<Vec<_>>()
                .join(", ")
        ),
    }
}

/// Class names from Ultralytics' `names` metadata: `{0: 'person', 1: 'bicycle', ...}`.
fn parse_names(s: &str) -> Vec<String> {
    let mut out = Vec::new();
    let mut rest = s;
    while let Some(colon) = rest.find(':') {
        let after = rest[colon + 1..].trim_start();
        let Some(q) = after.chars().next().filter(|c| *c == '\'' || *c == '"') else {
            rest = &rest[colon + 1..];
            continue;
        };
        let body = &after[1..];
        let Some(end) = body.find(q) else {
            break;
        };
        out.push(body[..end].to_string());
        rest = &body[end + 1..];
    }
    out
}

impl YoloSegmenter {
    /// Load and check a YOLOv8-seg ONNX file.
    pub fn load(path: &Path, options: YoloOptions) -> Result<YoloSegmenter, YoloError> {
        let load_err = |m: String| YoloError::Load {
            path: path.to_path_buf(),
            message: m,
        };
        if !path.exists() {
            return Err(load_err("no such file".into()));
        }
        let mut model = tract_onnx::onnx()
            .model_for_path(path)
            .map_err(|e| load_err(format!("{e:#}")))?;
        let input_name = model
            .input_outlets()
            .ok()
            .and_then(|o| o.first().map(|o| model.node(o.node).name.clone()))
            .unwrap_or_else(|| "input".into());
        let in_fact = model
            .input_fact(0)
            .map_err(|e| load_err(format!("{e:#}")))?
            .clone();
        let dims = dims_of(&in_fact);
        let bad_input = || YoloError::InputShape {
            path: path.to_path_buf(),
            name: input_name.clone(),
            shape: shape_text(&dims),
        };
        let (h, w) = match &dims {
            Some(d) if d.len() == 4 => {
                if d[0].is_some_and(|n| n != 1) || d[1].is_some_and(|c| c != 3) {
                    return Err(bad_input());
                }
                let h = d[2].unwrap_or(640);
                let w = d[3].unwrap_or(640);
                if h < 32 || w < 32 {
                    return Err(bad_input());
                }
                (h as usize, w as usize)
            }
            None => (640, 640),
            Some(_) => return Err(bad_input()),
        };
        model
            .set_input_fact(0, f32::fact([1, 3, h, w]).into())
            .map_err(|e| load_err(format!("{e:#}")))?;
        let names = model
            .properties
            .get("onnx.metadata_props.names")
            .and_then(|t| {
                t.try_as_plain_ram()
                    .ok()
                    .and_then(|v| v.to_scalar::<String>().ok().map(|s| parse_names(s)))
            })
            .unwrap_or_default();
        let typed = model
            .into_optimized()
            .map_err(|e| load_err(format!("{e:#}")))?;
        let out_shapes: Vec<Vec<usize>> = (0..typed.outputs.len())
            .map(|i| {
                typed
                    .output_fact(i)
                    .ok()
                    .and_then(|f| f.shape.as_concrete().map(|s| s.to_vec()))
                    .unwrap_or_default()
            })
            .collect();
        let shapes_text = out_shapes
            .iter()
            .map(|s| format!("{s:?}"))
            .collect::<Vec<_>>()
            .join(", ");
        let bad_out = || YoloError::OutputShape {
            path: path.to_path_buf(),
            shapes: shapes_text.clone(),
        };
        let det = out_shapes
            .iter()
            .position(|s| s.len() == 3)
            .ok_or_else(bad_out)?;
        let pro = out_shapes
            .iter()
            .position(|s| s.len() == 4)
            .ok_or_else(bad_out)?;
        if out_shapes.len() != 2 || det != 0 || pro != 1 {
            return Err(bad_out());
        }
        let (d, p) = (&out_shapes[0], &out_shapes[1]);
        let mask_dim = p[1];
        if d[0] != 1 || p[0] != 1 || mask_dim == 0 || d[1] <= 4 + mask_dim || d[2] == 0 {
            return Err(bad_out());
        }
        let classes = d[1] - 4 - mask_dim;
        let model = typed
            .into_runnable()
            .map_err(|e| load_err(format!("{e:#}")))?;
        let names = if names.len() == classes {
            names
        } else {
            (0..classes).map(|i| format!("class{i}")).collect()
        };
        Ok(YoloSegmenter {
            path: path.to_path_buf(),
            model,
            input_hw: [h, w],
            classes,
            mask_dim,
            proto_hw: [p[2], p[3]],
            names,
            options,
        })
    }

    /// Number of classes the model scores.
    pub fn classes(&self) -> usize {
        self.classes
    }

    /// Letterbox geometry for an image: scale and (left, top) padding.
    fn letterbox_geometry(&self, w: u32, h: u32) -> (f64, f64, f64, u32, u32) {
        let [ih, iw] = self.input_hw;
        let r = (ih as f64 / h as f64).min(iw as f64 / w as f64);
        let nw = ((w as f64 * r).round() as u32).max(1);
        let nh = ((h as f64 * r).round() as u32).max(1);
        let left = ((iw as f64 - nw as f64) / 2.0 - 0.1).round().max(0.0);
        let top = ((ih as f64 - nh as f64) / 2.0 - 0.1).round().max(0.0);
        (r, left, top, nw, nh)
    }

    /// The model input for an image: letterboxed, RGB / 255, NCHW.
    fn input_tensor(&self, image: &RgbImage) -> Result<Tensor, YoloError> {
        let [ih, iw] = self.input_hw;
        let (_, left, top, nw, nh) = self.letterbox_geometry(image.width(), image.height());
        let resized = if (nw, nh) == (image.width(), image.height()) {
            image.clone()
        } else {
            image::imageops::resize(image, nw, nh, image::imageops::FilterType::Triangle)
        };
        let mut data = vec![114.0f32 / 255.0; 3 * ih * iw];
        let (left, top) = (left as usize, top as usize);
        for (x, y, p) in resized.enumerate_pixels() {
            let (xx, yy) = (x as usize + left, y as usize + top);
            if xx >= iw || yy >= ih {
                continue;
            }
            for c in 0..3 {
                data[c * ih * iw + yy * iw + xx] = p.0[c] as f32 / 255.0;
            }
        }
        tract_ndarray::Array4::from_shape_vec((1, 3, ih, iw), data)
            .map(|a| a.into_tensor())
            .map_err(|e| YoloError::Run {
                path: self.path.clone(),
                message: e.to_string(),
            })
    }

    /// Run the model and decode its detections.
    pub fn detect(&self, image: &RgbImage) -> Result<Vec<Detection>, YoloError> {
        let run_err = |m: String| YoloError::Run {
            path: self.path.clone(),
            message: m,
        };
        let input = self.input_tensor(image)?;
        let out = self
            .model
            .run(tvec!(input.into()))
            .map_err(|e| run_err(format!("{e:#}")))?;
        let det = out[0]
            .try_as_plain_ram()
            .and_then(|v| v.as_slice::<f32>())
            .map_err(|e| run_err(format!("output0: {e:#}")))?;
        let protos = out[1]
            .try_as_plain_ram()
            .and_then(|v| v.as_slice::<f32>())
            .map_err(|e| run_err(format!("protos: {e:#}")))?;
        Ok(self.decode(det, protos, image.width(), image.height()))
    }

    /// Decode raw outputs (`output0` and protos, row-major) for an image of `width` × `height`.
    pub fn decode(&self, det: &[f32], protos: &[f32], width: u32, height: u32) -> Vec<Detection> {
        let nc = self.classes;
        let nm = self.mask_dim;
        let channels = 4 + nc + nm;
        let n = det.len() / channels;
        let (r, left, top, _, _) = self.letterbox_geometry(width, height);
        let (w, h) = (width as f64, height as f64);
        // Candidates above the confidence threshold.
        let mut cands: Vec<(usize, usize, f32, BoxPx)> = Vec::new();
        for a in 0..n {
            let at = |c: usize| det[c * n + a];
            let (mut best, mut cls) = (f32::MIN, 0);
            for c in 0..nc {
                let s = at(4 + c);
                if s > best {
                    best = s;
                    cls = c;
                }
            }
            if best < self.options.confidence {
                continue;
            }
            let (cx, cy, bw, bh) = (at(0) as f64, at(1) as f64, at(2) as f64, at(3) as f64);
            let to_img = |x: f64, y: f64| {
                (
                    ((x - left) / r).clamp(0.0, w),
                    ((y - top) / r).clamp(0.0, h),
                )
            };
            let (x1, y1) = to_img(cx - bw / 2.0, cy - bh / 2.0);
            let (x2, y2) = to_img(cx + bw / 2.0, cy + bh / 2.0);
            if x2 - x1 < 1.0 || y2 - y1 < 1.0 {
                continue;
            }
            cands.push((a, cls, best, [x1, y1, x2, y2]));
        }
        cands.sort_by(|a, b| b.2.total_cmp(&a.2));
        // Per-class NMS.
        let mut kept: Vec<(usize, usize, f32, BoxPx)> = Vec::new();
        for c in cands {
            if kept.len() >= self.options.max_detections {
                break;
            }
            if kept
                .iter()
                .any(|k| k.1 == c.1 && box_iou(&k.3, &c.3) > self.options.iou as f64)
            {
                continue;
            }
            kept.push(c);
        }
        let [ph, pw] = self.proto_hw;
        let [ih, iw] = self.input_hw;
        let (sx, sy) = (pw as f64 / iw as f64, ph as f64 / ih as f64);
        kept.into_iter()
            .map(|(a, cls, score, bbox)| {
                let coeffs: Vec<f32> = (0..nm).map(|k| det[(4 + nc + k) * n + a]).collect();
                // Mask logits on the proto grid within the box (plus a cell for interpolation).
                let pxy = |x: f64, y: f64| ((x * r + left) * sx - 0.5, (y * r + top) * sy - 0.5);
                let (gx1, gy1) = pxy(bbox[0], bbox[1]);
                let (gx2, gy2) = pxy(bbox[2], bbox[3]);
                let gx1 = (gx1.floor() as i64 - 1).clamp(0, pw as i64 - 1) as usize;
                let gy1 = (gy1.floor() as i64 - 1).clamp(0, ph as i64 - 1) as usize;
                let gx2 = (gx2.ceil() as i64 + 1).clamp(0, pw as i64 - 1) as usize;
                let gy2 = (gy2.ceil() as i64 + 1).clamp(0, ph as i64 - 1) as usize;
                let (gw, gh) = (gx2 - gx1 + 1, gy2 - gy1 + 1);
                let mut logit = vec![0f32; gw * gh];
                for (k, c) in coeffs.iter().enumerate() {
                    if *c == 0.0 {
                        continue;
                    }
                    let plane = &protos[k * ph * pw..(k + 1) * ph * pw];
                    for gy in 0..gh {
                        let row = &plane[(gy + gy1) * pw + gx1..(gy + gy1) * pw + gx1 + gw];
                        for (l, p) in logit[gy * gw..(gy + 1) * gw].iter_mut().zip(row) {
                            *l += c * p;
                        }
                    }
                }
                let sample = |x: f64, y: f64| -> f32 {
                    let fx = (x - gx1 as f64).clamp(0.0, (gw - 1) as f64);
                    let fy = (y - gy1 as f64).clamp(0.0, (gh - 1) as f64);
                    let (x0, y0) = (fx.floor() as usize, fy.floor() as usize);
                    let (x1, y1) = ((x0 + 1).min(gw - 1), (y0 + 1).min(gh - 1));
                    let (tx, ty) = ((fx - x0 as f64) as f32, (fy - y0 as f64) as f32);
                    let a = logit[y0 * gw + x0] * (1.0 - tx) + logit[y0 * gw + x1] * tx;
                    let b = logit[y1 * gw + x0] * (1.0 - tx) + logit[y1 * gw + x1] * tx;
                    a * (1.0 - ty) + b * ty
                };
                let win = super::mask::box_window(&bbox, [width, height]);
                let mask = Mask::from_fn([width, height], win, |x, y| {
                    let (gx, gy) = pxy(x as f64 + 0.5, y as f64 + 0.5);
                    sample(gx, gy) > 0.0
                });
                Detection {
                    bbox_px: bbox,
                    class: cls,
                    score,
                    mask,
                }
            })
            .collect()
    }
}

impl Segmenter for YoloSegmenter {
    fn name(&self) -> &str {
        "yolov8-seg"
    }

    fn segment(&self, image: &RgbImage, roi: Option<&BoxPx>) -> Result<Segmentation, SegmentError> {
        let dets = self.detect(image)?;
        let mut instances: Vec<Instance> = dets
            .into_iter()
            .filter(|d| !d.mask.is_empty())
            .map(|d| Instance::new(d.mask, d.score, self.names.get(d.class).cloned()))
            .collect();
        if let Some(r) = roi {
            instances = restrict_to_roi(instances, r, 1);
        }
        Ok(Segmentation {
            instances,
            robot: None,
            table: None,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ultralytics_names_metadata() {
        assert_eq!(
            parse_names("{0: 'person', 1: \"bicycle\", 2: 'hair drier'}"),
            vec!["person", "bicycle", "hair drier"]
        );
        assert!(parse_names("").is_empty());
    }
}
