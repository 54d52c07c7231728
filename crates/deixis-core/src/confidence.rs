//! How sure a decision is: a probability for its window and for none,
//! calibrated on simulated trials.
//!
//! A decision's evidence is summed up in a few [`features`]: the share of
//! the frames that voted for its window (or, when it decided none, for the
//! window most voted for), for none and for the runner-up, whether the user
//! pointed and faced the camera, whether the method found a pointed point.
//! Two multinomial logistic models per method turn them into probabilities:
//!
//! - a decision for a window: the truth is that window, none, or another
//!   window (three classes, softmax);
//! - a decision for none: the truth is none, or a window (two classes).
//!
//! The coefficients ([`Model`]) are fitted by [`fit`] on the simulator's
//! trials of one seed (the paper's Table 2 and 3 protocols and the
//! non-pointing gestures) and checked on another seed, where the expected
//! calibration error ([`ece`]) of each method is measured. The fitted models
//! ship in `data/confidence.json`; `cargo run --release -p deixis-sim
//! --example fit_confidence` writes it again.

use crate::gesture::Facing;
use crate::log::Decision;
use serde::{Deserialize, Serialize};
use std::sync::OnceLock;

/// Number of features.
pub const FEATURES: usize = 8;

/// The features' names, in order (for the model file and its readers).
pub const FEATURE_NAMES: [&str; FEATURES] = [
    "bias",
    "share_window",
    "share_none",
    "share_runner_up",
    "pointing",
    "not_pointing",
    "facing_camera",
    "has_target",
];

/// A decision's evidence, as the models read it. Shares are of the
/// decision's frames (0 when it has none).
pub fn features(d: &Decision) -> [f64; FEATURES] {
    let n = d.frames.max(1) as f64;
    let none = d.votes.iter().find(|v| v.0 == "none").map_or(0, |v| v.1);
    // Window votes, most first, ties by name (votes are sorted by name).
    let mut windows: Vec<(&str, usize)> = d
        .votes
        .iter()
        .filter(|v| v.0 != "none")
        .map(|v| (v.0.as_str(), v.1))
        .collect();
    windows.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(b.0)));
    let candidate = d.window.as_deref().or(windows.first().map(|w| w.0));
    let top = candidate
        .and_then(|c| windows.iter().find(|w| w.0 == c))
        .map_or(0, |w| w.1);
    let runner_up = windows.iter().find(|w| Some(w.0) != candidate).map_or(0, |w| w.1);
    let pointing = d.gesture.map(|g| g.pointing);
    let is = |v: bool| if pointing == Some(Some(v)) { 1.0 } else { 0.0 };
    let facing_camera = d.gesture.map_or(0.0, |g| {
        if g.facing == Facing::Camera {
            g.facing_confidence
        } else {
            0.0
        }
    });
    [
        1.0,
        top as f64 / n,
        none as f64 / n,
        runner_up as f64 / n,
        is(true),
        is(false),
        facing_camera,
        if d.target_px.is_some() { 1.0 } else { 0.0 },
    ]
}

/// A decision's probabilities.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Confidence {
    /// That the decided window is the one pointed at (`None` when the
    /// decision is none).
    pub window: Option<f64>,
    /// That the person pointed at no window.
    pub none: f64,
}

impl Confidence {
    /// The probability that the decision is right: its window's, or none's.
    pub fn of_decision(&self) -> f64 {
        self.window.unwrap_or(self.none)
    }
}

/// One method's coefficients: `window[k]` for the classes (that window,
/// none, another window) of a window decision, `none` for the truth being
/// none after a none decision (the other class's logit is 0).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MethodModel {
    /// The method (`fused-ray`, `paper-3d`, `paper-2d`).
    pub method: String,
    /// Logit weights of the classes window right, none, another window.
    pub window: [[f64; FEATURES]; 3],
    /// Logit weights of "none is right" against "a window is".
    pub none: [f64; FEATURES],
    /// Fitted on decisions from estimated keypoints (a pose estimator on
    /// pixels: the log's header names `keypoints.estimator`) rather than
    /// on the skeleton simulator's. Absent in a model file: false.
    #[serde(default)]
    pub estimated: bool,
}

