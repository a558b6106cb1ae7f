//! `pedrisk optimize`: tunes one method's parameters (and, for the
//! hysteresis and JPDAF variants, its N_on / N_off) by a genetic algorithm
//! on a fixed training split of the built-in scenes, and reports IoU on the
//! test split, with the defaults beside it.
//!
//! Each scene is run once through the experiment's source (ground-truth
//! states for experiment 1, the simulator and perception for 2–5) and its
//! object states captured; every candidate is then scored on the captured
//! states, which is exact (the methods' parameters change nothing upstream
//! of Assess) and about as fast as experiment 1.
//!
//! The GA (no maintained crate fits: genevo's last release is from 2022,
//! on rand 0.8): real-coded genes (log-scaled where the range spans
//! decades, rounded for frame counts), tournament selection of 3, blend
//! crossover (BLX-α, α = 0.3), Gaussian mutation of 10 % of a gene's range
//! with probability 1/genes (at least 0.2), two elites. The first
//! individual is the default config, so the tuned result never scores
//! below the defaults on the training split. Everything random comes from
//! one ChaCha8 generator seeded by `--seed`; candidates are scored in
//! parallel (rayon) and their order never depends on the thread count.

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use clap::Args;
use pedrisk_components::param_table::{Param, ParamKind, ParamTable};
use pedrisk_components::{Confusion, DistanceParams, HysteresisParams, Method, RiskParams, TtcParams, Variant};
use pedrisk_plugins::states_source::StatesFrame;
use pedrisk_scenes::{Episode, Scene, catalogue};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::config::Config;
use crate::error::EngineError;
use crate::experiment::{EpisodeSource, RunOptions, run_batch};

/// The test split: every third built-in scene (catalogue order 3, 6, …),
/// one of each kind of encounter. The other ten are the training split.
pub const TEST_SCENES: [&str; 5] = ["side_right", "crowd", "stops_short", "converging", "head_height_sign"];

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum MethodArg {
    Distance,
    Ttc,
    Risk,
}

impl From<MethodArg> for Method {
    fn from(m: MethodArg) -> Method {
        match m {
            MethodArg::Distance => Method::Distance,
            MethodArg::Ttc => Method::Ttc,
            MethodArg::Risk => Method::Risk,
        }
    }
}

/// The search algorithm of a tuning run.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum SearchArg {
    /// The genetic algorithm (the default).
    #[default]
    Ga,
    /// CMA-ES (`cmaes.rs`), from the same start with about as many evaluations.
    Cmaes,
}

impl SearchArg {
    pub fn as_str(self) -> &'static str {
        match self {
            SearchArg::Ga => "ga",
            SearchArg::Cmaes => "cmaes",
        }
    }
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum VariantArg {
    Plain,
    Hysteresis,
    Jpdaf,
}

impl From<VariantArg> for Variant {
    fn from(v: VariantArg) -> Variant {
        match v {
            VariantArg::Plain => Variant::Plain,
            VariantArg::Hysteresis => Variant::Hysteresis,
            VariantArg::Jpdaf => Variant::Jpdaf,
        }
    }
}

#[derive(Args, Debug)]
pub struct OptimizeArgs {
    /// The method whose parameters are tuned.
    #[arg(long, value_enum)]
    pub method: MethodArg,
    /// The variant whose IoU is the fitness: plain, hysteresis, or jpdaf (hysteresis on stabilised tracks).
    #[arg(long, value_enum, default_value_t = VariantArg::Plain)]
    pub variant: VariantArg,
    /// 1 (object states) or 2–5 (simulator + perception; jpdaf needs 2–5).
    #[arg(long, default_value_t = 1)]
    pub experiment: u32,
    #[command(flatten)]
    pub random: crate::batch::Seed,
    /// Candidates per generation.
    #[arg(long, default_value_t = 24)]
    pub population: usize,
    /// Generations of the search.
    #[arg(long, default_value_t = 15)]
    pub generations: usize,
    /// The search: the genetic algorithm, or CMA-ES with λ = --population for --generations generations.
    #[arg(long, value_enum, default_value_t = SearchArg::Ga)]
    pub search: SearchArg,
    /// The tuned parameters, as a pedrisk.toml fragment for `evaluate --config`.
    #[arg(long, value_name = "FILE")]
    pub out: PathBuf,
    /// A generated corpus (`pedrisk scenes --generate N --out DIR`): tune on the built-in training scenes and DIR/train, choose among the defaults and each generation's best on DIR/validation, report the built-in test scenes and DIR/test.
    #[arg(long, value_name = "DIR")]
    pub corpus: Option<PathBuf>,
    /// Keep the tuned config only when a paired bootstrap over the validation scenes puts it ahead of the defaults in at least this share of resamples (0: whenever it scores higher)
    #[arg(long, default_value_t = crate::optimize::DEFAULT_CONFIDENCE, value_parser = crate::optimize::parse_share)]
    pub confidence: f64,
    #[command(flatten)]
    pub run: crate::batch::RunSetup,
}

