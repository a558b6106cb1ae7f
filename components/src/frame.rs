use bevy_ecs::resource::Resource;

/// The frame the schedule is processing. Sources advance it in Ingest.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq)]
pub struct FrameClock {
    /// Index of the frame, from 0.
    pub index: u64,
    /// Sensor time of the frame in nanoseconds.
    pub t_ns: u64,
    /// Nominal frame period in seconds (1/15 for the device).
    pub dt_s: f64,
}

impl FrameClock {
    /// The frame's sensor time in seconds.
    pub fn t_s(&self) -> f64 {
        self.t_ns as f64 * 1e-9
    }
}

/// Set by a source when it has no more frames; the headless runner stops.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct StreamEnd(pub bool);
