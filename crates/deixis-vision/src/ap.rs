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

/// COCO's sizes of boxes, by area in the photo's pixels: small below 32²,
/// medium to 96², large above.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Size {
    /// Below 32 × 32 px.
    Small,
    /// 32 × 32 to 96 × 96 px.
    Medium,
    /// Above 96 × 96 px.
    Large,
}

impl Size {
    /// Every size, small first.
    pub const ALL: [Size; 3] = [Size::Small, Size::Medium, Size::Large];

    /// Its name.
    pub fn name(self) -> &'static str {
        match self {
            Size::Small => "small",
            Size::Medium => "medium",
            Size::Large => "large",
        }
    }

    /// Whether a box of `area` px² is of this size.
    pub fn holds(self, area: f64) -> bool {
        match self {
            Size::Small => area < 32.0 * 32.0,
            Size::Medium => (32.0 * 32.0..=96.0 * 96.0).contains(&area),
            Size::Large => area > 96.0 * 96.0,
        }
    }

    /// The size of box `b`.
    pub fn of(b: &[f64; 4]) -> Size {
        let area = (b[2] - b[0]).max(0.0) * (b[3] - b[1]).max(0.0);
        Size::ALL.into_iter().find(|s| s.holds(area)).unwrap_or(Size::Large)
    }
}

fn area(b: &[f64; 4]) -> f64 {
    (b[2] - b[0]).max(0.0) * (b[3] - b[1]).max(0.0)
}

/// Every detection in decreasing score with whether it matched a free
/// ground-truth box at `iou_min` (greedy, best overlap first), and the
/// number of ground-truth boxes. With a `size`, as COCO does: truth of
/// other sizes is ignored (not counted, and a detection matched to it only
/// is left out), as is an unmatched detection of another size.
fn matches(images: &[ImageBoxes], iou_min: f64, size: Option<Size>) -> (usize, Vec<(f64, bool)>) {
    let counts = |b: &[f64; 4]| size.is_none_or(|s| s.holds(area(b)));
    let total: usize = images
        .iter()
        .map(|i| i.truth.iter().filter(|t| counts(t)).count())
        .sum();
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
        // The best free truth that counts, else the best free ignored one.
        let mut best: Option<(usize, f64)> = None;
        let mut best_ignored: Option<(usize, f64)> = None;
        for (ti, t) in images[ii].truth.iter().enumerate() {
            let o = iou(&d, t);
            if taken[ii][ti] || o < iou_min {
                continue;
            }
            let slot = if counts(t) { &mut best } else { &mut best_ignored };
            if slot.is_none_or(|b| o > b.1) {
                *slot = Some((ti, o));
            }
        }
        match (best, best_ignored) {
            (Some((ti, _)), _) => {
                taken[ii][ti] = true;
                out.push((score, true));
            }
            (None, Some((ti, _))) => taken[ii][ti] = true,
            (None, None) => {
                if counts(&d) {
                    out.push((score, false));
                }
            }
        }
    }
    (total, out)
}

/// AP at one IoU threshold; `None` when there is no ground truth at all.
pub fn average_precision(images: &[ImageBoxes], iou_min: f64) -> Option<f64> {
    average_precision_of(images, iou_min, None)
}

/// AP at one IoU threshold over the boxes of one `size` (COCO's APs, APm,
/// APl), or of all; `None` when there is no such ground truth.
pub fn average_precision_of(images: &[ImageBoxes], iou_min: f64, size: Option<Size>) -> Option<f64> {
    let (total, m) = matches(images, iou_min, size);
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
    let (total, m) = matches(images, iou_min, None);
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

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn sizes_follow_coco() {
        assert_eq!(Size::of(&[0.0, 0.0, 31.0, 33.0]), Size::Small);
        assert_eq!(Size::of(&[0.0, 0.0, 32.0, 32.0]), Size::Medium);
        assert_eq!(Size::of(&[0.0, 0.0, 96.0, 96.0]), Size::Medium);
        assert_eq!(Size::of(&[0.0, 0.0, 97.0, 96.0]), Size::Large);
    }

    /// One small and one large window; the small one found, the large one
    /// missed, and a stray large detection.
    fn scene() -> Vec<ImageBoxes> {
        vec![ImageBoxes {
            truth: vec![[0.0, 0.0, 10.0, 10.0], [100.0, 100.0, 300.0, 300.0]],
            detections: vec![([0.0, 0.0, 10.0, 10.0], 0.9), ([400.0, 400.0, 600.0, 600.0], 0.8)],
        }]
    }

    #[test]
    fn by_size_the_other_sizes_are_ignored() {
        let s = scene();
        // Small: one window, found first: AP 1 (the large stray is ignored).
        assert_eq!(average_precision_of(&s, 0.5, Some(Size::Small)), Some(1.0));
        // Large: one window, never found.
        assert_eq!(average_precision_of(&s, 0.5, Some(Size::Large)), Some(0.0));
        // Medium: no window of that size.
        assert_eq!(average_precision_of(&s, 0.5, Some(Size::Medium)), None);
        // All: half the windows found at precision 1, then none.
        let all = average_precision(&s, 0.5).unwrap();
        assert!((all - 51.0 / 101.0).abs() < 1e-12, "{all}");
        assert_eq!(average_precision_of(&s, 0.5, None), Some(all));
    }

    #[test]
    fn a_detection_of_an_ignored_window_is_left_out() {
        let mut s = scene();
        s[0].detections.push(([100.0, 100.0, 300.0, 300.0], 0.5));
        // Large: the stray (0.8) before the hit (0.5): precision 0.5 at
        // recall 1; the small window's detection is not counted.
        assert_eq!(average_precision_of(&s, 0.5, Some(Size::Large)), Some(0.5));
        // Small: the large hit matched a large window, which is ignored.
        assert_eq!(average_precision_of(&s, 0.5, Some(Size::Small)), Some(1.0));
    }
}
