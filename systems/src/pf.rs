//! Track stabilisation (BRIEF §6): a particle filter per track with
//! joint probabilistic data association of each frame's detections, the
//! sample-based JPDAF of Schulz et al. (2003).
//!
//! Each track holds `particles` samples of [p, v] with weights. Per frame:
//! 1. predict every particle with constant velocity and a random
//!    acceleration of spectral density q (the same motion model as the
//!    Kalman tracker, sampled exactly: Var Δv = qΔt, Var Δp = qΔt³/3);
//! 2. gate detections on the particles' mean and covariance plus R;
//! 3. L_ij = Σ_n w_n·N(z_j; p_n, R_j), and JPDA marginals β (`jpda.rs`);
//! 4. reweight w_n ∝ w_n·(β_i0 + Σ_j β_ij·N(z_j; p_n, R_j)/L_ij), which is
//!    the mixture posterior over "missed" and "detection j"; resample
//!    (systematic) when N_eff = 1/Σw² drops below N/2;
//! 5. a track with 1 − β_i0 ≥ 0.5 was hit. Confirmed after `confirm_hits`
//!    hits, deleted after `max_misses` consecutive misses (a tentative one
//!    at its first). A detection that no track explains (Σ_i β_ij < 0.2)
//!    starts a track. Two confirmed tracks that have become one (means
//!    within `merge_m` and velocities within `merge_mps`) keep the older id.
//!
//! Deterministic for a seed: one ChaCha8 stream, tracks visited in order.

use glam::{DMat2, DVec2};
use pedrisk_components::{ObjectState, PosVelCovariance};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::jpda::{JpdaParams, JpdaScratch, marginals};
use crate::neighbours::{NeighbourGrid, gate_radius};
use crate::track::UnseenHold;
use crate::track_store::TrackStore;
use crate::walking_speed::WalkingSpeed;

/// The particle filter's motion and measurement models, track logic and JPDA.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ParticleParams {
    /// Particles per track.
    pub particles: usize,
    /// q: spectral density of the random acceleration, m²/s³.
    pub process_accel: f64,
    /// σ0 of a detection's position, m.
    pub meas_sigma0_m: f64,
    /// k of σ(r) = σ0 + k·r², 1/m.
    pub meas_sigma_per_m2: f64,
    /// σ of a new track's velocity, m/s.
    pub init_speed_sigma: f64,
    /// A new track's velocity is drawn around its detection's velocity where
    /// the detection has one (the Stabilise stage's detections are tracks),
    /// instead of around zero.
    pub inherit_velocity: bool,
    /// Hits that confirm a track.
    pub confirm_hits: u32,
    /// Misses after which a track ends.
    pub max_misses: u32,
    /// Confirmed tracks outside the cameras' view.
    #[serde(deserialize_with = "particle_hold")]
    pub hold: UnseenHold,
    /// Confirmed tracks closer than this (and `merge_mps` in velocity) are one, m.
    pub merge_m: f64,
    /// Velocity difference under which close tracks merge, m/s.
    pub merge_mps: f64,
    /// The data association.
    pub jpda: JpdaParams,
    /// Seed of the filter's random draws.
    pub seed: u64,
}

impl Default for ParticleParams {
    fn default() -> Self {
        Self {
            particles: 500,
            process_accel: 0.3,
            meas_sigma0_m: 0.05,
            meas_sigma_per_m2: 0.01,
            init_speed_sigma: 1.5,
            inherit_velocity: false,
            confirm_hits: 3,
            max_misses: 5,
            hold: UnseenHold::PARTICLE,
            merge_m: 0.3,
            merge_mps: 0.5,
            jpda: JpdaParams::default(),
            seed: 0,
        }
    }
}

/// `[perception.particle.hold]` over the particle filter's default.
fn particle_hold<'de, D: serde::Deserializer<'de>>(d: D) -> Result<UnseenHold, D::Error> {
    UnseenHold::over(d, UnseenHold::PARTICLE)
}

impl ParticleParams {
    /// σ(r) = σ0 + k·r² of a detection at `z`, m.
    pub fn meas_sigma(&self, z: DVec2) -> f64 {
        self.meas_sigma0_m + self.meas_sigma_per_m2 * z.length_squared()
    }
}

/// One track's particles, as arrays (the inner loops run over them).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ParticleSet {
    /// Positions x, m.
    pub px: Vec<f64>,
    /// Positions y, m.
    pub py: Vec<f64>,
    /// Velocities x, m/s.
    pub vx: Vec<f64>,
    /// Velocities y, m/s.
    pub vy: Vec<f64>,
    /// Normalised weights.
    pub w: Vec<f64>,
}