/// The shipped models, with where they came from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Model {
    /// The features' names, in order ([`FEATURE_NAMES`]).
    pub features: Vec<String>,
    /// How the models were fitted (seeds, trials) and what they scored.
    pub provenance: serde_json::Value,
    /// One per method.
    pub methods: Vec<MethodModel>,
}

impl Model {
    /// Reads a model file, checking its features.
    pub fn from_json(text: &str) -> Result<Model, String> {
        let m: Model = serde_json::from_str(text).map_err(|e| format!("confidence model: {e}"))?;
        if m.features != FEATURE_NAMES {
            return Err(format!(
                "confidence model: features {:?}, this build reads {:?}",
                m.features, FEATURE_NAMES
            ));
        }
        Ok(m)
    }

    /// The shipped model (`data/confidence.json`).
    pub fn builtin() -> Option<&'static Model> {
        static M: OnceLock<Option<Model>> = OnceLock::new();
        M.get_or_init(|| Model::from_json(include_str!("../data/confidence.json")).ok())
            .as_ref()
    }

    /// The probabilities of `d` under its method's model for its kind of
    /// keypoints (`estimated`: from a pose estimator on pixels), if there
    /// is one.
    pub fn assess(&self, d: &Decision, estimated: bool) -> Option<Confidence> {
        let m = self
            .methods
            .iter()
            .find(|m| m.method == d.method && m.estimated == estimated)?;
        Some(m.assess(&features(d), d.window.is_some()))
    }
}

impl MethodModel {
    /// The probabilities of a decision with features `x`.
    pub fn assess(&self, x: &[f64; FEATURES], decided_window: bool) -> Confidence {
        if decided_window {
            let p = softmax(&self.window.map(|w| dot(&w, x)));
            Confidence {
                window: Some(p[0]),
                none: p[1],
            }
        } else {
            Confidence {
                window: None,
                none: sigmoid(dot(&self.none, x)),
            }
        }
    }
}

/// The probabilities of `d` under the shipped model (`None` for a method
/// it has no model of for that kind of keypoints): `estimated` when the
/// decision's log names a pose estimator (`keypoints.estimator`), whose
/// errors the skeleton-level models never saw.
pub fn assess(d: &Decision, estimated: bool) -> Option<Confidence> {
    Model::builtin()?.assess(d, estimated)
}

fn dot(w: &[f64; FEATURES], x: &[f64; FEATURES]) -> f64 {
    w.iter().zip(x).map(|(a, b)| a * b).sum()
}

fn sigmoid(z: f64) -> f64 {
    1.0 / (1.0 + (-z).exp())
}

fn softmax<const K: usize>(z: &[f64; K]) -> [f64; K] {
    let m = z.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let e = z.map(|v| (v - m).exp());
    let s: f64 = e.iter().sum();
    e.map(|v| v / s)
}

/// Fits a multinomial logistic model of `K` classes (the last one's logit
/// fixed at 0) to `(features, class)` samples by Newton's method on the
/// mean log-loss with an L2 penalty `l2` (the bias is not penalised),
/// `iterations` steps. Deterministic; returns the weights of the first
/// `K - 1` classes and a zero row for the last.
pub fn fit<const K: usize>(samples: &[([f64; FEATURES], usize)], l2: f64, iterations: usize) -> [[f64; FEATURES]; K] {
    let mut w = [[0.0; FEATURES]; K];
    if samples.is_empty() || K < 2 {
        return w;
    }
    let n = samples.len() as f64;
    let d = (K - 1) * FEATURES;
    let mut grad = vec![0.0; d];
    let mut hess = vec![0.0; d * d];
    for _ in 0..iterations {
        grad.iter_mut().for_each(|g| *g = 0.0);
        hess.iter_mut().for_each(|h| *h = 0.0);
        for (x, y) in samples {
            let p = softmax(&w.map(|wk| dot(&wk, x)));
            for k in 0..K - 1 {
                let r = p[k] - if *y == k { 1.0 } else { 0.0 };
                for i in 0..FEATURES {
                    grad[k * FEATURES + i] += r * x[i] / n;
                }
                for l in 0..K - 1 {
                    let c = p[k] * (if k == l { 1.0 } else { 0.0 } - p[l]);
                    for i in 0..FEATURES {
                        for j in 0..FEATURES {
                            hess[(k * FEATURES + i) * d + l * FEATURES + j] += c * x[i] * x[j] / n;
                        }
                    }
                }
            }
        }
        for (k, wk) in w.iter().enumerate().take(K - 1) {
            for (i, wki) in wk.iter().enumerate() {
                let q = k * FEATURES + i;
                // The penalty (not on the bias), and a tiny ridge on every
                // weight so that a feature that never varies keeps the
                // system solvable.
                let lam = if i == 0 { 0.0 } else { l2 };
                grad[q] += lam * wki;
                hess[q * d + q] += lam + 1e-9;
            }
        }
        let Some(step) = solve(&mut hess, &mut grad, d) else {
            break;
        };
        let mut size = 0.0f64;
        for (wk, sk) in w.iter_mut().zip(step.chunks_exact(FEATURES)) {
            for (wki, s) in wk.iter_mut().zip(sk) {
                *wki -= s;
                size = size.max(s.abs());
            }
        }
        if size < 1e-10 {
            break;
        }
    }
    w
}

