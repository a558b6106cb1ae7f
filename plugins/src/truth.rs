//! Experiment 1's source: ground-truth object states from a sampled
//! [`Episode`] fed straight into the tracks, optionally corrupted by the
//! paper's two noise types (BRIEF §7).
//!
//! * Position noise: i.i.d. Gaussian N(0, σ²) on each axis of each position.
//! * ID swaps: in every frame each object, with probability p, exchanges its
//!   reported id with another object present in that frame (chosen
//!   uniformly); the exchange persists, as a tracker's swap does. An object
//!   alone in its frame gets a fresh id instead (a track lost and reborn).
//! * States ([`VelocitySource`]): `tracker` (the default with position
//!   noise and no id swaps) gives the noisy positions to the device's own
//!   Track stage as detections, one per object per frame, and the methods
//!   read its confirmed tracks (ids, lag, lost and reborn tracks included;
//!   with `perception.stabilise` the particle filter + JPDA re-tracks them,
//!   as in experiments 2–5). `differenced` (the default with id swaps, the
//!   paper's protocol) reports every object under its (possibly swapped) id
//!   with the velocity from its reported positions at two consecutive
//!   frames; a new id has v = 0 in its first frame. `truth` keeps the true
//!   velocities.
//!
//! Every draw comes from a ChaCha8 generator seeded from the run seed and
//! the episode's name, so each episode's noise is the same whichever thread
//! runs it.

use std::collections::BTreeMap;

use bevy_ecs::prelude::*;
use glam::DVec2;
use pedrisk_components::{
    EgoHeading, FrameClock, GroundTruthFrame, MetricParams, ObjectState, PosVelCovariance, STRUCTURE_ID_BASE,
    TruthObject,
};
use pedrisk_core::{ReportedStates, StateSource, StateSourcePlugin, StateStep};
use pedrisk_scenes::Episode;
use pedrisk_scenes::path::PathSample;
use pedrisk_systems::assess::OraclePaths;
use pedrisk_systems::metrics::ideal_warning;
use pedrisk_systems::perception::stage::{PerceptionParams, Stabiliser, TrackStage, VecTracks, VestMotion};
use pedrisk_systems::predict::{PREDICTED, STEP_S};
use pedrisk_systems::track::UnseenHold;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum VelocitySource {
    /// `tracker` with position noise and no id swaps, `differenced` with id
    /// swaps, `truth` without noise.
    #[default]
    Auto,
    /// The device's tracker on the noisy positions.
    Tracker,
    /// Always from consecutive reported positions.
    Differenced,
    /// Always the true velocity.
    Truth,
}

/// What the methods read, once `auto` is resolved.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum StateMode {
    /// Every object under its reported id with its true velocity.
    Truth,
    /// Every object under its reported id, velocity differenced.
    Differenced,
    /// The tracker's confirmed tracks.
    Tracker,
}

/// The paper's noise on object states.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StateNoise {
    /// σ of the position noise per axis, m.
    pub position_sigma_m: f64,
    /// Probability per object and frame of an id swap.
    pub id_swap_p: f64,
    pub seed: u64,
    pub velocity: VelocitySource,
}

impl StateNoise {
    pub fn is_on(&self) -> bool {
        self.position_sigma_m > 0.0 || self.id_swap_p > 0.0
    }

    /// The states the methods read. Id swaps are noise on a tracker's
    /// output, so `auto` does not put the tracker behind them (it would undo
    /// them); with the tracker they are refused by the commands.
    pub fn mode(&self) -> StateMode {
        match self.velocity {
            VelocitySource::Auto if self.id_swap_p > 0.0 => StateMode::Differenced,
            VelocitySource::Auto if self.position_sigma_m > 0.0 => StateMode::Tracker,
            VelocitySource::Auto | VelocitySource::Truth => StateMode::Truth,
            VelocitySource::Tracker => StateMode::Tracker,
            VelocitySource::Differenced => StateMode::Differenced,
        }
    }
}

/// One reported object state (what the assessment receives).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReportedState {
    pub id: u32,
    pub state: ObjectState,
}

