//! IMU attitude: a complementary filter (Mahony form) at the IMU rate. The
//! gyroscope is integrated; the accelerometer pulls the estimated gravity
//! direction towards the measured one (proportional term) and estimates
//! the gyro bias (integral term). While the body accelerates the specific
//! force is not gravity, so the correction is weighted down as |a| departs
//! from g. Yaw is unobservable without a magnetometer: only its rate is
//! used, to undo the wearer's rotation between frames.
//!
//! It levels itself over the first `init_s` (the mean specific force over
//! two strides is gravity). A gap in the samples longer than `max_gap_s`
//! (or time going backwards) starts levelling again and is counted, so that
//! the cue stage can announce a degraded sensor.

use glam::{DQuat, DVec3};

/// The attitude filter's gains, levelling time and the longest IMU gap it bridges.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AttitudeParams {
    /// Proportional gain of the gravity correction, 1/s. Low, so that it
    /// averages over strides: the gait's sway tilts the specific force by
    /// up to ~4° at 0.9 Hz.
    pub kp: f64,
    /// Integral gain (gyro bias), 1/s².
    pub ki: f64,
    /// Levelling averages the accelerometer over this long (rotated into one
    /// frame by the gyro), s: two strides, so that the gait's sway and bob
    /// cancel. Until then the filter reports no attitude.
    pub init_s: f64,
    /// Longest gap between samples that is integrated through, s.
    pub max_gap_s: f64,
}

impl Default for AttitudeParams {
    fn default() -> Self {
        Self { kp: 0.15, ki: 0.005, init_s: 2.2, max_gap_s: 0.1 }
    }
}

/// A complementary filter of gravity and yaw from the gyro and accelerometer.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct AttitudeFilter {
    /// Its parameters.
    pub params: AttitudeParams,
    /// `level_from_imu`: the IMU frame in a gravity-aligned frame (z up).
    pub q: DQuat,
    /// The gyro bias estimated so far, rad/s.
    pub gyro_bias: DVec3,
    last_t: Option<f64>,
    /// While levelling: the current frame in the first sample's frame, and
    /// the sum of specific forces expressed in the first sample's frame.
    init: Option<(f64, DQuat, DVec3, u32)>,
    /// Gaps and clock jumps seen.
    pub gaps: u32,
    /// Rotation about the up axis integrated since the start, rad
    /// (counter-clockwise seen from above; not wrapped). Differences between
    /// frames are what the tracker uses.
    pub yaw_rad: f64,
}

const G: f64 = 9.80665;

impl AttitudeFilter {
    /// A filter that levels itself over its first `init_s` seconds.
    pub fn new(params: AttitudeParams) -> Self {
        Self { params, q: DQuat::IDENTITY, ..Self::default() }
    }

    /// Gravity-aligned attitude (zero yaw) from a specific-force reading.
    fn level_from(accel: DVec3) -> DQuat {
        DQuat::from_rotation_arc(accel.normalize(), DVec3::Z)
    }

    /// Up (against gravity) in the IMU frame.
    pub fn up_in_imu(&self) -> DVec3 {
        self.q.inverse() * DVec3::Z
    }

    /// Whether the attitude is available (levelling has finished).
    pub fn is_level(&self) -> bool {
        self.last_t.is_some() && self.init.is_none()
    }

    /// Feeds one sample. Non-finite samples are skipped.
    pub fn update(&mut self, t: f64, gyro: DVec3, accel: DVec3) {
        if !(t.is_finite() && gyro.is_finite() && accel.is_finite()) || accel.length() < 1e-3 {
            return;
        }
        let Some(last) = self.last_t else {
            // Start levelling.
            self.last_t = Some(t);
            self.init = Some((t, DQuat::IDENTITY, DVec3::ZERO, 0));
            return;
        };
        let dt = t - last;
        self.last_t = Some(t);
        if !(0.0..=self.params.max_gap_s).contains(&dt) {
            // Level again from scratch; the yaw is kept.
            self.gaps += 1;
            self.init = Some((t, DQuat::IDENTITY, DVec3::ZERO, 0));
            return;
        }
        let step = |q: DQuat, w: DVec3| {
            let angle = w.length() * dt;
            if angle > 0.0 { (q * DQuat::from_axis_angle(w / w.length(), angle)).normalize() } else { q }
        };
        if let Some((t0, rel, sum, n)) = self.init {
            // Before levelling, the specific force stands in for up.
            self.yaw_rad += gyro.dot(accel.normalize()) * dt;
            let rel = step(rel, gyro);
            // Only readings near |g| enter the mean: a burst of acceleration
            // (setting off) would tilt it.
            let quiet = ((accel.length() - G) / G).abs() < 0.05;
            let (sum, n) = if quiet { (sum + rel * accel, n + 1) } else { (sum, n) };
            if t - t0 < self.params.init_s || n == 0 {
                self.init = Some((t0, rel, sum, n));
                return;
            }
            let (yaw, _, _) = self.q.to_euler(glam::EulerRot::ZYX);
            self.q = DQuat::from_rotation_z(yaw) * Self::level_from(sum / n as f64) * rel;
            self.init = None;
            return;
        }
        // Trust the accelerometer less as |a| departs from g.
        let trust = (1.0 - ((accel.length() - G) / (0.2 * G)).abs()).clamp(0.0, 1.0);
        // Mahony: e = measured × estimated, both pointing up.
        let err = accel.normalize().cross(self.up_in_imu()) * trust;
        self.gyro_bias -= err * (self.params.ki * dt);
        self.yaw_rad += (gyro - self.gyro_bias).dot(self.up_in_imu()) * dt;
        self.q = step(self.q, gyro - self.gyro_bias + err * self.params.kp);
    }
}
