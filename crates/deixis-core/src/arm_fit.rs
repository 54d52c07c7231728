//! A fitted correction of a pose estimator's arm: from the shoulder and wrist
//! keypoints an estimator gives to the joints the arm turns about.
//!
//! Seen on rendered people whose joints are known, BlazePose's pointing arm
//! errs in a way that follows the arm's own geometry in the image: the
//! shoulder keypoint sits above the humeral head, more so as the arm rises,
//! and the wrist of an arm foreshortened towards the building drifts along
//! it (README, "From pixels to decision"). A constant drop of the shoulder
//! ([`crate::log::Keypoints::shoulder_drop`]) takes out the mean; this takes
//! out the part that a ridge regression on the skeleton's own shape can
//! predict. Per arm, in the torso's frame (origin the neck, unit the neck →
//! mid-hip length, x mirrored for the left arm so that both arms share one
//! model), the features are the shoulder, the arm (shoulder → wrist), the
//! upper arm (shoulder → elbow), the other shoulder, the products of the arm
//! and upper arm's components, both lengths and the wrist's and elbow's
//! confidences ([`FEATURE_NAMES`]); the outputs are the shoulder's and the
//! wrist's shifts to the joints. A shift is capped at [`MAX_SHIFT`] torso
//! lengths, so that a skeleton unlike any the model saw is moved little.
//!
//! The shipped fit (`data/arm_fit.json`) says which people it was fitted
//! on; `cargo run --release -p deixis-pipeline --example arm_direction`
//! with `ARM_FIT=FILE` writes it again from the same renders.

use crate::calibration::Calibration;
use crate::skeleton::{joint, Keypoint, Skeleton};
use serde::{Deserialize, Serialize};
use std::sync::OnceLock;

/// Number of features per arm.
pub const FEATURES: usize = 23;

/// The features, in order.
pub const FEATURE_NAMES: [&str; FEATURES] = [
    "bias", "sx", "sy", "ax", "ay", "ux", "uy", "ox", "oy", "ax*ax", "ax*ay", "ax*ux", "ax*uy", "ay*ay", "ay*ux",
    "ay*uy", "ux*ux", "ux*uy", "uy*uy", "|a|", "|u|", "c_wrist", "c_elbow",
];

/// The outputs, in order: the shoulder's and the wrist's shift, torso frame.
pub const OUTPUT_NAMES: [&str; 4] = ["shoulder_dx", "shoulder_dy", "wrist_dx", "wrist_dy"];

/// The largest shift a fit applies to a joint, torso lengths.
pub const MAX_SHIFT: f64 = 0.3;

/// Where an arm's torso frame sits in the image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TorsoFrame {
    neck: [f64; 2],
    /// Neck → mid-hip length, px.
    torso: f64,
    /// +1 for the right arm, −1 for the left (x mirrored).
    sign: f64,
}

impl TorsoFrame {
    fn place(&self, k: &Keypoint) -> [f64; 2] {
        [
            self.sign * (k.x - self.neck[0]) / self.torso,
            (k.y - self.neck[1]) / self.torso,
        ]
    }
}

/// The joints of one arm: shoulder, elbow, wrist, the other shoulder.
fn arm_joints(right: bool) -> [usize; 4] {
    if right {
        [joint::R_SHOULDER, joint::R_ELBOW, joint::R_WRIST, joint::L_SHOULDER]
    } else {
        [joint::L_SHOULDER, joint::L_ELBOW, joint::L_WRIST, joint::R_SHOULDER]
    }
}

/// The features of the right (or left) arm of `s`, and its torso frame;
/// `None` without neck, mid-hip, that shoulder or that wrist, or with a
/// torso under 1 px. A missing elbow stands at the arm's middle, a missing
/// other shoulder at the average build's place (0.4 torso lengths across).
pub fn features(s: &Skeleton, right: bool) -> Option<([f64; FEATURES], TorsoFrame)> {
    let (n, h) = (s.get(joint::NECK)?, s.get(joint::MID_HIP)?);
    let torso = (h.x - n.x).hypot(h.y - n.y);
    if !torso.is_finite() || torso < 1.0 {
        return None;
    }
    let [js, je, jw, jo] = arm_joints(right);
    let frame = TorsoFrame {
        neck: [n.x, n.y],
        torso,
        sign: if right { 1.0 } else { -1.0 },
    };
    let (ks, kw) = (s.get(js)?, s.get(jw)?);
    let (sh, w) = (frame.place(&ks), frame.place(&kw));
    let ke = s.get(je);
    let e = ke.map_or([(sh[0] + w[0]) / 2.0, (sh[1] + w[1]) / 2.0], |k| frame.place(&k));
    let o = s.get(jo).map_or([-0.4, 0.0], |k| frame.place(&k));
    let a = [w[0] - sh[0], w[1] - sh[1]];
    let u = [e[0] - sh[0], e[1] - sh[1]];
    let v = [a[0], a[1], u[0], u[1]];
    let mut x = [0.0; FEATURES];
    x[..9].copy_from_slice(&[1.0, sh[0], sh[1], a[0], a[1], u[0], u[1], o[0], o[1]]);
    let mut i = 9;
    for p in 0..4 {
        for q in p..4 {
            x[i] = v[p] * v[q];
            i += 1;
        }
    }
    x[19] = a[0].hypot(a[1]);
    x[20] = u[0].hypot(u[1]);
    x[21] = kw.c;
    x[22] = ke.map_or(0.0, |k| k.c);
    Some((x, frame))
}

