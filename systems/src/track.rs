//! Tracking: a constant-velocity Kalman filter per object in the 2D ground
//! frame (BRIEF §1, stage 6), with Hungarian assignment of detections to
//! tracks on Mahalanobis distance inside a χ² gate, and track management:
//! a new track per unassigned detection, confirmed after `confirm_hits`
//! hits, deleted after `max_misses` consecutive misses (a tentative track
//! at its first miss). Ids are never reused.
//!
//! x = [p, v], F = [[I, Δt·I], [0, I]], Q = q·[[Δt³/3·I, Δt²/2·I],
//! [Δt²/2·I, Δt·I]], H = [I 0], R = σ(r)²·I with σ(r) = σ0 + k·r² growing
//! with range r like stereo depth error. Written in 2×2 blocks.

use glam::{DMat2, DVec2};
use pedrisk_components::{ObjectState, PosVelCovariance, StateCovariance};

use crate::assign::{FORBIDDEN, SparseScratch, solve_sparse};
use crate::neighbours::{NeighbourGrid, gate_radius};
use crate::track_store::TrackStore;
use crate::walking_speed::WalkingSpeed;

/// The Kalman tracker's motion and measurement noise, gate and track logic.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct TrackerParams {
    /// q: spectral density of the random acceleration, m²/s³.
    pub process_accel: f64,
    /// σ0 of a detection's position, m.
    pub meas_sigma0_m: f64,
    /// k of σ(r) = σ0 + k·r², 1/m.
    pub meas_sigma_per_m2: f64,
    /// σ of a new track's velocity, m/s.
    pub init_speed_sigma: f64,
    /// Mahalanobis² gate (9.21 = 99 % for 2 degrees of freedom).
    pub gate_chi2: f64,
    /// Hits before a track is confirmed (reported).
    pub confirm_hits: u32,
    /// Consecutive misses before a confirmed track is deleted.
    pub max_misses: u32,
    /// Confirmed tracks outside the cameras' view.
    #[serde(deserialize_with = "kalman_hold")]
    pub hold: UnseenHold,
}

/// How long a confirmed track predicted outside the cameras' view is
/// coasted without counting its misses: the cameras cannot see it there, so
/// not seeing it is no evidence that it is gone. Objects leave the view
/// sideways as the wearer passes them, and the ground and low objects below
/// it when near, while the ideal warning covers them until they are 2 m
/// away. Shared by both trackers.
///
/// Each tracker has its own default ([`UnseenHold::KALMAN`],
/// [`UnseenHold::PARTICLE`]), and a config section that sets some keys
/// keeps that tracker's default for the others ([`UnseenHold::over`]).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct UnseenHold {
    /// Longest coast outside the view, s (0: off, misses count everywhere).
    pub unseen_s: f64,
    /// The view: within this angle of straight ahead, degrees.
    pub half_angle_deg: f64,
    /// ...and at least this far from the wearer, m.
    pub near_m: f64,
    /// Only tracks with at least this many hits are held (their velocity
    /// is what carries them).
    pub min_hits: u32,
    /// A track classed static as it leaves the view is held in the walking
    /// frame instead: it coasts at the wearer's walking velocity (−u, 0),
    /// so that it stops when the wearer stops, for at most this long, s
    /// (0: off, it coasts on its own velocity like any other).
    pub static_s: f64,
}

impl UnseenHold {
    /// The Kalman tracker's default, chosen on the built-in scenes' training
    /// split (experiment 3 Risk + Hysteresis; docs/perception.md), and
    /// `min_hits` on a generated corpus's validation split (which the
    /// built-in training split could not tell).
    pub const KALMAN: Self = Self { unseen_s: 2.0, half_angle_deg: 85.0, near_m: 0.9, min_hits: 6, static_s: 0.0 };

    /// The particle filter's, chosen the same way (experiment 5 Hyst+JPDAF
    /// Risk, with the Kalman tracker's hold on; `min_hits` 6 and 0 were the
    /// same on the validation split).
    pub const PARTICLE: Self = Self { unseen_s: 3.0, min_hits: 0, ..Self::KALMAN };

    /// Off: misses count everywhere (a source that sees every direction).
    pub const OFF: Self = Self { unseen_s: 0.0, half_angle_deg: 180.0, near_m: 0.0, min_hits: 0, static_s: 0.0 };

