//! Reads a labelled dataset folder back (the layout [`super::dataset`] writes): the camera
//! and trolley files, and every image of `annotations.json` as [`ImageLabels`] in the
//! project's pixel-centre coordinates, so that an evaluation can score the runtime's
//! perception on the same held-out folders the training scripts score PyTorch on.
//!
//! Only what an evaluation needs is read back: boxes, keypoints with their visibility,
//! the visible fraction, the pose and viewing-ray yaw, and each image's camera mount.
//! Trolleys the writer left unlabelled (too small to detect) are not in the file, so they
//! are not in the labels either.
use super::labels::{ImageLabels, KeypointLabel, TrolleyLabel, VisibilityLevel};
use hpps::camera::{CameraMount, CameraSetup};
use hpps::error::{Error, Result};
use hpps::pose::Pose2;
use hpps::trolley::TrolleyModel;
use serde::Deserialize;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// One image of a dataset with its truth.
#[derive(Clone, Debug)]
pub struct LabelledImage {
    /// The image file.
    pub path: PathBuf,
    /// `train`, `val` or `test`.
    pub split: String,
    /// The camera mount the image was rendered with (it differs from the folder's
    /// `camera.toml` only with mount jitter).
    pub mount: CameraMount,
    /// The labelled trolleys, in the file's order.
    pub labels: ImageLabels,
}

/// A dataset folder read back.
#[derive(Clone, Debug)]
pub struct LabelledDataset {
    /// `camera.toml`.
    pub setup: CameraSetup,
    /// `trolley.toml`.
    pub model: TrolleyModel,
    /// The images, in `annotations.json`'s order.
    pub images: Vec<LabelledImage>,
}

#[derive(Deserialize)]
struct Coco {
    images: Vec<CocoImage>,
    annotations: Vec<CocoTrolley>,
}

#[derive(Deserialize)]
struct CocoImage {
    id: u64,
    file_name: String,
    width: u32,
    height: u32,
    #[serde(default)]
    split: Option<String>,
    mount: CameraMount,
}

#[derive(Deserialize)]
struct CocoTrolley {
    image_id: u64,
    category_id: u32,
    bbox: Option<[f64; 4]>,
    bbox_full: Option<[f64; 4]>,
    keypoints_projected: Vec<[f64; 4]>,
    visible_fraction: f64,
    #[serde(default)]
    area: u64,
    #[serde(default)]
    full_pixels: u64,
    pose_base: Pose2,
    pose_world: Pose2,
    yaw_relative: f64,
    centre_cam: [f64; 3],
    #[serde(default)]
    trolley_index: usize,
}

/// A COCO `[x, y, w, h]` box in pixel edges as the project's `[x0, y0, x1, y1]` in pixel centres.
fn from_coco_box(b: [f64; 4]) -> [f64; 4] {
    [b[0] - 0.5, b[1] - 0.5, b[0] - 0.5 + b[2], b[1] - 0.5 + b[3]]
}