impl ParticleSet {
    /// Weighted mean of position and velocity.
    pub fn mean(&self) -> (DVec2, DVec2) {
        let (mut p, mut v) = (DVec2::ZERO, DVec2::ZERO);
        for n in 0..self.w.len() {
            p += DVec2::new(self.px[n], self.py[n]) * self.w[n];
            v += DVec2::new(self.vx[n], self.vy[n]) * self.w[n];
        }
        (p, v)
    }

    /// Weighted covariance of [p, v] about `mean` (from [`Self::mean`]).
    pub fn covariance(&self, mean: (DVec2, DVec2)) -> PosVelCovariance {
        let (mut pp, mut pv, mut vv) = (DMat2::ZERO, DMat2::ZERO, DMat2::ZERO);
        let outer = |a: DVec2, b: DVec2| DMat2::from_cols(a * b.x, a * b.y);
        for n in 0..self.w.len() {
            let dp = DVec2::new(self.px[n], self.py[n]) - mean.0;
            let dv = DVec2::new(self.vx[n], self.vy[n]) - mean.1;
            pp += outer(dp, dp) * self.w[n];
            pv += outer(dp, dv) * self.w[n];
            vv += outer(dv, dv) * self.w[n];
        }
        PosVelCovariance { pp, pv, vv }
    }

    /// Weighted covariance of position: (xx, xy, yy).
    fn position_cov(&self, mean: DVec2) -> (f64, f64, f64) {
        let (mut xx, mut xy, mut yy) = (0.0, 0.0, 0.0);
        for n in 0..self.w.len() {
            let (dx, dy) = (self.px[n] - mean.x, self.py[n] - mean.y);
            xx += self.w[n] * dx * dx;
            xy += self.w[n] * dx * dy;
            yy += self.w[n] * dy * dy;
        }
        (xx, xy, yy)
    }
}

/// One track of the particle filter.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ParticleTrack {
    /// Track id.
    pub id: u32,
    /// Its particles.
    pub set: ParticleSet,
    /// Frames with an associated detection.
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

/// The particle filter's state without its tracks: parameters, next id,
/// the random stream and the per-frame buffers. The tracks are wherever a
/// [`TrackStore`] keeps them (entities in the schedule, a `Vec` in
/// [`ParticleTracker`]).
#[derive(Clone, Debug)]
pub struct ParticleFilterBank {
    /// Its parameters.
    pub params: ParticleParams,
    next_id: u32,
    rng: ChaCha8Rng,
    lik: Vec<f64>,
    beta: Vec<f64>,
    jpda: JpdaScratch,
    grid: NeighbourGrid,
    /// Per track: predicted mean position and the gate's inverse covariance parts.
    gate: Vec<(DVec2, f64, f64, f64)>,
    resample: ParticleSet,
    cdf: Vec<f64>,
    valid: Vec<DVec2>,
    /// The velocity of each of `valid` (not finite: none), for births.
    valid_v: Vec<DVec2>,
    // Per-frame buffers, reused: births, the association of one track, the
    // merge's means and flags, and the particle sets of deleted tracks
    // (kept for the next births, at most `SPARE_SETS`).
    births: Vec<(DVec2, DVec2)>,
    assoc: Vec<(usize, f64, f64)>,
    means: Vec<(DVec2, DVec2)>,
    confirmed: Vec<bool>,
    gone: Vec<bool>,
    spare: Vec<ParticleSet>,
    /// Whether `associate` ran since `predict` (β is this frame's).
    associated: bool,
    /// This frame's time step (`predict`'s), s.
    dt: f64,
}

/// Particle sets of deleted tracks kept for reuse.
const SPARE_SETS: usize = 64;

impl Default for ParticleFilterBank {
    fn default() -> Self {
        Self::new(ParticleParams::default())
    }
}

/// Density of N(d; 0, σ²I) in 2D. Beyond 6.3σ (below e⁻²⁰ ≈ 2·10⁻⁹ of
/// the peak) it is taken as 0, which skips most `exp` calls.
#[inline]
fn gauss2(dx: f64, dy: f64, inv_var: f64) -> f64 {
    let e = (dx * dx + dy * dy) * 0.5 * inv_var;
    if e > 20.0 { 0.0 } else { inv_var * std::f64::consts::FRAC_1_PI * 0.5 * (-e).exp() }
}

