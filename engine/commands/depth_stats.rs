//! `pedrisk depth-stats`: real depth images (16-bit PNG, mm) against the
//! simulator's `realsense` noise profile.

use std::path::PathBuf;

use clap::Args;

use crate::error::EngineError;

#[derive(Args, Debug)]
pub struct DepthStatsArgs {
    /// Depth PNGs (16-bit greyscale, millimetres, 0 = invalid).
    #[arg(required = true)]
    pub images: Vec<PathBuf>,
    /// The camera's intrinsics and baseline (camera_info.json as in ../shared/data/realsense).
    #[arg(long, value_name = "FILE")]
    pub camera_info: PathBuf,
    #[command(flatten)]
    pub random: pedrisk_lab::batch::Seed,
    /// Fit the `realsense` profile's noise terms (dropout, independent and correlated subpixel error, their growth with range, the independent floor, the correlation length) to the first two images, frames of one static scene; print the table with the fitted profile and its `[sim.depth]` lines.
    #[arg(long)]
    pub fit: bool,
}

/// Runs `depth-stats` and returns what it prints (a markdown table).
pub fn depth_stats(args: &DepthStatsArgs) -> Result<String, EngineError> {
    use pedrisk_plugins::depth_stats::{
        BINS, DepthSummary, Reference, compare_profile, fit_noise, load_camera_info, load_depth_png, summarize,
        temporal_sigma,
    };
    use pedrisk_scenes::sim::render::DepthNoise;
    let cam = load_camera_info(&args.camera_info)?;
    let mut rows: Vec<(String, DepthSummary)> = Vec::new();
    let mut images = Vec::new();
    for p in &args.images {
        let img = load_depth_png(p)?;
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
    let seed = args.random.seed;
    let (noise, label) = if args.fit {
        let [a, b, ..] = &images[..] else {
            return Err(EngineError::Usage("--fit needs two frames of one static scene".into()));
        };
        (fit_noise(&cam, (a, b), seed).0, "fitted `realsense` profile")
    } else {
        (DepthNoise::realsense(), "simulated `realsense` profile")
    };
    let noise = DepthNoise { baseline_m: cam.baseline_m, ..noise };
    let reference = Reference::new(&cam);
    let sim0 = reference.with_noise(&noise, seed, 0);
    rows.push((label.into(), summarize(&sim0, &cam.intrinsics)));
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
    t.push_str(&sigma_row("simulated, frames 0 → 1", &temporal_sigma(&sim0, &reference.with_noise(&noise, seed, 1))));
    t.push_str("\nσ = 1.4826 · median |Δdepth| / √2 over pixels valid in both frames.\n");
    if let [a, b, ..] = &images[..] {
        let m = compare_profile(&reference, &noise, (a, b), &cam.intrinsics, seed);
        let cells = |v: &[Option<f64>]| -> String {
            v.iter().map(|x| x.map_or(" – |".to_string(), |r| format!(" {:+.0} % |", (r - 1.0) * 100.0))).collect()
        };
        t.push_str(&format!(
            "\n| simulated against real | {} |\n|---|{}\n| temporal σ |{}\n| plane residual (25th percentile) |{}\n",
            BINS.iter().map(|(lo, hi)| format!("{lo}–{hi} m")).collect::<Vec<_>>().join(" | "),
            "---|".repeat(BINS.len()),
            cells(&m.temporal),
            cells(&m.residual),
        ));
    }
    if args.fit {
        t.push_str(&format!(
            "\n[sim.depth]\nsubpixel = {}\ncorrelated_subpixel = {}\nrange_exponent = {}\nfloor_mm = {}\ncorrelation_px = {}\ndropout = {}\n",
            noise.subpixel, noise.correlated_subpixel, noise.range_exponent, noise.floor_mm, noise.correlation_px, noise.dropout
        ));
    }
    Ok(t)
}