/// Solves `a x = b` (`a` d×d, row-major) by Gaussian elimination with
/// partial pivoting; `None` when `a` is singular. Overwrites both.
pub(crate) fn solve(a: &mut [f64], b: &mut [f64], d: usize) -> Option<Vec<f64>> {
    for c in 0..d {
        let piv = (c..d).max_by(|&i, &j| a[i * d + c].abs().total_cmp(&a[j * d + c].abs()))?;
        if a[piv * d + c].abs() < 1e-14 {
            return None;
        }
        if piv != c {
            for j in 0..d {
                a.swap(c * d + j, piv * d + j);
            }
            b.swap(c, piv);
        }
        for r in c + 1..d {
            let f = a[r * d + c] / a[c * d + c];
            if f != 0.0 {
                for j in c..d {
                    a[r * d + j] -= f * a[c * d + j];
                }
                b[r] -= f * b[c];
            }
        }
    }
    let mut x = vec![0.0; d];
    for r in (0..d).rev() {
        let s: f64 = (r + 1..d).map(|j| a[r * d + j] * x[j]).sum();
        x[r] = (b[r] - s) / a[r * d + r];
    }
    x.iter().all(|v| v.is_finite()).then_some(x)
}

/// One bin of a reliability curve.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Bin {
    /// The bin's confidence range.
    pub lo: f64,
    /// Its upper end.
    pub hi: f64,
    /// Decisions in it.
    pub count: usize,
    /// Their mean confidence (0 when empty).
    pub confidence: f64,
    /// The share of them that were right (0 when empty).
    pub accuracy: f64,
}

/// The reliability curve of `(confidence, right)` pairs in `bins`
/// equal-width bins of confidence (a confidence of 1 falls in the last).
pub fn reliability(pairs: &[(f64, bool)], bins: usize) -> Vec<Bin> {
    let bins = bins.max(1);
    let mut out: Vec<Bin> = (0..bins)
        .map(|i| Bin {
            lo: i as f64 / bins as f64,
            hi: (i + 1) as f64 / bins as f64,
            count: 0,
            confidence: 0.0,
            accuracy: 0.0,
        })
        .collect();
    for &(c, ok) in pairs.iter().filter(|p| p.0.is_finite()) {
        let i = ((c.clamp(0.0, 1.0) * bins as f64) as usize).min(bins - 1);
        let b = &mut out[i];
        b.count += 1;
        b.confidence += c;
        b.accuracy += if ok { 1.0 } else { 0.0 };
    }
    for b in &mut out {
        if b.count > 0 {
            b.confidence /= b.count as f64;
            b.accuracy /= b.count as f64;
        }
    }
    out
}

/// Expected calibration error of a reliability curve: the bins' gaps
/// between confidence and accuracy, weighted by their counts. `None` when
/// the curve holds no decision.
pub fn ece(curve: &[Bin]) -> Option<f64> {
    let n: usize = curve.iter().map(|b| b.count).sum();
    (n > 0).then(|| {
        curve
            .iter()
            .map(|b| b.count as f64 * (b.confidence - b.accuracy).abs())
            .sum::<f64>()
            / n as f64
    })
}