/// One tunable parameter: a row of a section's parameter table that has a
/// search range (the table is where the range is declared).
#[derive(Clone, Copy)]
pub struct Gene {
    pub key: &'static str,
    pub lo: f64,
    pub hi: f64,
    pub log: bool,
    pub integer: bool,
    row: Row,
}

/// The table row a gene reads and writes, by section.
#[derive(Clone, Copy)]
enum Row {
    Distance(&'static Param<DistanceParams>),
    Ttc(&'static Param<TtcParams>),
    Risk(&'static Param<RiskParams>),
    Hysteresis(&'static Param<HysteresisParams>),
}

/// `row`'s value in `of` (the searched rows are numeric).
fn read<T>(row: &Param<T>, of: &T) -> f64 {
    row.get.map_or(f64::NAN, |get| get(of))
}

fn write<T>(row: &Param<T>, of: &mut T, v: f64) {
    if let Some(set) = row.set {
        set(of, v);
    }
}

impl Gene {
    fn of<T>(row: &'static Param<T>, wrap: impl Fn(&'static Param<T>) -> Row) -> Option<Self> {
        let search = row.search?;
        Some(Self {
            key: row.key,
            lo: search.lo,
            hi: search.hi,
            log: search.log,
            integer: row.kind == ParamKind::Integer,
            row: wrap(row),
        })
    }

    /// Position in [0, 1] of a value.
    fn unit(&self, v: f64) -> f64 {
        let u = if self.log {
            (v.ln() - self.lo.ln()) / (self.hi.ln() - self.lo.ln())
        } else {
            (v - self.lo) / (self.hi - self.lo)
        };
        u.clamp(0.0, 1.0)
    }

    /// The gene's value in a config.
    pub fn value_of(&self, c: &Config) -> f64 {
        match self.row {
            Row::Distance(r) => read(r, &c.distance),
            Row::Ttc(r) => read(r, &c.ttc),
            Row::Risk(r) => read(r, &c.risk),
            Row::Hysteresis(r) => read(r, &c.hysteresis),
        }
    }

    fn set(&self, c: &mut Config, v: f64) {
        match self.row {
            Row::Distance(r) => write(r, &mut c.distance, v),
            Row::Ttc(r) => write(r, &mut c.ttc, v),
            Row::Risk(r) => write(r, &mut c.risk, v),
            Row::Hysteresis(r) => write(r, &mut c.hysteresis, v),
        }
    }

    fn value(&self, u: f64) -> f64 {
        let u = u.clamp(0.0, 1.0);
        let v = if self.log {
            (self.lo.ln() + u * (self.hi.ln() - self.lo.ln())).exp()
        } else {
            self.lo + u * (self.hi - self.lo)
        };
        if self.integer { v.round() } else { v }
    }
}

/// The genes of `method` (its section's rows that have a search range,
/// plus its N_on / N_off when the variant filters), in table order.
pub fn genes(method: Method, variant: Variant) -> Vec<Gene> {
    let mut g: Vec<Gene> = match method {
        Method::Distance => DistanceParams::PARAMS.iter().filter_map(|r| Gene::of(r, Row::Distance)).collect(),
        Method::Ttc => TtcParams::PARAMS.iter().filter_map(|r| Gene::of(r, Row::Ttc)).collect(),
        Method::Risk => risk_genes(),
    };
    if variant != Variant::Plain {
        let section = format!("hysteresis.{}.", method.as_str());
        g.extend(
            HysteresisParams::PARAMS
                .iter()
                .filter(|r| r.key.starts_with(&section))
                .filter_map(|r| Gene::of(r, Row::Hysteresis)),
        );
    }
    g
}

/// Every searched row's key and its search range as the docs write it
/// (`[0.001, 0.5], log`).
pub fn searched_ranges() -> Vec<(&'static str, String)> {
    let mut g = risk_genes();
    for m in [Method::Distance, Method::Ttc] {
        g.extend(genes(m, Variant::Plain));
    }
    for m in Method::ALL {
        g.extend(genes(m, Variant::Hysteresis).into_iter().filter(|g| g.key.starts_with("hysteresis.")));
    }
    g.iter().map(|g| (g.key, format!("[{}, {}]{}", g.lo, g.hi, if g.log { ", log" } else { "" }))).collect()
}

/// The risk model's parameters over wide ranges (also what `correlate` samples).
pub fn risk_genes() -> Vec<Gene> {
    RiskParams::PARAMS.iter().filter_map(|r| Gene::of(r, Row::Risk)).collect()
}

/// Each gene's key and its value in `config`.
pub fn gene_values(genes: &[Gene], config: &Config) -> Vec<(&'static str, f64)> {
    genes.iter().map(|g| (g.key, g.value_of(config))).collect()
}

/// The config with gene values `u` (unit scale) applied.
pub fn apply(base: &Config, genes: &[Gene], u: &[f64]) -> Config {
    let mut c = base.clone();
    for (g, &x) in genes.iter().zip(u) {
        g.set(&mut c, g.value(x));
    }
    c
}

/// A scene's captured frames: the first pass and, for experiments 2–5, the stabilised pass.
#[derive(Clone)]
pub struct Captured {
    pub name: String,
    pub states: Arc<Vec<StatesFrame>>,
    pub stabilised: Option<Arc<Vec<StatesFrame>>>,
}

/// Runs `scenes` once through experiment `experiment`'s source with `config`, keeping the states.
pub fn capture(config: &Config, experiment: u32, scenes: &[Scene], jpdaf: bool) -> Result<Vec<Captured>, EngineError> {
    let opts = RunOptions { experiment, capture: true, single_pass: !jpdaf, ..Default::default() };
    let results = run_batch(
        config,
        scenes.len(),
        |i| {
            Ok(if experiment == 1 {
                EpisodeSource::Truth(Episode::from_scene(&scenes[i]))
            } else {
                EpisodeSource::Simulated { scene: scenes[i].clone(), experiment }
            })
        },
        &opts,
    )?;
    results
        .into_iter()
        .map(|r| {
            let states = r.states.ok_or_else(|| EngineError::Usage(format!("{}: nothing captured", r.name)))?;
            Ok(Captured { name: r.name, states, stabilised: r.states_stabilised })
        })
        .collect()
}

/// Pooled IoU of `method` / `variant` over the captured scenes with `config`.
pub fn score(config: &Config, scenes: &[Captured], method: Method, variant: Variant) -> Result<f64, EngineError> {
    Ok(pooled(&score_scenes(config, scenes, method, variant)?).iou())
}

/// The counts of `method` / `variant` on each captured scene with `config`, in scene order.
pub fn score_scenes(
    config: &Config,
    scenes: &[Captured],
    method: Method,
    variant: Variant,
) -> Result<Vec<Confusion>, EngineError> {
    let opts = RunOptions { single_pass: true, ..Default::default() };
    let results = run_batch(
        config,
        scenes.len(),
        |i| {
            let s = &scenes[i];
            let (frames, filtered) = match variant {
                Variant::Jpdaf => (
                    s.stabilised.clone().ok_or_else(|| {
                        EngineError::Usage("the jpdaf variant needs experiments 2–5 (stabilised tracks)".into())
                    })?,
                    Variant::Jpdaf,
                ),
                _ => (s.states.clone(), Variant::Hysteresis),
            };
            Ok(EpisodeSource::States { name: s.name.clone(), frames, variant: filtered })
        },
        &opts,
    )?;
    Ok(results.iter().map(|r| r.scores.get(method, variant)).collect())
}

fn pooled(scenes: &[Confusion]) -> Confusion {
    scenes.iter().fold(Confusion::default(), |mut a, c| {
        a.merge(c);
        a
    })
}

/// Bootstrap resamples of the validation scenes in [`share_ahead`].
pub const RESAMPLES: usize = 2000;

/// The share of `resamples` bootstrap resamples of the scenes (drawn with
/// replacement, the same draws for both: a paired bootstrap) in which the
/// pooled IoU of `a` is above that of `b`. `a` and `b` hold the counts of
/// the same scenes in the same order. Seeded, so the same for any thread count.
pub fn share_ahead(a: &[Confusion], b: &[Confusion], resamples: usize, seed: u64) -> f64 {
    let n = a.len().min(b.len());
    if n == 0 || resamples == 0 {
        return 0.0;
    }
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut ahead = 0usize;
    for _ in 0..resamples {
        let (mut pa, mut pb) = (Confusion::default(), Confusion::default());
        for _ in 0..n {
            let i = rng.random_range(0..n);
            pa.merge(&a[i]);
            pb.merge(&b[i]);
        }
        ahead += (pa.iou() > pb.iou()) as usize;
    }
    ahead as f64 / resamples as f64
}

/// The scene files of a directory (its *.toml, in name order).
pub fn load_dir(dir: &Path) -> Result<Vec<Scene>, EngineError> {
    crate::inputs::scene_files(&[dir.to_path_buf()])?.iter().map(|f| Ok(Scene::load(f)?)).collect()
}

/// The built-in scenes split into (training, test).
pub fn split_scenes() -> Result<(Vec<Scene>, Vec<Scene>), EngineError> {
    let all = catalogue::builtin_scenes()?;
    Ok(all.into_iter().partition(|s| !TEST_SCENES.contains(&s.name.as_str())))
}

/// The scenes of a tuning run: the built-in split, plus a generated
/// corpus's `train`, `validation` and `test` directories when there is one
/// (without a corpus the validation split is empty).
pub struct Splits {
    pub train: Vec<Scene>,
    pub validation: Vec<Scene>,
    pub test: Vec<Scene>,
}

impl Splits {
    pub fn load(corpus: Option<&Path>) -> Result<Self, EngineError> {
        let (mut train, mut test) = split_scenes()?;
        let mut validation = Vec::new();
        if let Some(dir) = corpus {
            train.extend(load_dir(&dir.join("train"))?);
            validation = load_dir(&dir.join("validation"))?;
            test.extend(load_dir(&dir.join("test"))?);
        }
        Ok(Self { train, validation, test })
    }
}

/// The choice among the defaults and each generation's best on the
/// validation split (early stopping): the GA's last best may have fitted
/// the training scenes' quirks.
pub struct Choice {
    pub config: Config,
    /// 0: the defaults; k: the best of generation k − 1.
    pub pick: usize,
    pub validation_default: f64,
    pub validation_chosen: f64,
    /// The validation split's best candidate other than the defaults, and
    /// the share of bootstrap resamples of the validation scenes in which
    /// it is ahead of them (None when the defaults were best outright).
    pub best: Option<(usize, f64, f64)>,
}

impl Choice {
    pub fn label(&self) -> String {
        let generation = |pick: usize| format!("the best of generation {}", pick - 1);
        match (self.pick, self.best) {
            (0, Some((best, iou, share))) => format!(
                "the defaults: {} scored {:.2} % but was ahead in only {:.0} % of the resamples",
                generation(best),
                iou * 100.0,
                share * 100.0
            ),
            (0, None) => "the defaults".to_string(),
            (pick, Some((_, _, share))) => {
                format!("{}, ahead in {:.0} % of the resamples", generation(pick), share * 100.0)
            }
            (pick, None) => generation(pick),
        }
    }
}

/// `--confidence`'s default: a tuned config must be ahead of the defaults
/// in nine of ten resamples of the validation scenes.
pub const DEFAULT_CONFIDENCE: f64 = 0.9;

/// A share in [0, 1] (`--confidence`).
pub fn parse_share(s: &str) -> Result<f64, String> {
    let x: f64 = s.parse().map_err(|e| format!("{e}"))?;
    if (0.0..=1.0).contains(&x) { Ok(x) } else { Err(format!("{x} is not in [0, 1]")) }
}

/// How the validation split chooses between the defaults and a tuned config.
#[derive(Clone, Copy, Debug)]
pub struct Selection {
    /// The tuned config is kept only when it is ahead of the defaults in at
    /// least this share of bootstrap resamples of the validation scenes
    /// (0: whenever it scores higher).
    pub confidence: f64,
    /// Seed of the resampling.
    pub seed: u64,
}

/// Scores the defaults and `tuned`'s history on `validation` and takes the
/// best (ties go to the earlier, so to the defaults first); a best other
/// than the defaults is kept only when a paired bootstrap over the
/// validation scenes puts it ahead of the defaults in at least
/// `selection.confidence` of the resamples. Why: the best of a dozen
/// candidates on twenty scenes is ahead of the defaults by chance as often
/// as by merit, and the gain it shows on validation is biased upwards.
pub fn choose_on_validation(
    base: &Config,
    tuned: &Tuned,
    validation: &[Captured],
    method: Method,
    variant: Variant,
    selection: Selection,
) -> Result<Choice, EngineError> {
    let mut candidates = vec![base.clone()];
    candidates.extend(tuned.history.iter().cloned());
    let per_scene: Vec<Vec<Confusion>> =
        candidates.iter().map(|c| score_scenes(c, validation, method, variant)).collect::<Result<_, _>>()?;
    let scores: Vec<f64> = per_scene.iter().map(|s| pooled(s).iou()).collect();
    let best = (0..scores.len()).max_by(|&a, &b| scores[a].total_cmp(&scores[b]).then(b.cmp(&a))).unwrap_or(0);
    let (pick, best) = if best == 0 {
        (0, None)
    } else {
        let share = share_ahead(&per_scene[best], &per_scene[0], RESAMPLES, selection.seed);
        (if share >= selection.confidence { best } else { 0 }, Some((best, scores[best], share)))
    };
    Ok(Choice {
        config: candidates.swap_remove(pick),
        pick,
        validation_default: scores[0],
        validation_chosen: scores[pick],
        best,
    })
}

/// What a GA run found.
#[derive(Clone, Debug)]
pub struct Tuned {
    pub config: Config,
    pub values: Vec<(&'static str, f64)>,
    pub train_default: f64,
    pub train_tuned: f64,
    pub generations_run: usize,
    pub interrupted: bool,
    /// The best config of each generation (the defaults first), for selection on validation.
    pub history: Vec<Config>,
}

impl Tuned {
    /// Takes `choice`'s config (the validation choice) as the result, with
    /// its values of the genes of `method` and `variant`.
    pub fn adopt(&mut self, choice: Choice, method: Method, variant: Variant) {
        self.values = gene_values(&genes(method, variant), &choice.config);
        self.config = choice.config;
    }
}

/// Size, length and seed of a GA run.
#[derive(Clone, Copy, Debug)]
pub struct GaSettings {
    pub population: usize,
    pub generations: usize,
    pub seed: u64,
    pub search: SearchArg,
}

/// The defaults of `base` as a point of the search (each gene on its unit scale).
pub fn start_point(base: &Config, genes: &[Gene]) -> Vec<f64> {
    genes.iter().map(|g| g.unit(g.value_of(base))).collect()
}

/// The fitness of each point (unit scale) of `points`, in parallel and in
/// order (so the same for any thread count); a point whose config is not
/// valid scores −∞.
pub fn score_all(
    base: &Config,
    genes: &[Gene],
    points: &[Vec<f64>],
    fitness: &(impl Fn(&Config) -> f64 + Sync),
) -> Vec<f64> {
    points
        .par_iter()
        .map(|u| {
            let c = apply(base, genes, u);
            if c.validate().is_err() { f64::NEG_INFINITY } else { fitness(&c) }
        })
        .collect()
}

/// The GA over `genes`, maximising `fitness`; stops early when `stop` is set.
#[allow(clippy::expect_used, reason = "invariants: one score per fresh child; non-empty population")]
pub fn genetic_search(
    base: &Config,
    genes: &[Gene],
    ga: GaSettings,
    stop: &AtomicBool,
    progress: &indicatif::ProgressBar,
    fitness: impl Fn(&Config) -> f64 + Sync,
) -> GaOutcome {
    let n = genes.len();
    let population = ga.population.max(4);
    let generations = ga.generations;
    let mut rng = ChaCha8Rng::seed_from_u64(ga.seed);
    let eval = |pop: &[Vec<f64>]| -> Vec<f64> { score_all(base, genes, pop, &fitness) };
    let mut pop: Vec<Vec<f64>> = vec![start_point(base, genes)];
    while pop.len() < population {
        pop.push((0..n).map(|_| rng.random::<f64>()).collect());
    }
    let mut fit = eval(&pop);
    progress.inc(1);
    // The fittest individual; ties go to the earlier one.
    let best_index = |fit: &[f64]| {
        (0..fit.len()).max_by(|&a, &b| fit[a].total_cmp(&fit[b]).then(b.cmp(&a))).expect("non-empty population")
    };
    let mut history = vec![pop[best_index(&fit)].clone()];
    let p_mut = (1.0 / n as f64).max(0.2);
    let mut done = 0;
    for _ in 0..generations {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        let mut order: Vec<usize> = (0..pop.len()).collect();
        order.sort_by(|&a, &b| fit[b].total_cmp(&fit[a]).then(a.cmp(&b)));
        let mut next: Vec<Vec<f64>> = order.iter().take(2).map(|&i| pop[i].clone()).collect();
        let mut next_fit: Vec<Option<f64>> = order.iter().take(2).map(|&i| Some(fit[i])).collect();
        while next.len() < population {
            let mut pick = || {
                let mut best = rng.random_range(0..pop.len());
                for _ in 0..2 {
                    let c = rng.random_range(0..pop.len());
                    if fit[c] > fit[best] {
                        best = c;
                    }
                }
                best
            };
            let (a, b) = (pick(), pick());
            let mut child: Vec<f64> = if rng.random::<f64>() < 0.9 {
                (0..n)
                    .map(|k| {
                        let (lo, hi) = (pop[a][k].min(pop[b][k]), pop[a][k].max(pop[b][k]));
                        let d = (hi - lo) * 0.3;
                        rng.random_range((lo - d)..=(hi + d))
                    })
                    .collect()
            } else {
                pop[a].clone()
            };
            for x in &mut child {
                if rng.random::<f64>() < p_mut {
                    let z: f64 = rand_distr::Distribution::sample(&rand_distr::StandardNormal, &mut rng);
                    *x += 0.1 * z;
                }
                *x = x.clamp(0.0, 1.0);
            }
            next.push(child);
            next_fit.push(None);
        }
        let fresh: Vec<Vec<f64>> =
            next.iter().zip(&next_fit).filter(|(_, f)| f.is_none()).map(|(u, _)| u.clone()).collect();
        let mut scored = eval(&fresh).into_iter();
        fit = next_fit
            .into_iter()
            .map(|f| f.unwrap_or_else(|| scored.next().expect("one score per fresh child")))
            .collect();
        pop = next;
        done += 1;
        progress.inc(1);
        history.push(pop[best_index(&fit)].clone());
    }
    let best = best_index(&fit);
    GaOutcome { best: pop[best].clone(), fitness: fit[best], generations_run: done, history }
}

/// What [`genetic_search`] found.
#[derive(Clone, Debug)]
pub struct GaOutcome {
    /// The best individual of the last generation (unit scale).
    pub best: Vec<f64>,
    /// Its fitness.
    pub fitness: f64,
    /// Generations run.
    pub generations_run: usize,
    /// The best individual of each generation, the initial one first.
    pub history: Vec<Vec<f64>>,
}

/// Set by Ctrl-C: long commands finish the step they are in, write what they
/// have, and stop (a second Ctrl-C quits at once; `pedrisk_output`).
pub fn interrupt_flag() -> &'static AtomicBool {
    pedrisk_output::finish_step_on_interrupt()
}

/// Writes `text` to `path` whole or not at all, making its directory
/// (`pedrisk_output`).
pub fn write_atomic(path: &Path, text: &[u8]) -> Result<(), EngineError> {
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|e| EngineError::Output(format!("{}: {e}", dir.display())))?;
    }
    Ok(pedrisk_output::write_atomic(path, text)?)
}

/// Tunes on the training split; returns the tuned config and the report text.
pub fn tune(
    base: &Config,
    method: Method,
    variant: Variant,
    train: &[Captured],
    ga: GaSettings,
    progress: &indicatif::ProgressBar,
) -> Result<Tuned, EngineError> {
    let genes = genes(method, variant);
    let stop = interrupt_flag();
    let train_default = score(base, train, method, variant)?;
    let fitness = |c: &Config| score(c, train, method, variant).unwrap_or(f64::NEG_INFINITY);
    let outcome = match ga.search {
        SearchArg::Ga => genetic_search(base, &genes, ga, stop, progress, fitness),
        SearchArg::Cmaes => crate::cmaes::cma_search(base, &genes, ga, stop, progress, fitness),
    };
    let (train_tuned, done) = (outcome.fitness, outcome.generations_run);
    let config = apply(base, &genes, &outcome.best);
    Ok(Tuned {
        values: gene_values(&genes, &config),
        config,
        train_default,
        train_tuned,
        generations_run: done,
        interrupted: stop.load(Ordering::Relaxed),
        history: outcome.history.iter().map(|u| apply(base, &genes, u)).collect(),
    })
}

/// The tuned values as a pedrisk.toml fragment.
#[allow(clippy::expect_used, reason = "invariants: genes are section.field")]
pub fn toml_fragment(values: &[(&'static str, f64)], integer: impl Fn(&str) -> bool) -> String {
    let mut sections: std::collections::BTreeMap<&str, Vec<String>> = std::collections::BTreeMap::new();
    for (key, v) in values {
        let (section, field) = key.rsplit_once('.').expect("genes are section.field");
        let v = if integer(key) { format!("{}", *v as i64) } else { format!("{v:.6}") };
        sections.entry(section).or_default().push(format!("{field} = {v}"));
    }
    sections.iter().map(|(s, lines)| format!("[{s}]\n{}\n", lines.join("\n"))).collect::<Vec<_>>().join("\n")
}

pub fn optimize(args: &OptimizeArgs) -> Result<String, EngineError> {
    let (method, variant) = (Method::from(args.method), Variant::from(args.variant));
    if !(1..=5).contains(&args.experiment) {
        return Err(EngineError::Usage(format!("--experiment must be 1–5, got {}", args.experiment)));
    }
    if variant == Variant::Jpdaf && args.experiment == 1 {
        return Err(EngineError::Usage(
            "--variant jpdaf needs --experiment 2–5 (it re-tracks perceived objects)".into(),
        ));
    }
    if args.population < 4 || args.population > 10_000 || args.generations > 10_000 {
        return Err(EngineError::Usage("--population must be 4–10000 and --generations at most 10000".into()));
    }
    let base = Config::load_or_default(args.run.config.as_deref())?;
    let workers = crate::batch::worker_pool(args.run.threads)?;
    let jpdaf = variant == Variant::Jpdaf;
    workers.install(|| {
        let Splits { train: train_scenes, validation: validation_scenes, test: test_scenes } =
            Splits::load(args.corpus.as_deref())?;
        eprintln!(
            "optimize: running {} training, {} validation and {} test scenes once (experiment {})",
            train_scenes.len(),
            validation_scenes.len(),
            test_scenes.len(),
            args.experiment
        );
        let train = capture(&base, args.experiment, &train_scenes, jpdaf)?;
        let validation = capture(&base, args.experiment, &validation_scenes, jpdaf)?;
        let test = capture(&base, args.experiment, &test_scenes, jpdaf)?;
        let ga = GaSettings {
            population: args.population,
            generations: args.generations,
            seed: args.random.seed,
            search: args.search,
        };
        let bar =
            crate::batch::progress_bar(args.generations as u64 + 1, "generation {pos}/{len} [{bar:30}] {eta} left");
        let mut t = tune(&base, method, variant, &train, ga, &bar)?;
        bar.finish_and_clear();
        let mut selection = String::new();
        if !validation.is_empty() {
            let choice = choose_on_validation(
                &base,
                &t,
                &validation,
                method,
                variant,
                Selection { confidence: args.confidence, seed: args.random.seed },
            )?;
            selection = format!(
                "# validation split ({} scenes): defaults {:.2} %, chosen {:.2} % ({})\n",
                validation.len(),
                choice.validation_default * 100.0,
                choice.validation_chosen * 100.0,
                choice.label()
            );
            t.adopt(choice, method, variant);
        }
        let test_default = score(&base, &test, method, variant)?;
        let test_tuned = score(&t.config, &test, method, variant)?;
        let genes = genes(method, variant);
        let integer = |k: &str| genes.iter().any(|g| g.key == k && g.integer);
        let header = format!(
            "# pedrisk optimize --method {} --variant {} --experiment {} --seed {} --population {} --generations {} \
             --search {}\n\
             # {} generations run{}\n\
             # IoU, default → tuned: training split {:.2} → {:.2} %, test split ({}) {:.2} → {:.2} %\n{}",
            method.as_str(),
            variant.as_str(),
            args.experiment,
            args.random.seed,
            args.population,
            args.generations,
            args.search.as_str(),
            t.generations_run,
            if t.interrupted { " (interrupted: the best so far)" } else { "" },
            t.train_default * 100.0,
            t.train_tuned * 100.0,
            if args.corpus.is_some() {
                format!("{} built-in and generated scenes", test.len())
            } else {
                TEST_SCENES.join(", ")
            },
            test_default * 100.0,
            test_tuned * 100.0,
            selection
        );
        let text = format!("{header}\n{}", toml_fragment(&t.values, integer));
        write_atomic(&args.out, text.as_bytes())?;
        Ok(format!("{text}\nwritten to {}\n", args.out.display()))
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rows(method: Method, variant: Variant) -> Vec<(&'static str, f64, f64, bool, bool)> {
        genes(method, variant).iter().map(|g| (g.key, g.lo, g.hi, g.log, g.integer)).collect()
    }

    /// The genes are the tables' rows with a search range, in table order
    /// (a GA run with a seed depends on the order and the ranges).
    #[test]
    fn genes_are_the_searched_rows_in_table_order() {
        assert_eq!(rows(Method::Distance, Variant::Plain), [("distance.threshold_m", 0.5, 10.0, false, false)]);
        assert_eq!(
            rows(Method::Ttc, Variant::Hysteresis),
            [
                ("ttc.distance_threshold_m", 0.2, 4.0, false, false),
                ("ttc.time_threshold_s", 0.3, 10.0, false, false),
                ("hysteresis.ttc.on_frames", 1.0, 10.0, false, true),
                ("hysteresis.ttc.off_frames", 1.0, 30.0, false, true),
            ]
        );
        let risk: Vec<_> = rows(Method::Risk, Variant::Jpdaf).iter().map(|r| r.0).collect();
        assert_eq!(
            risk,
            [
                "risk.threshold",
                "risk.horizon_s",
                "risk.interval_s",
                "risk.escape_rate_hz",
                "risk.event_duration_s",
                "risk.growth_lon",
                "risk.growth_lat",
                "risk.growth_base_mps",
                "hysteresis.risk.on_frames",
                "hysteresis.risk.off_frames",
            ]
        );
    }

    fn counts(tp: u64, fp: u64, fn_: u64) -> Confusion {
        Confusion { tp, fp, fn_ }
    }

    /// The paired bootstrap: a config ahead on every scene is ahead in
    /// every resample; an equal one in none; one ahead on a single scene
    /// of twenty and behind on the rest in few; and a gain carried by half
    /// the scenes lands near one half. The same seed, the same share.
    #[test]
    fn the_paired_bootstrap_counts_the_resamples_a_config_is_ahead_in() {
        let base: Vec<Confusion> = (0..20).map(|i| counts(50 + i, 10, 10)).collect();
        let better: Vec<Confusion> = base.iter().map(|c| counts(c.tp + 1, c.fp, c.fn_)).collect();
        assert_eq!(share_ahead(&better, &base, RESAMPLES, 0), 1.0);
        assert_eq!(share_ahead(&base, &better, RESAMPLES, 0), 0.0);
        assert_eq!(share_ahead(&base, &base, RESAMPLES, 0), 0.0, "a tie is not ahead");
        // One scene much better, nineteen a little worse: the pooled IoU is
        // ahead (+20 tp against −19 · 1), but only because of that scene.
        let mut lucky: Vec<Confusion> = base.iter().map(|c| counts(c.tp - 1, c.fp, c.fn_ + 1)).collect();
        lucky[7] = counts(base[7].tp + 30, 0, 0);
        let pooled_ahead = pooled(&lucky).iou() > pooled(&base).iou();
        assert!(pooled_ahead, "the lucky config is ahead when pooled");
        let share = share_ahead(&lucky, &base, RESAMPLES, 0);
        assert!(share < 0.75, "one scene carries it: {share}");
        // Ahead by as much on ten scenes as behind on the other ten.
        let half: Vec<Confusion> = base
            .iter()
            .enumerate()
            .map(
                |(i, c)| if i % 2 == 0 { counts(c.tp + 2, c.fp, c.fn_ - 2) } else { counts(c.tp - 2, c.fp, c.fn_ + 2) },
            )
            .collect();
        let share = share_ahead(&half, &base, RESAMPLES, 3);
        assert!((0.2..0.8).contains(&share), "{share}");
        assert_eq!(share_ahead(&half, &base, RESAMPLES, 3), share, "seeded");
        assert_eq!(share_ahead(&[], &[], RESAMPLES, 0), 0.0);
        assert_eq!(parse_share("0.9"), Ok(0.9));
        assert!(parse_share("1.5").is_err() && parse_share("nan").is_err() && parse_share("x").is_err());
    }

    /// Each end of every search range is a valid value on its own, and a
    /// gene writes the field it reads.
    #[test]
    fn search_ranges_lie_inside_the_valid_ranges() {
        for method in Method::ALL {
            for g in genes(method, Variant::Hysteresis) {
                for v in [g.lo, g.hi] {
                    let mut c = Config::default();
                    g.set(&mut c, v);
                    assert_eq!(g.value_of(&c), v, "{}", g.key);
                    assert_eq!(c.validate(), Ok(()), "{} = {v}", g.key);
                }
            }
        }
    }
}
