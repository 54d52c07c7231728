//! Average precision of detections, COCO-style: detections matched to ground
//! truth greedily by score at an IoU threshold, precision made monotone, and
//! sampled at 101 recall points.

use crate::detect::iou;

/// Detections and ground truth of one image.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ImageBoxes {
    /// Ground-truth boxes.
    pub truth: Vec<[f64; 4]>,
    /// Detections with their scores.
    pub detections: Vec<([f64; 4], f64)>,
}

/// Every detection in decreasing score with whether it matched a free
/// ground-truth box at `iou_min` (greedy, best overlap first), and the
/// number of ground-truth boxes.
fn matches(images: &[ImageBoxes], iou_min: f64) -> (usize, Vec<(f64, bool)>) {
    let total: usize = images.iter().map(|i| i.truth.len()).sum();
    // (score, image, detection) in decreasing score.
    let mut order: Vec<(f64, usize, usize)> = Vec::new();
    for (ii, im) in images.iter().enumerate() {
        for (di, d) in im.detections.iter().enumerate() {
            order.push((d.1, ii, di));
        }
    }
    order.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
    let mut taken: Vec<Vec<bool>> = images.iter().map(|i| vec![false; i.truth.len()]).collect();
    let mut out = Vec::with_capacity(order.len());
    for &(score, ii, di) in &order {
        let d = images[ii].detections[di].0;
        let mut best: Option<(usize, f64)> = None;
        for (ti, t) in images[ii].truth.iter().enumerate() {
            let o = iou(&d, t);
            if !taken[ii][ti] && o >= iou_min && best.is_none_or(|b| o > b.1) {
                best = Some((ti, o));
            }
        }
        if let Some((ti, _)) = best {
            taken[ii][ti] = true;
        }
        out.push((score, best.is_some()));
    }
    (total, out)
}

/// AP at one IoU threshold; `None` when there is no ground truth at all.
pub fn average_precision(images: &[ImageBoxes], iou_min: f64) -> Option<f64> {
    let (total, m) = matches(images, iou_min);
    if total == 0 {
        return None;
    }
    let (mut tp, mut fp) = (0usize, 0usize);
    let mut curve: Vec<(f64, f64)> = Vec::with_capacity(m.len());
    for &(_, hit) in &m {
        if hit {
            tp += 1;
        } else {
            fp += 1;
        }
        curve.push((tp as f64 / total as f64, tp as f64 / (tp + fp) as f64));
    }
    // Monotone precision envelope, then 101 recall samples.
    for i in (0..curve.len().saturating_sub(1)).rev() {
        curve[i].1 = curve[i].1.max(curve[i + 1].1);
    }
    let mut sum = 0.0;
    for k in 0..=100 {
        let r = k as f64 / 100.0;
        let p = curve.iter().find(|c| c.0 >= r - 1e-12).map_or(0.0, |c| c.1);
        sum += p;
    }
    Some(sum / 101.0)
}

/// Precision and recall of the detections scoring at least `min_score`, at
/// IoU `iou_min`; `None` without ground truth or without such detections.
pub fn precision_recall_at(images: &[ImageBoxes], iou_min: f64, min_score: f64) -> Option<(f64, f64)> {
    let (total, m) = matches(images, iou_min);
    let kept: Vec<bool> = m.iter().filter(|x| x.0 >= min_score).map(|x| x.1).collect();
    if total == 0 || kept.is_empty() {
        return None;
    }
    let tp = kept.iter().filter(|&&h| h).count() as f64;
    Some((tp / kept.len() as f64, tp / total as f64))
}

/// AP50 and AP50:95 (the mean over IoU 0.50, 0.55, …, 0.95).
pub fn ap50_and_ap50_95(images: &[ImageBoxes]) -> Option<(f64, f64)> {
    let ap50 = average_precision(images, 0.5)?;
    let mut s = 0.0;
    for k in 0..10 {
        s += average_precision(images, 0.5 + 0.05 * k as f64)?;
    }
    Some((ap50, s / 10.0))
}
