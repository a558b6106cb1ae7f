//! CMA-ES (Hansen's covariance matrix adaptation evolution strategy, the
//! (μ/μ_w, λ) form of "The CMA Evolution Strategy: A Tutorial", 2016) over
//! the same genes and unit box as the GA, so that `--search cmaes` and
//! `--search ga` are compared on equal terms: the same start (the
//! defaults), about the same number of evaluations, the same fitness.
//!
//! Written here rather than taken from a crate: `cmaes` pulls nalgebra and
//! FreeType (its plotters default) and `haru_cmaes` needs OpenBLAS, while
//! the search needs little more than a 10 × 10 symmetric eigendecomposition
//! (faer, the project's dense linear algebra, with its scratch passed
//! explicitly), draws from the run's one seeded ChaCha8 stream, and box
//! bounds. Bounds are handled by repair: a sample outside [0, 1] is clamped,
//! evaluated there, and the clamped point enters the update (Hansen's
//! tutorial, "boundaries": repair with the repaired point in the update).
//! Candidates are scored in parallel (rayon) in a fixed order, so a run is
//! the same for any thread count.

use std::sync::atomic::{AtomicBool, Ordering};

use faer::diag::Diag;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::evd::{ComputeEigenvectors, self_adjoint_evd, self_adjoint_evd_scratch};
use faer::{Mat, Par};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, StandardNormal};

use crate::config::Config;
use crate::optimize::{GaOutcome, GaSettings, Gene, score_all, start_point};

/// Initial step size on the unit box: a third of every gene's range, wide
/// enough that the first generation explores as the GA's random start does.
pub const SIGMA0: f64 = 0.3;

/// The strategy's constants for n dimensions and λ samples (the tutorial's
/// table 1 defaults).
struct Constants {
    weights: Vec<f64>,
    mu_eff: f64,
    cc: f64,
    cs: f64,
    c1: f64,
    cmu: f64,
    damps: f64,
    chi_n: f64,
}

impl Constants {
    fn new(n: usize, lambda: usize) -> Self {
        let mu = (lambda / 2).max(1);
        let raw: Vec<f64> = (1..=mu).map(|i| ((mu as f64 + 0.5).ln() - (i as f64).ln()).max(0.0)).collect();
        let total: f64 = raw.iter().sum();
        let weights: Vec<f64> = raw.iter().map(|w| w / total).collect();
        let mu_eff = 1.0 / weights.iter().map(|w| w * w).sum::<f64>();
        let nf = n as f64;
        let cc = (4.0 + mu_eff / nf) / (nf + 4.0 + 2.0 * mu_eff / nf);
        let cs = (mu_eff + 2.0) / (nf + mu_eff + 5.0);
        let c1 = 2.0 / ((nf + 1.3).powi(2) + mu_eff);
        let cmu = (1.0 - c1).min(2.0 * (mu_eff - 2.0 + 1.0 / mu_eff) / ((nf + 2.0).powi(2) + mu_eff));
        let damps = 1.0 + 2.0 * (((mu_eff - 1.0) / (nf + 1.0)).sqrt() - 1.0).max(0.0) + cs;
        let chi_n = nf.sqrt() * (1.0 - 1.0 / (4.0 * nf) + 1.0 / (21.0 * nf * nf));
        Self { weights, mu_eff, cc, cs, c1, cmu, damps, chi_n }
    }
}

/// The search state: mean, step size, covariance C = B·diag(d²)·Bᵀ and the
/// two evolution paths.
pub struct Strategy {
    n: usize,
    lambda: usize,
    k: Constants,
    mean: Vec<f64>,
    sigma: f64,
    c: Mat<f64>,
    b: Mat<f64>,
    d: Vec<f64>,
    pc: Vec<f64>,
    ps: Vec<f64>,
    generation: usize,
    mem: MemBuffer,
}

impl Strategy {
    /// Starts at `mean` (unit scale) with step size `sigma` and C = I.
    pub fn new(mean: Vec<f64>, sigma: f64, lambda: usize) -> Self {
        let n = mean.len();
        let lambda = lambda.max(2);
        let par = Par::Seq;
        let mem = MemBuffer::new(self_adjoint_evd_scratch::<f64>(n, ComputeEigenvectors::Yes, par, Default::default()));
        Self {
            n,
            lambda,
            k: Constants::new(n, lambda),
            mean,
            sigma,
            c: Mat::identity(n, n),
            b: Mat::identity(n, n),
            d: vec![1.0; n],
            pc: vec![0.0; n],
            ps: vec![0.0; n],
            generation: 0,
            mem,
        }
    }

