//! The paper's analyses as commands: robustness to noise on the object
//! states (`pedrisk noise`) and which risk parameters matter (`pedrisk
//! correlate`). Both write CSV and figures (PNG and SVG), show progress,
//! and on Ctrl-C finish the step they are in and write what is done.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;

use clap::Args;
use pedrisk_components::{Method, Variant};
use pedrisk_plugins::{StateNoise, VelocitySource};
use pedrisk_scenes::trajectories::TrajectorySet;
use pedrisk_scenes::{Episode, Scene, catalogue};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::config::Config;
use crate::error::EngineError;
use crate::experiment::{EpisodeSource, RunOptions, pool, run_batch};
use crate::optimize::{Gene, apply, capture, interrupt_flag, risk_genes, score, write_atomic};
use crate::plot::{BandPlot, Curve, Heatmap, band_plot, heatmap};
use crate::summary::{RunIdentity, Shard, Summary, SweepCell, SweepPlan};

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum NoiseKind {
    /// Gaussian noise on each position coordinate, σ from 0 to 0.5 m.
    Position,
    /// Id swaps between objects, probability per object and frame from 0 to 0.2.
    Idswap,
}

#[derive(Args, Debug)]
pub struct NoiseArgs {
    /// `position` (Gaussian noise on each coordinate) or `idswap` (id swaps between objects).
    #[arg(long, value_enum)]
    pub kind: NoiseKind,
    /// Repetitions (seeds) per level.
    #[arg(long, default_value_t = 30)]
    pub reps: u64,
    /// Noise levels, evenly spaced from 0 to the maximum (0.5 m or 0.2).
    #[arg(long, default_value_t = 11)]
    pub levels: usize,
    /// Real trajectory files or directories (default: the shared data's pedestrians, when present).
    #[arg(long, value_name = "PATH", num_args = 1..)]
    pub trajectories: Vec<PathBuf>,
    /// Leave the real trajectories out.
    #[arg(long)]
    pub no_real: bool,
    /// Wearers taken from the real trajectories, evenly through them.
    #[arg(long, default_value_t = 60)]
    pub real_sample: usize,
    /// Directory for noise_<kind>.csv, noise_<kind>_runs.csv and the plots.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Give the noisy positions to the device's tracker instead of differencing them (the paper's protocol, the default); position noise only.
    #[arg(long)]
    pub tracker: bool,
    #[command(flatten)]
    pub run: crate::batch::RunSetup,
    /// Run only shard K of N of the sweep's (dataset, level, seed) cells, or `auto` from an array job's environment; the shard writes DIR/summary.json and `pedrisk merge` writes the CSVs and plots.
    #[arg(long, value_name = "K/N")]
    pub shard: Option<String>,
}

/// A dataset of the noise sweep: named episodes built on demand.
struct Dataset {
    name: String,
    scenes: Vec<Scene>,
    real: Vec<(usize, usize)>,
    sets: Vec<TrajectorySet>,
}

impl Dataset {
    fn len(&self) -> usize {
        self.scenes.len() + self.real.len()
    }

    fn episode(&self, i: usize) -> Episode {
        if i < self.scenes.len() {
            Episode::from_scene(&self.scenes[i])
        } else {
            let (s, k) = self.real[i - self.scenes.len()];
            self.sets[s].episode(k)
        }
    }
}

const VARIANTS: [Variant; 2] = [Variant::Plain, Variant::Hysteresis];

/// One seed's IoU (%) per method (Table I order) and variant (plain, hysteresis).
type RepScores = [[f64; 2]; 3];

fn mean_std(v: &[f64]) -> (f64, f64) {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = if v.len() > 1 { v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0) } else { 0.0 };
    (mean, var.sqrt())
}

