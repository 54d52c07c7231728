//! A window detector scored on a folder of labelled photos in YOLO layout
//! (`images/` and `labels/`), COCO-style: AP50, AP50:95, AP50 by box size,
//! and precision and recall at a few score thresholds.

use crate::ap::{ap50_and_ap50_95, average_precision_of, precision_recall_at, ImageBoxes, Size};
use crate::media::{read_image, Frames};
use crate::windows::{DetectError, WindowDetector};
use std::path::Path;

/// Whether photo `i` (0-based, in name order) of a folder without its own
/// train/validation split is in its held-out fifth: the 5th, 10th, … photo.
/// `tools/train_windows.py --train-fifths` trains on the other four fifths.
pub fn held_out(i: usize) -> bool {
    i % 5 == 4
}

/// The largest label file read, bytes.
const MAX_LABEL_BYTES: u64 = 16 << 20;

/// The score thresholds precision and recall are given at.
pub const PR_SCORES: [f64; 5] = [0.1, 0.25, 0.4, 0.5, 0.7];

/// A detector's score on one folder.
#[derive(Debug, Clone, PartialEq)]
pub struct FolderScore {
    /// Photos scored.
    pub photos: usize,
    /// Windows labelled in them.
    pub windows: usize,
    /// Of which small, medium, large ([`Size::ALL`]).
    pub windows_by_size: [usize; 3],
    /// AP at IoU 0.5.
    pub ap50: f64,
    /// AP over IoU 0.50–0.95.
    pub ap50_95: f64,
    /// AP50 of the small, medium and large windows (`None`: none labelled).
    pub ap50_by_size: [Option<f64>; 3],
    /// (min score, precision, recall) at IoU 0.5 for [`PR_SCORES`].
    pub pr_iou50: Vec<(f64, f64, f64)>,
    /// The photos that miss the most windows at score 0.5 and IoU 0.5,
    /// most first, at most [`MOST_MISSED`] and only those that miss any: a
    /// folder's score is a sum over its windows, so one photo of many
    /// windows can decide it.
    pub most_missed: Vec<PhotoMisses>,
}

/// How many photos [`FolderScore::most_missed`] names.
pub const MOST_MISSED: usize = 3;

/// One photo's windows and how many of them no detection found.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct PhotoMisses {
    /// The photo's file name.
    pub photo: String,
    /// Windows labelled in it.
    pub windows: usize,
    /// Of which no detection scoring 0.5 or more matched at IoU 0.5.
    pub missed: usize,
}

/// The photos of `images` (named by `names`) that miss the most windows at
/// score 0.5 and IoU 0.5, most first (ties in name order), at most `k`,
/// and only those that miss any.
pub fn most_missed(images: &[ImageBoxes], names: &[String], k: usize) -> Vec<PhotoMisses> {
    let mut all: Vec<PhotoMisses> = images
        .iter()
        .zip(names)
        .filter(|(im, _)| !im.truth.is_empty())
        .map(|(im, name)| {
            let n = im.truth.len();
            let found = precision_recall_at(std::slice::from_ref(im), 0.5, 0.5)
                .map_or(0, |(_, r)| (r * n as f64).round() as usize);
            PhotoMisses {
                photo: name.clone(),
                windows: n,
                missed: n.saturating_sub(found),
            }
        })
        .filter(|m| m.missed > 0)
        .collect();
    all.sort_by(|a, b| b.missed.cmp(&a.missed).then_with(|| a.photo.cmp(&b.photo)));
    all.truncate(k);
    all
}

