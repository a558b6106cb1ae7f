//! `pedrisk predict`: trajectory predictors scored by the standard
//! protocol of pedestrian prediction (8 observed, 12 predicted positions
//! at 2.5 Hz; ADE and FDE in metres; leave one scene out over ETH, HOTEL,
//! UNIV, ZARA1 and ZARA2), constant velocity beside each.
//!
//! Windows: every run of 20 consecutive positions of one gap-free track
//! piece, stride one position (as Social-GAN's data loader). Files sampled
//! at another rate (CITR's 30 Hz) are resampled to 0.4 s on the track's
//! spline. Scenes are named from the file stem (`seq_eth` → ETH,
//! `seq_hotel` → HOTEL, `students001`/`students003` → UNIV, `zara01` →
//! ZARA1, `zara02` → ZARA2; any other stem is a scene of its own);
//! `students003_sgan` holds the same pedestrians as `students003` and is
//! left out when both are given.
//!
//! The learned predictor of each held-out scene is fitted on the other
//! scenes only: ridge regression of the correction to constant velocity
//! (`pedrisk_systems::predict`), with λ chosen on a validation part of the
//! training scenes (every fifth window) from a fixed grid, then refitted on
//! all training windows. The normal equations (XᵀX + λ·D)·W = XᵀY, D the
//! identity without the constant's entry, are solved by a Cholesky
//! factorisation with faer, sequentially and with its scratch passed
//! explicitly.

use std::path::{Path, PathBuf};

use clap::Args;
use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::cholesky::llt;
use faer::{Mat, Par};
use glam::DVec2;
use pedrisk_scenes::{TrackSegment, TrajectorySet};
use pedrisk_systems::predict::{
    FEATURES, LinearModel, NEIGHBOURS, Nearest, Neighbour, OBSERVED, OUTPUTS, PREDICTED, Predictor, SOCIAL_FEATURES,
    STEP_S, displacement_errors, features, social_features, targets,
};
use rayon::prelude::*;

use crate::error::EngineError;

/// Ridge strengths tried on the validation windows.
pub const LAMBDA_GRID: [f64; 7] = [1e-3, 1e-2, 1e-1, 1.0, 10.0, 100.0, 1000.0];
/// Turn dampings γ tried on the training windows (1: the pure coordinated turn).
pub const DAMPING_GRID: [f64; 6] = [0.0, 0.5, 0.7, 0.8, 0.9, 1.0];

#[derive(Args, Debug, Default)]
pub struct PredictArgs {
    /// Trajectory CSV files or directories of them (default: the shared data's ETH/UCY files).
    #[arg(long, value_name = "PATH", num_args = 1..)]
    pub trajectories: Vec<PathBuf>,
    /// Also write the table as CSV (scene, predictor, windows, ADE, FDE).
    #[arg(long, value_name = "FILE")]
    pub out: Option<PathBuf>,
    /// Also fit the learned predictor on every given scene (λ chosen as in
    /// the table) and write it as JSON, for `[predictor] model` with
    /// `[risk] predictor = "learned"`. Fit it on training data only.
    #[arg(long, value_name = "FILE")]
    pub save_model: Option<PathBuf>,
    /// With `--save-model`: save the learned predictor that also reads
    /// the two nearest neighbours (the table's last column).
    #[arg(long)]
    pub neighbours: bool,
    /// Score and fit on paths relative to each wearer instead of each
    /// track's own (every object within 8 m of a wearer; neighbours
    /// relative to the wearer, the wearer among them): what the risk
    /// model's predictor sees on the device. Not the benchmark's protocol.
    #[arg(long)]
    pub relative: bool,
    #[command(flatten)]
    pub run: crate::batch::RunSetup,
}

/// One window: observed and future positions, m, and the walkers near
/// the last observed one.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Window {
    /// The observed positions, oldest first.
    pub obs: [DVec2; OBSERVED],
    /// The positions to predict.
    pub future: [DVec2; PREDICTED],
    /// The nearest other walkers within [`NEIGHBOUR_RANGE_M`](pedrisk_systems::predict::NEIGHBOUR_RANGE_M) at the last
    /// observed position's time (the first `neighbour_count`, nearest first).
    pub neighbours: [Neighbour; NEIGHBOURS],
    /// How many of `neighbours` there are.
    pub neighbour_count: usize,
}