/// Applies [`StateNoise`] to an episode frame by frame.
pub struct NoiseModel {
    noise: StateNoise,
    rng: ChaCha8Rng,
    normal: Normal<f64>,
    /// Ground-truth id → reported id.
    reported: BTreeMap<u32, u32>,
    /// Reported id → last reported position, from the previous frame.
    last: BTreeMap<u32, DVec2>,
    next_fresh: u32,
    fps: f64,
    scratch: Vec<u32>,
}

fn fnv1a(s: &str) -> u64 {
    s.bytes().fold(0xcbf2_9ce4_8422_2325u64, |h, b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3))
}

impl NoiseModel {
    #[allow(clippy::expect_used, reason = "invariants: σ ≥ 0 is valid")]
    pub fn new(noise: StateNoise, episode: &Episode) -> Self {
        let max_id = episode.object_ids().last().copied().unwrap_or(0);
        Self {
            noise,
            rng: ChaCha8Rng::seed_from_u64(noise.seed ^ fnv1a(&episode.name)),
            normal: Normal::new(0.0, noise.position_sigma_m.max(0.0)).expect("σ ≥ 0 is valid"),
            reported: BTreeMap::new(),
            last: BTreeMap::new(),
            next_fresh: max_id.saturating_add(1_000_000),
            fps: episode.fps,
            scratch: Vec::new(),
        }
    }

    /// The reported states of frame `f` into `out` (sorted by reported id).
    pub fn frame(&mut self, episode: &Episode, f: usize, out: &mut Vec<ReportedState>) {
        out.clear();
        let frame = &episode.frames[f];
        for o in &frame.objects {
            self.reported.entry(o.id).or_insert(o.id);
        }
        if self.noise.id_swap_p > 0.0 {
            self.scratch.clear();
            self.scratch.extend(frame.objects.iter().map(|o| o.id));
            for k in 0..self.scratch.len() {
                if !self.rng.random_bool(self.noise.id_swap_p.clamp(0.0, 1.0)) {
                    continue;
                }
                let a = self.scratch[k];
                if self.scratch.len() == 1 {
                    self.reported.insert(a, self.next_fresh);
                    self.next_fresh = self.next_fresh.wrapping_add(1);
                } else {
                    let mut j = self.rng.random_range(0..self.scratch.len() - 1);
                    if j >= k {
                        j += 1;
                    }
                    let b = self.scratch[j];
                    let (ra, rb) = (self.reported[&a], self.reported[&b]);
                    self.reported.insert(a, rb);
                    self.reported.insert(b, ra);
                }
            }
        }
        let differenced = self.noise.mode() != StateMode::Truth;
        for o in &frame.objects {
            let mut p = o.p;
            if self.noise.position_sigma_m > 0.0 {
                p += DVec2::new(self.normal.sample(&mut self.rng), self.normal.sample(&mut self.rng));
            }
            let id = self.reported[&o.id];
            let v =
                if differenced { self.last.get(&id).map_or(DVec2::ZERO, |last| (p - *last) * self.fps) } else { o.v };
            out.push(ReportedState { id, state: ObjectState { p, v } });
        }
        out.sort_by_key(|r| r.id);
        self.last.clear();
        self.last.extend(out.iter().map(|r| (r.id, r.state.p)));
    }
}

/// Ideal warnings of every object in every frame, aligned with
/// `episode.frames[f].objects`.
pub fn ideal_warnings(episode: &Episode, params: &MetricParams) -> Vec<Vec<bool>> {
    let series = episode.distances();
    let flags: BTreeMap<u32, Vec<bool>> =
        series.iter().map(|(id, d)| (*id, ideal_warning(d, episode.fps, params))).collect();
    episode
        .frames
        .iter()
        .enumerate()
        .map(|(f, frame)| frame.objects.iter().map(|o| flags[&o.id][f]).collect())
        .collect()
}

