//! Rendering speed of the sensor simulator: one frame of the three
//! 480×848 cameras with 20 walkers in view (target: ≥ 60 frames/s on this
//! 2-core machine), clean and with the `realsense` noise profile.
#![allow(missing_docs, reason = "criterion_group! generates undocumented functions")]
#![allow(
    clippy::unwrap_used,
    clippy::expect_used,
    reason = "tests, benches and examples fail loudly on a broken invariant"
)]

use criterion::{Criterion, criterion_group, criterion_main};
use pedrisk_scenes::Scene;
use pedrisk_scenes::sim::render::DepthNoise;
use pedrisk_scenes::sim::{SimConfig, SimFrame, Simulator};

/// 20 walkers spread 2–9 m around the wearer, inside the 170° view, plus a
/// pole and a bench.
pub fn twenty_objects() -> Scene {
    let mut text = String::from(
        "name = \"bench20\"\nintent = \"20 walkers in view\"\nduration_s = 2\n[user]\nstart = [0, 0]\npath = [{ to = [3, 0], speed = 1.2 }]\n",
    );
    for i in 0..20 {
        let a = (-80.0 + 160.0 * i as f64 / 19.0_f64).to_radians();
        let r = 2.0 + 7.0 * ((i * 7) % 20) as f64 / 19.0;
        let (x, y) = (r * a.cos() + 1.0, r * a.sin());
        text.push_str(&format!(
            "[[objects]]\nid = {}\nstart = [{x:.3}, {y:.3}]\npath = [{{ to = [{:.3}, {:.3}], speed = 1.1 }}]\n",
            i + 1,
            x - 2.0 * a.sin(),
            y + 2.0 * a.cos()
        ));
    }
    text.push_str("[[obstacles]]\nid = 100\nkind = \"pole\"\nat = [4, 1.5]\nradius_m = 0.08\n");
    text.push_str("[[obstacles]]\nid = 101\nkind = \"box\"\ncenter = [5, -2]\nsize = [1.6, 0.5]\n");
    Scene::parse("bench20", &text).expect("bench scene parses")
}

fn render(c: &mut Criterion) {
    for (name, depth) in [("clean", DepthNoise::default()), ("realsense", DepthNoise::realsense())] {
        let config = SimConfig { depth, ..SimConfig::default() };
        let mut sim = Simulator::new(twenty_objects(), config, 1).expect("valid simulator");
        let mut frame = SimFrame::default();
        sim.render_frame(0, &mut frame);
        c.bench_function(&format!("sim/render_3x480x848_20_objects_{name}"), |b| {
            b.iter(|| sim.render_frame(0, &mut frame))
        });
    }
}

criterion_group!(benches, render);
criterion_main!(benches);
