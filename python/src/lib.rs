//! `pedrisk._pedrisk`: the Rust side of the Python package.
//!
//! Thin by design: each function builds the same arguments the CLI builds
//! and calls the same code (`pedrisk::commands`, the risk stage's
//! `assess_all`), so a notebook and the CLI cannot disagree. Results that
//! cross process boundaries (Dask) are JSON text (a run's
//! `pedrisk_lab::summary::Summary`), which pickles and merges exactly. Every
//! error comes back as a `pedrisk.PedriskError` (or `ValueError` for a
//! badly shaped array), never as a panic.

use std::path::PathBuf;

use numpy::{PyArray1, PyReadonlyArray1, PyReadonlyArray2};
use pedrisk::commands::evaluate::{EvaluateArgs, VelocityArg, evaluate_with};
use pedrisk::commands::replay::{ReplayArgs, replay_with};
use pedrisk_components::ObjectState;
use pedrisk_lab::EngineError;
use pedrisk_lab::summary::{Summary, merge};
use pedrisk_systems::assess::risk::{RiskScratch, assess_all};
use pyo3::exceptions::{PyException, PyValueError};
use pyo3::prelude::*;
use rayon::prelude::*;

pyo3::create_exception!(
    _pedrisk,
    PedriskError,
    PyException,
    "An error pedrisk reports: a bad input, config or file (the CLI's exit code 2), or a failed write (1)."
);

fn py_err(e: EngineError) -> PyErr {
    PedriskError::new_err(e.to_string())
}

/// A pedrisk configuration (`pedrisk.toml`), validated as the CLI does.
#[pyclass(module = "pedrisk", frozen)]
struct Config {
    inner: pedrisk_lab::Config,
    /// The TOML it was read from ("" for the defaults): what pickles.
    source: String,
}

#[pymethods]
impl Config {
    /// The defaults, or the TOML text given.
    #[new]
    #[pyo3(signature = (toml = None))]
    fn new(toml: Option<&str>) -> PyResult<Self> {
        Self::from_toml(toml.unwrap_or(""))
    }

    /// Parses TOML text (unknown keys and out-of-range values are errors).
    #[staticmethod]
    fn from_toml(text: &str) -> PyResult<Self> {
        let inner = pedrisk_lab::Config::parse("<toml>", text).map_err(py_err)?;
        Ok(Config { inner, source: text.to_string() })
    }

    /// Reads a `pedrisk.toml` file.
    #[staticmethod]
    fn load(path: PathBuf) -> PyResult<Self> {
        let text =
            std::fs::read_to_string(&path).map_err(|e| PedriskError::new_err(format!("{}: {e}", path.display())))?;
        let inner = pedrisk_lab::Config::parse(&path.display().to_string(), &text).map_err(py_err)?;
        Ok(Config { inner, source: text })
    }

    /// The TOML text this config was made from.
    fn to_toml(&self) -> String {
        self.source.clone()
    }

    /// Every parameter, defaults filled in, as JSON text (`pedrisk.Config.to_dict` parses it).
    fn to_json(&self) -> String {
        serde_json::to_string(&self.inner).unwrap_or_default()
    }

    /// Every parameter, defaults filled in, as a dict.
    fn to_dict<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyAny>> {
        py.import("json")?.call_method1("loads", (self.to_json(),))
    }

    /// The fingerprint run.json and summary.json record.
    fn fingerprint(&self) -> String {
        pedrisk_lab::batch::config_fingerprint(&self.inner)
    }

    fn __reduce__(slf: &Bound<'_, Self>) -> PyResult<(Py<PyAny>, (String,))> {
        let py = slf.py();
        let ctor = py.get_type::<Config>().getattr("from_toml")?.unbind();
        Ok((ctor, (slf.get().source.clone(),)))
    }

    fn __repr__(&self) -> String {
        format!("pedrisk.Config(fingerprint={:?})", pedrisk_lab::batch::config_fingerprint(&self.inner))
    }
}

fn config_or_default(config: Option<&Bound<'_, Config>>) -> pedrisk_lab::Config {
    config.map_or_else(pedrisk_lab::Config::default, |c| c.get().inner.clone())
}

