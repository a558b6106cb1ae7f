//! The `pedrisk` command line.

use std::path::{Path, PathBuf};

use clap::{Args, Parser, Subcommand};
use pedrisk_plugins::{StateNoise, VelocitySource};
use pedrisk_scenes::{Episode, Scene, TrajectorySet, catalogue};

use crate::config::Config;
use crate::error::EngineError;
use crate::experiment::{EpisodeSource, RunOptions, pool, pool_tracking, pool_tracking_stabilised, run_batch};
use crate::report::{self, TableRow};

#[derive(Parser, Debug)]
#[command(
    name = "pedrisk",
    version,
    about = "Collision warnings for wearable assist devices, and the experiments that score them"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// Run scenes or real trajectories through the warning methods and print IoU in the layout of the paper's Table I.
    Evaluate(EvaluateArgs),
    /// Show or check configuration.
    Config(ConfigArgs),
    /// List the built-in scenes with their intent.
    Scenes,
    /// Compare depth images (16-bit PNG, mm) with the simulator's `realsense` profile: valid pixels and plane residuals against range.
    DepthStats(DepthStatsArgs),
    /// Run one simulated frame through fusion, ground and clustering; write the cloud and the results for cross-checks.
    Perceive(crate::perceive::PerceiveArgs),
    /// Replay recordings (rosbag2 MCAP) through the pipeline, several in parallel; scored where they carry ground truth.
    Replay(crate::replay::ReplayArgs),
    /// Run a tracker (particle filter + JPDA, or Kalman) on a CSV of 2D detections; write its tracks.
    Track(crate::track_file::TrackArgs),
    /// Render a scene through the simulated vest (three depth cameras and an IMU) into a rosbag2 MCAP bag with ground truth.
    Simulate(SimulateArgs),
    /// Tune a method's parameters by a genetic algorithm on the training scenes; report the test scenes; write a pedrisk.toml fragment.
    Optimize(crate::optimize::OptimizeArgs),
    /// Sweep position noise or id swaps over the experiment-1 scenes and real trajectories; CSV and plots.
    Noise(crate::analysis::NoiseArgs),
    /// Sample the risk parameters, measure IoU, write the Spearman correlation matrix and a heatmap.
    Correlate(crate::analysis::CorrelateArgs),
    /// Table I with tuned parameters: every experiment, method and variant tuned on the training scenes, scored on the test scenes.
    Table(crate::results::TableArgs),
    /// The table, both noise sweeps and the correlation into one directory, and the README's results section.
    Results(crate::results::ResultsArgs),
    /// Render a run's audio cues offline to a stereo WAV file (no sound card needed).
    Cues(crate::cues::CuesArgs),
    /// Time the whole per-frame schedule on a simulated scene: per-stage median and p99, frames/s, × real time, memory.
    Bench(crate::bench::BenchArgs),
    /// Run on the vest's RealSense cameras (feature `realsense`), cues on the sound card (feature `audio`).
    Live(crate::live::LiveArgs),
}

#[derive(Args, Debug)]
pub struct SimulateArgs {
    /// A built-in scene name (see `pedrisk scenes`) or a scene file; or use --trajectories.
    #[arg(required_unless_present = "trajectories")]
    pub scene: Option<String>,
    /// A real trajectory CSV whose pedestrians become the simulated people.
    #[arg(long, value_name = "FILE", conflicts_with = "scene", requires = "wearer")]
    pub trajectories: Option<PathBuf>,
    /// With --trajectories: the id of the pedestrian who wears the vest (one who walks at least 4 m).
    #[arg(long, value_name = "ID")]
    pub wearer: Option<u32>,
    /// The bag folder to write (metadata.yaml and one .mcap file).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    #[command(flatten)]
    pub sim: SimOptions,
    /// Also write DIR/preview.png: the three depth images and a top view.
    #[arg(long)]
    pub preview: bool,
    /// The frame the preview shows (default: the first with the most objects in view).
    #[arg(long)]
    pub preview_frame: Option<usize>,
    /// Leave out the ground-truth instance masks.
    #[arg(long)]
    pub no_masks: bool,
    /// Chunk compression of the MCAP file.
    #[arg(long, value_enum, default_value_t = CompressionArg::Zstd)]
    pub compression: CompressionArg,
}

