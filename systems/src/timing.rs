//! Per-stage wall-clock timing: a marker system runs between every two
//! stages and charges the time since the previous marker to the stage that
//! just ran. Off by default; the cost when on is one `Instant::now()` per
//! stage boundary.

use std::time::{Duration, Instant};

use bevy_ecs::prelude::*;

use crate::PedriskSet;

const STAGES: usize = PedriskSet::ORDER.len();

/// Latencies in logarithmic bins 2 % wide, from 1 ns to about 20 s: a fixed
/// 10 KB whatever the run's length, quantiles within 1 %.
#[derive(Clone, Debug)]
pub struct LatencyHistogram {
    bins: Box<[u32; HIST_BINS]>,
    /// Samples recorded.
    pub count: u64,
    /// Their sum, ns.
    pub sum_ns: u128,
    /// The longest, ns.
    pub max_ns: u64,
}

const HIST_BINS: usize = 1200;
const HIST_RATIO: f64 = 1.02;

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self { bins: Box::new([0; HIST_BINS]), count: 0, sum_ns: 0, max_ns: 0 }
    }
}

impl LatencyHistogram {
    /// Records one duration.
    pub fn record(&mut self, d: Duration) {
        let ns = d.as_nanos().min(u64::MAX as u128) as u64;
        let bin = if ns <= 1 { 0 } else { ((ns as f64).ln() / HIST_RATIO.ln()) as usize };
        self.bins[bin.min(HIST_BINS - 1)] += 1;
        self.count += 1;
        self.sum_ns += ns as u128;
        self.max_ns = self.max_ns.max(ns);
    }

    /// The `q` quantile (0–1), µs: the geometric centre of its bin.
    pub fn quantile_us(&self, q: f64) -> f64 {
        if self.count == 0 {
            return 0.0;
        }
        let rank = ((q.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (i, &n) in self.bins.iter().enumerate() {
            seen += n as u64;
            if seen >= rank {
                return HIST_RATIO.powf(i as f64 + 0.5) * 1e-3;
            }
        }
        self.max_ns as f64 * 1e-3
    }

    /// The mean, µs.
    pub fn mean_us(&self) -> f64 {
        if self.count == 0 { 0.0 } else { self.sum_ns as f64 / self.count as f64 * 1e-3 }
    }
}

/// Per-frame latency distributions: each stage, and the pipeline from
/// depth frames in memory to cue commands (Fuse through Cue).
#[derive(Clone, Debug, Default)]
pub struct StageHistograms {
    /// One histogram per stage.
    pub stages: [LatencyHistogram; STAGES],
    /// The whole schedule.
    pub pipeline: LatencyHistogram,
    frame: [Duration; STAGES],
}

/// Time spent in each stage, from the boundaries between them.
#[derive(Resource, Clone, Debug)]
pub struct StageTiming {
    /// Whether the boundaries measure.
    pub enabled: bool,
    /// Total time per stage.
    pub total: [Duration; STAGES],
    /// Frames measured.
    pub frames: u64,
    last: Option<Instant>,
    /// With [`StageTiming::with_histograms`]: per-frame distributions.
    pub histograms: Option<Box<StageHistograms>>,
}

impl Default for StageTiming {
    fn default() -> Self {
        Self { enabled: false, total: [Duration::ZERO; STAGES], frames: 0, last: None, histograms: None }
    }
}

impl StageTiming {
    /// Timing on, without histograms.
    pub fn enabled() -> Self {
        Self { enabled: true, ..Self::default() }
    }

    /// Enabled, keeping every frame's stage latencies in histograms.
    pub fn with_histograms() -> Self {
        Self { enabled: true, histograms: Some(Box::default()), ..Self::default() }
    }

    /// Called at the boundary before stage `i` (i = ORDER.len() after the last).
    pub fn mark(&mut self, i: usize) {
        if !self.enabled {
            return;
        }
        let now = Instant::now();
        if i > 0
            && let Some(last) = self.last
        {
            self.total[i - 1] += now - last;
            if let Some(h) = &mut self.histograms {
                h.frame[i - 1] = now - last;
            }
        }
        if i == STAGES {
            self.frames += 1;
            if let Some(h) = &mut self.histograms {
                let fuse = PedriskSet::Fuse as usize;
                let cue = PedriskSet::Cue as usize;
                h.pipeline.record(h.frame[fuse..=cue].iter().sum());
                for (hist, d) in h.stages.iter_mut().zip(h.frame) {
                    hist.record(d);
                }
            }
        }
        self.last = Some(now);
    }

    /// (stage name, mean µs per frame) for every stage.
    pub fn mean_us(&self) -> Vec<(&'static str, f64)> {
        PedriskSet::ORDER
            .iter()
            .zip(self.total.iter())
            .map(|(s, d)| (s.name(), if self.frames == 0 { 0.0 } else { d.as_secs_f64() * 1e6 / self.frames as f64 }))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn histogram_quantiles_within_two_percent() {
        let mut h = LatencyHistogram::default();
        for us in 1..=1000u64 {
            h.record(Duration::from_micros(us));
        }
        let close = |a: f64, b: f64| (a / b - 1.0).abs() < 0.02;
        assert!(close(h.quantile_us(0.5), 500.0), "{}", h.quantile_us(0.5));
        assert!(close(h.quantile_us(0.99), 990.0), "{}", h.quantile_us(0.99));
        assert!(close(h.mean_us(), 500.5));
        assert_eq!(LatencyHistogram::default().quantile_us(0.5), 0.0);
    }
}

/// Ordering label of the boundary before stage `i`.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct StageBoundary(pub usize);

/// The system at boundary `i`, which closes stage `i − 1` and opens stage `i`.
pub fn boundary_system(i: usize) -> impl FnMut(ResMut<StageTiming>) {
    move |mut t: ResMut<StageTiming>| t.mark(i)
}
