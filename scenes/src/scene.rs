//! The scene format (TOML): the wearer's path, moving objects with
//! waypoints, speeds, pauses and arcs, and static obstacles. Errors name the
//! file and line.

use std::path::Path as FsPath;

use glam::DVec2;
use serde::Deserialize;
use toml::Spanned;

use crate::path::{Path, Piece, TimedPiece};
pub use crate::sim::world::Material;

/// Frame rate of the device's depth cameras and of sampled scenes.
pub const DEVICE_FPS: f64 = 15.0;
/// Footprint radius of the wearer, used to reject objects that start inside them.
pub const USER_RADIUS_M: f64 = 0.25;

#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    #[error("{file}:{line}: {msg}")]
    Invalid { file: String, line: usize, msg: String },
    #[error("{file}: {msg}")]
    Io { file: String, msg: String },
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ObjectKind {
    Person,
    Cyclist,
    Cart,
}

#[derive(Clone, Debug, PartialEq)]
pub enum ObstacleShape {
    Pole {
        at: DVec2,
        radius: f64,
    },
    Wall {
        from: DVec2,
        to: DVec2,
    },
    Box {
        center: DVec2,
        half: DVec2,
        yaw: f64,
    },
    /// A pit in the ground (a missing slab; a step down when it is large).
    Hole {
        center: DVec2,
        half: DVec2,
        yaw: f64,
        depth: f64,
    },
}

/// A box at least this long (its longer side) is structure, m: a kerb, a
/// parked vehicle, a building edge, as opposed to a bench or a sign.
pub const STRUCTURE_MIN_LENGTH_M: f64 = 2.5;

impl ObstacleShape {
    /// The footprint as a centre line and half-width when the obstacle is
    /// static structure (a wall; a box at least
    /// [`STRUCTURE_MIN_LENGTH_M`] long), in the world frame.
    pub fn structure_line(&self) -> Option<(DVec2, DVec2, f64)> {
        match *self {
            ObstacleShape::Wall { from, to } => Some((from, to, 0.0)),
            ObstacleShape::Box { center, half, yaw } if 2.0 * half.max_element() >= STRUCTURE_MIN_LENGTH_M => {
                let rot = DVec2::from_angle(yaw);
                let (along, w) = if half.x >= half.y {
                    (DVec2::new(half.x, 0.0), half.y)
                } else {
                    (DVec2::new(0.0, half.y), half.x)
                };
                let d = rot.rotate(along);
                Some((center - d, center + d, w))
            }
            _ => None,
        }
    }

