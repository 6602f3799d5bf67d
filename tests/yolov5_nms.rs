//! YOLOv5 NMS on the host: thresholds are strict, confidence is obj x best class, NMS is
//! per class (same as ultralytics' class-offset trick), max_det truncates, and boxes map back
//! through the letterbox and are clipped to the image.
mod common;

use common::Rng;
use hpps_cli::models::nms::{iou, nms, nms_rows, Detection, NmsConfig};
use hpps_cli::runtime::preprocess::Letterbox;
use hpps_cli::runtime::HostTensor;

/// A pred row: centre, size, objectness, class scores.
fn row(cx: f32, cy: f32, w: f32, h: f32, obj: f32, cls: &[f32]) -> Vec<f32> {
    let mut r = vec![cx, cy, w, h, obj];
    r.extend_from_slice(cls);
    r
}

#[test]
fn thresholds_are_strict_and_confidence_is_obj_times_best_class() {
    let rows: Vec<f32> = [
        row(50.0, 50.0, 20.0, 20.0, 0.25, &[1.0, 0.0]),  // obj not > 0.25
        row(150.0, 50.0, 20.0, 20.0, 0.5, &[0.5, 0.4]),  // 0.25: not > 0.25
        row(250.0, 50.0, 20.0, 20.0, 0.9, &[0.2, 0.8]),  // class 1, 0.72
        row(350.0, 50.0, 10.0, 30.0, 0.6, &[0.7, 0.65]), // class 0, 0.42
    ]
    .concat();
    let d = nms_rows(&rows, 7, &NmsConfig::default());
    assert_eq!(d.len(), 2, "{d:?}");
    assert_eq!((d[0].class, d[1].class), (1, 0));
    assert!((d[0].conf - 0.72).abs() < 1e-6 && (d[1].conf - 0.42).abs() < 1e-6);
    assert_eq!((d[1].x0, d[1].y0, d[1].x1, d[1].y1), (345.0, 35.0, 355.0, 65.0));
}

#[test]
fn suppression_is_per_class_unless_agnostic() {
    // Two boxes of 100x100 shifted by 10 px: IoU = 90*100 / (2*10000 - 9000) = 0.818.
    let a = row(100.0, 100.0, 100.0, 100.0, 0.9, &[0.9, 0.1]);
    let b = row(110.0, 100.0, 100.0, 100.0, 0.8, &[0.9, 0.1]);
    let b_other = row(110.0, 100.0, 100.0, 100.0, 0.8, &[0.1, 0.9]);
    // Shifted by 40 px: IoU = 60/140 = 0.4286 < 0.45, both kept.
    let c = row(140.0, 100.0, 100.0, 100.0, 0.8, &[0.9, 0.1]);
    let cfg = NmsConfig::default();
    assert_eq!(nms_rows(&[a.clone(), b.clone()].concat(), 7, &cfg).len(), 1);
    assert_eq!(nms_rows(&[a.clone(), b_other.clone()].concat(), 7, &cfg).len(), 2);
    assert_eq!(nms_rows(&[a.clone(), c.clone()].concat(), 7, &cfg).len(), 2);
    let agn = NmsConfig { agnostic: true, ..cfg };
    assert_eq!(nms_rows(&[a.clone(), b_other].concat(), 7, &agn).len(), 1);
    // A looser IoU threshold keeps the 0.818 pair.
    assert_eq!(nms_rows(&[a, b].concat(), 7, &NmsConfig { iou: 0.85, ..cfg }).len(), 2);
}

/// ultralytics' formulation: sort all candidates, offset boxes by class * 7680, one greedy NMS.
fn offset_trick(rows: &[f32], no: usize, cfg: &NmsConfig) -> Vec<Detection> {
    let mut c = vec![];
    for r in rows.chunks_exact(no) {
        if r[4] <= cfg.conf {
            continue;
        }
        let (mut best, mut score) = (0, r[5]);
        for k in 1..no - 5 {
            if r[5 + k] > score {
                (best, score) = (k, r[5 + k]);
            }
        }
        let conf = score * r[4];
        if conf > cfg.conf {
            c.push(Detection {
                x0: r[0] - r[2] / 2.0,
                y0: r[1] - r[3] / 2.0,
                x1: r[0] + r[2] / 2.0,
                y1: r[1] + r[3] / 2.0,
                conf,
                class: best,
            });
        }
    }
    c.sort_by(|a, b| b.conf.total_cmp(&a.conf));
    let shift = |d: &Detection| {
        let o = d.class as f32 * 7680.0;
        Detection { x0: d.x0 + o, x1: d.x1 + o, y0: d.y0 + o, y1: d.y1 + o, ..*d }
    };
    let mut kept: Vec<Detection> = vec![];
    for d in c {
        if kept.iter().all(|k| iou(&shift(k), &shift(&d)) <= cfg.iou as f64) {
            kept.push(d);
        }
    }
    kept.truncate(cfg.max_det);
    kept
}

