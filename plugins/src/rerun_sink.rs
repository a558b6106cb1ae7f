//! The engine's outputs as a Rerun recording (`.rrd`, feature `rerun`): the
//! same content as the Foxglove recorder, for the Rerun viewer
//! (`rerun run.rrd`).
//!
//! Entities are rooted at `base_link`, the ego frame the pipeline works in
//! (x forward, y left, z up, on the ground under the wearer), declared as
//! `ViewCoordinates::FLU`. Two timelines: `frame` (the frame index) and
//! `sensor_time` (the frame's sensor stamp: a timestamp for stamps after
//! 2001, as real recordings have, otherwise a duration from zero, as the
//! simulator's are).
//!
//! | entity | archetype | content |
//! |---|---|---|
//! | `base_link` | `ViewCoordinates` (static) | FLU |
//! | `base_link/cloud` | `Points3D` | the fused cloud, every k-th point so that at most `max_points` remain |
//! | `base_link/obstacles` | `Points3D` | points above the ground, downsampled alike |
//! | `base_link/holes` | `Points3D` | points below the ground |
//! | `base_link/ground` | `Boxes3D` | the fitted ground plane as a thin 10 m square (empty without one) |
//! | `base_link/clusters` | `Boxes3D` | one box per cluster or hole region, labelled with its point count |
//! | `base_link/tracks` | `Boxes3D` | one box per track, labelled `#id`, red when warned |
//! | `base_link/tracks/velocity` | `Arrows3D` | each track's velocity |
//! | `base_link/<camera>_depth_optical_frame` | `Transform3D` | `ego_from_camera` of each camera with a model |
//! | `tracks/<id>/risk`, `tracks/<id>/ttc_s`, `tracks/<id>/distance_m` | `Scalars` | each method's value per track (a TTC with no encounter is not logged) |
//! | `warnings` | `TextLog` (WARN) | one line per warned track and method |
//!
//! Each frame's entities replace the last frame's, so tracks that ended
//! disappear. Rerun's own writer thread writes the file; it is written to a
//! temporary beside the path and renamed into place when the run finishes.

use std::path::Path;

use bevy_app::{App, Plugin, Update};
use bevy_ecs::prelude::*;
use glam::{Quat, Vec3};
use pedrisk_components::perception::{DepthFrames, DetectedCluster, SceneCloud};
use pedrisk_components::{FilteredVariant, FrameClock, Method, ObjectState, TrackId, Variant, Warning};
use pedrisk_systems::PedriskSet;
use pedrisk_systems::assess::TrackAssessments;
use pedrisk_systems::perception::stage::GroundEstimate;
use rerun::{Arrows3D, Boxes3D, Color, Points3D, RecordingStream, Scalars, TextLog, Transform3D, ViewCoordinates};

/// The root entity: the ego frame.
pub const EGO_ENTITY: &str = "base_link";

/// Stamps from this on (2001-09-09) are timestamps; earlier ones durations.
const EPOCH_STAMPS_FROM_NS: u64 = 1_000_000_000_000_000_000;

/// Where the outputs go and how much of the cloud.
#[derive(Clone, Debug)]
pub struct RerunOptions {
    /// Points per cloud entity at most (every k-th point is kept).
    pub max_points: usize,
    /// Optical frame names of the cameras, in rig order.
    pub camera_frames: Vec<String>,
}

impl Default for RerunOptions {
    fn default() -> Self {
        Self { max_points: 20_000, camera_frames: Vec::new() }
    }
}

/// The recorder: a recording stream of its own (runs in parallel never mix)
/// writing to a temporary file.
#[derive(Resource)]
pub struct RerunRecorder {
    stream: Option<RecordingStream>,
    /// Where the recording goes when it is whole.
    pending: Option<pedrisk_output::PendingFile>,
    options: RerunOptions,
    /// Whether `sensor_time` is a timestamp (decided at the first frame).
    epoch_stamps: Option<bool>,
    pub messages: u64,
    pub error: Option<String>,
}