/// The shifts that take the estimator's arm of `s` to the rig's `truth`
/// (shoulder, then wrist, torso frame), for fitting; `None` where either
/// lacks a joint.
pub fn target(s: &Skeleton, truth: &Skeleton, right: bool) -> Option<[f64; 4]> {
    let (_, f) = features(s, right)?;
    let [js, _, jw, _] = arm_joints(right);
    let d = |j: usize| -> Option<[f64; 2]> {
        let (a, b) = (f.place(&s.get(j)?), f.place(&truth.get(j)?));
        Some([b[0] - a[0], b[1] - a[1]])
    };
    let (ds, dw) = (d(js)?, d(jw)?);
    Some([ds[0], ds[1], dw[0], dw[1]])
}

/// A fitted arm correction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ArmFit {
    /// The estimator it corrects (a log's `keypoints.arm_fit`).
    pub name: String,
    /// The features' names ([`FEATURE_NAMES`]).
    pub features: Vec<String>,
    /// Ridge penalty of the fit (the bias unpenalised).
    pub lambda: f64,
    /// One row of four outputs ([`OUTPUT_NAMES`]) per feature.
    pub coef: Vec<[f64; 4]>,
    /// The arm's length as the fit's joints measure it over the length the
    /// estimator's keypoints give in the calibration's T-pose (3 m ahead,
    /// facing the drone), so that the calibration's arm is measured as the
    /// fitted gesture's ([`ArmFit::calibration`]).
    pub calibration_arm_scale: f64,
    /// How it was fitted (people, seeds, command) and what it measured.
    pub provenance: serde_json::Value,
}

impl ArmFit {
    /// Reads a fit, checking its features.
    pub fn from_json(text: &str) -> Result<ArmFit, String> {
        serde_json::from_str::<ArmFit>(text)
            .map_err(|e| format!("arm fit: {e}"))?
            .checked()
    }

    /// The fit if its features are this build's and its numbers finite.
    fn checked(self) -> Result<ArmFit, String> {
        let m = self;
        if m.features != FEATURE_NAMES || m.coef.len() != FEATURES {
            return Err(format!(
                "arm fit {:?}: features {:?} ({} rows), this build reads {:?}",
                m.name,
                m.features,
                m.coef.len(),
                FEATURE_NAMES
            ));
        }
        if m.coef.iter().flatten().any(|c| !c.is_finite()) {
            return Err(format!("arm fit {:?}: a coefficient is not finite", m.name));
        }
        if !(0.5..=2.0).contains(&m.calibration_arm_scale) {
            return Err(format!(
                "arm fit {:?}: calibration_arm_scale {} is not within 0.5 to 2",
                m.name, m.calibration_arm_scale
            ));
        }
        Ok(m)
    }

