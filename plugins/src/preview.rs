//! `pedrisk simulate --preview`: one PNG with the three depth images side
//! by side (near = warm, far = cool, invalid = black) and a top view of the
//! scene (walls, poles, boxes and holes; every path as a trail; positions at
//! the previewed frame as disks; the wearer in white).

use std::path::Path;

use glam::DVec2;
use pedrisk_scenes::sim::{SimFrame, Simulator};
use pedrisk_scenes::{ObstacleShape, Scene};

type Rgb = [u8; 3];

/// Depth (mm) to colour: a ramp red → yellow → green → cyan → blue over the
/// rig's range; 0 is black.
fn depth_colour(mm: u16, max_mm: f32) -> Rgb {
    if mm == 0 {
        return [0, 0, 0];
    }
    let x = (mm as f32 / max_mm).clamp(0.0, 1.0) * 4.0;
    let f = x.fract();
    let up = (255.0 * f) as u8;
    let down = 255 - up;
    match x as u32 {
        0 => [255, up, 0],
        1 => [down, 255, 0],
        2 => [0, 255, up],
        3 => [0, down, 255],
        _ => [0, 0, 255],
    }
}

struct Canvas {
    w: usize,
    h: usize,
    px: Vec<u8>,
}

impl Canvas {
    fn new(w: usize, h: usize, bg: Rgb) -> Self {
        Self { w, h, px: bg.iter().copied().cycle().take(w * h * 3).collect() }
    }
    fn set(&mut self, x: i64, y: i64, c: Rgb) {
        if x >= 0 && y >= 0 && (x as usize) < self.w && (y as usize) < self.h {
            let i = (y as usize * self.w + x as usize) * 3;
            self.px[i..i + 3].copy_from_slice(&c);
        }
    }
    fn disk(&mut self, cx: f64, cy: f64, r: f64, c: Rgb) {
        let r = r.max(1.0);
        for dy in -(r.ceil() as i64)..=(r.ceil() as i64) {
            for dx in -(r.ceil() as i64)..=(r.ceil() as i64) {
                if ((dx * dx + dy * dy) as f64) <= r * r {
                    self.set(cx as i64 + dx, cy as i64 + dy, c);
                }
            }
        }
    }
}

const PALETTE: [Rgb; 6] =
    [[230, 80, 80], [80, 170, 230], [240, 200, 60], [150, 220, 120], [200, 120, 220], [250, 150, 80]];

fn top_view(scene: &Scene, sim: &Simulator, frame: usize, w: usize, h: usize) -> Canvas {
    let mut c = Canvas::new(w, h, [40, 40, 44]);
    let n = sim.frames();
    let times: Vec<f64> = (0..n).map(|f| f as f64 / scene.fps).collect();
    let mut pts: Vec<DVec2> = times.iter().map(|&t| scene.user.path.sample(t).p).collect();
    for o in &scene.objects {
        pts.extend(times.iter().map(|&t| o.mover.path.sample(t).p));
    }
    let (mut lo, mut hi) =
        (pts.iter().fold(DVec2::MAX, |a, p| a.min(*p)), pts.iter().fold(DVec2::MIN, |a, p| a.max(*p)));
    lo -= DVec2::splat(2.0);
    hi += DVec2::splat(2.0);
    let scale = ((w as f64) / (hi.y - lo.y)).min(h as f64 / (hi.x - lo.x));
    // World x points up the image, y to the left (a map seen from above).
    let to_px = |p: DVec2| ((hi.y - p.y) * scale, (hi.x - p.x) * scale);
    let from_px = |x: f64, y: f64| DVec2::new(hi.x - y / scale, hi.y - x / scale);
    for y in 0..h {
        for x in 0..w {
            let q = from_px(x as f64 + 0.5, y as f64 + 0.5);
            for ob in &scene.obstacles {
                let d = ob.shape.closest_point(q).distance(q);
                let colour = match ob.shape {
                    ObstacleShape::Hole { .. } if d == 0.0 => Some([10, 10, 10]),
                    ObstacleShape::Wall { .. } if d * scale <= 1.5 => Some([200, 200, 200]),
                    ObstacleShape::Pole { .. } | ObstacleShape::Box { .. } if d == 0.0 || d * scale < 1.0 => {
                        Some([170, 140, 110])
                    }
                    _ => None,
                };
                if let Some(col) = colour {
                    c.set(x as i64, y as i64, col);
                }
            }
        }
    }
    for (i, o) in scene.objects.iter().enumerate() {
        let col = PALETTE[i % PALETTE.len()];
        let dim = col.map(|v| v / 2);
        for &t in times.iter().filter(|&&t| t >= o.mover.appear_s && t <= o.mover.vanish_s) {
            let (x, y) = to_px(o.mover.path.sample(t).p);
            c.set(x as i64, y as i64, dim);
        }
        let t = times[frame];
        if t >= o.mover.appear_s && t <= o.mover.vanish_s {
            let (x, y) = to_px(o.mover.path.sample(t).p);
            c.disk(x, y, o.radius_m * scale, col);
        }
    }
    for &t in &times {
        let (x, y) = to_px(scene.user.path.sample(t).p);
        c.set(x as i64, y as i64, [150, 150, 150]);
    }
    let (x, y) = to_px(scene.user.path.sample(times[frame]).p);
    c.disk(x, y, 0.25 * scale, [255, 255, 255]);
    c
}

/// Renders frame `frame` of `sim` and writes the preview PNG.
pub fn write_preview(sim: &mut Simulator, frame: usize, path: &Path) -> Result<(), crate::OutputError> {
    let frame = frame.min(sim.frames().saturating_sub(1));
    let mut f = SimFrame::default();
    for i in 0..=frame {
        // Frames in order keep the IMU stream consistent; only the last is shown.
        sim.render_frame(i, &mut f);
    }
    let k = sim.config.rig.intrinsics();
    let (cw, ch) = (k.width as usize, k.height as usize);
    let n_cam = f.depth.len();
    let top_w = ch * 3 / 4;
    let mut canvas = Canvas::new(cw * n_cam + top_w, ch, [0, 0, 0]);
    let max_mm = sim.config.rig.max_depth_m * 1000.0;
    // Cameras left to right as the wearer sees them: the leftmost camera first.
    let mut order: Vec<usize> = (0..n_cam).collect();
    order.sort_by(|&a, &b| sim.config.rig.cameras[b].rpy_deg[2].total_cmp(&sim.config.rig.cameras[a].rpy_deg[2]));
    for (slot, &cam) in order.iter().enumerate() {
        for y in 0..ch {
            for x in 0..cw {
                canvas.set((slot * cw + x) as i64, y as i64, depth_colour(f.depth[cam][y * cw + x], max_mm));
            }
        }
    }
    let scene = sim.scene.clone();
    let top = top_view(&scene, sim, frame, top_w, ch);
    for y in 0..ch {
        for x in 0..top_w {
            let i = (y * top_w + x) * 3;
            canvas.set((cw * n_cam + x) as i64, y as i64, [top.px[i], top.px[i + 1], top.px[i + 2]]);
        }
    }
    let mut file = pedrisk_output::AtomicFile::create(path)?;
    {
        let mut enc = png::Encoder::new(&mut file, canvas.w as u32, canvas.h as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut writer = enc.write_header().map_err(|e| format!("{}: {e}", path.display()))?;
        writer.write_image_data(&canvas.px).map_err(|e| format!("{}: {e}", path.display()))?;
        writer.finish().map_err(|e| format!("{}: {e}", path.display()))?;
    }
    Ok(file.commit()?)
}