/// Collision risk R_i of every object, as the pipeline's risk stage
/// computes it. `states` is an (N, 4) array of [px, py, vx, vy] in the
/// wearer's frame (m, m/s); objects of one frame compete for the wearer
/// (the survival term), so `frames` (N integers, equal for the objects of
/// one frame, each frame's rows contiguous) says which rows belong
/// together; without it all N rows are one frame.
#[pyfunction]
#[pyo3(signature = (states, config = None, frames = None))]
fn risk<'py>(
    py: Python<'py>,
    states: PyReadonlyArray2<'py, f64>,
    config: Option<&Bound<'py, Config>>,
    frames: Option<PyReadonlyArray1<'py, i64>>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let view = states.as_array();
    let shape = view.shape();
    if shape.len() != 2 || shape[1] != 4 {
        return Err(PyValueError::new_err(format!(
            "states must be an (N, 4) array of px, py, vx, vy; got shape {shape:?}"
        )));
    }
    let n = shape[0];
    let rows: Vec<ObjectState> =
        (0..n).map(|i| ObjectState::new(view[[i, 0]], view[[i, 1]], view[[i, 2]], view[[i, 3]])).collect();
    if let Some(i) = rows.iter().position(|s| !s.is_finite()) {
        return Err(PyValueError::new_err(format!("states row {i} is not finite")));
    }
    let frame_ids: Option<Vec<i64>> = match &frames {
        Some(f) => {
            let f = f.as_array();
            if f.len() != n {
                return Err(PyValueError::new_err(format!("frames has {} entries for {n} states", f.len())));
            }
            Some(f.iter().copied().collect())
        }
        None => None,
    };
    // Each frame's rows contiguous: a frame seen twice would silently be scored as two.
    let mut spans: Vec<(usize, usize)> = Vec::new();
    match &frame_ids {
        None => spans.push((0, n)),
        Some(ids) => {
            let mut seen = std::collections::HashSet::new();
            let mut start = 0;
            for i in 1..=n {
                if i == n || ids[i] != ids[start] {
                    if !seen.insert(ids[start]) {
                        return Err(PyValueError::new_err(format!(
                            "frame {} appears in two separate runs of rows; sort the states by frame",
                            ids[start]
                        )));
                    }
                    spans.push((start, i));
                    start = i;
                }
            }
        }
    }
    let params = config_or_default(config).risk;
    // Frames are independent: blocks of them run on rayon's threads, each
    // with its own scratch; the output does not depend on the thread count.
    let out = py.detach(move || {
        let blocks: Vec<Vec<f64>> = spans
            .par_chunks(256)
            .map(|block| {
                let mut scratch = RiskScratch::default();
                let mut risks = Vec::with_capacity(block.iter().map(|(a, b)| b - a).sum());
                for &(a, b) in block {
                    scratch.states.clear();
                    scratch.states.extend_from_slice(&rows[a..b]);
                    scratch.covariances.clear();
                    assess_all(&params, &mut scratch);
                    risks.extend_from_slice(&scratch.risks);
                }
                risks
            })
            .collect();
        blocks.concat()
    });
    Ok(PyArray1::from_vec(py, out))
}

/// What a run returns: the printed report, its summary (JSON) and its
/// table.json text (None when nothing was scored).
type RunOutput = (String, String, Option<String>);

fn outputs(text: String, summary: &Summary) -> PyResult<RunOutput> {
    let json = serde_json::to_string(summary).map_err(|e| PedriskError::new_err(e.to_string()))?;
    Ok((text, json, summary.table_json().map(|t| pedrisk_lab::report::json_text(&t))))
}

fn velocity(v: &str) -> PyResult<VelocityArg> {
    Ok(match v {
        "auto" => VelocityArg::Auto,
        "tracker" => VelocityArg::Tracker,
        "differenced" => VelocityArg::Differenced,
        "truth" => VelocityArg::Truth,
        other => {
            return Err(PyValueError::new_err(format!(
                "velocity {other:?}: expected auto, tracker, differenced or truth"
            )));
        }
    })
}

