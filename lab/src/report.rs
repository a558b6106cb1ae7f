//! report.json per run, table.json pooled, and the Table I layout printed
//! by `pedrisk evaluate`.

use std::path::Path;

use pedrisk_components::{Method, Variant, WarningScores};
use pedrisk_systems::metrics::MotScores;
use serde_json::{Value, json};

use crate::config::Config;
use crate::error::EngineError;
use crate::experiment::{EpisodeResult, RunOptions};
use crate::summary::EpisodeCounts;

/// The paper's Table I (IoU %), rows = experiments 1–5, columns =
/// {Plain, Hysteresis, Hyst+JPDAF} × {Risk, TTC, Distance}.
pub const PAPER_TABLE: [[f64; 9]; 5] = [
    [86.78, 83.99, 69.08, 89.33, 91.39, 76.21, 89.33, 91.39, 76.21],
    [73.00, 75.84, 68.90, 72.86, 77.24, 72.27, 80.64, 80.21, 74.08],
    [66.39, 60.62, 57.59, 66.03, 64.86, 58.81, 74.36, 66.37, 65.90],
    [28.46, 48.88, 36.60, 59.57, 54.68, 48.91, 70.52, 63.33, 61.85],
    [21.43, 17.89, 28.18, 23.58, 24.89, 31.35, 67.00, 51.33, 50.90],
];

pub const EXPERIMENT_NAMES: [&str; 5] =
    ["Scene Object States", "Annotated Simulated", "Simulated", "Annotated Camera (noisy sim.)", "Camera (noisy sim.)"];

fn scores_json(s: &WarningScores) -> Value {
    let mut rows = Vec::new();
    for m in Method::ALL {
        for v in Variant::ALL {
            let c = s.get(m, v);
            if c.tp + c.fp + c.fn_ == 0 && v == Variant::Jpdaf {
                continue;
            }
            rows.push(json!({"method": m.as_str(), "variant": v.as_str(), "tp": c.tp, "fp": c.fp, "fn": c.fn_, "iou": c.iou()}));
        }
    }
    Value::Array(rows)
}

/// A JSON file's text as pedrisk writes it: pretty, with a final newline.
#[allow(clippy::expect_used, reason = "invariants: json values serialize")]
pub fn json_text(value: &Value) -> String {
    serde_json::to_string_pretty(value).expect("json values serialize") + "\n"
}

pub fn write_json(path: &Path, value: &Value) -> Result<(), EngineError> {
    Ok(pedrisk_output::write_atomic(path, json_text(value).as_bytes())?)
}

pub fn write_episode_report(
    dir: &Path,
    r: &EpisodeResult,
    config: &Config,
    opts: &RunOptions,
) -> Result<(), EngineError> {
    let timing: serde_json::Map<String, Value> = r.stage_us.iter().map(|(k, v)| (k.to_string(), json!(v))).collect();
    let value = json!({
        "pedrisk_version": env!("CARGO_PKG_VERSION"),
        "commit": crate::COMMIT,
        "scene": r.name,
        "intent": r.intent,
        "experiment": opts.experiment,
        "frames": r.frames,
        "objects": r.objects,
        "noise": opts.noise,
        "scores": scores_json(&r.scores),
        "tracking": r.tracking,
        "tracking_stabilised": r.tracking_stabilised,
        "replay": r.replay,
        "timing_us_per_frame": timing,
        "wall_s": r.wall_s,
        "warned_track_frames": r.warned_track_frames,
        "warning_onsets": r.warning_onsets,
        "config": config,
    });
    write_json(&dir.join("report.json"), &value)
}

/// One row of the printed table.
pub struct TableRow {
    pub label: String,
    pub scores: WarningScores,
    pub tracking: MotScores,
    pub tracking_stabilised: Option<MotScores>,
    /// The paper's row to print beside it, if comparable.
    pub paper: Option<usize>,
}

/// table.json's value: the pooled rows, every episode's counts, the state
/// noise and the config. Built only from counts, so that a merge of shards
/// ([`crate::summary::merge`]) gives the unsharded file byte for byte.
pub fn table_json(rows: &[TableRow], per_episode: &[EpisodeCounts], noise: &Value, config: &Value) -> Value {
    let rows_json: Vec<Value> = rows
        .iter()
        .map(|r| {
            json!({
                "label": r.label,
                "scores": scores_json(&r.scores),
                "tracking": r.tracking,
                "tracking_stabilised": r.tracking_stabilised,
                "paper_iou_percent": r.paper.map(|i| {
                    let p = PAPER_TABLE[i];
                    json!({
                        "plain": {"risk": p[0], "ttc": p[1], "distance": p[2]},
                        "hysteresis": {"risk": p[3], "ttc": p[4], "distance": p[5]},
                        "jpdaf": {"risk": p[6], "ttc": p[7], "distance": p[8]},
                    })
                }),
            })
        })
        .collect();
    let episodes: Vec<Value> = per_episode
        .iter()
        .map(|e| {
            json!({
                "name": e.name,
                "frames": e.frames,
                "objects": e.objects,
                "scores": scores_json(&e.scores),
                "tracking": e.tracking,
                "tracking_stabilised": e.tracking_stabilised,
            })
        })
        .collect();
    json!({"rows": rows_json, "episodes": episodes, "noise": noise, "config": config})
}