/// The bins every reliability curve of deixis uses.
pub const BINS: usize = 10;

#[cfg(test)]
#[allow(clippy::unwrap_used, clippy::expect_used)]
mod tests {
    use super::*;

    #[test]
    fn the_shipped_model_reads_and_covers_every_method() {
        let m = Model::builtin().expect("data/confidence.json parses");
        for method in ["fused-ray", "paper-3d", "paper-2d"] {
            for estimated in [false, true] {
                assert!(
                    m.methods.iter().any(|x| x.method == method && x.estimated == estimated),
                    "{method}, estimated {estimated}"
                );
            }
        }
    }

    /// A pointing user whose every frame's ray missed the windows: from the
    /// simulator's skeletons such a none is nearly always right; from a pose
    /// estimator's keypoints it mostly hides a window that was meant (the
    /// rays fall short of it), and the estimated keypoints' model says so.
    #[test]
    fn a_none_from_estimated_keypoints_is_less_sure() {
        let d = Decision {
            trial: "t".into(),
            method: "fused-ray".into(),
            window: None,
            frames: 16,
            votes: vec![("none".into(), 16)],
            target_px: None,
            window_camera_m: None,
            gesture: Some(crate::gesture::Assessment {
                pointing: Some(true),
                arm: Some(crate::skeleton::Arm::Right),
                facing: Facing::Away,
                facing_confidence: 0.9,
            }),
            confidence: None,
            span_s: None,
        };
        let (sk, est) = (assess(&d, false).unwrap(), assess(&d, true).unwrap());
        assert!(sk.none > 0.95, "{sk:?}");
        assert!(est.none < 0.5, "{est:?}");
        assert_eq!((sk.window, est.window), (None, None));
    }

    #[test]
    fn a_model_of_other_features_is_refused() {
        let text = r#"{"features":["bias"],"provenance":null,"methods":[]}"#;
        let e = Model::from_json(text).unwrap_err();
        assert!(e.contains("features"), "{e}");
        assert!(Model::from_json("{").is_err());
    }

    #[test]
    fn reliability_and_ece_by_hand() {
        // Bin 0.9–1.0: 0.95 ×4, three right → gap 0.2; bin 0.5–0.6: 0.5 ×2,
        // one right → gap 0. ECE = (4 × 0.2 + 2 × 0) / 6.
        let pairs = [
            (0.95, true),
            (0.95, true),
            (0.95, true),
            (0.95, false),
            (0.5, true),
            (0.5, false),
        ];
        let c = reliability(&pairs, 10);
        assert_eq!(c[9].count, 4);
        assert_eq!(c[5].count, 2);
        assert!((c[9].accuracy - 0.75).abs() < 1e-12);
        assert!((ece(&c).unwrap() - 0.8 / 6.0).abs() < 1e-12);
        assert_eq!(reliability(&[(1.0, true)], 10)[9].count, 1);
        assert_eq!(ece(&reliability(&[], 10)), None);
    }

    #[test]
    fn the_fit_recovers_a_known_logistic_model() {
        // Labels drawn from p = σ(-2 + 4 x1) on a grid of x1, deterministic
        // (a label is 1 for the first p·m of m copies).
        let mut s = Vec::new();
        for i in 0..=20 {
            let x1 = i as f64 / 20.0;
            let p = sigmoid(-2.0 + 4.0 * x1);
            let m = 50;
            let ones = (p * m as f64).round() as usize;
            for j in 0..m {
                let mut x = [0.0; FEATURES];
                x[0] = 1.0;
                x[1] = x1;
                s.push((x, usize::from(j >= ones)));
            }
        }
        let w: [[f64; FEATURES]; 2] = fit(&s, 0.0, 50);
        // The labels' rounding to 1/50 moves the optimum a little.
        assert!((w[0][0] + 2.0).abs() < 0.05, "{:?}", w[0]);
        assert!((w[0][1] - 4.0).abs() < 0.1, "{:?}", w[0]);
        assert_eq!(w[1], [0.0; FEATURES]);
    }
}
