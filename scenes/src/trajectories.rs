//! Real pedestrian trajectories (`t_s,id,x_m,y_m`, e.g. ETH/UCY at 2.5 Hz
//! and CITR at 30 Hz) turned into experiment-1 episodes: each pedestrian who
//! walks at least [`MIN_USER_PATH_M`] becomes the wearer in turn and every
//! other pedestrian an object in that wearer's ego frame.
//!
//! Resampling to 15 Hz: each track is interpolated by a cubic Hermite
//! spline through its samples with Catmull-Rom tangents (central
//! differences; one-sided at the ends), so positions pass exactly through
//! the data and velocities are continuous; velocities are the spline's
//! derivative. Nothing is extrapolated: an object exists only between its
//! first and last sample. A step longer than 1.5× the file's median step, or
//! longer than [`MAX_STEP_S`], is a gap, and the track is split there; a
//! piece longer than [`MAX_SEGMENT_S`] is split too, so that no input of a
//! few lines becomes an episode of billions of frames.
//!
//! The wearer's heading is that of their velocity smoothed by a centred
//! moving average over ±[`HEADING_HALF_WINDOW_S`]; while the smoothed speed
//! is below [`HEADING_MIN_SPEED`] the last heading is held. The yaw rate is
//! the central difference of the unwrapped heading.

use std::path::Path as FsPath;

use glam::DVec2;

use crate::episode::{EgoFrame, EgoFromWorld, EgoObject, Episode};
use crate::path::PathSample;
use crate::scene::{DEVICE_FPS, SceneError};

pub const MIN_USER_PATH_M: f64 = 4.0;
pub const HEADING_HALF_WINDOW_S: f64 = 0.5;
pub const HEADING_MIN_SPEED: f64 = 0.2;
const GAP_FACTOR: f64 = 1.5;
/// A step between two samples of one pedestrian longer than this is always
/// a gap, s (ETH/UCY sample at 0.4 s, CITR at 0.033 s): the default of
/// `evaluate --max-gap-s` ([`TrajectorySet::load_with_gap`]).
pub const MAX_STEP_S: f64 = 5.0;
/// Longest gap-free piece of a track, s (scenes have the same cap); a
/// longer one continues as a new piece.
pub const MAX_SEGMENT_S: f64 = 3600.0;
/// Largest |coordinate| of a position, m: beyond it the ego-frame
/// arithmetic loses its metres (and at 1e308 overflows).
pub const MAX_COORD_M: f64 = 1e6;
/// Largest time stamp, s (about 30 years).
pub const MAX_TIME_S: f64 = 1e9;

/// One gap-free piece of one pedestrian's track, uniformly sampled.
#[derive(Clone, Debug, PartialEq)]
pub struct TrackSegment {
    pub id: u32,
    pub t0: f64,
    pub dt: f64,
    pub points: Vec<DVec2>,
}

impl TrackSegment {
    pub fn t_end(&self) -> f64 {
        self.t0 + self.dt * (self.points.len() - 1) as f64
    }

    pub fn covers(&self, t: f64) -> bool {
        t >= self.t0 - 1e-9 && t <= self.t_end() + 1e-9
    }

    fn tangent(&self, i: usize) -> DVec2 {
        let n = self.points.len();
        if n < 2 {
            return DVec2::ZERO;
        }
        let (a, b, span) = match i {
            0 => (0, 1, 1.0),
            i if i == n - 1 => (n - 2, n - 1, 1.0),
            i => (i - 1, i + 1, 2.0),
        };
        (self.points[b] - self.points[a]) / (span * self.dt)
    }