impl ParticleFilterBank {
    /// A bank with no tracks yet.
    pub fn new(params: ParticleParams) -> Self {
        Self {
            params,
            next_id: 1,
            rng: ChaCha8Rng::seed_from_u64(params.seed),
            lik: Vec::new(),
            beta: Vec::new(),
            jpda: JpdaScratch::default(),
            grid: NeighbourGrid::default(),
            gate: Vec::new(),
            resample: ParticleSet::default(),
            cdf: Vec::new(),
            valid: Vec::new(),
            valid_v: Vec::new(),
            births: Vec::new(),
            assoc: Vec::new(),
            means: Vec::new(),
            confirmed: Vec::new(),
            gone: Vec::new(),
            spare: Vec::new(),
            associated: false,
            dt: 0.0,
        }
    }

    /// Ends the tracks `keep` rejects, in order, keeping their particle
    /// sets for reuse.
    fn delete_tracks(
        spare: &mut Vec<ParticleSet>,
        tracks: &mut impl TrackStore<ParticleTrack>,
        keep: impl FnMut(usize, &ParticleTrack) -> bool,
    ) {
        tracks.retain(keep, |gone| {
            if spare.len() < SPARE_SETS {
                spare.push(std::mem::take(&mut gone.set));
            }
        });
    }

    fn sigma(&self, z: DVec2) -> f64 {
        self.params.meas_sigma(z)
    }

    /// Re-expresses every track after the ego frame turned by `yaw` (rad,
    /// counter-clockwise): particles rotate by −yaw.
    pub fn rotate_frame(tracks: &mut impl TrackStore<ParticleTrack>, yaw: f64) {
        if !yaw.is_finite() || yaw == 0.0 {
            return;
        }
        let (s, c) = (-yaw).sin_cos();
        for i in 0..tracks.len() {
            let Some(t) = tracks.get_mut(i) else { continue };
            let set = &mut t.set;
            for n in 0..set.w.len() {
                let (x, y) = (set.px[n], set.py[n]);
                set.px[n] = c * x - s * y;
                set.py[n] = s * x + c * y;
                let (x, y) = (set.vx[n], set.vy[n]);
                set.vx[n] = c * x - s * y;
                set.vy[n] = s * x + c * y;
            }
        }
    }

    /// Before a frame's prediction: the held tracks that go on in the
    /// walking frame ([`UnseenHold::in_walking_frame`], classed by their
    /// particles' mean velocity and its covariance) have every particle's
    /// velocity set to the wearer's (−u, 0) from `speed`.
    pub fn hold_in_walking_frame(&self, tracks: &mut impl TrackStore<ParticleTrack>, speed: &WalkingSpeed) {
        let hold = self.params.hold;
        let Some(u) = speed.speed_mps.filter(|_| hold.static_s > 0.0) else { return };
        for i in 0..tracks.len() {
            let Some(t) = tracks.get_mut(i) else { continue };
            if t.unseen_s <= 0.0 {
                continue;
            }
            let mean = t.set.mean();
            if hold.in_walking_frame(t.unseen_s, t.walking, mean.1, t.set.covariance(mean).vv, speed) {
                t.walking = true;
                t.set.vx.fill(-u);
                t.set.vy.fill(0.0);
            }
        }
    }

    /// One frame: predict by `dt`, associate `detections` by JPDA, update
    /// and manage `tracks` (the three phases below, which the schedule
    /// runs as systems of their own). Non-finite detections are ignored; a
    /// non-finite or negative `dt` only ages the tracks.
    pub fn step(&mut self, tracks: &mut impl TrackStore<ParticleTrack>, dt: f64, detections: &[DVec2]) {
        self.predict(tracks, dt, detections);
        self.associate(tracks);
        self.update(tracks);
    }

    /// The first phase of a frame: every particle moved on by `dt`, and
    /// this frame's finite `detections` kept for the others.
    pub fn predict(&mut self, tracks: &mut impl TrackStore<ParticleTrack>, dt: f64, detections: &[DVec2]) {
        self.predict_with_velocities(tracks, dt, detections, &[]);
    }

    /// [`Self::predict`] with each detection's velocity (`velocities[j]`
    /// for `detections[j]`; missing or non-finite: none), which a track born
    /// from it starts around when `inherit_velocity` is set.
    pub fn predict_with_velocities(
        &mut self,
        tracks: &mut impl TrackStore<ParticleTrack>,
        dt: f64,
        detections: &[DVec2],
        velocities: &[DVec2],
    ) {
        let dt = if dt.is_finite() && dt >= 0.0 { dt.min(5.0) } else { 0.0 };
        self.valid.clear();
        self.valid_v.clear();
        for (j, z) in detections.iter().enumerate().filter(|(_, z)| z.is_finite()) {
            self.valid.push(*z);
            self.valid_v.push(velocities.get(j).copied().unwrap_or(DVec2::NAN));
        }
        self.associated = false;
        self.dt = dt;
        self.move_particles(tracks, dt);
    }

