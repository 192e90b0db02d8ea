//! The YOLOv8-seg decoder on a tiny committed ONNX model with YOLOv8-seg's tensor layout
//! (core/tests/fixtures/gss/make_yolo_fixture.py writes it and the expected detections):
//! confidence filter, per-class NMS, letterbox mapping, masks from coefficients · protos cropped
//! to the box; a model with the wrong input shape is a clear error.
#![cfg(feature = "yolo")]

use rgmp::gss::yolo::{YoloError, YoloOptions, YoloSegmenter};
use rgmp::gss::{Mask, Segmenter};
use std::path::PathBuf;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures/gss")
        .join(name)
}

#[test]
fn fixture_outputs_decode_to_the_expected_boxes_and_masks() {
    let expected: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("yolo_tiny.json")).unwrap()).unwrap();
    let model = YoloSegmenter::load(&fixture("yolo_tiny.onnx"), YoloOptions::default()).unwrap();
    assert_eq!(model.classes(), 2);
    assert_eq!(
        model.names,
        vec!["can", "tissue"],
        "names from the ONNX metadata"
    );
    let image = image::RgbImage::from_pixel(640, 480, image::Rgb([90, 120, 150]));
    let dets = model.detect(&image).unwrap();
    let want = expected["detections"].as_array().unwrap();
    assert_eq!(
        dets.len(),
        want.len(),
        "NMS keeps {} of 5 anchors (one suppressed, one below the confidence): {dets:?}",
        want.len()
    );
    for (d, w) in dets.iter().zip(want) {
        let bbox: Vec<f64> = w["bbox_px"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        for k in 0..4 {
            assert!(
                (d.bbox_px[k] - bbox[k]).abs() < 1e-3,
                "{:?} vs {bbox:?}",
                d.bbox_px
            );
        }
        assert_eq!(d.class as u64, w["class"].as_u64().unwrap());
        assert!((d.score as f64 - w["score"].as_f64().unwrap()).abs() < 1e-6);
        let r: Vec<u32> = w["mask_rect"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap() as u32)
            .collect();
        let rect = Mask::from_fn([640, 480], [r[0], r[1], r[2], r[3]], |_, _| true);
        let iou = d.mask.iou(&rect);
        assert!(
            iou > 0.95,
            "mask of anchor {} has IoU {iou:.3} with {r:?}: {:?}",
            w["anchor"],
            d.mask
        );
        // cropped to its box
        let b = d.mask.bbox_px();
        assert!(b[0] >= d.bbox_px[0].floor() && b[2] <= d.bbox_px[2].ceil());
    }
    // Stricter thresholds drop detections; the same model as a segmenter gives instances.
    let strict = YoloSegmenter::load(
        &fixture("yolo_tiny.onnx"),
        YoloOptions {
            confidence: 0.75,
            ..YoloOptions::default()
        },
    )
    .unwrap();
    assert_eq!(strict.detect(&image).unwrap().len(), 1);
    let seg = model.segment(&image, None).unwrap();
    assert_eq!(seg.instances.len(), 3);
    assert_eq!(seg.instances[0].class.as_deref(), Some("can"));
    // Agnostic of the image size: a 1280×960 image maps to boxes twice as large.
    let big = image::RgbImage::from_pixel(1280, 960, image::Rgb([90, 120, 150]));
    let d2 = model.detect(&big).unwrap();
    for k in 0..4 {
        assert!((d2[0].bbox_px[k] - 2.0 * dets[0].bbox_px[k]).abs() < 1e-3);
    }
}

#[test]
fn wrong_input_shape_is_a_clear_error() {
    match YoloSegmenter::load(&fixture("yolo_bad_input.onnx"), YoloOptions::default()) {
        Err(e @ YoloError::InputShape { .. }) => {
            let msg = e.to_string();
            assert!(msg.contains("yolo_bad_input.onnx"), "{msg}");
            assert!(msg.contains("[1, 1, 320, 320]"), "{msg}");
            assert!(msg.contains("[1, 3, H, W]"), "{msg}");
        }
        other => panic!("expected an input-shape error, got {other:?}"),
    }
    // Not a model at all.
    let err = YoloSegmenter::load(&fixture("yolo_tiny.json"), YoloOptions::default()).unwrap_err();
    assert!(matches!(err, YoloError::Load { .. }), "{err}");
    assert!(err.to_string().contains("yolo_tiny.json"));
    let err = YoloSegmenter::load(&fixture("missing.onnx"), YoloOptions::default()).unwrap_err();
    assert!(err.to_string().contains("no such file"));
}
