//! The analysis commands: noise sweeps, the correlation matrix, and
//! stopping cleanly on Ctrl-C.
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples fail loudly on a broken invariant"
)]

mod common;

use common::{pedrisk, read_csv};

#[test]
fn noise_sweep_writes_csv_and_plots_and_starts_at_the_clean_run() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let o = pedrisk(&["noise", "--kind", "position", "--reps", "2", "--levels", "3", "--no-real", "--out", out]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (header, rows) = read_csv(&dir.path().join("noise_position.csv"));
    assert_eq!(header, ["dataset", "kind", "level", "method", "variant", "mean_iou", "std_iou", "reps"]);
    // 3 levels × 3 methods × 2 variants.
    assert_eq!(rows.len(), 18);
    // σ = 0 is the clean run: no spread over seeds, and experiment 1's pooled IoU.
    let clean = pedrisk(&["evaluate", "--experiment", "1", "--out", dir.path().join("clean").to_str().unwrap()]);
    assert!(clean.status.success());
    let risk_plain = common::table_iou(&dir.path().join("clean"), "risk", "plain") * 100.0;
    let r0 = rows.iter().find(|r| &r[2] == "0" && &r[3] == "risk" && &r[4] == "plain").unwrap();
    assert!((r0[5].parse::<f64>().unwrap() - risk_plain).abs() < 1e-4, "{r0:?} vs {risk_plain}");
    assert_eq!(r0[6].parse::<f64>().unwrap(), 0.0);
    // Noise hurts: the risk IoU at 0.5 m is below the clean one.
    let r2 = rows.iter().find(|r| &r[2] == "0.5" && &r[3] == "risk" && &r[4] == "plain").unwrap();
    assert!(r2[5].parse::<f64>().unwrap() < risk_plain - 10.0, "{r2:?}");
    let (_, runs) = read_csv(&dir.path().join("noise_position_runs.csv"));
    assert_eq!(runs.len(), 36);
    for ext in ["png", "svg"] {
        let f = dir.path().join(format!("noise_position_scenes.{ext}"));
        assert!(std::fs::metadata(&f).unwrap().len() > 10_000, "{}", f.display());
    }
    let svg = std::fs::read_to_string(dir.path().join("noise_position_scenes.svg")).unwrap();
    assert!(svg.contains("position noise σ (m)") && svg.contains("risk hysteresis"), "axis label and legend");
}

#[test]
fn correlate_writes_a_symmetric_spearman_matrix() {
    let dir = tempfile::tempdir().unwrap();
    let o = pedrisk(&["correlate", "--samples", "12", "--out", dir.path().to_str().unwrap()]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (header, rows) = read_csv(&dir.path().join("spearman.csv"));
    assert_eq!(header.len(), 10, "{header:?}");
    assert_eq!(rows.len(), 9);
    for (i, r) in rows.iter().enumerate() {
        let v: Vec<f64> = r.iter().skip(1).map(|x| x.parse().unwrap()).collect();
        assert!((v[i] - 1.0).abs() < 1e-12);
        for (j, x) in v.iter().enumerate() {
            let y: f64 = rows[j][i + 1].parse().unwrap();
            assert!((x - y).abs() < 1e-12 && x.abs() <= 1.0 + 1e-12);
        }
    }
    let (_, samples) = read_csv(&dir.path().join("correlate_samples.csv"));
    assert_eq!(samples.len(), 12);
    assert!(dir.path().join("spearman.png").is_file() && dir.path().join("spearman.svg").is_file());
}

/// Ctrl-C (SIGINT) lets the sweep finish its level, write complete files and exit 0.
#[cfg(unix)]
#[test]
fn ctrl_c_stops_a_sweep_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_pedrisk"))
        .args(["noise", "--kind", "idswap", "--reps", "3", "--levels", "400", "--no-real", "--threads", "1"])
        .args(["--out", dir.path().to_str().unwrap()])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_secs(3));
    let kill = std::process::Command::new("kill").args(["-INT", &child.id().to_string()]).status().unwrap();
    assert!(kill.success());
    let o = child.wait_with_output().unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{text}\n{}", String::from_utf8_lossy(&o.stderr));
    assert!(text.contains("interrupted"), "{text}");
    let (_, rows) = read_csv(&dir.path().join("noise_idswap.csv"));
    assert!(!rows.is_empty() && rows.len() < 400 * 6, "{} rows", rows.len());
    assert_eq!(rows.len() % 6, 0, "whole levels only");
    assert!(!dir.path().join("noise_idswap.csv.tmp").exists());
}