    /// λ samples m + σ·B·(d ∘ z), z ~ N(0, I), repaired into the unit box.
    pub fn ask(&self, rng: &mut ChaCha8Rng) -> Vec<Vec<f64>> {
        (0..self.lambda)
            .map(|_| {
                let z: Vec<f64> = (0..self.n).map(|_| StandardNormal.sample(rng)).collect();
                (0..self.n)
                    .map(|i| {
                        let y: f64 = (0..self.n).map(|j| self.b[(i, j)] * self.d[j] * z[j]).sum();
                        (self.mean[i] + self.sigma * y).clamp(0.0, 1.0)
                    })
                    .collect()
            })
            .collect()
    }

    /// Updates mean, paths, C and σ from the samples and their fitness
    /// (maximised; ties go to the earlier sample).
    pub fn tell(&mut self, samples: &[Vec<f64>], fitness: &[f64]) {
        let (n, k) = (self.n, &self.k);
        let mut order: Vec<usize> = (0..samples.len()).collect();
        order.sort_by(|&a, &b| fitness[b].total_cmp(&fitness[a]).then(a.cmp(&b)));
        let ys: Vec<Vec<f64>> = order
            .iter()
            .take(k.weights.len())
            .map(|&s| (0..n).map(|i| (samples[s][i] - self.mean[i]) / self.sigma).collect())
            .collect();
        let yw: Vec<f64> = (0..n).map(|i| ys.iter().zip(&k.weights).map(|(y, w)| w * y[i]).sum()).collect();
        for (m, y) in self.mean.iter_mut().zip(&yw) {
            *m += self.sigma * y;
        }
        // C^(-1/2)·y_w = B·diag(1/d)·Bᵀ·y_w.
        let bty: Vec<f64> = (0..n).map(|j| (0..n).map(|i| self.b[(i, j)] * yw[i]).sum::<f64>() / self.d[j]).collect();
        let inv_sqrt_y: Vec<f64> = (0..n).map(|i| (0..n).map(|j| self.b[(i, j)] * bty[j]).sum()).collect();
        let cs_norm = (k.cs * (2.0 - k.cs) * k.mu_eff).sqrt();
        for (p, v) in self.ps.iter_mut().zip(&inv_sqrt_y) {
            *p = (1.0 - k.cs) * *p + cs_norm * v;
        }
        let ps_norm = self.ps.iter().map(|p| p * p).sum::<f64>().sqrt();
        self.generation += 1;
        let decay = 1.0 - (1.0 - k.cs).powi(2 * self.generation as i32);
        let hsig = ps_norm / decay.sqrt() / k.chi_n < 1.4 + 2.0 / (n as f64 + 1.0);
        let h = if hsig { 1.0 } else { 0.0 };
        let cc_norm = (k.cc * (2.0 - k.cc) * k.mu_eff).sqrt();
        for (p, y) in self.pc.iter_mut().zip(&yw) {
            *p = (1.0 - k.cc) * *p + h * cc_norm * y;
        }
        let keep = 1.0 - k.c1 - k.cmu + (1.0 - h) * k.c1 * k.cc * (2.0 - k.cc);
        for i in 0..n {
            for j in 0..n {
                let rank_mu: f64 = ys.iter().zip(&k.weights).map(|(y, w)| w * y[i] * y[j]).sum();
                self.c[(i, j)] = keep * self.c[(i, j)] + k.c1 * self.pc[i] * self.pc[j] + k.cmu * rank_mu;
            }
        }
        // A step beyond the box's size explores nothing more.
        self.sigma = (self.sigma * ((k.cs / k.damps) * (ps_norm / k.chi_n - 1.0)).exp()).min(1.0);
        self.decompose();
    }

    /// B and d from C; keeps the previous ones if the decomposition fails
    /// or C has lost definiteness (rounding after many updates).
    fn decompose(&mut self) {
        let n = self.n;
        let mut s = Diag::<f64>::zeros(n);
        let mut u = Mat::<f64>::zeros(n, n);
        let ok = self_adjoint_evd(
            self.c.as_ref(),
            s.as_mut(),
            Some(u.as_mut()),
            Par::Seq,
            MemStack::new(&mut self.mem),
            Default::default(),
        )
        .is_ok();
        let eig: Vec<f64> = (0..n).map(|i| s[i]).collect();
        if ok && eig.iter().all(|e| e.is_finite() && *e > 1e-20) {
            self.b = u;
            self.d = eig.iter().map(|e| e.sqrt()).collect();
        }
    }

    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    pub fn sigma(&self) -> f64 {
        self.sigma
    }