    /// Whether an unassigned confirmed track at `p` (ego frame, x ahead) is
    /// held instead of missing.
    pub fn holds(&self, confirmed: bool, hits: u32, p: DVec2) -> bool {
        let out = p.y.atan2(p.x).abs().to_degrees() > self.half_angle_deg || p.length() < self.near_m;
        confirmed && hits >= self.min_hits && self.unseen_s > 0.0 && out
    }

    /// Whether a track lives on after this frame's misses: a tentative one
    /// only while it has none, a confirmed one up to `max_misses` of them
    /// and this hold's coast (`static_s` for one held in the walking frame).
    pub fn keeps(&self, confirmed: bool, misses: u32, unseen_s: f64, walking: bool, max_misses: u32) -> bool {
        let coast = if walking { self.static_s } else { self.unseen_s };
        if confirmed { misses <= max_misses && unseen_s <= coast } else { misses == 0 }
    }

    /// Whether a held track (`unseen_s` > 0) goes on in the walking frame:
    /// it already does, or its own velocity `v` (without the turn's
    /// apparent motion) with covariance `vv` is classed static now, as it
    /// has just left the view. The caller then sets its velocity to
    /// (−u, 0) for this frame's prediction; the frame's turn is applied to
    /// the tracks apart (`rotate_frame`).
    pub fn in_walking_frame(&self, unseen_s: f64, walking: bool, v: DVec2, vv: DMat2, speed: &WalkingSpeed) -> bool {
        self.static_s > 0.0
            && unseen_s > 0.0
            && speed.speed_mps.is_some()
            && (walking || speed.classify(v, vv) == pedrisk_components::TrackMotion::Static)
    }

    /// A config section's keys over `base` (the tracker's own default), so
    /// that the keys it leaves out keep that default rather than another's.
    pub fn over<'de, D: serde::Deserializer<'de>>(d: D, base: Self) -> Result<Self, D::Error> {
        #[derive(serde::Deserialize)]
        #[serde(deny_unknown_fields)]
        struct Set {
            unseen_s: Option<f64>,
            half_angle_deg: Option<f64>,
            near_m: Option<f64>,
            min_hits: Option<u32>,
            static_s: Option<f64>,
        }
        let set = <Set as serde::Deserialize>::deserialize(d)?;
        Ok(Self {
            unseen_s: set.unseen_s.unwrap_or(base.unseen_s),
            half_angle_deg: set.half_angle_deg.unwrap_or(base.half_angle_deg),
            near_m: set.near_m.unwrap_or(base.near_m),
            min_hits: set.min_hits.unwrap_or(base.min_hits),
            static_s: set.static_s.unwrap_or(base.static_s),
        })
    }
}

/// `[perception.tracker.hold]` over the Kalman tracker's default.
fn kalman_hold<'de, D: serde::Deserializer<'de>>(d: D) -> Result<UnseenHold, D::Error> {
    UnseenHold::over(d, UnseenHold::KALMAN)
}

impl Default for TrackerParams {
    fn default() -> Self {
        Self {
            // Walkers change velocity by ~0.5 m/s within a second.
            process_accel: 0.3,
            meas_sigma0_m: 0.05,
            meas_sigma_per_m2: 0.01,
            init_speed_sigma: 1.5,
            gate_chi2: 9.21,
            confirm_hits: 3,
            max_misses: 5,
            hold: UnseenHold::KALMAN,
        }
    }
}

/// One constant-velocity Kalman track.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct KalmanTrack {
    /// Track id.
    pub id: u32,
    /// Position, m.
    pub p: DVec2,
    /// Velocity, m/s.
    pub v: DVec2,
    /// Position covariance, m².
    pub cov_pp: DMat2,
    /// Position–velocity covariance, m²/s.
    pub cov_pv: DMat2,
    /// Velocity covariance, m²/s².
    pub cov_vv: DMat2,
    /// Frames with an assigned detection.
    pub hits: u32,
    /// Consecutive frames without one.
    pub misses: u32,
    /// Whether it has been confirmed.
    pub confirmed: bool,
    /// Time coasted outside the cameras' view since its last hit, s.
    pub unseen_s: f64,
    /// Held in the walking frame ([`UnseenHold::static_s`]).
    pub walking: bool,
}