/// What every command that runs the simulator takes.
#[derive(Args, Debug, Default)]
pub struct SimOptions {
    /// Depth noise profile; overrides `[sim.depth] profile`.
    #[arg(long, value_enum)]
    pub noise: Option<NoiseArg>,
    /// Seed of the depth and IMU noise.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Config file (pedrisk.toml), for `[sim]` and `[perception]`.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
}

impl SimOptions {
    /// The config file (or the defaults) with `--noise` applied.
    pub fn load_config(&self) -> Result<Config, EngineError> {
        use pedrisk_scenes::sim::render::NoiseProfile;
        let mut config = Config::load_or_default(self.config.as_deref())?;
        if let Some(n) = self.noise {
            config.sim.depth.profile = match n {
                NoiseArg::Clean => NoiseProfile::Clean,
                NoiseArg::Realsense => NoiseProfile::Realsense,
            };
        }
        Ok(config)
    }
}

#[derive(Args, Debug)]
pub struct DepthStatsArgs {
    /// Depth PNGs (16-bit greyscale, millimetres, 0 = invalid).
    #[arg(required = true)]
    pub images: Vec<PathBuf>,
    /// The camera's intrinsics and baseline (camera_info.json as in ../shared/data/realsense).
    #[arg(long, value_name = "FILE")]
    pub camera_info: PathBuf,
    /// Seed of the simulated reference.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum NoiseArg {
    Clean,
    Realsense,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum CompressionArg {
    Zstd,
    Lz4,
    None,
}

#[derive(Args, Debug)]
pub struct EvaluateArgs {
    /// Experiment: 1 ground-truth object states; 2 simulated with mask clustering; 3 simulated through the full pipeline; 4 and 5 the same on `realsense`-noise depth (noisy simulation, not camera data).
    #[arg(long, default_value_t = 1)]
    pub experiment: u32,
    /// Only these built-in scenes (repeatable); default: all.
    #[arg(long = "scene", value_name = "NAME")]
    pub scenes: Vec<String>,
    /// Scene files to evaluate (repeatable) instead of the built-in catalogue.
    #[arg(long = "scene-file", value_name = "FILE")]
    pub scene_files: Vec<PathBuf>,
    /// Real trajectory CSV files or directories of them (`t_s,id,x_m,y_m`); each pedestrian who walks ≥ 4 m is the wearer in turn.
    #[arg(long, value_name = "FILE", num_args = 1..)]
    pub trajectories: Vec<PathBuf>,
    /// With --trajectories, evaluate the built-in scenes as well.
    #[arg(long)]
    pub builtin: bool,
    /// σ of Gaussian noise added to each position coordinate, m.
    #[arg(long, default_value_t = 0.0)]
    pub noise_sigma: f64,
    /// Probability per object and frame of an id swap.
    #[arg(long, default_value_t = 0.0)]
    pub id_swap: f64,
    /// Seed of every random draw.
    #[arg(long, default_value_t = 0)]
    pub seed: u64,
    /// Velocities given to the methods: `auto` (from noisy positions when noise is on), `differenced` or `truth`.
    #[arg(long, value_enum, default_value_t = VelocityArg::Auto)]
    pub velocity: VelocityArg,
    /// Config file (pedrisk.toml).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Write truth.csv, states.csv, warnings.csv and report.json per episode, and table.json.
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Worker threads for running episodes in parallel (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
    /// Also print IoU per episode.
    #[arg(long)]
    pub per_scene: bool,
    /// Also write <out>/<episode>/foxglove.mcap (needs --out): cloud, ground, clusters, tracks, warnings in Foxglove schemas.
    #[arg(long, requires = "out")]
    pub foxglove: bool,
}

impl Default for EvaluateArgs {
    /// What `pedrisk evaluate` with no flags does.
    fn default() -> Self {
        Self {
            experiment: 1,
            scenes: Vec::new(),
            scene_files: Vec::new(),
            trajectories: Vec::new(),
            builtin: false,
            noise_sigma: 0.0,
            id_swap: 0.0,
            seed: 0,
            velocity: VelocityArg::Auto,
            config: None,
            out: None,
            threads: None,
            per_scene: false,
            foxglove: false,
        }
    }
}

#[derive(clap::ValueEnum, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum VelocityArg {
    #[default]
    Auto,
    Differenced,
    Truth,
}

#[derive(Args, Debug)]
pub struct ConfigArgs {
    /// Print every parameter with its default and meaning.
    #[arg(long)]
    pub print_defaults: bool,
    /// Check a config file and print it with defaults filled in.
    #[arg(long, value_name = "FILE")]
    pub check: Option<PathBuf>,
}

/// Writes a command's report to stdout: the one place the CLI prints its
/// results, so that a closed pipe or a full disk is handled once (a broken
/// pipe is [`EngineError::BrokenPipe`], any other failure an output error).
pub fn emit(text: &str) -> Result<(), EngineError> {
    use std::io::Write;
    let mut out = std::io::stdout().lock();
    out.write_all(text.as_bytes()).and_then(|()| out.flush()).map_err(|e| match e.kind() {
        std::io::ErrorKind::BrokenPipe => EngineError::BrokenPipe,
        _ => EngineError::Output(format!("stdout: {e}")),
    })
}

pub fn run(cli: Cli) -> Result<(), EngineError> {
    match cli.command {
        Command::Evaluate(args) => evaluate(&args).and_then(|text| emit(&text)),
        Command::Config(args) => {
            if let Some(path) = &args.check {
                let cfg = Config::load(path)?;
                emit(&toml::to_string(&cfg).expect("config serializes"))
            } else if args.print_defaults {
                emit(&Config::defaults_toml())
            } else {
                Err(EngineError::Usage("pedrisk config: give --print-defaults or --check FILE".into()))
            }
        }
        Command::Simulate(args) => simulate(&args).and_then(|text| emit(&text)),
        Command::DepthStats(args) => depth_stats(&args).and_then(|text| emit(&text)),
        Command::Perceive(args) => crate::perceive::perceive(&args).and_then(|text| emit(&text)),
        Command::Track(args) => crate::track_file::track(&args).and_then(|text| emit(&text)),
        Command::Optimize(args) => crate::optimize::optimize(&args).and_then(|text| emit(&text)),
        Command::Noise(args) => crate::analysis::noise(&args).and_then(|text| emit(&text)),
        Command::Correlate(args) => crate::analysis::correlate(&args).and_then(|text| emit(&text)),
        Command::Table(args) => crate::results::table(&args).and_then(|text| emit(&text)),
        Command::Results(args) => crate::results::results(&args).and_then(|text| emit(&text)),
        Command::Cues(args) => crate::cues::cues(&args).and_then(|text| emit(&text)),
        Command::Bench(args) => crate::bench::bench(&args).and_then(|(text, ok)| {
            emit(&text)?;
            if ok { Ok(()) } else { Err(EngineError::Output("memory check failed (above)".into())) }
        }),
        Command::Live(args) => crate::live::live(&args).and_then(|text| emit(&text)),
        Command::Replay(args) => crate::replay::replay(&args).and_then(|(text, error)| {
            emit(&text)?;
            error.map_or(Ok(()), Err)
        }),
        Command::Scenes => {
            let mut list = String::new();
            for (name, text) in catalogue::BUILTIN {
                let scene = Scene::parse(name, text)?;
                list.push_str(&format!("{name:16} {}\n", scene.intent));
            }
            emit(&list)
        }
    }
}

/// A built-in scene by name, or a scene file by path.
pub fn load_scene(name_or_path: &str) -> Result<Scene, EngineError> {
    let path = Path::new(name_or_path);
    if path.extension().is_some_and(|e| e == "toml") || path.is_file() {
        return Ok(Scene::load(path)?);
    }
    catalogue::builtin_scene(name_or_path)
        .unwrap_or_else(|| {
            Err(pedrisk_scenes::SceneError::Io {
                file: name_or_path.to_string(),
                msg: "no built-in scene of that name (see `pedrisk scenes`) and no such file".into(),
            })
        })
        .map_err(EngineError::from)
}

/// Runs `simulate` and returns what it prints.
pub fn simulate(args: &SimulateArgs) -> Result<String, EngineError> {
    use pedrisk_plugins::sim_record::{self, ChunkCompression, RecordOptions};
    use pedrisk_scenes::sim::Simulator;
    let config = args.sim.load_config()?;
    let scene = match (&args.scene, &args.trajectories) {
        (Some(s), _) => load_scene(s)?,
        (None, Some(file)) => {
            let set = TrajectorySet::load(file)?;
            let id = args.wearer.unwrap_or_default();
            let k = set.user_index(id).ok_or_else(|| {
                EngineError::Usage(format!(
                    "{}: pedestrian {id} is not a possible wearer (absent, or walks less than 4 m)",
                    file.display()
                ))
            })?;
            set.scene(k)
        }
        (None, None) => {
            return Err(EngineError::Usage("simulate: give a scene or --trajectories FILE --wearer ID".into()));
        }
    };
    let name = scene.name.clone();
    let started = std::time::Instant::now();
    let mut sim = Simulator::new(scene.clone(), config.sim.clone(), args.sim.seed).map_err(EngineError::Usage)?;
    let opts = RecordOptions {
        compression: match args.compression {
            CompressionArg::Zstd => ChunkCompression::Zstd,
            CompressionArg::Lz4 => ChunkCompression::Lz4,
            CompressionArg::None => ChunkCompression::None,
        },
        masks: !args.no_masks,
    };
    let rec = sim_record::record(&mut sim, &args.out, opts).map_err(EngineError::Output)?;
    let wall = started.elapsed().as_secs_f64();
    let size = std::fs::metadata(&rec.mcap).map(|m| m.len()).unwrap_or(0);
    let seconds = rec.duration_ns as f64 * 1e-9 + 1.0 / config.sim.rig.fps as f64;
    let mut text = format!(
        "{name}: {} frames × {} cameras, {} IMU samples, {:.1} s of data in {:.1} s ({:.1}× real time)\n{} ({:.1} MB)\n",
        rec.frames,
        config.sim.rig.cameras.len(),
        rec.imu_samples,
        seconds,
        wall,
        seconds / wall.max(1e-9),
        rec.mcap.display(),
        size as f64 / 1e6
    );
    if args.preview {
        let mut sim = Simulator::new(scene, config.sim, args.sim.seed).map_err(EngineError::Usage)?;
        let frame = args.preview_frame.unwrap_or_else(|| busiest_frame(&sim));
        let path = args.out.join("preview.png");
        pedrisk_plugins::preview::write_preview(&mut sim, frame, &path).map_err(EngineError::Output)?;
        text.push_str(&format!("{}\n", path.display()));
    }
    Ok(text)
}

/// Runs `depth-stats` and returns what it prints (a markdown table).
pub fn depth_stats(args: &DepthStatsArgs) -> Result<String, EngineError> {
    use pedrisk_plugins::depth_stats::{
        BINS, DepthSummary, load_camera_info, load_depth_png, simulated_reference, summarize, temporal_sigma,
    };
    use pedrisk_scenes::sim::render::DepthNoise;
    let cam = load_camera_info(&args.camera_info).map_err(EngineError::Usage)?;
    let mut rows: Vec<(String, DepthSummary)> = Vec::new();
    let mut images = Vec::new();
    for p in &args.images {
        let img = load_depth_png(p).map_err(EngineError::Usage)?;
        if (img.width as u32, img.height as u32) != (cam.intrinsics.width, cam.intrinsics.height) {
            return Err(EngineError::Usage(format!(
                "{}: {}x{} does not match the camera info's {}x{}",
                p.display(),
                img.width,
                img.height,
                cam.intrinsics.width,
                cam.intrinsics.height
            )));
        }
        let name = p.file_name().map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into_owned());
        rows.push((name, summarize(&img, &cam.intrinsics)));
        images.push(img);
    }
    let sim0 = simulated_reference(&cam, args.seed, 0);
    rows.push(("simulated `realsense` profile".into(), summarize(&sim0, &cam.intrinsics)));
    let noise = DepthNoise { baseline_m: cam.baseline_m, ..DepthNoise::realsense() };
    let mut t = String::from("| depth image | valid pixels |");
    for (lo, hi) in BINS {
        t.push_str(&format!(" {lo}–{hi} m |"));
    }
    t.push_str("\n|---|---|");
    t.push_str(&"---|".repeat(BINS.len()));
    t.push('\n');
    for (name, s) in &rows {
        t.push_str(&format!("| {name} | {:.1} % |", s.valid_ratio * 100.0));
        for b in &s.bins {
            if b.patches == 0 {
                t.push_str(" – |");
            } else {
                t.push_str(&format!(" {:.1} / {:.1} mm ({}) |", b.p25_rms_m * 1e3, b.median_rms_m * 1e3, b.patches));
            }
        }
        t.push('\n');
    }
    t.push_str("| formula σ_z at bin centre | |");
    for (lo, hi) in BINS {
        t.push_str(&format!(
            " {:.1} mm |",
            noise.sigma_z((0.5 * (lo + hi)) as f32, cam.intrinsics.fx.max(cam.intrinsics.fy)) * 1e3
        ));
    }
    t.push_str(
        "\n\nPlane residual per range bin: 25th percentile / median RMS of 16×16-pixel patches (patch count).\n",
    );
    let sigma_row = |name: &str, v: &[Option<f64>]| {
        let cells: String =
            v.iter().map(|x| x.map_or(" – |".to_string(), |s| format!(" {:.1} mm |", s * 1e3))).collect();
        format!("| {name} |{cells}\n")
    };
    t.push_str("\n| per-pixel temporal σ (two frames) |");
    for (lo, hi) in BINS {
        t.push_str(&format!(" {lo}–{hi} m |"));
    }
    t.push_str(&format!("\n|---|{}\n", "---|".repeat(BINS.len())));
    if images.len() >= 2 {
        t.push_str(&sigma_row("real frames 0 → 1", &temporal_sigma(&images[0], &images[1])));
    }
    t.push_str(&sigma_row("simulated, frames 0 → 1", &temporal_sigma(&sim0, &simulated_reference(&cam, args.seed, 1))));
    t.push_str("\nσ = 1.4826 · median |Δdepth| / √2 over pixels valid in both frames.\n");
    Ok(t)
}