pub fn noise(args: &NoiseArgs) -> Result<String, EngineError> {
    if args.reps == 0 || args.reps > 10_000 || args.levels < 2 || args.levels > 1000 {
        return Err(EngineError::Usage("--reps must be 1–10000 and --levels 2–1000".into()));
    }
    if args.tracker && args.kind == NoiseKind::Idswap {
        return Err(EngineError::Usage("--tracker assigns its own ids, so it cannot be given id swaps".into()));
    }
    let config = Config::load_or_default(args.run.config.as_deref())?;
    let (max, unit, label, what_noise) = match args.kind {
        NoiseKind::Position => (0.5, "position", "position noise σ (m)", "position noise"),
        NoiseKind::Idswap => (0.2, "idswap", "id-swap probability per object and frame", "id swaps"),
    };
    let mut datasets = vec![Dataset {
        name: "scenes".into(),
        scenes: catalogue::builtin_scenes()?,
        real: Vec::new(),
        sets: Vec::new(),
    }];
    if !args.no_real {
        let paths = if args.trajectories.is_empty() {
            let d = crate::inputs::shared_data_dir(&std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(".."))
                .join("pedestrians");
            if d.is_dir() { vec![d] } else { Vec::new() }
        } else {
            args.trajectories.clone()
        };
        if !paths.is_empty() {
            let sets: Vec<TrajectorySet> = crate::inputs::trajectory_files(&paths)?
                .iter()
                .map(|f| TrajectorySet::load(f))
                .collect::<Result<_, _>>()?;
            let all: Vec<(usize, usize)> =
                sets.iter().enumerate().flat_map(|(s, set)| (0..set.users.len()).map(move |k| (s, k))).collect();
            let step = all.len().div_ceil(args.real_sample.max(1)).max(1);
            let real: Vec<_> = all.into_iter().step_by(step).collect();
            datasets.push(Dataset { name: "real".into(), scenes: Vec::new(), real, sets });
        } else {
            eprintln!("noise: no real trajectories found (give --trajectories, or --no-real); scenes only");
        }
    }
    let levels: Vec<f64> = (0..args.levels).map(|i| max * i as f64 / (args.levels - 1) as f64).collect();
    let shard = args.shard.as_deref().map(Shard::parse).transpose()?;
    let reps = args.reps as usize;
    // Work units: (dataset, level, seed) in the unsharded loop order.
    let unit_of = |d: usize, l: usize, rep: usize| (d * levels.len() + l) * reps + rep;
    let plan = SweepPlan {
        unit: unit.into(),
        x_label: label.into(),
        what_noise: what_noise.into(),
        levels: levels.clone(),
        reps: args.reps,
        datasets: datasets
            .iter()
            .map(|data| {
                let what = if data.name == "scenes" {
                    format!("{} built-in scenes", data.scenes.len())
                } else {
                    format!("{} real wearers (ETH/UCY, CITR)", data.real.len())
                };
                (data.name.clone(), what)
            })
            .collect(),
    };
    let mut summary = Summary::begin(RunIdentity {
        command: "noise",
        inputs: datasets.iter().map(|d| format!("{} ({} episodes)", d.name, d.len())).collect(),
        settings: crate::summary::settings(&[
            ("kind", serde_json::json!(unit)),
            ("reps", serde_json::json!(args.reps)),
            ("levels", serde_json::json!(args.levels)),
            ("real_sample", serde_json::json!(args.real_sample)),
            ("tracker", serde_json::json!(args.tracker)),
        ]),
        config: &config,
        noise: serde_json::Value::Null,
        units: datasets.len() * levels.len() * reps,
        shard,
    });
    summary.sweep = Some(plan);
    let workers = crate::batch::worker_pool(args.run.threads)?;
    let stop = interrupt_flag();
    let bar = crate::batch::progress_bar(
        (levels.len() * datasets.len()) as u64,
        "noise level {pos}/{len} [{bar:30}] {eta} left",
    );
    let mut cells: Vec<SweepCell> = Vec::new();
    workers.install(|| -> Result<(), EngineError> {
        for (d, data) in datasets.iter().enumerate() {
            for (l, &level) in levels.iter().enumerate() {
                if stop.load(Ordering::Relaxed) {
                    return Ok(());
                }
                let owned: Vec<usize> =
                    (0..reps).filter(|&rep| crate::summary::owns(shard, unit_of(d, l, rep))).collect();
                let done: Vec<SweepCell> = owned
                    .into_par_iter()
                    .map(|rep| {
                        let noise = StateNoise {
                            position_sigma_m: if args.kind == NoiseKind::Position { level } else { 0.0 },
                            id_swap_p: if args.kind == NoiseKind::Idswap { level } else { 0.0 },
                            seed: rep as u64,
                            velocity: match (level > 0.0, args.tracker) {
                                (false, _) => VelocitySource::Truth,
                                (true, true) => VelocitySource::Tracker,
                                (true, false) => VelocitySource::Differenced,
                            },
                        };
                        let opts = RunOptions { noise, experiment: 1, ..Default::default() };
                        let results =
                            run_batch(&config, data.len(), |i| Ok(EpisodeSource::Truth(data.episode(i))), &opts)?;
                        Ok(SweepCell { unit: unit_of(d, l, rep), dataset: d, level: l, rep, scores: pool(&results) })
                    })
                    .collect::<Result<_, EngineError>>()?;
                cells.extend(done);
                bar.inc(1);
            }
        }
        Ok(())
    })?;
    bar.finish_and_clear();
    let interrupted = stop.load(Ordering::Relaxed);
    summary.cells = cells;
    if let Some(s) = shard {
        std::fs::create_dir_all(&args.out).map_err(|e| EngineError::Output(format!("{}: {e}", args.out.display())))?;
        summary.write(&args.out)?;
        return Ok(format!(
            "shard {}/{}: {} of {} cells{}; wrote {} (pedrisk merge pools the shards into the CSVs and plots)\n",
            s.index,
            s.count,
            summary.cells.len(),
            crate::summary::units_of(shard, summary.units).len(),
            if interrupted { " (interrupted)" } else { "" },
            args.out.join(crate::summary::SUMMARY_FILE).display()
        ));
    }
    write_sweep(&args.out, &summary, interrupted)
}