impl KalmanTrack {
    /// Its position and velocity.
    pub fn state(&self) -> ObjectState {
        ObjectState { p: self.p, v: self.v }
    }

    /// (id, its covariance).
    pub fn covariance(&self) -> (u32, PosVelCovariance) {
        (self.id, PosVelCovariance { pp: self.cov_pp, pv: self.cov_pv, vv: self.cov_vv })
    }

    fn predict(&mut self, dt: f64, q: f64) {
        self.p += self.v * dt;
        let (pp, pv, vv) = (self.cov_pp, self.cov_pv, self.cov_vv);
        let i = DMat2::IDENTITY;
        self.cov_pp = pp + (pv + pv.transpose()) * dt + vv * (dt * dt) + i * (q * dt.powi(3) / 3.0);
        self.cov_pv = pv + vv * dt + i * (q * dt * dt / 2.0);
        self.cov_vv = vv + i * (q * dt);
    }

    /// Innovation covariance S = P_pp + R.
    fn innovation_cov(&self, r: f64) -> DMat2 {
        self.cov_pp + DMat2::IDENTITY * (r * r)
    }

    fn update(&mut self, z: DVec2, r: f64) {
        let s_inv = self.innovation_cov(r).inverse();
        let y = z - self.p;
        let k_p = self.cov_pp * s_inv;
        let k_v = self.cov_pv.transpose() * s_inv;
        self.p += k_p * y;
        self.v += k_v * y;
        let (pp, pv, vv) = (self.cov_pp, self.cov_pv, self.cov_vv);
        self.cov_pp = pp - k_p * pp;
        self.cov_pv = pv - k_p * pv;
        self.cov_vv = vv - k_v * pv;
        // Keep the blocks symmetric against rounding.
        self.cov_pp = (self.cov_pp + self.cov_pp.transpose()) * 0.5;
        self.cov_vv = (self.cov_vv + self.cov_vv.transpose()) * 0.5;
    }
}

impl TrackerParams {
    /// σ(r) = σ0 + k·r² of a detection at `z`, m.
    pub fn meas_sigma(&self, z: DVec2) -> f64 {
        self.meas_sigma0_m + self.meas_sigma_per_m2 * z.length_squared()
    }
}

/// One tracker's filters without their tracks: the parameters, the next
/// id and the per-frame buffers. The tracks are wherever a
/// [`TrackStore`] keeps them (entities in the schedule, a `Vec` in
/// [`Tracker`]).
#[derive(Clone, Debug, Default)]
pub struct KalmanFilterBank {
    /// Its parameters.
    pub params: TrackerParams,
    next_id: u32,
    grid: NeighbourGrid,
    edges: Vec<(u32, u32, f64)>,
    /// Per track, its gate radius and position (read once per frame).
    gates: Vec<(f64, DVec2, DMat2)>,
    assigned: Vec<Option<usize>>,
    det_used: Vec<bool>,
    scratch: SparseScratch,
}

impl KalmanFilterBank {
    /// A bank with no tracks yet.
    pub fn new(params: TrackerParams) -> Self {
        Self { params, next_id: 1, ..Self::default() }
    }

    /// A bank whose ids start at `first_id` (the structure tracker's at
    /// [`pedrisk_components::STRUCTURE_ID_BASE`]).
    pub fn with_first_id(params: TrackerParams, first_id: u32) -> Self {
        Self { params, next_id: first_id.max(1), ..Self::default() }
    }

    fn sigma(&self, z: DVec2) -> f64 {
        self.params.meas_sigma(z)
    }

    /// Re-expresses every track in the ego frame after it has turned by
    /// `yaw` (rad, counter-clockwise) since the last frame: p, v and their
    /// covariance rotate by −yaw. This is how the IMU keeps tracks steady
    /// while the torso turns; a non-finite angle is ignored.
    pub fn rotate_frame(tracks: &mut impl TrackStore<KalmanTrack>, yaw: f64) {
        if !yaw.is_finite() || yaw == 0.0 {
            return;
        }
        let r = DMat2::from_angle(-yaw);
        for i in 0..tracks.len() {
            let Some(t) = tracks.get_mut(i) else { continue };
            t.p = r * t.p;
            t.v = r * t.v;
            t.cov_pp = r * t.cov_pp * r.transpose();
            t.cov_pv = r * t.cov_pv * r.transpose();
            t.cov_vv = r * t.cov_vv * r.transpose();
        }
    }

