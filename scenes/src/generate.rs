//! A seeded generator of scenes, drawn from the intents of the catalogue,
//! written as ordinary scene TOML (`pedrisk scenes --generate N --seed S
//! --out DIR`): a corpus large enough to tune on, with fixed splits.
//!
//! Scene k (k = 0 … N−1) is drawn from its own ChaCha8 stream (the seed and
//! k), so scene k is the same whatever N is. Its kind cycles through
//! [`KINDS`]; every draw is from the ranges below. The wearer walks along +x
//! at 0.8–1.5 m/s (or waits, in `stop` scenes). An encounter is planned by
//! its closest approach: a walker at 0.5–2.5 m/s, approaching at an angle
//! of up to ±110° from head-on, passes the wearer's centre at a drawn
//! offset (−2.5 to 2.5 m) at a drawn time; so some collide and some pass
//! by, and the offset is checked on the sampled episode ([`check`]).
//!
//! Splits ([`split_of`]): scenes go in blocks of five consecutive ones (one
//! of each kind); block b = ⌊k/5⌋ is `validation` when b mod 5 = 3, `test`
//! when b mod 5 = 4, `train` otherwise (60 / 20 / 20 %, every kind in each).
//! Tuning uses train, choices use validation, and test is only reported.

use std::f64::consts::PI;
use std::fmt::Write;

use glam::DVec2;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::episode::Episode;
use crate::scene::{Scene, SceneError};

/// The kinds of generated scene, in the order they cycle.
pub const KINDS: [&str; 5] = ["encounter", "crowd", "stop", "turn", "hazard"];
/// Length of every generated scene, s.
pub const DURATION_S: f64 = 14.0;
/// A walker starts at least this far from the wearer, m.
pub const MIN_START_GAP_M: f64 = 3.0;
/// Tolerance of the planned closest approach against the sampled one, m.
pub const APPROACH_TOLERANCE_M: f64 = 0.01;

/// The split a generated scene belongs to.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Split {
    /// Tuned on.
    Train,
    /// Choices (selection, early stopping) are made on it.
    Validation,
    /// Only reported.
    Test,
}

/// The split of generated scene `k`.
pub fn split_of(k: usize) -> Split {
    match (k / KINDS.len()) % 5 {
        3 => Split::Validation,
        4 => Split::Test,
        _ => Split::Train,
    }
}

/// One generated scene: its TOML and the encounters it plans.
#[derive(Clone, Debug, PartialEq)]
pub struct GeneratedScene {
    /// `gen_<seed>_<k>`, also its file stem.
    pub name: String,
    /// The scene file's text.
    pub toml: String,
    /// (object id, planned closest approach in m, planned time in s) of its
    /// straight-line encounters.
    pub planned: Vec<(u32, f64, f64)>,
}

struct Builder {
    name: String,
    toml: String,
    planned: Vec<(u32, f64, f64)>,
    user_speed: f64,
    next_id: u32,
}

impl Builder {
    /// The wearer's position at time t.
    fn user_at(&self, t: f64) -> DVec2 {
        DVec2::new(self.user_speed * t.min(DURATION_S), 0.0)
    }

    fn object(&mut self, start: DVec2, heading: Option<f64>, path: &str) -> u32 {
        let id = self.next_id;
        self.next_id += 1;
        let _ = write!(self.toml, "\n[[objects]]\nid = {id}\nstart = [{:.4}, {:.4}]\n", start.x, start.y);
        if let Some(h) = heading {
            let _ = writeln!(self.toml, "heading_deg = {:.4}", h.to_degrees());
        }
        let _ = writeln!(self.toml, "path = [{path}]");
        id
    }

    /// A walker at `speed` whose heading is `approach` from head-on (0:
    /// straight at the wearer's walking direction) that passes the wearer's
    /// centre `offset` m away at time `t_c`, walking straight throughout.
    /// Returns its id, or None when it would start too close.
    fn encounter(&mut self, speed: f64, approach: f64, offset: f64, t_c: f64) -> Option<u32> {
        let v_o = DVec2::from_angle(PI + approach) * speed;
        let v_u = DVec2::new(self.user_speed, 0.0);
        let rel = v_o - v_u;
        if rel.length() < 0.2 {
            return None;
        }
        let n = rel.normalize().perp();
        let at_c = self.user_at(t_c) + n * offset;
        let start = at_c - v_o * t_c;
        if (start - self.user_at(0.0)).length() < MIN_START_GAP_M {
            return None;
        }
        let end = at_c + v_o * (DURATION_S - t_c + 2.0);
        let path = format!("{{ to = [{:.4}, {:.4}], speed = {speed:.4} }}", end.x, end.y);
        let id = self.object(start, None, &path);
        self.planned.push((id, offset.abs(), t_c));
        Some(id)
    }
}

