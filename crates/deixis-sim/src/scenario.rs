//! Scenario files (TOML): a user's own building, flight and protocol.
//!
//! ```toml
//! name = "station-7"
//! fps = 16.0            # frame rate, Hz
//! frames = 64           # frames per trial (4 s at 16 fps)
//!
//! [camera]              # optional: the Parrot Bebop 2 at 856×480 otherwise
//! width = 856
//! height = 480
//! fx = 537.29
//! fy = 527.0
//! cx = 427.33
//! cy = 240.23
//!
//! [building]            # every field optional (defaults: the Table 2 building)
//! distance_m = 12.0
//! floors = 3
//! columns = 4
//!
//! [noise]               # every field optional (defaults: deixis_sim::observe::Noise)
//! keypoint_sigma_px = 2.5
//!
//! [[user]]
//! name = "alice"
//! height_m = 1.68
//!
//! [[trial]]
//! user = "alice"                  # default: the first user
//! position_m = [1.5, 5.0]         # where the user stands (x, y), m
//! uav_position_m = [0.0, 0.0, 2.5]
//! uav_pitch_deg = 8.0             # positive looks down
//! point_at_window = "w6"          # or point_at_m = [x, y, z],
//!                                 # or point_angles_deg = [azimuth, elevation],
//!                                 # or tpose = true
//! repeat = 3
//! row = 1
//! ```

use crate::geom::UavCamera;
use crate::human::{Human, Pose};
use crate::observe::{Noise, TrialSpec};
use crate::protocol::{angles_dir, point_at, Protocol, User};
use crate::scene::Building;
use deixis_core::camera::Camera;
use serde::Deserialize;

/// A parsed scenario.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Name of the protocol.
    #[serde(default = "default_name")]
    pub name: String,
    /// Frame rate, Hz.
    #[serde(default = "default_fps")]
    pub fps: f64,
    /// Frames per trial.
    #[serde(default = "default_frames")]
    pub frames: usize,
    /// Intrinsics (default: Bebop 2).
    #[serde(default)]
    pub camera: Option<Camera>,
    /// The building.
    #[serde(default)]
    pub building: Building,
    /// The observation model.
    #[serde(default)]
    pub noise: Noise,
    /// Users.
    #[serde(default, rename = "user")]
    pub users: Vec<UserSpec>,
    /// Trials.
    #[serde(rename = "trial")]
    pub trials: Vec<TrialFile>,
}

fn default_name() -> String {
    "scenario".into()
}
fn default_fps() -> f64 {
    16.0
}
fn default_frames() -> usize {
    64
}
fn default_height() -> f64 {
    deixis_core::anthropometry::DEFAULT_HEIGHT_M
}
fn one() -> usize {
    1
}

/// A user of a scenario.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UserSpec {
    /// Name.
    pub name: String,
    /// Stature, m.
    #[serde(default = "default_height")]
    pub height_m: f64,
}

/// A trial as written in the file.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TrialFile {
    /// The user's name (default: the first user).
    pub user: Option<String>,
    /// Ground position (x, y), m.
    pub position_m: [f64; 2],
    /// Heading, degrees (0 faces the building).
    #[serde(default)]
    pub heading_deg: f64,
    /// UAV camera position, m.
    #[serde(default = "default_uav")]
    pub uav_position_m: [f64; 3],
    /// UAV pitch, degrees, positive down.
    #[serde(default)]
    pub uav_pitch_deg: f64,
    /// UAV yaw, degrees, positive right.
    #[serde(default)]
    pub uav_yaw_deg: f64,
    /// Point at this window.
    pub point_at_window: Option<String>,
    /// Point at this world point.
    pub point_at_m: Option<[f64; 3]>,
    /// Point along (azimuth, elevation) from straight ahead, degrees.
    pub point_angles_deg: Option<[f64; 2]>,
    /// Both arms out: a negative.
    #[serde(default)]
    pub tpose: bool,
    /// `right`, `left` or `auto` (the arm on the target's side).
    #[serde(default)]
    pub arm: Option<String>,
    /// Repetitions.
    #[serde(default = "one")]
    pub repeat: usize,
    /// Row label.
    #[serde(default)]
    pub row: i64,
    /// Experiment label.
    pub experiment: Option<String>,
}

fn default_uav() -> [f64; 3] {
    [0.0, 0.0, 2.5]
}

/// The longest scenario or user name taken.
pub const MAX_NAME_CHARS: usize = 64;

/// A scenario's or user's name becomes part of file and folder names
/// (`simulate --write`, `--write-frames`): letters, digits, `.`, `_` and
/// `-`, not starting with `.`, at most [`MAX_NAME_CHARS`], so that no name
/// reaches outside the folder it is written into.
fn check_name(what: &str, name: &str) -> Result<(), String> {
    let plain = name
        .chars()
        .all(|c| c.is_ascii_alphanumeric() || matches!(c, '.' | '_' | '-'));
    if name.is_empty() || name.len() > MAX_NAME_CHARS || !plain || name.starts_with('.') {
        return Err(format!(
            "{what} `{}`: a name is 1 to {MAX_NAME_CHARS} letters, digits, `.`, `_` or `-`, not starting with `.` (it names files)",
            name.escape_debug()
        ));
    }
    Ok(())
}

