//! Bundle adjustment: Levenberg–Marquardt over camera poses and points,
//! minimising the Huber-robust reprojection error in pixels (each keypoint
//! weighted by 1/σ² of its pyramid level), the points eliminated by the Schur
//! complement so that only the dense 6F × 6F camera system is factorised.

use crate::geometry::{Intrinsics, Se3};
use crate::pnp::{projection_jacobian, CHI2_2D};
use nalgebra::{DMatrix, DVector, Matrix3, Matrix6x3, Vector2, Vector3};

/// One measurement: camera `camera` sees point `point` at `pixel`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Edge {
    /// Index into the cameras.
    pub camera: usize,
    /// Index into the points.
    pub point: usize,
    /// Measured pixel (undistorted).
    pub pixel: [f64; 2],
    /// 1 / σ² of the measurement.
    pub inv_sigma2: f64,
}

/// A bundle adjustment problem; poses and points are updated in place.
#[derive(Debug, Clone, Default)]
pub struct Problem {
    /// Camera poses (`camera_from_world`).
    pub cameras: Vec<Se3>,
    /// Which cameras are held fixed (the gauge, and keyframes outside the
    /// local window).
    pub fixed: Vec<bool>,
    /// Points in the world.
    pub points: Vec<Vector3<f64>>,
    /// Measurements.
    pub edges: Vec<Edge>,
}

/// What an adjustment did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Report {
    /// Robust cost before.
    pub initial_cost: f64,
    /// Robust cost after.
    pub final_cost: f64,
    /// Iterations run.
    pub iterations: usize,
}

fn huber(e2: f64) -> (f64, f64) {
    // (cost, weight) of the Huber loss at δ² = 5.991 on a squared error.
    let d = CHI2_2D.sqrt();
    if e2 <= CHI2_2D {
        (e2, 1.0)
    } else {
        let e = e2.sqrt();
        (2.0 * d * e - CHI2_2D, d / e)
    }
}

impl Problem {
    /// The robust cost, or infinity when a used point is behind its camera.
    pub fn cost(&self, k: &Intrinsics, active: &[bool]) -> f64 {
        let mut c = 0.0;
        for (e, &a) in self.edges.iter().zip(active) {
            if !a {
                continue;
            }
            let p = self.cameras[e.camera].apply(&self.points[e.point]);
            let Some(q) = k.project(&p) else { return f64::INFINITY };
            let e2 = ((q[0] - e.pixel[0]).powi(2) + (q[1] - e.pixel[1]).powi(2)) * e.inv_sigma2;
            c += huber(e2).0;
        }
        c
    }

    /// The squared error (in σ² units) of every edge; infinity behind.
    pub fn errors2(&self, k: &Intrinsics) -> Vec<f64> {
        self.edges
            .iter()
            .map(|e| {
                let p = self.cameras[e.camera].apply(&self.points[e.point]);
                k.project(&p).map_or(f64::INFINITY, |q| {
                    ((q[0] - e.pixel[0]).powi(2) + (q[1] - e.pixel[1]).powi(2)) * e.inv_sigma2
                })
            })
            .collect()
    }