/// The first frame with the most objects inside the rig's view and range.
pub(crate) fn busiest_frame(sim: &pedrisk_scenes::sim::Simulator) -> usize {
    let half_fov = (85f64).to_radians();
    let range = sim.config.rig.max_depth_m as f64;
    let in_view = |f: &pedrisk_scenes::EgoFrame| {
        f.objects.iter().filter(|o| o.p.length() < range && o.p.y.atan2(o.p.x).abs() < half_fov).count()
    };
    let counts: Vec<usize> = sim.episode.frames.iter().map(in_view).collect();
    let best = counts.iter().copied().max().unwrap_or(0);
    counts.iter().position(|&c| c == best).unwrap_or(0)
}

/// Refuses two inputs whose runs share a name: their run files go to
/// `<out>/<name>/` and would write over each other (and the last would win
/// in the table). `inputs` are (run name, the input as the user named it).
pub fn refuse_colliding_names(inputs: impl IntoIterator<Item = (String, String)>) -> Result<(), EngineError> {
    let mut seen = std::collections::BTreeMap::new();
    for (name, input) in inputs {
        if let Some(first) = seen.insert(name.clone(), input.clone()) {
            return Err(EngineError::Usage(format!(
                "{first} and {input} are both named `{name}`: their runs would collide; rename one"
            )));
        }
    }
    Ok(())
}