impl Window {
    /// A window with no neighbours.
    pub fn alone(obs: [DVec2; OBSERVED], future: [DVec2; PREDICTED]) -> Self {
        Self { obs, future, neighbours: [Neighbour::default(); NEIGHBOURS], neighbour_count: 0 }
    }

    /// Its neighbours.
    pub fn neighbours(&self) -> &[Neighbour] {
        &self.neighbours[..self.neighbour_count]
    }
}

/// A scene: its name and every window of its files.
#[derive(Clone, Debug)]
pub struct PredictScene {
    /// ETH, HOTEL, UNIV, ZARA1, ZARA2 or the file stem.
    pub name: String,
    /// Its windows, in file and track order.
    pub windows: Vec<Window>,
}

/// The benchmark's scene of a file stem.
pub fn scene_of(stem: &str) -> String {
    match stem {
        "seq_eth" => "ETH".into(),
        "seq_hotel" => "HOTEL".into(),
        "students001" | "students003" => "UNIV".into(),
        "zara01" => "ZARA1".into(),
        "zara02" => "ZARA2".into(),
        other => other.into(),
    }
}

/// A walker at time `t`: its position and its velocity over the step
/// before (as a tracker at 2.5 Hz would difference it); none unless the
/// segment covers that whole step.
fn walker_at(seg: &TrackSegment, t: f64) -> Option<Neighbour> {
    if !seg.covers(t) || !seg.covers(t - STEP_S) {
        return None;
    }
    let p = seg.sample(t).0;
    Some(Neighbour { p, v: (p - seg.sample(t - STEP_S).0) / STEP_S })
}

/// The walkers of `set` other than segment `own`'s at time `t`, nearest to
/// `at` first, within [`NEIGHBOUR_RANGE_M`](pedrisk_systems::predict::NEIGHBOUR_RANGE_M): each one's position at `t`
/// and its velocity over the step before (as a tracker at 2.5 Hz would
/// difference it; a walker seen for less than a step has none and is left
/// out).
fn neighbours_at(set: &TrajectorySet, own: usize, t: f64, at: DVec2) -> ([Neighbour; NEIGHBOURS], usize) {
    let mut near = Nearest::default();
    let id = set.segments[own].id;
    for seg in set.segments.iter().filter(|seg| seg.id != id) {
        if let Some(n) = walker_at(seg, t) {
            near.offer((n.p - at).length(), n);
        }
    }
    (near.0.map(|(_, n)| n), near.count())
}

/// Every window of a trajectory set, at 0.4 s.
pub fn windows(set: &TrajectorySet) -> Vec<Window> {
    let n = OBSERVED + PREDICTED;
    let mut out = Vec::new();
    for (own, seg) in set.segments.iter().enumerate() {
        let at_rate = (seg.dt - STEP_S).abs() < 1e-6;
        let points: Vec<DVec2> = if at_rate {
            seg.points.clone()
        } else {
            let steps = ((seg.t_end() - seg.t0) / STEP_S + 1e-9).floor() as usize + 1;
            (0..steps).map(|k| seg.sample(seg.t0 + k as f64 * STEP_S).0).collect()
        };
        for (start, w) in points.windows(n).enumerate() {
            let t_now = seg.t0 + (start + OBSERVED - 1) as f64 * STEP_S;
            let (neighbours, neighbour_count) = neighbours_at(set, own, t_now, w[OBSERVED - 1]);
            out.push(Window {
                obs: std::array::from_fn(|k| w[k]),
                future: std::array::from_fn(|k| w[OBSERVED + k]),
                neighbours,
                neighbour_count,
            });
        }
    }
    out
}

/// Objects farther than this from the wearer at the last observed time
/// give no relative window, m (the range the device tracks at).
pub const RELATIVE_RANGE_M: f64 = 8.0;

