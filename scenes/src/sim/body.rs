//! The wearer's body: walking along the scene path with a gait (vertical
//! bob at the step frequency, lateral sway and torso yaw and roll at the
//! stride frequency, pitch at the step frequency), and the IMU that rides
//! on the centre camera.
//!
//! Frames: `world_from_ego` is the path pose (the ego frame of the ground
//! truth: origin on the ground under the wearer, x along the walking
//! heading); `ego_from_vest` adds the gait, so the cameras move with the
//! torso while the truth stays in the walking frame. Removing the gait is
//! the perception pipeline's job (IMU attitude).

use glam::{DQuat, DVec2, DVec3, EulerRot};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};
use serde::{Deserialize, Serialize};

use crate::path::Path;

pub const GRAVITY: f64 = 9.80665;

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GaitParams {
    /// Steps per second.
    pub step_hz: f64,
    /// Vertical bob amplitude (half of peak-to-peak), m.
    pub bob_m: f64,
    /// Lateral sway amplitude, m.
    pub sway_m: f64,
    /// Torso yaw oscillation amplitude, degrees.
    pub yaw_deg: f64,
    /// Torso pitch oscillation amplitude, degrees.
    pub pitch_deg: f64,
    /// Torso roll amplitude, degrees.
    pub roll_deg: f64,
    /// Speed at which the gait reaches full amplitude, m/s.
    pub full_speed_mps: f64,
    /// Height of the torso's rotation pivot (the hips), m.
    pub pivot_m: f64,
}

impl Default for GaitParams {
    fn default() -> Self {
        Self {
            step_hz: 1.8,
            bob_m: 0.02,
            sway_m: 0.02,
            yaw_deg: 3.0,
            pitch_deg: 1.0,
            roll_deg: 1.5,
            full_speed_mps: 1.2,
            pivot_m: 1.0,
        }
    }
}

/// IMU noise (defaults near the BMI055 of the D435i at 200 Hz).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ImuParams {
    pub rate_hz: f64,
    /// White noise σ per gyroscope sample, rad/s.
    pub gyro_sigma: f64,
    /// Gyroscope bias random walk, rad/s per √s.
    pub gyro_bias_walk: f64,
    /// White noise σ per accelerometer sample, m/s².
    pub accel_sigma: f64,
    /// Accelerometer bias random walk, m/s² per √s.
    pub accel_bias_walk: f64,
}

impl Default for ImuParams {
    fn default() -> Self {
        Self { rate_hz: 200.0, gyro_sigma: 0.0035, gyro_bias_walk: 1e-4, accel_sigma: 0.02, accel_bias_walk: 1e-3 }
    }
}

/// A rigid pose: `p_in_parent = rot * p_in_child + trans`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pose {
    pub rot: DQuat,
    pub trans: DVec3,
}

impl Pose {
    pub const IDENTITY: Pose = Pose { rot: DQuat::IDENTITY, trans: DVec3::ZERO };

    pub fn mul(&self, child: &Pose) -> Pose {
        Pose { rot: self.rot * child.rot, trans: self.rot * child.trans + self.trans }
    }

    pub fn point(&self, p: DVec3) -> DVec3 {
        self.rot * p + self.trans
    }
}

/// The wearer walking a path with a gait over ground of gradient `slope`.
#[derive(Clone, Debug)]
pub struct Body {
    pub path: Path,
    pub gait: GaitParams,
    pub slope: DVec2,
}

/// Half-width of the window over which speed is averaged for the gait
/// amplitude, s: it ramps the gait up and down instead of switching it.
const SPEED_WINDOW_S: f64 = 0.5;

impl Body {
    /// Mean path speed over ±SPEED_WINDOW_S.
    fn smoothed_speed(&self, t: f64) -> f64 {
        const N: usize = 21;
        (0..N)
            .map(|i| self.path.sample(t - SPEED_WINDOW_S + 2.0 * SPEED_WINDOW_S * i as f64 / (N - 1) as f64).v.length())
            .sum::<f64>()
            / N as f64
    }

    /// Ego (walking) frame in the world: on the ground under the wearer.
    pub fn world_from_ego(&self, t: f64) -> Pose {
        let s = self.path.sample(t);
        Pose { rot: DQuat::from_rotation_z(s.heading), trans: s.p.extend(self.slope.dot(s.p)) }
    }