/// Parses and checks a scenario.
pub fn parse(text: &str) -> Result<Scenario, String> {
    let s: Scenario = toml::from_str(text).map_err(|e| e.to_string())?;
    check_name("name", &s.name)?;
    for u in &s.users {
        check_name("user", &u.name)?;
    }
    s.building.validate()?;
    s.noise.validate()?;
    if let Some(c) = &s.camera {
        c.validate()?;
    }
    if !(s.fps.is_finite() && s.fps > 0.0) || s.frames == 0 || s.frames > 100_000 {
        return Err("fps must be positive and frames between 1 and 100000".into());
    }
    if s.trials.is_empty() {
        return Err("a scenario needs at least one [[trial]]".into());
    }
    let windows = s.building.windows();
    for (i, t) in s.trials.iter().enumerate() {
        let kinds = [
            t.point_at_window.is_some(),
            t.point_at_m.is_some(),
            t.point_angles_deg.is_some(),
            t.tpose,
        ]
        .iter()
        .filter(|b| **b)
        .count();
        if kinds != 1 {
            return Err(format!(
                "trial {}: give exactly one of point_at_window, point_at_m, point_angles_deg, tpose",
                i + 1
            ));
        }
        if let Some(w) = &t.point_at_window {
            if !windows.iter().any(|x| &x.id == w) {
                return Err(format!(
                    "trial {}: no window `{w}` (the building has w1..w{})",
                    i + 1,
                    windows.len()
                ));
            }
        }
        if let Some(u) = &t.user {
            if !s.users.iter().any(|x| &x.name == u) {
                return Err(format!("trial {}: no [[user]] named `{u}`", i + 1));
            }
        }
        if let Some(a) = &t.arm {
            if !["right", "left", "auto"].contains(&a.as_str()) {
                return Err(format!("trial {}: arm must be right, left or auto", i + 1));
            }
        }
        let all =
            t.position_m
                .iter()
                .chain(&t.uav_position_m)
                .chain([&t.heading_deg, &t.uav_pitch_deg, &t.uav_yaw_deg]);
        if all.into_iter().any(|x| !x.is_finite()) || t.repeat > 1000 {
            return Err(format!(
                "trial {}: numbers must be finite and repeat at most 1000",
                i + 1
            ));
        }
    }
    for u in &s.users {
        if !(u.height_m.is_finite() && (0.5..=2.8).contains(&u.height_m)) {
            return Err(format!("user `{}`: height_m must be 0.5 to 2.8 m", u.name));
        }
    }
    Ok(s)
}

impl Scenario {
    /// The protocol the scenario describes, each trial `repeat` times (the
    /// file's own repeats multiply).
    pub fn protocol(&self, repeat: usize) -> Protocol {
        let camera = self.camera.unwrap_or(Camera::BEBOP2);
        let users: Vec<User> = if self.users.is_empty() {
            vec![User::average("user", default_height())]
        } else {
            self.users.iter().map(|u| User::average(&u.name, u.height_m)).collect()
        };
        let windows = self.building.windows();
        let mut trials = Vec::new();
        for rep in 0..repeat.max(1) {
            for (i, t) in self.trials.iter().enumerate() {
                let ui = t
                    .user
                    .as_ref()
                    .and_then(|n| users.iter().position(|u| &u.name == n))
                    .unwrap_or(0);
                let base = Human {
                    heading_rad: t.heading_deg.to_radians(),
                    ..users[ui].standing_at(t.position_m)
                };
                let force = match t.arm.as_deref() {
                    Some("right") => Some(true),
                    Some("left") => Some(false),
                    _ => None,
                };
                let (pose, label) = if t.tpose {
                    (Pose::TPose, "tpose".to_string())
                } else if let Some(w) = &t.point_at_window {
                    let target = windows
                        .iter()
                        .find(|x| &x.id == w)
                        .map_or([0.0, self.building.distance_m, 1.5], |x| {
                            x.centre(self.building.distance_m)
                        });
                    (point_at(&base, target, force), w.clone())
                } else if let Some(p) = t.point_at_m {
                    (point_at(&base, p, force), "point".into())
                } else {
                    let [az, el] = t.point_angles_deg.unwrap_or([0.0, 0.0]);
                    (
                        Pose::Point {
                            right: force.unwrap_or(az >= 0.0),
                            dir: base.dir_to_world(angles_dir(az, el)),
                        },
                        format!("az{az}-el{el}"),
                    )
                };
                for r in 0..t.repeat.max(1) {
                    let n = rep * t.repeat.max(1) + r;
                    let spec = TrialSpec {
                        name: format!(
                            "{}-t{}-{label}{}",
                            self.name,
                            i + 1,
                            if n == 0 { String::new() } else { format!("-r{}", n + 1) }
                        ),
                        experiment: t.experiment.clone().unwrap_or_else(|| self.name.clone()),
                        row: t.row,
                        building: self.building.clone(),
                        camera: UavCamera {
                            intrinsics: camera,
                            position_m: t.uav_position_m,
                            yaw_rad: t.uav_yaw_deg.to_radians(),
                            pitch_rad: t.uav_pitch_deg.to_radians(),
                        },
                        human: Human { pose, ..base },
                        frames: self.frames,
                        fps: self.fps,
                        t0: 0.0,
                    };
                    trials.push((spec, ui));
                }
            }
        }
        Protocol {
            name: self.name.clone(),
            camera,
            noise: self.noise.clone(),
            users,
            trials,
        }
    }
}