/// Draws `n` scenes from `seed`.
pub fn generate(n: usize, seed: u64) -> Vec<GeneratedScene> {
    (0..n).map(|k| generate_one(k, seed)).collect()
}

/// Draws scene `k` of `seed`.
pub fn generate_one(k: usize, seed: u64) -> GeneratedScene {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    rng.set_stream(k as u64);
    let kind = KINDS[k % KINDS.len()];
    let name = format!("gen_{seed}_{k:05}");
    let waits = kind == "stop";
    let user_speed = if waits { 0.0 } else { rng.random_range(0.8..1.5) };
    let mut b = Builder { name: name.clone(), toml: String::new(), planned: Vec::new(), user_speed, next_id: 1 };
    let mut toml = format!(
        "name = \"{name}\"\nintent = \"Generated ({kind}, seed {seed}, scene {k}, split {:?}).\"\nduration_s = {DURATION_S}\n\n[user]\nstart = [0, 0]\n",
        split_of(k)
    );
    if waits {
        toml.push_str(&format!("heading_deg = 0\npath = [{{ pause_s = {DURATION_S} }}]\n"));
    } else {
        let end = user_speed * DURATION_S;
        toml.push_str(&format!("path = [{{ to = [{end:.4}, 0], speed = {user_speed:.4} }}]\n"));
    }
    b.toml = toml;
    let encounter = |b: &mut Builder, rng: &mut ChaCha8Rng, max_angle: f64, max_offset: f64| {
        for _ in 0..20 {
            let speed = rng.random_range(0.5..2.5);
            let approach = rng.random_range(-max_angle..max_angle);
            let offset = rng.random_range(-max_offset..max_offset);
            let t_c = rng.random_range(5.0..10.0);
            if b.encounter(speed, approach, offset, t_c).is_some() {
                return;
            }
        }
    };
    match kind {
        "encounter" => {
            let count = rng.random_range(1..=2);
            for _ in 0..count {
                encounter(&mut b, &mut rng, 110f64.to_radians(), 2.5);
            }
        }
        "crowd" => {
            let count = rng.random_range(3..=10);
            for _ in 0..count {
                encounter(&mut b, &mut rng, 30f64.to_radians(), 3.0);
            }
        }
        "stop" => {
            // Heads at the waiting wearer, stops short, waits, walks off sideways.
            let speed = rng.random_range(0.7..1.6);
            let gap = rng.random_range(1.3..3.0);
            let y = rng.random_range(-0.3..0.3);
            let from = DVec2::new(rng.random_range(8.0..12.0), y);
            let wait = rng.random_range(1.0..4.0);
            let side = if rng.random_bool(0.5) { 5.0 } else { -5.0 };
            let path = format!(
                "{{ to = [{gap:.4}, {y:.4}], speed = {speed:.4} }}, {{ pause_s = {wait:.4} }}, {{ to = [{gap:.4}, {:.4}], speed = {speed:.4} }}",
                y + side
            );
            b.object(from, None, &path);
            encounter(&mut b, &mut rng, 110f64.to_radians(), 2.5);
        }
        "turn" => {
            // Walks ahead of the wearer, then turns across (or away from) the
            // wearer's line on an arc.
            let speed = rng.random_range(0.7..1.8);
            let start = DVec2::new(rng.random_range(9.0..15.0), rng.random_range(-4.0..4.0));
            let heading = PI + rng.random_range(-0.6..0.6);
            let leg = rng.random_range(1.0..3.0);
            let turn: f64 = rng.random_range(30.0..90.0) * if rng.random_bool(0.5) { 1.0 } else { -1.0 };
            let radius = rng.random_range(2.0..5.0);
            let p1 = start + DVec2::from_angle(heading) * leg;
            let left = DVec2::from_angle(heading).perp();
            let center = p1 + left * radius * turn.signum();
            let p2 = center + DVec2::from_angle(turn.to_radians()).rotate(p1 - center);
            let p3 = p2 + DVec2::from_angle(heading + turn.to_radians()) * 15.0;
            let path = format!(
                "{{ to = [{:.4}, {:.4}], speed = {speed:.4} }}, {{ turn_deg = {turn:.4}, radius_m = {radius:.4}, speed = {speed:.4} }}, {{ to = [{:.4}, {:.4}], speed = {speed:.4} }}",
                p1.x, p1.y, p3.x, p3.y
            );
            b.object(start, Some(heading), &path);
        }
        _ => {
            // Static hazards near the wearer's line, and one walker.
            let poles = rng.random_range(1..=3);
            for _ in 0..poles {
                let id = 100 + b.next_id;
                b.next_id += 1;
                let at = DVec2::new(rng.random_range(4.0..b.user_speed * DURATION_S), rng.random_range(-1.5..1.5));
                let r = rng.random_range(0.05..0.2);
                let _ = write!(
                    b.toml,
                    "\n[[obstacles]]\nid = {id}\nkind = \"pole\"\nat = [{:.4}, {:.4}]\nradius_m = {r:.4}\n",
                    at.x, at.y
                );
            }
            encounter(&mut b, &mut rng, 110f64.to_radians(), 2.5);
        }
    }
    GeneratedScene { name: b.name, toml: b.toml, planned: b.planned }
}

