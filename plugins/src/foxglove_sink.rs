//! The engine's outputs as a Foxglove-viewable MCAP file (feature
//! `foxglove`), and optionally live over a Foxglove WebSocket server bound to
//! 127.0.0.1 (feature `live`).
//!
//! Every message but one uses a Foxglove schema (protobuf), so the Foxglove
//! app shows the scene without layouts or converters; the per-track values
//! are JSON with a JSON schema, which the Plot panel draws
//! (`/pedrisk/assessments.tracks[:]{id==3}.risk`). All poses are in the
//! `base_link` frame, the ego frame the pipeline works in (x forward, y
//! left, z up, on the ground under the wearer) and the root of the
//! recordings' own tf tree, so that opened beside its bag every optical
//! frame has one parent; one message per topic and frame, stamped with the
//! sensor time of the frame.
//!
//! | topic | schema | content |
//! |---|---|---|
//! | `/pedrisk/cloud` | `foxglove.PointCloud` | the fused cloud, every k-th point so that at most `max_points` remain |
//! | `/pedrisk/obstacles` | `foxglove.PointCloud` | points above the ground (object points), downsampled alike |
//! | `/pedrisk/holes` | `foxglove.PointCloud` | points below the ground |
//! | `/pedrisk/ground` | `foxglove.SceneUpdate` | the fitted ground plane as a thin 10 m square |
//! | `/pedrisk/clusters` | `foxglove.SceneUpdate` | one box per cluster or hole region, with point count |
//! | `/pedrisk/tracks` | `foxglove.SceneUpdate` | one box per track, its velocity arrow and a label; metadata id, position, velocity and each method's value |
//! | `/pedrisk/warnings` | `foxglove.Log` | one WARNING per warned track and method (the warning the wearer gets: hysteresis, or raw where the run has no filtered variant) |
//! | `/tf` | `foxglove.FrameTransforms` | `base_link` → each camera's optical frame |
//! | `/pedrisk/assessments` | `pedrisk.TrackAssessments` (JSON) | per track: id, position, risk, TTC (s, null when there is no encounter), distance (m), warned |
//!
//! Scene updates delete everything on their topic first, so that entities
//! of tracks that ended disappear.

use std::fs::File;
use std::io::BufWriter;
use std::path::Path;

use bevy_app::{App, Plugin, Update};
use bevy_ecs::prelude::*;
use foxglove::bytes::Bytes;
use foxglove::messages::{
    ArrowPrimitive, Color, CubePrimitive, FrameTransform, FrameTransforms, KeyValuePair, Log, PackedElementField,
    PointCloud, Pose, Quaternion, SceneEntity, SceneEntityDeletion, SceneUpdate, TextPrimitive, Timestamp, Vector3,
    log::Level, packed_element_field::NumericType, scene_entity_deletion::Type as DeletionType,
};
use foxglove::{Channel, Context, McapCompression, McapWriteOptions, McapWriterHandle};
use glam::{Quat, Vec3};
use pedrisk_components::perception::{DepthFrames, DetectedCluster, SceneCloud};
use pedrisk_components::{FilteredVariant, FrameClock, Method, ObjectState, TrackId, Variant, Warning};
use pedrisk_systems::PedriskSet;
use pedrisk_systems::assess::TrackAssessments;
use pedrisk_systems::perception::stage::GroundEstimate;

/// Topics the recorder writes, with their schema names (what a reader checks).
pub const TOPICS: [(&str, &str); 9] = [
    ("/pedrisk/cloud", "foxglove.PointCloud"),
    ("/pedrisk/obstacles", "foxglove.PointCloud"),
    ("/pedrisk/holes", "foxglove.PointCloud"),
    ("/pedrisk/ground", "foxglove.SceneUpdate"),
    ("/pedrisk/clusters", "foxglove.SceneUpdate"),
    ("/pedrisk/tracks", "foxglove.SceneUpdate"),
    ("/pedrisk/warnings", "foxglove.Log"),
    ("/tf", "foxglove.FrameTransforms"),
    ("/pedrisk/assessments", ASSESSMENTS_SCHEMA),
];

