//! `paper-2d` and `paper-3d` against a second, independent implementation of
//! `shared/spec/paper-methods.md`, written here from the spec's text alone:
//! it reads the log's JSON itself and shares no code with deixis-core's
//! selectors. On simulated logs the two must agree frame by frame (smoothing
//! off): the same window, and T_P within 0.5 px.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use deixis_core::calibration::Calibration;
use deixis_core::engine::{Engine, SelectOptions};
use deixis_core::log::{read_log, write_log};
use deixis_core::select::Method;
use deixis_sim::protocol::{self, CalibrationMode};
use serde_json::Value;

/// The spec's tolerance on T_P.
const TP_TOLERANCE_PX: f64 = 0.5;

type Kp = Option<(f64, f64)>;
/// One frame's answer: the window and T_P.
type FrameAnswer = (Option<String>, Option<(f64, f64)>);

fn skeleton(v: &Value) -> Vec<Kp> {
    let a = v["pose_keypoints_2d"].as_array().unwrap();
    (0..25)
        .map(|j| {
            let c = a[3 * j + 2].as_f64().unwrap();
            (c > 0.0).then(|| (a[3 * j].as_f64().unwrap(), a[3 * j + 1].as_f64().unwrap()))
        })
        .collect()
}

fn dist(a: (f64, f64), b: (f64, f64)) -> f64 {
    ((a.0 - b.0).powi(2) + (a.1 - b.1).powi(2)).sqrt()
}

/// Bounding box `[x0, y0, x1, y1]` of points.
fn bounds(p: &[(f64, f64)]) -> [f64; 4] {
    p.iter().fold([f64::MAX, f64::MAX, f64::MIN, f64::MIN], |b, q| {
        [b[0].min(q.0), b[1].min(q.1), b[2].max(q.0), b[3].max(q.1)]
    })
}

fn area(s: &[Kp]) -> f64 {
    let p: Vec<(f64, f64)> = s.iter().flatten().copied().collect();
    if p.is_empty() {
        return -1.0;
    }
    let [x0, y0, x1, y1] = bounds(&p);
    (x1 - x0) * (y1 - y0)
}

fn anchor(s: &[Kp]) -> Option<(f64, f64)> {
    if let Some(n) = s[1] {
        return Some(n);
    }
    let p: Vec<(f64, f64)> = s.iter().flatten().copied().collect();
    (!p.is_empty()).then(|| {
        (
            p.iter().map(|q| q.0).sum::<f64>() / p.len() as f64,
            p.iter().map(|q| q.1).sum::<f64>() / p.len() as f64,
        )
    })
}

/// "Which arm points": the larger angle between shoulder→wrist and neck→mid-hip.
fn arm(s: &[Kp]) -> Option<[usize; 3]> {
    let (n, h) = (s[1]?, s[8]?);
    let ang = |a: [usize; 3]| -> Option<f64> {
        let (sh, _, w) = (s[a[0]]?, s[a[1]]?, s[a[2]]?);
        let (vx, vy, tx, ty) = (w.0 - sh.0, w.1 - sh.1, h.0 - n.0, h.1 - n.1);
        let c = (vx * tx + vy * ty) / ((vx * vx + vy * vy).sqrt() * (tx * tx + ty * ty).sqrt());
        Some(if c.is_nan() { 0.0 } else { c.clamp(-1.0, 1.0).acos() })
    };
    match (ang([2, 3, 4]), ang([5, 6, 7])) {
        (Some(r), Some(l)) => Some(if l > r + 1e-12 { [5, 6, 7] } else { [2, 3, 4] }),
        (Some(_), None) => Some([2, 3, 4]),
        (None, Some(_)) => Some([5, 6, 7]),
        _ => None,
    }
}

struct Boxes(Vec<(f64, f64, f64, f64, String)>);

fn boxes(f: &Value) -> Boxes {
    Boxes(
        f["windows"]
            .as_array()
            .map(|a| {
                a.iter()
                    .map(|b| {
                        (
                            b["x1"].as_f64().unwrap(),
                            b["y1"].as_f64().unwrap(),
                            b["x2"].as_f64().unwrap(),
                            b["y2"].as_f64().unwrap(),
                            b["id"].as_str().unwrap().to_string(),
                        )
                    })
                    .collect()
            })
            .unwrap_or_default(),
    )
}

