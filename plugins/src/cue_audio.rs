//! Cue commands into stereo sound: the synthesiser shared by the sound-card
//! output (`audio_out`, feature `audio`) and the offline WAV renderer.
//!
//! * A cue is a sine beep with raised-cosine attack and release, at the
//!   command's pitch, repeated at its rate (continuous profile) or played
//!   once per counted onset (onset profile).
//! * Direction: equal-power panning. Azimuth θ (positive to the left) maps
//!   to a pan p = −θ/(π/2) clamped to [−1, 1], and the gains are
//!   gL = cos φ, gR = sin φ with φ = (p + 1)·π/4, so gL² + gR² = 1 at
//!   every angle and an object 60° to the left gives L/R energy cot²(15°).
//!   An optional interaural delay (`interaural_delay_us` · |sin θ|) delays
//!   the far ear.
//! * The command reaches the audio thread through [`CueShared`], a set of
//!   atomics: the callback never locks or allocates.

use std::f32::consts::{FRAC_PI_2, FRAC_PI_4, TAU};
use std::sync::atomic::{AtomicBool, AtomicU8, AtomicU32, Ordering};

use pedrisk_components::{CueCommand, CueKind};

/// The latest cue command, readable from a real-time thread.
#[derive(Debug, Default)]
pub struct CueShared {
    kind: AtomicU8,
    azimuth: AtomicU32,
    rate: AtomicU32,
    tone: AtomicU32,
    volume: AtomicU32,
    repeat: AtomicBool,
    onsets: AtomicU32,
    itd_us: AtomicU32,
}

impl CueShared {
    pub fn new(interaural_delay_us: f32) -> Self {
        let s = Self::default();
        s.itd_us.store(interaural_delay_us.to_bits(), Ordering::Relaxed);
        s
    }

    /// Publishes a command (the engine's side). Fields are read one by one;
    /// a buffer may mix two consecutive commands, which is inaudible.
    pub fn publish(&self, c: &CueCommand) {
        self.azimuth.store(c.azimuth_rad.to_bits(), Ordering::Relaxed);
        self.rate.store(c.rate_hz.to_bits(), Ordering::Relaxed);
        self.tone.store(c.tone_hz.to_bits(), Ordering::Relaxed);
        self.volume.store(c.volume.to_bits(), Ordering::Relaxed);
        self.repeat.store(c.repeat, Ordering::Relaxed);
        self.kind.store(c.kind.code(), Ordering::Relaxed);
        self.onsets.store(c.onsets, Ordering::Release);
    }

    fn load(&self) -> Params {
        let f = |a: &AtomicU32| f32::from_bits(a.load(Ordering::Relaxed));
        let onsets = self.onsets.load(Ordering::Acquire);
        Params {
            kind: CueKind::from_code(self.kind.load(Ordering::Relaxed)),
            azimuth: f(&self.azimuth),
            rate: f(&self.rate),
            tone: f(&self.tone),
            volume: f(&self.volume),
            repeat: self.repeat.load(Ordering::Relaxed),
            onsets,
            itd_us: f(&self.itd_us),
        }
    }
}

#[derive(Clone, Copy)]
struct Params {
    kind: CueKind,
    azimuth: f32,
    rate: f32,
    tone: f32,
    volume: f32,
    repeat: bool,
    onsets: u32,
    itd_us: f32,
}

/// Left and right gains of the equal-power law for an azimuth (rad,
/// positive to the left).
pub fn pan_gains(azimuth_rad: f32) -> (f32, f32) {
    let a = if azimuth_rad.is_finite() { azimuth_rad } else { 0.0 };
    let p = (-a / FRAC_PI_2).clamp(-1.0, 1.0);
    let phi = (p + 1.0) * FRAC_PI_4;
    (phi.cos(), phi.sin())
}

/// The beep currently sounding.
#[derive(Clone, Copy, Debug)]
struct Beep {
    /// Samples since it started.
    pos: u32,
    tone: f32,
    gains: (f32, f32),
    /// Delay of the left and right channel, samples.
    delay: (u32, u32),
}

/// Renders cue commands into interleaved stereo f32 samples.
#[derive(Debug)]
pub struct CueSynth {
    sample_rate: u32,
    beep_len: u32,
    ramp: u32,
    beep: Option<Beep>,
    /// Samples since the last beep started (for the repetition period).
    since_start: u32,
    played_onsets: u32,
}

impl CueSynth {
    pub fn new(sample_rate: u32, beep_ms: f32) -> Self {
        let sr = sample_rate.max(1000);
        let beep_len = ((beep_ms.clamp(5.0, 1000.0) * 1e-3) * sr as f32) as u32;
        Self {
            sample_rate: sr,
            beep_len,
            ramp: (beep_len / 6).max(1),
            beep: None,
            since_start: u32::MAX / 2,
            played_onsets: 0,
        }
    }