    /// The last phase: each track reweighted by its marginals (a hit or a
    /// miss), births from what no track explains, deletions and merges.
    pub fn update(&mut self, tracks: &mut impl TrackStore<ParticleTrack>) {
        let valid = std::mem::take(&mut self.valid);
        let (t, m) = (tracks.len(), valid.len());
        if !std::mem::take(&mut self.associated) || self.beta.len() != t * (m + 1) {
            // `associate` did not run on these tracks: nothing is known.
            self.valid = valid;
            return;
        }
        for i in 0..t {
            self.reweight(tracks, i, &valid);
            let hit = 1.0 - self.beta[i * (m + 1)] >= 0.5;
            let Some(tr) = tracks.get_mut(i) else { continue };
            if hit {
                tr.hits += 1;
                tr.misses = 0;
                tr.unseen_s = 0.0;
                tr.walking = false;
                tr.confirmed |= tr.hits >= self.params.confirm_hits;
            } else if self.params.hold.holds(tr.confirmed, tr.hits, tr.set.mean().0) {
                tr.unseen_s += self.dt;
            } else {
                tr.misses += 1;
            }
        }
        // Births from what no track explains (before tracks are deleted, so
        // that β's indices still hold).
        let mut births = std::mem::take(&mut self.births);
        births.clear();
        births.extend(
            (0..m)
                .filter(|&j| (0..t).map(|i| self.beta[i * (m + 1) + 1 + j]).sum::<f64>() < 0.2)
                .map(|j| (valid[j], self.valid_v[j])),
        );
        let (max_misses, hold) = (self.params.max_misses, self.params.hold);
        Self::delete_tracks(&mut self.spare, tracks, |_, t| {
            hold.keeps(t.confirmed, t.misses, t.unseen_s, t.walking, max_misses)
        });
        self.merge(tracks);
        for &(z, v) in &births {
            self.spawn(tracks, z, v);
        }
        self.births = births;
        self.valid = valid;
    }

    /// The middle phase, JPDA: the association of this frame's detections
    /// with the predicted tracks: gates from the particle clouds, the
    /// likelihoods L_ij, and the marginals β per cluster of tracks that
    /// share gated detections (`jpda::marginals` gathers each cluster).
    pub fn associate(&mut self, tracks: &impl TrackStore<ParticleTrack>) {
        let valid = std::mem::take(&mut self.valid);
        self.associate_with(tracks, &valid);
        self.valid = valid;
        self.associated = true;
    }

    fn associate_with(&mut self, tracks: &impl TrackStore<ParticleTrack>, valid: &[DVec2]) {
        let (t, m) = (tracks.len(), valid.len());
        // Gates from the predicted particle clouds.
        self.gate.clear();
        self.gate.extend((0..t).map(|i| match tracks.get(i) {
            Some(tr) => {
                let (mean, _) = tr.set.mean();
                let (xx, xy, yy) = tr.set.position_cov(mean);
                (mean, xx, xy, yy)
            }
            // Not readable (cannot happen for a live track): gates nothing.
            None => (DVec2::NAN, f64::NAN, f64::NAN, f64::NAN),
        }));
        self.lik.clear();
        self.lik.resize(t * m, 0.0);
        // Candidates through a grid over the detections: a detection is in
        // the χ² gate only within √(γ (λmax(P) + σmax²)) of the cloud's mean.
        let sigma_max = valid.iter().map(|z| self.sigma(*z)).fold(0.0, f64::max);
        let gamma = self.params.jpda.gate_chi2;
        let radius = |&(_, xx, xy, yy): &(DVec2, f64, f64, f64)| gate_radius(gamma, xx, xy, yy, sigma_max);
        let cell = self.gate.iter().map(radius).fold(0.0, f64::max);
        self.grid.build(valid.iter().copied(), cell);
        for i in 0..t {
            let Some(tr) = tracks.get(i) else { continue };
            let (mean, xx, xy, yy) = self.gate[i];
            let lik = &mut self.lik;
            let params = &self.params;
            self.grid.for_each_candidate(mean, radius(&self.gate[i]), |j| {
                let z = valid[j];
                let r = params.meas_sigma(z);
                let (a, b, d) = (xx + r * r, xy, yy + r * r);
                let det = a * d - b * b;
                let y = z - mean;
                let d2 = (d * y.x * y.x - 2.0 * b * y.x * y.y + a * y.y * y.y) / det;
                if !(det > 0.0 && d2 <= gamma) {
                    return;
                }
                let inv = 1.0 / (r * r);
                let s = &tr.set;
                let mut l = 0.0;
                for n in 0..s.w.len() {
                    l += s.w[n] * gauss2(z.x - s.px[n], z.y - s.py[n], inv);
                }
                lik[i * m + j] = l;
            });
        }
        marginals(&self.lik, t, m, &self.params.jpda, &mut self.jpda, &mut self.beta);
    }