/// The frame every pose is in: the ego frame, named as the recordings' tf root.
pub const EGO_FRAME: &str = "base_link";

/// The JSON channel of per-track values (numbers the Plot panel can draw).
pub const ASSESSMENTS_SCHEMA: &str = "pedrisk.TrackAssessments";

const ASSESSMENTS_JSON_SCHEMA: &str = r#"{
  "title": "pedrisk.TrackAssessments",
  "type": "object",
  "properties": {
    "timestamp": {"type": "object", "properties": {"sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
    "tracks": {
      "type": "array",
      "items": {
        "type": "object",
        "properties": {
          "id": {"type": "integer"},
          "px_m": {"type": "number"},
          "py_m": {"type": "number"},
          "risk": {"type": "number"},
          "ttc_s": {"type": ["number", "null"]},
          "distance_m": {"type": "number"},
          "warned": {"type": "boolean"}
        }
      }
    }
  }
}"#;

/// Where the outputs go and how much of the cloud.
#[derive(Clone, Debug)]
pub struct RecorderOptions {
    /// Points per cloud message at most (every k-th point is kept).
    pub max_points: usize,
    /// Optical frame names of the cameras, in rig order, for `/tf`.
    pub camera_frames: Vec<String>,
    /// Also serve the outputs live on ws://127.0.0.1:PORT (feature `live`).
    pub live_port: Option<u16>,
}

impl Default for RecorderOptions {
    fn default() -> Self {
        Self { max_points: 20_000, camera_frames: Vec::new(), live_port: None }
    }
}

struct Channels {
    cloud: Channel<PointCloud>,
    obstacles: Channel<PointCloud>,
    holes: Channel<PointCloud>,
    ground: Channel<SceneUpdate>,
    clusters: Channel<SceneUpdate>,
    tracks: Channel<SceneUpdate>,
    warnings: Channel<Log>,
    tf: Channel<FrameTransforms>,
    assessments: std::sync::Arc<foxglove::RawChannel>,
}

/// The recorder: a Foxglove context of its own (so that runs in parallel
/// never mix), its MCAP file and, live, its server.
#[derive(Resource)]
pub struct FoxgloveRecorder {
    // Channels log nowhere once their context is gone: keep it.
    _context: std::sync::Arc<Context>,
    channels: Channels,
    file: Option<McapWriterHandle<BufWriter<File>>>,
    /// Where the recording goes when it is whole.
    pending: Option<pedrisk_output::PendingFile>,
    #[cfg(feature = "live")]
    server: Option<foxglove::WebSocketServerHandle>,
    options: RecorderOptions,
    /// Points packed for a cloud message, reused.
    packed: Vec<u8>,
    pub messages: u64,
    pub error: Option<String>,
}

impl FoxgloveRecorder {
    /// Creates `path` (which must not exist) and, with `live_port`, starts the
    /// server. The recording is written to a temporary beside `path` and
    /// renamed into place by [`FoxgloveRecorder::finish`].
    pub fn create(path: &Path, options: RecorderOptions) -> Result<Self, crate::OutputError> {
        let pending = pedrisk_output::PendingFile::reserve_new(path, "Foxglove recording")?;
        // The writer creates its file itself and insists it is new.
        let _ = std::fs::remove_file(pending.tmp());
        let ctx = Context::new();
        let write = McapWriteOptions::new().compression(Some(McapCompression::Zstd)).chunk_size(Some(4 << 20));
        let file = ctx
            .mcap_writer_with_options(write)
            .create_new_buffered_file(pending.tmp())
            .map_err(|e| format!("{}: {e}", path.display()))?;
        #[cfg(feature = "live")]
        let server = match options.live_port {
            Some(port) => Some(
                ctx.websocket_server()
                    .name("pedrisk")
                    .bind("127.0.0.1", port)
                    .start_blocking()
                    .map_err(|e| format!("Foxglove server on 127.0.0.1:{port}: {e}"))?,
            ),
            None => None,
        };
        #[cfg(not(feature = "live"))]
        if let Some(port) = options.live_port {
            return Err(format!("--live {port}: this build has no `live` feature"));
        }
        let ch = |topic: &str| ctx.channel_builder(topic);
        let channels = Channels {
            cloud: ch(TOPICS[0].0).build(),
            obstacles: ch(TOPICS[1].0).build(),
            holes: ch(TOPICS[2].0).build(),
            ground: ch(TOPICS[3].0).build(),
            clusters: ch(TOPICS[4].0).build(),
            tracks: ch(TOPICS[5].0).build(),
            warnings: ch(TOPICS[6].0).build(),
            tf: ch(TOPICS[7].0).build(),
            assessments: ch(TOPICS[8].0)
                .message_encoding("json")
                .schema(foxglove::Schema::new(ASSESSMENTS_SCHEMA, "jsonschema", ASSESSMENTS_JSON_SCHEMA.as_bytes()))
                .build_raw()
                .map_err(|e| format!("{}: {e}", path.display()))?,
        };
        Ok(Self {
            _context: ctx,
            channels,
            file: Some(file),
            pending: Some(pending),
            #[cfg(feature = "live")]
            server,
            options,
            packed: Vec::new(),
            messages: 0,
            error: None,
        })
    }

    /// The live server's port (0 asks the system for a free one).
    pub fn live_port(&self) -> Option<u16> {
        #[cfg(feature = "live")]
        return self.server.as_ref().map(|s| s.port());
        #[cfg(not(feature = "live"))]
        None
    }

    /// Flushes and closes the file; the first error of the run, if any.
    pub fn finish(&mut self) -> Result<(), crate::OutputError> {
        #[cfg(feature = "live")]
        if let Some(server) = self.server.take() {
            server.stop().wait_blocking();
        }
        if let Some(file) = self.file.take()
            && let Err(e) = file.close()
        {
            self.error.get_or_insert(format!("Foxglove recording: {e}"));
        }
        Ok(pedrisk_output::PendingFile::publish_unless(self.pending.take(), self.error.take())?)
    }

    fn cloud(&mut self, points: &[Vec3], t: Timestamp) -> PointCloud {
        let step = points.len().div_ceil(self.options.max_points.max(1)).max(1);
        self.packed.clear();
        for p in points.iter().step_by(step) {
            for c in [p.x, p.y, p.z] {
                self.packed.extend_from_slice(&c.to_le_bytes());
            }
        }
        let field =
            |name: &str, offset| PackedElementField { name: name.into(), offset, r#type: NumericType::Float32 as i32 };
        PointCloud {
            timestamp: Some(t),
            frame_id: EGO_FRAME.into(),
            pose: Some(pose(Vec3::ZERO, Quat::IDENTITY)),
            point_stride: 12,
            fields: vec![field("x", 0), field("y", 4), field("z", 8)],
            data: Bytes::copy_from_slice(&self.packed),
        }
    }
}

/// Adds the recorder system (needs a [`FoxgloveRecorder`] resource).
pub struct FoxglovePlugin;

impl Plugin for FoxglovePlugin {
    fn build(&self, app: &mut App) {
        app.add_systems(Update, record.in_set(PedriskSet::Sink).run_if(resource_exists::<FoxgloveRecorder>));
    }
}

fn timestamp(t_ns: u64) -> Timestamp {
    let sec = (t_ns / 1_000_000_000).min(u32::MAX as u64) as u32;
    Timestamp::new(sec, (t_ns % 1_000_000_000) as u32)
}

fn pose(p: Vec3, q: Quat) -> Pose {
    Pose {
        position: Some(Vector3 { x: p.x as f64, y: p.y as f64, z: p.z as f64 }),
        orientation: Some(Quaternion { x: q.x as f64, y: q.y as f64, z: q.z as f64, w: q.w as f64 }),
    }
}

fn color(r: f64, g: f64, b: f64, a: f64) -> Option<Color> {
    Some(Color { r, g, b, a })
}

fn kv(key: &str, value: String) -> KeyValuePair {
    KeyValuePair { key: key.into(), value }
}

fn clear_all(t: Timestamp) -> Vec<SceneEntityDeletion> {
    vec![SceneEntityDeletion { timestamp: Some(t), r#type: DeletionType::All as i32, id: String::new() }]
}

fn entity(t: Timestamp, id: String) -> SceneEntity {
    SceneEntity { timestamp: Some(t), frame_id: EGO_FRAME.into(), id, frame_locked: true, ..Default::default() }
}

#[allow(clippy::too_many_arguments)]
pub fn record(
    mut rec: ResMut<FoxgloveRecorder>,
    clock: Res<FrameClock>,
    variant: Option<Res<FilteredVariant>>,
    cloud: Option<Res<SceneCloud>>,
    frames: Option<Res<DepthFrames>>,
    ground: Option<Res<GroundEstimate>>,
    clusters: Query<&DetectedCluster>,
    tracks: Query<(&TrackId, &ObjectState, &Warning, TrackAssessments)>,
) {
    let rec = &mut *rec;
    if rec.file.is_none() {
        return;
    }
    let t_ns = clock.t_ns;
    let t = timestamp(t_ns);
    let variant = variant.map_or(Variant::Hysteresis, |v| v.0);

    if let Some(cloud) = &cloud {
        let msg = rec.cloud(&cloud.points, t);
        rec.channels.cloud.log_with_time(&msg, t_ns);
        let msg = rec.cloud(&cloud.objects, t);
        rec.channels.obstacles.log_with_time(&msg, t_ns);
        let msg = rec.cloud(&cloud.holes, t);
        rec.channels.holes.log_with_time(&msg, t_ns);
        rec.messages += 3;
    }

    if let Some(ground) = &ground {
        let mut entities = Vec::new();
        if let Some(g) = ground.0 {
            // The plane's point under the wearer, the square turned from z onto its normal.
            let centre = -g.d * g.normal;
            let mut e = entity(t, "ground".into());
            e.cubes.push(CubePrimitive {
                pose: Some(pose(centre, Quat::from_rotation_arc(Vec3::Z, g.normal))),
                size: Some(Vector3 { x: 10.0, y: 10.0, z: 0.01 }),
                color: color(0.3, 0.6, 0.3, 0.3),
            });
            e.metadata = vec![
                kv("normal", format!("{:.4} {:.4} {:.4}", g.normal.x, g.normal.y, g.normal.z)),
                kv("d_m", format!("{:.4}", g.d)),
            ];
            entities.push(e);
        }
        rec.channels.ground.log_with_time(&SceneUpdate { deletions: clear_all(t), entities }, t_ns);
        let entities = clusters
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let mut e = entity(t, format!("cluster {i}"));
                let size = (c.max - c.min).max(Vec3::splat(0.02));
                e.cubes.push(CubePrimitive {
                    pose: Some(pose((c.min + c.max) * 0.5, Quat::IDENTITY)),
                    size: Some(Vector3 { x: size.x as f64, y: size.y as f64, z: size.z as f64 }),
                    color: if c.hole { color(0.6, 0.2, 0.8, 0.4) } else { color(0.2, 0.5, 0.9, 0.3) },
                });
                e.metadata = vec![
                    kv("points", c.points.to_string()),
                    kv("hole", c.hole.to_string()),
                    kv("detection_m", format!("{:.3} {:.3}", c.detection.x, c.detection.y)),
                ];
                e
            })
            .collect();
        rec.channels.clusters.log_with_time(&SceneUpdate { deletions: clear_all(t), entities }, t_ns);
        rec.messages += 2;
    }

    // Tracks in id order: the query's order is the ECS's, not the user's.
    let mut rows: Vec<_> = tracks.iter().collect();
    rows.sort_by_key(|(id, ..)| id.0);
    let mut entities = Vec::with_capacity(rows.len());
    for (id, s, w, a) in &rows {
        let any = Method::ALL.iter().any(|&m| w.given(m, variant));
        let p = Vec3::new(s.p.x as f32, s.p.y as f32, 0.85);
        let mut e = entity(t, format!("track {}", id.0));
        e.cubes.push(CubePrimitive {
            pose: Some(pose(p, Quat::IDENTITY)),
            size: Some(Vector3 { x: 0.5, y: 0.5, z: 1.7 }),
            color: if any { color(0.9, 0.15, 0.1, 0.6) } else { color(0.1, 0.8, 0.3, 0.5) },
        });
        let speed = s.v.length();
        if speed > 1e-3 {
            let dir = Vec3::new(s.v.x as f32, s.v.y as f32, 0.0).normalize();
            e.arrows.push(ArrowPrimitive {
                pose: Some(pose(Vec3::new(p.x, p.y, 1.0), Quat::from_rotation_arc(Vec3::X, dir))),
                shaft_length: speed,
                shaft_diameter: 0.05,
                head_length: 0.2,
                head_diameter: 0.15,
                color: color(1.0, 0.8, 0.1, 1.0),
            });
        }
        let values = Method::ALL.map(|m| a.get(m).value);
        e.texts.push(TextPrimitive {
            pose: Some(pose(Vec3::new(p.x, p.y, 1.9), Quat::IDENTITY)),
            billboard: true,
            font_size: 14.0,
            scale_invariant: true,
            color: color(1.0, 1.0, 1.0, 1.0),
            text: format!("#{} R {:.2} TTC {:.1} s d {:.1} m", id.0, values[0], values[1], values[2]),
        });
        e.metadata = vec![
            kv("id", id.0.to_string()),
            kv("px_m", format!("{:.4}", s.p.x)),
            kv("py_m", format!("{:.4}", s.p.y)),
            kv("vx_mps", format!("{:.4}", s.v.x)),
            kv("vy_mps", format!("{:.4}", s.v.y)),
        ];
        for m in Method::ALL {
            e.metadata.push(kv(m.as_str(), format!("{:.6}", values[m.index()])));
        }
        entities.push(e);
    }
    rec.channels.tracks.log_with_time(&SceneUpdate { deletions: clear_all(t), entities }, t_ns);
    rec.messages += 1;

    // JSON has no infinity: a TTC with no encounter is null.
    let finite = |x: f64| if x.is_finite() { serde_json::json!(x) } else { serde_json::Value::Null };
    let values: Vec<serde_json::Value> = rows
        .iter()
        .map(|(id, s, w, a)| {
            serde_json::json!({
                "id": id.0,
                "px_m": s.p.x,
                "py_m": s.p.y,
                "risk": finite(a.get(Method::Risk).value),
                "ttc_s": finite(a.get(Method::Ttc).value),
                "distance_m": finite(a.get(Method::Distance).value),
                "warned": Method::ALL.iter().any(|&m| w.given(m, variant)),
            })
        })
        .collect();
    let doc = serde_json::json!({"timestamp": {"sec": t.sec(), "nsec": t.nsec()}, "tracks": values});
    let bytes = serde_json::to_vec(&doc).unwrap_or_default();
    rec.channels.assessments.log_with_meta(&bytes, foxglove::PartialMetadata { log_time: Some(t_ns) });
    rec.messages += 1;

    for (id, s, w, a) in &rows {
        for m in Method::ALL {
            if !w.given(m, variant) {
                continue;
            }
            let log = Log {
                timestamp: Some(t),
                level: Level::Warning as i32,
                message: format!(
                    "{} warning ({}): track {} value {:.4} at ({:.2}, {:.2}) m",
                    m.as_str(),
                    variant.as_str(),
                    id.0,
                    a.get(m).value,
                    s.p.x,
                    s.p.y
                ),
                name: m.as_str().into(),
                file: String::new(),
                line: 0,
            };
            rec.channels.warnings.log_with_time(&log, t_ns);
            rec.messages += 1;
        }
    }

    if let Some(frames) = &frames {
        let transforms = frames
            .cameras
            .iter()
            .zip(&rec.options.camera_frames)
            .filter_map(|(c, name)| {
                let m = c.model?;
                let (_, q, p) = m.ego_from_camera.to_scale_rotation_translation();
                Some(FrameTransform {
                    timestamp: Some(t),
                    parent_frame_id: EGO_FRAME.into(),
                    child_frame_id: name.clone(),
                    translation: Some(Vector3 { x: p.x as f64, y: p.y as f64, z: p.z as f64 }),
                    rotation: Some(Quaternion { x: q.x as f64, y: q.y as f64, z: q.z as f64, w: q.w as f64 }),
                })
            })
            .collect();
        rec.channels.tf.log_with_time(&FrameTransforms { transforms }, t_ns);
        rec.messages += 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cloud_is_downsampled_to_the_cap_and_packed_little_endian() {
        let dir = tempfile_dir();
        let mut rec =
            FoxgloveRecorder::create(&dir.join("a.mcap"), RecorderOptions { max_points: 10, ..Default::default() })
                .unwrap();
        let points: Vec<Vec3> = (0..95).map(|i| Vec3::new(i as f32, 0.5, -1.0)).collect();
        let msg = rec.cloud(&points, timestamp(1));
        // 95 points, every 10th: 10 points.
        assert_eq!(msg.data.len(), 10 * 12);
        assert_eq!(f32::from_le_bytes(msg.data[12..16].try_into().unwrap()), 10.0);
        assert_eq!(f32::from_le_bytes(msg.data[20..24].try_into().unwrap()), -1.0);
        rec.finish().unwrap();
        // A second recorder refuses to overwrite the file.
        assert!(FoxgloveRecorder::create(&dir.join("a.mcap"), RecorderOptions::default()).is_err());
        std::fs::remove_dir_all(dir).unwrap();
    }

    /// The live server binds 127.0.0.1, speaks the Foxglove WebSocket
    /// protocol (upgrade, then `serverInfo` and the channel advertisements),
    /// and a second server on the same port fails with a message.
    #[cfg(feature = "live")]
    #[test]
    fn live_server_answers_a_foxglove_client_on_loopback() {
        use std::io::{Read, Write};
        let dir = tempfile_dir();
        let options = RecorderOptions { live_port: Some(0), ..Default::default() };
        let mut rec = FoxgloveRecorder::create(&dir.join("live.mcap"), options).unwrap();
        let port = rec.live_port().unwrap();
        assert_ne!(port, 0);
        let mut s = std::net::TcpStream::connect(("127.0.0.1", port)).unwrap();
        s.set_read_timeout(Some(std::time::Duration::from_secs(10))).unwrap();
        write!(
            s,
            "GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
             Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\
             Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n"
        )
        .unwrap();
        let mut got = Vec::new();
        let mut buf = [0u8; 4096];
        while !String::from_utf8_lossy(&got).contains("/pedrisk/tracks") {
            let n = s.read(&mut buf).unwrap();
            assert!(n > 0, "server closed: {}", String::from_utf8_lossy(&got));
            got.extend_from_slice(&buf[..n]);
        }
        let text = String::from_utf8_lossy(&got);
        assert!(text.starts_with("HTTP/1.1 101"), "{text}");
        assert!(text.contains("serverInfo") && text.contains("foxglove.SceneUpdate"), "{text}");
        let err = FoxgloveRecorder::create(
            &dir.join("second.mcap"),
            RecorderOptions { live_port: Some(port), ..Default::default() },
        )
        .err()
        .unwrap();
        assert!(err.0.contains(&format!("127.0.0.1:{port}")), "{err}");
        rec.finish().unwrap();
        std::fs::remove_dir_all(dir).unwrap();
    }

    fn tempfile_dir() -> std::path::PathBuf {
        static N: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
        let n = N.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
        let d = std::env::temp_dir().join(format!("pedrisk-foxglove-{}-{n}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }
}