/// Sets the clock to frame `f` of `episode` and publishes its ground truth
/// with the ideal warnings (`ideal` as from [`ideal_warnings`]).
pub fn publish_frame(
    episode: &Episode,
    ideal: &[Vec<bool>],
    f: usize,
    clock: &mut FrameClock,
    truth: &mut GroundTruthFrame,
) {
    let frame = &episode.frames[f];
    *clock = FrameClock { index: f as u64, t_ns: (frame.t_s * 1e9).round() as u64, dt_s: 1.0 / episode.fps };
    truth.available = true;
    truth.objects.clear();
    let user = episode.user.get(f).copied();
    truth.objects.extend(frame.objects.iter().zip(&ideal[f]).map(|(o, &ideal)| TruthObject {
        id: o.id,
        p: o.p,
        ideal,
        structure: o.structure,
        moving: user.and_then(|u| ground_speed(o.p, o.v, u)).map(|s| s > MOVING_MPS),
    }));
}

/// An object faster than this over the ground moves, m/s.
const MOVING_MPS: f64 = 0.2;

/// The object's speed over the ground from its ego-frame position `p` and
/// apparent velocity `v` (which carry the wearer's motion and turning) and
/// the wearer's true motion `u`: `v` + ω·(−p.y, p.x) + the wearer's
/// velocity in the ego frame.
fn ground_speed(p: DVec2, v: DVec2, u: PathSample) -> Option<f64> {
    let own = DVec2::from_angle(-u.heading).rotate(u.v);
    let s = (v + u.yaw_rate * DVec2::new(-p.y, p.x) + own).length();
    s.is_finite().then_some(s)
}

/// Where object `id` is at frame `j`, relative to the wearer, in the
/// heading-fixed frame (the world's axes); `None` if it is not in that frame.
fn relative_in_world(episode: &Episode, j: usize, id: u32) -> Option<DVec2> {
    let o = episode.frames.get(j)?.objects.iter().find(|o| o.id == id)?;
    let heading = episode.user.get(j)?.heading;
    heading.is_finite().then(|| EgoHeading(heading).to_fixed(o.p))
}

/// Analysis only (`evaluate --oracle-paths`): each object of the frame just
/// ingested gets its true future path, its position relative to the wearer
/// every [`STEP_S`] for [`PREDICTED`] steps, interpolated between the
/// episode's frames and expressed in this frame's ego frame, so the wearer's
/// own future walk and turns are in it as they happen. The source runs on
/// true states, so a track's id is the object's id. An object that vanishes,
/// or whose path runs past the episode's end, within those 4.8 s gets no
/// path and stays linear; structure stays linear as with every predictor.
pub fn publish_oracle_paths(source: Res<TruthSource>, mut oracle: ResMut<OraclePaths>) {
    oracle.0.clear();
    let Some(f) = source.next_frame.checked_sub(1) else { return };
    let episode = &source.episode;
    let Some(frame) = episode.frames.get(f) else { return };
    let Some(now) = episode.user.get(f).map(|u| EgoHeading(u.heading)).filter(|h| h.0.is_finite()) else { return };
    let at = |id: u32, k: usize| {
        let u = f as f64 + (k + 1) as f64 * STEP_S * episode.fps;
        let j = u.floor() as usize;
        let frac = u - j as f64;
        let a = relative_in_world(episode, j, id)?;
        let b = if frac > 1e-9 { relative_in_world(episode, j + 1, id)? } else { a };
        Some(now.to_ego(a + (b - a) * frac))
    };
    for o in frame.objects.iter().filter(|o| o.structure.is_none()) {
        let mut path = [DVec2::ZERO; PREDICTED];
        let complete = path.iter_mut().enumerate().all(|(k, slot)| at(o.id, k).map(|p| *slot = p).is_some());
        if complete {
            oracle.0.push((o.id, path));
        }
    }
    oracle.0.sort_unstable_by_key(|(id, _)| *id);
}

/// The episode being replayed, and its per-frame cursor.
#[derive(Resource)]
pub struct TruthSource {
    pub episode: Episode,
    pub ideal: Vec<Vec<bool>>,
    pub next_frame: usize,
    noise: NoiseModel,
    reported: Vec<ReportedState>,
    /// `reported` as (id, state), for the entity sync (without the tracker).
    pairs: Vec<(u32, ObjectState)>,
    entities: BTreeMap<u32, Entity>,
    /// This frame's structure ids (walls, kerbs), sorted; reused.
    structure_ids: Vec<u32>,
    /// The device's Track (and Stabilise) stage, in [`StateMode::Tracker`].
    tracking: Option<DeviceTracking>,
}