fn paper2d(s: &[Kp], bx: &Boxes, w: f64, h: f64) -> Option<String> {
    let a = arm(s)?;
    let (e, wr) = (s[a[1]]?, s[a[2]]?);
    let (dx, dy) = (wr.0 - e.0, wr.1 - e.1);
    let len = (dx * dx + dy * dy).sqrt();
    if len == 0.0 {
        return None;
    }
    // March the ray from the elbow to the image border in fine steps; a box
    // is crossed where a step lands inside it.
    let mut best: Option<(f64, String)> = None;
    for b in &bx.0 {
        let mut crossed = false;
        let mut t = 0.0;
        loop {
            let (x, y) = (e.0 + t * dx / len, e.1 + t * dy / len);
            if x < 0.0 || y < 0.0 || x > w || y > h {
                break;
            }
            if x >= b.0 && x <= b.2 && y >= b.1 && y <= b.3 {
                crossed = true;
                break;
            }
            t += 0.05;
        }
        if crossed {
            let (cx, cy) = ((b.0 + b.2) / 2.0, (b.1 + b.3) / 2.0);
            let d = (dx * (cy - e.1) - dy * (cx - e.0)).abs() / len;
            if best.as_ref().is_none_or(|bb| d < bb.0) {
                best = Some((d, b.4.clone()));
            }
        }
    }
    best.map(|b| b.1)
}

fn paper3d(s: &[Kp], f: &[Kp], df: f64, t_real: f64, bx: &Boxes, map: &[(f64, f64, f64)]) -> Option<(f64, f64)> {
    let a = arm(s)?;
    let d_f18 = dist(f[1]?, f[8]?);
    let d_c18 = dist(s[1]?, s[8]?);
    let dc = df * d_f18 / d_c18;
    let ratio = d_c18 / d_f18;
    let chain = [1, a[0], a[1], a[2]];
    let mut z = vec![dc * d_f18 / t_real];
    for i in 1..4 {
        let e = dist(f[chain[i - 1]]?, f[chain[i]]?) * ratio;
        let c = dist(s[chain[i - 1]]?, s[chain[i]]?);
        z.push(z[i - 1] + (e * e - c * c).max(0.0).sqrt());
    }
    let p: Vec<(f64, f64)> = s.iter().flatten().copied().collect();
    let [x0, y0, x1, y1] = bounds(&p);
    let user: Vec<f64> = map
        .iter()
        .filter(|m| m.0 >= x0 && m.0 <= x1 && m.1 >= y0 && m.1 <= y1)
        .map(|m| m.2)
        .collect();
    let building: Vec<f64> = map
        .iter()
        .filter(|m| {
            bx.0.iter()
                .any(|b| m.0 >= b.0 && m.0 <= b.2 && m.1 >= b.1 && m.1 <= b.3)
        })
        .map(|m| m.2)
        .collect();
    if user.is_empty() || building.is_empty() {
        return None;
    }
    let s_scale = dc / (user.iter().sum::<f64>() / user.len() as f64);
    let bc = s_scale * building.iter().sum::<f64>() / building.len() as f64;
    let b_px = bc * d_f18 / t_real;
    let alpha = dc / bc;
    if z[3] == z[2] {
        return None;
    }
    let k = alpha * (b_px - z[2]) / (z[3] - z[2]);
    let (p3, p4) = (s[a[1]]?, s[a[2]]?);
    Some((p3.0 + k * (p4.0 - p3.0), p3.1 + k * (p4.1 - p3.1)))
}

fn select_box(bx: &Boxes, t: (f64, f64)) -> Option<String> {
    bx.0.iter()
        .filter(|b| t.0 >= b.0 && t.0 <= b.2 && t.1 >= b.1 && t.1 <= b.3)
        .map(|b| (dist(((b.0 + b.2) / 2.0, (b.1 + b.3) / 2.0), t), b.4.clone()))
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|x| x.1)
}