/// Writes a sweep's noise_<kind>.csv, noise_<kind>_runs.csv and plots from
/// its cells (the unsharded run and `pedrisk merge` both end here).
pub fn write_sweep(out: &Path, summary: &Summary, interrupted: bool) -> Result<String, EngineError> {
    let Some(plan) = &summary.sweep else {
        return Err(EngineError::Usage("not a noise sweep's summary".into()));
    };
    let unit = &plan.unit;
    let levels = &plan.levels;
    // (dataset, level index) → per rep, per method and variant, IoU, in loop order.
    let mut runs: Vec<(usize, usize, Vec<RepScores>)> = Vec::new();
    for c in &summary.cells {
        let scores = Method::ALL.map(|m| VARIANTS.map(|v| c.scores.get(m, v).iou() * 100.0));
        match runs.last_mut() {
            Some((d, l, reps)) if *d == c.dataset && *l == c.level => reps.push(scores),
            _ => runs.push((c.dataset, c.level, vec![scores])),
        }
    }

    let mut summary_csv = String::from("dataset,kind,level,method,variant,mean_iou,std_iou,reps\n");
    let mut raw = String::from("dataset,kind,level,rep,method,variant,iou\n");
    for (d, l, reps) in &runs {
        for (mi, m) in Method::ALL.iter().enumerate() {
            for (vi, v) in VARIANTS.iter().enumerate() {
                let vals: Vec<f64> = reps.iter().map(|r| r[mi][vi]).collect();
                let (mean, std) = mean_std(&vals);
                let (name, level) = (&plan.datasets[*d].0, levels[*l]);
                let _ = writeln!(
                    summary_csv,
                    "{name},{unit},{level},{},{},{mean:.6},{std:.6},{}",
                    m.as_str(),
                    v.as_str(),
                    vals.len()
                );
                for (rep, x) in vals.iter().enumerate() {
                    let _ = writeln!(raw, "{name},{unit},{level},{rep},{},{},{x:.6}", m.as_str(), v.as_str());
                }
            }
        }
    }
    write_atomic(&out.join(format!("noise_{unit}.csv")), summary_csv.as_bytes())?;
    write_atomic(&out.join(format!("noise_{unit}_runs.csv")), raw.as_bytes())?;
    let mut text = String::new();
    for (d, (name, what)) in plan.datasets.iter().enumerate() {
        let mut curves = Vec::new();
        for (mi, m) in Method::ALL.iter().enumerate() {
            for (vi, v) in VARIANTS.iter().enumerate() {
                let points: Vec<(f64, f64, f64)> = runs
                    .iter()
                    .filter(|(dd, ..)| *dd == d)
                    .map(|(_, l, reps)| {
                        let vals: Vec<f64> = reps.iter().map(|r| r[mi][vi]).collect();
                        let (mean, std) = mean_std(&vals);
                        (levels[*l], mean, std)
                    })
                    .collect();
                if points.is_empty() {
                    continue;
                }
                curves.push(Curve {
                    name: format!("{} {}", m.as_str(), v.as_str()),
                    colour: mi,
                    dashed: *v == Variant::Hysteresis,
                    points,
                });
            }
        }
        if curves.is_empty() {
            continue;
        }
        let plot = BandPlot {
            title: format!("Warning IoU under {}: {what}, {} seeds per level", plan.what_noise, plan.reps),
            x_label: plan.x_label.clone(),
            y_label: "warning IoU (%), mean ± 1 s.d.".into(),
            curves,
        };
        let stem = out.join(format!("noise_{unit}_{name}"));
        band_plot(&stem, &plot)?;
        let _ = writeln!(text, "{name}: {}.png and .svg", stem.display());
    }
    let _ = writeln!(
        text,
        "wrote {} and noise_{unit}_runs.csv{}",
        out.join(format!("noise_{unit}.csv")).display(),
        if interrupted { " (interrupted: the levels done so far)" } else { "" }
    );
    Ok(text)
}

