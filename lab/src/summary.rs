//! Sharded batch runs and their exact merge.
//!
//! A batch (`evaluate`, `replay`) is a list of work units: episodes or
//! recordings, numbered in the order the unsharded run takes them. Shard
//! K of N runs the units u with u mod N = K − 1: a split that depends only
//! on the input list, never on the machine, and that interleaves, so that a
//! directory of long and short recordings sorted by name still balances.
//!
//! Every pooled number pedrisk reports (IoU, CLEAR-MOT, IDF1) is a ratio of
//! sums of per-episode counts, so a run's table is a function of its
//! episodes' counts and of the table's layout. A [`Summary`] holds exactly
//! that: the layout ([`RowPlan`]s), the per-episode counts, and what must be
//! equal for two shards to belong to one run (command, version, inputs,
//! settings, config). [`merge`] checks that, pools the episodes in unit
//! order, and rebuilds the table through the same code the unsharded run
//! uses ([`Summary::rows`], [`Summary::table_json`], [`Summary::printed`]),
//! so the merged `table.json` is the unsharded one byte for byte.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use pedrisk_components::WarningScores;
use pedrisk_systems::metrics::MotScores;
use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::error::EngineError;
use crate::report::{self, TableRow};

/// The file each sharded (or any `--out`) batch run writes beside `table.json`.
pub const SUMMARY_FILE: &str = "summary.json";
/// Bumped when the layout of [`Summary`] changes; merge refuses others.
pub const SUMMARY_FORMAT: u32 = 1;

/// Shard `index` (1-based) of `count`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    pub index: usize,
    pub count: usize,
}

impl Shard {
    /// Parses `--shard K/N` (1 ≤ K ≤ N ≤ 100 000) or `--shard auto`
    /// (array-job environment, [`Shard::from_env`]).
    pub fn parse(text: &str) -> Result<Shard, EngineError> {
        if text == "auto" {
            return Shard::from_env(|k| std::env::var(k).ok());
        }
        let bad = || EngineError::Usage(format!("--shard {text:?}: expected K/N with 1 ≤ K ≤ N (e.g. 2/8), or auto"));
        let (k, n) = text.split_once('/').ok_or_else(bad)?;
        let (index, count) = (k.trim().parse::<usize>().map_err(|_| bad())?, n.trim().parse().map_err(|_| bad())?);
        Shard::new(index, count).ok_or_else(bad)
    }

    /// A valid shard, or None.
    pub fn new(index: usize, count: usize) -> Option<Shard> {
        ((1..=100_000).contains(&count) && (1..=count).contains(&index)).then_some(Shard { index, count })
    }

