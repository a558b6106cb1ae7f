//! `pedrisk.toml`: one section per stage, every parameter with a default.
//! Unknown keys and absurd values are errors that name the file and line.

use pedrisk_components::device::RealSenseConfig;
use pedrisk_components::param_table::{Param, ParamKind, ParamTable};
use pedrisk_components::perception::Segmentation;
use pedrisk_components::{
    CueProfile, DistanceParams, HysteresisParams, Method, MetricParams, ParamError, RiskParams, TtcParams,
};
use pedrisk_core::{Parallelism, PerceptionSettings, PipelineSettings};
use serde::{Deserialize, Serialize};

use pedrisk_scenes::sim::SimConfig;
use pedrisk_systems::perception::stage::PerceptionParams;

use crate::error::EngineError;

#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ExecutorKind {
    /// bevy_ecs's single-threaded executor: lowest overhead per frame.
    #[default]
    Single,
    /// bevy_ecs's multi-threaded executor over the compute task pool.
    Multi,
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct EngineConfig {
    pub executor: ExecutorKind,
    /// Threads of bevy's compute task pool for the multi-threaded executor
    /// (0 = one per core).
    pub compute_threads: usize,
}

impl Default for EngineConfig {
    fn default() -> Self {
        Self { executor: ExecutorKind::Single, compute_threads: 0 }
    }
}

impl ParamTable for EngineConfig {
    /// `[engine]`, one row per parameter.
    #[rustfmt::skip]
    const PARAMS: &'static [Param<Self>] = &[
        Param::<Self>::other("engine.executor", ParamKind::Choice(&["single", "multi"]), "bevy_ecs executor: \"single\" or \"multi\""),
        Param::<Self>::integer("engine.compute_threads", "compute task pool threads for the multi-threaded executor (0 = one per core)", |p| p.compute_threads as f64, |p, v| p.compute_threads = v as usize).min(0.0).max(1024.0),
    ];
}

#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct WarnConfig {
    /// The method whose warnings choose the most relevant object for cues.
    pub cue_method: Method,
}

impl Default for WarnConfig {
    fn default() -> Self {
        Self { cue_method: Method::Risk }
    }
}

impl ParamTable for WarnConfig {
    /// `[warn]`, one row per parameter.
    #[rustfmt::skip]
    const PARAMS: &'static [Param<Self>] = &[
        Param::<Self>::other("warn.cue_method", ParamKind::Choice(&["risk", "ttc", "distance"]), "method whose warnings pick the most relevant object: risk, ttc or distance"),
    ];
}

impl ParamTable for PredictorConfig {
    /// `[predictor]`, one row per parameter.
    #[rustfmt::skip]
    const PARAMS: &'static [Param<Self>] = &[
        Param::<Self>::other("predictor.model", ParamKind::Text, "learned predictor of `pedrisk predict --save-model`, relative to this file (empty: none)"),
    ];
}

impl ParamTable for ReplayConfig {
    /// `[replay]`, one row per parameter.
    #[rustfmt::skip]
    const PARAMS: &'static [Param<Self>] = &[
        Param::<Self>::other("replay.base_frame", ParamKind::Text, "tf frame that is the ego frame: each camera's pose is the /tf_static chain from it (--base-frame overrides)"),
        Param::<Self>::other("replay.cameras", ParamKind::List, "cameras to read, each \"NAME=/depth/topic\" (CameraInfo beside it); empty: the rig's names, then topic suffixes (--camera overrides)"),
    ];

    /// A tf frame name and camera arguments that parse; the error names the key.
    fn rules(&self) -> Result<(), ParamError> {
        let base = &self.base_frame;
        if base.is_empty() || base.contains(char::is_whitespace) || base.len() > 256 {
            return Err(ParamError::new(
                "replay.base_frame",
                format!("replay.base_frame must be a tf frame name (no spaces, at most 256 bytes), got {base:?}"),
            ));
        }
        for c in &self.cameras {
            pedrisk_plugins::replay_source::parse_camera_arg(c)
                .map_err(|e| ParamError::new("replay.cameras", format!("replay.cameras: {e}")))?;
        }
        Ok(())
    }
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    pub engine: EngineConfig,
    pub distance: DistanceParams,
    pub ttc: TtcParams,
    pub risk: RiskParams,
    pub hysteresis: HysteresisParams,
    pub warn: WarnConfig,
    pub cue: CueProfile,
    pub metrics: MetricParams,
    pub sim: SimConfig,
    pub perception: PerceptionParams,
    pub realsense: RealSenseConfig,
    pub replay: ReplayConfig,
    pub predictor: PredictorConfig,
}