/// Every window of every object's path relative to every wearer of `set`
/// (its `users`, as `evaluate` picks them): the object's position minus
/// the wearer's at each of the 20 times, in the world's orientation (the
/// heading-fixed frame the risk model's histories are in), for objects
/// within [`RELATIVE_RANGE_M`] of the wearer at the last observed time.
/// The neighbours are the other walkers relative to the wearer (position
/// and velocity over the step before, minus the wearer's) and the wearer
/// itself at the origin, still: what the device sees, so a model fitted
/// on these windows learns how relative paths bend, the wearer's own
/// walk and the walkers' giving way to each other included.
pub fn relative_windows(set: &TrajectorySet) -> Vec<Window> {
    let n = OBSERVED + PREDICTED;
    let mut out = Vec::new();
    let mut others: Vec<(u32, Neighbour)> = Vec::new();
    for &u in &set.users {
        let wearer = &set.segments[u];
        let steps = ((wearer.t_end() - wearer.t0) / STEP_S + 1e-9).floor() as usize + 1;
        if steps < n {
            continue;
        }
        let at = |t: f64| wearer.sample(t).0;
        for start in 0..=steps - n {
            let t0 = wearer.t0 + start as f64 * STEP_S;
            let t_now = t0 + (OBSERVED - 1) as f64 * STEP_S;
            let t_last = t0 + (n - 1) as f64 * STEP_S;
            let Some(me) = walker_at(wearer, t_now) else { continue };
            others.clear();
            for seg in set.segments.iter().filter(|seg| seg.id != wearer.id) {
                if let Some(n) = walker_at(seg, t_now) {
                    others.push((seg.id, Neighbour { p: n.p - me.p, v: n.v - me.v }));
                }
            }
            for seg in &set.segments {
                if seg.id == wearer.id || !seg.covers(t0) || !seg.covers(t_last) {
                    continue;
                }
                let rel = |k: usize| {
                    let t = t0 + k as f64 * STEP_S;
                    seg.sample(t).0 - at(t)
                };
                let obs: [DVec2; OBSERVED] = std::array::from_fn(rel);
                let now = obs[OBSERVED - 1];
                if now.length() > RELATIVE_RANGE_M {
                    continue;
                }
                let mut near = Nearest::default();
                for (id, nb) in &others {
                    if *id != seg.id {
                        near.offer((nb.p - now).length(), *nb);
                    }
                }
                near.offer(now.length(), Neighbour::default());
                out.push(Window {
                    obs,
                    future: std::array::from_fn(|k| rel(OBSERVED + k)),
                    neighbours: near.0.map(|(_, nb)| nb),
                    neighbour_count: near.count(),
                });
            }
        }
    }
    out
}

/// Loads the files and groups their windows by scene (in order of first
/// appearance): each track's own windows, or with `relative` the windows
/// of [`relative_windows`].
pub fn load_scenes(files: &[PathBuf], relative: bool) -> Result<Vec<PredictScene>, EngineError> {
    let stems: Vec<String> =
        files.iter().map(|f| f.file_stem().map_or_else(String::new, |s| s.to_string_lossy().into_owned())).collect();
    let has_students003 = stems.iter().any(|s| s == "students003");
    let mut scenes: Vec<PredictScene> = Vec::new();
    for (file, stem) in files.iter().zip(&stems) {
        if stem == "students003_sgan" && has_students003 {
            eprintln!("predict: {} left out (the same pedestrians as students003)", file.display());
            continue;
        }
        let set = TrajectorySet::load(file)?;
        let w = if relative { relative_windows(&set) } else { windows(&set) };
        let name = scene_of(stem);
        match scenes.iter_mut().find(|s| s.name == name) {
            Some(s) => s.windows.extend(w),
            None => scenes.push(PredictScene { name, windows: w }),
        }
    }
    scenes.retain(|s| !s.windows.is_empty());
    Ok(scenes)
}

/// Which learned predictor: own history only, or with neighbours.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Design {
    /// [`features`]: the observed steps and a constant.
    History,
    /// [`social_features`]: those and the nearest neighbours.
    WithNeighbours,
}

impl Design {
    /// Features per window (the constant last).
    pub fn features(self) -> usize {
        match self {
            Design::History => FEATURES,
            Design::WithNeighbours => SOCIAL_FEATURES,
        }
    }

    /// A window's feature row (the first [`Design::features`] entries).
    pub fn row(self, w: &Window) -> [f64; SOCIAL_FEATURES] {
        match self {
            Design::History => {
                let mut r = [0.0; SOCIAL_FEATURES];
                r[..FEATURES].copy_from_slice(&features(&w.obs));
                r
            }
            Design::WithNeighbours => social_features(&w.obs, w.neighbours()),
        }
    }
}

/// XᵀX and XᵀY of windows, accumulated in f64.
struct NormalEquations {
    design: Design,
    xtx: Mat<f64>,
    xty: Mat<f64>,
}