    /// The point of the footprint closest to `q` (q itself when inside).
    pub fn closest_point(&self, q: DVec2) -> DVec2 {
        match *self {
            ObstacleShape::Pole { at, radius } => {
                let d = q - at;
                let len = d.length();
                if len <= radius { q } else { at + d * (radius / len) }
            }
            ObstacleShape::Wall { from, to } => {
                let ab = to - from;
                let u = ((q - from).dot(ab) / ab.length_squared()).clamp(0.0, 1.0);
                from + ab * u
            }
            ObstacleShape::Box { center, half, yaw } | ObstacleShape::Hole { center, half, yaw, .. } => {
                let rot = DVec2::from_angle(yaw);
                let inv = DVec2::from_angle(-yaw);
                let l = inv.rotate(q - center);
                let c = l.clamp(-half, half);
                center + rot.rotate(c)
            }
        }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Mover {
    pub path: Path,
    pub appear_s: f64,
    pub vanish_s: f64,
}

#[derive(Clone, Debug, PartialEq)]
pub struct SceneObject {
    pub id: u32,
    pub kind: ObjectKind,
    pub radius_m: f64,
    /// Overall height, m (default by kind: person 1.75, cyclist 1.8, cart 1.8).
    pub height_m: f64,
    pub mover: Mover,
}

#[derive(Clone, Debug, PartialEq)]
pub struct Obstacle {
    pub id: u32,
    pub shape: ObstacleShape,
    pub height_m: f64,
    /// Height of the underside above the ground: > 0 for a sign or a branch.
    pub elevation_m: f64,
    pub material: Option<Material>,
}

/// The ground: a plane rising `slope_deg` towards `slope_dir_deg`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GroundSpec {
    pub slope_deg: f64,
    pub slope_dir_deg: f64,
    pub material: Material,
}

impl Default for GroundSpec {
    fn default() -> Self {
        Self { slope_deg: 0.0, slope_dir_deg: 0.0, material: Material::Asphalt }
    }
}

#[derive(Clone, Debug, PartialEq)]
pub struct Scene {
    pub name: String,
    pub intent: String,
    pub duration_s: f64,
    pub fps: f64,
    pub user: Mover,
    pub objects: Vec<SceneObject>,
    pub obstacles: Vec<Obstacle>,
    pub ground: GroundSpec,
}

// ---- file format -------------------------------------------------------

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SceneFile {
    name: String,
    intent: String,
    duration_s: Spanned<f64>,
    #[serde(default)]
    fps: Option<Spanned<f64>>,
    user: Spanned<UserFile>,
    #[serde(default)]
    objects: Vec<Spanned<ObjectFile>>,
    #[serde(default)]
    obstacles: Vec<Spanned<ObstacleFile>>,
    ground: Option<Spanned<GroundFile>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct GroundFile {
    #[serde(default)]
    slope_deg: f64,
    #[serde(default)]
    slope_dir_deg: f64,
    material: Option<Material>,
}

/// A point `[x, y]` in a scene file: exactly two numbers (serde's reader
/// for `[f64; 2]` dropped a third one silently).
#[derive(Clone, Copy, Debug)]
struct Pair([f64; 2]);

impl<'de> Deserialize<'de> for Pair {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let v = Vec::<f64>::deserialize(d)?;
        match v[..] {
            [x, y] => Ok(Pair([x, y])),
            _ => Err(serde::de::Error::invalid_length(v.len(), &"two numbers [x, y]")),
        }
    }
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct UserFile {
    start: Pair,
    heading_deg: Option<f64>,
    #[serde(default)]
    path: Vec<Spanned<SegmentFile>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ObjectFile {
    id: u32,
    #[serde(default = "default_kind")]
    kind: ObjectKind,
    #[serde(default = "default_radius")]
    radius_m: f64,
    height_m: Option<f64>,
    start: Pair,
    heading_deg: Option<f64>,
    #[serde(default)]
    appear_s: f64,
    vanish_s: Option<f64>,
    #[serde(default)]
    path: Vec<Spanned<SegmentFile>>,
}

fn default_kind() -> ObjectKind {
    ObjectKind::Person
}
fn default_radius() -> f64 {
    0.3
}

/// One path segment: `{ to, speed }` walks straight, `{ pause_s }` stands,
/// `{ turn_deg, radius_m, speed }` follows an arc (positive = left).
#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct SegmentFile {
    to: Option<Pair>,
    speed: Option<f64>,
    pause_s: Option<f64>,
    turn_deg: Option<f64>,
    radius_m: Option<f64>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct ObstacleFile {
    id: u32,
    kind: Spanned<String>,
    at: Option<Pair>,
    radius_m: Option<f64>,
    from: Option<Pair>,
    to: Option<Pair>,
    center: Option<Pair>,
    size: Option<Pair>,
    #[serde(default)]
    yaw_deg: f64,
    height_m: Option<f64>,
    #[serde(default)]
    elevation_m: f64,
    depth_m: Option<f64>,
    material: Option<Material>,
}

/// Largest speed accepted in a scene, m/s (a fast cyclist).
const MAX_SPEED: f64 = 15.0;
/// Longest scene accepted, s.
const MAX_DURATION: f64 = 3600.0;

struct Ctx<'a> {
    file: &'a str,
    text: &'a str,
}

impl Ctx<'_> {
    fn line(&self, offset: usize) -> usize {
        self.text[..offset.min(self.text.len())].bytes().filter(|&b| b == b'\n').count() + 1
    }

    fn err<T>(&self, span: std::ops::Range<usize>, msg: impl Into<String>) -> Result<T, SceneError> {
        Err(SceneError::Invalid { file: self.file.to_string(), line: self.line(span.start), msg: msg.into() })
    }
}

/// Largest |coordinate| of a scene point, m (a scene is at most an hour
/// long, so 100 km is far beyond any path; 1e308 overflowed into inf).
pub const MAX_SCENE_COORD_M: f64 = 1e5;

/// Most objects and obstacles one scene may hold. A street scene has tens;
/// the simulator's cost grows with their number squared (4 000 took 21 s a
/// frame set, measured), so a bigger file is refused rather than run for hours.
pub const MAX_SCENE_ITEMS: usize = 500;

/// A point with finite coordinates within ±[`MAX_SCENE_COORD_M`].
fn finite2(a: Pair) -> Option<DVec2> {
    let v = DVec2::from(a.0);
    (v.is_finite() && v.abs().max_element() <= MAX_SCENE_COORD_M).then_some(v)
}

impl Scene {
    /// Reads a scene file from disk.
    pub fn load(path: &FsPath) -> Result<Scene, SceneError> {
        let text = crate::input::read_text(path, "scene file", crate::input::MAX_CONFIG_BYTES)?;
        Scene::parse(&path.display().to_string(), &text)
    }