    /// C's entries (row-major), for tests.
    pub fn covariance(&self) -> Vec<f64> {
        (0..self.n).flat_map(|i| (0..self.n).map(move |j| (i, j))).map(|(i, j)| self.c[(i, j)]).collect()
    }
}

/// CMA-ES over `genes` from the defaults, maximising `fitness`, for
/// `ga.generations` generations of `ga.population` samples; stops early
/// when `stop` is set. Returns the best point ever scored (the defaults
/// are scored first, so the result never scores below them on the
/// training scenes) and that best after each generation.
pub fn cma_search(
    base: &Config,
    genes: &[Gene],
    ga: GaSettings,
    stop: &AtomicBool,
    progress: &indicatif::ProgressBar,
    fitness: impl Fn(&Config) -> f64 + Sync,
) -> GaOutcome {
    let mut rng = ChaCha8Rng::seed_from_u64(ga.seed);
    let start = start_point(base, genes);
    let first = score_all(base, genes, std::slice::from_ref(&start), &fitness);
    let mut best = (start.clone(), first[0]);
    progress.inc(1);
    let mut history = vec![best.0.clone()];
    let mut strategy = Strategy::new(start, SIGMA0, ga.population.max(4));
    let mut done = 0;
    for _ in 0..ga.generations {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        let samples = strategy.ask(&mut rng);
        let fit = score_all(base, genes, &samples, &fitness);
        for (u, &f) in samples.iter().zip(&fit) {
            if f > best.1 {
                best = (u.clone(), f);
            }
        }
        // Invalid configs score −∞: they rank last, which is what the update needs.
        strategy.tell(&samples, &fit);
        done += 1;
        progress.inc(1);
        history.push(best.0.clone());
    }
    GaOutcome { best: best.0, fitness: best.1, generations_run: done, history }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// On a separable quadratic with its optimum inside the box, the mean
    /// converges to the optimum and σ shrinks.
    #[test]
    fn converges_on_a_quadratic_inside_the_box() {
        let target = [0.2, 0.7, 0.5, 0.9];
        let f = |u: &[f64]| -u.iter().zip(&target).map(|(x, t)| (x - t) * (x - t) * 10.0).sum::<f64>();
        let mut s = Strategy::new(vec![0.5; 4], SIGMA0, 12);
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for _ in 0..80 {
            let x = s.ask(&mut rng);
            let fit: Vec<f64> = x.iter().map(|u| f(u)).collect();
            s.tell(&x, &fit);
        }
        for (m, t) in s.mean().iter().zip(&target) {
            assert!((m - t).abs() < 1e-3, "{:?} vs {target:?}", s.mean());
        }
        assert!(s.sigma() < 0.01, "σ {}", s.sigma());
    }

    /// An ill-conditioned rotated quadratic: the learnt covariance aligns
    /// with the valley (positive correlation of the two axes).
    #[test]
    fn learns_the_direction_of_a_rotated_valley() {
        let f = |u: &[f64]| {
            let (a, b) = (u[0] - 0.5, u[1] - 0.5);
            -((a - b).powi(2) * 100.0 + (a + b).powi(2))
        };
        let mut s = Strategy::new(vec![0.3, 0.3], 0.1, 8);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        for _ in 0..15 {
            let x = s.ask(&mut rng);
            let fit: Vec<f64> = x.iter().map(|u| f(u)).collect();
            s.tell(&x, &fit);
        }
        let c = s.covariance();
        let corr = c[1] / (c[0] * c[3]).sqrt();
        assert!(corr > 0.5, "C {c:?}");
    }

    /// Samples stay in the unit box, and a seed gives the same samples.
    #[test]
    fn samples_are_repaired_into_the_box_and_seeded() {
        let s = Strategy::new(vec![0.99, 0.01, 0.5], 1.0, 20);
        let a = s.ask(&mut ChaCha8Rng::seed_from_u64(3));
        assert!(a.iter().flatten().all(|x| (0.0..=1.0).contains(x)));
        assert!(a.iter().flatten().any(|&x| x == 0.0 || x == 1.0), "σ = 1 reaches the bounds");
        assert_eq!(a, s.ask(&mut ChaCha8Rng::seed_from_u64(3)));
    }
}