    fn move_particles(&mut self, tracks: &mut impl TrackStore<ParticleTrack>, dt: f64) {
        let q = self.params.process_accel;
        let (sv, sp) = ((q * dt).sqrt(), (q * dt.powi(3) / 12.0).sqrt());
        for i in 0..tracks.len() {
            let Some(tr) = tracks.get_mut(i) else { continue };
            let s = &mut tr.set;
            for n in 0..s.w.len() {
                let (a, b, c, d): (f64, f64, f64, f64) = (
                    StandardNormal.sample(&mut self.rng),
                    StandardNormal.sample(&mut self.rng),
                    StandardNormal.sample(&mut self.rng),
                    StandardNormal.sample(&mut self.rng),
                );
                let (dvx, dvy) = (sv * a, sv * b);
                s.px[n] += (s.vx[n] + dvx * 0.5) * dt + sp * c;
                s.py[n] += (s.vy[n] + dvy * 0.5) * dt + sp * d;
                s.vx[n] += dvx;
                s.vy[n] += dvy;
            }
        }
    }

    fn reweight(&mut self, tracks: &mut impl TrackStore<ParticleTrack>, i: usize, z: &[DVec2]) {
        let m = z.len();
        let beta = &self.beta[i * (m + 1)..(i + 1) * (m + 1)];
        let Some(tr) = tracks.get_mut(i) else { return };
        let s = &mut tr.set;
        let assoc = &mut self.assoc;
        assoc.clear();
        assoc.extend((0..m).filter(|&j| beta[1 + j] > 1e-12 && self.lik[i * m + j] > 0.0).map(|j| {
            let r = self.params.meas_sigma(z[j]);
            (j, beta[1 + j] / self.lik[i * m + j], 1.0 / (r * r))
        }));
        if assoc.is_empty() {
            return; // missed for sure: the prior stands
        }
        let mut total = 0.0;
        for n in 0..s.w.len() {
            let mut f = beta[0];
            for &(j, k, inv) in assoc.iter() {
                f += k * gauss2(z[j].x - s.px[n], z[j].y - s.py[n], inv);
            }
            s.w[n] *= f;
            total += s.w[n];
        }
        if !(total > 0.0 && total.is_finite()) {
            let u = 1.0 / s.w.len() as f64;
            s.w.iter_mut().for_each(|w| *w = u);
            return;
        }
        s.w.iter_mut().for_each(|w| *w /= total);
        let n_eff = 1.0 / s.w.iter().map(|w| w * w).sum::<f64>();
        if n_eff < s.w.len() as f64 / 2.0 {
            systematic_resample(s, &mut self.resample, &mut self.cdf, &mut self.rng);
        }
    }

    fn merge(&mut self, tracks: &mut impl TrackStore<ParticleTrack>) {
        let (dm, dv) = (self.params.merge_m, self.params.merge_mps);
        let (means, confirmed, gone) = (&mut self.means, &mut self.confirmed, &mut self.gone);
        means.clear();
        confirmed.clear();
        for i in 0..tracks.len() {
            let t = tracks.get(i);
            means.push(t.map_or((DVec2::NAN, DVec2::NAN), |t| t.set.mean()));
            confirmed.push(t.is_some_and(|t| t.confirmed));
        }
        gone.clear();
        gone.resize(means.len(), false);
        for a in 0..means.len() {
            for b in a + 1..means.len() {
                if gone[a] || gone[b] || !(confirmed[a] && confirmed[b]) {
                    continue;
                }
                if means[a].0.distance(means[b].0) < dm && means[a].1.distance(means[b].1) < dv {
                    // Tracks are in creation order: b is the younger.
                    gone[b] = true;
                }
            }
        }
        let gone = &self.gone;
        Self::delete_tracks(&mut self.spare, tracks, |k, _| !gone[k]);
    }

