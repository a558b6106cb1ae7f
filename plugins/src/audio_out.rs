//! The cues on a sound card (feature `audio`): a cpal output stream whose
//! callback runs [`CueSynth`] on the [`CueShared`] atomics, and the Sink
//! system that publishes each frame's [`CueCommand`] to it.
//!
//! The callback is real-time safe: it reads atomics and writes samples, no
//! allocation and no lock. A device that is not stereo f32 is refused with
//! a message naming what it offers; no device at all (as on a CI machine)
//! is an error the caller reports before going on without sound.

use std::sync::Arc;

use bevy_app::{App, Plugin, Update};
use bevy_ecs::prelude::*;
use cpal::traits::{DeviceTrait, HostTrait, StreamTrait};
use pedrisk_components::{CueCommand, CueProfile};
use pedrisk_systems::PedriskSet;

use crate::cue_audio::{CueShared, CueSynth};

#[derive(Debug, thiserror::Error)]
pub enum AudioError {
    #[error("no audio output device (host {host})")]
    NoDevice { host: String },
    #[error("audio device {device}: {message}")]
    Device { device: String, message: String },
}

/// A playing output stream. Dropping it stops the sound.
pub struct AudioOutput {
    _stream: cpal::Stream,
    pub shared: Arc<CueShared>,
    pub device_name: String,
    pub sample_rate: u32,
}

impl AudioOutput {
    /// The default output device of the default host.
    pub fn open_default(profile: &CueProfile) -> Result<Self, AudioError> {
        let host = cpal::default_host();
        let device =
            host.default_output_device().ok_or_else(|| AudioError::NoDevice { host: host.id().name().into() })?;
        Self::open(&device, profile)
    }

    /// A stereo f32 stream on `device` at its default rate.
    pub fn open(device: &cpal::Device, profile: &CueProfile) -> Result<Self, AudioError> {
        let name = device.description().map(|d| d.name().to_string()).unwrap_or_else(|_| "(unnamed)".into());
        let fail = |m: String| AudioError::Device { device: name.clone(), message: m };
        let configs: Vec<_> = device.supported_output_configs().map_err(|e| fail(e.to_string()))?.collect();
        let range = configs
            .iter()
            .find(|c| c.channels() == 2 && c.sample_format() == cpal::SampleFormat::F32)
            .ok_or_else(|| {
                let offered: Vec<String> =
                    configs.iter().map(|c| format!("{} ch {:?}", c.channels(), c.sample_format())).collect();
                fail(format!("needs a stereo f32 output; offers {}", offered.join(", ")))
            })?;
        let rate = device
            .default_output_config()
            .map(|c| c.sample_rate())
            .unwrap_or(48_000)
            .clamp(range.min_sample_rate(), range.max_sample_rate());
        let config = range.with_sample_rate(rate).config();
        let shared = Arc::new(CueShared::new(profile.interaural_delay_us));
        let (cb_shared, mut synth) = (shared.clone(), CueSynth::new(rate, profile.beep_ms));
        let stream = device
            .build_output_stream::<f32, _, _>(
                config,
                move |data: &mut [f32], _| synth.fill(&cb_shared, data),
                |e| eprintln!("audio: {e}"),
                None,
            )
            .map_err(|e| fail(e.to_string()))?;
        stream.play().map_err(|e| fail(e.to_string()))?;
        Ok(Self { _stream: stream, shared, device_name: name, sample_rate: rate })
    }
}

/// Where the Sink publishes cue commands.
#[derive(Resource, Clone)]
pub struct CueOutput(pub Arc<CueShared>);

pub fn publish_cues(cmd: Res<CueCommand>, out: Res<CueOutput>) {
    out.0.publish(&cmd);
}

pub struct AudioSinkPlugin;

impl Plugin for AudioSinkPlugin {
    fn build(&self, app: &mut App) {
        app.add_systems(Update, publish_cues.in_set(PedriskSet::Sink));
    }
}

#[cfg(test)]
mod tests {
    //! The callback path on a fake device (cpal's `custom` host): the
    //! stream's thread pulls buffers through the real callback.
    use std::sync::Mutex;
    use std::sync::atomic::{AtomicBool, Ordering};
    use std::time::{Duration, Instant};