/// `pedrisk evaluate`: built-in scenes (one experiment, 1–5, default 1: the
/// CLI without `--experiment` runs all five), scene files, or
/// real trajectory files (`t_s,id,x_m,y_m`).
#[pyfunction]
#[pyo3(signature = (*, trajectories = Vec::new(), scenes = Vec::new(), scene_files = Vec::new(), builtin = false, experiment = 1, config = None, noise_sigma = 0.0, id_swap = 0.0, seed = 0, velocity = "auto", jpdaf = true, max_gap_s = None, shard = None, threads = None, out = None))]
#[allow(clippy::too_many_arguments, reason = "the CLI's options, as keyword arguments")]
fn evaluate(
    py: Python<'_>,
    trajectories: Vec<PathBuf>,
    scenes: Vec<String>,
    scene_files: Vec<PathBuf>,
    builtin: bool,
    experiment: u32,
    config: Option<&Bound<'_, Config>>,
    noise_sigma: f64,
    id_swap: f64,
    seed: u64,
    velocity: &str,
    jpdaf: bool,
    max_gap_s: Option<f64>,
    shard: Option<String>,
    threads: Option<usize>,
    out: Option<PathBuf>,
) -> PyResult<RunOutput> {
    let args = EvaluateArgs {
        experiments: vec![experiment],
        scenes,
        scene_files,
        trajectories,
        max_gap_s: max_gap_s.unwrap_or(EvaluateArgs::default().max_gap_s),
        builtin,
        noise_sigma,
        id_swap,
        random: pedrisk_lab::batch::Seed { seed },
        velocity: self::velocity(velocity)?,
        run: pedrisk_lab::batch::RunSetup { config: None, threads },
        output: pedrisk_lab::batch::RunOut { out, force: false },
        no_jpdaf: !jpdaf,
        shard,
        ..Default::default()
    };
    let config = config_or_default(config);
    let (text, summary) = py.detach(|| evaluate_with(&args, &config)).map_err(py_err)?;
    outputs(text, &summary)
}

/// `pedrisk replay`: recordings (rosbag2 MCAP) through the pipeline. A
/// recording that fails is listed in the summary's `failed`.
#[pyfunction]
#[pyo3(signature = (recordings, *, config = None, masks = false, single_pass = false, base_frame = None, shard = None, threads = None, out = None))]
#[allow(clippy::too_many_arguments, reason = "the CLI's options, as keyword arguments")]
fn replay(
    py: Python<'_>,
    recordings: Vec<PathBuf>,
    config: Option<&Bound<'_, Config>>,
    masks: bool,
    single_pass: bool,
    base_frame: Option<String>,
    shard: Option<String>,
    threads: Option<usize>,
    out: Option<PathBuf>,
) -> PyResult<RunOutput> {
    if recordings.is_empty() {
        return Err(PyValueError::new_err("replay needs at least one recording"));
    }
    let args = ReplayArgs {
        recordings,
        masks,
        output: pedrisk_lab::batch::RunOut { out, force: false },
        run: pedrisk_lab::batch::RunSetup { config: None, threads },
        single_pass,
        base_frame,
        shard,
        ..Default::default()
    };
    let config = config_or_default(config);
    let (text, _failed, summary) = py.detach(|| replay_with(&args, &config)).map_err(py_err)?;
    outputs(text, &summary)
}

/// Pools the summaries (JSON texts) of the shards of one run into the
/// whole run's: the same table, byte for byte, as the unsharded run.
#[pyfunction]
fn merge_summaries(py: Python<'_>, summaries: Vec<String>) -> PyResult<RunOutput> {
    let merged = py
        .detach(|| {
            let parts = summaries
                .iter()
                .enumerate()
                .map(|(i, text)| {
                    Ok((format!("summary {}", i + 1), Summary::parse(&format!("summary {}", i + 1), text)?))
                })
                .collect::<Result<Vec<_>, EngineError>>()?;
            merge(parts)
        })
        .map_err(py_err)?;
    if merged.sweep.is_some() {
        return Err(PedriskError::new_err(
            "a noise sweep merges into files: use `pedrisk merge` on the shard directories",
        ));
    }
    outputs(merged.printed(), &merged)
}

/// The version of the Rust engine.
#[pyfunction]
fn version() -> &'static str {
    env!("CARGO_PKG_VERSION")
}

#[pymodule]
fn _pedrisk(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("PedriskError", m.py().get_type::<PedriskError>())?;
    m.add_class::<Config>()?;
    m.add_function(wrap_pyfunction!(risk, m)?)?;
    m.add_function(wrap_pyfunction!(evaluate, m)?)?;
    m.add_function(wrap_pyfunction!(replay, m)?)?;
    m.add_function(wrap_pyfunction!(merge_summaries, m)?)?;
    m.add_function(wrap_pyfunction!(version, m)?)?;
    Ok(())
}
