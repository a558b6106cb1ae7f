#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples fail loudly on a broken invariant"
)]
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Command, Output};

/// Two seconds: a walker ahead, a pole and a missing slab (31 frames).
pub const SHORT_SCENE: &str = r#"
name = "short"
intent = "two seconds: a walker ahead, a pole and a missing slab"
duration_s = 2
[user]
start = [0, 0]
path = [{ to = [3, 0], speed = 1.2 }]
[[objects]]
id = 1
start = [5, 0.3]
path = [{ to = [2, 0.3], speed = 1.0 }]
[[obstacles]]
id = 2
kind = "pole"
at = [3, -1]
radius_m = 0.1
[[obstacles]]
id = 3
kind = "hole"
center = [2.5, 0.8]
size = [0.6, 0.6]
depth_m = 0.15
"#;

pub fn pedrisk(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_pedrisk")).args(args).output().expect("the pedrisk binary runs")
}

/// The shared real data, or None (with a printed notice) when it is absent
/// outside CI. Under CI it must be there.
pub fn shared_data() -> Option<PathBuf> {
    let dir = pedrisk::inputs::shared_data_dir(env!("CARGO_MANIFEST_DIR").as_ref());
    if dir.join("pedestrians").is_dir() {
        return Some(dir);
    }
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("CI=true but the shared data is not at {} (set PEDRISK_DATA)", dir.display());
    }
    eprintln!("notice: skipping, no shared data at {} (set PEDRISK_DATA)", dir.display());
    None
}

pub fn read_csv(path: &std::path::Path) -> (Vec<String>, Vec<csv::StringRecord>) {
    let mut r = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let header = r.headers().unwrap().iter().map(str::to_string).collect();
    let rows = r.records().map(|x| x.unwrap()).collect();
    (header, rows)
}

/// IoU of one method and variant in the first row of a run's table.json.
pub fn table_iou(out: &std::path::Path, method: &str, variant: &str) -> f64 {
    let t: serde_json::Value = serde_json::from_str(&std::fs::read_to_string(out.join("table.json")).unwrap()).unwrap();
    t["rows"][0]["scores"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["method"] == method && s["variant"] == variant)
        .unwrap()["iou"]
        .as_f64()
        .unwrap()
}
