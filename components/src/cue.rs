//! Plain data of the Cue stage: the wearer's cue profile (from
//! `pedrisk.toml`) and the cue command the audio output plays.

use bevy_ecs::resource::Resource;
use serde::{Deserialize, Serialize};

/// When cues sound.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CueMode {
    /// Repeat while the warning lasts, faster as danger grows (a parking aid).
    #[default]
    Continuous,
    /// One cue when a warning starts, then quiet (for wall following).
    Onset,
}

/// The `[cue]` section: the wearer's profile.
#[derive(Resource, Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CueProfile {
    /// Continuous repetition or one cue per warning onset.
    pub mode: CueMode,
    /// Output gain, 0–1.
    pub volume: f32,
    /// Repetitions per second at full urgency, and at none.
    pub max_rate_hz: f32,
    /// Repetitions per second at no urgency.
    pub min_rate_hz: f32,
    /// Length of one beep, ms.
    pub beep_ms: f32,
    /// Pitch of the object, hole and degraded-sensor cues, Hz.
    pub object_hz: f32,
    /// Pitch of the hole cue, Hz.
    pub hole_hz: f32,
    /// Pitch of the degraded-sensor cue, Hz.
    pub degraded_hz: f32,
    /// Interaural delay at 90° azimuth, µs (0: level panning only).
    pub interaural_delay_us: f32,
    /// Closeness is 1 at `near_m` and 0 at `far_m`.
    pub near_m: f32,
    /// Closeness is 0 from this distance on, m.
    pub far_m: f32,
    /// Holes and drop-offs nearer than this are announced, m.
    pub hole_range_m: f32,
    /// A degraded sensor is announced after it has lasted this long, s. The
    /// default outlasts the IMU's levelling window at start-up (2.2 s).
    pub degraded_after_s: f32,
}

impl Default for CueProfile {
    fn default() -> Self {
        Self {
            mode: CueMode::Continuous,
            volume: 0.5,
            max_rate_hz: 8.0,
            min_rate_hz: 1.5,
            beep_ms: 60.0,
            object_hz: 880.0,
            hole_hz: 330.0,
            degraded_hz: 220.0,
            interaural_delay_us: 0.0,
            near_m: 0.5,
            far_m: 4.0,
            hole_range_m: 2.0,
            degraded_after_s: 2.5,
        }
    }
}

impl CueProfile {
    /// Repetitions per second at `urgency` (clamped to 0–1): linear from
    /// `min_rate_hz` to `max_rate_hz`, so strictly rising when max > min.
    pub fn rate_hz(&self, urgency: f32) -> f32 {
        let u = if urgency.is_finite() { urgency.clamp(0.0, 1.0) } else { 1.0 };
        self.min_rate_hz + (self.max_rate_hz - self.min_rate_hz) * u
    }

    /// 1 at `near_m` or nearer, 0 at `far_m` or farther.
    pub fn closeness(&self, distance_m: f64) -> f32 {
        if !distance_m.is_finite() {
            return 0.0;
        }
        (((self.far_m as f64 - distance_m) / (self.far_m - self.near_m) as f64).clamp(0.0, 1.0)) as f32
    }

    /// Every value in a usable range; the message names the key.
    pub fn validate(&self) -> Result<(), crate::ParamError> {
        let f = |v: f32, lo: f32, hi: f32| v.is_finite() && v >= lo && v <= hi;
        let checks: [(bool, &str, &str); 9] = [
            (f(self.volume, 0.0, 1.0), "cue.volume", "cue.volume must be in [0, 1]"),
            (f(self.max_rate_hz, 0.1, 20.0), "cue.max_rate_hz", "cue.max_rate_hz must be in [0.1, 20] Hz"),
            (
                f(self.min_rate_hz, 0.1, 20.0) && self.min_rate_hz <= self.max_rate_hz,
                "cue.min_rate_hz",
                "cue.min_rate_hz must be in [0.1, max_rate_hz] Hz",
            ),
            (
                f(self.beep_ms, 5.0, 1000.0) && self.beep_ms * 1e-3 * self.max_rate_hz < 1.0,
                "cue.beep_ms",
                "cue.beep_ms must be in [5, 1000] ms and shorter than one repetition at max_rate_hz",
            ),
            (
                [self.object_hz, self.hole_hz, self.degraded_hz].iter().all(|&h| f(h, 50.0, 8000.0)),
                "cue.object_hz",
                "cue.object_hz, hole_hz and degraded_hz must be in [50, 8000] Hz",
            ),
            (
                f(self.interaural_delay_us, 0.0, 1000.0),
                "cue.interaural_delay_us",
                "cue.interaural_delay_us must be in [0, 1000] µs",
            ),
            (
                f(self.near_m, 0.0, 100.0) && f(self.far_m, 0.0, 100.0) && self.far_m > self.near_m,
                "cue.near_m",
                "cue.near_m and far_m must be in [0, 100] m with far_m > near_m",
            ),
            (f(self.hole_range_m, 0.0, 100.0), "cue.hole_range_m", "cue.hole_range_m must be in [0, 100] m"),
            (
                f(self.degraded_after_s, 0.0, 600.0),
                "cue.degraded_after_s",
                "cue.degraded_after_s must be in [0, 600] s",
            ),
        ];
        checks.iter().find(|(ok, ..)| !ok).map_or(Ok(()), |(_, key, msg)| Err(crate::ParamError::new(*key, *msg)))
    }
}

/// What a cue announces, most important first.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum CueKind {
    #[default]
    /// Nothing to announce.
    Silence,
    /// The most relevant warned object.
    Object,
    /// A hole or drop-off ahead.
    Hole,
    /// A camera missing, no ground found, or an IMU gap.
    Degraded,
}

impl CueKind {
    /// The kind's name in files.
    pub fn as_str(self) -> &'static str {
        match self {
            CueKind::Silence => "silence",
            CueKind::Object => "object",
            CueKind::Hole => "hole",
            CueKind::Degraded => "degraded",
        }
    }

    /// The kind as a byte (for the audio thread's atomics).
    pub fn code(self) -> u8 {
        self as u8
    }

    /// The kind of byte `c` (unknown codes are silence).
    pub fn from_code(c: u8) -> CueKind {
        match c {
            1 => CueKind::Object,
            2 => CueKind::Hole,
            3 => CueKind::Degraded,
            _ => CueKind::Silence,
        }
    }
}

/// The Cue stage's output for this frame: what to play, from where, how
/// often. An audio output reads it (through atomics) each buffer.
#[derive(Resource, Clone, Copy, Debug, Default, PartialEq)]
pub struct CueCommand {
    /// What to announce.
    pub kind: CueKind,
    /// Direction of the cue in the ego frame, rad (positive to the left).
    pub azimuth_rad: f32,
    /// 0–1: risk or closeness, whichever is higher.
    pub urgency: f32,
    /// Repetitions per second while `repeat` is set.
    pub rate_hz: f32,
    /// Pitch, Hz.
    pub tone_hz: f32,
    /// Output gain, 0–1.
    pub volume: f32,
    /// Continuous profile: repeat at `rate_hz` while `kind` is not silence.
    pub repeat: bool,
    /// Cues started so far (onset profile): the output plays one cue per
    /// increment, even when several start in one frame.
    pub onsets: u32,
}