/// The device's Track stage (and, with `perception.stabilise`, its
/// Stabilise stage) run on the noisy positions as detections. The wearer's
/// heading change between frames is the vest's yaw, as the gyro would
/// measure it.
struct DeviceTracking {
    params: PerceptionParams,
    motion: VestMotion,
    stage: TrackStage,
    stabiliser: Option<Stabiliser>,
    /// The stages' tracks (the schedule keeps them as entities; this
    /// source runs the stages on its own).
    tracks: VecTracks,
    /// The reported tracks, (id, state) and (id, covariance), sorted by id.
    states: Vec<(u32, ObjectState)>,
    covariances: Vec<(u32, PosVelCovariance)>,
    detections: Vec<DVec2>,
    structure: Vec<DVec2>,
    last_heading: Option<f64>,
}

impl DeviceTracking {
    /// The stages with `params`, except the tracker's measurement noise: the
    /// detections here carry the source's own noise, σ on each axis at
    /// every range, not the stereo depth error the device's model describes.
    fn new(params: &PerceptionParams, sigma_m: f64) -> Self {
        let mut params = *params;
        params.tracker.meas_sigma0_m = sigma_m.max(0.01);
        params.tracker.meas_sigma_per_m2 = 0.0;
        // Every object is a detection here, in every direction: there is no
        // view outside which a track could be held unseen.
        params.tracker.hold = UnseenHold::OFF;
        params.particle.hold = UnseenHold::OFF;
        let params = &params;
        Self {
            params: *params,
            motion: VestMotion::default(),
            stage: TrackStage::new(params),
            stabiliser: params.stabilise.then(|| Stabiliser::new(params)),
            tracks: VecTracks::default(),
            states: Vec::new(),
            covariances: Vec::new(),
            detections: Vec::new(),
            structure: Vec::new(),
            last_heading: None,
        }
    }

    /// One frame at time `t` with the wearer's `heading`: the detections
    /// through the stages, the reported tracks and their covariances
    /// sorted by id in `self.states` and `self.covariances`.
    fn step(&mut self, t: f64, dt: f64, heading: Option<f64>) {
        self.motion.frame_yaw = match (heading, self.last_heading) {
            // Headings may be unwrapped angles or not.
            (Some(h), Some(last)) if self.params.yaw_compensation => pedrisk_scenes::path::wrap_angle(h - last),
            _ => 0.0,
        };
        self.last_heading = heading;
        self.stage.step(&self.params, &mut self.motion, t, dt, &self.detections, &self.structure, &mut self.tracks);
        if let Some(st) = &mut self.stabiliser {
            st.step(&self.params, self.motion.frame_yaw, &self.stage, &mut self.tracks);
        }
        let (states, covariances) = (&mut self.states, &mut self.covariances);
        states.clear();
        covariances.clear();
        self.tracks.report(&self.params, TrackStage::turn_rate(&self.params, &self.motion), |id, s, c| {
            states.push((id, s));
            covariances.push((id, c));
        });
        states.sort_unstable_by_key(|c| c.0);
        covariances.sort_unstable_by_key(|c| c.0);
        if self.params.motion.snap_static {
            self.snap_static(TrackStage::turn_rate(&self.params, &self.motion));
        }
    }

    /// `perception.motion.snap_static` here as the schedule's
    /// `publish_tracks` does it: the walking speed from this frame's
    /// reports, then each report classed static moved to the velocity of
    /// standing still. No IMU here, so no step rhythm: any walking speed
    /// the static-looking tracks agree on is the wearer's.
    fn snap_static(&mut self, turn_rate: f64) {
        use pedrisk_systems::walking_speed::unturned;
        let walking = &mut self.stage.walking;
        walking.begin(None);
        for ((_, s), (_, c)) in self.states.iter().zip(&self.covariances) {
            walking.offer(unturned(s.v, s.p, turn_rate), c.vv);
        }
        walking.end(self.stage.dt);
        for ((_, s), (_, c)) in self.states.iter_mut().zip(&self.covariances) {
            if walking.classify(unturned(s.v, s.p, turn_rate), c.vv) == pedrisk_components::TrackMotion::Static
                && let Some(v) = walking.static_velocity(s.p, turn_rate)
            {
                s.v = v;
            }
        }
    }
}

