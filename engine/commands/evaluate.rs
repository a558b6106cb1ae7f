//! `pedrisk evaluate`: scenes or real trajectories through the warning
//! methods, IoU in the layout of the paper's Table I.

use std::path::PathBuf;

use clap::Args;
use pedrisk_plugins::{StateNoise, VelocitySource};
use pedrisk_scenes::{Episode, Scene, TrajectorySet, catalogue};

use crate::batch::worker_pool;
use crate::config::Config;
use crate::error::EngineError;
use crate::experiment::{EpisodeSource, RunOptions, run_batch};
use crate::inputs::{refuse_colliding_names, trajectory_files};
use crate::report;
use crate::summary::{self, EpisodeCounts, RowPlan, RunIdentity, Shard, Summary};
use serde_json::{Value, json};

#[derive(Args, Debug)]
pub struct EvaluateArgs {
    /// Experiment (repeatable, or a comma list): 1 ground-truth object states; 2 simulated with mask clustering; 3 simulated through the full pipeline; 4 and 5 the same on `realsense`-noise depth (noisy simulation, not camera data). Default: the whole Table I (1–5) on scenes; experiment 1 with --trajectories or state noise, the only experiment they apply to.
    #[arg(long = "experiment", value_name = "N", value_delimiter = ',')]
    pub experiments: Vec<u32>,
    /// Only these built-in scenes (repeatable); default: all.
    #[arg(long = "scene", value_name = "NAME")]
    pub scenes: Vec<String>,
    /// Scene files, or directories of them (their *.toml, in name order), to evaluate instead of the built-in catalogue.
    #[arg(long = "scene-file", value_name = "FILE", num_args = 1..)]
    pub scene_files: Vec<PathBuf>,
    /// Real trajectory CSV files or directories of them (`t_s,id,x_m,y_m`); each pedestrian who walks ≥ 4 m is the wearer in turn.
    #[arg(long, value_name = "FILE", num_args = 1..)]
    pub trajectories: Vec<PathBuf>,
    /// With --trajectories: a step between two samples of one pedestrian longer than this is a gap that splits the track (also any step over 1.5× the file's median), s.
    #[arg(long, value_name = "S", default_value_t = pedrisk_scenes::trajectories::MAX_STEP_S)]
    pub max_gap_s: f64,
    /// With --trajectories, evaluate the built-in scenes as well.
    #[arg(long)]
    pub builtin: bool,
    /// σ of Gaussian noise added to each position coordinate, m.
    #[arg(long, default_value_t = 0.0)]
    pub noise_sigma: f64,
    /// Probability per object and frame of an id swap.
    #[arg(long, default_value_t = 0.0)]
    pub id_swap: f64,
    #[command(flatten)]
    pub random: pedrisk_lab::batch::Seed,
    /// States given to the methods: `tracker` (noisy positions through the device's Kalman tracker, and for the Hyst+JPDAF block its particle filter + JPDA), `differenced` (every object under its reported id, velocity from consecutive noisy positions: the paper's protocol) or `truth`; `auto` is `tracker` with position noise, `differenced` with id swaps, `truth` without noise.
    #[arg(long, value_enum, default_value_t = VelocityArg::Auto)]
    pub velocity: VelocityArg,
    #[command(flatten)]
    pub run: pedrisk_lab::batch::RunSetup,
    #[command(flatten)]
    pub output: pedrisk_lab::batch::RunOut,
    /// Also print IoU per episode.
    #[arg(long)]
    pub per_scene: bool,
    /// Skip the second, stabilised pass (particle filter + JPDA) that fills the Hyst+JPDAF block of experiments 2–5 and of `--velocity tracker`.
    #[arg(long)]
    pub no_jpdaf: bool,
    /// Write the table with every row's counts (table.json's layout) to FILE, without the per-episode run files of --out.
    #[arg(long, value_name = "FILE")]
    pub table_json: Option<PathBuf>,
    /// Also write <out>/<episode>/foxglove.mcap (needs --out): cloud, ground, clusters, tracks, warnings in Foxglove schemas.
    #[arg(long, requires = "out")]
    pub foxglove: bool,
    /// Run only shard K of N of the episodes (every N-th from the K-th, in the unsharded order; needs --out), or `auto` from an array job's environment (Slurm, Kubernetes Indexed Job); `pedrisk merge` pools the shards.
    #[arg(long, value_name = "K/N", requires = "out")]
    pub shard: Option<String>,
    /// Analysis bound, not a method: the risk model follows each object's true future path from the ground truth instead of a prediction (experiment 1 on true states only: no noise, no id swaps). It measures what a perfect predictor would be worth.
    #[arg(long)]
    pub oracle_paths: bool,
}

