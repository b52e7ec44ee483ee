//! A simulated object detector standing in for the deployed open-vocabulary detector (thesis
//! §C.3: trained on simulator semantic masks, deployed with YOLOE). It reads the rendered instance
//! mask and reports boxes, labels and confidences through a noise model: misses, false positives,
//! and confusion between similar categories.

use serde::{Deserialize, Serialize};

use crate::rng::Rng;
use crate::world::World;

/// Noise model of the detector (`[detector]` of the sim config).
#[derive(Debug, Clone, PartialEq, Deserialize, Serialize)]
#[serde(deny_unknown_fields, default)]
pub struct DetectorConfig {
    /// Probability that a visible object is not reported.
    pub miss_rate: f64,
    /// Probability per frame of one spurious detection.
    pub false_positive_rate: f64,
    /// Probability that a reported object gets a similar category's label.
    pub confusion_rate: f64,
    /// Objects with fewer visible pixels are never detected.
    pub min_pixels: u32,
    /// Mean and spread of true detections' confidence.
    pub confidence_mean: f64,
    pub confidence_sd: f64,
}

impl Default for DetectorConfig {
    fn default() -> Self {
        Self {
            miss_rate: 0.1,
            false_positive_rate: 0.05,
            confusion_rate: 0.05,
            min_pixels: 150,
            confidence_mean: 0.8,
            confidence_sd: 0.1,
        }
    }
}

/// Categories a detector mixes up.
const CONFUSABLE: &[&[&str]] = &[
    &["chair", "stool", "armchair"],
    &["sofa", "couch", "armchair"],
    &["table", "desk", "dining table", "coffee table"],
    &["cabinet", "chest of drawers", "dresser", "nightstand"],
    &["shelf", "bookshelf"],
    &["tv", "monitor", "picture"],
    &["cup", "bottle", "vase"],
    &["pillow", "cushion"],
    &["oven", "stove", "dishwasher"],
];

/// Labels a detection of `category` may be confused with.
pub fn confusions(category: &str) -> Vec<&'static str> {
    CONFUSABLE
        .iter()
        .filter(|g| g.contains(&category))
        .flat_map(|g| g.iter().copied())
        .filter(|c| *c != category)
        .collect()
}

/// One simulated detection (image coordinates, exclusive right/bottom).
#[derive(Debug, Clone, PartialEq)]
pub struct SimDetection {
    pub label: String,
    /// Instance id in the mask (0 for a false positive).
    pub instance_id: u16,
    /// Ground-truth category (None for a false positive), for metrics and tests only.
    pub truth: Option<String>,
    pub confidence: f32,
    pub bbox: [u32; 4],
    pub pixels: u32,
}

/// Detections of one frame from its instance mask.
pub fn detect(
    world: &World,
    instances: &[u16],
    width: usize,
    height: usize,
    cfg: &DetectorConfig,
    rng: &mut Rng,
) -> Vec<SimDetection> {
    // Per instance: pixel count and bounding box.
    let mut seen: Vec<(u16, u32, [u32; 4])> = Vec::new();
    let mut slot = vec![usize::MAX; world.objects.len() + 1];
    for v in 0..height {
        for u in 0..width {
            let id = instances[v * width + u];
            if id == 0 || id as usize >= slot.len() {
                continue;
            }
            let k = slot[id as usize];
            if k == usize::MAX {
                slot[id as usize] = seen.len();
                seen.push((id, 1, [u as u32, v as u32, u as u32 + 1, v as u32 + 1]));
            } else {
                let e = &mut seen[k];
                e.1 += 1;
                e.2 = [
                    e.2[0].min(u as u32),
                    e.2[1].min(v as u32),
                    e.2[2].max(u as u32 + 1),
                    e.2[3].max(v as u32 + 1),
                ];
            }
        }
    }
    seen.sort_by_key(|e| e.0);
    let mut out = Vec::new();
    for (id, pixels, bbox) in seen {
        if pixels < cfg.min_pixels || rng.chance(cfg.miss_rate) {
            continue;
        }
        let truth = world.objects[id as usize - 1].category.clone();
        let mut label = truth.clone();
        if rng.chance(cfg.confusion_rate) {
            let alts = confusions(&truth);
            if !alts.is_empty() {
                label = alts[rng.range_usize(0, alts.len() - 1)].to_owned();
            }
        }
        let confidence =
            (cfg.confidence_mean + cfg.confidence_sd * rng.normal()).clamp(0.3, 0.99) as f32;
        out.push(SimDetection {
            label,
            instance_id: id,
            truth: Some(truth),
            confidence,
            bbox,
            pixels,
        });
    }
    if rng.chance(cfg.false_positive_rate) && width > 40 && height > 40 {
        let kinds = crate::world::catalogue::KINDS;
        let label = kinds[rng.range_usize(0, kinds.len() - 1)].name.to_owned();
        let (w, h) = (
            rng.range_usize(20, width / 4) as u32,
            rng.range_usize(20, height / 4) as u32,
        );
        let (x0, y0) = (
            rng.range_usize(0, width - w as usize) as u32,
            rng.range_usize(0, height - h as usize) as u32,
        );
        let confidence = rng.range_f64(0.3, 0.6) as f32;
        out.push(SimDetection {
            label,
            instance_id: 0,
            truth: None,
            confidence,
            bbox: [x0, y0, x0 + w, y0 + h],
            pixels: 0,
        });
    }
    out
}
