//! The wearer's walking speed read off the tracks, and each track's motion
//! class: static or moving over the ground.
//!
//! Why from the tracks: the IMU gives attitude and yaw but no translation
//! (integrating the accelerometer drifts by metres within seconds), and the
//! ground a depth camera sees is flat and featureless. But in the ego frame
//! (x along the walking direction) everything that stands still moves at
//! (−u, 0), u the wearer's speed, once the wearer's turning is taken out.
//! So the tracks whose velocity is well known and points straight back at a
//! walking speed are candidates for standing still, and the largest group
//! of candidates that agree (within `agree_mps`) gives u, smoothed over
//! `tau_s`. A track is then static when its velocity is within `static_mps`
//! of (−u, 0), and moving when it is not.
//!
//! What it cannot tell: a walker coming straight at the wearer (or going
//! straight away, slower) moves the way a static object would at another
//! walking speed. With static things in view they are outvoted; alone, such
//! a walker is taken for the reference and called static. The other way
//! round, a lone parked cart passed by a wearer is static, whatever the
//! wearer's speed. Candidates are weighed by count, not by σ, so that one
//! near, well-measured walker does not outweigh three poles.

use glam::{DMat2, DVec2};

/// When a track is static, and how the walking speed is found.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MotionClassParams {
    /// A track's velocity must be known to this σ (the larger axis of its
    /// covariance) to be a candidate or be classed at all, m/s.
    pub max_sigma_mps: f64,
    /// A candidate moves across the walking direction at most this fast, m/s.
    pub lateral_mps: f64,
    /// ...and back along it at most this fast (a brisk walk), m/s.
    pub max_speed_mps: f64,
    /// While the accelerometer shows steps, the slowest walking speed, m/s.
    pub min_walking_mps: f64,
    /// Candidates within this of each other's speed agree, m/s.
    pub agree_mps: f64,
    /// A track within this of (−u, 0) is static, m/s.
    pub static_mps: f64,
    /// Tracks classed static are reported at the static velocity (−u, 0)
    /// (with the turn's apparent motion) instead of their own estimate.
    pub snap_static: bool,
    /// Time constant of the smoothed walking speed, s.
    pub tau_s: f64,
    /// The walking speed is forgotten after this long without candidates, s.
    pub keep_s: f64,
}

impl Default for MotionClassParams {
    fn default() -> Self {
        Self {
            max_sigma_mps: 0.5,
            lateral_mps: 0.3,
            max_speed_mps: 1.8,
            min_walking_mps: 0.4,
            agree_mps: 0.3,
            static_mps: 0.5,
            snap_static: true,
            tau_s: 0.5,
            keep_s: 2.0,
        }
    }
}

/// Most candidates looked at per frame (the nearest come first in no
/// particular order; more than this many static things in view add little).
const MAX_CANDIDATES: usize = 64;

/// The wearer's walking speed as the static things in view show it.
#[derive(bevy_ecs::resource::Resource, Clone, Copy, Debug)]
pub struct WalkingSpeed {
    /// Its parameters.
    pub params: MotionClassParams,
    /// The smoothed speed, m/s, while known.
    pub speed_mps: Option<f64>,
    /// Time since a frame last had candidates, s.
    since_s: f64,
    candidates: [f64; MAX_CANDIDATES],
    n: usize,
    /// This frame's word from the accelerometer (see [`Self::begin`]).
    stepping: Option<bool>,
}

impl Default for WalkingSpeed {
    fn default() -> Self {
        Self::new(MotionClassParams::default())
    }
}

/// A reported velocity `v` at `p` without the apparent motion of a frame
/// turning at `turn_rate`: what [`WalkingSpeed::offer`] and
/// [`WalkingSpeed::classify`] take (standing still reads as (−u, 0) only
/// in a frame that does not turn).
pub fn unturned(v: DVec2, p: DVec2, turn_rate: f64) -> DVec2 {
    v + turn_rate * DVec2::new(-p.y, p.x)
}