/// Per-frame (window, T_P) of the reference on a log's text.
fn reference(text: &str, three_d: bool) -> Vec<FrameAnswer> {
    let mut lines = text.lines();
    let header: Value = serde_json::from_str(lines.next().unwrap()).unwrap();
    let (w, h) = (
        header["camera"]["width"].as_f64().unwrap(),
        header["camera"]["height"].as_f64().unwrap(),
    );
    let cal = &header["calibration"];
    let f = skeleton(cal);
    let (df, t_real) = (cal["distance_m"].as_f64().unwrap(), cal["torso_m"].as_f64().unwrap());
    let mut out = Vec::new();
    let mut trial = String::new();
    let mut prev: Option<(f64, f64)> = None;
    for l in lines {
        let fr: Value = serde_json::from_str(l).unwrap();
        let tr = fr["trial"].as_str().unwrap().to_string();
        if tr != trial {
            trial = tr;
            prev = None;
        }
        let people: Vec<Vec<Kp>> = fr["people"].as_array().unwrap().iter().map(skeleton).collect();
        let user = match prev {
            None => people
                .iter()
                .filter(|p| anchor(p).is_some())
                .fold(None::<&Vec<Kp>>, |best, p| {
                    if best.is_none_or(|b| area(p) > area(b)) {
                        Some(p)
                    } else {
                        best
                    }
                }),
            Some(q) => people
                .iter()
                .filter(|p| anchor(p).is_some())
                .fold(None::<&Vec<Kp>>, |best, p| {
                    if best.is_none_or(|b| dist(anchor(p).unwrap(), q) < dist(anchor(b).unwrap(), q)) {
                        Some(p)
                    } else {
                        best
                    }
                }),
        };
        if let Some(u) = user {
            prev = anchor(u);
        }
        let bx = boxes(&fr);
        let map: Vec<(f64, f64, f64)> = fr["map_points"]
            .as_array()
            .unwrap()
            .iter()
            .map(|m| (m[0].as_f64().unwrap(), m[1].as_f64().unwrap(), m[2].as_f64().unwrap()))
            .collect();
        out.push(match user {
            None => (None, None),
            Some(u) if three_d => match paper3d(u, &f, df, t_real, &bx, &map) {
                Some(t) => (select_box(&bx, t), Some(t)),
                None => (None, None),
            },
            Some(u) => (paper2d(u, &bx, w, h), None),
        });
    }
    out
}

fn ours(text: &str, method: Method) -> Vec<FrameAnswer> {
    let log = read_log(text).unwrap();
    let cal: Calibration = log.header.calibration.clone().unwrap();
    let mut out = Vec::new();
    Engine::new(SelectOptions {
        method,
        smooth: 1,
        window_s: 4.0,
    })
    .run(
        &log.header,
        &cal,
        &log.frames,
        |f| out.push((f.window.map(String::from), f.target_px.map(|t| (t[0], t[1])))),
        |_| {},
    );
    out
}

fn agreement(text: &str, method: Method) -> (usize, usize) {
    let r = reference(text, method == Method::Paper3d);
    let o = ours(text, method);
    assert_eq!(r.len(), o.len());
    let mut agree = 0;
    for (a, b) in r.iter().zip(&o) {
        let same_target = match (a.1, b.1) {
            (None, None) => true,
            (Some(p), Some(q)) => dist(p, q) <= TP_TOLERANCE_PX,
            _ => false,
        };
        if a.0 == b.0 && same_target {
            agree += 1;
        }
    }
    (agree, r.len())
}

#[test]
fn paper_methods_match_the_spec() {
    let mut t2 = protocol::table2(1);
    t2.noise.bystander_prob = 0.3;
    let mut t3 = protocol::table3(1, 3);
    t3.trials.truncate(120);
    for (p, seed) in [(t2, 11u64), (t3, 12)] {
        let run = protocol::run(&p, seed, CalibrationMode::True, |_, _| {});
        for (name, log) in &run.logs {
            if log.frames.is_empty() {
                continue;
            }
            let text = write_log(log);
            for m in [Method::Paper3d, Method::Paper2d] {
                let (agree, n) = agreement(&text, m);
                eprintln!("{name} {m}: {agree}/{n} frames agree with the reference");
                // The spec's bar is 99% of frames; the two agree on all but
                // rays that graze a box corner (paper-2d's marching reference).
                assert!(agree as f64 >= 0.99 * n as f64, "{name} {m}: {agree}/{n} frames agree");
            }
        }
    }
}