    /// The shipped fits (`data/arm_fit.json`).
    pub fn builtins() -> &'static [ArmFit] {
        static M: OnceLock<Vec<ArmFit>> = OnceLock::new();
        M.get_or_init(|| {
            serde_json::from_str::<Vec<ArmFit>>(include_str!("../data/arm_fit.json"))
                .unwrap_or_default()
                .into_iter()
                .filter_map(|f| f.checked().ok())
                .collect()
        })
    }

    /// The shipped fit named `name`.
    pub fn builtin(name: &str) -> Option<&'static ArmFit> {
        Self::builtins().iter().find(|f| f.name == name)
    }

    /// Ridge regression of `targets` on `rows` (the bias unpenalised);
    /// `None` when the system is singular or a sample is not finite.
    pub fn fit(
        name: &str,
        rows: &[[f64; FEATURES]],
        targets: &[[f64; 4]],
        lambda: f64,
        provenance: serde_json::Value,
    ) -> Option<ArmFit> {
        if rows.len() != targets.len()
            || rows
                .iter()
                .flatten()
                .chain(targets.iter().flatten())
                .any(|v| !v.is_finite())
        {
            return None;
        }
        let d = FEATURES;
        let mut gram = vec![0.0; d * d];
        let mut rhs = vec![[0.0; 4]; d];
        for (x, y) in rows.iter().zip(targets) {
            for i in 0..d {
                for j in 0..d {
                    gram[i * d + j] += x[i] * x[j];
                }
                for (o, r) in rhs[i].iter_mut().enumerate() {
                    *r += x[i] * y[o];
                }
            }
        }
        for i in 1..d {
            gram[i * d + i] += lambda;
        }
        let mut coef = vec![[0.0; 4]; d];
        for o in 0..4 {
            let mut a = gram.clone();
            let mut b: Vec<f64> = rhs.iter().map(|r| r[o]).collect();
            let w = crate::confidence::solve(&mut a, &mut b, d)?;
            for (c, v) in coef.iter_mut().zip(w) {
                c[o] = v;
            }
        }
        Some(ArmFit {
            name: name.into(),
            features: FEATURE_NAMES.iter().map(|s| s.to_string()).collect(),
            lambda,
            coef,
            calibration_arm_scale: 1.0,
            provenance,
        })
    }

    /// The calibration with both arms measured as the fit's joints are:
    /// each elbow and wrist of its T-pose moved away from the shoulder by
    /// [`ArmFit::calibration_arm_scale`] (in the image, which scales every
    /// arm segment's length by it and leaves the torso).
    pub fn calibration(&self, cal: &Calibration) -> Calibration {
        let mut out = cal.clone();
        let k = self.calibration_arm_scale;
        for right in [true, false] {
            let [js, je, jw, _] = arm_joints(right);
            let Some(sh) = cal.keypoints.get(js) else { continue };
            for j in [je, jw] {
                if let Some(p) = &mut out.keypoints.joints[j] {
                    p.x = sh.x + k * (p.x - sh.x);
                    p.y = sh.y + k * (p.y - sh.y);
                }
            }
        }
        out
    }

    /// The shifts predicted for features `x` (torso frame, each joint's
    /// shift capped at [`MAX_SHIFT`]).
    pub fn predict(&self, x: &[f64; FEATURES]) -> [f64; 4] {
        let mut y = [0.0; 4];
        for (xi, c) in x.iter().zip(&self.coef) {
            for o in 0..4 {
                y[o] += xi * c[o];
            }
        }
        for p in [0, 2] {
            let m = y[p].hypot(y[p + 1]);
            if m > MAX_SHIFT {
                y[p] *= MAX_SHIFT / m;
                y[p + 1] *= MAX_SHIFT / m;
            }
        }
        y
    }

    /// `s` with both arms' shoulders and wrists moved to the joints the fit
    /// predicts (each arm from the skeleton as given); an arm lacking what
    /// [`features`] needs stays as it is, and so do all other joints.
    pub fn apply(&self, s: &Skeleton) -> Skeleton {
        let mut out = *s;
        for right in [true, false] {
            let Some((x, f)) = features(s, right) else { continue };
            let y = self.predict(&x);
            let [js, _, jw, _] = arm_joints(right);
            for (j, (dx, dy)) in [(js, (y[0], y[1])), (jw, (y[2], y[3]))] {
                if let Some(k) = &mut out.joints[j] {
                    k.x += f.sign * dx * f.torso;
                    k.y += dy * f.torso;
                }
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    fn kp(x: f64, y: f64) -> Option<Keypoint> {
        Some(Keypoint { x, y, c: 0.9 })
    }

    /// A user seen from behind, the right arm raised and foreshortened.
    fn user() -> Skeleton {
        let mut s = Skeleton::default();
        s.joints[joint::NECK] = kp(400.0, 200.0);
        s.joints[joint::MID_HIP] = kp(402.0, 280.0);
        s.joints[joint::R_SHOULDER] = kp(430.0, 205.0);
        s.joints[joint::R_ELBOW] = kp(440.0, 190.0);
        s.joints[joint::R_WRIST] = kp(447.0, 178.0);
        s.joints[joint::L_SHOULDER] = kp(370.0, 204.0);
        s.joints[joint::L_ELBOW] = kp(362.0, 240.0);
        s.joints[joint::L_WRIST] = kp(360.0, 272.0);
        s
    }

    fn mirror(s: &Skeleton) -> Skeleton {
        let mut m = *s;
        for (a, b) in [
            (joint::R_SHOULDER, joint::L_SHOULDER),
            (joint::R_ELBOW, joint::L_ELBOW),
            (joint::R_WRIST, joint::L_WRIST),
        ] {
            m.joints[a] = s.joints[b];
            m.joints[b] = s.joints[a];
        }
        for k in m.joints.iter_mut().flatten() {
            k.x = 1000.0 - k.x;
        }
        m
    }

    #[test]
    fn the_shipped_fit_reads_and_is_mirror_symmetric() {
        let fit = ArmFit::builtin("blazepose-heavy").expect("shipped");
        let s = user();
        let a = fit.apply(&s);
        let b = mirror(&fit.apply(&mirror(&s)));
        for j in 0..s.joints.len() {
            match (a.joints[j], b.joints[j]) {
                (Some(p), Some(q)) => {
                    assert!((p.x - q.x).abs() < 1e-9 && (p.y - q.y).abs() < 1e-9, "joint {j}")
                }
                (None, None) => {}
                _ => panic!("joint {j} present in one only"),
            }
        }
        // Only shoulders and wrists move, each by at most the cap.
        let torso = 80.0f64.hypot(2.0);
        for j in 0..s.joints.len() {
            let (p, q) = (s.joints[j], a.joints[j]);
            let moved = match (p, q) {
                (Some(p), Some(q)) => (p.x - q.x).hypot(p.y - q.y),
                _ => 0.0,
            };
            if [joint::R_SHOULDER, joint::R_WRIST, joint::L_SHOULDER, joint::L_WRIST].contains(&j) {
                assert!(moved <= MAX_SHIFT * torso + 1e-9, "joint {j} moved {moved}");
            } else {
                assert_eq!(moved, 0.0, "joint {j}");
            }
        }
    }

    #[test]
    fn an_arm_without_its_wrist_or_a_torso_stays() {
        let fit = ArmFit::builtin("blazepose-heavy").expect("shipped");
        let mut s = user();
        s.joints[joint::R_WRIST] = None;
        s.joints[joint::MID_HIP] = None;
        assert_eq!(fit.apply(&s), s);
        let mut s = user();
        s.joints[joint::R_WRIST] = None;
        let a = fit.apply(&s);
        assert_eq!(a.joints[joint::R_SHOULDER], s.joints[joint::R_SHOULDER]);
        assert_ne!(a.joints[joint::L_SHOULDER], s.joints[joint::L_SHOULDER]);
    }

    #[test]
    fn the_fit_recovers_a_known_correction() {
        // Shifts that are a known function of the arm: the fit finds it.
        let mut rows = vec![];
        let mut ys = vec![];
        let base = user();
        for i in 0..200 {
            let mut s = base;
            let t = f64::from(i);
            s.joints[joint::R_WRIST] = kp(420.0 + (t * 7.3) % 60.0, 150.0 + (t * 3.1) % 80.0);
            s.joints[joint::R_ELBOW] = kp(425.0 + (t * 2.9) % 25.0, 175.0 + (t * 5.7) % 40.0);
            let (x, _) = features(&s, true).unwrap();
            let y = [0.01 + 0.05 * x[3], 0.06 - 0.1 * x[4] * x[4], -0.02 * x[19], 0.03 * x[5]];
            rows.push(x);
            ys.push(y);
        }
        let fit = ArmFit::fit("test", &rows, &ys, 1e-9, serde_json::Value::Null).unwrap();
        for (x, y) in rows.iter().zip(&ys) {
            let p = fit.predict(x);
            for o in 0..4 {
                assert!((p[o] - y[o]).abs() < 1e-6, "{o}: {} against {}", p[o], y[o]);
            }
        }
        let bad = [[f64::NAN; FEATURES]];
        assert!(ArmFit::fit("test", &bad, &[[0.0; 4]], 0.1, serde_json::Value::Null).is_none());
    }

    #[test]
    fn a_fit_file_with_other_features_is_refused() {
        let fit = ArmFit::builtin("blazepose-heavy").expect("shipped");
        let mut v = serde_json::to_value(fit).unwrap();
        v["features"][1] = "sz".into();
        let e = ArmFit::from_json(&v.to_string()).unwrap_err();
        assert!(e.contains("features"), "{e}");
        let mut v = serde_json::to_value(fit).unwrap();
        v["coef"].as_array_mut().unwrap().pop();
        assert!(ArmFit::from_json(&v.to_string()).is_err());
    }
}