    /// The shard of an array job: Slurm's `SLURM_ARRAY_TASK_ID` and
    /// `SLURM_ARRAY_TASK_COUNT` (ids counted from `SLURM_ARRAY_TASK_MIN`,
    /// so `--array=0-7` and `--array=1-8` both work), or a Kubernetes
    /// Indexed Job's `JOB_COMPLETION_INDEX` (from 0) with the count in
    /// `PEDRISK_SHARD_COUNT` (Kubernetes does not export `completions`; the
    /// manifest sets it). `PEDRISK_SHARD=K/N` overrides both.
    pub fn from_env(get: impl Fn(&str) -> Option<String>) -> Result<Shard, EngineError> {
        let num = |key: &str| -> Result<Option<usize>, EngineError> {
            get(key)
                .map(|v| {
                    v.trim().parse::<usize>().map_err(|_| EngineError::Usage(format!("{key}={v:?} is not a number")))
                })
                .transpose()
        };
        if let Some(explicit) = get("PEDRISK_SHARD") {
            return Shard::parse(&explicit).map_err(|e| EngineError::Usage(format!("PEDRISK_SHARD: {e}")));
        }
        let (index0, count, from) = if let (Some(id), Some(count)) =
            (num("SLURM_ARRAY_TASK_ID")?, num("SLURM_ARRAY_TASK_COUNT")?)
        {
            let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            (id.checked_sub(min), count, "SLURM_ARRAY_TASK_ID/SLURM_ARRAY_TASK_COUNT")
        } else if let Some(index) = num("JOB_COMPLETION_INDEX")? {
            let count = num("PEDRISK_SHARD_COUNT")?.ok_or_else(|| {
                EngineError::Usage(
                    "--shard auto: JOB_COMPLETION_INDEX is set but PEDRISK_SHARD_COUNT is not (set it to the Job's completions)"
                        .into(),
                )
            })?;
            (Some(index), count, "JOB_COMPLETION_INDEX/PEDRISK_SHARD_COUNT")
        } else {
            return Err(EngineError::Usage(
                "--shard auto: no array-job environment (SLURM_ARRAY_TASK_ID and SLURM_ARRAY_TASK_COUNT, \
                 JOB_COMPLETION_INDEX and PEDRISK_SHARD_COUNT, or PEDRISK_SHARD=K/N)"
                    .into(),
            ));
        };
        index0.and_then(|i| Shard::new(i + 1, count)).ok_or_else(|| {
            EngineError::Usage(format!("--shard auto: {from} do not give a shard between 1 and the count"))
        })
    }

    /// Whether work unit `unit` (0-based, in the unsharded order) is this shard's.
    pub fn owns(&self, unit: usize) -> bool {
        unit % self.count == self.index - 1
    }
}

/// `--shard` as the commands take it: absent is the whole run.
pub fn owns(shard: Option<Shard>, unit: usize) -> bool {
    shard.is_none_or(|s| s.owns(unit))
}

/// One table row: which episodes it pools and how it is labelled.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RowPlan {
    /// The label, with `{n}` standing for the number of episodes pooled.
    pub label: String,
    /// The groups (scene set, trajectory file, recordings) it pools.
    pub groups: Vec<u32>,
    /// Only episodes that carried ground truth (replays of plain recordings are not scored).
    #[serde(default)]
    pub with_truth_only: bool,
    /// The paper's row to print beside it.
    pub paper: Option<usize>,
}

/// The counts of one episode, all that the table needs of it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpisodeCounts {
    /// Its place in the unsharded run.
    pub unit: usize,
    pub group: u32,
    pub name: String,
    pub frames: u64,
    pub objects: usize,
    pub scores: WarningScores,
    pub tracking: MotScores,
    pub tracking_stabilised: Option<MotScores>,
}

impl EpisodeCounts {
    pub fn new(unit: usize, group: u32, r: &crate::experiment::EpisodeResult) -> Self {
        EpisodeCounts {
            unit,
            group,
            name: r.name.clone(),
            frames: r.frames,
            objects: r.objects,
            scores: r.scores,
            tracking: r.tracking.clone(),
            tracking_stabilised: r.tracking_stabilised.clone(),
        }
    }
}

/// A unit that failed (a recording that could not be read).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FailedUnit {
    pub unit: usize,
    pub input: String,
    pub error: String,
}

/// What a batch run (or one shard of it) measured, in raw counts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Summary {
    pub pedrisk_summary: u32,
    pub command: String,
    pub version: String,
    /// Every input of the whole run (not only this shard's), in order.
    pub inputs: Vec<String>,
    /// The options that change the numbers (experiment, noise, …).
    pub settings: Value,
    pub config_fingerprint: String,
    pub config: Value,
    /// The state noise as table.json records it.
    pub noise: Value,
    /// Work units of the whole run.
    pub units: usize,
    /// None: the whole run.
    pub shard: Option<Shard>,
    /// Printed before the table (e.g. the noise line of `evaluate`).
    pub preamble: String,
    pub rows: Vec<RowPlan>,
    /// This shard's episodes, in unit order.
    pub episodes: Vec<EpisodeCounts>,
    pub failed: Vec<FailedUnit>,
    /// A noise sweep's layout (its outputs are CSVs and plots, not a table).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sweep: Option<SweepPlan>,
    /// A noise sweep's cells, in unit order.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub cells: Vec<SweepCell>,
}