    /// Parses scene text; `file` names it in errors.
    pub fn parse(file: &str, text: &str) -> Result<Scene, SceneError> {
        let cx = Ctx { file, text };
        let raw: SceneFile = toml::from_str(text).map_err(|e| SceneError::Invalid {
            file: file.to_string(),
            line: e.span().map_or(1, |s| cx.line(s.start)),
            msg: e.message().trim().to_string(),
        })?;
        let duration = *raw.duration_s.get_ref();
        if !(duration.is_finite() && duration > 0.0 && duration <= MAX_DURATION) {
            return cx
                .err(raw.duration_s.span(), format!("duration_s must be in (0, {MAX_DURATION}] s, got {duration}"));
        }
        let fps = match &raw.fps {
            None => DEVICE_FPS,
            Some(f) if f.get_ref().is_finite() && *f.get_ref() >= 1.0 && *f.get_ref() <= 1000.0 => *f.get_ref(),
            Some(f) => {
                return cx.err(f.span(), format!("fps must be in [1, 1000], got {}", f.get_ref()));
            }
        };

        let uspan = raw.user.span();
        let u = raw.user.into_inner();
        let Some(start) = finite2(u.start) else {
            return cx.err(uspan, "user.start must be two finite numbers within ±100 km");
        };
        let user = Mover {
            path: build_path(&cx, uspan.clone(), start, u.heading_deg, 0.0, &u.path)?,
            appear_s: 0.0,
            vanish_s: duration,
        };

        let items = raw.objects.len() + raw.obstacles.len();
        if items > MAX_SCENE_ITEMS {
            return cx.err(uspan, format!("{items} objects and obstacles: a scene holds at most {MAX_SCENE_ITEMS}"));
        }
        let mut ids = std::collections::BTreeSet::new();
        let mut objects = Vec::new();
        for o in raw.objects {
            let span = o.span();
            let o = o.into_inner();
            if !ids.insert(o.id) {
                return cx.err(span, format!("object id {} is used twice", o.id));
            }
            if !(o.radius_m.is_finite() && o.radius_m > 0.0 && o.radius_m < 5.0) {
                return cx.err(span, format!("object {}: radius_m must be in (0, 5) m", o.id));
            }
            if !(o.appear_s.is_finite() && o.appear_s >= 0.0) {
                return cx.err(span, format!("object {}: appear_s must be ≥ 0", o.id));
            }
            let vanish_s = o.vanish_s.unwrap_or(duration);
            if !(vanish_s.is_finite() && vanish_s > o.appear_s) {
                return cx.err(span, format!("object {}: vanish_s must come after appear_s", o.id));
            }
            let Some(start) = finite2(o.start) else {
                return cx.err(span, format!("object {}: start must be two finite numbers within ±100 km", o.id));
            };
            let path = build_path(&cx, span.clone(), start, o.heading_deg, o.appear_s, &o.path)?;
            let mover = Mover { path, appear_s: o.appear_s, vanish_s };
            let at_appear = user.path.sample(o.appear_s).p;
            if mover.path.sample(o.appear_s).p.distance(at_appear) < o.radius_m + USER_RADIUS_M {
                return cx.err(span, format!("object {} starts inside the wearer", o.id));
            }
            let height_m = o.height_m.unwrap_or(match o.kind {
                ObjectKind::Person => 1.75,
                ObjectKind::Cyclist | ObjectKind::Cart => 1.8,
            });
            if !(height_m.is_finite() && height_m > 0.3 && height_m < 5.0) {
                return cx.err(span, format!("object {}: height_m must be in (0.3, 5) m", o.id));
            }
            objects.push(SceneObject { id: o.id, kind: o.kind, radius_m: o.radius_m, height_m, mover });
        }

        let mut obstacles = Vec::new();
        for ob in raw.obstacles {
            let span = ob.span();
            let ob = ob.into_inner();
            if !ids.insert(ob.id) {
                return cx.err(span, format!("id {} is used twice", ob.id));
            }
            let kind_span = ob.kind.span();
            let shape = match ob.kind.get_ref().as_str() {
                "pole" => {
                    let (Some(at), Some(r)) = (ob.at.and_then(finite2), ob.radius_m) else {
                        return cx.err(span, "a pole needs `at` and `radius_m`");
                    };
                    if !(r.is_finite() && r > 0.0 && r < 5.0) {
                        return cx.err(span, "pole radius_m must be in (0, 5) m");
                    }
                    ObstacleShape::Pole { at, radius: r }
                }
                "wall" => {
                    let (Some(from), Some(to)) = (ob.from.and_then(finite2), ob.to.and_then(finite2)) else {
                        return cx.err(span, "a wall needs finite `from` and `to`");
                    };
                    if from.distance(to) < 1e-3 {
                        return cx.err(span, "a wall needs `from` and `to` apart");
                    }
                    ObstacleShape::Wall { from, to }
                }
                "box" => {
                    let (Some(center), Some(size)) = (ob.center.and_then(finite2), ob.size.and_then(finite2)) else {
                        return cx.err(span, "a box needs finite `center` and `size`");
                    };
                    if size.min_element() <= 0.0 || !ob.yaw_deg.is_finite() {
                        return cx.err(span, "a box needs a positive `size` and a finite `yaw_deg`");
                    }
                    ObstacleShape::Box { center, half: size * 0.5, yaw: ob.yaw_deg.to_radians() }
                }
                "hole" => {
                    let (Some(center), Some(size)) = (ob.center.and_then(finite2), ob.size.and_then(finite2)) else {
                        return cx.err(span, "a hole needs finite `center` and `size`");
                    };
                    let depth = ob.depth_m.unwrap_or(0.2);
                    if size.min_element() <= 0.0
                        || !ob.yaw_deg.is_finite()
                        || !(depth.is_finite() && depth > 0.0 && depth <= 10.0)
                    {
                        return cx.err(
                            span,
                            "a hole needs a positive `size`, a finite `yaw_deg` and `depth_m` in (0, 10] m",
                        );
                    }
                    ObstacleShape::Hole { center, half: size * 0.5, yaw: ob.yaw_deg.to_radians(), depth }
                }
                other => {
                    return cx.err(kind_span, format!("unknown obstacle kind `{other}` (pole, wall, box or hole)"));
                }
            };
            let height_m = ob.height_m.unwrap_or(match shape {
                ObstacleShape::Pole { .. } => 2.5,
                ObstacleShape::Wall { .. } => 2.5,
                ObstacleShape::Box { .. } => 0.8,
                ObstacleShape::Hole { .. } => 0.0,
            });
            let is_hole = matches!(shape, ObstacleShape::Hole { .. });
            if !(height_m.is_finite() && (0.0..=100.0).contains(&height_m)) || (height_m == 0.0 && !is_hole) {
                return cx.err(span, "height_m must be in (0, 100] m");
            }
            if !(ob.elevation_m.is_finite() && (0.0..=10.0).contains(&ob.elevation_m)) {
                return cx.err(span, "elevation_m must be in [0, 10] m");
            }
            obstacles.push(Obstacle { id: ob.id, shape, height_m, elevation_m: ob.elevation_m, material: ob.material });
        }

        let ground = match raw.ground {
            None => GroundSpec::default(),
            Some(g) => {
                let span = g.span();
                let g = g.into_inner();
                if !(g.slope_deg.is_finite() && g.slope_deg.abs() <= 30.0 && g.slope_dir_deg.is_finite()) {
                    return cx.err(span, "ground.slope_deg must be within ±30° and slope_dir_deg finite");
                }
                if g.slope_deg != 0.0 && obstacles.iter().any(|o| matches!(o.shape, ObstacleShape::Hole { .. })) {
                    return cx.err(span, "holes need flat ground (slope_deg = 0)");
                }
                GroundSpec {
                    slope_deg: g.slope_deg,
                    slope_dir_deg: g.slope_dir_deg,
                    material: g.material.unwrap_or(Material::Asphalt),
                }
            }
        };
        Ok(Scene { name: raw.name, intent: raw.intent, duration_s: duration, fps, user, objects, obstacles, ground })
    }
}

fn build_path(
    cx: &Ctx,
    span: std::ops::Range<usize>,
    start: DVec2,
    heading_deg: Option<f64>,
    t_start: f64,
    segments: &[Spanned<SegmentFile>],
) -> Result<Path, SceneError> {
    let mut heading = match heading_deg {
        Some(h) if h.is_finite() => h.to_radians(),
        Some(_) => return cx.err(span, "heading_deg must be finite"),
        // Face the first waypoint, or +x.
        None => segments
            .iter()
            .find_map(|s| s.get_ref().to.and_then(finite2))
            .map(|to| to - start)
            .filter(|d| d.length() > 1e-9)
            .map_or(0.0, |d| d.y.atan2(d.x)),
    };
    let start_heading = heading;
    let mut pos = start;
    let mut t = t_start;
    let mut pieces = Vec::new();
    let speed_ok = |v: f64| v.is_finite() && v > 0.0 && v <= MAX_SPEED;
    for seg in segments {
        let s = seg.get_ref();
        let bad = |msg: &str| cx.err::<Path>(seg.span(), msg.to_string());
        let (piece, duration) = match (s.to, s.speed, s.pause_s, s.turn_deg, s.radius_m) {
            (Some(to), Some(v), None, None, None) => {
                let Some(to) = finite2(to) else {
                    return bad("`to` must be two finite numbers within ±100 km");
                };
                if !speed_ok(v) {
                    return bad(&format!("speed must be in (0, {MAX_SPEED}] m/s, got {v}"));
                }
                let d = to - pos;
                if d.length() < 1e-9 {
                    return bad("waypoint equals the previous position");
                }
                heading = d.y.atan2(d.x);
                (Piece::Line { from: pos, to }, d.length() / v)
            }
            (None, None, Some(p), None, None) => {
                if !(p.is_finite() && p > 0.0) {
                    return bad("pause_s must be positive");
                }
                (Piece::Pause { at: pos, heading }, p)
            }
            (None, Some(v), None, Some(turn), Some(r)) => {
                let arc_ok =
                    speed_ok(v) && r.is_finite() && r > 0.0 && turn.is_finite() && turn != 0.0 && turn.abs() <= 720.0;
                if !arc_ok {
                    return bad("an arc needs speed in (0, 15] m/s, radius_m > 0 and turn_deg in [-720, 720], not 0");
                }
                let sweep = turn.to_radians();
                let left = DVec2::from_angle(heading).perp();
                let center = pos + left * r * sweep.signum();
                let r0 = pos - center;
                let piece = Piece::Arc { center, radius: r, a0: r0.y.atan2(r0.x), sweep };
                heading += sweep;
                (piece, r * sweep.abs() / v)
            }
            _ => {
                return bad("a segment is `{ to, speed }`, `{ pause_s }` or `{ turn_deg, radius_m, speed }`");
            }
        };
        let (end, _) = piece.end();
        pieces.push(TimedPiece { t0: t, duration, piece });
        pos = end;
        t += duration;
    }
    Ok(Path { start, start_heading, t_start, pieces })
}

#[cfg(test)]
mod tests {
    use super::*;