/// Reads `dir` (an `hpps synth --count N` folder); `split` keeps the images of that split
/// only (`None`: all). Errors name the file and the image or annotation at fault.
pub fn load_dataset(dir: &Path, split: Option<&str>) -> Result<LabelledDataset> {
    let setup = CameraSetup::load(&dir.join("camera.toml"))?;
    let model = TrolleyModel::load(&dir.join("trolley.toml"))?;
    let path = dir.join("annotations.json");
    let text = std::fs::read_to_string(&path).map_err(|source| Error::Io { path: path.clone(), source })?;
    let parse = |msg: String| Error::Parse { path: path.clone(), msg };
    let coco: Coco = serde_json::from_str(&text).map_err(|e| parse(e.to_string()))?;
    let mut by_image: BTreeMap<u64, Vec<TrolleyLabel>> = BTreeMap::new();
    for (i, a) in coco.annotations.iter().enumerate() {
        let what = |m: String| parse(format!("annotation {i} (image {}): {m}", a.image_id));
        if a.keypoints_projected.len() != model.len() {
            return Err(what(format!(
                "{} keypoints, but trolley.toml has {}",
                a.keypoints_projected.len(),
                model.len()
            )));
        }
        if !(0.0..=1.0).contains(&a.visible_fraction) {
            return Err(what(format!("visible_fraction {} is not in [0, 1]", a.visible_fraction)));
        }
        let occupied = match a.category_id {
            1 => false,
            2 => true,
            c => return Err(what(format!("category_id {c}: expected 1 (idle) or 2 (occupied)"))),
        };
        let keypoints = a
            .keypoints_projected
            .iter()
            .zip(&model.keypoints)
            .map(|(k, m)| KeypointLabel {
                name: m.name.clone(),
                u: k[0] - 0.5,
                v: k[1] - 0.5,
                depth: k[2],
                visibility: k[3].clamp(0.0, 2.0) as u8,
            })
            .collect();
        by_image.entry(a.image_id).or_default().push(TrolleyLabel {
            index: a.trolley_index,
            occupied,
            pose_base: a.pose_base,
            pose_world: a.pose_world,
            yaw_relative: a.yaw_relative,
            centre_cam: a.centre_cam,
            keypoints,
            bbox_visible: a.bbox.map(from_coco_box),
            bbox_full: a.bbox_full.map(from_coco_box),
            visible_pixels: a.area,
            full_pixels: a.full_pixels,
            visible_fraction: a.visible_fraction,
            visibility_level: VisibilityLevel::of(a.visible_fraction),
            labelled: true,
        });
    }
    let known: std::collections::BTreeSet<u64> = coco.images.iter().map(|im| im.id).collect();
    if let Some(id) = by_image.keys().find(|id| !known.contains(id)) {
        return Err(parse(format!("an annotation refers to image {id}, which is not in \"images\"")));
    }
    let mut images = vec![];
    for im in coco.images {
        let im_split = im.split.unwrap_or_else(|| "test".into());
        if split.is_some_and(|s| s != im_split) {
            continue;
        }
        let trolleys = by_image.remove(&im.id).unwrap_or_default();
        let idle_count = trolleys.iter().filter(|t| !t.occupied).count();
        let labels = ImageLabels {
            width: im.width,
            height: im.height,
            robot_pose: Pose2::IDENTITY,
            trolley_count: trolleys.len(),
            idle_count,
            occupied_count: trolleys.len() - idle_count,
            trolleys,
        };
        images.push(LabelledImage {
            path: dir.join(&im.file_name),
            split: im_split,
            mount: im.mount,
            labels,
        });
    }
    Ok(LabelledDataset { setup, model, images })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::synth::{write_dataset, SynthConfig};

    fn tmp(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("hpps-load-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        d
    }

    #[test]
    fn a_written_dataset_reads_back_as_the_labels_that_made_it() {
        let dir = tmp("roundtrip");
        let cfg = SynthConfig { mount_jitter: 1.0, ..SynthConfig::default() };
        write_dataset(&cfg, &dir, 3, 5, false, &mut |_, _| {}).unwrap();
        let d = load_dataset(&dir, None).unwrap();
        assert_eq!(d.images.len(), 3);
        for (i, im) in d.images.iter().enumerate() {
            let cfg_i = cfg.for_image(5, i);
            let scene = crate::synth::Scene::random(&cfg_i, crate::synth::dataset::image_seed(5, i));
            let truth = crate::synth::render(&cfg_i, &scene, &Pose2::IDENTITY).labels;
            assert_eq!(im.mount, cfg_i.setup.mount, "image {i}: the jittered mount");
            let labelled: Vec<&TrolleyLabel> = truth.trolleys.iter().filter(|t| t.labelled).collect();
            assert_eq!(im.labels.trolleys.len(), labelled.len());
            for (a, b) in im.labels.trolleys.iter().zip(labelled) {
                assert_eq!(a.occupied, b.occupied);
                for (x, y) in a.bbox_visible.unwrap().iter().zip(b.bbox_visible.unwrap()) {
                    assert!(
                        (x - y).abs() < 1e-6,
                        "image {i}: visible box {:?} vs {:?}",
                        a.bbox_visible,
                        b.bbox_visible
                    );
                }
                for (ka, kb) in a.keypoints.iter().zip(&b.keypoints) {
                    assert_eq!(ka.visibility, kb.visibility);
                    assert!((ka.u - kb.u).abs() < 1e-6 && (ka.v - kb.v).abs() < 1e-6);
                }
                assert!((a.yaw_relative - b.yaw_relative).abs() < 1e-6);
                assert!((a.pose_base.x - b.pose_base.x).abs() < 1e-6);
                assert_eq!(a.visibility_level, b.visibility_level);
            }
        }
        let test_only = load_dataset(&dir, Some("test")).unwrap();
        assert!(test_only.images.iter().all(|im| im.split == "test"));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_bad_annotation_is_named_with_its_file_and_index() {
        let dir = tmp("bad");
        write_dataset(&SynthConfig::default(), &dir, 2, 7, false, &mut |_, _| {}).unwrap();
        let p = dir.join("annotations.json");
        let mut v: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
        let anns = v["annotations"].as_array_mut().unwrap();
        assert!(!anns.is_empty());
        anns[0]["category_id"] = serde_json::json!(7);
        std::fs::write(&p, v.to_string()).unwrap();
        let e = load_dataset(&dir, None).unwrap_err().to_string();
        assert!(e.contains("annotations.json") && e.contains("annotation 0") && e.contains("category_id 7"), "{e}");
        std::fs::write(&p, "{\"images\": []}").unwrap();
        let e = load_dataset(&dir, None).unwrap_err().to_string();
        assert!(e.contains("annotations.json") && e.contains("missing field `annotations`"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