    /// Position and velocity at `t` (clamped to the segment).
    pub fn sample(&self, t: f64) -> (DVec2, DVec2) {
        let n = self.points.len();
        if n == 1 {
            return (self.points[0], DVec2::ZERO);
        }
        let x = ((t - self.t0) / self.dt).clamp(0.0, (n - 1) as f64);
        let i = (x.floor() as usize).min(n - 2);
        let u = x - i as f64;
        let (p0, p1) = (self.points[i], self.points[i + 1]);
        let (m0, m1) = (self.tangent(i) * self.dt, self.tangent(i + 1) * self.dt);
        let (u2, u3) = (u * u, u * u * u);
        let p =
            p0 * (2.0 * u3 - 3.0 * u2 + 1.0) + m0 * (u3 - 2.0 * u2 + u) + p1 * (-2.0 * u3 + 3.0 * u2) + m1 * (u3 - u2);
        let dp = p0 * (6.0 * u2 - 6.0 * u)
            + m0 * (3.0 * u2 - 4.0 * u + 1.0)
            + p1 * (-6.0 * u2 + 6.0 * u)
            + m1 * (3.0 * u2 - 2.0 * u);
        (p, dp / self.dt)
    }
}

/// The tracks of one trajectory file and the wearers chosen from them.
#[derive(Clone, Debug, PartialEq)]
pub struct TrajectorySet {
    pub name: String,
    pub segments: Vec<TrackSegment>,
    /// Indices into `segments` of the tracks that become wearers.
    pub users: Vec<usize>,
}

fn invalid(file: &str, line: usize, msg: impl Into<String>) -> SceneError {
    SceneError::Invalid { file: file.to_string(), line, msg: msg.into() }
}

impl TrajectorySet {
    pub fn load(path: &FsPath) -> Result<TrajectorySet, SceneError> {
        Self::load_with_gap(path, MAX_STEP_S)
    }

    /// [`TrajectorySet::load`] with the longest step that is not a gap,
    /// `max_gap_s` (a step over it splits the track; a file whose median
    /// step is over it is refused).
    pub fn load_with_gap(path: &FsPath, max_gap_s: f64) -> Result<TrajectorySet, SceneError> {
        let file = path.display().to_string();
        let text = crate::input::read_text(path, "trajectory file", crate::input::MAX_CSV_BYTES)?;
        let name = path.file_stem().map_or_else(|| file.clone(), |s| s.to_string_lossy().into_owned());
        Self::parse_with_gap(&file, &name, &text, max_gap_s)
    }

    pub fn parse(file: &str, name: &str, text: &str) -> Result<TrajectorySet, SceneError> {
        Self::parse_with_gap(file, name, text, MAX_STEP_S)
    }

