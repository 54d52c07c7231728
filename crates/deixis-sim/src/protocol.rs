//! The seed paper's experiments rebuilt: Table 2 (Gazebo simulation) and
//! Table 3 (Kobe Fire Academy, here simulated), and user-written scenarios.

use crate::geom::{sub, unit, UavCamera, V3};
use crate::human::{Human, Pose};
use crate::observe::{simulate_trial, trial_seed, Noise, TrialSpec};
use crate::scene::Building;
use deixis_core::anthropometry::Proportions;
use deixis_core::calibration::{Calibration, PAPER_CALIBRATION_DISTANCE_M};
use deixis_core::camera::Camera;
use deixis_core::log::{Frame, Header, Log, Truth};
use deixis_core::skeleton::Skeleton;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde_json::json;

/// A user of a protocol.
#[derive(Debug, Clone, PartialEq)]
pub struct User {
    /// Name.
    pub name: String,
    /// Stature, m.
    pub height_m: f64,
    /// How the user's body departs from the average proportions.
    pub proportions: Proportions,
}

/// Spread of a person's segment lengths around the stature-scaled average
/// (σ, as a fraction): about 4% in adult anthropometric surveys.
pub const SEGMENT_SIGMA: f64 = 0.04;

impl User {
    /// A user of average proportions.
    pub fn average(name: &str, height_m: f64) -> User {
        User {
            name: name.into(),
            height_m,
            proportions: Proportions::AVERAGE,
        }
    }

    /// A user whose segments vary by [`SEGMENT_SIGMA`] (seeded by the name).
    pub fn varied(name: &str, height_m: f64, seed: u64) -> User {
        let mut rng = ChaCha8Rng::seed_from_u64(trial_seed(seed, &format!("body-{name}")));
        let mut f = || (1.0 + SEGMENT_SIGMA * crate::observe::normal(&mut rng)).clamp(0.88, 1.12);
        let proportions = Proportions {
            torso: f(),
            shoulders: f(),
            upper_arm: f(),
            forearm: f(),
        };
        User {
            name: name.into(),
            height_m,
            proportions,
        }
    }

    /// The user standing at (x, y) facing the building, arms hanging.
    pub fn standing_at(&self, position_m: [f64; 2]) -> Human {
        Human {
            position_m,
            heading_rad: 0.0,
            height_m: self.height_m,
            pose: Pose::Hanging,
            proportions: self.proportions,
        }
    }

    /// The user's real torso (neck to mid-hip), m: what they would measure.
    pub fn torso_m(&self) -> f64 {
        deixis_core::anthropometry::TORSO * self.height_m * self.proportions.torso
    }
}

/// A protocol: users, trials, and the noise of its perception.
#[derive(Debug, Clone, PartialEq)]
pub struct Protocol {
    /// Name (`table2`, `table3`, or the scenario's).
    pub name: String,
    /// Intrinsics of the UAV camera.
    pub camera: Camera,
    /// Observation model.
    pub noise: Noise,
    /// Users; each has its own calibration.
    pub users: Vec<User>,
    /// Trials with the index of their user.
    pub trials: Vec<(TrialSpec, usize)>,
}

/// The decision-window frame rate of the paper's SLAM pipeline: 16 fps.
pub const PAPER_FPS: f64 = 16.0;

/// Table 2's fixed pointing angles (azimuth right of straight ahead,
/// elevation), degrees. The paper's Fig. 9 shows three fixed angles chosen so
/// that some land on windows and others on the wall or out of view. The
/// paper's Exp1 ground truth is 29% windows (25% TP + 4% FN); these three
/// were searched so that 7 of the 24 gestures (29%) hit a window with the
/// building at 10 m and again at 20 m (Exp2).
pub const TABLE2_ANGLES_DEG: [(f64, f64); 3] = [(-38.0, 5.0), (10.0, 2.0), (14.0, 11.0)];