/// The larger standard deviation of a velocity covariance, m/s.
fn sigma_of(vv: DMat2) -> f64 {
    let (a, b, d) = (vv.x_axis.x, 0.5 * (vv.x_axis.y + vv.y_axis.x), vv.y_axis.y);
    let mid = 0.5 * (a + d);
    let half = (0.25 * (a - d) * (a - d) + b * b).sqrt();
    (mid + half).max(0.0).sqrt()
}

impl WalkingSpeed {
    /// No speed known yet.
    pub fn new(params: MotionClassParams) -> Self {
        Self { params, speed_mps: None, since_s: 0.0, candidates: [0.0; MAX_CANDIDATES], n: 0, stepping: None }
    }

    /// Starts a frame's candidates. `stepping` is the accelerometer's word
    /// (`VestMotion::stepping`): without steps the wearer stands (speed 0,
    /// whatever moves straight at them); with steps only walking speeds
    /// (from `min_walking_mps`) are candidates.
    pub fn begin(&mut self, stepping: Option<bool>) {
        self.n = 0;
        self.stepping = stepping;
    }

    /// Offers one track: velocity `v` in the ego frame without the turn's
    /// apparent motion (x along the walking direction), and its covariance.
    pub fn offer(&mut self, v: DVec2, vv: DMat2) {
        let p = &self.params;
        let u = -v.x;
        let slowest = match self.stepping {
            Some(false) => return,
            Some(true) => p.min_walking_mps,
            None => -p.agree_mps,
        };
        if self.n < MAX_CANDIDATES
            && v.is_finite()
            && sigma_of(vv) <= p.max_sigma_mps
            && v.y.abs() <= p.lateral_mps
            && (slowest.max(-p.agree_mps)..=p.max_speed_mps).contains(&u)
        {
            self.candidates[self.n] = u;
            self.n += 1;
        }
    }

    /// Ends the frame, `dt` s after the last: the largest group of agreeing
    /// candidates (ties: the one nearest the last speed, then the slowest)
    /// moves the smoothed speed; standing, the speed moves towards 0.
    pub fn end(&mut self, dt: f64) {
        let dt = if dt.is_finite() && dt > 0.0 { dt } else { 0.0 };
        let agree = self.params.agree_mps;
        let c = &self.candidates[..self.n];
        let last = self.speed_mps;
        let standing = (self.stepping == Some(false)).then_some((1, 0.0, 0.0));
        let best = standing.or_else(|| {
            c.iter()
                .map(|&u| {
                    let (count, sum) =
                        c.iter().filter(|&&w| (w - u).abs() <= agree).fold((0u32, 0.0), |(k, s), &w| (k + 1, s + w));
                    (count, sum / f64::from(count), u)
                })
                .max_by(|a, b| {
                    let near = |x: f64| last.map_or(0.0, |l| -(x - l).abs());
                    a.0.cmp(&b.0).then(near(a.1).total_cmp(&near(b.1))).then(b.2.total_cmp(&a.2))
                })
        });
        match best {
            Some((_, u, _)) => {
                self.since_s = 0.0;
                let u = u.max(0.0);
                let a = if self.params.tau_s > 0.0 { (dt / self.params.tau_s).min(1.0) } else { 1.0 };
                self.speed_mps = Some(last.map_or(u, |l| l + a * (u - l)));
            }
            None => {
                self.since_s += dt;
                if self.since_s > self.params.keep_s {
                    self.speed_mps = None;
                }
            }
        }
    }

    /// The velocity a track classed static is reported at with
    /// `snap_static`: standing still, (−u, 0), plus the apparent motion
    /// −ω × p of a frame turning at `turn_rate` (the inverse of
    /// [`unturned`]). None when the option is off or u is not known.
    pub fn static_velocity(&self, p: DVec2, turn_rate: f64) -> Option<DVec2> {
        let u = self.speed_mps.filter(|_| self.params.snap_static)?;
        Some(DVec2::new(-u, 0.0) - turn_rate * DVec2::new(-p.y, p.x))
    }

