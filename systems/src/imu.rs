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
    /// The stride period the torso's yaw swing about the walking direction
    /// is averaged out over ([`WalkingHeading`]) until the accelerometer's
    /// step rhythm gives the wearer's ([`StepPeriod`]), s; 0 keeps the
    /// tracks in the torso's yaw.
    pub stride_s: f64,
}

impl Default for AttitudeParams {
    fn default() -> Self {
        Self { kp: 0.15, ki: 0.005, init_s: 2.2, max_gap_s: 0.1, stride_s: 1.0 / 0.9 }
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

/// The walking direction's yaw, from the torso's integrated yaw: the torso
/// swings about the walking direction once per stride (a few degrees each
/// way), so the mean over one stride is the walking direction half a stride
/// ago, and the mean turn rate over that stride (the yaw's change across it,
/// in which the swing cancels) brings it forward to now. For a steady turn
/// this is exact; a stride-long average alone would lag a turn by half a
/// stride (0.1–0.3 rad in a corner). Holding the tracks in this frame keeps
/// the swing out of their bearings.
///
/// The stride period is the configured one until [`StepPeriod`] finds the
/// wearer's from the accelerometer. The yaw is kept at most every
/// `LONGEST_STRIDE_S / 256` in a ring allocated once, so memory is bounded
/// at any IMU rate.
#[derive(Clone, Debug, Default)]
pub struct WalkingHeading {
    stride_s: f64,
    samples: std::collections::VecDeque<(f64, f64)>,
    /// The last sample, kept or not (the window ends at it).
    latest: Option<(f64, f64)>,
}

/// Samples kept over the longest stride (the ring holds a few more).
const HEADING_SAMPLES: usize = 256;

/// The longest stride averaged over, s (a slow walk's 0.7 Hz).
const LONGEST_STRIDE_S: f64 = 1.44;

/// The stride's mean turn rate at which the swing correction is off, rad/s.
/// In a 1 rad/s corner the heading is then at most 3.6° off at the onset
/// (7.9° without the fade, 3° with no correction at all); on a 0.1 rad/s
/// curve two thirds of the swing is still removed.
const TURN_FADE_RAD_S: f64 = 0.3;

impl WalkingHeading {
    /// An estimator over strides of `stride_s` (0 or less: off, `walking_yaw` is always `None`).
    pub fn new(stride_s: f64) -> Self {
        let stride_s = if stride_s.is_finite() && stride_s > 0.0 { Self::within_range(stride_s) } else { 0.0 };
        let cap = if stride_s > 0.0 { HEADING_SAMPLES + 8 } else { 0 };
        Self { stride_s, samples: std::collections::VecDeque::with_capacity(cap), latest: None }
    }

    /// A stride of two of the shortest steps looked for, up to the longest stride held.
    fn within_range(stride_s: f64) -> f64 {
        stride_s.clamp(2.0 * STEP_RANGE_S.0, LONGEST_STRIDE_S)
    }

    /// Averages over strides of `stride_s` from now on (kept within the
    /// history held; ignored when the estimator is off or it is not finite).
    pub fn set_stride(&mut self, stride_s: f64) {
        if self.stride_s > 0.0 && stride_s.is_finite() {
            self.stride_s = Self::within_range(stride_s);
        }
    }

    /// Forgets the history (after an IMU gap, when the yaw is not continuous).
    pub fn reset(&mut self) {
        self.samples.clear();
        self.latest = None;
    }

    /// Feeds the integrated yaw at time `t`.
    pub fn push(&mut self, t: f64, yaw: f64) {
        if self.stride_s <= 0.0 || !(t.is_finite() && yaw.is_finite()) {
            return;
        }
        if self.latest.is_some_and(|(last, _)| t < last) {
            self.reset();
        }
        self.latest = Some((t, yaw));
        if let Some(&(last, _)) = self.samples.back()
            && t - last < LONGEST_STRIDE_S / HEADING_SAMPLES as f64
        {
            return;
        }
        // Keep one sample at or before the longest window's start, to interpolate it.
        while self.samples.len() >= 2 && self.samples[1].0 <= t - LONGEST_STRIDE_S {
            self.samples.pop_front();
        }
        if self.samples.len() == self.samples.capacity() {
            self.samples.pop_front();
        }
        self.samples.push_back((t, yaw));
    }

    /// The walking direction's yaw now (at the last sample), in the same
    /// angle as the integrated yaw; `None` until a whole stride is held.
    pub fn walking_yaw(&self) -> Option<f64> {
        let (t, yaw) = self.latest?;
        let t0 = t - self.stride_s;
        let &(first, _) = self.samples.front()?;
        if first > t0 || self.stride_s <= 0.0 {
            return None;
        }
        // The yaw's integral over [t0, t] by trapezoids, the first clipped at t0.
        let mut integral = 0.0;
        let mut yaw_t0 = yaw;
        let head = self.samples.back().is_some_and(|&(tb, _)| tb < t).then_some((t, yaw));
        for ((ta, ya), (tb, yb)) in self.samples.iter().copied().zip(self.samples.iter().copied().skip(1).chain(head)) {
            if tb <= t0 {
                continue;
            }
            let (ta, ya) = if ta <= t0 {
                let y0 = ya + (yb - ya) * (t0 - ta) / (tb - ta);
                yaw_t0 = y0;
                (t0, y0)
            } else {
                (ta, ya)
            };
            integral += 0.5 * (ya + yb) * (tb - ta);
        }
        let mean = integral / self.stride_s;
        let walking = mean + 0.5 * (yaw - yaw_t0);
        // A turn's onset looks like swing to the average (up to ω·stride/8:
        // 8° at 1 rad/s, more than the swing), so the correction fades out
        // as the stride's mean turn rate rises.
        let turn_rate = (yaw - yaw_t0) / self.stride_s;
        let kept = (1.0 - turn_rate.abs() / TURN_FADE_RAD_S).clamp(0.0, 1.0);
        Some(yaw - kept * (yaw - walking))
    }
}

/// The wearer's step period, from the accelerometer: the torso bobs once per
/// step, so |a| is periodic at the step rate whichever way the IMU points.
/// The period is the lag of the largest normalised autocorrelation of |a|
/// (binned to 50 Hz, over the last 4 s) among human step periods, refined
/// by a parabola through its neighbours. Standing, turning on the spot or
/// shuffling give no clear peak, and then no period.
#[derive(Clone, Debug, Default)]
pub struct StepPeriod {
    /// |a| − g per 20 ms bin, oldest first.
    bins: std::collections::VecDeque<f64>,
    /// The bin being filled: its number (time / bin width), sum and count.
    open: Option<(f64, f64, u32)>,
    /// Autocorrelation at the lags looked at and their two neighbours, reused.
    r: Vec<f64>,
}

const STEP_BIN_S: f64 = 0.02;
const STEP_WINDOW_BINS: usize = 200;
/// Step periods looked for, s: 1.4–2.5 steps/s. The range is less than an
/// octave, so the autocorrelation's peak at twice the period is outside it.
const STEP_RANGE_S: (f64, f64) = (0.4, 0.72);
/// Smallest normalised autocorrelation taken as walking.
const STEP_MIN_CORRELATION: f64 = 0.5;

impl StepPeriod {
    /// An estimator with its buffers allocated.
    pub fn new() -> Self {
        let (lo, hi) = Self::lags();
        Self {
            bins: std::collections::VecDeque::with_capacity(STEP_WINDOW_BINS + 1),
            open: None,
            r: Vec::with_capacity(hi - lo + 3),
        }
    }

    /// The lags of the step periods looked for, in bins.
    fn lags() -> (usize, usize) {
        ((STEP_RANGE_S.0 / STEP_BIN_S) as usize, (STEP_RANGE_S.1 / STEP_BIN_S).ceil() as usize)
    }

    /// Forgets the history.
    pub fn reset(&mut self) {
        self.bins.clear();
        self.open = None;
    }

    /// Feeds one accelerometer sample at time `t`.
    pub fn push(&mut self, t: f64, accel: DVec3) {
        let a = accel.length() - G;
        if !(t.is_finite() && a.is_finite()) {
            return;
        }
        // Bins are numbered from absolute time, so that their edges do not
        // drift with rounding.
        let bin = (t / STEP_BIN_S).floor();
        match self.open {
            Some((open, sum, n)) if bin == open => self.open = Some((open, sum + a, n + 1)),
            Some((open, sum, n)) if bin > open && bin - open <= 4.0 => {
                // Bins without a sample (an accelerometer slower than 50 Hz)
                // hold the last value, so that lags stay times.
                for _ in 0..(bin - open) as usize {
                    if self.bins.len() == STEP_WINDOW_BINS {
                        self.bins.pop_front();
                    }
                    self.bins.push_back(sum / f64::from(n));
                }
                self.open = Some((bin, a, 1));
            }
            // The first sample, or a gap or a jump back: start again.
            _ => {
                self.bins.clear();
                self.open = Some((bin, a, 1));
            }
        }
    }

    /// Whether it has a full window: then no period means no steps.
    pub fn is_full(&self) -> bool {
        self.bins.len() >= STEP_WINDOW_BINS
    }

    /// The step period, s, or `None` without a full window or a clear peak.
    pub fn period_s(&mut self) -> Option<f64> {
        let n = self.bins.len();
        if n < STEP_WINDOW_BINS {
            return None;
        }
        let mean = self.bins.iter().sum::<f64>() / n as f64;
        let var = self.bins.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>();
        if var <= 0.0 {
            return None;
        }
        let (lo, hi) = Self::lags();
        // Only the lags looked at and their neighbours (for the parabola):
        // r[i] is lag lo − 1 + i.
        self.r.clear();
        for lag in lo - 1..=hi + 1 {
            let c: f64 = (0..n - lag).map(|i| (self.bins[i] - mean) * (self.bins[i + lag] - mean)).sum();
            // Unbiased: each lag normalised by the pairs it has.
            self.r.push(c / var * n as f64 / (n - lag) as f64);
        }
        let r = |lag: usize| self.r[lag + 1 - lo];
        let best = (lo..=hi).max_by(|&a, &b| r(a).total_cmp(&r(b)))?;
        if r(best) < STEP_MIN_CORRELATION || best == lo || best == hi {
            return None;
        }
        let (ym, y0, yp) = (r(best - 1), r(best), r(best + 1));
        let denom = ym - 2.0 * y0 + yp;
        let shift = if denom < 0.0 { (0.5 * (ym - yp) / denom).clamp(-0.5, 0.5) } else { 0.0 };
        Some((best as f64 + shift) * STEP_BIN_S)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const STRIDE_S: f64 = 1.0 / 0.9;
    const SWING_RAD: f64 = 3.0 * std::f64::consts::PI / 180.0;

    /// The walking direction's yaw error (rad) at 200 Hz over 12 s, of a
    /// path yawing by `walk(t)` with the torso swinging ±3° per stride.
    fn errors(walk: impl Fn(f64) -> f64) -> Vec<(f64, f64)> {
        let mut heading = WalkingHeading::new(STRIDE_S);
        let mut out = Vec::new();
        for i in 0..2400 {
            let t = i as f64 / 200.0;
            let torso = walk(t) + SWING_RAD * (std::f64::consts::PI * 1.8 * t).sin();
            heading.push(t, torso);
            if let Some(w) = heading.walking_yaw() {
                out.push((t, w - walk(t)));
            }
        }
        out
    }

    #[test]
    fn the_swing_is_removed_when_walking_straight_or_on_a_steady_curve() {
        // On a 0.1 rad/s curve a third of the swing is left (the fade).
        for (rate, left) in [(0.0, 0.0), (0.1, 0.1 / TURN_FADE_RAD_S)] {
            let e = errors(|t| 0.4 + rate * t);
            assert!(e.first().is_some_and(|&(t, _)| t < STRIDE_S + 0.02), "a heading once a stride is held");
            let worst = e.iter().map(|&(_, e)| e.abs()).fold(0.0, f64::max);
            assert!(worst < (left + 0.01) * SWING_RAD, "{worst}");
        }
    }

    #[test]
    fn a_sharp_turn_is_followed_about_as_well_as_without_the_correction() {
        // 1 rad/s from 4 to 5.6 s: the stride average alone lags it by up
        // to 7.9°, no correction is 3° off, this 3.6° at the onset.
        let walk = |t: f64| (t.clamp(4.0, 5.6) - 4.0) * 1.0;
        let worst = errors(walk).iter().map(|&(_, e)| e.abs()).fold(0.0, f64::max);
        assert!(worst < 1.25 * SWING_RAD, "{}", worst.to_degrees());
    }

    #[test]
    fn the_step_period_is_found_from_the_bob_at_any_rate() {
        // At 200 Hz, and with an accelerometer slower than the 50 Hz bins.
        for (step_hz, rate_hz) in [(1.5, 200.0), (1.8, 200.0), (2.3, 200.0), (1.8, 31.0)] {
            let mut steps = StepPeriod::new();
            for i in 0..(5.0 * rate_hz) as usize {
                let t = i as f64 / rate_hz;
                // 2 cm of bob: (2π f)² · 0.02 m/s², with a tilt that |a| ignores.
                let bob =
                    0.02 * (std::f64::consts::TAU * step_hz).powi(2) * (std::f64::consts::TAU * step_hz * t).cos();
                let noise = 0.3 * ((i * 7919) % 101) as f64 / 101.0;
                steps.push(t, DVec3::new(0.1 * t.sin(), 0.0, G + bob + noise));
            }
            let p = steps.period_s().expect("walking");
            assert!((p * step_hz - 1.0).abs() < 0.02, "{step_hz} Hz at {rate_hz} Hz: {p} s");
        }
        // Standing still: no period.
        let mut still = StepPeriod::new();
        for i in 0..1000 {
            still.push(i as f64 / 200.0, DVec3::new(0.0, 0.0, G + 0.02 * ((i * 7919) % 101) as f64 / 101.0));
        }
        assert_eq!(still.period_s(), None);
        assert!(still.bins.capacity() <= STEP_WINDOW_BINS + 1);
    }

    #[test]
    fn off_reset_and_bad_samples_give_no_heading() {
        let mut off = WalkingHeading::new(0.0);
        let mut on = WalkingHeading::new(STRIDE_S);
        for i in 0..400 {
            off.push(i as f64 / 200.0, 0.1);
            on.push(i as f64 / 200.0, 0.1);
            on.push(f64::NAN, 0.1);
        }
        assert_eq!(off.walking_yaw(), None);
        assert!(on.walking_yaw().is_some_and(|w| (w - 0.1).abs() < 1e-12));
        on.reset();
        assert_eq!(on.walking_yaw(), None);
        // Time going backwards forgets the history.
        on.push(5.0, 0.1);
        on.push(1.0, 0.1);
        assert_eq!(on.walking_yaw(), None);
        assert!(on.samples.capacity() <= HEADING_SAMPLES + 8);
    }
}