    pub fn sample_rate(&self) -> u32 {
        self.sample_rate
    }

    /// Fills `out` (interleaved L, R) from the shared command. Real-time
    /// safe: no allocation, no lock, bounded work per sample.
    pub fn fill(&mut self, shared: &CueShared, out: &mut [f32]) {
        let p = shared.load();
        let mut pending = p.onsets.wrapping_sub(self.played_onsets);
        let active = p.kind != CueKind::Silence && p.volume > 0.0;
        let rate = if p.rate.is_finite() { p.rate.clamp(0.1, 50.0) } else { 1.0 };
        let period = (self.sample_rate as f32 / rate) as u32;
        // Onset cues are spaced like the fastest continuous ones.
        let min_gap = self.beep_len + self.beep_len / 2;
        let volume = if p.volume.is_finite() { p.volume.clamp(0.0, 1.0) } else { 0.0 };
        for frame in out.chunks_exact_mut(2) {
            if self.beep.is_none() && active {
                let due =
                    if p.repeat { self.since_start >= period } else { pending > 0 && self.since_start >= min_gap };
                if due {
                    self.beep = Some(self.start_beep(&p));
                    self.since_start = 0;
                    if !p.repeat {
                        pending -= 1;
                    }
                }
            }
            // An onset that arrives while silent (or with continuous cues)
            // is consumed, so a later onset-only stretch does not replay it.
            if p.repeat || !active {
                pending = 0;
            }
            let (l, r) = match self.beep {
                Some(mut b) => {
                    let s = (self.sample(&b, b.delay.0), self.sample(&b, b.delay.1));
                    b.pos += 1;
                    let done = b.pos >= self.beep_len + b.delay.0.max(b.delay.1);
                    self.beep = if done { None } else { Some(b) };
                    (s.0 * b.gains.0 * volume, s.1 * b.gains.1 * volume)
                }
                None => (0.0, 0.0),
            };
            frame[0] = l;
            frame[1] = r;
            self.since_start = self.since_start.saturating_add(1);
        }
        self.played_onsets = p.onsets.wrapping_sub(pending);
    }

    fn start_beep(&self, p: &Params) -> Beep {
        let itd = if p.itd_us.is_finite() { p.itd_us.clamp(0.0, 1000.0) } else { 0.0 };
        let d = (itd * 1e-6 * p.azimuth.sin().abs() * self.sample_rate as f32).round() as u32;
        // The far ear hears it later: a source on the left delays the right.
        let delay = if p.azimuth > 0.0 { (0, d) } else { (d, 0) };
        Beep { pos: 0, tone: if p.tone.is_finite() { p.tone } else { 880.0 }, gains: pan_gains(p.azimuth), delay }
    }

    fn sample(&self, b: &Beep, delay: u32) -> f32 {
        let Some(i) = b.pos.checked_sub(delay).filter(|&i| i < self.beep_len) else { return 0.0 };
        let ramp = self.ramp as f32;
        let env = if i < self.ramp {
            0.5 - 0.5 * (std::f32::consts::PI * i as f32 / ramp).cos()
        } else if i >= self.beep_len - self.ramp {
            let k = (self.beep_len - 1 - i) as f32;
            0.5 - 0.5 * (std::f32::consts::PI * k / ramp).cos()
        } else {
            1.0
        };
        let t = i as f32 / self.sample_rate as f32;
        env * (TAU * b.tone * t).sin()
    }
}

/// Renders a run's cue commands (one per frame, with its sensor time) into
/// a 16-bit stereo WAV file, as the audio output would have played them.
pub fn render_wav(
    path: &std::path::Path,
    commands: &[(f64, CueCommand)],
    beep_ms: f32,
    interaural_delay_us: f32,
    sample_rate: u32,
) -> Result<WavSummary, String> {
    let err = |e: &dyn std::fmt::Display| format!("{}: {e}", path.display());
    let spec =
        hound::WavSpec { channels: 2, sample_rate, bits_per_sample: 16, sample_format: hound::SampleFormat::Int };
    // Only a regular file is replaced, whole or not at all, and a failed
    // write leaves nothing behind (pedrisk_output).
    pedrisk_output::write_via(path, |tmp| {
        write_wav(tmp, spec, commands, beep_ms, interaural_delay_us, sample_rate)
            .map_err(|e| crate::OutputError(err(&e)))
    })
    .map_err(|e: crate::OutputError| e.0)
}