    /// The vest (torso) relative to the walking frame.
    pub fn ego_from_vest(&self, t: f64) -> Pose {
        let g = &self.gait;
        let a = (self.smoothed_speed(t) / g.full_speed_mps).clamp(0.0, 1.0);
        let phase = std::f64::consts::TAU * g.step_hz * t;
        let (step, stride) = (phase.cos(), (0.5 * phase).sin());
        let rot = DQuat::from_euler(
            EulerRot::ZYX,
            (g.yaw_deg * a * stride).to_radians(),
            (g.pitch_deg * a * phase.sin()).to_radians(),
            (g.roll_deg * a * stride).to_radians(),
        );
        let pivot = DVec3::new(0.0, 0.0, g.pivot_m);
        let offset = DVec3::new(0.0, g.sway_m * a * stride, g.bob_m * a * step);
        // Rotate about the hips, then offset.
        Pose { rot, trans: offset + pivot - rot * pivot }
    }

    pub fn world_from_vest(&self, t: f64) -> Pose {
        self.world_from_ego(t).mul(&self.ego_from_vest(t))
    }
}

/// One IMU sample in the IMU (centre camera optical) frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ImuSample {
    pub t_s: f64,
    /// rad/s.
    pub gyro: DVec3,
    /// Specific force, m/s² (reads +g upwards at rest).
    pub accel: DVec3,
}

/// Step of the central differences that give angular velocity and
/// acceleration from poses, s. It acts as the IMU's band limit: scene paths
/// change speed and heading instantly, and a finer step would turn each such
/// kink into a spike that the 200 Hz samples hit or miss by chance, so the
/// samples would no longer integrate to the true change of velocity. At
/// ±20 ms a kink spreads over about 8 samples, and the 1.8 Hz gait
/// acceleration is attenuated by 0.4 % (1 − (2πf·h)²/12).
const DIFF_H: f64 = 0.02;

/// True (noise-free) angular velocity and specific force of a frame moving
/// with pose `world_from_imu(t)`.
pub fn true_imu(world_from_imu: &impl Fn(f64) -> Pose, t: f64) -> (DVec3, DVec3) {
    let (a, b, c) = (world_from_imu(t - DIFF_H), world_from_imu(t), world_from_imu(t + DIFF_H));
    let (axis, angle) = (a.rot.inverse() * c.rot).to_axis_angle();
    let gyro_mid = axis * angle / (2.0 * DIFF_H);
    // a.rot ≈ b.rot to first order; express the rate in the frame at t.
    let gyro = (b.rot.inverse() * a.rot) * gyro_mid;
    let acc_world = (a.trans - 2.0 * b.trans + c.trans) / (DIFF_H * DIFF_H);
    let specific = acc_world + DVec3::new(0.0, 0.0, GRAVITY);
    (gyro, b.rot.inverse() * specific)
}

/// Generates noisy IMU samples: white noise plus a bias random walk, from
/// a seeded generator, in time order.
pub struct ImuGenerator {
    params: ImuParams,
    rng: ChaCha8Rng,
    gyro_bias: DVec3,
    accel_bias: DVec3,
    next: u64,
}

impl ImuGenerator {
    pub fn new(params: ImuParams, seed: u64) -> Self {
        Self { params, rng: ChaCha8Rng::seed_from_u64(seed), gyro_bias: DVec3::ZERO, accel_bias: DVec3::ZERO, next: 0 }
    }

    fn normal3(&mut self) -> DVec3 {
        let mut n = || -> f64 { StandardNormal.sample(&mut self.rng) };
        DVec3::new(n(), n(), n())
    }