#[derive(Args, Debug)]
pub struct CorrelateArgs {
    /// Parameter samples.
    #[arg(long, default_value_t = 200)]
    pub samples: usize,
    #[command(flatten)]
    pub random: crate::batch::Seed,
    /// The variant whose risk IoU is measured.
    #[arg(long, value_enum, default_value_t = crate::optimize::VariantArg::Plain)]
    pub variant: crate::optimize::VariantArg,
    /// Directory for correlate_samples.csv, spearman.csv and the heatmap.
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    #[command(flatten)]
    pub run: crate::batch::RunSetup,
}

/// Ranks with ties averaged (1-based), as scipy's `rankdata`.
pub fn ranks(v: &[f64]) -> Vec<f64> {
    let mut idx: Vec<usize> = (0..v.len()).collect();
    idx.sort_by(|&a, &b| v[a].total_cmp(&v[b]));
    let mut r = vec![0.0; v.len()];
    let mut i = 0;
    while i < idx.len() {
        let mut j = i;
        while j + 1 < idx.len() && v[idx[j + 1]] == v[idx[i]] {
            j += 1;
        }
        let avg = (i + j) as f64 / 2.0 + 1.0;
        for &k in &idx[i..=j] {
            r[k] = avg;
        }
        i = j + 1;
    }
    r
}

fn pearson(a: &[f64], b: &[f64]) -> f64 {
    let n = a.len() as f64;
    let (ma, mb) = (a.iter().sum::<f64>() / n, b.iter().sum::<f64>() / n);
    let (mut sab, mut saa, mut sbb) = (0.0, 0.0, 0.0);
    for (x, y) in a.iter().zip(b) {
        sab += (x - ma) * (y - mb);
        saa += (x - ma) * (x - ma);
        sbb += (y - mb) * (y - mb);
    }
    if saa == 0.0 || sbb == 0.0 { f64::NAN } else { sab / (saa * sbb).sqrt() }
}

/// Spearman's ρ between every pair of columns.
pub fn spearman(columns: &[Vec<f64>]) -> Vec<Vec<f64>> {
    let r: Vec<Vec<f64>> = columns.iter().map(|c| ranks(c)).collect();
    (0..r.len()).map(|i| (0..r.len()).map(|j| pearson(&r[i], &r[j])).collect()).collect()
}