impl Default for EvaluateArgs {
    /// What `pedrisk evaluate` with no flags does.
    fn default() -> Self {
        Self {
            experiments: Vec::new(),
            scenes: Vec::new(),
            scene_files: Vec::new(),
            trajectories: Vec::new(),
            max_gap_s: pedrisk_scenes::trajectories::MAX_STEP_S,
            builtin: false,
            noise_sigma: 0.0,
            id_swap: 0.0,
            random: Default::default(),
            velocity: VelocityArg::Auto,
            run: Default::default(),
            output: Default::default(),
            per_scene: false,
            no_jpdaf: false,
            table_json: None,
            foxglove: false,
            shard: None,
            oracle_paths: false,
        }
    }
}

impl EvaluateArgs {
    /// The experiments this run covers, in table order: those asked for, or
    /// the whole Table I unless the inputs are real trajectories or the
    /// run adds state noise (both only mean something for experiment 1).
    pub fn experiments(&self) -> Vec<u32> {
        if !self.experiments.is_empty() {
            let mut e = self.experiments.clone();
            e.sort_unstable();
            e.dedup();
            e
        } else if !self.trajectories.is_empty() || self.noise_sigma > 0.0 || self.id_swap > 0.0 {
            vec![1]
        } else {
            (1..=5).collect()
        }
    }
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum VelocityArg {
    #[default]
    Auto,
    Tracker,
    Differenced,
    Truth,
}

/// Runs `evaluate` and returns what it prints.
pub fn evaluate(args: &EvaluateArgs) -> Result<String, EngineError> {
    let config = Config::load_or_default(args.run.config.as_deref())?;
    Ok(evaluate_with(args, &config)?.0)
}

/// Runs `evaluate` with a loaded config (the Python package passes its
/// own); returns what it prints and the run's summary of counts.
pub fn evaluate_with(args: &EvaluateArgs, config: &Config) -> Result<(String, Summary), EngineError> {
    let shard = args.shard.as_deref().map(Shard::parse).transpose()?;
    let experiments = args.experiments();
    if let Some(bad) = experiments.iter().find(|e| !(1..=5).contains(*e)) {
        return Err(EngineError::Usage(format!("--experiment must be 1 to 5, got {bad}")));
    }
    if experiments.iter().any(|&e| e > 1) && !args.trajectories.is_empty() {
        return Err(EngineError::Usage(
            "--trajectories runs experiment 1 (object states); experiments 2–5 render scenes through the simulator"
                .into(),
        ));
    }
    if !(args.noise_sigma.is_finite() && (0.0..=10.0).contains(&args.noise_sigma)) {
        return Err(EngineError::Usage(format!("--noise-sigma must be in [0, 10] m, got {}", args.noise_sigma)));
    }
    if !(args.id_swap.is_finite() && (0.0..=1.0).contains(&args.id_swap)) {
        return Err(EngineError::Usage(format!("--id-swap must be a probability in [0, 1], got {}", args.id_swap)));
    }
    if args.velocity == VelocityArg::Tracker && args.id_swap > 0.0 {
        return Err(EngineError::Usage(
            "--velocity tracker assigns its own ids, so --id-swap would be undone; use --velocity differenced".into(),
        ));
    }
    if args.oracle_paths && (experiments != [1] || args.noise_sigma > 0.0 || args.id_swap > 0.0) {
        return Err(EngineError::Usage(
            "--oracle-paths needs the ground truth's states: experiment 1 without --noise-sigma or --id-swap".into(),
        ));
    }
    let opts = RunOptions {
        oracle_paths: args.oracle_paths,
        noise: StateNoise {
            position_sigma_m: args.noise_sigma,
            id_swap_p: args.id_swap,
            seed: args.random.seed,
            velocity: match args.velocity {
                VelocityArg::Auto => VelocitySource::Auto,
                VelocityArg::Tracker => VelocitySource::Tracker,
                VelocityArg::Differenced => VelocitySource::Differenced,
                VelocityArg::Truth => VelocitySource::Truth,
            },
        },
        out: args.output.out.clone(),
        foxglove: args.foxglove,
        single_pass: args.no_jpdaf,
        // Experiments 2–5 take minutes; experiment 1 a fraction of a second.
        progress: experiments.iter().any(|&e| e >= 2).then(indicatif::MultiProgress::new),
        ..Default::default()
    };

    let use_builtin = args.trajectories.is_empty() || args.builtin;
    let scene_files = crate::inputs::scene_files(&args.scene_files)?;
    let scenes: Vec<Scene> = if !scene_files.is_empty() {
        scene_files.iter().map(|p| Scene::load(p)).collect::<Result<_, _>>()?
    } else if use_builtin {
        if args.scenes.is_empty() {
            catalogue::builtin_scenes()?
        } else {
            args.scenes
                .iter()
                .map(|n| {
                    catalogue::builtin_scene(n).unwrap_or_else(|| {
                        Err(pedrisk_scenes::SceneError::Io {
                            file: n.clone(),
                            msg: "no built-in scene of that name (see `pedrisk scenes`)".into(),
                        })
                    })
                })
                .collect::<Result<_, _>>()?
        }
    } else {
        Vec::new()
    };
    let files = trajectory_files(&args.trajectories)?;
    let max_gap = args.max_gap_s;
    if !(max_gap.is_finite() && max_gap > 0.0 && max_gap <= pedrisk_scenes::trajectories::MAX_SEGMENT_S) {
        return Err(EngineError::Usage(format!(
            "--max-gap-s {max_gap}: must be a positive number of seconds up to {}",
            pedrisk_scenes::trajectories::MAX_SEGMENT_S
        )));
    }
    let sets: Vec<TrajectorySet> =
        files.iter().map(|f| TrajectorySet::load_with_gap(f, max_gap)).collect::<Result<_, _>>()?;
    refuse_colliding_names(scenes.iter().enumerate().map(|(i, scene)| {
        let input = scene_files.get(i).map_or_else(|| format!("--scene {}", scene.name), |p| p.display().to_string());
        (scene.name.clone(), input)
    }))?;
    // No work is not a perfect score.
    for (set, file) in sets.iter().zip(&files) {
        if set.users.is_empty() {
            return Err(EngineError::Usage(format!(
                "{}: no pedestrian walks {} m or more, so there is no wearer to evaluate",
                file.display(),
                pedrisk_scenes::trajectories::MIN_USER_PATH_M
            )));
        }
    }
    let mut inputs: Vec<String> = scenes.iter().map(|s| format!("scene {}", s.name)).collect();
    inputs.extend(files.iter().map(|f| f.display().to_string()));
    let run_dir = match &args.output.out {
        Some(out) => {
            let command =
                shard.map_or_else(|| "evaluate".into(), |s| format!("evaluate --shard {}/{}", s.index, s.count));
            Some(pedrisk_lab::batch::begin_run_dir(out, args.output.force, &command, inputs.clone(), config)?)
        }
        None => None,
    };
    let units = scenes.len() * experiments.len() + sets.iter().map(|s| s.users.len()).sum::<usize>();
    let mut settings = vec![
        // One experiment keeps the number, so a one-experiment summary reads as before.
        ("experiment", if let [e] = experiments[..] { json!(e) } else { json!(experiments) }),
        ("noise_sigma", json!(args.noise_sigma)),
        ("id_swap", json!(args.id_swap)),
        ("seed", json!(args.random.seed)),
        ("velocity", json!(format!("{:?}", args.velocity))),
        ("no_jpdaf", json!(args.no_jpdaf)),
        ("max_gap_s", json!(args.max_gap_s)),
        ("scene_files", json!(!args.scene_files.is_empty())),
    ];
    // Only when set, so that other runs' reports stay as they were.
    if args.oracle_paths {
        settings.push(("oracle_paths", json!(true)));
    }
    let mut summary = Summary::begin(RunIdentity {
        command: "evaluate",
        inputs,
        settings: summary::settings(&settings),
        config,
        noise: serde_json::to_value(opts.noise).unwrap_or(Value::Null),
        units,
        shard,
    });

    let workers = worker_pool(args.run.threads)?;

    let mut all = Vec::new();
    let mut text = String::new();
    let mut per_scene = String::new();
    // Scene rows take groups 0..E (one per experiment), trajectory files the next ones.
    let scene_groups = experiments.len();
    workers.install(|| -> Result<(), EngineError> {
        // Units are numbered experiment by experiment, scenes within each, so
        // a shard of the whole table holds some of every experiment's scenes.
        for (k, &e) in experiments.iter().enumerate().filter(|_| !scenes.is_empty()) {
            let first = k * scenes.len();
            let owned: Vec<usize> = (0..scenes.len()).filter(|i| summary::owns(shard, first + i)).collect();
            let make = |j: usize| {
                let i = owned[j];
                Ok(if e == 1 {
                    EpisodeSource::Truth(Episode::from_scene(&scenes[i]))
                } else {
                    EpisodeSource::Simulated { scene: scenes[i].clone(), experiment: e }
                })
            };
            let mut opts = opts.clone();
            opts.experiment = e;
            if experiments.len() > 1 {
                // Each experiment's episodes in their own directory: one scene per experiment.
                opts.out = args.output.out.as_ref().map(|o| o.join(format!("experiment{e}")));
            }
            let results = run_batch(config, owned.len(), make, &opts)?;
            let name = report::EXPERIMENT_NAMES[e as usize - 1];
            let label = if args.scene_files.is_empty() {
                format!("{e} {name} ({{n}} scenes)")
            } else {
                format!("{e} {name}, scene files ({{n}})")
            };
            let group = k as u32;
            summary.rows.push(RowPlan {
                label,
                groups: vec![group],
                with_truth_only: false,
                paper: Some(e as usize - 1),
            });
            summary.episodes.extend(owned.iter().zip(&results).map(|(&i, r)| EpisodeCounts::new(first + i, group, r)));
            if args.per_scene && experiments.len() > 1 {
                per_scene.push_str(&format!("experiment {e}\n{}\n", report::format_episodes(&results)));
            }
            all.extend(results);
        }
        let mut first_unit = scenes.len() * experiments.len();
        for (s, set) in sets.iter().enumerate() {
            let group = (scene_groups + s) as u32;
            let owned: Vec<usize> = (0..set.users.len()).filter(|k| summary::owns(shard, first_unit + k)).collect();
            let results = run_batch(config, owned.len(), |j| Ok(EpisodeSource::Truth(set.episode(owned[j]))), &opts)?;
            summary.rows.push(RowPlan {
                label: format!("1 {} ({{n}} wearers)", set.name),
                groups: vec![group],
                with_truth_only: false,
                paper: None,
            });
            summary
                .episodes
                .extend(owned.iter().zip(&results).map(|(&k, r)| EpisodeCounts::new(first_unit + k, group, r)));
            all.extend(results);
            first_unit += set.users.len();
        }
        Ok(())
    })?;
    if sets.len() > 1 {
        summary.rows.push(RowPlan {
            label: "1 real trajectories, pooled ({n} wearers)".into(),
            groups: (scene_groups as u32..(scene_groups + sets.len()) as u32).collect(),
            with_truth_only: false,
            paper: None,
        });
    }
    if args.noise_sigma > 0.0 || args.id_swap > 0.0 {
        summary.preamble =
            format!("noise: σ = {} m, id-swap p = {}, seed {}\n", args.noise_sigma, args.id_swap, args.random.seed);
    }
    text.push_str(&summary.printed());
    if args.per_scene {
        text.push('\n');
        if per_scene.is_empty() {
            text.push_str(&report::format_episodes(&all));
        } else {
            text.push_str(&per_scene);
        }
    }
    if let Some(run_dir) = run_dir {
        summary.write(run_dir.path())?;
        run_dir.finish()?;
    }
    if let Some(path) = &args.table_json
        && let Some(table) = summary.table_json()
    {
        report::write_json(path, &table)?;
    }
    Ok((text, summary))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_experiment_is_the_whole_table_unless_the_inputs_only_fit_experiment_one() {
        assert_eq!(EvaluateArgs::default().experiments(), vec![1, 2, 3, 4, 5]);
        let traj = EvaluateArgs { trajectories: vec!["a.csv".into()], ..Default::default() };
        assert_eq!(traj.experiments(), vec![1]);
        let noisy = EvaluateArgs { noise_sigma: 0.1, ..Default::default() };
        assert_eq!(noisy.experiments(), vec![1]);
        let swaps = EvaluateArgs { id_swap: 0.01, ..Default::default() };
        assert_eq!(swaps.experiments(), vec![1]);
        let asked = EvaluateArgs { experiments: vec![5, 3, 3], ..Default::default() };
        assert_eq!(asked.experiments(), vec![3, 5], "sorted into table order, once each");
    }

    #[test]
    fn an_experiment_out_of_range_is_refused_before_any_work() {
        let args = EvaluateArgs { experiments: vec![1, 6], ..Default::default() };
        let err = evaluate_with(&args, &Config::default()).map(|_| ()).unwrap_err();
        assert!(err.to_string().contains("--experiment must be 1 to 5, got 6"), "{err}");
    }
}