/// Scores `det` on the folder `dir` (`images/`, `labels/NAME.txt`): the
/// label classes in `truth_classes` are windows; with `held_out_only`, only
/// the [`held_out`] photos are scored. A photo without a label file has no
/// windows.
pub fn score_folder(
    det: &mut WindowDetector,
    dir: &Path,
    truth_classes: &[usize],
    held_out_only: bool,
) -> Result<FolderScore, DetectError> {
    let images = dir.join("images");
    let labels = dir.join("labels");
    let files = match Frames::open(&images, None) {
        Ok(Frames::Images { files, .. }) => files,
        Ok(_) => return Err(DetectError(format!("{} is not a folder of images", images.display()))),
        Err(e) => return Err(DetectError(e.to_string())),
    };
    let mut per_image = Vec::with_capacity(files.len());
    let mut names = Vec::with_capacity(files.len());
    for (i, f) in files.iter().enumerate() {
        if held_out_only && !held_out(i) {
            continue;
        }
        let img = read_image(f).map_err(|e| DetectError(e.to_string()))?;
        let stem = f.file_stem().and_then(|s| s.to_str()).unwrap_or("");
        let lf = labels.join(format!("{stem}.txt"));
        let text = if lf.exists() { read_label(&lf)? } else { String::new() };
        let truth: Vec<[f64; 4]> = deixis_core::yolo::parse(&text, &lf.display().to_string())
            .map_err(|e| DetectError(e.to_string()))?
            .iter()
            .filter(|d| truth_classes.contains(&(d.class as usize)))
            .filter_map(|d| d.to_box(img.width(), img.height()))
            .map(|b| [b.x1, b.y1, b.x2, b.y2])
            .collect();
        let detections = det
            .detect(&img)
            .map_err(|e| DetectError(format!("{}: {}", f.display(), e.0)))?
            .iter()
            .map(|w| ([w.x1, w.y1, w.x2, w.y2], w.score))
            .collect();
        per_image.push(ImageBoxes { truth, detections });
        names.push(
            f.file_name()
                .map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
        );
    }
    score(&per_image, &names).ok_or_else(|| DetectError(format!("{} holds no window labels", labels.display())))
}

fn read_label(p: &Path) -> Result<String, DetectError> {
    let cannot = |e: std::io::Error| DetectError(format!("cannot read {}: {e}", p.display()));
    let len = std::fs::metadata(p).map_err(cannot)?.len();
    if len > MAX_LABEL_BYTES {
        return Err(DetectError(format!(
            "cannot read {}: {len} bytes, more than a label file's {MAX_LABEL_BYTES}",
            p.display()
        )));
    }
    std::fs::read_to_string(p).map_err(cannot)
}

/// The score of detections against their truth (photo `i` named
/// `names[i]`); `None` without any truth.
pub fn score(images: &[ImageBoxes], names: &[String]) -> Option<FolderScore> {
    let (ap50, ap50_95) = ap50_and_ap50_95(images)?;
    let mut windows_by_size = [0; 3];
    for t in images.iter().flat_map(|i| &i.truth) {
        let k = Size::ALL.iter().position(|s| *s == Size::of(t)).unwrap_or(2);
        windows_by_size[k] += 1;
    }
    Some(FolderScore {
        photos: images.len(),
        windows: images.iter().map(|i| i.truth.len()).sum(),
        windows_by_size,
        ap50,
        ap50_95,
        ap50_by_size: Size::ALL.map(|s| average_precision_of(images, 0.5, Some(s))),
        pr_iou50: PR_SCORES
            .iter()
            .filter_map(|&t| precision_recall_at(images, 0.5, t).map(|(p, r)| (t, p, r)))
            .collect(),
        most_missed: most_missed(images, names, MOST_MISSED),
    })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    fn photo(truth: usize, found: usize, low: usize) -> ImageBoxes {
        // Windows 10 px apart on a row; the first `found` matched at score
        // 0.9, the next `low` matched at 0.3 (under the 0.5 counted).
        let truth: Vec<[f64; 4]> = (0..truth)
            .map(|i| [i as f64 * 10.0, 0.0, i as f64 * 10.0 + 8.0, 8.0])
            .collect();
        let mut detections: Vec<([f64; 4], f64)> = truth.iter().take(found).map(|b| (*b, 0.9)).collect();
        detections.extend(truth.iter().skip(found).take(low).map(|b| (*b, 0.3)));
        ImageBoxes { truth, detections }
    }

    #[test]
    fn the_photos_missing_most_windows_come_first_and_a_photo_missing_none_is_left_out() {
        let images = [
            photo(10, 10, 0),
            photo(20, 5, 10),
            photo(4, 0, 0),
            photo(0, 0, 0),
            photo(8, 4, 0),
        ];
        let names: Vec<String> = ["a", "b", "c", "d", "e"].iter().map(|s| s.to_string()).collect();
        let m = most_missed(&images, &names, 3);
        let got: Vec<(&str, usize, usize)> = m.iter().map(|p| (p.photo.as_str(), p.windows, p.missed)).collect();
        // b misses 15 (10 of them found only under 0.5), then c and e 4
        // each (a tie, in name order); a misses none, d has no windows.
        assert_eq!(got, [("b", 20, 15), ("c", 4, 4), ("e", 8, 4)]);
        assert_eq!(most_missed(&images, &names, 1).len(), 1);
        assert!(most_missed(&[photo(3, 3, 0)], &names[..1], 3).is_empty());
        let s = score(&images, &names).unwrap();
        assert_eq!(s.most_missed, m);
    }
}