    #[allow(clippy::expect_used, reason = "invariants: continues implies a segment")]
    pub fn parse_with_gap(file: &str, name: &str, text: &str, max_gap_s: f64) -> Result<TrajectorySet, SceneError> {
        let max_gap_s =
            if max_gap_s.is_finite() && max_gap_s > 0.0 { max_gap_s.min(MAX_SEGMENT_S) } else { MAX_STEP_S };
        let mut reader = csv::ReaderBuilder::new().has_headers(true).flexible(true).from_reader(text.as_bytes());
        let header = reader.headers().map_err(|e| invalid(file, 1, e.to_string()))?.clone();
        if header.iter().map(str::trim).collect::<Vec<_>>() != ["t_s", "id", "x_m", "y_m"] {
            return Err(invalid(
                file,
                1,
                format!("expected header `t_s,id,x_m,y_m`, found `{}`", header.iter().collect::<Vec<_>>().join(",")),
            ));
        }
        // (id, t, p, line) rows.
        let mut rows: Vec<(u32, f64, DVec2, usize)> = Vec::new();
        for rec in reader.records() {
            let rec = rec.map_err(|e| invalid(file, e.position().map_or(0, |p| p.line() as usize), e.to_string()))?;
            let line = rec.position().map_or(0, |p| p.line() as usize);
            if rec.len() != 4 {
                return Err(invalid(file, line, format!("expected 4 fields, found {}", rec.len())));
            }
            let num = |i: usize, what: &str| -> Result<f64, SceneError> {
                let v: f64 = rec[i]
                    .trim()
                    .parse()
                    .map_err(|_| invalid(file, line, format!("{what} `{}` is not a number", &rec[i])))?;
                if v.is_finite() {
                    Ok(v)
                } else {
                    Err(invalid(file, line, format!("{what} is {v}, not a finite number")))
                }
            };
            let t = num(0, "t_s")?;
            let id: u64 = rec[1]
                .trim()
                .parse()
                .map_err(|_| invalid(file, line, format!("id `{}` is not a non-negative integer", &rec[1])))?;
            let id = u32::try_from(id)
                .map_err(|_| invalid(file, line, format!("id {id} is larger than the largest id, {}", u32::MAX)))?;
            let p = DVec2::new(num(2, "x_m")?, num(3, "y_m")?);
            if !(0.0..=MAX_TIME_S).contains(&t) {
                return Err(invalid(file, line, format!("t_s is {t:e}: must be in [0, {MAX_TIME_S:e}] s")));
            }
            if p.abs().max_element() > MAX_COORD_M {
                return Err(invalid(
                    file,
                    line,
                    format!("a position of ({:e}, {:e}) m is beyond ±{MAX_COORD_M:e} m", p.x, p.y),
                ));
            }
            rows.push((id, t, p, line));
        }
        if rows.is_empty() {
            return Err(invalid(file, 1, "no rows"));
        }
        rows.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
        let mut steps: Vec<f64> = Vec::new();
        for w in rows.windows(2) {
            if w[0].0 == w[1].0 {
                let dt = w[1].1 - w[0].1;
                if dt <= 1e-9 {
                    return Err(invalid(file, w[1].3, format!("id {} has two rows at t = {}", w[1].0, w[1].1)));
                }
                steps.push(dt);
            }
        }
        steps.sort_by(f64::total_cmp);
        let median_step = steps.get(steps.len() / 2).copied().unwrap_or(1.0 / DEVICE_FPS);
        if median_step > max_gap_s {
            return Err(invalid(
                file,
                1,
                format!(
                    "the median step between samples is {median_step} s, longer than the {max_gap_s} s gap limit: not a trajectory (--max-gap-s)"
                ),
            ));
        }

        let mut segments: Vec<TrackSegment> = Vec::new();
        for (k, &(id, t, p, _)) in rows.iter().enumerate() {
            let continues = k > 0
                && rows[k - 1].0 == id
                && t - rows[k - 1].1 <= (GAP_FACTOR * median_step).min(max_gap_s)
                && segments.last().is_some_and(|s| s.t_end() + median_step - s.t0 <= MAX_SEGMENT_S);
            if continues {
                segments.last_mut().expect("continues implies a segment").points.push(p);
            } else {
                segments.push(TrackSegment { id, t0: t, dt: median_step, points: vec![p] });
            }
        }
        let users = (0..segments.len()).filter(|&i| smoothed_path_length(&segments[i]) >= MIN_USER_PATH_M).collect();
        Ok(TrajectorySet { name: name.to_string(), segments, users })
    }

    /// Builds the episode in which `segments[self.users[k]]` is the wearer.
    pub fn episode(&self, k: usize) -> Episode {
        let ui = self.users[k];
        let user = &self.segments[ui];
        let n = ((user.t_end() - user.t0) * DEVICE_FPS + 1e-9).floor() as usize + 1;
        let times: Vec<f64> = (0..n).map(|f| user.t0 + f as f64 / DEVICE_FPS).collect();
        let poses = user_poses(user, &times);
        let mut frames = Vec::with_capacity(n);
        for (t, pose) in times.iter().zip(&poses) {
            let ego = EgoFromWorld::new(*pose);
            let objects = self
                .segments
                .iter()
                .enumerate()
                .filter(|(i, s)| *i != ui && s.id != user.id && s.covers(*t))
                .map(|(_, s)| {
                    let (p, v) = s.sample(*t);
                    EgoObject { id: s.id, p: ego.point(p), v: ego.velocity(p, v), is_static: false, structure: None }
                })
                .collect();
            frames.push(EgoFrame { t_s: t - user.t0, objects });
        }
        let name = self.episode_name(ui);
        Episode {
            name,
            intent: format!("pedestrian {} of {} as the wearer", user.id, self.name),
            fps: DEVICE_FPS,
            frames,
            user: poses,
        }
    }
}