fn normal_equations<'a>(design: Design, windows: impl Iterator<Item = &'a Window>) -> NormalEquations {
    let n = design.features();
    let mut xtx = Mat::<f64>::zeros(n, n);
    let mut xty = Mat::<f64>::zeros(n, OUTPUTS);
    for w in windows {
        let f = design.row(w);
        let t = targets(&w.obs, &w.future);
        for i in 0..n {
            for j in 0..n {
                xtx[(i, j)] += f[i] * f[j];
            }
            for o in 0..OUTPUTS {
                xty[(i, o)] += f[i] * t[o];
            }
        }
    }
    NormalEquations { design, xtx, xty }
}

/// Solves (XᵀX + λ·D)·W = XᵀY by Cholesky (D: identity but for the
/// constant feature, which is not shrunk).
fn solve_ridge(eq: &NormalEquations, lambda: f64) -> Result<LinearModel, EngineError> {
    let n = eq.design.features();
    let mut a = eq.xtx.clone();
    for i in 0..n - 1 {
        a[(i, i)] += lambda;
    }
    let par = Par::Seq;
    let mut mem = MemBuffer::new(llt::factor::cholesky_in_place_scratch::<f64>(n, par, Default::default()));
    llt::factor::cholesky_in_place(a.as_mut(), Default::default(), par, MemStack::new(&mut mem), Default::default())
        .map_err(|_| {
            EngineError::Usage(
                "predict: the training windows do not determine the model (too few or degenerate)".into(),
            )
        })?;
    let mut w = eq.xty.clone();
    let mut mem = MemBuffer::new(llt::solve::solve_in_place_scratch::<f64>(n, OUTPUTS, par));
    llt::solve::solve_in_place(a.as_ref(), w.as_mut(), par, MemStack::new(&mut mem));
    let mut weights = vec![0.0; n * OUTPUTS];
    for i in 0..n {
        for o in 0..OUTPUTS {
            weights[i * OUTPUTS + o] = w[(i, o)];
        }
    }
    if weights.iter().any(|v| !v.is_finite()) {
        return Err(EngineError::Usage("predict: the ridge fit is not finite".into()));
    }
    Ok(LinearModel { weights })
}

/// Fits the learned predictor on `train` with a given λ.
pub fn fit(design: Design, train: &[&Window], lambda: f64) -> Result<LinearModel, EngineError> {
    solve_ridge(&normal_equations(design, train.iter().copied()), lambda)
}

/// Mean ADE and FDE of `predictor` over `windows`.
pub fn score<'a>(predictor: &Predictor, windows: impl IntoIterator<Item = &'a Window>) -> (f64, f64, usize) {
    let (mut ade, mut fde, mut n) = (0.0, 0.0, 0);
    for w in windows {
        let (a, f) = displacement_errors(&predictor.predict_among(&w.obs, w.neighbours()), &w.future);
        ade += a;
        fde += f;
        n += 1;
    }
    if n == 0 { (f64::NAN, f64::NAN, 0) } else { (ade / n as f64, fde / n as f64, n) }
}

/// Every window of the scenes other than `held_out`.
fn training_windows(scenes: &[PredictScene], held_out: usize) -> Vec<&Window> {
    scenes.iter().enumerate().filter(|(i, _)| *i != held_out).flat_map(|(_, s)| s.windows.iter()).collect()
}

/// The learned predictor for held-out scene `held_out`: λ chosen on every
/// fifth training window by ADE, then refitted on all training windows.
pub fn fit_leave_one_out(
    design: Design,
    scenes: &[PredictScene],
    held_out: usize,
) -> Result<(LinearModel, f64), EngineError> {
    let train = training_windows(scenes, held_out);
    let fit_part: Vec<&Window> =
        train.iter().copied().enumerate().filter(|(i, _)| i % 5 != 4).map(|(_, w)| w).collect();
    let val_part: Vec<&Window> =
        train.iter().copied().enumerate().filter(|(i, _)| i % 5 == 4).map(|(_, w)| w).collect();
    let eq = normal_equations(design, fit_part.iter().copied());
    let mut best = (f64::INFINITY, LAMBDA_GRID[0]);
    for &lambda in &LAMBDA_GRID {
        let model = solve_ridge(&eq, lambda)?;
        let (ade, _, _) = score(&Predictor::Learned(model), val_part.iter().copied());
        if ade < best.0 {
            best = (ade, lambda);
        }
    }
    Ok((fit(design, &train, best.1)?, best.1))
}

/// The `format` of a learned-predictor file.
pub const MODEL_FORMAT: &str = "pedrisk learned predictor 1";