pub fn correlate(args: &CorrelateArgs) -> Result<String, EngineError> {
    if !(3..=100_000).contains(&args.samples) {
        return Err(EngineError::Usage(format!("--samples must be 3–100000, got {}", args.samples)));
    }
    let variant = Variant::from(args.variant);
    if variant == Variant::Jpdaf {
        return Err(EngineError::Usage("correlate runs on experiment 1: --variant plain or hysteresis".into()));
    }
    let base = Config::load_or_default(args.run.config.as_deref())?;
    let genes: Vec<Gene> = risk_genes();
    let mut rng = ChaCha8Rng::seed_from_u64(args.random.seed);
    let samples: Vec<Vec<f64>> =
        (0..args.samples).map(|_| genes.iter().map(|_| rng.random::<f64>()).collect()).collect();
    let workers = crate::batch::worker_pool(args.run.threads)?;
    let stop = interrupt_flag();
    let bar = crate::batch::progress_bar(args.samples as u64, "sample {pos}/{len} [{bar:30}] {eta} left");
    let scored: Vec<(Vec<f64>, f64)> = workers.install(|| -> Result<_, EngineError> {
        let scenes = capture(&base, 1, &catalogue::builtin_scenes()?, false)?;
        let out: Vec<Option<(Vec<f64>, f64)>> = samples
            .par_iter()
            .map(|u| {
                if stop.load(Ordering::Relaxed) {
                    return Ok(None);
                }
                let c = apply(&base, &genes, u);
                let values: Vec<f64> = genes.iter().map(|g| g.value_of(&c)).collect();
                // An invalid sample (none in these ranges) would score nothing.
                let iou = if c.validate().is_ok() { score(&c, &scenes, Method::Risk, variant)? * 100.0 } else { 0.0 };
                bar.inc(1);
                Ok(Some((values, iou)))
            })
            .collect::<Result<_, EngineError>>()?;
        Ok(out.into_iter().flatten().collect())
    })?;
    bar.finish_and_clear();
    if scored.len() < 3 {
        return Err(EngineError::Usage("interrupted before three samples were scored".into()));
    }
    let mut names: Vec<String> = genes.iter().map(|g| g.key.to_string()).collect();
    names.push(format!("risk IoU ({})", variant.as_str()));
    let mut columns: Vec<Vec<f64>> = (0..genes.len()).map(|k| scored.iter().map(|s| s.0[k]).collect()).collect();
    columns.push(scored.iter().map(|s| s.1).collect());
    let rho = spearman(&columns);

    let mut csv = names.iter().map(|n| csv_name(n)).collect::<Vec<_>>().join(",") + "\n";
    for i in 0..scored.len() {
        let row: Vec<String> = columns.iter().map(|c| format!("{:.17e}", c[i])).collect();
        csv.push_str(&row.join(","));
        csv.push('\n');
    }
    write_atomic(&args.out.join("correlate_samples.csv"), csv.as_bytes())?;
    let mut m = format!("name,{}\n", names.iter().map(|n| csv_name(n)).collect::<Vec<_>>().join(","));
    for (i, row) in rho.iter().enumerate() {
        let _ = writeln!(
            m,
            "{},{}",
            csv_name(&names[i]),
            row.iter().map(|v| format!("{v:.17e}")).collect::<Vec<_>>().join(",")
        );
    }
    write_atomic(&args.out.join("spearman.csv"), m.as_bytes())?;
    let h = Heatmap {
        title: format!(
            "Spearman ρ of risk parameters and risk IoU ({}, {} samples, experiment 1 scenes)",
            variant.as_str(),
            scored.len()
        ),
        names: names.clone(),
        values: rho.clone(),
    };
    heatmap(&args.out.join("spearman"), &h)?;
    let last = rho.len() - 1;
    let mut text = format!("Spearman ρ with the risk IoU ({} samples):\n", scored.len());
    let mut order: Vec<usize> = (0..last).collect();
    order.sort_by(|&a, &b| rho[b][last].abs().total_cmp(&rho[a][last].abs()));
    for k in order {
        let _ = writeln!(text, "  {:<24} {:+.3}", names[k], rho[k][last]);
    }
    let _ = writeln!(text, "wrote {}", args.out.display());
    Ok(text)
}

fn csv_name(n: &str) -> String {
    if n.contains(',') || n.contains(' ') { format!("\"{n}\"") } else { n.to_string() }
}