#[allow(clippy::expect_used, reason = "invariants: non-empty")]
fn smoothed_velocities(seg: &TrackSegment, times: &[f64]) -> Vec<DVec2> {
    let v: Vec<DVec2> = times.iter().map(|&t| seg.sample(t).1).collect();
    let half = (HEADING_HALF_WINDOW_S * DEVICE_FPS).round() as usize;
    // Prefix sums make the moving average O(n).
    let mut prefix = Vec::with_capacity(v.len() + 1);
    prefix.push(DVec2::ZERO);
    for x in &v {
        prefix.push(*prefix.last().expect("non-empty") + *x);
    }
    (0..v.len())
        .map(|i| {
            let (a, b) = (i.saturating_sub(half), (i + half + 1).min(v.len()));
            (prefix[b] - prefix[a]) / (b - a) as f64
        })
        .collect()
}

fn smoothed_path_length(seg: &TrackSegment) -> f64 {
    if seg.points.len() < 2 {
        return 0.0;
    }
    let n = ((seg.t_end() - seg.t0) * DEVICE_FPS).floor() as usize + 1;
    let times: Vec<f64> = (0..n).map(|f| seg.t0 + f as f64 / DEVICE_FPS).collect();
    smoothed_velocities(seg, &times).iter().map(|v| v.length() / DEVICE_FPS).sum()
}