#[test]
fn per_class_nms_equals_the_class_offset_trick_on_random_predictions() {
    let mut rng = Rng::new(42);
    for trial in 0..20 {
        let (n, nc) = (1500, 1 + trial % 4);
        let no = 5 + nc;
        let mut rows = vec![];
        for _ in 0..n {
            let (cx, cy) = (320.0 + 300.0 * rng.sym(), 320.0 + 300.0 * rng.sym());
            let (w, h) = (10.0 + 60.0 * (rng.sym() + 1.0), 10.0 + 60.0 * (rng.sym() + 1.0));
            rows.extend([cx, cy, w, h, 0.5 + 0.5 * rng.sym()]);
            rows.extend((0..nc).map(|_| 0.5 + 0.5 * rng.sym()));
        }
        let cfg = NmsConfig { max_det: 100 + trial * 10, ..NmsConfig::default() };
        let got = nms_rows(&rows, no, &cfg);
        let want = offset_trick(&rows, no, &cfg);
        assert!(got.len() > 20, "trial {trial}: only {} boxes", got.len());
        assert_eq!(got, want, "trial {trial}");
        assert!(got.windows(2).all(|p| p[0].conf >= p[1].conf));
    }
}

#[test]
fn max_det_keeps_the_most_confident_and_batches_are_separate() {
    let mut rows = vec![];
    for i in 0..10 {
        rows.extend(row(30.0 * i as f32, 10.0, 10.0, 10.0, 0.5 + 0.04 * i as f32, &[1.0]));
    }
    let mut data = rows.clone();
    data.extend(row(5.0, 5.0, 4.0, 4.0, 0.1, &[1.0]).iter().cycle().take(rows.len()).copied());
    let pred = HostTensor::new(vec![2, 10, 6], data);
    let out = nms(&pred, &NmsConfig { max_det: 3, ..NmsConfig::default() }).unwrap();
    assert_eq!(out.len(), 2);
    assert_eq!(out[0].iter().map(|d| d.x0).collect::<Vec<_>>(), [265.0, 235.0, 205.0]);
    assert!(out[1].is_empty());
}

#[test]
fn bad_predictions_and_thresholds_are_errors() {
    let e = nms(&HostTensor::zeros(vec![2, 5]), &NmsConfig::default()).unwrap_err().to_string();
    assert!(e.contains("pred [N, A, 5 + classes]") && e.contains("[2, 5]"), "{e}");
    assert!(nms(&HostTensor::zeros(vec![1, 4, 5]), &NmsConfig::default()).is_err(), "no class column");
    let p = HostTensor::zeros(vec![1, 4, 7]);
    assert!(nms(&p, &NmsConfig { conf: 2.0, ..NmsConfig::default() })
        .unwrap_err()
        .to_string()
        .contains("confidence threshold 2"));
    assert!(nms(&p, &NmsConfig { iou: f32::NAN, ..NmsConfig::default() }).is_err());
    assert!(nms(&p, &NmsConfig { max_det: 0, ..NmsConfig::default() }).is_err());
    assert_eq!(nms(&HostTensor::zeros(vec![2, 0, 7]), &NmsConfig::default()).unwrap().len(), 2);
}

#[test]
fn boxes_map_back_through_the_letterbox_and_are_clipped() {
    // 1280x720 into 640x640: ratio 0.5, 140 rows of padding on top.
    let lb = Letterbox::fit(1280, 720, 640, 640);
    let d = Detection {
        x0: 100.0,
        y0: 150.0,
        x1: 300.0,
        y1: 400.0,
        conf: 0.9,
        class: 1,
    };
    let o = d.unletterbox(&lb, 1280, 720);
    assert_eq!((o.x0, o.y0, o.x1, o.y1, o.conf, o.class), (200.0, 20.0, 600.0, 520.0, 0.9, 1));
    // Parts in the padding or past the image edge are clipped.
    let d = Detection {
        x0: -8.0,
        y0: 100.0,
        x1: 650.0,
        y1: 520.0,
        conf: 0.5,
        class: 0,
    };
    let o = d.unletterbox(&lb, 1280, 720);
    assert_eq!((o.x0, o.y0, o.x1, o.y1), (0.0, 0.0, 1280.0, 720.0));
    // Left padding: a tall 480x960 image into 640x640 has ratio 2/3 and 160 px on the left.
    let lb = Letterbox::fit(480, 960, 640, 640);
    assert_eq!((lb.left, lb.top), (160, 0));
    let o = Detection {
        x0: 160.0,
        y0: 0.0,
        x1: 480.0,
        y1: 320.0,
        conf: 0.3,
        class: 0,
    }
    .unletterbox(&lb, 480, 960);
    assert!((o.x0 - 0.0).abs() < 1e-4 && (o.x1 - 480.0).abs() < 1e-3 && (o.y1 - 480.0).abs() < 1e-3, "{o:?}");
}