impl TruthSource {
    /// Replays `episode` with `noise`; `perception` configures the tracker
    /// when the states come from it ([`StateMode::Tracker`]).
    pub fn new(episode: Episode, noise: StateNoise, metric: &MetricParams, perception: &PerceptionParams) -> Self {
        let ideal = ideal_warnings(&episode, metric);
        let tracking =
            (noise.mode() == StateMode::Tracker).then(|| DeviceTracking::new(perception, noise.position_sigma_m));
        let noise = NoiseModel::new(noise, &episode);
        Self {
            episode,
            ideal,
            next_frame: 0,
            noise,
            reported: Vec::new(),
            pairs: Vec::new(),
            entities: BTreeMap::new(),
            structure_ids: Vec::new(),
            tracking,
        }
    }

    pub fn frames(&self) -> usize {
        self.episode.frames.len()
    }
}

/// Feeds ground-truth (or noisy) object states into the tracks each frame.
pub type TruthSourcePlugin = StateSourcePlugin<TruthSource>;

impl StateSource for TruthSource {
    fn advance(&mut self, step: StateStep<'_>) -> bool {
        let f = self.next_frame;
        if f >= self.episode.frames.len() {
            step.end.0 = true;
            return false;
        }
        self.next_frame += 1;
        step.end.0 = self.next_frame >= self.episode.frames.len();
        publish_frame(&self.episode, &self.ideal, f, step.clock, step.truth);
        // The ego frame turns with the wearer's heading, so that heading is
        // the frame the track histories are kept in.
        if let Some(u) = self.episode.user.get(f).filter(|u| u.heading.is_finite()) {
            step.heading.0 = u.heading;
        }
        self.noise.frame(&self.episode, f, &mut self.reported);
        // Static structure (walls, kerbs) is reported as structure, as the
        // Cluster stage's segments are: under ids from STRUCTURE_ID_BASE, or
        // through the structure tracker.
        // The frame's structure ids once, sorted, so each reported state is
        // one binary search (a crowd frame reports dozens of states).
        let frame = &self.episode.frames[f];
        self.structure_ids.clear();
        self.structure_ids.extend(frame.objects.iter().filter(|o| o.structure.is_some()).map(|o| o.id));
        self.structure_ids.sort_unstable();
        let structure_ids = &self.structure_ids;
        let is_structure = |id: u32| !structure_ids.is_empty() && structure_ids.binary_search(&id).is_ok();
        // Tracks whose id is not reported this frame end; new ids start tracks.
        match &mut self.tracking {
            None => {
                self.pairs.clear();
                self.pairs.extend(self.reported.iter().map(|r| {
                    let id = if is_structure(r.id) { r.id.saturating_add(STRUCTURE_ID_BASE) } else { r.id };
                    (id, r.state)
                }));
                self.pairs.sort_unstable_by_key(|(id, _)| *id);
            }
            Some(tracking) => {
                tracking.detections.clear();
                tracking.detections.extend(self.reported.iter().filter(|r| !is_structure(r.id)).map(|r| r.state.p));
                tracking.structure.clear();
                tracking.structure.extend(self.reported.iter().filter(|r| is_structure(r.id)).map(|r| r.state.p));
                let heading = self.episode.user.get(f).map(|u| u.heading);
                let t = self.episode.frames[f].t_s;
                tracking.step(t, 1.0 / self.episode.fps, heading);
            }
        }
        true
    }

    fn reported(&mut self) -> ReportedStates<'_> {
        let (states, covariances) = match &self.tracking {
            Some(t) => (&t.states[..], &t.covariances[..]),
            None => (&self.pairs[..], &[][..]),
        };
        ReportedStates { states, covariances, entities: &mut self.entities }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pedrisk_scenes::{EgoFrame, EgoObject};

