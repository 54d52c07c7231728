//! A rendered flight for the live procedure: the pixel-level simulator's
//! facade and a rigged, clothed person ([`deixis_sim::body`]) going through
//! what `deixis live` expects of a user, with the truth of each phase.
//!
//! The drone (the Bebop 2 camera, 2.5 m high, pitched 8° down, as in
//! Table 2) slides 1 m sideways to the spot it hovers at; the user stands
//! [`Script::distance_m`] ahead of it with the building 10 m away; the user
//! faces the drone in a T-pose, turns to the building, points at one
//! ground-floor window, lowers the arm, raises the other hand (the confirm
//! gesture), and lowers it.

use crate::{PipelineError, SourceFrame};
use deixis_core::camera::Camera;
use deixis_sim::body::{ArmsPose, Body, BodyAssets, Look, Posed};
use deixis_sim::geom::{add, mul, sub, unit, UavCamera, V3};
use deixis_sim::human::{Human, HANG};
use deixis_sim::observe::trial_seed;
use deixis_sim::pixels::{render, Facade};
use deixis_sim::scene::Building;

/// One phase of the script: what the user does, for how long.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Act {
    /// Arms hanging, facing the building, while the drone slides.
    Slide,
    /// Facing the drone, arms out to the sides.
    TPose,
    /// Facing the building, arms hanging.
    Stand,
    /// Facing the building, pointing at the window.
    Point,
    /// Facing the building, the other hand raised above the head.
    Confirm,
}

impl Act {
    /// Every act.
    pub const ALL: [Act; 5] = [Act::Slide, Act::TPose, Act::Stand, Act::Point, Act::Confirm];

    /// The phases of a script from `NAME:SECONDS,…` (`slide:1.5,t-pose:2.5,…`).
    pub fn parse_script(text: &str) -> Result<Vec<(Act, f64)>, String> {
        text.split(',')
            .map(|part| {
                let (name, secs) = part
                    .trim()
                    .split_once(':')
                    .ok_or_else(|| format!("`{part}`: NAME:SECONDS"))?;
                let act = Act::ALL
                    .into_iter()
                    .find(|a| a.name() == name.trim())
                    .ok_or_else(|| format!("`{name}`: not an act (slide, t-pose, stand, point, confirm)"))?;
                let s: f64 = secs
                    .trim()
                    .parse()
                    .map_err(|_| format!("`{secs}`: not a number of seconds"))?;
                if !(s.is_finite() && (0.0..=600.0).contains(&s)) {
                    return Err(format!("`{part}`: 0 to 600 seconds"));
                }
                Ok((act, s))
            })
            .collect()
    }

    /// The phase's name in the truth file.
    pub fn name(self) -> &'static str {
        match self {
            Act::Slide => "slide",
            Act::TPose => "t-pose",
            Act::Stand => "stand",
            Act::Point => "point",
            Act::Confirm => "confirm",
        }
    }
}

/// The flight's settings.
#[derive(Debug, Clone)]
pub struct Script {
    /// Frames per second.
    pub fps: f64,
    /// The user's distance ahead of the drone, m.
    pub distance_m: f64,
    /// The user's stature, m.
    pub height_m: f64,
    /// The ground-floor window pointed at, by column (0 = leftmost).
    pub column: usize,
    /// The phases and their lengths, s.
    pub acts: Vec<(Act, f64)>,
    /// Seed of the look (outfit, skin) and the facade's texture.
    pub seed: u64,
}

impl Default for Script {
    fn default() -> Self {
        Script {
            fps: 15.0,
            distance_m: 3.0,
            height_m: 1.75,
            column: 2,
            acts: vec![
                (Act::Slide, 1.5),
                (Act::TPose, 2.5),
                (Act::Stand, 1.0),
                (Act::Point, 3.0),
                (Act::Stand, 0.7),
                (Act::Confirm, 1.6),
                (Act::Stand, 1.0),
            ],
            seed: 1,
        }
    }
}

/// The flight, rendered a frame at a time.
pub struct Flight {
    /// The settings.
    pub script: Script,
    /// The camera (pinhole, no distortion).
    pub camera: Camera,
    /// The window pointed at (the scene's id, `w1` … from the bottom-left).
    pub window: String,
    /// The user's torso (neck to mid-hip) on the rig, m.
    pub torso_m: f64,
    facade: Facade,
    body: Body,
    spot: UavCamera,
    poses: Vec<Posed>,
    /// Per frame: the phase.
    acts: Vec<usize>,
}

/// The hanging arms.
fn hang(right: bool) -> (V3, V3) {
    let d = unit([if right { HANG[0] } else { -HANG[0] }, HANG[1], HANG[2]]);
    (d, d)
}