/// The geometry checks every generated scene passes: it parses as a scene
/// file, every walker starts at least [`MIN_START_GAP_M`] from the wearer,
/// and each planned encounter's closest approach on the continuous paths
/// is the planned one within [`APPROACH_TOLERANCE_M`].
pub fn check(scene: &GeneratedScene) -> Result<Scene, SceneError> {
    let parsed = Scene::parse(&format!("{}.toml", scene.name), &scene.toml)?;
    let invalid = |msg: String| SceneError::Invalid { file: format!("{}.toml", scene.name), line: 0, msg };
    let ep = Episode::from_scene(&parsed);
    let first = ep.frames.first().ok_or_else(|| invalid("no frames".into()))?;
    for o in first.objects.iter().filter(|o| !o.is_static) {
        if o.p.length() < MIN_START_GAP_M - 1e-6 {
            return Err(invalid(format!("object {} starts {:.2} m from the wearer", o.id, o.p.length())));
        }
    }
    for &(id, planned, t_c) in &scene.planned {
        let o = parsed
            .objects
            .iter()
            .find(|o| o.id == id)
            .ok_or_else(|| invalid(format!("object {id} is not in the scene")))?;
        // The continuous paths, every millisecond within a second of the plan.
        let closest = (-1000..=1000)
            .map(|ms| t_c + ms as f64 * 1e-3)
            .map(|t| (o.mover.path.sample(t).p - parsed.user.path.sample(t).p).length())
            .fold(f64::INFINITY, f64::min);
        if (closest - planned).abs() > APPROACH_TOLERANCE_M {
            return Err(invalid(format!("object {id} comes to {closest:.3} m, planned {planned:.3} m")));
        }
    }
    Ok(parsed)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deterministic_per_seed_and_independent_of_count() {
        let a = generate(40, 7);
        assert_eq!(a, generate(40, 7));
        assert_eq!(a[..10], generate(10, 7)[..]);
        assert_ne!(a, generate(40, 8));
    }

    #[test]
    fn every_generated_scene_passes_the_geometry_checks() {
        let scenes = generate(200, 1);
        let mut collide = 0;
        let mut miss = 0;
        for s in &scenes {
            check(s).unwrap_or_else(|e| panic!("{}: {e}\n{}", s.name, s.toml));
            for &(_, d, _) in &s.planned {
                if d < 1.0 { collide += 1 } else { miss += 1 }
            }
        }
        assert!(collide > 50 && miss > 50, "{collide} within the bubble, {miss} outside");
        let splits: Vec<Split> = (0..scenes.len()).map(split_of).collect();
        assert_eq!(splits.iter().filter(|s| **s == Split::Test).count(), 40);
        assert_eq!(splits.iter().filter(|s| **s == Split::Validation).count(), 40);
    }
}