    const OK: &str = r#"
name = "t"
intent = "test"
duration_s = 10
[user]
start = [0, 0]
path = [{ to = [10, 0], speed = 1.0 }]
[[objects]]
id = 1
start = [8, 0]
path = [{ to = [4, 0], speed = 1.0 }, { pause_s = 1 }, { turn_deg = 90, radius_m = 1, speed = 1 }]
[[obstacles]]
id = 2
kind = "pole"
at = [5, 1]
radius_m = 0.1
"#;

    #[test]
    fn parses_paths() {
        let s = Scene::parse("ok.toml", OK).unwrap();
        assert_eq!(s.objects.len(), 1);
        let o = &s.objects[0].mover.path;
        assert!((o.sample(2.0).p - DVec2::new(6.0, 0.0)).length() < 1e-12);
        assert!((o.sample(4.5).p - DVec2::new(4.0, 0.0)).length() < 1e-12);
        // Heading −x, turning left (towards −y) by 90° on radius 1.
        let end = o.sample(100.0).p;
        assert!((end - DVec2::new(3.0, -1.0)).length() < 1e-9, "{end}");
    }

    fn err(text: &str) -> String {
        Scene::parse("bad.toml", text).unwrap_err().to_string()
    }

    #[test]
    fn errors_name_file_and_line() {
        let e = err(&OK.replace("speed = 1.0 }, { pause_s", "speed = -1.0 }, { pause_s"));
        assert!(e.starts_with("bad.toml:11:") && e.contains("speed"), "{e}");
        let e = err(&OK.replace("intent = \"test\"", "intent = \"test\"\ncolour = 3"));
        assert!(e.starts_with("bad.toml:4:") && e.contains("colour"), "{e}");
        let e = err(&OK.replace("kind = \"pole\"", "kind = \"tree\""));
        assert!(e.contains("unknown obstacle kind") && e.starts_with("bad.toml:14:"), "{e}");
        let e = err(&OK.replace("start = [8, 0]", "start = [0.2, 0]"));
        assert!(e.contains("inside the wearer"), "{e}");
        let e = err(&OK.replace("duration_s = 10", "duration_s = nan"));
        assert!(e.contains("duration_s"), "{e}");
        let e = err("name = \"x\"\nintent = [");
        assert!(e.starts_with("bad.toml:2:"), "{e}");
    }

    #[test]
    fn closest_points() {
        let q = DVec2::new(0.0, 0.0);
        let pole = ObstacleShape::Pole { at: DVec2::new(2.0, 0.0), radius: 0.5 };
        assert!((pole.closest_point(q) - DVec2::new(1.5, 0.0)).length() < 1e-12);
        let wall = ObstacleShape::Wall { from: DVec2::new(-5.0, 0.6), to: DVec2::new(5.0, 0.6) };
        assert!((wall.closest_point(q) - DVec2::new(0.0, 0.6)).length() < 1e-12);
        let b = ObstacleShape::Box {
            center: DVec2::new(3.0, 0.0),
            half: DVec2::new(1.0, 0.5),
            yaw: std::f64::consts::FRAC_PI_2,
        };
        assert!((b.closest_point(q) - DVec2::new(2.5, 0.0)).length() < 1e-12);
    }
}