impl RerunRecorder {
    /// Creates the recording for `path` (which must not exist).
    pub fn create(path: &Path, options: RerunOptions) -> Result<Self, crate::OutputError> {
        let pending = pedrisk_output::PendingFile::reserve_new(path, "Rerun recording")?;
        // `enabled(true)`: the RERUN=off environment variable must not turn an
        // asked-for file into an empty one.
        let stream = rerun::RecordingStreamBuilder::new("pedrisk")
            .enabled(true)
            .save(pending.tmp())
            .map_err(|e| format!("{}: {e}", path.display()))?;
        let mut rec = Self {
            stream: Some(stream),
            pending: Some(pending),
            options,
            epoch_stamps: None,
            messages: 0,
            error: None,
        };
        rec.log_static(EGO_ENTITY, &ViewCoordinates::FLU());
        Ok(rec)
    }

    fn log_static(&mut self, entity: &str, what: &impl rerun::AsComponents) {
        if let Some(stream) = &self.stream {
            let r = stream.log_static(entity, what);
            self.note(r);
        }
    }

    fn log(&mut self, entity: &str, what: &impl rerun::AsComponents) {
        if let Some(stream) = &self.stream {
            let r = stream.log(entity, what);
            self.note(r);
        }
    }

    fn note(&mut self, r: rerun::RecordingStreamResult<()>) {
        match r {
            Ok(()) => self.messages += 1,
            Err(e) => {
                self.error.get_or_insert(format!("Rerun recording: {e}"));
            }
        }
    }

    /// Flushes and closes the file, then puts it in place; the first error
    /// of the run, if any (the file is then not published).
    pub fn finish(&mut self) -> Result<(), crate::OutputError> {
        if let Some(stream) = self.stream.take() {
            if let Err(e) = stream.flush_blocking() {
                self.error.get_or_insert(format!("Rerun recording: {e}"));
            }
            // Dropping the file sink ends the stream and joins its writer.
            stream.disconnect();
        }
        Ok(pedrisk_output::PendingFile::publish_unless(self.pending.take(), self.error.take())?)
    }

    fn points(&self, points: &[Vec3], color: Color) -> Points3D {
        let step = points.len().div_ceil(self.options.max_points.max(1)).max(1);
        Points3D::new(points.iter().step_by(step).map(|p| [p.x, p.y, p.z])).with_colors([color]).with_radii([0.02])
    }
}

/// Adds the recorder system (needs a [`RerunRecorder`] resource).
pub struct RerunPlugin;

impl Plugin for RerunPlugin {
    fn build(&self, app: &mut App) {
        app.add_systems(Update, record.in_set(PedriskSet::Sink).run_if(resource_exists::<RerunRecorder>));
    }
}

fn boxes(centres: Vec<[f32; 3]>, half: Vec<[f32; 3]>, colors: Vec<Color>, labels: Vec<String>) -> Boxes3D {
    Boxes3D::from_centers_and_half_sizes(centres, half).with_colors(colors).with_labels(labels)
}

