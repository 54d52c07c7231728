//! The building facade: a vertical plane `y = distance_m` with a grid of
//! windows, and the ground `z = 0`.

use crate::geom::{UavCamera, V3};
use serde::{Deserialize, Serialize};

/// A building facade with a grid of windows.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Building {
    /// Distance of the facade plane from the world origin along +y, m.
    pub distance_m: f64,
    /// Floors of windows.
    pub floors: usize,
    /// Windows per floor.
    pub columns: usize,
    /// Window width, m.
    pub window_w_m: f64,
    /// Window height, m.
    pub window_h_m: f64,
    /// Centre-to-centre spacing of columns, m.
    pub pitch_m: f64,
    /// Floor height, m.
    pub floor_h_m: f64,
    /// Sill height of the ground floor, m.
    pub sill_m: f64,
    /// x of the facade's centre, m.
    pub centre_x_m: f64,
}

impl Default for Building {
    /// The Gazebo building of the paper's Table 2 as we rebuild it: four
    /// windows a floor (the paper's Exp3 points at "the four bottom windows"),
    /// two floors, 3 m apart, 10 m away.
    fn default() -> Self {
        Building {
            distance_m: 10.0,
            floors: 2,
            columns: 4,
            window_w_m: 1.2,
            window_h_m: 1.4,
            pitch_m: 3.0,
            floor_h_m: 3.0,
            sill_m: 1.0,
            centre_x_m: 0.0,
        }
    }
}

/// One window of the facade: its name and its rectangle on the plane.
#[derive(Debug, Clone, PartialEq)]
pub struct Window {
    /// Name, `w1` … row-major from the bottom-left.
    pub id: String,
    /// Floor (0 = ground floor).
    pub floor: usize,
    /// Column (0 = leftmost).
    pub column: usize,
    /// Left edge x, m.
    pub x0: f64,
    /// Right edge x, m.
    pub x1: f64,
    /// Bottom z, m.
    pub z0: f64,
    /// Top z, m.
    pub z1: f64,
}

impl Window {
    /// Centre on the facade, world coordinates.
    pub fn centre(&self, facade_y: f64) -> V3 {
        [(self.x0 + self.x1) / 2.0, facade_y, (self.z0 + self.z1) / 2.0]
    }
    /// The four corners, world coordinates.
    pub fn corners(&self, y: f64) -> [V3; 4] {
        [
            [self.x0, y, self.z0],
            [self.x1, y, self.z0],
            [self.x1, y, self.z1],
            [self.x0, y, self.z1],
        ]
    }
}

/// Minimum share of a window's box inside the image for it to count as seen
/// (for detection and for ground truth: a window outside the image is none).
pub const MIN_VISIBLE: f64 = 0.5;

impl Building {
    /// Checks the numbers.
    pub fn validate(&self) -> Result<(), String> {
        if self.floors == 0 || self.columns == 0 || self.floors * self.columns > 1000 {
            return Err("a building needs 1 to 1000 windows".into());
        }
        for (k, v) in [
            ("distance_m", self.distance_m),
            ("window_w_m", self.window_w_m),
            ("window_h_m", self.window_h_m),
            ("pitch_m", self.pitch_m),
            ("floor_h_m", self.floor_h_m),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("building.{k} must be positive"));
            }
        }
        if self.window_w_m >= self.pitch_m || self.window_h_m >= self.floor_h_m {
            return Err("windows must be smaller than their spacing".into());
        }
        Ok(())
    }

    /// Every window.
    pub fn windows(&self) -> Vec<Window> {
        let mut out = Vec::with_capacity(self.floors * self.columns);
        for f in 0..self.floors {
            for c in 0..self.columns {
                let cx = self.centre_x_m + (c as f64 - (self.columns as f64 - 1.0) / 2.0) * self.pitch_m;
                let z0 = self.sill_m + f as f64 * self.floor_h_m;
                out.push(Window {
                    id: format!("w{}", f * self.columns + c + 1),
                    floor: f,
                    column: c,
                    x0: cx - self.window_w_m / 2.0,
                    x1: cx + self.window_w_m / 2.0,
                    z0,
                    z1: z0 + self.window_h_m,
                });
            }
        }
        out
    }

    /// Horizontal extent of the wall, m (one pitch beyond the outer windows).
    pub fn wall_x(&self) -> (f64, f64) {
        let half = self.columns as f64 * self.pitch_m / 2.0 + 0.5 * self.pitch_m;
        (self.centre_x_m - half, self.centre_x_m + half)
    }

    /// Height of the wall, m.
    pub fn wall_top(&self) -> f64 {
        self.sill_m + self.floors as f64 * self.floor_h_m + 0.5
    }

    /// Where the ray `o + λ·d` (λ > 0) meets the facade plane, if it does
    /// within the wall.
    pub fn cast(&self, o: V3, d: V3) -> Option<V3> {
        if d[1] <= 1e-12 {
            return None;
        }
        let lambda = (self.distance_m - o[1]) / d[1];
        if lambda <= 0.0 {
            return None;
        }
        Some([o[0] + lambda * d[0], self.distance_m, o[2] + lambda * d[2]])
    }
}

/// The projected box of a window, clipped to the image, with the share of it
/// inside; `None` when any corner is behind the camera.
pub fn window_box(cam: &UavCamera, w: &Window, facade_y: f64) -> Option<([f64; 4], f64)> {
    let mut b = [f64::INFINITY, f64::INFINITY, f64::NEG_INFINITY, f64::NEG_INFINITY];
    for c in w.corners(facade_y) {
        let (uv, _) = cam.project(c)?;
        b = [b[0].min(uv[0]), b[1].min(uv[1]), b[2].max(uv[0]), b[3].max(uv[1])];
    }
    let (iw, ih) = (f64::from(cam.intrinsics.width), f64::from(cam.intrinsics.height));
    let c = [b[0].max(0.0), b[1].max(0.0), b[2].min(iw), b[3].min(ih)];
    let full = (b[2] - b[0]) * (b[3] - b[1]);
    let inside = if c[2] > c[0] && c[3] > c[1] {
        (c[2] - c[0]) * (c[3] - c[1])
    } else {
        0.0
    };
    Some((c, if full > 0.0 { inside / full } else { 0.0 }))
}

/// Ground truth of one pointing ray: the window whose rectangle the ray
/// meets, if that window is seen by the camera; `None` otherwise (the wall,
/// the sky, or a window outside the image).
pub fn ground_truth(b: &Building, windows: &[Window], cam: &UavCamera, origin: V3, dir: V3) -> Option<String> {
    let hit = b.cast(origin, dir)?;
    let w = windows
        .iter()
        .find(|w| hit[0] >= w.x0 && hit[0] <= w.x1 && hit[2] >= w.z0 && hit[2] <= w.z1)?;
    let (_, vis) = window_box(cam, w, b.distance_m)?;
    (vis >= MIN_VISIBLE).then(|| w.id.clone())
}
