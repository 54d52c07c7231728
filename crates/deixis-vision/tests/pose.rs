//! BlazePose's model-independent steps: anchors, decoding, weighted NMS, the
//! rotated region, and the 33 → BODY_25 mapping.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_vision::pose::*;

#[test]
fn anchors() {
    let a = detector_anchors();
    // 28² × 2 + 14² × 2 + 7² × 6 = 1568 + 392 + 294.
    assert_eq!(a.len(), 2254);
    assert_eq!(
        a[0],
        Anchor {
            x: 0.5 / 28.0,
            y: 0.5 / 28.0,
            w: 1.0,
            h: 1.0
        }
    );
    assert_eq!(a[1], a[0], "two anchors per cell");
    assert_eq!(
        a[1568],
        Anchor {
            x: 0.5 / 14.0,
            y: 0.5 / 14.0,
            w: 1.0,
            h: 1.0
        }
    );
    // The last cell of the 7×7 map, six times.
    let last = Anchor {
        x: 6.5 / 7.0,
        y: 6.5 / 7.0,
        w: 1.0,
        h: 1.0,
    };
    assert!(a[2248..].iter().all(|x| *x == last));
}

#[test]
fn decoding() {
    let anchors = detector_anchors();
    let mut boxes = vec![0f32; anchors.len() * 12];
    let mut scores = vec![-10f32; anchors.len()];
    // Anchor 100: centre offset (22.4, −11.2) px → (+0.1, −0.05); size 44.8 × 89.6 px → 0.2 × 0.4;
    // keypoint 0 at the anchor, keypoint 1 0.1 above it.
    let i = 100;
    let a = anchors[i];
    boxes[i * 12..i * 12 + 6].copy_from_slice(&[22.4, -11.2, 44.8, 89.6, 0.0, 0.0]);
    boxes[i * 12 + 6] = 0.0;
    boxes[i * 12 + 7] = -22.4;
    scores[i] = 2.0;
    let d = decode_detections(&boxes, &scores, &anchors, 0.5).unwrap();
    assert_eq!(d.len(), 1);
    let (cx, cy) = (a.x + 0.1, a.y - 0.05);
    let close = |p: f64, q: f64| (p - q).abs() < 1e-6;
    assert!(close(d[0].b[0], cx - 0.1) && close(d[0].b[3], cy + 0.2));
    assert!(close(d[0].keypoints[1][1], a.y - 0.1));
    assert!(close(d[0].score, 1.0 / (1.0 + (-2.0f64).exp())));
    assert!(decode_detections(&boxes[1..], &scores, &anchors, 0.5).is_err());
}

#[test]
fn weighted_nms_merges() {
    let det = |x: f64, s: f64| PersonDetection {
        b: [x, 0.0, x + 0.2, 0.4],
        keypoints: [[x, 0.0]; 4],
        score: s,
    };
    let m = weighted_nms(vec![det(0.0, 0.6), det(0.02, 0.9), det(0.7, 0.8)], 0.3);
    assert_eq!(m.len(), 2);
    // The first absorbs its neighbour: x1 = (0.02·0.9 + 0·0.6)/1.5 = 0.012.
    assert!((m[0].b[0] - 0.012).abs() < 1e-12);
    assert_eq!(m[0].score, 0.9);
    assert!((m[1].b[0] - 0.7).abs() < 1e-12);
}

#[test]
fn region_of_interest() {
    // Upright: keypoint 1 straight above the mid-hip: no rotation, side
    // 2 × 100 px × 1.25 = 250 px.
    let d = PersonDetection {
        b: [0.0; 4],
        keypoints: [[0.5, 0.5], [0.5, 0.25], [0.0; 2], [0.0; 2]],
        score: 1.0,
    };
    let r = roi_from_detection(&d, 400, 400);
    assert!(r.rotation.abs() < 1e-12);
    assert!((r.size - 250.0).abs() < 1e-9);
    let (x, y) = r.to_image(0.5, 0.0);
    assert!((x - 200.0).abs() < 1e-9 && (y - 75.0).abs() < 1e-9);
    // Lying with the head to the right: keypoint 1 to the right → rotated a quarter turn.
    let d = PersonDetection {
        keypoints: [[0.5, 0.5], [0.75, 0.5], [0.0; 2], [0.0; 2]],
        ..d
    };
    let r = roi_from_detection(&d, 400, 400);
    assert!((r.rotation - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    // The top of the region's square (the head) is to the right in the image.
    let (x, y) = r.to_image(0.5, 0.0);
    assert!((x - 325.0).abs() < 1e-9 && (y - 200.0).abs() < 1e-9);
}

#[test]
fn body25_mapping() {
    let mut l = [Landmark {
        x: 0.0,
        y: 0.0,
        visibility: 0.9,
        presence: 0.95,
    }; 33];
    for (i, m) in l.iter_mut().enumerate() {
        m.x = 10.0 * i as f64;
        m.y = 100.0 + i as f64;
    }
    l[16].visibility = 0.01; // right wrist unseen
    let s = body25_from_blazepose(&l);
    let j = |k: usize| s.joints[k];
    assert_eq!(j(2).unwrap().x, 120.0, "right shoulder is BlazePose 12");
    assert_eq!(j(5).unwrap().x, 110.0, "left shoulder is BlazePose 11");
    assert_eq!(j(1).unwrap().x, 115.0, "neck: the shoulders' midpoint");
    assert_eq!(j(8).unwrap().x, 235.0, "mid-hip: the hips' midpoint");
    assert_eq!(j(0).unwrap().c, 0.9, "confidence min(visibility, presence)");
    assert!(j(4).is_none(), "an unseen joint is missing");
    assert!(j(20).is_none() && j(23).is_none(), "no source for the small toes");
    assert_eq!(j(19).unwrap().x, 310.0, "left big toe: left foot index 31");
}