    /// Before a frame's [`Self::step`]: the held tracks that go on in the
    /// walking frame ([`UnseenHold::in_walking_frame`]) take the wearer's
    /// velocity (−u, 0) from `speed` for their prediction.
    pub fn hold_in_walking_frame(&self, tracks: &mut impl TrackStore<KalmanTrack>, speed: &WalkingSpeed) {
        let hold = self.params.hold;
        let Some(u) = speed.speed_mps.filter(|_| hold.static_s > 0.0) else { return };
        for i in 0..tracks.len() {
            let Some(t) = tracks.get_mut(i) else { continue };
            if hold.in_walking_frame(t.unseen_s, t.walking, t.v, t.cov_vv, speed) {
                t.walking = true;
                t.v = DVec2::new(-u, 0.0);
            }
        }
    }

    /// One frame: predict by `dt`, assign `detections` (ground-plane
    /// positions), update, and manage `tracks`. Non-finite detections are
    /// ignored; a non-finite or negative `dt` only ages the tracks.
    pub fn step(&mut self, tracks: &mut impl TrackStore<KalmanTrack>, dt: f64, detections: &[DVec2]) {
        let dt = if dt.is_finite() && dt >= 0.0 { dt.min(5.0) } else { 0.0 };
        let q = self.params.process_accel;
        for i in 0..tracks.len() {
            if let Some(t) = tracks.get_mut(i) {
                t.predict(dt, q);
            }
        }
        let (n, m) = (tracks.len(), detections.len());
        // Only detections within a track's gate can be assigned to it: a grid
        // over the detections finds them, and the assignment runs per group
        // of tracks that share candidates, so that many tracks and many
        // detections cost about n log n, not n²m. A detection is inside the
        // χ² gate only if it lies within √(χ² λmax(S)) of the track, with S at
        // the largest measurement σ of the frame: that radius bounds the search.
        let sigma_max = detections.iter().filter(|z| z.is_finite()).map(|z| self.sigma(*z)).fold(0.0, f64::max);
        let gamma = self.params.gate_chi2;
        self.gates.clear();
        self.gates.extend((0..n).map(|i| match tracks.get(i) {
            Some(t) => {
                let c = t.cov_pp;
                let r = gate_radius(gamma, c.x_axis.x, 0.5 * (c.x_axis.y + c.y_axis.x), c.y_axis.y, sigma_max);
                (r, t.p, c)
            }
            // Not readable (cannot happen for a live track): gates nothing.
            None => (f64::NAN, DVec2::NAN, DMat2::NAN),
        }));
        let cell = self.gates.iter().map(|g| g.0).fold(0.0, f64::max);
        self.grid.build(detections.iter().copied(), cell);
        self.edges.clear();
        for (ti, &(radius, p, cov_pp)) in self.gates.iter().enumerate() {
            let edges = &mut self.edges;
            let params = &self.params;
            self.grid.for_each_candidate(p, radius, |di| {
                let z = detections[di];
                let y = z - p;
                let r = params.meas_sigma(z);
                let s = cov_pp + DMat2::IDENTITY * (r * r);
                let d2 = y.dot(s.inverse() * y);
                if d2 <= gamma {
                    edges.push((ti as u32, di as u32, d2));
                }
            });
        }
        solve_sparse(n, m, &self.edges, FORBIDDEN, &mut self.scratch, &mut self.assigned);
        self.det_used.clear();
        self.det_used.resize(m, false);
        for ti in 0..n {
            let assigned = self.assigned.get(ti).copied().flatten();
            let r = assigned.map(|di| self.sigma(detections[di]));
            let Some(t) = tracks.get_mut(ti) else { continue };
            match (assigned, r) {
                (Some(di), Some(r)) => {
                    t.update(detections[di], r);
                    t.hits += 1;
                    t.misses = 0;
                    t.unseen_s = 0.0;
                    t.walking = false;
                    t.confirmed |= t.hits >= self.params.confirm_hits;
                    self.det_used[di] = true;
                }
                _ if self.params.hold.holds(t.confirmed, t.hits, t.p) => t.unseen_s += dt,
                _ => t.misses += 1,
            }
        }
        let (max_misses, hold) = (self.params.max_misses, self.params.hold);
        tracks.retain(|_, t| hold.keeps(t.confirmed, t.misses, t.unseen_s, t.walking, max_misses), |_| {});
        for (di, z) in detections.iter().enumerate() {
            if self.det_used[di] || !z.is_finite() {
                continue;
            }
            let r = self.sigma(*z);
            let s2 = self.params.init_speed_sigma.powi(2);
            tracks.push(KalmanTrack {
                id: self.next_id,
                p: *z,
                v: DVec2::ZERO,
                cov_pp: DMat2::IDENTITY * (r * r),
                cov_pv: DMat2::ZERO,
                cov_vv: DMat2::IDENTITY * s2,
                hits: 1,
                misses: 0,
                confirmed: self.params.confirm_hits <= 1,
                unseen_s: 0.0,
                walking: false,
            });
            self.next_id = self.next_id.wrapping_add(1).max(1);
        }
    }
}

