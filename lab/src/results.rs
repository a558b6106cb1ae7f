//! `pedrisk table`: the paper's Table I with tuned parameters (5
//! experiments × Risk / TTC / Distance × Plain / Hysteresis /
//! Hysteresis+JPDAF): for every cell the GA tunes the method on the
//! training split and the cell is its IoU on the test split, beside the
//! defaults' and the paper's. `pedrisk results` runs the table, both noise
//! sweeps and the correlation analysis into one directory and rewrites the
//! results section of docs/results.md from them.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;

use clap::Args;
use pedrisk_components::{Method, Variant};
use serde_json::json;

use crate::analysis::{CorrelateArgs, NoiseArgs, NoiseKind, correlate, noise};
use crate::batch::RunSetup;
use crate::config::Config;
use crate::error::EngineError;
use crate::optimize::{
    GaSettings, SearchArg, Selection, Splits, TEST_SCENES, VariantArg, capture, choose_on_validation, genes,
    interrupt_flag, score, toml_fragment, tune, write_atomic,
};
use crate::report::{EXPERIMENT_NAMES, PAPER_TABLE};

#[derive(Args, Debug)]
pub struct TableArgs {
    /// Directory for table.md, table.json and the tuned fragments (tuned/).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Experiments to run (default all five).
    #[arg(long, value_delimiter = ',', default_value = "1,2,3,4,5")]
    pub experiments: Vec<u32>,
    /// GA candidates per generation, per table cell.
    #[arg(long, default_value_t = 24)]
    pub population: usize,
    /// GA generations per table cell.
    #[arg(long, default_value_t = 15)]
    pub generations: usize,
    /// The search: the genetic algorithm, or CMA-ES (λ = --population, --generations generations).
    #[arg(long, value_enum, default_value_t = SearchArg::Ga)]
    pub search: SearchArg,
    /// A generated corpus (`pedrisk scenes --generate N --out DIR`): every cell tunes on the built-in training scenes and DIR/train, chooses among the defaults and each generation's best on DIR/validation, and reports the built-in test scenes and DIR/test.
    #[arg(long, value_name = "DIR")]
    pub corpus: Option<PathBuf>,
    /// Keep a cell's tuned config only when a paired bootstrap over the validation scenes puts it ahead of the defaults in at least this share of resamples (0: whenever it scores higher)
    #[arg(long, default_value_t = crate::optimize::DEFAULT_CONFIDENCE, value_parser = crate::optimize::parse_share)]
    pub confidence: f64,
    #[command(flatten)]
    pub random: crate::batch::Seed,
    #[command(flatten)]
    pub run: crate::batch::RunSetup,
}