/// A learned predictor as `predict --save-model` writes it.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ModelFile {
    /// [`MODEL_FORMAT`].
    pub format: String,
    /// The ridge strength chosen.
    pub lambda: f64,
    /// The scenes it was fitted on.
    pub trained_on: Vec<String>,
    /// Fitted on paths relative to each wearer (`predict --relative`).
    #[serde(default)]
    pub relative: bool,
    /// The weights (`FEATURES` × `OUTPUTS`, or `SOCIAL_FEATURES` ×
    /// `OUTPUTS` with neighbours, row-major).
    #[serde(flatten)]
    pub model: LinearModel,
}

/// Reads a learned predictor written by `predict --save-model`, checking
/// its format, size and values.
pub fn load_model(path: &Path) -> Result<ModelFile, EngineError> {
    let what = "learned predictor";
    let text = pedrisk_scenes::input::read_text(path, what, pedrisk_scenes::input::MAX_CONFIG_BYTES)?;
    let bad = |msg: String| EngineError::Usage(format!("{}: {msg}", path.display()));
    let file: ModelFile = serde_json::from_str(&text).map_err(|e| bad(format!("not a {what} file: {e}")))?;
    if file.format != MODEL_FORMAT {
        return Err(bad(format!("format {:?}, expected {MODEL_FORMAT:?}", file.format)));
    }
    if !file.model.is_valid() {
        return Err(bad(format!(
            "needs {} finite weights ({FEATURES} features × {OUTPUTS} outputs; {} with neighbours), has {}",
            FEATURES * OUTPUTS,
            SOCIAL_FEATURES * OUTPUTS,
            file.model.weights.len()
        )));
    }
    Ok(file)
}

/// The table's predictors, in column order.
pub const COLUMNS: [&str; 4] = ["constant velocity", "constant turn", "learned (ridge)", "learned + neighbours"];

/// One row of the table.
#[derive(Clone, Debug)]
pub struct PredictRow {
    pub scene: String,
    pub windows: usize,
    /// (ADE, FDE) of the [`COLUMNS`].
    pub errors: [(f64, f64); 4],
    /// λ of the learned predictors (history only, with neighbours).
    pub lambda: [f64; 2],
    /// γ of the turn predictor.
    pub damping: f64,
}

/// The turn predictor's damping for held-out scene `held_out`: the grid
/// point with the lowest ADE on the other scenes' windows.
pub fn choose_damping(scenes: &[PredictScene], held_out: usize) -> f64 {
    let train = training_windows(scenes, held_out);
    let mut best = (f64::INFINITY, 1.0);
    for &damping in &DAMPING_GRID {
        let (ade, _, _) = score(&Predictor::ConstantTurn { damping }, train.iter().copied());
        if ade < best.0 {
            best = (ade, damping);
        }
    }
    best.1
}

