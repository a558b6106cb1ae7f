//! Ground truth sampled at the device's frame rate in the 2D ego frame: the
//! input of experiment 1 and the reference of every experiment.

use glam::DVec2;

use crate::path::PathSample;
use crate::scene::Scene;

/// One object in one frame, in the ego frame (x forward along the wearer's
/// heading, y left, origin at the wearer), relative to the wearer.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EgoObject {
    pub id: u32,
    pub p: DVec2,
    /// d/dt of `p` as the device sees it: includes the wearer's own motion
    /// and turning.
    pub v: DVec2,
    pub is_static: bool,
    /// Static structure (a wall, a long kerb): its footprint in the ego frame.
    pub structure: Option<pedrisk_components::StructureLine>,
}

#[derive(Clone, Debug, Default, PartialEq)]
pub struct EgoFrame {
    pub t_s: f64,
    pub objects: Vec<EgoObject>,
}

/// A sampled run: one wearer, their objects, frame by frame.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Episode {
    pub name: String,
    pub intent: String,
    pub fps: f64,
    pub frames: Vec<EgoFrame>,
    /// The wearer's true pose in the world, per frame.
    pub user: Vec<PathSample>,
}

/// The wearer's pose as the ego frame: `ego_from_world`.
#[derive(Clone, Copy, Debug)]
pub struct EgoFromWorld {
    pub user: PathSample,
    rot: DVec2,
}

impl EgoFromWorld {
    pub fn new(user: PathSample) -> Self {
        Self { user, rot: DVec2::from_angle(-user.heading) }
    }

    pub fn point(&self, p_in_world: DVec2) -> DVec2 {
        self.rot.rotate(p_in_world - self.user.p)
    }

    /// Apparent velocity of a world point moving with `v_in_world`:
    /// d/dt R(−h)(p − p_u) = R(−h)(v − v_u) − ω·J·p_ego, J the 90° rotation.
    pub fn velocity(&self, p_in_world: DVec2, v_in_world: DVec2) -> DVec2 {
        let p_ego = self.point(p_in_world);
        self.rot.rotate(v_in_world - self.user.v) - self.user.yaw_rate * p_ego.perp()
    }
}

/// Step for the central difference of static obstacles' nearest points, s.
const NEAREST_POINT_DT: f64 = 1e-3;

impl Episode {
    pub fn from_scene(scene: &Scene) -> Episode {
        let n = (scene.duration_s * scene.fps + 1e-9).floor() as usize + 1;
        let mut frames = Vec::with_capacity(n);
        let mut user = Vec::with_capacity(n);
        for f in 0..n {
            let t = f as f64 / scene.fps;
            let ego = EgoFromWorld::new(scene.user.path.sample(t));
            let mut objects = Vec::with_capacity(scene.objects.len() + scene.obstacles.len());
            for o in &scene.objects {
                if t + 1e-9 < o.mover.appear_s || t > o.mover.vanish_s + 1e-9 {
                    continue;
                }
                let s = o.mover.path.sample(t);
                objects.push(EgoObject {
                    id: o.id,
                    p: ego.point(s.p),
                    v: ego.velocity(s.p, s.v),
                    is_static: false,
                    structure: None,
                });
            }
            for ob in &scene.obstacles {
                // A static obstacle is reported at its footprint point nearest
                // the wearer (a wall has no meaningful centre); its velocity is
                // the rate of change of that point in the ego frame.
                let nearest = |t: f64| {
                    let e = EgoFromWorld::new(scene.user.path.sample(t));
                    e.point(ob.shape.closest_point(e.user.p))
                };
                let p = ego.point(ob.shape.closest_point(ego.user.p));
                let v = (nearest(t + NEAREST_POINT_DT) - nearest(t - NEAREST_POINT_DT)) / (2.0 * NEAREST_POINT_DT);
                let structure = ob.shape.structure_line().map(|(a, b, half_width)| pedrisk_components::StructureLine {
                    a: ego.point(a),
                    b: ego.point(b),
                    half_width,
                });
                objects.push(EgoObject { id: ob.id, p, v, is_static: true, structure });
            }
            frames.push(EgoFrame { t_s: t, objects });
            user.push(ego.user);
        }
        Episode { name: scene.name.clone(), intent: scene.intent.clone(), fps: scene.fps, frames, user }
    }

    /// Every object id that appears in the episode, ascending.
    pub fn object_ids(&self) -> Vec<u32> {
        let mut ids: Vec<u32> = self.frames.iter().flat_map(|f| f.objects.iter().map(|o| o.id)).collect();
        ids.sort_unstable();
        ids.dedup();
        ids
    }

    /// Distance series per object id (None where absent), in id order.
    #[allow(clippy::expect_used, reason = "invariants: id collected above")]
    pub fn distances(&self) -> Vec<(u32, Vec<Option<f64>>)> {
        let ids = self.object_ids();
        let mut out: Vec<(u32, Vec<Option<f64>>)> = ids.iter().map(|&id| (id, vec![None; self.frames.len()])).collect();
        for (f, frame) in self.frames.iter().enumerate() {
            for o in &frame.objects {
                let k = ids.binary_search(&o.id).expect("id collected above");
                out[k].1[f] = Some(o.p.length());
            }
        }
        out
    }

    pub fn duration_s(&self) -> f64 {
        self.frames.len() as f64 / self.fps
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn apparent_velocity_matches_finite_difference_while_turning() {
        let text = r#"
name = "turn"
intent = "t"
duration_s = 8
[user]
start = [0, 0]
path = [{ to = [2, 0], speed = 1.0 }, { turn_deg = 90, radius_m = 2, speed = 1.0 }]
[[objects]]
id = 1
start = [6, 3]
path = [{ to = [0, 3], speed = 1.2 }]
"#;
        let scene = Scene::parse("turn.toml", text).unwrap();
        let at = |t: f64| {
            let e = EgoFromWorld::new(scene.user.path.sample(t));
            let s = scene.objects[0].mover.path.sample(t);
            (e.point(s.p), e.velocity(s.p, s.v))
        };
        for t in [1.0, 3.0, 4.0, 4.9] {
            let h = 1e-5;
            let fd = (at(t + h).0 - at(t - h).0) / (2.0 * h);
            assert!((fd - at(t).1).length() < 1e-6, "t={t}: {fd} vs {}", at(t).1);
        }
    }

    #[test]
    fn static_pole_approaches_at_walking_speed() {
        let text = r#"
name = "pole"
intent = "t"
duration_s = 4
[user]
start = [0, 0]
path = [{ to = [10, 0], speed = 1.2 }]
[[obstacles]]
id = 9
kind = "pole"
at = [6, 0]
radius_m = 0.1
"#;
        let ep = Episode::from_scene(&Scene::parse("p.toml", text).unwrap());
        assert_eq!(ep.frames.len(), 61);
        let o = ep.frames[15].objects[0];
        assert!((o.p - DVec2::new(6.0 - 0.1 - 1.2, 0.0)).length() < 1e-9);
        assert!((o.v - DVec2::new(-1.2, 0.0)).length() < 1e-6);
    }
}
