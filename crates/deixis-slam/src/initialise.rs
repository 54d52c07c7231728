//! Two-view map initialisation as ORB-SLAM does it: the essential matrix and
//! a homography computed side by side, the homography chosen when its score
//! holds R_H = S_H / (S_H + S_E) > 0.45 (a plane, or too little parallax for
//! the epipolar geometry), the motion of the chosen model triangulated and
//! accepted only with enough points and parallax.

use crate::geometry::{parallax, triangulate, Se3};
use crate::homography::{decompose_homography, essential_score, find_homography};
use crate::two_view::{relative_pose, RansacParams};
use nalgebra::{Matrix3, Vector3};

/// Which model the motion came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Model {
    /// The essential matrix.
    Essential,
    /// A homography.
    Homography,
}

/// Settings of the initialisation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InitParams {
    /// Fewest triangulated points.
    pub min_points: usize,
    /// Smallest median parallax of the triangulated points, degrees.
    pub min_parallax_deg: f64,
    /// RANSAC seed.
    pub seed: u64,
    /// Inlier threshold, px.
    pub threshold_px: f64,
}

impl Default for InitParams {
    fn default() -> Self {
        InitParams {
            min_points: 50,
            min_parallax_deg: 1.0,
            seed: 5,
            threshold_px: 1.5,
        }
    }
}

/// A successful initialisation: camera 2's pose (camera 1 is the origin),
/// the chosen model, R_H, and the point of every match (`None` when not
/// triangulated).
#[derive(Debug, Clone, PartialEq)]
pub struct Initialisation {
    /// `camera2_from_camera1`, unit baseline.
    pub pose: Se3,
    /// The model used.
    pub model: Model,
    /// S_H / (S_H + S_E).
    pub rh: f64,
    /// Triangulated points, in camera 1's frame.
    pub points: Vec<Option<Vector3<f64>>>,
    /// Median parallax, degrees.
    pub parallax_deg: f64,
}

/// Why an initialisation was refused.
#[derive(Debug, Clone, PartialEq)]
pub enum Refusal {
    /// Fewer than 8 matches or no model.
    NoModel,
    /// Too few points triangulated.
    FewPoints(usize),
    /// Too little parallax (degrees).
    LowParallax(f64),
    /// The homography's motions could not be told apart.
    Ambiguous,
}

/// Triangulates the matches flagged in `inl` with motion (r, t); returns the
/// points that pass ORB-SLAM's checks (in front of both cameras,
/// reprojection within `th2` (normalised units²) in both) and their
/// parallaxes, degrees.
fn check_motion(
    r: &Matrix3<f64>,
    t: &Vector3<f64>,
    x1: &[[f64; 2]],
    x2: &[[f64; 2]],
    inl: &[bool],
    th2: f64,
) -> (Vec<Option<Vector3<f64>>>, Vec<f64>) {
    let p1 = Se3::IDENTITY;
    let p2 = Se3 { r: *r, t: *t };
    let c2 = p2.centre();
    let mut pts = vec![None; x1.len()];
    let mut par = Vec::new();
    for i in 0..x1.len() {
        if !inl[i] {
            continue;
        }
        let Some(x) = triangulate(&p1, &p2, x1[i], x2[i]) else {
            continue;
        };
        let y = p2.apply(&x);
        if x.z <= 0.0 || y.z <= 0.0 {
            continue;
        }
        let e1 = (x.x / x.z - x1[i][0]).powi(2) + (x.y / x.z - x1[i][1]).powi(2);
        let e2 = (y.x / y.z - x2[i][0]).powi(2) + (y.y / y.z - x2[i][1]).powi(2);
        if e1 > th2 || e2 > th2 {
            continue;
        }
        par.push(parallax(&x, &Vector3::zeros(), &c2).to_degrees());
        pts[i] = Some(x);
    }
    (pts, par)
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 0.0;
    }
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// Initialises from matched normalised coordinates of two frames. `focal`
/// (px) converts thresholds between pixels and normalised units.
pub fn initialise(x1: &[[f64; 2]], x2: &[[f64; 2]], focal: f64, p: &InitParams) -> Result<Initialisation, Refusal> {
    if x1.len() < 8 || x2.len() != x1.len() || focal.is_nan() || focal <= 0.0 {
        return Err(Refusal::NoModel);
    }
    let th = p.threshold_px / focal;
    let rp = relative_pose(
        x1,
        x2,
        &RansacParams {
            iterations: 200,
            threshold: th,
            seed: p.seed,
        },
    );
    let hom = find_homography(x1, x2, focal, 200, p.seed ^ 0x55);
    let se = rp.as_ref().map_or(0.0, |rp| {
        let e = skew(&rp.translation) * rp.rotation;
        essential_score(&e, x1, x2, focal)
    });
    let sh = hom.as_ref().map_or(0.0, |h| h.1);
    if se + sh <= 0.0 {
        return Err(Refusal::NoModel);
    }
    let rh = sh / (sh + se);
    // 4 × χ²(2) px², as ORB-SLAM's triangulation check.
    let th2 = 4.0 * 5.991 / (focal * focal);
    let (model, r, t, pts, mut par) = if rh > 0.45 {
        let Some((h, _, inl)) = hom else {
            return Err(Refusal::NoModel);
        };
        type Hypothesis = (usize, Matrix3<f64>, Vector3<f64>, Vec<Option<Vector3<f64>>>, Vec<f64>);
        let mut best: Option<Hypothesis> = None;
        let mut second = 0usize;
        for (r, t) in decompose_homography(&h) {
            let (pts, par) = check_motion(&r, &t, x1, x2, &inl, th2);
            let n = par.len();
            if best.as_ref().is_none_or(|b| n > b.0) {
                second = best.as_ref().map_or(0, |b| b.0);
                best = Some((n, r, t, pts, par));
            } else if n > second {
                second = n;
            }
        }
        let Some((n, r, t, pts, par)) = best else {
            return Err(Refusal::NoModel);
        };
        if (second as f64) > 0.75 * n as f64 {
            return Err(Refusal::Ambiguous);
        }
        (Model::Homography, r, t, pts, par)
    } else {
        let Some(rp) = rp else { return Err(Refusal::NoModel) };
        let (pts, par) = check_motion(&rp.rotation, &rp.translation, x1, x2, &rp.inliers, th2);
        (Model::Essential, rp.rotation, rp.translation, pts, par)
    };
    if par.len() < p.min_points {
        return Err(Refusal::FewPoints(par.len()));
    }
    let med = median(&mut par);
    if med < p.min_parallax_deg {
        return Err(Refusal::LowParallax(med));
    }
    Ok(Initialisation {
        pose: Se3 { r, t },
        model,
        rh,
        points: pts,
        parallax_deg: med,
    })
}

fn skew(t: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -t.z, t.y, t.z, 0.0, -t.x, -t.y, t.x, 0.0)
}