/// Runs `predict` and returns what it prints.
pub fn predict(args: &PredictArgs) -> Result<String, EngineError> {
    if args.neighbours && args.save_model.is_none() {
        return Err(EngineError::Usage("predict: --neighbours chooses the model --save-model writes".into()));
    }
    let paths = if args.trajectories.is_empty() {
        let d = crate::inputs::shared_data_dir(&Path::new(env!("CARGO_MANIFEST_DIR")).join("..")).join("pedestrians");
        if !d.is_dir() {
            return Err(EngineError::Usage(format!(
                "predict: no --trajectories given and {} is not there",
                d.display()
            )));
        }
        vec![d]
    } else {
        args.trajectories.clone()
    };
    let files = crate::inputs::trajectory_files(&paths)?;
    let scenes = load_scenes(&files, args.relative)?;
    if scenes.len() < 2 {
        return Err(EngineError::Usage(
            "predict: leave-one-scene-out needs windows from at least two scenes (files of 20+ positions at 0.4 s)"
                .into(),
        ));
    }
    let workers = crate::batch::worker_pool(args.run.threads)?;
    let rows: Vec<PredictRow> = workers.install(|| {
        (0..scenes.len())
            .into_par_iter()
            .map(|i| {
                let (model, lambda) = fit_leave_one_out(Design::History, &scenes, i)?;
                let (social, lambda_social) = fit_leave_one_out(Design::WithNeighbours, &scenes, i)?;
                let damping = choose_damping(&scenes, i);
                let w = &scenes[i].windows;
                let errors = [
                    Predictor::ConstantVelocity,
                    Predictor::ConstantTurn { damping },
                    Predictor::Learned(model),
                    Predictor::Learned(social),
                ]
                .map(|p| {
                    let (a, f, _) = score(&p, w);
                    (a, f)
                });
                Ok(PredictRow {
                    scene: scenes[i].name.clone(),
                    windows: w.len(),
                    errors,
                    lambda: [lambda, lambda_social],
                    damping,
                })
            })
            .collect::<Result<_, EngineError>>()
    })?;
    let mut text = String::new();
    if args.relative {
        text.push_str("paths relative to each wearer (objects within 8 m), not the benchmark's own paths\n");
    }
    text.push_str(&render(&rows));
    if let Some(path) = &args.save_model {
        let design = if args.neighbours { Design::WithNeighbours } else { Design::History };
        let (model, lambda) = fit_leave_one_out(design, &scenes, usize::MAX)?;
        let names: Vec<&str> = scenes.iter().map(|s| s.name.as_str()).collect();
        let file = ModelFile {
            format: MODEL_FORMAT.into(),
            lambda,
            trained_on: names.iter().map(|n| n.to_string()).collect(),
            relative: args.relative,
            model,
        };
        let json = serde_json::to_string_pretty(&file).map_err(|e| EngineError::Usage(format!("predict: {e}")))?;
        crate::optimize::write_atomic(path, json.as_bytes())?;
        text.push_str(&format!(
            "learned predictor{}{} fitted on {} (λ = {lambda}) written to {}\n",
            if args.neighbours { " with neighbours" } else { "" },
            if args.relative { " on relative paths" } else { "" },
            names.join(", "),
            path.display()
        ));
    }
    if let Some(out) = &args.out {
        let mut csv = String::from("scene,predictor,windows,ade_m,fde_m\n");
        let names = ["constant_velocity", "constant_turn", "learned", "learned_neighbours"];
        for r in &rows {
            for (name, (a, f)) in names.iter().zip(r.errors) {
                csv.push_str(&format!("{},{name},{},{a:.6},{f:.6}\n", r.scene, r.windows));
            }
        }
        crate::optimize::write_atomic(out, csv.as_bytes())?;
    }
    Ok(text)
}

/// The table: per scene and averaged over scenes (each scene counts once).
pub fn render(rows: &[PredictRow]) -> String {
    let mut s = String::from(
        "ADE / FDE, m (8 observed, 12 predicted at 2.5 Hz; learned and turn damping: fitted on the other scenes)\n",
    );
    s.push_str(&format!("scene  | windows | {} | λ | λ (neighbours) | γ\n", COLUMNS.join(" | ")));
    for r in rows {
        s.push_str(&format!("{:6} | {:7} |", r.scene, r.windows));
        for (a, f) in r.errors {
            s.push_str(&format!("  {a:.3} / {f:.3}  |"));
        }
        s.push_str(&format!(" {} | {} | {}\n", r.lambda[0], r.lambda[1], r.damping));
    }
    let n = rows.len().max(1) as f64;
    s.push_str(&format!("{:6} | {:7} |", "mean", rows.iter().map(|r| r.windows).sum::<usize>()));
    for k in 0..COLUMNS.len() {
        let a = rows.iter().map(|r| r.errors[k].0).sum::<f64>() / n;
        let f = rows.iter().map(|r| r.errors[k].1).sum::<f64>() / n;
        s.push_str(&format!("  {a:.3} / {f:.3}  |"));
    }
    s.push('\n');
    s
}

#[cfg(test)]
mod tests {
    use super::*;
    use pedrisk_systems::predict::NEIGHBOUR_RANGE_M;
    use rand::{Rng, SeedableRng};