/// The body of [`render_wav`], into `tmp`.
fn write_wav(
    tmp: &std::path::Path,
    spec: hound::WavSpec,
    commands: &[(f64, CueCommand)],
    beep_ms: f32,
    interaural_delay_us: f32,
    sample_rate: u32,
) -> Result<WavSummary, hound::Error> {
    let mut w = hound::WavWriter::create(tmp, spec)?;
    let shared = CueShared::new(interaural_delay_us);
    let mut synth = CueSynth::new(sample_rate, beep_ms);
    let mut buf = vec![0.0f32; 2 * sample_rate as usize];
    let mut written: u64 = 0;
    let mut peak = 0.0f32;
    let t0 = commands.first().map_or(0.0, |c| c.0);
    for (k, (t, cmd)) in commands.iter().enumerate() {
        shared.publish(cmd);
        // Until the next frame's time (the last frame lasts one frame period).
        let next = commands
            .get(k + 1)
            .map_or_else(|| t + commands.get(1).map_or(1.0 / 15.0, |c1| (c1.0 - t0).max(1e-3)).min(1.0), |c| c.0);
        let end = (((next - t0).max(0.0)) * sample_rate as f64).round() as u64;
        // A clock jump backwards or a gap over 2 s renders no more than 2 s.
        let frames = end.saturating_sub(written).min(2 * sample_rate as u64) as usize;
        let out = &mut buf[..2 * frames];
        synth.fill(&shared, out);
        for s in out.iter() {
            peak = peak.max(s.abs());
            w.write_sample((s.clamp(-1.0, 1.0) * i16::MAX as f32) as i16)?;
        }
        written = written.max(end);
    }
    w.finalize()?;
    Ok(WavSummary { seconds: written as f64 / sample_rate as f64, peak })
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct WavSummary {
    pub seconds: f64,
    pub peak: f32,
}

#[cfg(test)]
mod tests {
    use super::*;

    fn cmd(kind: CueKind, az: f32, rate: f32, repeat: bool, onsets: u32) -> CueCommand {
        CueCommand { kind, azimuth_rad: az, urgency: 0.5, rate_hz: rate, tone_hz: 880.0, volume: 0.5, repeat, onsets }
    }

    fn render(c: &CueCommand, seconds: f32, itd: f32) -> Vec<f32> {
        let shared = CueShared::new(itd);
        shared.publish(c);
        let mut synth = CueSynth::new(48_000, 60.0);
        let mut out = vec![0.0; 2 * (48_000.0 * seconds) as usize];
        // In small buffers, as a sound card asks for them.
        for chunk in out.chunks_mut(512) {
            synth.fill(&shared, chunk);
        }
        out
    }

    fn beeps(out: &[f32]) -> usize {
        let mut n = 0;
        let mut quiet = usize::MAX;
        for f in out.chunks_exact(2) {
            if f[0].abs() + f[1].abs() > 1e-4 {
                if quiet > 480 {
                    n += 1;
                }
                quiet = 0;
            } else {
                quiet = quiet.saturating_add(1);
            }
        }
        n
    }

    #[test]
    fn equal_power_at_every_angle() {
        for deg in [-90.0f32, -60.0, -10.0, 0.0, 30.0, 90.0, 170.0] {
            let (l, r) = pan_gains(deg.to_radians());
            assert!((l * l + r * r - 1.0).abs() < 1e-6, "{deg}");
        }
        let (l, r) = pan_gains(0.0);
        assert!((l - r).abs() < 1e-6);
        // Left is positive azimuth.
        let (l, r) = pan_gains(1.0);
        assert!(l > r);
    }

    #[test]
    fn continuous_cues_repeat_at_the_rate() {
        let out = render(&cmd(CueKind::Object, 0.0, 4.0, true, 0), 3.0, 0.0);
        assert_eq!(beeps(&out), 12);
        let silent = render(&cmd(CueKind::Silence, 0.0, 4.0, true, 0), 1.0, 0.0);
        assert!(silent.iter().all(|s| *s == 0.0));
    }

    #[test]
    fn interaural_delay_delays_the_far_ear() {
        let out = render(&cmd(CueKind::Object, 60f32.to_radians(), 2.0, true, 0), 0.2, 600.0);
        let first = |ch: usize| out.chunks_exact(2).position(|f| f[ch].abs() > 1e-6).unwrap();
        // Source 60° left: the right ear starts 0.6 ms · sin 60° (25 samples) later.
        let lag = first(1) as i64 - first(0) as i64;
        assert!((lag - 25).abs() <= 1, "{lag}");
    }

    #[test]
    fn onsets_play_once_each() {
        let shared = CueShared::new(0.0);
        let mut synth = CueSynth::new(48_000, 60.0);
        let mut out = vec![0.0; 2 * 48_000];
        shared.publish(&cmd(CueKind::Object, 0.0, 4.0, false, 0));
        synth.fill(&shared, &mut out[..9600]);
        shared.publish(&cmd(CueKind::Object, 0.0, 4.0, false, 2));
        synth.fill(&shared, &mut out[9600..]);
        assert_eq!(beeps(&out), 2);
    }
}