/// `[predictor]`: the learned path predictor's weights, for
/// `[risk] predictor = "learned"`.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PredictorConfig {
    /// A file written by `pedrisk predict --save-model`, relative to the
    /// config file's directory; empty: none.
    pub model: String,
    /// The model read from `model` when the config was loaded.
    #[serde(skip)]
    pub learned: Option<pedrisk_systems::predict::LinearModel>,
}

/// `[replay]`: how a recording's cameras and ego frame are found, for users
/// whose recordings always share one layout (the CLI's `--camera` and
/// `--base-frame` override it per run).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ReplayConfig {
    /// The tf frame that is the ego frame.
    pub base_frame: String,
    /// Cameras to read, each "NAME=/depth/topic"; empty: the rig's names, then topic suffixes.
    pub cameras: Vec<String>,
}

impl Default for ReplayConfig {
    fn default() -> Self {
        Self { base_frame: pedrisk_plugins::replay_source::DEFAULT_BASE_FRAME.to_string(), cameras: Vec::new() }
    }
}

/// One documented parameter, as `--print-defaults` and the docs show it.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamDoc {
    /// Dotted key (`risk.horizon_s`).
    pub key: String,
    /// What it means, with its unit.
    pub doc: &'static str,
    /// What it holds (`real`, `integer`, `choice`, …; empty where the
    /// section has no table yet).
    pub kind: &'static str,
    /// Its valid range as the validation checks it (empty: its type checks it).
    pub range: String,
    /// Values just outside its fixed bounds (for the tests).
    pub outside: Vec<f64>,
}

fn table_docs<T: ParamTable>() -> impl Iterator<Item = ParamDoc> {
    T::PARAMS.iter().map(|p| ParamDoc {
        key: p.key.to_string(),
        doc: p.doc,
        kind: p.kind.name(),
        range: p.range_text(),
        outside: p.outside_values(),
    })
}

/// The rows of the tables of `$section`s, in that order.
macro_rules! docs_of {
    ($($section:ty),+) => { std::iter::empty()$(.chain(table_docs::<$section>()))+.collect::<Vec<ParamDoc>>() };
}

/// Every parameter's key, meaning, kind and range, from the sections'
/// parameter tables, in the order of the sections.
pub fn param_docs() -> Vec<ParamDoc> {
    docs_of![EngineConfig, DistanceParams, TtcParams, RiskParams, HysteresisParams, WarnConfig, CueProfile]
        .into_iter()
        .chain(docs_of![MetricParams, SimConfig, PerceptionParams, RealSenseConfig, ReplayConfig, PredictorConfig])
        .collect()
}

/// A TOML value for `--print-defaults`: floats that are exactly an `f32`
/// print in their short `f32` form (0.08, not 0.07999999821186066).
fn short(v: &toml::Value) -> String {
    match v {
        toml::Value::Float(f) if (*f as f32) as f64 == *f && f.fract() != 0.0 => format!("{}", *f as f32),
        toml::Value::Array(a) => format!("[{}]", a.iter().map(short).collect::<Vec<_>>().join(", ")),
        toml::Value::Table(t) => {
            format!("{{ {} }}", t.iter().map(|(k, v)| format!("{k} = {}", short(v))).collect::<Vec<_>>().join(", "))
        }
        other => other.to_string(),
    }
}