/// Table 2's user positions (x, distance from the UAV), m: 8 positions in 3
/// rows at 3, 5 and 7 m (the paper's Fig. 8), spread across the view.
pub const TABLE2_POSITIONS: [(f64, f64, i64); 8] = [
    (-1.0, 3.0, 1),
    (0.0, 3.0, 1),
    (1.0, 3.0, 1),
    (-1.6, 5.0, 2),
    (0.0, 5.0, 2),
    (1.6, 5.0, 2),
    (-2.2, 7.0, 3),
    (2.2, 7.0, 3),
];

/// Direction of (azimuth, elevation) relative to a person facing +y.
pub fn angles_dir(az_deg: f64, el_deg: f64) -> V3 {
    let (az, el) = (az_deg.to_radians(), el_deg.to_radians());
    [az.sin() * el.cos(), az.cos() * el.cos(), el.sin()]
}

/// Points the arm of `h` at world point `target` (right arm for targets on
/// the right or ahead, unless `right` forces one).
pub fn point_at(h: &Human, target: V3, right: Option<bool>) -> Pose {
    let right = right.unwrap_or_else(|| h.on_right(target));
    let s = h.joints()[if right {
        deixis_core::skeleton::joint::R_SHOULDER
    } else {
        deixis_core::skeleton::joint::L_SHOULDER
    }];
    Pose::Point {
        right,
        dir: unit(sub(target, s)),
    }
}

/// Table 2, as the paper describes its Gazebo runs: the UAV 2.5 m high, 8
/// user positions, Exp0 (2D) and Exp1 (3D) with the building at 10 m and 3
/// fixed angles, Exp2 as Exp1 at 20 m, Exp3 at 10 m pointing at each of the 4
/// bottom windows; 4 s at 16 fps.
pub fn table2(repeat: usize) -> Protocol {
    let camera = Camera::BEBOP2;
    let uav = |_: f64| UavCamera {
        intrinsics: camera,
        position_m: [0.0, 0.0, 2.5],
        yaw_rad: 0.0,
        pitch_rad: 8f64.to_radians(),
    };
    // Gazebo's human is one standard model: average proportions.
    let user = User::average("gazebo", 1.75);
    let mut trials = Vec::new();
    let frames = (4.0 * PAPER_FPS) as usize;
    for rep in 0..repeat.max(1) {
        let suffix = if rep == 0 {
            String::new()
        } else {
            format!("-r{}", rep + 1)
        };
        for (exp, dist) in [("exp0", 10.0), ("exp1", 10.0), ("exp2", 20.0), ("exp3", 10.0)] {
            let building = Building {
                distance_m: dist,
                ..Building::default()
            };
            for (pi, &(x, y, row)) in TABLE2_POSITIONS.iter().enumerate() {
                let base = user.standing_at([x, y]);
                let poses: Vec<(String, Pose)> = if exp == "exp3" {
                    building
                        .windows()
                        .iter()
                        .filter(|w| w.floor == 0)
                        .map(|w| (w.id.clone(), point_at(&base, w.centre(building.distance_m), None)))
                        .collect()
                } else {
                    TABLE2_ANGLES_DEG
                        .iter()
                        .enumerate()
                        .map(|(ai, &(az, el))| {
                            (
                                format!("a{}", ai + 1),
                                Pose::Point {
                                    right: az >= 0.0,
                                    dir: angles_dir(az, el),
                                },
                            )
                        })
                        .collect()
                };
                for (label, pose) in poses {
                    let spec = TrialSpec {
                        name: format!("{exp}-p{}-{label}{suffix}", pi + 1),
                        experiment: exp.into(),
                        row,
                        building: building.clone(),
                        camera: uav(dist),
                        human: Human { pose, ..base },
                        frames,
                        fps: PAPER_FPS,
                        t0: 0.0,
                    };
                    trials.push((spec, 0));
                }
            }
        }
    }
    // Gazebo: a perfect aim and a still UAV; no bystander in the paper's world.
    let noise = Noise {
        bystander_prob: 0.0,
        ..Noise::default()
    };
    Protocol {
        name: "table2".into(),
        camera,
        noise,
        users: vec![user],
        trials,
    }
}