    /// Windows of noisy walkers that curve gently.
    fn synthetic(seed: u64, n: usize) -> Vec<Window> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                let speed = rng.random_range(0.5..1.8) * STEP_S;
                let turn = rng.random_range(-0.08..0.08);
                let mut h: f64 = rng.random_range(0.0..std::f64::consts::TAU);
                let mut p = DVec2::new(rng.random_range(-5.0..5.0), rng.random_range(-5.0..5.0));
                let pts: Vec<DVec2> = (0..OBSERVED + PREDICTED)
                    .map(|_| {
                        h += turn;
                        p += DVec2::from_angle(h) * speed;
                        p + DVec2::new(rng.random_range(-0.02..0.02), rng.random_range(-0.02..0.02))
                    })
                    .collect();
                Window::alone(std::array::from_fn(|k| pts[k]), std::array::from_fn(|k| pts[OBSERVED + k]))
            })
            .collect()
    }

    /// The least-squares reference: modified Gram–Schmidt QR of the
    /// stacked [X; √λ·D] and back substitution, independent of the normal
    /// equations and of faer.
    fn reference(design: Design, windows: &[Window], lambda: f64) -> Vec<f64> {
        let n = design.features();
        let mut rows: Vec<[f64; SOCIAL_FEATURES]> = windows.iter().map(|w| design.row(w)).collect();
        let mut ys: Vec<[f64; OUTPUTS]> = windows.iter().map(|w| targets(&w.obs, &w.future)).collect();
        for i in 0..n - 1 {
            let mut r = [0.0; SOCIAL_FEATURES];
            r[i] = lambda.sqrt();
            rows.push(r);
            ys.push([0.0; OUTPUTS]);
        }
        let m = rows.len();
        let mut q: Vec<Vec<f64>> = (0..n).map(|j| (0..m).map(|i| rows[i][j]).collect()).collect();
        let mut r = [[0.0; SOCIAL_FEATURES]; SOCIAL_FEATURES];
        for j in 0..n {
            for k in 0..j {
                let d: f64 = (0..m).map(|i| q[k][i] * q[j][i]).sum();
                r[k][j] = d;
                let (head, tail) = q.split_at_mut(j);
                for (x, y) in tail[0].iter_mut().zip(&head[k]) {
                    *x -= d * y;
                }
            }
            let norm = (0..m).map(|i| q[j][i] * q[j][i]).sum::<f64>().sqrt();
            r[j][j] = norm;
            for x in &mut q[j] {
                *x /= norm;
            }
        }
        let mut w = vec![0.0; n * OUTPUTS];
        for o in 0..OUTPUTS {
            let qty: Vec<f64> = (0..n).map(|j| (0..m).map(|i| q[j][i] * ys[i][o]).sum()).collect();
            for j in (0..n).rev() {
                let s: f64 = (j + 1..n).map(|k| r[j][k] * w[k * OUTPUTS + o]).sum();
                w[j * OUTPUTS + o] = (qty[j] - s) / r[j][j];
            }
        }
        w
    }

    /// `synthetic` windows with one or two walkers placed near each
    /// (some farther than the range), so every neighbour feature varies.
    fn with_neighbours(seed: u64, n: usize) -> Vec<Window> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        synthetic(seed + 100, n)
            .into_iter()
            .map(|mut w| {
                let now = w.obs[OBSERVED - 1];
                w.neighbour_count = rng.random_range(0..=NEIGHBOURS);
                for k in 0..w.neighbour_count {
                    let off =
                        DVec2::from_angle(rng.random_range(0.0..std::f64::consts::TAU)) * rng.random_range(0.3..7.0);
                    let v = DVec2::new(rng.random_range(-1.5..1.5), rng.random_range(-1.5..1.5));
                    w.neighbours[k] = Neighbour { p: now + off, v };
                }
                w
            })
            .collect()
    }

    #[test]
    fn ridge_fit_equals_reference_least_squares() {
        for (design, windows) in
            [(Design::History, synthetic(1, 400)), (Design::WithNeighbours, with_neighbours(1, 600))]
        {
            let refs: Vec<&Window> = windows.iter().collect();
            for lambda in [0.0, 0.5] {
                let model = fit(design, &refs, lambda).unwrap();
                assert_eq!(model.weights.len(), design.features() * OUTPUTS);
                assert_eq!(model.reads_neighbours(), design == Design::WithNeighbours);
                let want = reference(design, &windows, lambda);
                let scale = want.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                for (a, b) in model.weights.iter().zip(&want) {
                    assert!((a - b).abs() <= 1e-9 * scale.max(1.0), "{design:?}, λ = {lambda}: {a} vs {b}");
                }
            }
        }
    }

    /// A walker's position (x, y), m, at time t, s.
    type Walk = fn(f64) -> (f64, f64);

    /// A trajectory file of walkers with ids 1, 2, … on these walks, 30
    /// samples at 2.5 Hz.
    fn walkers(paths: &[Walk]) -> TrajectorySet {
        let mut csv = String::from("t_s,id,x_m,y_m\n");
        for k in 0..30 {
            let t = k as f64 * STEP_S;
            for (id, path) in paths.iter().enumerate() {
                let (x, y) = path(t);
                csv.push_str(&format!("{t:.1},{},{x:.3},{y:.3}\n", id + 1));
            }
        }
        TrajectorySet::parse("mem", "walkers", &csv).unwrap()
    }

    /// Two walkers of a file meet: each window's neighbour is the other
    /// one, at its position then and with its velocity over the step
    /// before; a third walker 10 m away is out of range.
    #[test]
    fn windows_carry_the_other_walkers_at_the_window_s_time() {
        let set = walkers(&[|t| (1.2 * t, 0.0), |t| (15.0 - 0.8 * t, 1.5), |t| (1.2 * t, 11.5)]);
        let w = windows(&set);
        assert_eq!(w.len(), 3 * (30 - OBSERVED - PREDICTED + 1));
        let mut seen = 0;
        for win in &w {
            let now = win.obs[OBSERVED - 1];
            for n in win.neighbours() {
                assert!((n.p - now).length() <= NEIGHBOUR_RANGE_M);
                assert!((n.p.y - now.y).abs() == 1.5, "the walker 10 m away is not a neighbour: {n:?} at {now:?}");
                let want_v = if n.p.y == 1.5 { DVec2::new(-0.8, 0.0) } else { DVec2::new(1.2, 0.0) };
                assert!((n.v - want_v).length() < 1e-9, "{n:?}");
                seen += 1;
            }
            assert!(win.neighbour_count <= 1);
        }
        assert!(seen > 0, "the two walkers never met within range");
    }

    #[test]
    fn learned_beats_constant_velocity_on_curving_walkers() {
        let train = synthetic(2, 2000);
        let test = synthetic(3, 500);
        let model = fit(Design::History, &train.iter().collect::<Vec<_>>(), 1e-3).unwrap();
        let (cv, _, _) = score(&Predictor::ConstantVelocity, &test);
        let (learned, _, _) = score(&Predictor::Learned(model), &test);
        assert!(learned < cv, "learned ADE {learned} vs constant velocity {cv}");
    }

    /// A wearer walking past a person standing still and a walker who
    /// walks beside the wearer: the relative windows are the differences
    /// of the paths, the wearer is a neighbour at the origin, still, and
    /// the other walker's relative velocity is its velocity minus the
    /// wearer's; people beyond 8 m give no window.
    #[test]
    fn relative_windows_are_what_the_wearer_sees() {
        let set = walkers(&[|t| (1.2 * t, 0.0), |_| (9.0, 1.0), |t| (1.0 + t, -2.0), |_| (0.0, 40.0)]);
        let wearers: Vec<u32> = set.users.iter().map(|&u| set.segments[u].id).collect();
        assert_eq!(wearers, [1, 3], "the two walkers are the wearers");
        let w = relative_windows(&set);
        assert!(!w.is_empty());
        let (mut standing, mut beside) = (0, 0);
        for win in &w {
            let now = win.obs[OBSERVED - 1];
            assert!(now.length() <= RELATIVE_RANGE_M, "{now:?}");
            // The wearer is among the neighbours (within their range), at the origin and still.
            let wearer = win.neighbours().iter().any(|n| n.p == DVec2::ZERO && n.v == DVec2::ZERO);
            assert_eq!(wearer, now.length() <= NEIGHBOUR_RANGE_M, "{win:?}");
            if (now.y - 1.0).abs() < 1e-9 {
                // The standing person seen by wearer 1: it comes at −1.2 m/s.
                standing += 1;
                for k in 1..OBSERVED {
                    assert!((win.obs[k] - win.obs[k - 1] - DVec2::new(-1.2 * STEP_S, 0.0)).length() < 1e-9);
                }
                // Walker 3, once within 6 m of the standing person.
                if let Some(walker) = win.neighbours().iter().find(|n| n.p != DVec2::ZERO) {
                    assert!((walker.v - DVec2::new(-0.2, 0.0)).length() < 1e-9, "{walker:?}");
                    assert!((walker.p.y + 2.0).abs() < 1e-9);
                    beside += 1;
                }
            }
        }
        assert!(standing > 0 && beside > 0, "{standing} {beside}");
    }

    #[test]
    fn scenes_follow_the_benchmark_names() {
        assert_eq!(scene_of("seq_eth"), "ETH");
        assert_eq!(scene_of("students001"), "UNIV");
        assert_eq!(scene_of("students003"), "UNIV");
        assert_eq!(scene_of("zara02"), "ZARA2");
        assert_eq!(scene_of("mine"), "mine");
    }
}