fn user_poses(seg: &TrackSegment, times: &[f64]) -> Vec<PathSample> {
    let smooth = smoothed_velocities(seg, times);
    let first = smooth.iter().find(|v| v.length() >= HEADING_MIN_SPEED).map_or(0.0, |v| v.y.atan2(v.x));
    let mut heading = Vec::with_capacity(times.len());
    let mut h = first;
    for v in &smooth {
        if v.length() >= HEADING_MIN_SPEED {
            let raw = v.y.atan2(v.x);
            // Unwrap so that differences are small.
            h += crate::path::wrap_angle(raw - h);
        }
        heading.push(h);
    }
    let n = times.len();
    (0..n)
        .map(|i| {
            let (p, v) = seg.sample(times[i]);
            let yaw_rate = if n < 2 {
                0.0
            } else {
                let (a, b) = (i.saturating_sub(1), (i + 1).min(n - 1));
                (heading[b] - heading[a]) / (times[b] - times[a])
            };
            PathSample { p, v, heading: heading[i], yaw_rate }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    pub(super) const CSV: &str = "t_s,id,x_m,y_m\n0.0,1,0,0\n0.0,2,10,1\n0.4,1,0.5,0\n0.4,2,9.5,1\n0.8,1,1.0,0\n0.8,2,9.0,1\n1.2,1,1.5,0\n1.2,2,8.5,1\n1.6,1,2.0,0\n1.6,2,8.0,1\n2.0,1,2.5,0\n2.0,2,7.5,1\n2.4,1,3.0,0\n2.4,2,7.0,1\n2.8,1,3.5,0\n2.8,2,6.5,1\n3.2,1,4.0,0\n3.2,2,6.0,1\n3.6,1,4.5,0\n3.6,2,5.5,1\n";

    #[test]
    fn wearers_and_ego_frame() {
        let set = TrajectorySet::parse("t.csv", "t", CSV).unwrap();
        assert_eq!(set.segments.len(), 2);
        assert_eq!(set.users.len(), 2, "both walk 4.5 m");
        let ep = set.episode(0);
        assert_eq!(ep.frames.len(), 55); // 3.6 s at 15 Hz
        // Halfway: wearer at (2.25, 0) heading +x, object at (7.75, 1).
        let o = ep.frames[27].objects[0];
        assert_eq!(o.id, 2);
        assert!((o.p - DVec2::new(5.5, 1.0)).length() < 1e-9, "{}", o.p);
        assert!((o.v - DVec2::new(-2.5, 0.0)).length() < 1e-9, "{}", o.v);
        // The other wearer faces −x: the object is ahead, offset to the right.
        let o = set.episode(1).frames[27].objects[0];
        assert!((o.p - DVec2::new(5.5, 1.0)).length() < 1e-9, "{}", o.p);
    }

    #[test]
    fn spline_passes_through_samples() {
        let seg = TrackSegment {
            id: 1,
            t0: 0.0,
            dt: 0.4,
            points: vec![DVec2::ZERO, DVec2::new(1.0, 0.5), DVec2::new(1.5, 2.0), DVec2::new(3.0, 2.0)],
        };
        for (i, p) in seg.points.iter().enumerate() {
            assert!((seg.sample(i as f64 * 0.4).0 - *p).length() < 1e-12);
        }
        // Velocity is continuous across a knot.
        let (a, b) = (seg.sample(0.4 - 1e-7).1, seg.sample(0.4 + 1e-7).1);
        assert!((a - b).length() < 1e-4);
    }

    #[test]
    fn gaps_split_tracks() {
        let csv = "t_s,id,x_m,y_m\n0,1,0,0\n0.4,1,1,0\n0.8,1,2,0\n2.0,1,3,0\n2.4,1,4,0\n";
        let set = TrajectorySet::parse("g.csv", "g", csv).unwrap();
        assert_eq!(set.segments.len(), 2);
    }

    #[test]
    fn bad_rows_name_the_line() {
        let e = TrajectorySet::parse("b.csv", "b", "t_s,id,x_m,y_m\n0,1,0,0\n0.4,1,NaN,0\n").unwrap_err().to_string();
        assert!(e.starts_with("b.csv:3:") && e.contains("x_m"), "{e}");
        let e = TrajectorySet::parse("b.csv", "b", "t,id,x,y\n0,1,0,0\n").unwrap_err().to_string();
        assert!(e.starts_with("b.csv:1:") && e.contains("header"), "{e}");
        let e = TrajectorySet::parse("b.csv", "b", "t_s,id,x_m,y_m\n0,1,0,0\n0.4,x,1,0\n").unwrap_err().to_string();
        assert!(e.starts_with("b.csv:3:") && e.contains("id"), "{e}");
        let e = TrajectorySet::parse("b.csv", "b", "t_s,id,x_m,y_m\n0,1,0,0\n0.4,1,1\n").unwrap_err().to_string();
        assert!(e.starts_with("b.csv:3:"), "{e}");
        let e = TrajectorySet::parse("b.csv", "b", "t_s,id,x_m,y_m\n0,1,0,0\n0,1,1,0\n").unwrap_err().to_string();
        assert!(e.contains("two rows"), "{e}");
    }
}

/// Smallest step that counts as motion when a track becomes a polyline, m.
const STILL_STEP_M: f64 = 1e-3;

impl TrajectorySet {
    /// A scene for the simulator in which pedestrian `self.users[k]` is the
    /// wearer and every other track is a person. Each track becomes a
    /// polyline through its spline at 15 Hz (a pause where it does not
    /// move); the wearer's positions are first smoothed over
    /// ±[`HEADING_HALF_WINDOW_S`] so that the walking heading, which the
    /// ego frame follows, does not jitter. Times start at the wearer's first
    /// sample. Objects may come close to the wearer: real people do.
    pub fn scene(&self, k: usize) -> crate::scene::Scene {
        use crate::path::{Path, Piece, TimedPiece};
        use crate::scene::{GroundSpec, Mover, ObjectKind, Scene, SceneObject};
        let ui = self.users[k];
        let user = &self.segments[ui];
        let t0 = user.t0;
        let dt = 1.0 / DEVICE_FPS;
        let polyline = |points: &[DVec2], t_start: f64, heading0: f64| -> Path {
            let mut pieces = Vec::with_capacity(points.len());
            let mut heading = heading0;
            for (i, w) in points.windows(2).enumerate() {
                let d = w[1] - w[0];
                let piece = if d.length() < STILL_STEP_M {
                    Piece::Pause { at: w[0], heading }
                } else {
                    heading = d.y.atan2(d.x);
                    Piece::Line { from: w[0], to: w[1] }
                };
                pieces.push(TimedPiece { t0: t_start + i as f64 * dt, duration: dt, piece });
            }
            Path { start: points[0], start_heading: heading0, t_start, pieces }
        };
        let n = ((user.t_end() - t0) * DEVICE_FPS + 1e-9).floor() as usize + 1;
        let times: Vec<f64> = (0..n).map(|f| t0 + f as f64 / DEVICE_FPS).collect();
        // Smoothed wearer positions: integrate the smoothed velocity from the first sample.
        let smooth = smoothed_velocities(user, &times);
        let mut pts = Vec::with_capacity(n);
        let mut p = user.sample(t0).0;
        for (i, v) in smooth.iter().enumerate() {
            if i > 0 {
                p += 0.5 * (smooth[i - 1] + *v) * dt;
            }
            // Moving slower than the heading threshold counts as standing.
            pts.push(if v.length() < HEADING_MIN_SPEED && i > 0 { pts[i - 1] } else { p });
        }
        let poses = user_poses(user, &times);
        let user_path = polyline(&pts, 0.0, poses[0].heading);
        let mut objects = Vec::new();
        for (i, s) in self.segments.iter().enumerate() {
            if i == ui || s.id == user.id {
                continue;
            }
            let (a, b) = (s.t0.max(t0), s.t_end().min(user.t_end()));
            if b <= a {
                continue;
            }
            let m = ((b - a) * DEVICE_FPS).floor() as usize + 1;
            let pts: Vec<DVec2> = (0..m).map(|j| s.sample(a + j as f64 * dt).0).collect();
            let v0 = s.sample(a).1;
            let path = if pts.len() > 1 {
                polyline(&pts, a - t0, v0.y.atan2(v0.x))
            } else {
                Path { start: pts[0], start_heading: 0.0, t_start: a - t0, pieces: Vec::new() }
            };
            let copies = self.segments[..i].iter().filter(|x| x.id == s.id).count() as u32;
            objects.push(SceneObject {
                id: s.id + copies * 1_000_000,
                kind: ObjectKind::Person,
                radius_m: 0.3,
                height_m: 1.75,
                mover: Mover { path, appear_s: a - t0, vanish_s: b - t0 },
            });
        }
        let episode_name = self.episode_name(ui);
        Scene {
            name: episode_name.replace('/', "_"),
            intent: format!("real pedestrian motion: {episode_name}"),
            duration_s: (n - 1) as f64 / DEVICE_FPS,
            fps: DEVICE_FPS,
            user: Mover { path: user_path, appear_s: 0.0, vanish_s: (n - 1) as f64 / DEVICE_FPS },
            objects,
            obstacles: Vec::new(),
            ground: GroundSpec::default(),
        }
    }

    fn episode_name(&self, ui: usize) -> String {
        let user = &self.segments[ui];
        let suffix = self.segments[..ui].iter().filter(|s| s.id == user.id).count();
        if suffix == 0 {
            format!("{}/user{}", self.name, user.id)
        } else {
            format!("{}/user{}.{}", self.name, user.id, suffix)
        }
    }

    /// Index into `users` of the wearer with pedestrian id `id` (first segment).
    pub fn user_index(&self, id: u32) -> Option<usize> {
        self.users.iter().position(|&u| self.segments[u].id == id)
    }
}

#[cfg(test)]
mod scene_tests {
    use super::*;

    #[test]
    fn trajectories_drive_a_simulated_scene() {
        let set = TrajectorySet::parse("t.csv", "t", tests::CSV).unwrap();
        let scene = set.scene(0);
        assert_eq!(scene.objects.len(), 1);
        let ep = crate::episode::Episode::from_scene(&scene);
        let direct = set.episode(0);
        assert_eq!(ep.frames.len(), direct.frames.len());
        // The polyline through the spline matches the spline episode closely.
        for (a, b) in ep.frames.iter().zip(&direct.frames).skip(10).take(30) {
            assert!((a.objects[0].p - b.objects[0].p).length() < 0.05, "{} vs {}", a.objects[0].p, b.objects[0].p);
        }
    }
}
