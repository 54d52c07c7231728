//! The rendered people the upper-body refiner (`deixis_vision::refine`) is
//! trained and checked on: one person a frame, seen as the pixel-level
//! tables see them. 70% from 2-8 m behind and up to 0.6 of that to the
//! side, the drone 1.5-3.5 m up, pointing with either arm at a window of a
//! facade 10-25 m beyond or in a direction across Table 2's span, turned up
//! to ±20°; 15% in the calibration's T-pose facing the drone 2.5-4 m away;
//! 15% with the arms hanging, seen from behind. A pure function of the seed
//! and the person's index.

use crate::pixels::rig_skeleton;
use crate::PipelineError;
use deixis_core::camera::Camera;
use deixis_core::skeleton::Skeleton;
use deixis_sim::body::{ArmsPose, Body, BodyAssets, Look};
use deixis_sim::geom::{sub, unit, UavCamera};
use deixis_sim::pixels::{render, Facade};
use deixis_sim::render::value_hash;
use deixis_sim::scene::Building;

/// One rendered person.
#[derive(Debug)]
pub struct Scene {
    /// The frame (the Bebop 2's 856 × 480).
    pub image: image::RgbImage,
    /// The rig's joints projected.
    pub rig: Skeleton,
    /// 0 pointing, 1 the T-pose facing the drone, 2 the arms hanging.
    pub kind: u8,
    /// The pointing arm is the right one.
    pub right: bool,
    /// The outfit's index in the body assets.
    pub outfit: usize,
}

/// Person `t` of `seed`.
pub fn scene(assets: &BodyAssets, seed: u64, t: u64) -> Result<Scene, PipelineError> {
    let k = Camera::BEBOP2;
    let r = |i: i64| value_hash(seed, t as i64, i);
    let look = Look::seeded(assets, seed.wrapping_mul(1_000_003) ^ t);
    let body = Body::new(assets, &look, 1.6 + 0.25 * r(1)).map_err(|e| PipelineError(e.to_string()))?;
    let u = r(20);
    let kind: u8 = if u < 0.7 {
        0
    } else if u < 0.85 {
        1
    } else {
        2
    };
    let dist = 10.0 + 15.0 * r(2);
    let back = 2.0 + 6.0 * r(3);
    let height = 1.5 + 2.0 * r(4);
    let user_x = (r(10) - 0.5) * 1.2 * back;
    let right = r(7) < 0.5;
    let heading = (r(8) - 0.5) * 40f64.to_radians();
    let b = Building {
        distance_m: back + dist,
        floors: 3 + (r(9) * 3.0) as usize,
        columns: 5,
        pitch_m: 3.5,
        window_h_m: 1.5,
        ..Building::default()
    };
    let user = [user_x, back];
    let rest = body.rest_arms();
    let (cam, posed) = if kind == 1 {
        // The calibration's T-pose, facing the drone.
        let d = 2.5 + 1.5 * r(3);
        let cam = UavCamera {
            intrinsics: k,
            position_m: [(r(5) - 0.5) * 0.6, 0.0, 1.2 + 0.8 * r(4)],
            yaw_rad: 0.0,
            pitch_rad: 0.0,
        };
        let tpose = ArmsPose {
            right: ([1.0, 0.0, 0.0], [1.0, 0.0, 0.0]),
            left: ([-1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]),
        };
        (
            cam,
            body.pose(&tpose, [(r(10) - 0.5) * 0.6, d], std::f64::consts::PI + heading * 0.5),
        )
    } else {
        let cam = UavCamera {
            intrinsics: k,
            position_m: [(r(5) - 0.5) * 2.0, 0.0, height],
            yaw_rad: 0.0,
            pitch_rad: ((height - 0.9).atan2(back) - 18f64.to_radians()).clamp(-10f64.to_radians(), 15f64.to_radians()),
        };
        let arms = if kind == 2 {
            rest
        } else {
            let ws = b.windows();
            let w = &ws[((r(6) * ws.len() as f64) as usize).min(ws.len() - 1)];
            let target = if r(11) < 0.5 {
                let (az, el) = ((r(12) - 0.5) * 120f64.to_radians(), (-15.0 + 60.0 * r(13)).to_radians());
                let s0 = [user[0], user[1], 1.4];
                [
                    s0[0] + 10.0 * el.cos() * az.sin(),
                    s0[1] + 10.0 * el.cos() * az.cos(),
                    s0[2] + 10.0 * el.sin(),
                ]
            } else {
                w.centre(b.distance_m)
            };
            let human = deixis_sim::human::Human {
                position_m: user,
                heading_rad: heading,
                height_m: 1.7,
                pose: deixis_sim::human::Pose::Hanging,
                proportions: deixis_core::anthropometry::Proportions::AVERAGE,
            };
            let side = usize::from(!right);
            let s_world = human.body_to_world(body.shoulders()[side]);
            let dir = human.dir_to_body(unit(sub(target, s_world)));
            if right {
                ArmsPose {
                    right: (dir, dir),
                    left: rest.left,
                }
            } else {
                ArmsPose {
                    right: rest.right,
                    left: (dir, dir),
                }
            }
        };
        (cam, body.pose(&arms, user, heading))
    };
    let img = render(&Facade::new(&b, seed ^ t), &cam, &[(&body, &posed)], 2.0, t);
    let img = crate::pixels::rendered_image(img)?;
    Ok(Scene {
        image: img,
        rig: rig_skeleton(&cam, &posed.joints),
        kind,
        right,
        outfit: look.outfit,
    })
}