/// The building of the real-world experiment as we rebuild it: 5 windows on
/// each of 3 floors (the paper gives an effective range "up to the 3rd
/// floor" and users pointed at ten windows each).
pub fn table3_building() -> Building {
    Building {
        distance_m: 0.0,
        floors: 3,
        columns: 5,
        window_w_m: 1.2,
        window_h_m: 1.5,
        pitch_m: 3.5,
        floor_h_m: 3.0,
        sill_m: 1.0,
        centre_x_m: 0.0,
    }
}

/// A spot of Table 3 (column `col` 0–2, row `row` 0–3, the facade at
/// `facade_y`): the UAV 2–5 m behind the user and 1.7–3 m high, up to 1 m to
/// the side, facing the building turned half-way towards its centre, pitched
/// so that the user's hips stay in view; and where the user stands.
fn table3_spot(rng: &mut ChaCha8Rng, camera: Camera, col: usize, row: usize, facade_y: f64) -> (UavCamera, [f64; 2]) {
    let x = (col as f64 - 1.0) * 6.0;
    let y = facade_y - (10.0 + 5.0 * row as f64);
    let back = 2.0 + 3.0 * rng.gen::<f64>();
    let height = 1.7 + 1.3 * rng.gen::<f64>();
    let lateral = (rng.gen::<f64>() - 0.5) * 2.0;
    let cam_pos = [x + lateral, y - back, height];
    let yaw = 0.5 * (-cam_pos[0]).atan2(facade_y - cam_pos[1]);
    let pitch = ((height - 0.9).atan2(back) - 18f64.to_radians()).clamp(-10f64.to_radians(), 15f64.to_radians());
    let uav = UavCamera {
        intrinsics: camera,
        position_m: cam_pos,
        yaw_rad: yaw,
        pitch_rad: pitch,
    };
    (uav, [x, y])
}

/// A trial of the paper's kind: 16 fps from t = 0.
fn paper_spec(
    name: String,
    experiment: &str,
    row: i64,
    building: &Building,
    camera: UavCamera,
    human: Human,
    frames: usize,
) -> TrialSpec {
    TrialSpec {
        name,
        experiment: experiment.into(),
        row,
        building: building.clone(),
        camera,
        human,
        frames,
        fps: PAPER_FPS,
        t0: 0.0,
    }
}

/// Where a user of the gesture protocol faces: (name, heading, row label).
pub const FACINGS: [(&str, f64, i64); 3] = [
    ("away", 0.0, 1),
    ("camera", std::f64::consts::PI, 2),
    ("side", std::f64::consts::FRAC_PI_2, 3),
];

/// Non-pointing trials on Table 3's ground (gesture recognition): at two
/// spots per user of Table 3's six, every [`Gesture`](crate::human::Gesture),
/// idle standing and the T-pose, each facing away from the UAV (towards the
/// building), towards it and side on; and pointing while facing the UAV (the
/// facade is then behind the user: no window is meant). Every trial's truth
/// is none; row 1/2/3 is the facing. 5 s each, Table 3's noise.
pub fn gestures(repeat: usize, seed: u64) -> Protocol {
    let t3 = table3(1, seed);
    let camera = t3.camera;
    let facade_y = 30.0;
    let building = Building {
        distance_m: facade_y,
        ..table3_building()
    };
    let windows = building.windows();
    let frames = (5.0 * PAPER_FPS) as usize;
    let mut trials = Vec::new();
    for rep in 0..repeat.max(1) {
        for (ui, u) in t3.users.iter().enumerate() {
            for k in 0..2 {
                let spot = (ui * 5 + k * 7) % 12;
                let name0 = format!("g-{}-s{}-r{}", u.name, spot + 1, rep + 1);
                let mut rng = ChaCha8Rng::seed_from_u64(trial_seed(seed, &name0));
                let (uav, at) = table3_spot(&mut rng, camera, spot % 3, spot / 3, facade_y);
                for &(fname, heading, row) in &FACINGS {
                    let base = Human {
                        heading_rad: heading,
                        ..u.standing_at(at)
                    };
                    let mut poses: Vec<(String, Pose)> = crate::human::Gesture::ALL
                        .iter()
                        .map(|g| (g.name().to_string(), Pose::Gesture(*g)))
                        .collect();
                    poses.push(("idle".into(), Pose::Hanging));
                    poses.push(("tpose".into(), Pose::TPose));
                    if fname == "camera" {
                        // Pointing at the UAV's side: forward and up a little.
                        let w = &windows[rng.gen_range(0..windows.len())];
                        let ahead = base.body_to_world([0.0, 10.0, w.centre(facade_y)[2]]);
                        poses.push(("point".into(), point_at(&base, ahead, Some(true))));
                    }
                    for (label, pose) in poses {
                        let name = format!("{name0}-{fname}-{label}");
                        let human = Human { pose, ..base };
                        trials.push((paper_spec(name, "gestures", row, &building, uav, human, frames), ui));
                    }
                }
            }
        }
    }
    Protocol {
        name: "gestures".into(),
        camera,
        noise: t3.noise,
        users: t3.users,
        trials,
    }
}