/// A Kalman tracker that keeps its tracks in a `Vec` (tools, tests and
/// sources that track without a `World`).
#[derive(Clone, Debug, Default)]
pub struct Tracker {
    /// The filters.
    pub bank: KalmanFilterBank,
    /// Live tracks, oldest first.
    pub tracks: Vec<KalmanTrack>,
}

impl Tracker {
    /// A tracker with no tracks.
    pub fn new(params: TrackerParams) -> Self {
        Self { bank: KalmanFilterBank::new(params), tracks: Vec::new() }
    }

    /// A tracker with no tracks whose ids start at `first_id`.
    pub fn with_first_id(params: TrackerParams, first_id: u32) -> Self {
        Self { bank: KalmanFilterBank::with_first_id(params, first_id), tracks: Vec::new() }
    }

    /// See [`KalmanFilterBank::rotate_frame`].
    pub fn rotate_frame(&mut self, yaw: f64) {
        KalmanFilterBank::rotate_frame(&mut self.tracks, yaw);
    }

    /// See [`KalmanFilterBank::step`].
    pub fn step(&mut self, dt: f64, detections: &[DVec2]) {
        self.bank.step(&mut self.tracks, dt, detections);
    }

    /// The confirmed tracks' states s = [id, p, v].
    pub fn confirmed(&self) -> impl Iterator<Item = (u32, ObjectState)> + '_ {
        self.tracks.iter().filter(|t| t.confirmed).map(|t| (t.id, t.state()))
    }

    /// The confirmed tracks' covariances, in the order of [`Self::confirmed`].
    pub fn confirmed_covariances(&self) -> impl Iterator<Item = (u32, PosVelCovariance)> + '_ {
        self.tracks.iter().filter(|t| t.confirmed).map(KalmanTrack::covariance)
    }
}

/// Makes the track entities match `reported` (sorted by id): entities of ids
/// no longer reported are despawned first (in id order), then reported ids
/// update their entity's state or spawn one. `covariances` (sorted by id)
/// gives the covariance of the ids that have one; the others get none.
/// Every source of object states does it this way, so that replays of
/// captured states see the same entities in the same order as the run they
/// came from.
pub fn sync_track_entities(
    commands: &mut bevy_ecs::system::Commands,
    entities: &mut std::collections::BTreeMap<u32, bevy_ecs::entity::Entity>,
    reported: &[(u32, ObjectState)],
    covariances: &[(u32, PosVelCovariance)],
    tracks: &mut bevy_ecs::system::Query<
        (&mut ObjectState, &mut StateCovariance),
        bevy_ecs::query::With<pedrisk_components::TrackId>,
    >,
) {
    entities.retain(|id, e| {
        let keep = reported.binary_search_by_key(id, |r| r.0).is_ok();
        if !keep {
            commands.entity(*e).despawn();
        }
        keep
    });
    for &(id, state) in reported {
        let cov = StateCovariance(covariances.binary_search_by_key(&id, |c| c.0).ok().map(|k| covariances[k].1));
        match entities.get(&id) {
            Some(&e) => {
                if let Ok((mut s, mut c)) = tracks.get_mut(e) {
                    *s = state;
                    *c = cov;
                }
            }
            None => {
                entities.insert(id, commands.spawn((pedrisk_components::TrackId(id), state, cov)).id());
            }
        }
    }
}