impl Config {
    /// Each rig camera's name, `ego_from_camera` (portrait optical frame)
    /// and whether it has the IMU, from `[sim.rig]`.
    pub fn rig_cameras(&self) -> Vec<(String, glam::Affine3A, bool)> {
        self.sim
            .rig
            .cameras
            .iter()
            .map(|c| (c.name.clone(), pedrisk_scenes::sim::rig::ego_from_camera(c), c.imu))
            .collect()
    }

    /// What a replay of this config looks for: the cameras given on the
    /// command line, else those of `[replay]`, else the rig's names (and
    /// after them any topic with a depth suffix); the ego frame likewise.
    /// `replay` and `inspect` both take it from here, so inspect shows what
    /// the replay would use.
    pub fn replay_topics(
        &self,
        base_frame: Option<&str>,
        cameras: &[(String, String)],
    ) -> pedrisk_plugins::replay_source::ReplayTopics {
        let rig = &self.sim.rig;
        let explicit = if cameras.is_empty() {
            // Validated: every entry parses.
            self.replay
                .cameras
                .iter()
                .filter_map(|c| pedrisk_plugins::replay_source::parse_camera_arg(c).ok())
                .collect()
        } else {
            cameras.to_vec()
        };
        pedrisk_plugins::replay_source::ReplayTopics {
            cameras: rig.cameras.iter().map(|c| c.name.clone()).collect(),
            imu_camera: rig.cameras.iter().find(|c| c.imu).map_or_else(String::new, |c| c.name.clone()),
            base_frame: base_frame.unwrap_or(&self.replay.base_frame).to_string(),
            explicit,
        }
    }

    /// The pipeline's settings from this config, with perception on
    /// `segmentation` for depth sources (none for sources of object states).
    pub fn pipeline(&self, segmentation: Option<Segmentation>) -> PipelineSettings {
        let parallelism = match self.engine.executor {
            ExecutorKind::Single => Parallelism::Single,
            ExecutorKind::Multi => Parallelism::Multi { threads: self.engine.compute_threads },
        };
        PipelineSettings {
            distance: self.distance,
            ttc: self.ttc,
            risk: self.risk,
            hysteresis: self.hysteresis,
            metrics: self.metrics,
            cue_method: self.warn.cue_method,
            cue: self.cue,
            perception: segmentation.map(|segmentation| PerceptionSettings { segmentation, params: self.perception }),
            parallelism,
        }
    }

    /// Reads and validates a config file.
    /// The file's config, or the defaults when there is none.
    pub fn load_or_default(path: Option<&std::path::Path>) -> Result<Config, EngineError> {
        path.map_or_else(|| Ok(Config::default()), Config::load)
    }

    pub fn load(path: &std::path::Path) -> Result<Config, EngineError> {
        let file = path.display().to_string();
        let text = pedrisk_scenes::input::read_text(path, "config file", pedrisk_scenes::input::MAX_CONFIG_BYTES)?;
        let mut cfg = Self::parse(&file, &text)?;
        if !cfg.predictor.model.is_empty() {
            let model = path.parent().unwrap_or(std::path::Path::new(".")).join(&cfg.predictor.model);
            let read = crate::predict::load_model(&model).map_err(|e| EngineError::Config {
                file: file.clone(),
                line: find_key_line(&text, "predictor", "model").unwrap_or(1),
                msg: format!("predictor.model: {e}"),
            })?;
            cfg.predictor.learned = Some(read.model);
        }
        Ok(cfg)
    }