/// Table 3: 12 spots in 3 columns (left, centre, right of the building) and
/// 4 rows 10, 15, 20, 25 m from it; the UAV 2–5 m behind the user and
/// 1.7–3 m high, drifting; at each spot a T-pose negative then 10 windows,
/// 5 s each; 6 users of different heights, 6 spots each.
pub fn table3(repeat: usize, seed: u64) -> Protocol {
    let camera = Camera::BEBOP2;
    let heights = [1.58, 1.64, 1.70, 1.75, 1.81, 1.86];
    let users: Vec<User> = heights
        .iter()
        .enumerate()
        .map(|(i, &h)| User::varied(&format!("user{}", i + 1), h, seed))
        .collect();
    let frames = (5.0 * PAPER_FPS) as usize;
    let mut trials = Vec::new();
    // The facade at y = 30 m; the rows' users stand 10–25 m from it.
    let facade_y = 30.0;
    let building = Building {
        distance_m: facade_y,
        ..table3_building()
    };
    let windows = building.windows();
    for rep in 0..repeat.max(1) {
        let suffix = if rep == 0 {
            String::new()
        } else {
            format!("-r{}", rep + 1)
        };
        for (ui, u) in users.iter().enumerate() {
            for k in 0..6 {
                let spot = (ui * 2 + k) % 12;
                let (col, row) = (spot % 3, spot / 3);
                let name0 = format!("t3-{}-s{}{suffix}", u.name, spot + 1);
                let mut rng = ChaCha8Rng::seed_from_u64(trial_seed(seed, &name0));
                let (uav, at) = table3_spot(&mut rng, camera, col, row, facade_y);
                let base = u.standing_at(at);
                let mut order: Vec<usize> = (0..windows.len()).collect();
                for i in (1..order.len()).rev() {
                    order.swap(i, rng.gen_range(0..=i));
                }
                let mut gestures = vec![("tpose".to_string(), Pose::TPose)];
                for &wi in order.iter().take(10) {
                    // The paper's users wore the laser on the right arm.
                    gestures.push((
                        windows[wi].id.clone(),
                        point_at(&base, windows[wi].centre(facade_y), Some(true)),
                    ));
                }
                for (gi, (label, pose)) in gestures.into_iter().enumerate() {
                    trials.push((
                        paper_spec(
                            format!("{name0}-g{}-{label}", gi + 1),
                            "table3",
                            row as i64 + 1,
                            &building,
                            uav,
                            Human { pose, ..base },
                            frames,
                        ),
                        ui,
                    ));
                }
            }
        }
    }
    let noise = Noise {
        drift_sigma_m: 0.01,
        drift_yaw_sigma_deg: 0.05,
        aim_sigma_deg: 0.7,
        bystander_prob: 0.15,
        ..Noise::default()
    };
    Protocol {
        name: "table3".into(),
        camera,
        noise,
        users,
        trials,
    }
}