/// The walking-frame hold's test scene, shared by both trackers' tests: a
/// pole 1 m to the left passed at 1 m/s by a wearer who stops 0.5 s after
/// it has left the view (bearing beyond 85°), over `frames` frames at
/// 15 Hz. `frame(speed, detections, pole)` steps a tracker on the frame's
/// walking speed (as the Track stage would read it) and detections and
/// returns its confirmed tracks' nearest distance to the pole. Returns the
/// last frame the pole was seen and those distances, per frame.
#[cfg(test)]
pub(crate) fn pass_a_pole_and_stop(
    frames: usize,
    mut frame: impl FnMut(&WalkingSpeed, &[DVec2], DVec2) -> Option<f64>,
) -> (usize, Vec<Option<f64>>) {
    let mut speed = WalkingSpeed::default();
    let (mut x, mut last_seen, mut near) = (3.0, None, Vec::with_capacity(frames));
    for f in 0..frames {
        let u = if last_seen.is_some_and(|s| f > s + 7) { 0.0 } else { 1.0 };
        x -= u / 15.0;
        let pole = DVec2::new(x, 1.0);
        speed.speed_mps = Some(u);
        let seen = pole.y.atan2(pole.x).to_degrees() <= 85.0;
        near.push(frame(&speed, if seen { std::slice::from_ref(&pole) } else { &[] }, pole));
        if seen {
            last_seen = Some(f);
        }
    }
    (last_seen.unwrap_or(0), near)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;
    use rand_distr::{Distribution, Normal};

    const DT: f64 = 1.0 / 15.0;

    #[test]
    fn converges_on_a_constant_velocity_target() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let noise = Normal::new(0.0, 0.05).unwrap();
        // The filter told the noise it gets: 5 cm at every range.
        let mut tr = Tracker::new(TrackerParams { meas_sigma_per_m2: 0.0, ..TrackerParams::default() });
        let v = DVec2::new(-1.2, 0.3);
        for f in 0..60 {
            let p = DVec2::new(6.0, -1.0) + v * (f as f64 * DT);
            tr.step(DT, &[p + DVec2::new(noise.sample(&mut rng), noise.sample(&mut rng))]);
        }
        let tracks: Vec<_> = tr.confirmed().collect();
        assert_eq!(tracks.len(), 1);
        assert_eq!(tracks[0].0, 1, "one id all along");
        // Consistent with its own covariance, and far smoother than
        // differencing positions (σ_v ≈ 21·σ_p = 1.05 m/s at 15 Hz).
        let t = &tr.tracks[0];
        let sigma_v = (t.cov_vv.x_axis.x.max(t.cov_vv.y_axis.y)).sqrt();
        let err = (tracks[0].1.v - v).length();
        assert!(err < 3.0 * sigma_v * std::f64::consts::SQRT_2, "error {err} vs σ {sigma_v}");
        assert!(sigma_v < 1.05 / 3.0, "σ_v {sigma_v}");
    }

    #[test]
    fn turning_the_frame_keeps_a_static_object_still() {
        // The wearer's torso swings ±3° at 0.9 Hz; a pole 4 m ahead swings
        // across the ego frame. Turned by the measured yaw, its track stays
        // still; without, it picks up the swing as velocity.
        let pole = DVec2::new(4.0, 0.0);
        let yaw = |f: usize| 3f64.to_radians() * (std::f64::consts::TAU * 0.9 * f as f64 * DT).sin();
        let mut worst = [0.0f64; 2];
        for (k, compensate) in [false, true].into_iter().enumerate() {
            let mut tr = Tracker::new(TrackerParams::default());
            for f in 0..90 {
                if compensate && f > 0 {
                    tr.rotate_frame(yaw(f) - yaw(f - 1));
                }
                tr.step(DT, &[DVec2::from_angle(-yaw(f)).rotate(pole)]);
                if f > 30 {
                    worst[k] = worst[k].max(tr.tracks[0].v.length());
                }
            }
        }
        assert!(worst[1] < 0.05, "compensated: {} m/s", worst[1]);
        assert!(worst[0] > 4.0 * worst[1], "uncompensated {} vs compensated {}", worst[0], worst[1]);
        // Rotation keeps the covariance symmetric and positive.
        let mut tr = Tracker::new(TrackerParams::default());
        tr.step(DT, &[pole]);
        tr.rotate_frame(0.7);
        let t = &tr.tracks[0];
        assert!((t.cov_pp - t.cov_pp.transpose()).abs_diff_eq(DMat2::ZERO, 1e-12) && t.cov_pp.determinant() > 0.0);
        assert!((t.p.length() - 4.0).abs() < 1e-12);
    }

    #[test]
    fn birth_confirmation_and_deletion() {
        let mut tr = Tracker::new(TrackerParams::default());
        let z = [DVec2::new(3.0, 0.0)];
        tr.step(DT, &z);
        tr.step(DT, &z);
        assert_eq!(tr.confirmed().count(), 0, "tentative after 2 hits");
        tr.step(DT, &z);
        assert_eq!(tr.confirmed().count(), 1);
        for _ in 0..5 {
            tr.step(DT, &[]);
        }
        assert_eq!(tr.confirmed().count(), 1, "coasts through 5 misses");
        tr.step(DT, &[]);
        assert_eq!(tr.tracks.len(), 0, "deleted at the 6th");
        // A tentative track dies at its first miss; ids are not reused.
        tr.step(DT, &z);
        tr.step(DT, &[]);
        assert!(tr.tracks.is_empty());
        tr.step(DT, &z);
        assert_eq!(tr.tracks[0].id, 3);
    }

    /// An object the wearer walks past, seen only while within the cameras'
    /// ±85°: with the hold, its track coasts on beside and behind the
    /// wearer for `unseen_s` after it leaves the view, then ends; one that
    /// stops being seen while in view still ends after `max_misses`.
    #[test]
    fn tracks_are_held_outside_the_view_and_only_there() {
        let hold = UnseenHold::KALMAN;
        let passing = |hold: UnseenHold| {
            let mut tr = Tracker::new(TrackerParams { hold, ..TrackerParams::default() });
            let (mut last_seen, mut ended) = (None, None);
            for f in 0..150 {
                let p = DVec2::new(3.0 - 1.0 * f as f64 * DT, 1.0);
                let seen = p.y.atan2(p.x).to_degrees() <= 85.0;
                tr.step(DT, if seen { std::slice::from_ref(&p) } else { &[] });
                if seen {
                    last_seen = Some(f);
                }
                let followed = tr.confirmed().any(|(_, s)| s.p.distance(p) < 0.2);
                if !followed && ended.is_none() && f > 10 {
                    ended = Some(f);
                }
            }
            (last_seen.unwrap(), ended.unwrap())
        };
        let (seen, ended) = passing(UnseenHold::OFF);
        assert_eq!(ended - seen, 6, "off: ends after 5 misses");

        let (seen, ended) = passing(hold);
        assert_eq!(ended - seen, 31, "held 2 s (30 frames) beside and behind the wearer");
        // Not seen while in view (4 m ahead): the hold does not apply.
        let mut tr = Tracker::new(TrackerParams { hold, ..TrackerParams::default() });
        for _ in 0..3 {
            tr.step(DT, &[DVec2::new(4.0, 0.5)]);
        }
        for _ in 0..6 {
            tr.step(DT, &[]);
        }
        assert!(tr.tracks.is_empty());
        // Nearer than near_m counts as out of view, in any direction.
        assert!(hold.holds(true, 6, DVec2::new(0.5, 0.0)) && !hold.holds(true, 6, DVec2::new(1.0, 0.0)));
        assert!(!hold.holds(false, 6, DVec2::new(-1.0, 0.0)), "tentative tracks are not held");
        assert!(!hold.holds(true, 5, DVec2::new(-1.0, 0.0)), "the default holds from the sixth hit");
        assert!(!UnseenHold::OFF.holds(true, 6, DVec2::new(-1.0, 0.0)));
        let seasoned = UnseenHold { min_hits: 8, ..hold };
        assert!(!seasoned.holds(true, 7, DVec2::new(-1.0, 0.0)) && seasoned.holds(true, 8, DVec2::new(-1.0, 0.0)));
    }

    /// [`pass_a_pole_and_stop`] through the Kalman tracker: held in the
    /// walking frame, the track stops with the wearer and stays on the pole
    /// until `static_s` is up; held on its own velocity it goes on
    /// backwards and leaves the pole.
    #[test]
    fn static_tracks_are_held_in_the_walking_frame() {
        let walk = |static_s: f64| {
            let hold = UnseenHold { static_s, ..UnseenHold::KALMAN };
            let mut tr = Tracker::new(TrackerParams { hold, ..TrackerParams::default() });
            let (seen, near) = pass_a_pole_and_stop(200, |speed, z, pole| {
                tr.bank.hold_in_walking_frame(&mut tr.tracks, speed);
                tr.step(DT, z);
                tr.confirmed().map(|(_, s)| s.p.distance(pole)).reduce(f64::min)
            });
            let lost = (11..near.len()).find(|&f| near[f].is_none_or(|d| d >= 0.1));
            (lost.map(|l| l - seen), tr.tracks.iter().any(|t| t.walking))
        };
        let (lost, _) = walk(0.0);
        assert!(lost.unwrap() < 20, "on its own velocity it leaves the pole once the wearer stops: {lost:?}");
        let (lost, walking) = walk(5.0);
        assert_eq!(lost, Some(75), "held 5 s (75 frames) on the pole");
        assert!(!walking, "ended");
        let (lost, walking) = walk(20.0);
        assert_eq!(lost, None, "still on the pole at the end");
        assert!(walking);
        // Only static tracks: one moving across the walking direction is not.
        let hold = UnseenHold { static_s: 5.0, ..UnseenHold::KALMAN };
        let mut speed = WalkingSpeed::default();
        speed.speed_mps = Some(1.0);
        let small = DMat2::IDENTITY * 0.01;
        assert!(hold.in_walking_frame(0.1, false, DVec2::new(-1.0, 0.1), small, &speed));
        assert!(!hold.in_walking_frame(0.1, false, DVec2::new(-1.0, 1.2), small, &speed));
        assert!(!hold.in_walking_frame(0.0, false, DVec2::new(-1.0, 0.1), small, &speed), "not held");
        assert!(!UnseenHold::KALMAN.in_walking_frame(0.1, false, DVec2::new(-1.0, 0.1), small, &speed), "off");
        speed.speed_mps = None;
        assert!(!hold.in_walking_frame(0.1, true, DVec2::new(-1.0, 0.1), small, &speed), "no walking speed");
    }

    #[test]
    fn far_detections_are_gated_out_and_bad_input_is_ignored() {
        let mut tr = Tracker::new(TrackerParams::default());
        for _ in 0..3 {
            tr.step(DT, &[DVec2::new(3.0, 0.0)]);
        }
        tr.step(DT, &[DVec2::new(3.0, 2.0), DVec2::new(f64::NAN, 0.0)]);
        // The jump of 2 m is outside the gate: the track misses, a new one starts.
        assert_eq!(tr.tracks.len(), 2);
        assert_eq!(tr.tracks[0].misses, 1);
        tr.step(f64::NAN, &[]);
        assert!(tr.tracks.iter().all(|t| t.p.is_finite()));
    }

    #[test]
    fn two_crossing_walkers_keep_their_ids() {
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let noise = Normal::new(0.0, 0.05).unwrap();
        let mut tr = Tracker::new(TrackerParams::default());
        let mut ids_at_start = (0, 0);
        for f in 0..90 {
            let t = f as f64 * DT;
            let a = DVec2::new(4.0, -3.0 + 1.0 * t);
            let b = DVec2::new(4.0 + 0.0 * t, 3.0 - 1.0 * t);
            let n = |rng: &mut ChaCha8Rng| DVec2::new(noise.sample(rng), noise.sample(rng));
            tr.step(DT, &[a + n(&mut rng), b + n(&mut rng)]);
            let find =
                |p: DVec2| tr.confirmed().min_by(|x, y| x.1.p.distance(p).total_cmp(&y.1.p.distance(p))).map(|x| x.0);
            if f == 10 {
                ids_at_start = (find(a).unwrap(), find(b).unwrap());
            }
            if f == 89 {
                assert_eq!((find(a).unwrap(), find(b).unwrap()), ids_at_start, "ids swapped");
            }
        }
    }
}