    /// A new track at `z`, its velocities around `v` where it is finite and
    /// `inherit_velocity` is set, around zero otherwise.
    fn spawn(&mut self, tracks: &mut impl TrackStore<ParticleTrack>, z: DVec2, v: DVec2) {
        let n = self.params.particles.max(1);
        let r = self.sigma(z);
        let sv = self.params.init_speed_sigma;
        let v0 = if self.params.inherit_velocity && v.is_finite() { v } else { DVec2::ZERO };
        let mut set = self.spare.pop().unwrap_or_default();
        for v in [&mut set.px, &mut set.py, &mut set.vx, &mut set.vy] {
            v.clear();
            v.reserve(n);
        }
        set.w.clear();
        set.w.resize(n, 1.0 / n as f64);
        for _ in 0..n {
            let (a, b, c, d): (f64, f64, f64, f64) = (
                StandardNormal.sample(&mut self.rng),
                StandardNormal.sample(&mut self.rng),
                StandardNormal.sample(&mut self.rng),
                StandardNormal.sample(&mut self.rng),
            );
            set.px.push(z.x + r * a);
            set.py.push(z.y + r * b);
            set.vx.push(v0.x + sv * c);
            set.vy.push(v0.y + sv * d);
        }
        tracks.push(ParticleTrack {
            id: self.next_id,
            set,
            hits: 1,
            misses: 0,
            confirmed: self.params.confirm_hits <= 1,
            unseen_s: 0.0,
            walking: false,
        });
        self.next_id = self.next_id.wrapping_add(1).max(1);
    }

    /// JPDA clusters so far whose m-best search was cut short by the
    /// frame's work budget (`jpda.max_frame_work`): the degraded mode.
    pub fn degraded_clusters(&self) -> u64 {
        self.jpda.degraded_clusters
    }
}

impl ParticleTrack {
    /// Its state s = [p, v] (the particles' mean).
    pub fn state(&self) -> ObjectState {
        let (p, v) = self.set.mean();
        ObjectState { p, v }
    }

    /// (id, the particles' covariance).
    pub fn covariance(&self) -> (u32, PosVelCovariance) {
        (self.id, self.set.covariance(self.set.mean()))
    }
}

/// A particle filter that keeps its tracks in a `Vec` (tools, tests and
/// sources that track without a `World`).
#[derive(Clone, Debug, Default)]
pub struct ParticleTracker {
    /// The filter's state.
    pub bank: ParticleFilterBank,
    /// Live tracks, oldest first.
    pub tracks: Vec<ParticleTrack>,
}

impl ParticleTracker {
    /// A tracker with no tracks.
    pub fn new(params: ParticleParams) -> Self {
        Self { bank: ParticleFilterBank::new(params), tracks: Vec::new() }
    }

    /// See [`ParticleFilterBank::rotate_frame`].
    pub fn rotate_frame(&mut self, yaw: f64) {
        ParticleFilterBank::rotate_frame(&mut self.tracks, yaw);
    }

    /// See [`ParticleFilterBank::step`].
    pub fn step(&mut self, dt: f64, detections: &[DVec2]) {
        self.bank.step(&mut self.tracks, dt, detections);
    }

    /// See [`ParticleFilterBank::degraded_clusters`].
    pub fn degraded_clusters(&self) -> u64 {
        self.bank.degraded_clusters()
    }

    /// The confirmed tracks' particle covariances, in the order of [`Self::confirmed`].
    pub fn confirmed_covariances(&self) -> impl Iterator<Item = (u32, PosVelCovariance)> + '_ {
        self.tracks.iter().filter(|t| t.confirmed).map(ParticleTrack::covariance)
    }

    /// The confirmed tracks' states s = [id, p, v] (particle means).
    pub fn confirmed(&self) -> impl Iterator<Item = (u32, ObjectState)> + '_ {
        self.tracks.iter().filter(|t| t.confirmed).map(|t| (t.id, t.state()))
    }
}