#[allow(clippy::too_many_arguments)]
pub fn record(
    mut rec: ResMut<RerunRecorder>,
    clock: Res<FrameClock>,
    variant: Option<Res<FilteredVariant>>,
    cloud: Option<Res<SceneCloud>>,
    frames: Option<Res<DepthFrames>>,
    ground: Option<Res<GroundEstimate>>,
    clusters: Query<&DetectedCluster>,
    tracks: Query<(&TrackId, &ObjectState, &Warning, TrackAssessments)>,
) {
    let rec = &mut *rec;
    let Some(stream) = rec.stream.clone() else { return };
    let variant = variant.map_or(Variant::Hysteresis, |v| v.0);
    // Rerun's time is per thread, and systems may run on any thread: it is set
    // here, before everything this system logs.
    stream.set_time_sequence("frame", clock.index as i64);
    let epoch = *rec.epoch_stamps.get_or_insert(clock.t_ns >= EPOCH_STAMPS_FROM_NS);
    if epoch {
        stream.set_timestamp_nanos_since_epoch("sensor_time", clock.t_ns.min(i64::MAX as u64) as i64);
    } else {
        stream.set_duration_secs("sensor_time", clock.t_ns as f64 * 1e-9);
    }
    let path = |leaf: &str| format!("{EGO_ENTITY}/{leaf}");

    if let Some(cloud) = &cloud {
        let msg = rec.points(&cloud.points, Color::from_rgb(170, 170, 170));
        rec.log(&path("cloud"), &msg);
        let msg = rec.points(&cloud.objects, Color::from_rgb(50, 130, 230));
        rec.log(&path("obstacles"), &msg);
        let msg = rec.points(&cloud.holes, Color::from_rgb(150, 50, 200));
        rec.log(&path("holes"), &msg);
    }

    if let Some(ground) = &ground {
        let plane = match ground.0 {
            // The plane's point under the wearer, the square turned from z onto its normal.
            Some(g) => {
                let centre = -g.d * g.normal;
                let q = Quat::from_rotation_arc(Vec3::Z, g.normal);
                boxes(
                    vec![centre.to_array()],
                    vec![[5.0, 5.0, 0.005]],
                    vec![Color::from_unmultiplied_rgba(80, 150, 80, 80)],
                    vec![format!("ground d {:.3} m", g.d)],
                )
                .with_quaternions([rerun::Quaternion::from_xyzw(q.to_array())])
            }
            None => boxes(Vec::new(), Vec::new(), Vec::new(), Vec::new()),
        };
        rec.log(&path("ground"), &plane);
        let (mut centres, mut half, mut colors, mut labels) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
        for c in &clusters {
            centres.push(((c.min + c.max) * 0.5).to_array());
            half.push(((c.max - c.min).max(Vec3::splat(0.02)) * 0.5).to_array());
            colors.push(if c.hole { Color::from_rgb(150, 50, 200) } else { Color::from_rgb(50, 130, 230) });
            labels.push(format!("{} points{}", c.points, if c.hole { ", hole" } else { "" }));
        }
        rec.log(&path("clusters"), &boxes(centres, half, colors, labels));
    }

    // Tracks in id order: the query's order is the ECS's, not the user's.
    let mut rows: Vec<_> = tracks.iter().collect();
    rows.sort_by_key(|(id, ..)| id.0);
    let (mut centres, mut colors, mut labels) = (Vec::new(), Vec::new(), Vec::new());
    let (mut origins, mut vectors) = (Vec::new(), Vec::new());
    for (id, s, w, a) in &rows {
        let warned = Method::ALL.iter().any(|&m| w.given(m, variant));
        centres.push([s.p.x as f32, s.p.y as f32, 0.85]);
        colors.push(if warned { Color::from_rgb(230, 40, 25) } else { Color::from_rgb(25, 200, 75) });
        labels.push(format!("#{}", id.0));
        origins.push([s.p.x as f32, s.p.y as f32, 1.0]);
        vectors.push([s.v.x as f32, s.v.y as f32, 0.0]);
        for m in Method::ALL {
            let value = a.get(m).value;
            if value.is_finite() {
                let name = match m {
                    Method::Risk => "risk",
                    Method::Ttc => "ttc_s",
                    Method::Distance => "distance_m",
                };
                rec.log(&format!("tracks/{}/{name}", id.0), &Scalars::single(value));
            }
            if w.given(m, variant) {
                let text = format!(
                    "{} warning ({}): track {} value {:.4} at ({:.2}, {:.2}) m",
                    m.as_str(),
                    variant.as_str(),
                    id.0,
                    value,
                    s.p.x,
                    s.p.y
                );
                rec.log("warnings", &TextLog::new(text).with_level(rerun::TextLogLevel::WARN));
            }
        }
    }
    let half = vec![[0.25, 0.25, 0.85]; centres.len()];
    rec.log(&path("tracks"), &boxes(centres, half, colors, labels));
    rec.log(&path("tracks/velocity"), &Arrows3D::from_vectors(vectors).with_origins(origins));

    if let Some(frames) = &frames {
        let names = rec.options.camera_frames.clone();
        for (c, name) in frames.cameras.iter().zip(&names) {
            let Some(m) = c.model else { continue };
            let (_, q, p) = m.ego_from_camera.to_scale_rotation_translation();
            let ego_from_camera =
                Transform3D::from_translation_rotation(p.to_array(), rerun::Quaternion::from_xyzw(q.to_array()));
            rec.log(&path(name), &ego_from_camera);
        }
    }
}