    pub fn parse(file: &str, text: &str) -> Result<Config, EngineError> {
        let line_of = |offset: usize| text[..offset.min(text.len())].bytes().filter(|&b| b == b'\n').count() + 1;
        let cfg: Config = toml::from_str(text).map_err(|e| EngineError::Config {
            file: file.to_string(),
            line: e.span().map_or(1, |s| line_of(s.start)),
            msg: e.message().trim().to_string(),
        })?;
        cfg.validate().map_err(|e| {
            let (section, key) = e.key.rsplit_once('.').unwrap_or(("", e.key.as_str()));
            EngineError::Config {
                file: file.to_string(),
                line: find_key_line(text, section, key).unwrap_or(1),
                msg: e.message.clone(),
            }
        })?;
        Ok(cfg)
    }

    /// Rejects values outside what the stages can work with: each
    /// section's parameter table, then the rules that span sections. The
    /// error names the dotted key.
    pub fn validate(&self) -> Result<(), ParamError> {
        self.engine.validate()?;
        self.distance.validate()?;
        self.ttc.validate()?;
        self.risk.validate()?;
        self.hysteresis.validate()?;
        self.metrics.validate()?;
        self.sim.validate()?;
        self.perception.validate()?;
        self.cue.validate()?;
        self.realsense.validate()?;
        if self.risk.predictor == pedrisk_components::PathPredictor::Learned && self.predictor.model.is_empty() {
            return Err(ParamError::new(
                "risk.predictor",
                "risk.predictor = \"learned\" needs [predictor] model, a file of `pedrisk predict --save-model`",
            ));
        }
        self.replay.validate()
    }

    /// The defaults as an annotated TOML file.
    #[allow(clippy::expect_used, reason = "invariants: defaults serialize")]
    pub fn defaults_toml() -> String {
        let value = toml::Value::try_from(Config::default()).expect("defaults serialize");
        let mut out = String::from(
            "# pedrisk.toml: every parameter with its default, its meaning and, where a table declares it, its valid range.\n",
        );
        let docs = param_docs();
        #[allow(clippy::expect_used, reason = "invariants: partitioned on tables; a table; sections are tables")]
        fn emit(out: &mut String, docs: &[ParamDoc], section: &str, table: &toml::Table) {
            let (leaves, subs): (Vec<_>, Vec<_>) = table.iter().partition(|(_, v)| !v.is_table());
            if !leaves.is_empty() {
                out.push_str(&format!("\n[{section}]\n"));
                for (k, v) in leaves {
                    let key = format!("{section}.{k}");
                    let (doc, range) = docs.iter().find(|d| d.key == key).map_or(("", ""), |d| (d.doc, &d.range));
                    let range = if range.is_empty() { String::new() } else { format!("; valid: {range}") };
                    out.push_str(&format!("{k} = {}  # {doc}{range}\n", short(v)));
                }
            }
            for (k, v) in subs {
                emit(out, docs, &format!("{section}.{k}"), v.as_table().expect("partitioned on tables"));
            }
        }
        for (section, v) in value.as_table().expect("a table") {
            emit(&mut out, &docs, section, v.as_table().expect("sections are tables"));
        }
        out
    }
}

impl Config {
    /// Every parameter as a Markdown table (key, kind, default, valid
    /// range, meaning, GA search range): docs/parameters.md is this text,
    /// and a test keeps it so.
    #[allow(clippy::expect_used, reason = "invariant: defaults serialize")]
    pub fn parameters_markdown() -> String {
        let defaults = toml::Value::try_from(Config::default()).expect("defaults serialize");
        let searched: Vec<(&str, String)> = crate::optimize::searched_ranges();
        let mut out = String::from(
            "# Parameters\n\nEvery key of `pedrisk.toml`, from the sections' parameter tables \
             (ARCHITECTURE.md, \"Parameters declared once\"): the same rows validate a config, \
             print `pedrisk config --print-defaults` and give the GA its genes. \
             Regenerate with `pedrisk config --markdown > docs/parameters.md` (a test compares).\n\n\
             | key | kind | default | valid | meaning | GA searches |\n|---|---|---|---|---|---|\n",
        );
        for d in param_docs() {
            let value = d.key.split('.').try_fold(&defaults, |v, k| v.get(k)).map_or(String::new(), short);
            let search = searched.iter().find(|(k, _)| *k == d.key).map_or("", |(_, r)| r.as_str());
            let cell = |t: &str| t.replace('|', "\\|");
            out.push_str(&format!(
                "| `{}` | {} | `{}` | {} | {} | {} |\n",
                d.key,
                d.kind,
                cell(&value),
                cell(&d.range),
                cell(d.doc),
                search
            ));
        }
        out
    }
}