/// The layout of a noise sweep: its levels, seeds and datasets.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepPlan {
    /// `position` or `idswap`.
    pub unit: String,
    pub x_label: String,
    pub what_noise: String,
    pub levels: Vec<f64>,
    pub reps: u64,
    /// (name, what it is, for the plot title).
    pub datasets: Vec<(String, String)>,
}

/// One (dataset, level, seed) cell of a noise sweep: its pooled counts.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SweepCell {
    pub unit: usize,
    pub dataset: usize,
    pub level: usize,
    pub rep: usize,
    pub scores: WarningScores,
}

/// What identifies a run, for [`Summary::begin`].
pub struct RunIdentity<'a> {
    pub command: &'a str,
    pub inputs: Vec<String>,
    pub settings: Value,
    pub config: &'a crate::config::Config,
    pub noise: Value,
    pub units: usize,
    pub shard: Option<Shard>,
}

impl Summary {
    /// An empty summary of a run (episodes are pushed as they finish).
    pub fn begin(id: RunIdentity<'_>) -> Summary {
        let config = serde_json::to_value(id.config).unwrap_or(Value::Null);
        Summary {
            pedrisk_summary: SUMMARY_FORMAT,
            command: id.command.to_string(),
            version: env!("CARGO_PKG_VERSION").to_string(),
            inputs: id.inputs,
            settings: id.settings,
            config_fingerprint: crate::batch::config_fingerprint(id.config),
            config,
            noise: id.noise,
            units: id.units,
            shard: id.shard,
            preamble: String::new(),
            rows: Vec::new(),
            episodes: Vec::new(),
            failed: Vec::new(),
            sweep: None,
            cells: Vec::new(),
        }
    }

    /// Writes what the run's command writes into `dir` and returns what it
    /// prints: summary.json and table.json (a table), or the CSVs and plots
    /// (a noise sweep).
    pub fn write_outputs(&self, dir: &Path) -> Result<String, EngineError> {
        if self.sweep.is_some() {
            crate::analysis::write_sweep(dir, self, false)
        } else {
            self.write(dir)?;
            Ok(self.printed())
        }
    }

    /// The table's rows: each plan pools its episodes; a row with none is
    /// left out (a shard may hold none of a file's wearers).
    pub fn rows(&self) -> Vec<TableRow> {
        self.rows
            .iter()
            .filter_map(|plan| {
                let members: Vec<&EpisodeCounts> = self
                    .episodes
                    .iter()
                    .filter(|e| plan.groups.contains(&e.group))
                    .filter(|e| !plan.with_truth_only || e.tracking.truth_detections > 0)
                    .collect();
                if members.is_empty() {
                    return None;
                }
                let mut scores = WarningScores::default();
                let mut tracking = MotScores::default();
                let mut stabilised: Option<MotScores> = None;
                for e in &members {
                    scores.merge(&e.scores);
                    tracking.merge(&e.tracking);
                    if let Some(t) = &e.tracking_stabilised {
                        stabilised.get_or_insert_with(MotScores::default).merge(t);
                    }
                }
                Some(TableRow {
                    label: plan.label.replace("{n}", &members.len().to_string()),
                    scores,
                    tracking,
                    tracking_stabilised: stabilised,
                    paper: plan.paper,
                })
            })
            .collect()
    }

    /// table.json: the pooled rows, every episode, the noise and the config.
    pub fn table_json(&self) -> Option<Value> {
        let rows = self.rows();
        (!rows.is_empty()).then(|| report::table_json(&rows, &self.episodes, &self.noise, &self.config))
    }