/// Per entity path (`/base_link/cloud`), how many rows a recording holds (every chunk's rows,
/// static ones included): what a reader of the file finds in it.
pub fn read_back(path: &Path) -> Result<std::collections::BTreeMap<String, usize>, String> {
    use rerun::external::re_log_encoding::DecoderApp;
    use rerun::log::{Chunk, LogMsg};
    let file = std::fs::File::open(path).map_err(|e| format!("{}: {e}", path.display()))?;
    let mut rows = std::collections::BTreeMap::new();
    for msg in DecoderApp::decode_lazy(std::io::BufReader::new(file)) {
        let msg = msg.map_err(|e| format!("{}: {e}", path.display()))?;
        if let LogMsg::ArrowMsg(_, arrow) = msg {
            let chunk = Chunk::from_arrow_msg(&arrow).map_err(|e| format!("{}: {e}", path.display()))?;
            *rows.entry(chunk.entity_path().to_string()).or_insert(0) += chunk.num_rows();
        }
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use pedrisk_components::perception::DetectedCluster;

    use super::*;

    #[test]
    fn a_run_reads_back_with_every_entity_once_per_frame() {
        let dir = std::env::temp_dir().join(format!("pedrisk-rerun-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("run.rrd");
        let mut app = App::new();
        app.configure_sets(Update, PedriskSet::Sink);
        app.insert_resource(RerunRecorder::create(&file, RerunOptions::default()).unwrap());
        app.add_plugins(RerunPlugin);
        app.insert_resource(FrameClock { index: 0, t_ns: 0, dt_s: 1.0 / 15.0 });
        app.insert_resource(SceneCloud { points: vec![Vec3::X; 30], ..Default::default() });
        app.insert_resource(GroundEstimate(None));
        app.world_mut().spawn(DetectedCluster::at(glam::DVec2::new(2.0, 0.5)));
        // A track the risk model warns of (assessments default to 0: finite).
        let mut warning = Warning::default();
        warning.hysteresis[Method::Risk.index()].on = true;
        app.world_mut().spawn((TrackId(3), ObjectState::new(2.0, 0.5, -1.0, 0.0), warning));
        let frames = 4;
        for f in 0..frames {
            app.world_mut().resource_mut::<FrameClock>().index = f;
            app.update();
        }
        assert!(!file.exists(), "the file appears only when the run finishes");
        app.world_mut().resource_mut::<RerunRecorder>().finish().unwrap();
        let rows = read_back(&file).unwrap();
        for leaf in ["cloud", "obstacles", "holes", "ground", "clusters", "tracks", "tracks/velocity"] {
            assert_eq!(rows.get(&format!("/base_link/{leaf}")), Some(&(frames as usize)), "{leaf}: {rows:?}");
        }
        for series in ["risk", "ttc_s", "distance_m"] {
            assert_eq!(rows.get(&format!("/tracks/3/{series}")), Some(&(frames as usize)), "{series}: {rows:?}");
        }
        assert_eq!(rows.get("/warnings"), Some(&(frames as usize)), "{rows:?}");
        // The coordinate system, logged once as static.
        assert_eq!(rows.get("/base_link"), Some(&1), "{rows:?}");
        // A second recording is never written over the first.
        assert!(RerunRecorder::create(&file, RerunOptions::default()).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