    /// Samples with t < `until_s`, continuing from the previous call.
    pub fn samples_until(&mut self, until_s: f64, world_from_imu: &impl Fn(f64) -> Pose, out: &mut Vec<ImuSample>) {
        let dt = 1.0 / self.params.rate_hz;
        loop {
            let t = self.next as f64 * dt;
            if t >= until_s - 1e-12 {
                break;
            }
            self.next += 1;
            let (gyro, accel) = true_imu(world_from_imu, t);
            let walk = dt.sqrt();
            let (gb, ab, gw, aw) = (self.normal3(), self.normal3(), self.normal3(), self.normal3());
            self.gyro_bias += gb * self.params.gyro_bias_walk * walk;
            self.accel_bias += ab * self.params.accel_bias_walk * walk;
            out.push(ImuSample {
                t_s: t,
                gyro: gyro + self.gyro_bias + gw * self.params.gyro_sigma,
                accel: accel + self.accel_bias + aw * self.params.accel_sigma,
            });
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::path::{Piece, TimedPiece};

    fn still_path() -> Path {
        Path { start: DVec2::ZERO, start_heading: 0.3, t_start: 0.0, pieces: vec![] }
    }

    #[test]
    fn imu_at_rest_reads_gravity_and_no_rotation() {
        let body = Body { path: still_path(), gait: GaitParams::default(), slope: DVec2::ZERO };
        // IMU frame pitched 15° down like the centre camera: optical axes.
        let imu_in_vest = Pose {
            rot: DQuat::from_rotation_y(15f64.to_radians())
                * DQuat::from_mat3(&glam::DMat3::from_cols(
                    DVec3::new(0.0, -1.0, 0.0),
                    DVec3::new(0.0, 0.0, -1.0),
                    DVec3::X,
                )),
            trans: DVec3::new(0.0, 0.0, 1.3),
        };
        let f = |t: f64| body.world_from_vest(t).mul(&imu_in_vest);
        let mut generator = ImuGenerator::new(ImuParams::default(), 5);
        let mut samples = Vec::new();
        generator.samples_until(2.0, &f, &mut samples);
        assert_eq!(samples.len(), 400);
        let n = samples.len() as f64;
        let mean_g = samples.iter().map(|s| s.gyro).sum::<DVec3>() / n;
        let mean_a = samples.iter().map(|s| s.accel).sum::<DVec3>() / n;
        assert!(mean_g.length() < 0.003, "{mean_g}");
        assert!((mean_a.length() - GRAVITY).abs() < 0.02, "{mean_a}");
        // Optical y points down: gravity's reaction is along −y (tilted by the pitch).
        assert!(mean_a.y < -9.0, "{mean_a}");
        let sd = (samples.iter().map(|s| (s.accel - mean_a).length_squared()).sum::<f64>() / n / 3.0).sqrt();
        assert!((sd - 0.02).abs() < 0.005, "accel noise σ {sd}");
    }

    #[test]
    fn starting_and_stopping_integrate_to_the_change_of_velocity() {
        // Still for 1 s, walk at 1.2 m/s for 3 s, stop: the accelerometer's
        // x readings must integrate to +1.2 and then back to 0 m/s.
        let path = Path {
            start: DVec2::ZERO,
            start_heading: 0.0,
            t_start: 1.0,
            pieces: vec![TimedPiece {
                t0: 1.0,
                duration: 3.0,
                piece: Piece::Line { from: DVec2::ZERO, to: DVec2::new(3.6, 0.0) },
            }],
        };
        let body = Body {
            path,
            gait: GaitParams {
                bob_m: 0.0,
                sway_m: 0.0,
                yaw_deg: 0.0,
                pitch_deg: 0.0,
                roll_deg: 0.0,
                ..GaitParams::default()
            },
            slope: DVec2::ZERO,
        };
        let f = |t: f64| body.world_from_vest(t);
        let dt = 1.0 / 200.0;
        let v_at = |until: f64| (0..(until / dt) as usize).map(|i| true_imu(&f, i as f64 * dt).1.x * dt).sum::<f64>();
        assert!((v_at(2.5) - 1.2).abs() < 0.05, "{}", v_at(2.5));
        assert!(v_at(5.0).abs() < 0.05, "{}", v_at(5.0));
    }

    #[test]
    fn walking_gait_bobs_and_turning_shows_in_the_gyro() {
        let path = Path {
            start: DVec2::ZERO,
            start_heading: 0.0,
            t_start: 0.0,
            pieces: vec![TimedPiece {
                t0: 0.0,
                duration: 10.0,
                piece: Piece::Arc {
                    center: DVec2::new(0.0, 6.0),
                    radius: 6.0,
                    a0: -std::f64::consts::FRAC_PI_2,
                    sweep: 2.0,
                },
            }],
        };
        let body = Body { path, gait: GaitParams::default(), slope: DVec2::ZERO };
        let z: Vec<f64> = (0..200).map(|i| body.world_from_vest(2.0 + i as f64 * 0.01).trans.z).collect();
        let range = z.iter().cloned().fold(f64::MIN, f64::max) - z.iter().cloned().fold(f64::MAX, f64::min);
        assert!((0.03..=0.05).contains(&range), "bob peak-to-peak {range}");
        // Mean yaw rate over whole strides (two strides at 0.9 Hz) is the path's 0.2 rad/s.
        let f = |t: f64| body.world_from_vest(t);
        let n = (2.0 / 0.9 * 200.0_f64).round() as usize;
        let mean_wz: f64 = (0..n).map(|i| true_imu(&f, 2.0 + i as f64 / 200.0).0.z).sum::<f64>() / n as f64;
        assert!((mean_wz - 0.2).abs() < 0.01, "{mean_wz}");
    }
}