    /// The table as the command prints it (empty when nothing was scored).
    pub fn printed(&self) -> String {
        let rows = self.rows();
        if rows.is_empty() {
            return String::new();
        }
        format!("{}{}{}", self.preamble, report::format_table(&rows), report::format_tracking(&rows))
    }

    /// Writes `summary.json` and, when something was scored, `table.json` into `dir`.
    pub fn write(&self, dir: &Path) -> Result<(), EngineError> {
        let text = serde_json::to_string_pretty(self).map_err(|e| EngineError::Output(format!("summary: {e}")))?;
        pedrisk_output::write_atomic(&dir.join(SUMMARY_FILE), (text + "\n").as_bytes())?;
        if let Some(table) = self.table_json() {
            report::write_json(&dir.join("table.json"), &table)?;
        }
        Ok(())
    }

    /// Reads a summary: `summary.json` in `path`, or `path` itself.
    pub fn load(path: &Path) -> Result<Summary, EngineError> {
        let file = if path.is_dir() { path.join(SUMMARY_FILE) } else { path.to_path_buf() };
        let text = std::fs::read_to_string(&file).map_err(|e| {
            EngineError::Usage(format!("{}: {e} (a shard's --out directory holds {SUMMARY_FILE})", file.display()))
        })?;
        Summary::parse(&file.display().to_string(), &text)
    }

    /// Parses a summary's JSON text; `name` says where it came from in errors.
    pub fn parse(name: &str, text: &str) -> Result<Summary, EngineError> {
        let value: Value = serde_json::from_str(text).map_err(|e| EngineError::Usage(format!("{name}: {e}")))?;
        match value.get("pedrisk_summary").and_then(Value::as_u64) {
            Some(v) if v == u64::from(SUMMARY_FORMAT) => {}
            Some(v) => {
                return Err(EngineError::Usage(format!(
                    "{name}: summary format {v}, this pedrisk reads {SUMMARY_FORMAT}"
                )));
            }
            None => return Err(EngineError::Usage(format!("{name}: not a pedrisk summary (no pedrisk_summary)"))),
        }
        let summary: Summary = serde_json::from_value(value).map_err(|e| EngineError::Usage(format!("{name}: {e}")))?;
        let units = summary.episodes.iter().map(|e| e.unit).chain(summary.cells.iter().map(|c| c.unit));
        for unit in units {
            if unit >= summary.units || !owns(summary.shard, unit) {
                return Err(EngineError::Usage(format!("{name}: work unit {unit} is not this shard's")));
            }
        }
        if let Some(plan) = &summary.sweep
            && summary.cells.iter().any(|c| c.dataset >= plan.datasets.len() || c.level >= plan.levels.len())
        {
            return Err(EngineError::Usage(format!("{name}: a cell names a dataset or level the sweep does not have")));
        }
        Ok(summary)
    }
}

/// The first key at which two JSON values differ, as a dotted path.
fn first_difference(a: &Value, b: &Value, path: &str) -> Option<String> {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let keys: std::collections::BTreeSet<&String> = x.keys().chain(y.keys()).collect();
            keys.into_iter().find_map(|k| {
                let sub = if path.is_empty() { k.clone() } else { format!("{path}.{k}") };
                match (x.get(k), y.get(k)) {
                    (Some(p), Some(q)) => first_difference(p, q, &sub),
                    _ => Some(sub),
                }
            })
        }
        _ if a == b => None,
        _ => Some(if path.is_empty() { "(value)".into() } else { path.into() }),
    }
}