    fn episode() -> Episode {
        let frames = (0..30)
            .map(|f| EgoFrame {
                t_s: f as f64 / 15.0,
                objects: (1..=3)
                    .map(|id| EgoObject {
                        id,
                        p: DVec2::new(id as f64, f as f64 * 0.1),
                        v: DVec2::new(0.0, 1.5),
                        is_static: false,
                        structure: None,
                    })
                    .collect(),
            })
            .collect();
        Episode { name: "t".into(), intent: String::new(), fps: 15.0, frames, user: vec![] }
    }

    fn run(noise: StateNoise) -> Vec<Vec<ReportedState>> {
        let ep = episode();
        let mut m = NoiseModel::new(noise, &ep);
        (0..ep.frames.len())
            .map(|f| {
                let mut out = Vec::new();
                m.frame(&ep, f, &mut out);
                out
            })
            .collect()
    }

    /// Through the tracker, `motion.snap_static` reports the tracks of the
    /// poles a walking wearer passes at the velocity of standing still and
    /// leaves the crossing walker's, and every position, to the filter.
    #[test]
    fn the_tracker_path_reports_static_tracks_at_the_walking_speed() {
        let run = |snap_static: bool| {
            let mut params = PerceptionParams::default();
            params.motion.snap_static = snap_static;
            let mut tracking = DeviceTracking::new(&params, 0.05);
            let mut frames = Vec::new();
            for f in 0..60 {
                let t = f as f64 / 15.0;
                tracking.detections.clear();
                // Poles passed at 1.2 m/s, and a walker crossing ahead.
                tracking.detections.extend([-1.0, 1.5, 3.0].map(|y| DVec2::new(8.0 - 1.2 * t, y)));
                tracking.detections.push(DVec2::new(5.0, -3.0 + 1.0 * t));
                tracking.step(t, 1.0 / 15.0, None);
                let walking = tracking.stage.walking;
                frames.push((walking, tracking.states.clone(), tracking.covariances.clone()));
            }
            frames
        };
        let (on, off) = (run(true), run(false));
        let (mut snapped, mut kept) = (0, 0);
        for (f, ((walking, on, _), (_, off, cov))) in on.iter().zip(&off).enumerate() {
            assert_eq!(on.len(), off.len(), "frame {f}");
            for (((id, s), (id_off, s_off)), (_, c)) in on.iter().zip(off).zip(cov) {
                assert_eq!((id, s.p), (id_off, s_off.p), "frame {f}: the filter's tracks and positions");
                if walking.classify(s_off.v, c.vv) == pedrisk_components::TrackMotion::Static {
                    assert_eq!(Some(s.v), walking.static_velocity(s.p, 0.0), "frame {f} track {id}");
                    // The first frames' speed is one pole's own velocity.
                    snapped += usize::from(s.v != s_off.v);
                } else {
                    assert_eq!(s.v, s_off.v, "frame {f} track {id}");
                    kept += 1;
                }
            }
        }
        assert!(snapped >= 60 && kept >= 20, "poles moved off their own velocity {snapped}, others kept {kept}");
    }

    #[test]
    fn clean_states_pass_through() {
        let r = run(StateNoise::default());
        assert_eq!(r[5][1].state, ObjectState::new(2.0, 0.5, 0.0, 1.5));
    }

    #[test]
    fn velocities_are_differenced_from_noisy_positions() {
        let r = run(StateNoise { position_sigma_m: 0.1, seed: 3, ..Default::default() });
        assert_eq!(r[0][0].state.v, DVec2::ZERO);
        let v = (r[7][0].state.p - r[6][0].state.p) * 15.0;
        assert!((r[7][0].state.v - v).length() < 1e-12);
        // Noise is there, and it is the same with the same seed.
        assert!((r[7][0].state.p - DVec2::new(1.0, 0.7)).length() > 1e-6);
        assert_eq!(r, run(StateNoise { position_sigma_m: 0.1, seed: 3, ..Default::default() }));
        assert_ne!(r, run(StateNoise { position_sigma_m: 0.1, seed: 4, ..Default::default() }));
    }