/// Tracking quality per table row (truth objects in the vest's view).
pub fn format_tracking(rows: &[TableRow]) -> String {
    let width = rows.iter().map(|r| r.label.len()).max().unwrap_or(10).max(28);
    let mut out = format!("\n{:width$} |   MOTA   IDF1  ID sw.  misses  false pos.  truth dets\n", "tracking");
    let line = |label: &str, t: &MotScores| {
        format!(
            "{:width$} | {:>6.3} {:>6.3} {:>7} {:>7} {:>11} {:>11}\n",
            label, t.mota, t.idf1, t.id_switches, t.misses, t.false_positives, t.truth_detections
        )
    };
    for r in rows {
        out.push_str(&line(&r.label, &r.tracking));
        if let Some(t) = &r.tracking_stabilised {
            out.push_str(&line("  + particle filter & JPDA", t));
        }
    }
    // Walls and kerbs count in neither MOTA nor IDF1: their own table.
    if rows.iter().any(|r| r.tracking.structure.truth_in_view + r.tracking.structure.segment_detections > 0) {
        out.push_str(&format!(
            "\n{:width$} | recall  false segments/min  segment tracks  truth in view\n",
            "structure (walls, kerbs)"
        ));
        for r in rows {
            let s = &r.tracking.structure;
            out.push_str(&format!(
                "{:width$} | {:>6.3} {:>19.2} {:>15} {:>14}\n",
                r.label,
                s.recall(),
                s.false_per_min(),
                s.segment_tracks,
                s.truth_in_view
            ));
        }
    }
    // Static or moving, as the tracks were classed, against the truth.
    let classed = |m: &pedrisk_systems::metrics::MotionScores| m.still[0] + m.still[1] + m.moving[0] + m.moving[1];
    if rows.iter().any(|r| classed(&r.tracking.motion) > 0) {
        out.push_str(&format!(
            "\n{:width$} | still: static  moving: moving  classed  not classed\n",
            "motion (static or moving)"
        ));
        for r in rows {
            let m = &r.tracking.motion;
            let (still, moving) = m.recalls();
            out.push_str(&format!(
                "{:width$} | {:>13.3} {:>15.3} {:>8} {:>12}\n",
                r.label,
                still,
                moving,
                classed(m),
                m.still[2] + m.moving[2]
            ));
        }
    }
    out
}

fn cell(v: f64, best: bool) -> String {
    format!("{:>6.2}{}", v * 100.0, if best { "*" } else { " " })
}

/// Table I layout: IoU % per block, the best method of each block starred.
pub fn format_table(rows: &[TableRow]) -> String {
    let mut out = String::new();
    let blocks = [Variant::Plain, Variant::Hysteresis, Variant::Jpdaf];
    let width = rows.iter().map(|r| r.label.len()).max().unwrap_or(10).max(28);
    out.push_str(&format!("{:width$} |      Plain: Risk    TTC    Dist |  Hysteresis: Risk    TTC    Dist |  Hyst+JPDAF: Risk    TTC    Dist\n", "IoU %"));
    out.push_str(&format!("{}\n", "-".repeat(width + 102)));
    for r in rows {
        out.push_str(&format!("{:width$} |", r.label));
        for v in blocks {
            let vals: Vec<f64> = Method::ALL.iter().map(|&m| r.scores.get(m, v).iou()).collect();
            let empty = Method::ALL.iter().all(|&m| {
                let c = r.scores.get(m, v);
                c.tp + c.fp + c.fn_ == 0
            });
            if v == Variant::Jpdaf && empty {
                out.push_str(&format!("{:>33}|", "(not run) "));
                continue;
            }
            let best = vals.iter().cloned().fold(f64::MIN, f64::max);
            out.push_str("            ");
            for x in &vals {
                out.push_str(&cell(*x, *x == best));
            }
            out.push_str(" |");
        }
        out.push('\n');
        if let Some(i) = r.paper {
            let p = PAPER_TABLE[i];
            out.push_str(&format!("{:width$} |", "  paper"));
            for b in 0..3 {
                let vals = &p[b * 3..b * 3 + 3];
                let best = vals.iter().cloned().fold(f64::MIN, f64::max);
                out.push_str("            ");
                for x in vals {
                    out.push_str(&cell(*x / 100.0, *x == best));
                }
                out.push_str(" |");
            }
            out.push('\n');
        }
    }
    out
}

/// Per-episode IoU % (Risk / TTC / Distance, plain and hysteresis).
pub fn format_episodes(results: &[EpisodeResult]) -> String {
    let width = results.iter().map(|r| r.name.len()).max().unwrap_or(10).max(16);
    let mut out = format!("{:width$}  frames  objs |  plain: Risk   TTC  Dist |  hyst.: Risk   TTC  Dist\n", "episode");
    for r in results {
        out.push_str(&format!("{:width$}  {:>6}  {:>4} |", r.name, r.frames, r.objects));
        for v in [Variant::Plain, Variant::Hysteresis] {
            out.push_str("       ");
            for m in Method::ALL {
                out.push_str(&format!(" {:>5.1}", r.iou(m, v) * 100.0));
            }
            out.push_str(" |");
        }
        out.truncate(out.trim_end_matches([' ', '|']).len());
        out.push('\n');
    }
    out
}