    use cpal::{
        Data, DeviceDescription, DeviceDescriptionBuilder, DeviceId, Error, ErrorKind, FrameCount, InputCallbackInfo,
        OutputCallbackInfo, OutputStreamTimestamp, SampleFormat, StreamConfig, StreamInstant, SupportedBufferSize,
        SupportedStreamConfig, SupportedStreamConfigRange,
    };
    use pedrisk_components::CueKind;

    use super::*;

    const RATE: u32 = 48_000;
    const BUF: usize = 480;

    #[derive(Clone)]
    struct FakeDevice {
        captured: Arc<Mutex<Vec<f32>>>,
        channels: u16,
    }

    impl PartialEq for FakeDevice {
        fn eq(&self, o: &Self) -> bool {
            Arc::ptr_eq(&self.captured, &o.captured)
        }
    }
    impl Eq for FakeDevice {}
    impl std::hash::Hash for FakeDevice {
        fn hash<H: std::hash::Hasher>(&self, h: &mut H) {
            self.channels.hash(h)
        }
    }
    impl std::fmt::Debug for FakeDevice {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            write!(f, "FakeDevice({} ch)", self.channels)
        }
    }
    impl std::fmt::Display for FakeDevice {
        fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
            f.write_str("fake")
        }
    }

    struct FakeStream {
        run: Arc<AtomicBool>,
        exit: Arc<AtomicBool>,
        thread: Option<std::thread::JoinHandle<()>>,
        start: Instant,
    }

    impl Drop for FakeStream {
        fn drop(&mut self) {
            self.exit.store(true, Ordering::Relaxed);
            if let Some(t) = self.thread.take() {
                let _ = t.join();
            }
        }
    }

    impl StreamTrait for FakeStream {
        fn play(&self) -> Result<(), Error> {
            self.run.store(true, Ordering::Relaxed);
            Ok(())
        }
        fn pause(&self) -> Result<(), Error> {
            self.run.store(false, Ordering::Relaxed);
            Ok(())
        }
        fn now(&self) -> StreamInstant {
            let e = self.start.elapsed();
            StreamInstant::new(e.as_secs(), e.subsec_nanos())
        }
        fn buffer_size(&self) -> Result<FrameCount, Error> {
            Ok(BUF as FrameCount)
        }
    }

    impl DeviceTrait for FakeDevice {
        type SupportedInputConfigs = std::iter::Empty<SupportedStreamConfigRange>;
        type SupportedOutputConfigs = std::vec::IntoIter<SupportedStreamConfigRange>;
        type Stream = FakeStream;

        fn description(&self) -> Result<DeviceDescription, Error> {
            Ok(DeviceDescriptionBuilder::new("fake").build())
        }
        fn id(&self) -> Result<DeviceId, Error> {
            Err(Error::new(ErrorKind::UnsupportedOperation))
        }
        fn supported_input_configs(&self) -> Result<Self::SupportedInputConfigs, Error> {
            Ok(std::iter::empty())
        }
        fn supported_output_configs(&self) -> Result<Self::SupportedOutputConfigs, Error> {
            let size = SupportedBufferSize::Range { min: BUF as FrameCount, max: BUF as FrameCount };
            Ok(vec![SupportedStreamConfigRange::new(self.channels, RATE, RATE, size, SampleFormat::F32)].into_iter())
        }
        fn default_input_config(&self) -> Result<SupportedStreamConfig, Error> {
            Err(Error::new(ErrorKind::UnsupportedConfig))
        }
        fn default_output_config(&self) -> Result<SupportedStreamConfig, Error> {
            let size = SupportedBufferSize::Range { min: BUF as FrameCount, max: BUF as FrameCount };
            Ok(SupportedStreamConfig::new(self.channels, RATE, size, SampleFormat::F32))
        }
        fn build_input_stream_raw<D, E>(
            &self,
            _: StreamConfig,
            _: SampleFormat,
            _: D,
            _: E,
            _: Option<Duration>,
        ) -> Result<Self::Stream, Error>
        where
            D: FnMut(&Data, &InputCallbackInfo) + Send + 'static,
            E: FnMut(Error) + Send + 'static,
        {
            Err(Error::new(ErrorKind::UnsupportedConfig))
        }
        fn build_output_stream_raw<D, E>(
            &self,
            config: StreamConfig,
            format: SampleFormat,
            mut data_callback: D,
            _: E,
            _: Option<Duration>,
        ) -> Result<Self::Stream, Error>
        where
            D: FnMut(&mut Data, &OutputCallbackInfo) + Send + 'static,
            E: FnMut(Error) + Send + 'static,
        {
            assert_eq!((config.channels, format), (2, SampleFormat::F32));
            let (run, exit) = (Arc::new(AtomicBool::new(false)), Arc::new(AtomicBool::new(false)));
            let (r, x, captured) = (run.clone(), exit.clone(), self.captured.clone());
            let start = Instant::now();
            let thread = std::thread::spawn(move || {
                let mut buffer = vec![0.0f32; BUF * 2];
                while !x.load(Ordering::Relaxed) {
                    if !r.load(Ordering::Relaxed) {
                        std::thread::sleep(Duration::from_millis(1));
                        continue;
                    }
                    // SAFETY: the buffer outlives the call and holds BUF·2 f32.
                    #[allow(unsafe_code, reason = "cpal's custom host takes its buffer as raw parts")]
                    let mut data =
                        unsafe { Data::from_parts(buffer.as_mut_ptr().cast(), buffer.len(), SampleFormat::F32) };
                    let t = StreamInstant::new(0, 0);
                    data_callback(
                        &mut data,
                        &OutputCallbackInfo::new(OutputStreamTimestamp { callback: t, playback: t }),
                    );
                    captured.lock().unwrap().extend_from_slice(&buffer);
                    std::thread::sleep(Duration::from_millis(2));
                }
            });
            Ok(FakeStream { run, exit, thread: Some(thread), start })
        }
    }

    fn wait_for(captured: &Mutex<Vec<f32>>, samples: usize) -> Vec<f32> {
        let t = Instant::now();
        while captured.lock().unwrap().len() < samples && t.elapsed() < Duration::from_secs(20) {
            std::thread::sleep(Duration::from_millis(5));
        }
        std::mem::take(&mut *captured.lock().unwrap())
    }

    #[test]
    fn the_callback_plays_published_cues_on_a_fake_device() {
        let captured = Arc::new(Mutex::new(Vec::new()));
        let device = cpal::Device::from(cpal::platform::CustomDevice::from_device(FakeDevice {
            captured: captured.clone(),
            channels: 2,
        }));
        let out = AudioOutput::open(&device, &CueProfile::default()).unwrap();
        assert_eq!((out.device_name.as_str(), out.sample_rate), ("fake", RATE));
        // Silence until a cue is published.
        let quiet = wait_for(&captured, 20 * BUF);
        assert!(quiet.iter().all(|s| *s == 0.0));
        out.shared.publish(&CueCommand {
            kind: CueKind::Object,
            azimuth_rad: 1.0,
            urgency: 1.0,
            rate_hz: 8.0,
            tone_hz: 880.0,
            volume: 0.5,
            repeat: true,
            onsets: 0,
        });
        let loud = wait_for(&captured, 40 * BUF);
        let energy = |ch: usize| loud.chunks_exact(2).map(|f| (f[ch] as f64).powi(2)).sum::<f64>();
        assert!(energy(0) > 1.0, "{}", energy(0));
        // Panned to the left.
        assert!(energy(0) > 2.0 * energy(1));
        out.shared.publish(&CueCommand::default());
        let _ = wait_for(&captured, 10 * BUF);
        let after = wait_for(&captured, 20 * BUF);
        assert!(after.iter().all(|s| *s == 0.0));
    }

    #[test]
    fn a_mono_device_is_refused_with_a_message() {
        let device = cpal::Device::from(cpal::platform::CustomDevice::from_device(FakeDevice {
            captured: Arc::new(Mutex::new(Vec::new())),
            channels: 1,
        }));
        let e = AudioOutput::open(&device, &CueProfile::default()).err().unwrap().to_string();
        assert!(e.contains("fake") && e.contains("stereo f32") && e.contains("1 ch"), "{e}");
    }

    #[test]
    fn no_sound_card_is_an_error_not_a_panic() {
        // On a machine with a sound card this opens it; either way no panic.
        match AudioOutput::open_default(&CueProfile::default()) {
            Ok(out) => assert!(out.sample_rate > 0),
            Err(e) => assert!(!e.to_string().is_empty()),
        }
    }
}
