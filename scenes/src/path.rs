//! Piecewise paths: straight walks, pauses and circular arcs, evaluated in
//! closed form for position, velocity and heading at any time.

use glam::DVec2;

/// An angle difference brought into [−π, π), rad.
pub fn wrap_angle(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

/// One piece of a path, starting at `t0` and lasting `duration` seconds.
#[derive(Clone, Debug, PartialEq)]
pub enum Piece {
    Line {
        from: DVec2,
        to: DVec2,
    },
    Pause {
        at: DVec2,
        heading: f64,
    },
    /// Arc around `center` of `radius`, from angle `a0` sweeping `sweep`
    /// radians (positive = counter-clockwise = turning left).
    Arc {
        center: DVec2,
        radius: f64,
        a0: f64,
        sweep: f64,
    },
}

#[derive(Clone, Debug, PartialEq)]
pub struct TimedPiece {
    pub t0: f64,
    pub duration: f64,
    pub piece: Piece,
}

/// Position, velocity, heading (rad, world frame) and yaw rate (rad/s).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct PathSample {
    pub p: DVec2,
    pub v: DVec2,
    pub heading: f64,
    pub yaw_rate: f64,
}

/// A path: starts at `start` at time `t_start`, then its pieces in order;
/// before the start and after the last piece it stands still.
#[derive(Clone, Debug, PartialEq)]
pub struct Path {
    pub start: DVec2,
    pub start_heading: f64,
    pub t_start: f64,
    pub pieces: Vec<TimedPiece>,
}

impl Path {
    pub fn end_time(&self) -> f64 {
        self.pieces.last().map_or(self.t_start, |p| p.t0 + p.duration)
    }

    pub fn sample(&self, t: f64) -> PathSample {
        let still = |p: DVec2, heading: f64| PathSample { p, v: DVec2::ZERO, heading, yaw_rate: 0.0 };
        if t <= self.t_start || self.pieces.is_empty() {
            return still(self.start, self.start_heading);
        }
        // Pieces are few (tens at most); a linear scan is the fastest here.
        let idx = self.pieces.iter().rposition(|p| p.t0 <= t).unwrap_or(0);
        let tp = &self.pieces[idx];
        let u = ((t - tp.t0) / tp.duration).clamp(0.0, 1.0);
        if t > tp.t0 + tp.duration {
            let end = tp.piece.eval(1.0, tp.duration);
            return still(end.p, end.heading);
        }
        tp.piece.eval(u, tp.duration)
    }
}

impl Piece {
    /// At fraction u ∈ [0, 1] of a piece lasting `duration` s.
    pub fn eval(&self, u: f64, duration: f64) -> PathSample {
        match *self {
            Piece::Line { from, to } => {
                let d = to - from;
                PathSample { p: from + d * u, v: d / duration, heading: d.y.atan2(d.x), yaw_rate: 0.0 }
            }
            Piece::Pause { at, heading } => PathSample { p: at, v: DVec2::ZERO, heading, yaw_rate: 0.0 },
            Piece::Arc { center, radius, a0, sweep } => {
                let a = a0 + sweep * u;
                let w = sweep / duration;
                let radial = DVec2::new(a.cos(), a.sin());
                let v = radial.perp() * radius * w;
                let heading = a + std::f64::consts::FRAC_PI_2 * sweep.signum();
                PathSample { p: center + radial * radius, v, heading, yaw_rate: w }
            }
        }
    }

    pub fn end(&self) -> (DVec2, f64) {
        let s = self.eval(1.0, 1.0);
        (s.p, s.heading)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn arc_quarter_turn_left() {
        // From the origin heading +x, a left turn of radius 2 ends at (2, 2) heading +y.
        let piece = Piece::Arc {
            center: DVec2::new(0.0, 2.0),
            radius: 2.0,
            a0: -std::f64::consts::FRAC_PI_2,
            sweep: std::f64::consts::FRAC_PI_2,
        };
        let s0 = piece.eval(0.0, 2.0);
        assert!(s0.p.distance(DVec2::ZERO) < 1e-12 && s0.heading.abs() < 1e-12);
        assert!((s0.v - DVec2::new(std::f64::consts::PI / 2.0, 0.0)).length() < 1e-12);
        let s1 = piece.eval(1.0, 2.0);
        assert!(s1.p.distance(DVec2::new(2.0, 2.0)) < 1e-12);
        assert!((s1.heading - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
    }

    #[test]
    fn path_holds_before_and_after() {
        let path = Path {
            start: DVec2::ZERO,
            start_heading: 0.0,
            t_start: 1.0,
            pieces: vec![TimedPiece {
                t0: 1.0,
                duration: 2.0,
                piece: Piece::Line { from: DVec2::ZERO, to: DVec2::new(2.0, 0.0) },
            }],
        };
        assert_eq!(path.sample(0.5).p, DVec2::ZERO);
        assert_eq!(path.sample(2.0).p, DVec2::new(1.0, 0.0));
        assert_eq!(path.sample(2.0).v, DVec2::new(1.0, 0.0));
        assert_eq!(path.sample(5.0).p, DVec2::new(2.0, 0.0));
        assert_eq!(path.sample(5.0).v, DVec2::ZERO);
    }
}