pub fn trajectory_files(paths: &[PathBuf]) -> Result<Vec<PathBuf>, EngineError> {
    let mut files = Vec::new();
    for p in paths {
        if p.is_dir() {
            let mut found: Vec<PathBuf> = std::fs::read_dir(p)
                .map_err(|e| EngineError::Usage(format!("{}: {e}", p.display())))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| {
                    f.extension().is_some_and(|x| x == "csv")
                        && !f.file_stem().is_some_and(|s| s.to_string_lossy().ends_with("_vehicles"))
                })
                .collect();
            found.sort();
            files.extend(found);
        } else if p.exists() {
            // A FIFO or a device is refused by the reader, with its kind.
            files.push(p.clone());
        } else {
            return Err(EngineError::Usage(format!("{}: no such file or directory", p.display())));
        }
    }
    // Runs are named by file stem.
    refuse_colliding_names(files.iter().map(|f| {
        (f.file_stem().map_or_else(String::new, |s| s.to_string_lossy().into_owned()), f.display().to_string())
    }))?;
    if files.is_empty() && !paths.is_empty() {
        return Err(EngineError::Usage(format!(
            "no trajectory files (*.csv) in {}",
            paths.iter().map(|p| p.display().to_string()).collect::<Vec<_>>().join(", ")
        )));
    }
    Ok(files)
}