/// Simulates the user's calibration: T-pose at the paper's 3 m, facing the
/// UAV, 10 frames averaged (as `deixis calibrate` does on real frames).
pub fn simulate_calibration(camera: &Camera, user: &User, noise: &Noise, seed: u64) -> Calibration {
    let d = PAPER_CALIBRATION_DISTANCE_M;
    let cam = UavCamera {
        intrinsics: *camera,
        position_m: [0.0, 0.0, 1.5],
        yaw_rad: 0.0,
        pitch_rad: 0.0,
    };
    let human = Human {
        position_m: [0.0, d],
        heading_rad: std::f64::consts::PI,
        height_m: user.height_m,
        pose: Pose::TPose,
        proportions: user.proportions,
    };
    let spec = TrialSpec {
        name: format!("calibration-{}", user.name),
        experiment: "calibration".into(),
        row: 0,
        building: Building {
            distance_m: 50.0,
            ..Building::default()
        },
        camera: cam,
        human,
        frames: 10,
        fps: PAPER_FPS,
        t0: 0.0,
    };
    let quiet = Noise {
        skeleton_miss: 0.0,
        keypoint_dropout: 0.0,
        bystander_prob: 0.0,
        ..noise.clone()
    };
    let (frames, _) = simulate_trial(&spec, &quiet, seed);
    let skels: Vec<Skeleton> = frames.iter().filter_map(|f| f.people.first().copied()).collect();
    let torso = user.torso_m();
    Calibration::from_tpose(&skels, d, torso, user.height_m)
        .map(|c| c.0)
        .unwrap_or_else(|| Calibration::general(camera, Some(user.height_m)))
}

/// Which calibration the simulated users get.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CalibrationMode {
    /// Each user's own, simulated T-pose calibration.
    True,
    /// The general model with the user's known height.
    GeneralWithHeight,
    /// The general model at the default height.
    General,
}

/// A simulated run: one log per user and the truth of every trial.
#[derive(Debug, Clone, PartialEq)]
pub struct SimRun {
    /// Logs, one per user, with the user's calibration in the header.
    pub logs: Vec<(String, Log)>,
    /// Truth of every trial, in trial order.
    pub truth: Vec<Truth>,
}

/// Simulates every trial of a protocol.
pub fn run(p: &Protocol, seed: u64, mode: CalibrationMode, mut progress: impl FnMut(usize, usize)) -> SimRun {
    let mut logs: Vec<(String, Log)> = p
        .users
        .iter()
        .map(|u| {
            let calibration = match mode {
                CalibrationMode::True => simulate_calibration(&p.camera, u, &p.noise, seed),
                CalibrationMode::GeneralWithHeight => Calibration::general(&p.camera, Some(u.height_m)),
                CalibrationMode::General => Calibration::general(&p.camera, None),
            };
            let header = Header {
                camera: p.camera,
                calibration: Some(calibration),
                keypoints: None,
                meta: Some(json!({"source": "deixis-sim", "protocol": p.name, "user": u.name, "height_m": u.height_m, "seed": seed})),
            };
            (format!("{}-{}", p.name, u.name), Log { header, frames: Vec::new() })
        })
        .collect();
    let mut truth = Vec::with_capacity(p.trials.len());
    for (i, (spec, ui)) in p.trials.iter().enumerate() {
        let (frames, t): (Vec<Frame>, Truth) = simulate_trial(spec, &p.noise, seed);
        if let Some(l) = logs.get_mut(*ui) {
            l.1.frames.extend(frames);
        }
        truth.push(t);
        progress(i + 1, p.trials.len());
    }
    SimRun { logs, truth }
}

/// One stretch of an untrimmed stream: what the user does from `t0` to
/// `t1` (s) and the window meant (pointing at a window), or none.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    /// Start, s.
    pub t0: f64,
    /// End, s (the last frame's time plus one frame).
    pub t1: f64,
    /// What the user does: `point`, a gesture's name, or `idle`.
    pub what: String,
    /// The window pointed at (a point that meets no window is none).
    pub window: Option<String>,
}