/// Pools shards of one run into the summary of the whole run, refusing
/// shards of different runs, a shard given twice, a missing shard, or a
/// shard in which a unit failed. `names` say where each summary came from.
pub fn merge(parts: Vec<(String, Summary)>) -> Result<Summary, EngineError> {
    let refuse = |msg: String| Err(EngineError::Usage(format!("merge: {msg}")));
    let Some((first_name, first)) = parts.first() else {
        return refuse("no shards given".into());
    };
    for (name, s) in &parts[1..] {
        let differs = |what: &str, a: String, b: String| {
            refuse(format!("{first_name} and {name} are not shards of one run: {what} {a} against {b}"))
        };
        if s.command != first.command {
            return differs("command", first.command.clone(), s.command.clone());
        }
        if s.version != first.version {
            return differs("pedrisk version", first.version.clone(), s.version.clone());
        }
        if s.inputs != first.inputs {
            let at = first.inputs.iter().zip(&s.inputs).position(|(a, b)| a != b);
            let detail = match at {
                Some(i) => format!("input {} is {:?} against {:?}", i + 1, first.inputs[i], s.inputs[i]),
                None => format!("{} inputs against {}", first.inputs.len(), s.inputs.len()),
            };
            return refuse(format!(
                "{first_name} and {name} are not shards of one run: different input lists ({detail})"
            ));
        }
        if s.config_fingerprint != first.config_fingerprint || s.config != first.config {
            let key = first_difference(&first.config, &s.config, "").unwrap_or_default();
            return refuse(format!(
                "{first_name} and {name} are not shards of one run: different configs (config fingerprint {} against {}; first difference at {key})",
                first.config_fingerprint, s.config_fingerprint
            ));
        }
        if let Some(key) = first_difference(&first.settings, &s.settings, "") {
            return refuse(format!(
                "{first_name} and {name} are not shards of one run: different settings ({key}: {} against {})",
                pointer(&first.settings, &key),
                pointer(&s.settings, &key)
            ));
        }
        if s.units != first.units
            || s.rows != first.rows
            || s.noise != first.noise
            || s.preamble != first.preamble
            || s.sweep != first.sweep
        {
            return refuse(format!("{first_name} and {name} are not shards of one run: different work lists"));
        }
    }
    // Every shard 1..=N exactly once (or one unsharded run).
    let count = first.shard.map_or(1, |s| s.count);
    let mut seen: BTreeMap<usize, &str> = BTreeMap::new();
    for (name, s) in &parts {
        let Some(shard) = s.shard.or((count == 1 && parts.len() == 1).then_some(Shard { index: 1, count: 1 })) else {
            return refuse(format!("{name} is a whole run, not a shard; merge it alone or not at all"));
        };
        if shard.count != count {
            return refuse(format!("{first_name} is one of {count} shards, {name} one of {}", shard.count));
        }
        if let Some(other) = seen.insert(shard.index, name) {
            return refuse(format!("shard {}/{count} given twice ({other} and {name})", shard.index));
        }
        if let Some(f) = s.failed.first() {
            return refuse(format!(
                "{name}: {} unit(s) failed, e.g. {}: {} (re-run that shard)",
                s.failed.len(),
                f.input,
                f.error
            ));
        }
    }
    let missing: Vec<String> = (1..=count).filter(|k| !seen.contains_key(k)).map(|k| format!("{k}/{count}")).collect();
    if !missing.is_empty() {
        return refuse(format!("shard(s) {} missing", missing.join(", ")));
    }
    let mut merged = first.clone();
    merged.shard = None;
    merged.episodes = parts.iter().flat_map(|(_, s)| s.episodes.iter().cloned()).collect();
    merged.episodes.sort_by_key(|e| e.unit);
    merged.cells = parts.iter().flat_map(|(_, s)| s.cells.iter().cloned()).collect();
    merged.cells.sort_by_key(|c| c.unit);
    let mut units: Vec<usize> =
        merged.episodes.iter().map(|e| e.unit).chain(merged.cells.iter().map(|c| c.unit)).collect();
    units.sort_unstable();
    units.dedup();
    let held = merged.episodes.len() + merged.cells.len();
    if units.len() != held {
        return refuse("a work unit appears in two shards".into());
    }
    // An interrupted shard holds fewer units than it owns.
    if held != merged.units {
        let short = parts
            .iter()
            .find(|(_, s)| s.episodes.len() + s.cells.len() != units_of(s.shard, s.units).len())
            .map_or_else(String::new, |(name, _)| format!(" ({name} is short)"));
        return refuse(format!("the shards hold {held} of the run's {} work units{short}", merged.units));
    }
    Ok(merged)
}