    /// The motion class of a track with velocity `v` (as offered) and
    /// covariance `vv`.
    pub fn classify(&self, v: DVec2, vv: DMat2) -> pedrisk_components::TrackMotion {
        use pedrisk_components::TrackMotion;
        match self.speed_mps {
            Some(u) if v.is_finite() && sigma_of(vv) <= self.params.max_sigma_mps => {
                if (v + DVec2::new(u, 0.0)).length() <= self.params.static_mps {
                    TrackMotion::Static
                } else {
                    TrackMotion::Moving
                }
            }
            _ => TrackMotion::Unknown,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pedrisk_components::TrackMotion;

    const DT: f64 = 1.0 / 15.0;
    const KNOWN: DMat2 = DMat2::from_cols(DVec2::new(0.01, 0.0), DVec2::new(0.0, 0.01));

    fn frame(w: &mut WalkingSpeed, vs: &[DVec2]) {
        w.begin(None);
        vs.iter().for_each(|v| w.offer(*v, KNOWN));
        w.end(DT);
    }

    #[test]
    fn static_things_outvote_a_walker_coming_straight_at_the_wearer() {
        let mut w = WalkingSpeed::default();
        // Walking at 1.2 m/s: two poles and a bin at (−1.2, 0), a walker
        // coming head-on at 1.3 m/s, one crossing.
        let (pole, head_on, crossing) = (DVec2::new(-1.2, 0.02), DVec2::new(-2.5, 0.0), DVec2::new(-1.2, 1.1));
        for _ in 0..30 {
            frame(&mut w, &[head_on, pole, crossing, pole, pole + DVec2::new(0.05, -0.04)]);
        }
        let u = w.speed_mps.unwrap();
        assert!((u - 1.2).abs() < 0.05, "{u}");
        assert_eq!(w.classify(pole, KNOWN), TrackMotion::Static);
        assert_eq!(w.classify(head_on, KNOWN), TrackMotion::Moving);
        assert_eq!(w.classify(crossing, KNOWN), TrackMotion::Moving);
        // A velocity not yet known is not classed.
        assert_eq!(w.classify(pole, KNOWN * 100.0), TrackMotion::Unknown);
    }

    #[test]
    fn with_no_steps_the_wearer_stands_and_with_steps_walks() {
        // A walker coming straight at a standing wearer looks like a static
        // thing passed at 1.3 m/s; the accelerometer's silence tells.
        let head_on = DVec2::new(-1.3, 0.0);
        let mut w = WalkingSpeed::default();
        for _ in 0..30 {
            w.begin(Some(false));
            w.offer(head_on, KNOWN);
            w.end(DT);
        }
        assert_eq!(w.speed_mps, Some(0.0));
        assert_eq!(w.classify(head_on, KNOWN), TrackMotion::Moving);
        assert_eq!(w.classify(DVec2::new(0.1, -0.1), KNOWN), TrackMotion::Static);
        // Walking: something keeping pace ahead (apparently still) is no
        // reference; a pole passed is.
        let mut w = WalkingSpeed::default();
        for _ in 0..30 {
            w.begin(Some(true));
            w.offer(DVec2::new(0.05, 0.0), KNOWN);
            w.offer(DVec2::new(-1.1, 0.0), KNOWN);
            w.end(DT);
        }
        assert!((w.speed_mps.unwrap() - 1.1).abs() < 0.01, "{:?}", w.speed_mps);
    }

    #[test]
    fn the_speed_follows_the_wearer_stopping_and_is_forgotten_without_candidates() {
        let mut w = WalkingSpeed::default();
        assert_eq!(w.classify(DVec2::ZERO, KNOWN), TrackMotion::Unknown);
        for _ in 0..30 {
            frame(&mut w, &[DVec2::new(-1.0, 0.0)]);
        }
        // Stopped: within 2 s (four time constants) the speed is 2 % of the walk's.
        for _ in 0..30 {
            frame(&mut w, &[DVec2::new(0.0, 0.0)]);
        }
        assert!(w.speed_mps.unwrap() < 0.02, "{:?}", w.speed_mps);
        // Nothing usable in view: held for keep_s, then unknown.
        for _ in 0..20 {
            frame(&mut w, &[DVec2::new(0.0, 2.0), DVec2::NAN]);
        }
        assert!(w.speed_mps.is_some());
        for _ in 0..20 {
            frame(&mut w, &[]);
        }
        assert_eq!(w.speed_mps, None);
    }
}