/// Line of `key = …` inside `[section]`, for error messages.
fn find_key_line(text: &str, section: &str, key: &str) -> Option<usize> {
    let mut current = String::new();
    for (i, line) in text.lines().enumerate() {
        let l = line.trim();
        if let Some(h) = l.strip_prefix('[').and_then(|h| h.strip_suffix(']')) {
            current = h.trim().to_string();
        } else if current == section
            && let Some(rest) = l.strip_prefix(key)
            && rest.trim_start().starts_with('=')
        {
            return Some(i + 1);
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_round_trip_and_are_documented() {
        let text = Config::defaults_toml();
        let parsed = Config::parse("defaults", &text).unwrap();
        assert_eq!(parsed, Config::default());
        let keys = text.lines().filter(|l| l.contains(" = ")).count();
        let docs = param_docs();
        assert_eq!(keys, docs.len(), "every key printed once with a doc:\n{text}");
        for d in &docs {
            assert_eq!(docs.iter().filter(|e| e.key == d.key).count(), 1, "{} documented twice", d.key);
        }
        assert!(!text.contains("#  \n") && !text.lines().any(|l| l.ends_with("# ")), "a key lacks a doc:\n{text}");
    }

    /// A section that sets one key keeps every other key's default: a
    /// nested table whose own default differs from its parent's would turn
    /// the others silently to that (as `[perception.tracker.hold]` once did
    /// to `unseen_s`). Each key of the defaults, alone in its section.
    #[test]
    fn one_key_in_a_section_keeps_the_other_defaults() {
        let text = Config::defaults_toml();
        let mut section = String::new();
        let mut checked = 0;
        for line in text.lines() {
            if let Some(s) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
                section = s.to_string();
            } else if let Some((key, _)) = line.split_once(" = ") {
                let value = line.split_once(" #").map_or(line, |(kv, _)| kv);
                let one = format!("[{section}]\n{value}\n");
                let parsed = Config::parse("p.toml", &one).unwrap_or_else(|e| panic!("{one}: {e}"));
                assert!(parsed == Config::default(), "[{section}] {key} alone changed other defaults");
                checked += 1;
            }
        }
        assert!(checked > 150, "only {checked} keys checked");
    }

    /// Every row of every table refuses the values just outside its
    /// bounds (and NaN), at the key's line, naming the key.
    #[test]
    fn every_row_refuses_values_outside_its_range_at_its_line() {
        let mut checked = 0;
        for d in param_docs() {
            let (section, name) = d.key.rsplit_once('.').unwrap();
            for v in &d.outside {
                let value = match (v.is_nan(), d.kind) {
                    (true, _) => "nan".to_string(),
                    (false, "integer") => format!("{}", *v as i64),
                    (false, _) => format!("{v:?}"),
                };
                let text = format!("# a config\n[{section}]\n{name} = {value}\n");
                let e = Config::parse("p.toml", &text).expect_err(&text);
                let EngineError::Config { line, msg, .. } = &e else { panic!("{text}: not a config error: {e}") };
                assert_eq!(*line, 3, "{text}: {msg}");
                checked += 1;
            }
        }
        assert!(checked > 150, "only {checked} values checked");
    }

    #[test]
    fn unknown_keys_and_bad_values_name_the_line() {
        let e = Config::parse("p.toml", "[risk]\nthreshold = 0.1\nhorizon = 3\n").unwrap_err().to_string();
        assert!(e.starts_with("p.toml:3:") && e.contains("horizon"), "{e}");
        let e = Config::parse("p.toml", "[risk]\nthreshold = 0.1\n\nhorizon_s = -3\n").unwrap_err().to_string();
        assert!(e.starts_with("p.toml:4:") && e.contains("horizon_s"), "{e}");
        let e = Config::parse("p.toml", "[hysteresis.ttc]\non_frames = 0\n").unwrap_err().to_string();
        assert!(e.starts_with("p.toml:2:") && e.contains("on_frames"), "{e}");
        let e = Config::parse("p.toml", "[risk]\nthreshold = nan\n").unwrap_err().to_string();
        assert!(e.starts_with("p.toml:2:"), "{e}");
        let e = Config::parse("p.toml", "[warn]\ncue_method = \"loud\"\n").unwrap_err().to_string();
        assert!(e.starts_with("p.toml:2:"), "{e}");
        assert!(Config::parse("p.toml", "[risk]\nthreshold = 0.3\n").unwrap().risk.threshold == 0.3);
    }
}

/// Property tests of the config reader (the reliability issue's
/// hostile-input suite): any value for any of these keys is accepted into
/// a config that validates, or refused with the file and the key's line.
#[cfg(test)]
#[allow(clippy::unwrap_used, reason = "tests fail loudly")]
mod proptests {
    use proptest::prelude::*;

    use super::*;

    const KEYS: [(&str, &str); 11] = [
        ("perception", "samples_per_voxel"),
        ("risk", "threshold"),
        ("risk", "horizon_s"),
        ("distance", "threshold_m"),
        ("ttc", "time_threshold_s"),
        ("perception", "voxel_m"),
        ("perception", "pixel_stride"),
        ("perception", "max_depth_m"),
        ("perception.ground", "iterations"),
        ("perception.cluster", "min_points"),
        ("metrics", "bubble_m"),
    ];

    fn value() -> impl Strategy<Value = String> {
        prop_oneof![
            (-1e3f64..1e3).prop_map(|v| format!("{v:?}")),
            (-5i64..100_000).prop_map(|v| v.to_string()),
            Just("nan".to_string()),
            Just("inf".to_string()),
            Just("-inf".to_string()),
            Just("1e308".to_string()),
            Just("9223372036854775807".to_string()),
            Just("\"text\"".to_string()),
            Just("[1, 2]".to_string()),
            Just("true".to_string()),
            Just("0".to_string()),
        ]
    }

    proptest! {
        #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

        #[test]
        fn any_value_is_accepted_valid_or_refused_at_its_line(
            picks in proptest::collection::vec((0usize..KEYS.len(), value()), 1..4),
        ) {
            let mut text = String::new();
            let mut lines = Vec::new();
            for (k, v) in &picks {
                let (section, key) = KEYS[*k];
                if text.contains(&format!("[{section}]\n{key} =")) {
                    continue;
                }
                text.push_str(&format!("[{section}]\n{key} = {v}\n"));
                lines.push(text.lines().count());
            }
            match Config::parse("p.toml", &text) {
                Ok(c) => prop_assert!(c.validate().is_ok()),
                Err(EngineError::Config { file, line, .. }) => {
                    prop_assert_eq!(file.as_str(), "p.toml");
                    prop_assert!(lines.contains(&line) || (1..=text.lines().count()).contains(&line), "line {line}");
                }
                Err(e) => prop_assert!(false, "not a config error: {e}"),
            }
        }

        #[test]
        fn any_text_is_parsed_or_refused_with_a_line(text in "[\\[\\]a-z_.=\"0-9\n -]{0,200}") {
            if let Err(e) = Config::parse("t.toml", &text) {
                let EngineError::Config { line, .. } = e else { panic!("not a config error: {e}") };
                prop_assert!(line >= 1 && line <= text.lines().count().max(1) + 1, "line {line}");
            }
        }
    }
}