fn pointer(v: &Value, dotted: &str) -> String {
    let ptr = format!("/{}", dotted.replace('.', "/"));
    v.pointer(&ptr).map_or_else(|| "(absent)".into(), Value::to_string)
}

/// Loads the summaries in `dirs` and merges them ([`merge`]).
pub fn merge_dirs(dirs: &[PathBuf]) -> Result<Summary, EngineError> {
    let parts =
        dirs.iter().map(|d| Ok((d.display().to_string(), Summary::load(d)?))).collect::<Result<_, EngineError>>()?;
    merge(parts)
}

/// The settings of a run as a JSON object, for [`RunIdentity::settings`].
pub fn settings(pairs: &[(&str, Value)]) -> Value {
    Value::Object(pairs.iter().map(|(k, v)| (k.to_string(), v.clone())).collect())
}

/// The units (0-based, of `units`) that shard `shard` runs, in order.
pub fn units_of(shard: Option<Shard>, units: usize) -> Vec<usize> {
    (0..units).filter(|&u| owns(shard, u)).collect()
}

#[cfg(test)]
mod tests {
    use serde_json::json;

    use super::*;

    #[test]
    fn shards_split_the_units_exactly_once() {
        for n in 1..6 {
            let mut all: Vec<usize> = (1..=n).flat_map(|k| units_of(Shard::new(k, n), 17)).collect();
            all.sort_unstable();
            assert_eq!(all, (0..17).collect::<Vec<_>>());
        }
    }

    #[test]
    fn shard_arguments_and_array_job_environments() {
        assert_eq!(Shard::parse("2/3").ok(), Shard::new(2, 3));
        for bad in ["0/3", "4/3", "3", "a/b", "1/0", ""] {
            assert!(Shard::parse(bad).is_err(), "{bad}");
        }
        let env = |pairs: &'static [(&'static str, &'static str)]| {
            move |k: &str| pairs.iter().find(|(key, _)| *key == k).map(|(_, v)| v.to_string())
        };
        let slurm = Shard::from_env(env(&[
            ("SLURM_ARRAY_TASK_ID", "4"),
            ("SLURM_ARRAY_TASK_COUNT", "4"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
        ]));
        assert_eq!(slurm.ok(), Shard::new(4, 4));
        let slurm0 = Shard::from_env(env(&[("SLURM_ARRAY_TASK_ID", "0"), ("SLURM_ARRAY_TASK_COUNT", "4")]));
        assert_eq!(slurm0.ok(), Shard::new(1, 4));
        let k8s = Shard::from_env(env(&[("JOB_COMPLETION_INDEX", "2"), ("PEDRISK_SHARD_COUNT", "3")]));
        assert_eq!(k8s.ok(), Shard::new(3, 3));
        assert!(Shard::from_env(env(&[("JOB_COMPLETION_INDEX", "2")])).is_err());
        assert!(Shard::from_env(env(&[("JOB_COMPLETION_INDEX", "3"), ("PEDRISK_SHARD_COUNT", "3")])).is_err());
        assert!(Shard::from_env(env(&[])).is_err());
    }

    #[test]
    fn first_difference_names_the_key() {
        let a = json!({"risk": {"threshold": 0.1, "steps": 30}, "x": 1});
        let b = json!({"risk": {"threshold": 0.2, "steps": 30}, "x": 1});
        assert_eq!(first_difference(&a, &b, "").as_deref(), Some("risk.threshold"));
        assert_eq!(first_difference(&a, &a, ""), None);
    }
}