/// Systematic resampling: one uniform draw, N evenly spaced pointers.
fn systematic_resample(s: &mut ParticleSet, tmp: &mut ParticleSet, cdf: &mut Vec<f64>, rng: &mut ChaCha8Rng) {
    use rand::Rng;
    let n = s.w.len();
    cdf.clear();
    let mut acc = 0.0;
    for w in &s.w {
        acc += w;
        cdf.push(acc);
    }
    let u0: f64 = rng.random::<f64>() / n as f64;
    for v in [&mut tmp.px, &mut tmp.py, &mut tmp.vx, &mut tmp.vy] {
        v.clear();
    }
    let mut k = 0;
    for i in 0..n {
        let u = u0 + i as f64 / n as f64;
        while k + 1 < n && cdf[k] < u * acc {
            k += 1;
        }
        tmp.px.push(s.px[k]);
        tmp.py.push(s.py[k]);
        tmp.vx.push(s.vx[k]);
        tmp.vy.push(s.vy[k]);
    }
    std::mem::swap(&mut s.px, &mut tmp.px);
    std::mem::swap(&mut s.py, &mut tmp.py);
    std::mem::swap(&mut s.vx, &mut tmp.vx);
    std::mem::swap(&mut s.vy, &mut tmp.vy);
    s.w.iter_mut().for_each(|w| *w = 1.0 / n as f64);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::track::{Tracker, TrackerParams};
    use rand_distr::Normal;

    const DT: f64 = 1.0 / 15.0;

    #[test]
    fn one_target_without_clutter_matches_a_kalman_filter() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let noise = Normal::new(0.0, 0.1).unwrap();
        // Both filters told the noise they get: 10 cm at every range.
        let (mut kf, mut pf) = (
            Tracker::new(TrackerParams { meas_sigma0_m: 0.1, meas_sigma_per_m2: 0.0, ..TrackerParams::default() }),
            ParticleTracker::new(ParticleParams {
                particles: 2000,
                meas_sigma0_m: 0.1,
                meas_sigma_per_m2: 0.0,
                ..ParticleParams::default()
            }),
        );
        let v = DVec2::new(-1.0, 0.4);
        let (mut dp, mut dv) = (0.0f64, 0.0f64);
        for f in 0..90 {
            let p = DVec2::new(5.0, -1.5) + v * (f as f64 * DT);
            let z = [p + DVec2::new(noise.sample(&mut rng), noise.sample(&mut rng))];
            kf.step(DT, &z);
            pf.step(DT, &z);
            if f >= 30 {
                let (a, b) = (kf.confirmed().next().unwrap().1, pf.confirmed().next().unwrap().1);
                dp = dp.max(a.p.distance(b.p));
                dv = dv.max(a.v.distance(b.v));
            }
        }
        assert_eq!(pf.confirmed().count(), 1);
        assert_eq!(pf.confirmed().next().unwrap().0, 1, "one id all along");
        assert!(dp < 0.05, "positions within 5 cm of the Kalman filter's: {dp}");
        assert!(dv < 0.15, "velocities within 0.15 m/s: {dv}");
    }

    /// Two walkers crossing at a shallow angle, noisy detections; whether
    /// the track that followed walker A at the start follows it at the end.
    fn swapped(seed: u64, particles: bool) -> bool {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        let noise = Normal::new(0.0, 0.12).unwrap();
        let mut kf = Tracker::new(TrackerParams::default());
        let mut pf = ParticleTracker::new(ParticleParams { seed, ..ParticleParams::default() });
        let (a0, va) = (DVec2::new(2.0, -0.6), DVec2::new(1.0, 0.2));
        let (b0, vb) = (DVec2::new(2.0, 0.6), DVec2::new(1.0, -0.2));
        let mut first = None;
        let mut last = None;
        for f in 0..90 {
            let t = f as f64 * DT;
            let mut z = vec![
                a0 + va * t + DVec2::new(noise.sample(&mut rng), noise.sample(&mut rng)),
                b0 + vb * t + DVec2::new(noise.sample(&mut rng), noise.sample(&mut rng)),
            ];
            if f % 2 == 1 {
                z.swap(0, 1); // detection order carries no identity
            }
            let states: Vec<(u32, ObjectState)> = if particles {
                pf.step(DT, &z);
                pf.confirmed().collect()
            } else {
                kf.step(DT, &z);
                kf.confirmed().collect()
            };
            let a = a0 + va * t;
            let nearest = states.iter().min_by(|x, y| x.1.p.distance(a).total_cmp(&y.1.p.distance(a))).map(|s| s.0);
            if f == 20 {
                first = nearest;
            }
            last = nearest;
        }
        first != last
    }

    #[test]
    fn a_track_born_from_a_moving_detection_starts_around_its_velocity() {
        let v = DVec2::new(-1.2, 0.5);
        // The non-finite detection is dropped with its velocity, so the
        // second velocity goes with the second detection.
        let (z, vs) = ([DVec2::NAN, DVec2::new(3.0, 1.0)], [DVec2::new(9.0, 9.0), v]);
        for (inherit, velocities, expected) in
            [(false, &vs[..], DVec2::ZERO), (true, &vs[..], v), (true, &[DVec2::ZERO, DVec2::NAN][..], DVec2::ZERO)]
        {
            let mut bank =
                ParticleFilterBank::new(ParticleParams { inherit_velocity: inherit, ..ParticleParams::default() });
            let mut tracks: Vec<ParticleTrack> = Vec::new();
            bank.predict_with_velocities(&mut tracks, DT, &z, velocities);
            bank.associate(&tracks);
            bank.update(&mut tracks);
            assert_eq!(tracks.len(), 1);
            let (p, mean_v) = tracks[0].set.mean();
            assert!(p.distance(z[1]) < 0.05, "{p}");
            // The mean of n draws of σ: within 4σ/√n of where they start.
            let bound = 4.0 * bank.params.init_speed_sigma / (bank.params.particles as f64).sqrt();
            assert!(mean_v.distance(expected) < bound, "inherit {inherit}: {mean_v} against {expected}");
        }
    }

    #[test]
    fn crossing_walkers_keep_their_ids_where_the_kalman_tracker_swaps() {
        let seeds = 0..30u64;
        let kf: Vec<u64> = seeds.clone().filter(|s| swapped(*s, false)).collect();
        let pf: Vec<u64> = seeds.clone().filter(|s| swapped(*s, true)).collect();
        eprintln!("swaps in 30 runs: Kalman {kf:?}, particle filter + JPDA {pf:?}");
        assert!(kf.len() >= 5, "the scenario makes the Kalman tracker swap: {kf:?}");
        assert!(pf.len() * 3 <= kf.len(), "particle filter swaps {pf:?}, Kalman {kf:?}");
    }

    /// The particle filter holds a track outside the cameras' view as the
    /// Kalman tracker does (`track::tests::tracks_are_held_outside_the_view_and_only_there`).
    #[test]
    fn tracks_are_held_outside_the_view() {
        let ended_after_last_seen = |hold: UnseenHold| {
            let mut pf = ParticleTracker::new(ParticleParams { hold, ..ParticleParams::default() });
            let (mut last_seen, mut live) = (0, 0);
            for f in 0..150 {
                let p = DVec2::new(3.0 - 1.0 * f as f64 / 15.0, 1.0);
                let seen = p.y.atan2(p.x).to_degrees() <= 85.0;
                pf.step(1.0 / 15.0, if seen { std::slice::from_ref(&p) } else { &[] });
                if seen {
                    last_seen = f;
                }
                if pf.confirmed().count() > 0 {
                    live = f;
                }
            }
            live - last_seen
        };
        assert_eq!(ended_after_last_seen(UnseenHold::OFF), 5, "off: ends at the 6th miss");
        let hold = UnseenHold { unseen_s: 2.0, near_m: 0.0, ..UnseenHold::PARTICLE };
        assert_eq!(ended_after_last_seen(hold), 30, "held 2 s beside and behind the wearer");
    }

    /// The Kalman tracker's `static_tracks_are_held_in_the_walking_frame`
    /// for the particle filter (`track::pass_a_pole_and_stop`): the held
    /// track's particles stop with the wearer.
    #[test]
    fn static_tracks_are_held_in_the_walking_frame() {
        let walk = |static_s: f64| {
            let hold = UnseenHold { static_s, ..UnseenHold::PARTICLE };
            let mut pf = ParticleTracker::new(ParticleParams { hold, ..ParticleParams::default() });
            let (_, near) = crate::track::pass_a_pole_and_stop(200, |speed, z, pole| {
                pf.bank.hold_in_walking_frame(&mut pf.tracks, speed);
                pf.step(DT, z);
                pf.confirmed().map(|(_, s)| s.p.distance(pole)).reduce(f64::min)
            });
            near.last().copied().flatten()
        };
        let own = walk(0.0);
        assert!(own.is_none_or(|d| d > 1.0), "on its own velocity it leaves the pole: {own:?}");
        let held = walk(20.0).expect("still held at the end");
        assert!(held < 0.2, "held {held} m from the pole");
        assert_eq!(walk(5.0), None, "ended after 5 s");
    }

    #[test]
    fn deterministic_for_a_seed_and_ignores_bad_input() {
        let run = |seed| {
            let mut pf = ParticleTracker::new(ParticleParams { seed, ..ParticleParams::default() });
            for f in 0..20 {
                pf.step(DT, &[DVec2::new(3.0 - f as f64 * 0.1, 0.5), DVec2::NAN]);
            }
            pf.step(f64::NAN, &[]);
            pf.confirmed().collect::<Vec<_>>()
        };
        assert_eq!(run(4), run(4));
        assert_ne!(run(4), run(5));
        assert_eq!(run(4).len(), 1);
    }
}