    /// Runs up to `iterations` Levenberg–Marquardt steps over the edges
    /// flagged in `active`.
    pub fn optimise(&mut self, k: &Intrinsics, active: &[bool], iterations: usize) -> Report {
        let nc = self.cameras.len();
        let np = self.points.len();
        // Free cameras' positions in the reduced system.
        let mut slot = vec![usize::MAX; nc];
        let mut nf = 0;
        for (i, s) in slot.iter_mut().enumerate() {
            if !self.fixed.get(i).copied().unwrap_or(false) {
                *s = nf;
                nf += 1;
            }
        }
        // Edges grouped by point.
        let mut by_point: Vec<Vec<usize>> = vec![Vec::new(); np];
        for (i, e) in self.edges.iter().enumerate() {
            if active.get(i).copied().unwrap_or(false) && e.point < np && e.camera < nc {
                by_point[e.point].push(i);
            }
        }
        let initial = self.cost(k, active);
        let mut cost = initial;
        let mut lambda = 1e-4;
        let mut done = 0;
        if !cost.is_finite() {
            return Report {
                initial_cost: initial,
                final_cost: cost,
                iterations: 0,
            };
        }
        // Per-edge Jacobians, reused between damping trials.
        let mut jc: Vec<nalgebra::Matrix2x6<f64>> = vec![nalgebra::Matrix2x6::zeros(); self.edges.len()];
        let mut jp: Vec<nalgebra::Matrix2x3<f64>> = vec![nalgebra::Matrix2x3::zeros(); self.edges.len()];
        let mut res: Vec<(Vector2<f64>, f64)> = vec![(Vector2::zeros(), 0.0); self.edges.len()];
        for _ in 0..iterations {
            done += 1;
            for (i, e) in self.edges.iter().enumerate() {
                if !active.get(i).copied().unwrap_or(false) {
                    continue;
                }
                let cam = &self.cameras[e.camera];
                let c = cam.apply(&self.points[e.point]);
                let Some(q) = k.project(&c) else { continue };
                let r = Vector2::new(q[0] - e.pixel[0], q[1] - e.pixel[1]);
                let (_, w) = huber(r.norm_squared() * e.inv_sigma2);
                let j = projection_jacobian(k, &c);
                let sk = Matrix3::new(0.0, c.z, -c.y, -c.z, 0.0, c.x, c.y, -c.x, 0.0);
                jc[i].fixed_view_mut::<2, 3>(0, 0).copy_from(&(j * sk));
                jc[i].fixed_view_mut::<2, 3>(0, 3).copy_from(&j);
                jp[i] = j * cam.r;
                res[i] = (r, w * e.inv_sigma2);
            }
            // Blocks of the normal equations.
            let mut u = vec![nalgebra::Matrix6::<f64>::zeros(); nf];
            let mut gc = vec![nalgebra::Vector6::<f64>::zeros(); nf];
            let mut v = vec![Matrix3::<f64>::zeros(); np];
            let mut gp = vec![Vector3::<f64>::zeros(); np];
            let mut wblk: Vec<Matrix6x3<f64>> = vec![Matrix6x3::zeros(); self.edges.len()];
            for (j, edges) in by_point.iter().enumerate() {
                for &i in edges {
                    let e = &self.edges[i];
                    let (r, w) = res[i];
                    v[j] += jp[i].transpose() * jp[i] * w;
                    gp[j] += jp[i].transpose() * r * w;
                    let s = slot[e.camera];
                    if s != usize::MAX {
                        u[s] += jc[i].transpose() * jc[i] * w;
                        gc[s] += jc[i].transpose() * r * w;
                        wblk[i] = jc[i].transpose() * jp[i] * w;
                    }
                }
            }
            let mut accepted = false;
            for _ in 0..6 {
                // Damped point blocks, inverted.
                let vinv: Vec<Option<Matrix3<f64>>> = v
                    .iter()
                    .map(|m| {
                        let mut d = *m;
                        for a in 0..3 {
                            d[(a, a)] += lambda * (1.0 + m[(a, a)]);
                        }
                        d.try_inverse()
                    })
                    .collect();
                let mut s = DMatrix::<f64>::zeros(6 * nf, 6 * nf);
                let mut rhs = DVector::<f64>::zeros(6 * nf);
                for c in 0..nf {
                    let mut d = u[c];
                    for a in 0..6 {
                        d[(a, a)] += lambda * (1.0 + u[c][(a, a)]);
                    }
                    s.fixed_view_mut::<6, 6>(6 * c, 6 * c).copy_from(&d);
                    rhs.fixed_rows_mut::<6>(6 * c).copy_from(&(-gc[c]));
                }
                for (j, edges) in by_point.iter().enumerate() {
                    let Some(vi) = vinv[j] else { continue };
                    for &a in edges {
                        let sa = slot[self.edges[a].camera];
                        if sa == usize::MAX {
                            continue;
                        }
                        let wv = wblk[a] * vi;
                        let mut r = rhs.fixed_rows_mut::<6>(6 * sa);
                        r += wv * gp[j];
                        for &b in edges {
                            let sb = slot[self.edges[b].camera];
                            if sb == usize::MAX {
                                continue;
                            }
                            let mut blk = s.fixed_view_mut::<6, 6>(6 * sa, 6 * sb);
                            blk -= wv * wblk[b].transpose();
                        }
                    }
                }
                let dc = if nf == 0 {
                    Some(DVector::<f64>::zeros(0))
                } else {
                    s.cholesky().map(|ch| ch.solve(&rhs))
                };
                let Some(dc) = dc else {
                    lambda *= 10.0;
                    continue;
                };
                let cams_before = self.cameras.clone();
                let pts_before = self.points.clone();
                for (i, cam) in self.cameras.iter_mut().enumerate() {
                    let sl = slot[i];
                    if sl != usize::MAX {
                        let d = dc.fixed_rows::<6>(6 * sl);
                        *cam = cam.perturb(&[d[0], d[1], d[2], d[3], d[4], d[5]]);
                    }
                }
                for (j, edges) in by_point.iter().enumerate() {
                    let Some(vi) = vinv[j] else { continue };
                    if edges.is_empty() {
                        continue;
                    }
                    let mut b = -gp[j];
                    for &a in edges {
                        let sa = slot[self.edges[a].camera];
                        if sa != usize::MAX {
                            b -= wblk[a].transpose() * dc.fixed_rows::<6>(6 * sa);
                        }
                    }
                    self.points[j] += vi * b;
                }
                let new_cost = self.cost(k, active);
                if new_cost.is_finite() && new_cost < cost {
                    let gain = (cost - new_cost) / cost.max(1e-300);
                    cost = new_cost;
                    lambda = (lambda * 0.2).max(1e-12);
                    accepted = true;
                    if gain < 1e-8 {
                        return Report {
                            initial_cost: initial,
                            final_cost: cost,
                            iterations: done,
                        };
                    }
                    break;
                }
                self.cameras = cams_before;
                self.points = pts_before;
                lambda *= 10.0;
            }
            if !accepted {
                break;
            }
        }
        for c in &mut self.cameras {
            *c = c.orthonormalised();
        }
        Report {
            initial_cost: initial,
            final_cost: cost,
            iterations: done,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn noisy_start_converges_to_the_truth() {
        let k = Intrinsics {
            fx: 500.0,
            fy: 500.0,
            cx: 320.0,
            cy: 240.0,
        };
        let truth: Vec<Se3> = (0..4)
            .map(|i| Se3::IDENTITY.perturb(&[0.0, 0.03 * i as f64, 0.0, -0.3 * i as f64, 0.0, 0.0]))
            .collect();
        let pts: Vec<Vector3<f64>> = (0..60)
            .map(|i| {
                let a = i as f64;
                Vector3::new(
                    (a * 0.37).sin() * 2.0,
                    (a * 0.71).cos() * 1.5,
                    6.0 + (a * 0.13).sin() * 2.0,
                )
            })
            .collect();
        let mut edges = Vec::new();
        for (c, cam) in truth.iter().enumerate() {
            for (j, p) in pts.iter().enumerate() {
                let q = k.project(&cam.apply(p)).unwrap_or([0.0, 0.0]);
                edges.push(Edge {
                    camera: c,
                    point: j,
                    pixel: q,
                    inv_sigma2: 1.0,
                });
            }
        }
        // Two cameras fixed (the gauge, scale included); the others and
        // every point disturbed.
        let mut pb = Problem {
            cameras: truth.clone(),
            fixed: vec![true, true, false, false],
            points: pts.iter().map(|p| p + Vector3::new(0.05, -0.04, 0.1)).collect(),
            edges,
        };
        pb.cameras[2] = pb.cameras[2].perturb(&[0.01, -0.01, 0.005, 0.05, 0.02, -0.03]);
        pb.cameras[3] = pb.cameras[3].perturb(&[-0.01, 0.02, 0.0, -0.04, 0.01, 0.05]);
        let active = vec![true; pb.edges.len()];
        let r = pb.optimise(&k, &active, 30);
        assert!(r.final_cost < 1e-8, "{r:?}");
        for (c, t) in pb.cameras.iter().zip(&truth) {
            assert!((c.r - t.r).norm() < 1e-6 && (c.t - t.t).norm() < 1e-6);
        }
    }
}
