//! Separate gyro and accel streams united into IMU samples, the way
//! realsense-ros's `unite_imu_method: linear_interpolation` does it: one
//! sample per gyro reading, at the gyro's stamp, with the acceleration
//! interpolated linearly between the accel readings on either side of it.
//! realsense-ros publishes the two apart by default (`gyro/sample` at 200 or
//! 400 Hz, `accel/sample` at 63 or 250 Hz).
//!
//! The readings arrive in file order, so a gyro reading newer than the last
//! accel reading waits until the next accel reading brackets it; before the
//! first accel reading there is nothing to interpolate and gyro readings
//! are held (at most [`MAX_PENDING`]: a recording with no accel at all does
//! not grow memory).

use std::collections::VecDeque;

/// Gyro readings held while waiting for an accel reading after them.
pub const MAX_PENDING: usize = 4096;

/// United samples: (t s, gyro rad/s, accel m/s²).
pub type UnitedSample = (f64, [f64; 3], [f64; 3]);

/// The state of the uniting (see the module doc).
#[derive(Clone, Debug, Default)]
pub struct ImuUniter {
    pending: VecDeque<(f64, [f64; 3])>,
    /// The last two accel readings (older, newer).
    accel: [Option<(f64, [f64; 3])>; 2],
    /// Gyro readings dropped because no accel reading came (the queue was full).
    pub dropped: u64,
}

fn lerp(a: (f64, [f64; 3]), b: (f64, [f64; 3]), t: f64) -> [f64; 3] {
    let span = b.0 - a.0;
    if span <= 0.0 {
        return b.1;
    }
    let w = ((t - a.0) / span).clamp(0.0, 1.0);
    [0, 1, 2].map(|i| a.1[i] + w * (b.1[i] - a.1[i]))
}

impl ImuUniter {
    /// A gyro reading; united samples that are complete go to `out`.
    pub fn gyro(&mut self, t: f64, g: [f64; 3], out: &mut Vec<UnitedSample>) {
        match self.accel {
            [_, Some(newer)] if t <= newer.0 => {
                let a = match self.accel[0] {
                    Some(older) if older.0 <= t => lerp(older, newer, t),
                    // Older than both readings kept: the nearest of them.
                    Some(older) => older.1,
                    None => newer.1,
                };
                out.push((t, g, a));
            }
            _ => {
                if self.pending.len() == MAX_PENDING {
                    self.pending.pop_front();
                    self.dropped += 1;
                }
                self.pending.push_back((t, g));
            }
        }
    }

    /// An accel reading; the gyro readings it brackets are united into `out`.
    pub fn accel(&mut self, t: f64, a: [f64; 3], out: &mut Vec<UnitedSample>) {
        // A reading older than the last one (out of order) is ignored.
        if self.accel[1].is_some_and(|n| t < n.0) {
            return;
        }
        self.accel = [self.accel[1], Some((t, a))];
        let newer = (t, a);
        while let Some(&(tg, g)) = self.pending.front() {
            if tg > t {
                break;
            }
            self.pending.pop_front();
            let acc = match self.accel[0] {
                Some(older) if older.0 <= tg => lerp(older, newer, tg),
                _ => a,
            };
            out.push((tg, g, acc));
        }
    }

    /// The end of the stream: held gyro readings get the last acceleration.
    pub fn flush(&mut self, out: &mut Vec<UnitedSample>) {
        if let Some((_, a)) = self.accel[1] {
            out.extend(self.pending.drain(..).map(|(t, g)| (t, g, a)));
        }
        self.pending.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn accel_is_interpolated_onto_gyro_stamps_in_any_arrival_order() {
        // accel = (t, 0, 9.8) at 62.5 Hz, gyro at 200 Hz: united accel x is t.
        let mut events: Vec<(f64, bool)> = (0..40).map(|k| (k as f64 * 0.016, false)).collect();
        events.extend((1..120).map(|k| (k as f64 * 0.005, true)));
        // File order: by stamp, gyro before accel at a tie.
        events.sort_by(|a, b| a.0.total_cmp(&b.0).then(b.1.cmp(&a.1)));
        let mut u = ImuUniter::default();
        let mut out = Vec::new();
        for (t, is_gyro) in events {
            if is_gyro {
                u.gyro(t, [t, 0.0, 0.0], &mut out);
            } else {
                u.accel(t, [t, 0.0, 9.8], &mut out);
            }
        }
        u.flush(&mut out);
        assert_eq!(out.len(), 119, "one sample per gyro reading");
        for w in out.windows(2) {
            assert!(w[0].0 < w[1].0, "in time order");
        }
        for (t, g, a) in &out {
            assert_eq!(g[0], *t);
            if *t <= 39.0 * 0.016 {
                assert!((a[0] - t).abs() < 1e-12, "t {t}: accel {a:?}");
            }
            assert_eq!(a[2], 9.8);
        }
    }

    #[test]
    fn gyro_without_accel_is_bounded() {
        let mut u = ImuUniter::default();
        let mut out = Vec::new();
        for k in 0..(MAX_PENDING + 10) {
            u.gyro(k as f64, [0.0; 3], &mut out);
        }
        assert!(out.is_empty());
        assert_eq!(u.dropped, 10);
        u.flush(&mut out);
        assert!(out.is_empty(), "nothing to unite with");
    }
}
