//! Per-stage wall-clock timing: a marker system runs between every two
//! stages and charges the time since the previous marker to the stage that
//! just ran. Off by default; the cost when on is one `Instant::now()` per
//! stage boundary.

use std::time::{Duration, Instant};

use bevy_ecs::prelude::*;

use crate::PedriskSet;

#[derive(Resource, Clone, Debug)]
pub struct StageTiming {
    pub enabled: bool,
    pub total: [Duration; PedriskSet::ORDER.len()],
    pub frames: u64,
    last: Option<Instant>,
}

impl Default for StageTiming {
    fn default() -> Self {
        Self { enabled: false, total: [Duration::ZERO; PedriskSet::ORDER.len()], frames: 0, last: None }
    }
}

impl StageTiming {
    pub fn enabled() -> Self {
        Self { enabled: true, ..Self::default() }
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
        }
        if i == PedriskSet::ORDER.len() {
            self.frames += 1;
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

/// Ordering label of the boundary before stage `i`.
#[derive(SystemSet, Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct StageBoundary(pub usize);

pub fn boundary_system(i: usize) -> impl FnMut(ResMut<StageTiming>) {
    move |mut t: ResMut<StageTiming>| t.mark(i)
}