impl Segment {
    /// Whether the user points in it.
    pub fn pointing(&self) -> bool {
        self.what == "point"
    }
}

/// An untrimmed stream: one log whose frames carry no `trial`, and what
/// happened when.
#[derive(Debug, Clone, PartialEq)]
pub struct Stream {
    /// The stream's name.
    pub name: String,
    /// The log (the user's own T-pose calibration in its header).
    pub log: Log,
    /// The stretches, in time order, covering the stream.
    pub segments: Vec<Segment>,
}

/// Length of an untrimmed stream, s.
pub const STREAM_S: f64 = 60.0;

/// Untrimmed streams (gesture segmentation): `count` streams of
/// [`STREAM_S`] each, Table 3's users, spots, building and noise. In each,
/// the user (facing the building) stands idle for 3 s, then alternates 4–7 s
/// of other movement (every [`Gesture`](crate::human::Gesture), idle
/// standing) with 3–6 s of pointing at a window; the last stretch is cut at
/// the stream's end. Changes of pose are instant (no transition movement).
pub fn untrimmed(count: usize, seed: u64) -> Vec<Stream> {
    let t3 = table3(1, seed);
    let camera = t3.camera;
    let facade_y = 30.0;
    let building = Building {
        distance_m: facade_y,
        ..table3_building()
    };
    let windows = building.windows();
    let mut out = Vec::with_capacity(count);
    for k in 0..count {
        let ui = k % t3.users.len();
        let u = &t3.users[ui];
        let name = format!("stream-{}-{}", k + 1, u.name);
        let mut rng = ChaCha8Rng::seed_from_u64(trial_seed(seed, &name));
        let spot = (k * 5) % 12;
        let (uav, at) = table3_spot(&mut rng, camera, spot % 3, spot / 3, facade_y);
        let base = u.standing_at(at);
        let mut others: Vec<(String, Pose)> = crate::human::Gesture::ALL
            .iter()
            .map(|g| (g.name().to_string(), Pose::Gesture(*g)))
            .collect();
        others.push(("idle".into(), Pose::Hanging));
        let header = Header {
            camera: t3.camera,
            calibration: Some(simulate_calibration(&t3.camera, u, &t3.noise, seed)),
            keypoints: None,
            meta: Some(
                json!({"source": "deixis-sim", "protocol": "untrimmed", "user": u.name, "height_m": u.height_m, "seed": seed}),
            ),
        };
        let mut log = Log {
            header,
            frames: Vec::new(),
        };
        let mut segments = Vec::new();
        let mut t = 0.0;
        let mut i = 0;
        while t < STREAM_S - 1e-9 {
            let (what, pose, dur): (String, Pose, f64) = if i == 0 {
                ("idle".to_string(), Pose::Hanging, 3.0)
            } else if i % 2 == 1 {
                let (label, pose) = others[rng.gen_range(0..others.len())].clone();
                (label, pose, rng.gen_range(4.0..7.0))
            } else {
                let w = &windows[rng.gen_range(0..windows.len())];
                (
                    "point".to_string(),
                    point_at(&base, w.centre(facade_y), Some(true)),
                    rng.gen_range(3.0..6.0),
                )
            };
            let frames = ((dur.min(STREAM_S - t) * PAPER_FPS).round() as usize).max(1);
            let spec = TrialSpec {
                t0: t,
                ..paper_spec(
                    format!("{name}-{}-{what}", i + 1),
                    "untrimmed",
                    1,
                    &building,
                    uav,
                    Human { pose, ..base },
                    frames,
                )
            };
            let (mut fs, truth) = simulate_trial(&spec, &t3.noise, seed);
            for f in &mut fs {
                f.trial = None;
            }
            log.frames.extend(fs);
            let t1 = t + frames as f64 / PAPER_FPS;
            segments.push(Segment {
                t0: t,
                t1,
                what,
                window: truth.window,
            });
            t = t1;
            i += 1;
        }
        out.push(Stream { name, log, segments });
    }
    out
}