    #[test]
    fn id_swaps_permute_reported_ids() {
        let r = run(StateNoise { id_swap_p: 0.2, seed: 1, ..Default::default() });
        let swapped = r.iter().any(|frame| frame.iter().any(|s| s.id as f64 != s.state.p.x));
        assert!(swapped);
        for frame in &r {
            let mut ids: Vec<u32> = frame.iter().map(|s| s.id).collect();
            ids.sort();
            assert_eq!(ids, vec![1, 2, 3], "a swap keeps the id set");
        }
    }
}

#[cfg(test)]
mod oracle_tests {
    use super::*;
    use bevy_ecs::system::RunSystemOnce;
    use pedrisk_scenes::path::PathSample;
    use pedrisk_scenes::{EgoFrame, EgoFromWorld, EgoObject};

    /// The wearer walks along x while turning; object 1 walks a parabola
    /// and vanishes after 5.5 s; object 2 stays. In the world, analytically.
    fn wearer(t: f64) -> PathSample {
        PathSample { p: DVec2::new(t, 0.0), v: DVec2::X, heading: 0.3 * t, yaw_rate: 0.3 }
    }
    fn object(id: u32, t: f64) -> DVec2 {
        if id == 1 { DVec2::new(5.0 - t, 1.0 + 0.5 * t * t) } else { DVec2::new(2.0, -3.0) }
    }

    fn episode(fps: f64) -> Episode {
        let n = (6.0 * fps) as usize;
        let frames = (0..n)
            .map(|f| {
                let t = f as f64 / fps;
                let ego = EgoFromWorld::new(wearer(t));
                let ids: &[u32] = if t <= 5.5 { &[1, 2] } else { &[2] };
                let objects = ids
                    .iter()
                    .map(|&id| EgoObject {
                        id,
                        p: ego.point(object(id, t)),
                        v: DVec2::ZERO,
                        is_static: false,
                        structure: None,
                    })
                    .collect();
                EgoFrame { t_s: t, objects }
            })
            .collect();
        let user = (0..n).map(|f| wearer(f as f64 / fps)).collect();
        Episode { name: "oracle".into(), intent: String::new(), fps, frames, user }
    }

    fn oracle_at(episode: Episode, f: usize) -> Vec<(u32, PredictedPathOf)> {
        let mut world = World::new();
        let mut source =
            TruthSource::new(episode, StateNoise::default(), &MetricParams::default(), &PerceptionParams::default());
        source.next_frame = f + 1;
        world.insert_resource(source);
        world.init_resource::<OraclePaths>();
        world.run_system_once(publish_oracle_paths).expect("the system runs");
        world.resource::<OraclePaths>().0.clone()
    }
    type PredictedPathOf = pedrisk_systems::assess::risk::PredictedPath;

    #[test]
    fn oracle_paths_are_the_true_future_in_the_current_ego_frame() {
        // At 15 Hz a 0.4 s step is 6 frames: exact. At 14 Hz it is 5.6
        // frames: interpolated between frames, so within the curve's sag.
        for (fps, tol) in [(15.0, 1e-12), (14.0, 2e-3)] {
            let f = (0.5 * fps) as usize;
            let t = f as f64 / fps;
            let paths = oracle_at(episode(fps), f);
            let ids: Vec<u32> = paths.iter().map(|(id, _)| *id).collect();
            assert_eq!(ids, [1, 2]);
            for (id, path) in &paths {
                for (k, p) in path.iter().enumerate() {
                    let s = t + (k + 1) as f64 * STEP_S;
                    // Relative to the wearer then, in the ego frame of now.
                    let want = DVec2::from_angle(-wearer(t).heading).rotate(object(*id, s) - wearer(s).p);
                    assert!((*p - want).length() < tol, "fps {fps} id {id} k {k}: {p} against {want}");
                }
            }
        }
    }

    #[test]
    fn an_object_that_vanishes_within_the_path_gets_none() {
        // At 1 s object 1 vanishes 4.5 s later, inside the 4.8 s path.
        let paths = oracle_at(episode(15.0), 15);
        assert_eq!(paths.iter().map(|(id, _)| *id).collect::<Vec<_>>(), [2]);
        // Near the end of the episode the path runs past it.
        assert!(oracle_at(episode(15.0), 80).is_empty());
    }
}