impl Flight {
    /// Builds the scene and poses (the body assets from their default folder).
    pub fn new(script: Script) -> Result<Flight, PipelineError> {
        if !(script.fps.is_finite() && (1.0..=120.0).contains(&script.fps)) {
            return Err(PipelineError(format!("fps {}: must be 1 to 120", script.fps)));
        }
        if !(2.0..=8.0).contains(&script.distance_m) {
            return Err(PipelineError(format!(
                "distance {} m: the user stands 2 to 8 m from the drone",
                script.distance_m
            )));
        }
        let total: f64 = script.acts.iter().map(|a| a.1).sum();
        if !(total.is_finite() && total > 0.0 && total <= 600.0) || script.acts.iter().any(|a| a.1 < 0.0) {
            return Err(PipelineError("the phases must last 0 to 600 s in all".into()));
        }
        let camera = Camera::BEBOP2;
        let building = Building {
            distance_m: 10.0,
            ..Building::default()
        };
        let windows: Vec<_> = building.windows().into_iter().filter(|w| w.floor == 0).collect();
        let w = windows
            .get(script.column)
            .ok_or_else(|| {
                PipelineError(format!(
                    "column {}: the ground floor has {} windows",
                    script.column,
                    windows.len()
                ))
            })?
            .clone();
        let assets = BodyAssets::load(&deixis_sim::body::default_dir()).map_err(|e| PipelineError(e.to_string()))?;
        let look = Look::seeded(&assets, trial_seed(script.seed, "live-look"));
        let body = Body::new(&assets, &look, script.height_m).map_err(|e| PipelineError(e.to_string()))?;
        let facade = Facade::new(&building, trial_seed(script.seed, "live-facade"));
        let spot = UavCamera {
            intrinsics: camera,
            position_m: [0.0, 0.0, 2.5],
            yaw_rad: 0.0,
            pitch_rad: 8f64.to_radians(),
        };
        let at = [0.3, script.distance_m];
        let facing = |heading: f64, arms: ArmsPose| body.pose(&arms, at, heading);
        let hanging = ArmsPose {
            right: hang(true),
            left: hang(false),
        };
        // Pointing: the arm from the rig's own shoulder at the window's centre.
        let human = Human {
            position_m: at,
            heading_rad: 0.0,
            height_m: script.height_m,
            pose: deixis_sim::human::Pose::Hanging,
            proportions: deixis_core::anthropometry::Proportions::AVERAGE,
        };
        let target = w.centre(building.distance_m);
        let right = human.on_right(target);
        let shoulder = human.body_to_world(body.shoulders()[usize::from(!right)]);
        let d = human.dir_to_body(unit(sub(target, shoulder)));
        let up = unit([0.0, 0.05, 1.0]);
        let pointing = if right {
            ArmsPose {
                right: (d, d),
                left: hang(false),
            }
        } else {
            ArmsPose {
                right: hang(true),
                left: (d, d),
            }
        };
        let confirm = if right {
            ArmsPose {
                right: hang(true),
                left: (up, up),
            }
        } else {
            ArmsPose {
                right: (up, up),
                left: hang(false),
            }
        };
        let tpose = ArmsPose {
            right: ([1.0, 0.0, 0.0], [1.0, 0.0, 0.0]),
            left: ([-1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]),
        };
        let poses = vec![
            facing(0.0, hanging),
            facing(std::f64::consts::PI, tpose),
            facing(0.0, pointing),
            facing(0.0, confirm),
        ];
        let mut acts = Vec::new();
        for (i, &(_, s)) in script.acts.iter().enumerate() {
            let n = (s * script.fps).round() as usize;
            acts.extend(std::iter::repeat_n(i, n));
        }
        let j = &poses[0].joints;
        let torso_m = deixis_sim::geom::norm(sub(
            j[deixis_core::skeleton::joint::NECK],
            j[deixis_core::skeleton::joint::MID_HIP],
        ));
        Ok(Flight {
            script,
            camera,
            window: w.id,
            torso_m,
            facade,
            body,
            spot,
            poses,
            acts,
        })
    }

    /// Frames in the flight.
    pub fn len(&self) -> usize {
        self.acts.len()
    }

    /// Whether the flight has no frame.
    pub fn is_empty(&self) -> bool {
        self.acts.is_empty()
    }

    /// The phase of frame `k`.
    pub fn act(&self, k: usize) -> Option<Act> {
        self.acts.get(k).map(|&i| self.script.acts[i].0)
    }

    /// The phases with their start and end times, s.
    pub fn phases(&self) -> Vec<(Act, f64, f64)> {
        let mut t = 0.0;
        let mut out = Vec::new();
        for &(a, s) in &self.script.acts {
            let n = (s * self.script.fps).round();
            let end = t + n / self.script.fps;
            out.push((a, t, end));
            t = end;
        }
        out
    }

    /// Where the drone is at frame `k`: sliding 1 m to the right into its
    /// spot during the first phase (if it is the slide), then hovering.
    pub fn camera_at(&self, k: usize) -> UavCamera {
        let slide = self
            .script
            .acts
            .first()
            .filter(|a| a.0 == Act::Slide)
            .map_or(0, |a| (a.1 * self.script.fps).round() as usize);
        let mut c = self.spot;
        if k < slide {
            let s = k as f64 / (slide.max(2) - 1) as f64 - 1.0;
            c.position_m = add(c.position_m, mul(c.axes()[0], s));
        }
        c
    }

    /// Renders frame `k`.
    pub fn frame(&self, k: usize) -> Result<SourceFrame, PipelineError> {
        let Some(act) = self.act(k) else {
            return Err(PipelineError(format!(
                "the flight has {} frames, not {}",
                self.len(),
                k + 1
            )));
        };
        let posed = match act {
            Act::Slide | Act::Stand => &self.poses[0],
            Act::TPose => &self.poses[1],
            Act::Point => &self.poses[2],
            Act::Confirm => &self.poses[3],
        };
        let cam = self.camera_at(k);
        let f = render(
            &self.facade,
            &cam,
            &[(&self.body, posed)],
            2.0,
            self.script.seed ^ k as u64,
        );
        let image = crate::pixels::rendered_image(f)?;
        Ok(SourceFrame {
            source: "flight".into(),
            index: k as u64,
            t: k as f64 / self.script.fps,
            image,
        })
    }
}