/// One cell: test-split IoU with defaults and tuned, training IoU tuned,
/// the validation choice (with a corpus), the tuned values.
struct Cell {
    experiment: u32,
    method: Method,
    variant: Variant,
    test_default: f64,
    test_tuned: f64,
    train_default: f64,
    train_tuned: f64,
    /// (defaults, chosen, what was chosen) on the validation split.
    validation: Option<(f64, f64, String)>,
    values: Vec<(&'static str, f64)>,
}

fn paper(experiment: u32, method: Method, variant: Variant) -> f64 {
    let m = match method {
        Method::Risk => 0,
        Method::Ttc => 1,
        Method::Distance => 2,
    };
    let v = match variant {
        Variant::Plain => 0,
        Variant::Hysteresis => 1,
        Variant::Jpdaf => 2,
    };
    PAPER_TABLE[experiment as usize - 1][v * 3 + m]
}

#[allow(clippy::expect_used, reason = "invariants: json")]
pub fn table(args: &TableArgs) -> Result<String, EngineError> {
    if args.experiments.is_empty() || args.experiments.iter().any(|e| !(1..=5).contains(e)) {
        return Err(EngineError::Usage(format!("--experiments must be among 1–5, got {:?}", args.experiments)));
    }
    if args.population < 4 || args.population > 10_000 || args.generations > 10_000 {
        return Err(EngineError::Usage("--population must be 4–10000 and --generations at most 10000".into()));
    }
    let base = Config::load_or_default(args.run.config.as_deref())?;
    let ga = GaSettings {
        population: args.population,
        generations: args.generations,
        seed: args.random.seed,
        search: args.search,
    };
    let workers = crate::batch::worker_pool(args.run.threads)?;
    let stop = interrupt_flag();
    let cells_per = |e: u32| if e == 1 { 6 } else { 9 };
    let total: u64 = args.experiments.iter().map(|&e| cells_per(e) * (args.generations as u64 + 1)).sum();
    let bar = crate::batch::progress_bar(total, "{msg:>28} [{bar:30}] {percent}% {eta} left");
    let mut cells = Vec::new();
    let splits = Splits::load(args.corpus.as_deref())?;
    workers.install(|| -> Result<(), EngineError> {
        for &e in &args.experiments {
            if stop.load(Ordering::Relaxed) {
                break;
            }
            bar.set_message(format!("experiment {e}: perception"));
            let jpdaf = e > 1;
            let train = capture(&base, e, &splits.train, jpdaf)?;
            let validation = capture(&base, e, &splits.validation, jpdaf)?;
            let test = capture(&base, e, &splits.test, jpdaf)?;
            for m in Method::ALL {
                for v in Variant::ALL {
                    if (v == Variant::Jpdaf && e == 1) || stop.load(Ordering::Relaxed) {
                        continue;
                    }
                    bar.set_message(format!("experiment {e}: {} {}", m.as_str(), v.as_str()));
                    let mut t = tune(&base, m, v, &train, ga, &bar)?;
                    let mut chosen = None;
                    if !validation.is_empty() {
                        let selection = Selection { confidence: args.confidence, seed: args.random.seed };
                        let choice = choose_on_validation(&base, &t, &validation, m, v, selection)?;
                        chosen = Some((choice.validation_default, choice.validation_chosen, choice.label()));
                        t.adopt(choice, m, v);
                    }
                    cells.push(Cell {
                        experiment: e,
                        method: m,
                        variant: v,
                        test_default: score(&base, &test, m, v)?,
                        test_tuned: score(&t.config, &test, m, v)?,
                        train_default: t.train_default,
                        train_tuned: t.train_tuned,
                        validation: chosen,
                        values: t.values,
                    });
                }
            }
        }
        Ok(())
    })?;
    bar.finish_and_clear();

    // Fragments, JSON and markdown.
    for c in &cells {
        let g = genes(c.method, c.variant);
        let integer = |k: &str| g.iter().any(|x| x.key == k && x.integer);
        let head = format!(
            "# pedrisk table: experiment {} {} {}, tuned on the training split; test IoU {:.2} % (defaults {:.2} %)\n",
            c.experiment,
            c.method.as_str(),
            c.variant.as_str(),
            c.test_tuned * 100.0,
            c.test_default * 100.0
        );
        let name = format!("tuned/exp{}_{}_{}.toml", c.experiment, c.method.as_str(), c.variant.as_str());
        write_atomic(&args.out.join(name), format!("{head}\n{}", toml_fragment(&c.values, integer)).as_bytes())?;
    }
    let json_cells: Vec<_> = cells
        .iter()
        .map(|c| {
            json!({
                "experiment": c.experiment,
                "method": c.method.as_str(),
                "variant": c.variant.as_str(),
                "test_iou_tuned": c.test_tuned,
                "test_iou_default": c.test_default,
                "train_iou_default": c.train_default,
                "train_iou_tuned": c.train_tuned,
                "validation_iou_default": c.validation.as_ref().map(|v| v.0),
                "validation_iou_chosen": c.validation.as_ref().map(|v| v.1),
                "validation_choice": c.validation.as_ref().map(|v| v.2.clone()),
                "paper_iou": paper(c.experiment, c.method, c.variant) / 100.0,
                "tuned": c.values.iter().map(|(k, v)| (k.to_string(), json!(v))).collect::<serde_json::Map<_, _>>(),
            })
        })
        .collect();
    let (better, worse, worst) = tally(&cells);
    let j = json!({
        "test_scenes": TEST_SCENES,
        "corpus": args.corpus.as_ref().map(|d| d.display().to_string()),
        "test_scene_count": splits.test.len(),
        "validation_scene_count": splits.validation.len(),
        "cells_better": better,
        "cells_worse": worse,
        "worst_change_points": worst,
        "ga": {"population": args.population, "generations": args.generations, "seed": args.random.seed, "search": args.search.as_str()},
        "interrupted": stop.load(Ordering::Relaxed),
        "cells": json_cells,
    });
    write_atomic(&args.out.join("table.json"), serde_json::to_string_pretty(&j).expect("json").as_bytes())?;
    let md = table_markdown(&cells, args, &splits, (better, worse, worst));
    write_atomic(&args.out.join("table.md"), md.as_bytes())?;
    Ok(md)
}

/// Cells where the tuned parameters beat the defaults on the test split,
/// cells where they lose, and the largest loss (points; 0 when none loses).
fn tally(cells: &[Cell]) -> (usize, usize, f64) {
    let better = cells.iter().filter(|c| c.test_tuned > c.test_default).count();
    let worse = cells.iter().filter(|c| c.test_tuned < c.test_default).count();
    let worst = cells.iter().map(|c| (c.test_tuned - c.test_default) * 100.0).fold(0.0, f64::min);
    (better, worse, worst)
}

fn table_markdown(
    cells: &[Cell],
    args: &TableArgs,
    splits: &Splits,
    (better, worse, worst): (usize, usize, f64),
) -> String {
    let mut md = String::from("| experiment | variant | Risk | TTC | Distance |\n|---|---|---|---|---|\n");
    let mut experiments: Vec<u32> = cells.iter().map(|c| c.experiment).collect();
    experiments.dedup();
    for e in experiments {
        for v in Variant::ALL {
            let row: Vec<&Cell> = Method::ALL
                .iter()
                .filter_map(|&m| cells.iter().find(|c| c.experiment == e && c.method == m && c.variant == v))
                .collect();
            if row.len() < 3 {
                continue;
            }
            let best = row.iter().map(|c| c.test_tuned).fold(f64::NEG_INFINITY, f64::max);
            let cell = |c: &Cell| {
                let ours = format!("{:.2}", c.test_tuned * 100.0);
                let ours = if c.test_tuned == best { format!("**{ours}**") } else { ours };
                format!("{ours} ({:.2}; paper {:.2})", c.test_default * 100.0, paper(e, c.method, v))
            };
            let label = match v {
                Variant::Plain => "Plain",
                Variant::Hysteresis => "Hysteresis",
                Variant::Jpdaf => "Hyst+JPDAF",
            };
            let _ = writeln!(
                md,
                "| {e} {} | {label} | {} | {} | {} |",
                EXPERIMENT_NAMES[e as usize - 1],
                cell(row[0]),
                cell(row[1]),
                cell(row[2])
            );
        }
    }
    let algo = match args.search {
        SearchArg::Ga => "the GA",
        SearchArg::Cmaes => "CMA-ES",
    };
    let protocol = match &args.corpus {
        None => format!(
            "on the test split ({}), with parameters tuned by {algo} on the other ten scenes",
            TEST_SCENES.join(", ")
        ),
        Some(dir) => format!(
            "on the test split ({} scenes: the built-in {} and `{}/test`), with parameters tuned by {algo} \
             on the other ten built-in scenes and `{}/train` ({} scenes), then chosen among the defaults and \
             each generation's best on `{}/validation` ({} scenes)",
            splits.test.len(),
            TEST_SCENES.join(", "),
            dir.display(),
            dir.display(),
            splits.train.len(),
            dir.display(),
            splits.validation.len()
        ),
    };
    let _ = write!(
        md,
        "\nWarning IoU (%) {protocol} (population {}, {} generations, seed {}); in brackets the defaults' IoU \
         on the same scenes and the paper's Table I. Bold: the best method of the row. Tuned against the \
         defaults on the test split: better in {better} of {} cells, worse in {worse}, largest loss {:.2} \
         points.\n",
        args.population,
        args.generations,
        args.random.seed,
        cells.len(),
        worst.abs()
    );
    md
}

#[derive(Args, Debug)]
pub struct ResultsArgs {
    /// Directory for everything (default docs/results).
    #[arg(long, value_name = "DIR", default_value = "docs/results")]
    pub out: PathBuf,
    /// Rewrite the results section of this Markdown file (between its results markers): docs/results.md.
    #[arg(long, value_name = "FILE")]
    pub readme: Option<PathBuf>,
    /// A fast, small run (CI): 2 seeds × 3 levels, 20 samples, GA 4 × 1, experiments 1 and 3.
    #[arg(long)]
    pub quick: bool,
    /// GA population and generations per table cell (42 cells; a candidate of experiments 2–5
    /// takes about 0.2 s here, so 12 × 6 keeps the table near 15 minutes).
    #[arg(long, default_value_t = 12)]
    pub population: usize,
    /// GA generations per table cell (see --population).
    #[arg(long, default_value_t = 6)]
    pub generations: usize,
    /// Wearers of the real trajectories in the noise sweeps.
    #[arg(long, default_value_t = 40)]
    pub real_sample: usize,
    /// Tune the table on a generated corpus with a validation choice (see `pedrisk table --corpus`).
    #[arg(long, value_name = "DIR")]
    pub corpus: Option<PathBuf>,
    /// Worker threads running episodes in parallel (default: one per core).
    #[arg(long)]
    pub threads: Option<usize>,
}

pub const README_BEGIN: &str = "<!-- results:begin (written by `pedrisk results`) -->";
pub const README_END: &str = "<!-- results:end -->";

pub fn results(args: &ResultsArgs) -> Result<String, EngineError> {
    let q = args.quick;
    let out = &args.out;
    let stop = interrupt_flag();
    let mut log = String::new();
    let t = TableArgs {
        out: out.clone(),
        experiments: if q { vec![1, 3] } else { vec![1, 2, 3, 4, 5] },
        population: if q { 4 } else { args.population },
        generations: if q { 1 } else { args.generations },
        corpus: args.corpus.clone(),
        confidence: crate::optimize::DEFAULT_CONFIDENCE,
        search: SearchArg::Ga,
        random: Default::default(),
        run: RunSetup { config: None, threads: args.threads },
    };
    eprintln!("results: Table I with tuned parameters");
    let md = table(&t)?;
    for kind in [NoiseKind::Position, NoiseKind::Idswap] {
        if stop.load(Ordering::Relaxed) {
            break;
        }
        eprintln!("results: noise sweep ({kind:?})");
        log.push_str(&noise(&NoiseArgs {
            kind,
            reps: if q { 2 } else { 30 },
            levels: if q { 3 } else { 11 },
            trajectories: Vec::new(),
            no_real: false,
            real_sample: if q { 10 } else { args.real_sample },
            out: out.clone(),
            run: RunSetup { config: None, threads: args.threads },
            shard: None,
            tracker: false,
        })?);
    }
    if !stop.load(Ordering::Relaxed) {
        eprintln!("results: parameter correlation");
        log.push_str(&correlate(&CorrelateArgs {
            samples: if q { 20 } else { 300 },
            random: Default::default(),
            variant: VariantArg::Plain,
            out: out.clone(),
            run: RunSetup { config: None, threads: args.threads },
        })?);
    }
    let section = results_section(out, args.readme.as_deref(), &md);
    write_atomic(&out.join("results.md"), section.as_bytes())?;
    if let Some(readme) = &args.readme {
        replace_section(readme, &section)?;
        let _ = writeln!(log, "rewrote the results section of {}", readme.display());
    }
    Ok(format!("{section}\n{log}"))
}

/// The section's links are relative to the Markdown file that will hold it
/// (docs/results.md links `results/…`), else to the working directory.
fn results_section(out: &Path, doc: Option<&Path>, table_md: &str) -> String {
    let base = doc.and_then(Path::parent).filter(|p| !p.as_os_str().is_empty());
    let rel = |f: &str| {
        let p = out.join(f);
        base.and_then(|b| p.strip_prefix(b).ok()).unwrap_or(&p).display().to_string()
    };
    let date = std::process::Command::new("date")
        .arg("+%Y-%m-%d")
        .output()
        .ok()
        .and_then(|o| String::from_utf8(o.stdout).ok())
        .map(|s| s.trim().to_string())
        .unwrap_or_default();
    format!(
        "Regenerate with `cargo run --release -- results --readme docs/results.md` (about 35 minutes on this \
         machine; `--quick` for a small run). Measured {date}.\n\n\
         ### Table I with tuned parameters\n\n{table_md}\n\
         ### Robustness to noise on the object states\n\n\
         Mean warning IoU over seeds with a ±1 s.d. band; solid plain, dashed hysteresis; defaults.\n\n\
         ![position noise, scenes]({}) ![position noise, real]({})\n\n\
         ![id swaps, scenes]({}) ![id swaps, real]({})\n\n\
         Data: `{}`, `{}` (and `_runs.csv` per seed).\n\n\
         ### Which risk parameters matter\n\n\
         ![Spearman heatmap]({})\n\n\
         Samples and matrix: `{}`, `{}` (checked against scipy.stats.spearmanr by `scripts/check_spearman.py`).\n",
        rel("noise_position_scenes.png"),
        rel("noise_position_real.png"),
        rel("noise_idswap_scenes.png"),
        rel("noise_idswap_real.png"),
        rel("noise_position.csv"),
        rel("noise_idswap.csv"),
        rel("spearman.png"),
        rel("correlate_samples.csv"),
        rel("spearman.csv"),
    )
}

fn replace_section(readme: &Path, section: &str) -> Result<(), EngineError> {
    let err = |e: std::io::Error| EngineError::Output(format!("{}: {e}", readme.display()));
    let text = std::fs::read_to_string(readme).map_err(err)?;
    let (Some(a), Some(b)) = (text.find(README_BEGIN), text.find(README_END)) else {
        return Err(EngineError::Usage(format!(
            "{}: no results markers ({README_BEGIN} … {README_END})",
            readme.display()
        )));
    };
    if b < a {
        return Err(EngineError::Usage(format!("{}: results markers out of order", readme.display())));
    }
    let new = format!("{}{README_BEGIN}\n{section}{}", &text[..a], &text[b..]);
    write_atomic(readme, new.as_bytes())
}