/// Runs `evaluate` and returns what it prints.
pub fn evaluate(args: &EvaluateArgs) -> Result<String, EngineError> {
    if !(1..=5).contains(&args.experiment) {
        return Err(EngineError::Usage(format!("--experiment must be 1 to 5, got {}", args.experiment)));
    }
    if args.experiment > 1 && !args.trajectories.is_empty() {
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
    let config = Config::load_or_default(args.config.as_deref())?;
    let opts = RunOptions {
        noise: StateNoise {
            position_sigma_m: args.noise_sigma,
            id_swap_p: args.id_swap,
            seed: args.seed,
            velocity: match args.velocity {
                VelocityArg::Auto => VelocitySource::Auto,
                VelocityArg::Differenced => VelocitySource::Differenced,
                VelocityArg::Truth => VelocitySource::Truth,
            },
        },
        out: args.out.clone(),
        experiment: args.experiment,
        foxglove: args.foxglove,
        // Experiments 2–5 take minutes; experiment 1 a fraction of a second.
        progress: (args.experiment >= 2).then(indicatif::MultiProgress::new),
        ..Default::default()
    };

    let use_builtin = args.trajectories.is_empty() || args.builtin;
    let scenes: Vec<Scene> = if !args.scene_files.is_empty() {
        args.scene_files.iter().map(|p| Scene::load(p)).collect::<Result<_, _>>()?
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
    let sets: Vec<TrajectorySet> = files.iter().map(|f| TrajectorySet::load(f)).collect::<Result<_, _>>()?;
    refuse_colliding_names(scenes.iter().enumerate().map(|(i, scene)| {
        let input =
            args.scene_files.get(i).map_or_else(|| format!("--scene {}", scene.name), |p| p.display().to_string());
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
    if let Some(out) = &args.out {
        std::fs::create_dir_all(out).map_err(|e| EngineError::Output(format!("{}: {e}", out.display())))?;
    }

    let workers = worker_pool(args.threads)?;

    let mut rows = Vec::new();
    let mut all = Vec::new();
    let mut text = String::new();
    workers.install(|| -> Result<(), EngineError> {
        if !scenes.is_empty() {
            let e = args.experiment;
            let make = |i: usize| {
                Ok(if e == 1 {
                    EpisodeSource::Truth(Episode::from_scene(&scenes[i]))
                } else {
                    EpisodeSource::Simulated { scene: scenes[i].clone(), experiment: e }
                })
            };
            let results = run_batch(&config, scenes.len(), make, &opts)?;
            let name = report::EXPERIMENT_NAMES[e as usize - 1];
            let label = if args.scene_files.is_empty() {
                format!("{e} {name} ({} scenes)", results.len())
            } else {
                format!("{e} {name}, scene files ({})", results.len())
            };
            rows.push(TableRow {
                label,
                scores: pool(&results),
                tracking: pool_tracking(&results),
                tracking_stabilised: pool_tracking_stabilised(&results),
                paper: Some(e as usize - 1),
            });
            all.extend(results);
        }
        for set in &sets {
            let results = run_batch(&config, set.users.len(), |k| Ok(EpisodeSource::Truth(set.episode(k))), &opts)?;
            rows.push(TableRow {
                label: format!("1 {} ({} wearers)", set.name, results.len()),
                scores: pool(&results),
                tracking: pool_tracking(&results),
                tracking_stabilised: pool_tracking_stabilised(&results),
                paper: None,
            });
            all.extend(results);
        }
        Ok(())
    })?;
    if sets.len() > 1 {
        let real: Vec<_> = all.iter().filter(|r| r.name.contains('/')).cloned().collect();
        rows.push(TableRow {
            label: format!("1 real trajectories, pooled ({} wearers)", real.len()),
            scores: pool(&real),
            tracking: pool_tracking(&real),
            tracking_stabilised: pool_tracking_stabilised(&real),
            paper: None,
        });
    }
    if args.noise_sigma > 0.0 || args.id_swap > 0.0 {
        text.push_str(&format!(
            "noise: σ = {} m, id-swap p = {}, seed {}\n",
            args.noise_sigma, args.id_swap, args.seed
        ));
    }
    text.push_str(&report::format_table(&rows));
    text.push_str(&report::format_tracking(&rows));
    if args.per_scene {
        text.push('\n');
        text.push_str(&report::format_episodes(&all));
    }
    if let Some(out) = &args.out {
        report::write_table_json(&out.join("table.json"), &rows, &all, &config, &opts)?;
    }
    Ok(text)
}

/// The pool that runs episodes or recordings in parallel: `--threads N`,
/// or one worker per core.
pub fn worker_pool(threads: Option<usize>) -> Result<rayon::ThreadPool, EngineError> {
    let threads = threads.unwrap_or(0);
    if threads > 256 {
        return Err(EngineError::Usage(format!("--threads must be at most 256, got {threads}")));
    }
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .map_err(|e| EngineError::Usage(format!("cannot start {threads} threads: {e}")))
}

/// A progress bar on stderr (hidden when it is not a terminal); `template`
/// is indicatif's, with `{bar:30}` for the bar.
pub fn progress_bar(len: u64, template: &str) -> indicatif::ProgressBar {
    let bar = indicatif::ProgressBar::new(len);
    if let Ok(style) = indicatif::ProgressStyle::with_template(template) {
        bar.set_style(style.progress_chars("=> "));
    }
    bar
}

/// Where the shared real data lives: `PEDRISK_DATA`, else `../shared/data`
/// beside the checkout.
pub fn shared_data_dir(manifest_dir: &Path) -> PathBuf {
    std::env::var_os("PEDRISK_DATA").map(PathBuf::from).unwrap_or_else(|| manifest_dir.join("../shared/data"))
}
