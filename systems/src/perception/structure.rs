//! Static structure: pieces of one wall (or kerb, fence, building edge)
//! merged into a line segment, so that a wall seen at a grazing angle is one
//! obstacle at its nearest point instead of a row of small tracks.
//!
//! Why it is needed: at a grazing angle α the depth samples land
//! r·Δθ / sin α apart along the wall (Δθ the sampling's angular step), so at
//! 5 m and 7° a stride-3 image puts them about 0.25 m apart and voxel
//! clustering cuts the wall into columns. Each column alone looks like a
//! thin pole; together they lie on one line.
//!
//! How: a cluster is a *piece* when its ground footprint is thin (σ across
//! its principal axis at most `piece_lateral_m`). Long thin pieces seed a
//! line, in order of length; every piece whose mean lies within
//! `line_gate_m` of the line (and, when it is elongated itself, points the
//! same way) joins it, and the line is refitted from the pooled moments
//! (twice). Along the line the pieces split into runs wherever the gap
//! between neighbours is wider than sampling explains at that range and
//! angle (`gap_factor` × r·Δθ / sin α, at least `min_gap_m`, at most
//! `max_gap_m`): a row of people side by side across the line of sight is
//! seen densely, so their gaps are real and they stay people, while the
//! columns of a grazing wall are sparse only because of the angle. A run at
//! least `min_length_m` long and straight (pooled σ across at most
//! `line_lateral_m`) and not through the wearer (at least `min_offset_m`
//! away: depth noise smears a body along the line of sight into a thin
//! piece whose line runs through the cameras) is a segment; its pieces
//! leave the object detections.
//!
//! Everything is on cluster summaries (moments), so it costs a few
//! microseconds for a hundred clusters, and it is deterministic (seeds in
//! order of length, then index).

use glam::DVec2;

use super::cluster::{Cluster, Footprint};

/// When pieces make a segment.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct StructureParams {
    /// Merge pieces into segments at all (off: every cluster is an object,
    /// as before structure existed).
    pub enabled: bool,
    /// A piece's footprint σ across its axis at most this, m.
    pub piece_lateral_m: f64,
    /// A piece at least this long (2√3·σ along its axis) can seed a line, m.
    pub seed_length_m: f64,
    /// A piece joins a line when its mean is within this of it, m.
    pub line_gate_m: f64,
    /// ...and, if elongated, its axis is within this angle of the line's, degrees.
    pub max_angle_deg: f64,
    /// The sampling's angular step, rad (stride 3 of the D430's 0.0017 rad pixels).
    pub angular_step_rad: f64,
    /// Gaps up to this multiple of the sample spacing r·Δθ/sin α are sampling.
    pub gap_factor: f64,
    /// Gaps up to this are always allowed, m.
    pub min_gap_m: f64,
    /// Gaps beyond this always split, m.
    pub max_gap_m: f64,
    /// A segment is at least this long, m.
    pub min_length_m: f64,
    /// A segment's pooled σ across its line at most this, m.
    pub line_lateral_m: f64,
    /// A segment's line passes at least this far from the wearer, m. Depth
    /// noise smears an object along the line of sight, into a thin piece
    /// whose line runs through the cameras; a wall whose line runs through
    /// the wearer is seen end-on and shows almost nothing.
    pub min_offset_m: f64,
    /// Hole regions (points below the ground, clustered in 2D) closer than
    /// this multiple of the ground's sample spacing at their range are one
    /// region (0: off). The ground is seen at a grazing angle, so its
    /// samples lie about r²·Δθ/h apart along the line of sight (h the
    /// cameras' height) and a far drop-off falls apart into rows.
    pub hole_gap_factor: f64,
    /// h of that spacing: the cameras' height above the ground, m.
    pub camera_height_m: f64,
    /// Pieces on the line of last frame's segment stay structure down to
    /// this length, m: a wall whose visible part shortens as the wearer
    /// passes its end stays a wall instead of turning into new objects.
    pub continue_length_m: f64,
}

impl Default for StructureParams {
    fn default() -> Self {
        Self {
            enabled: true,
            piece_lateral_m: 0.12,
            seed_length_m: 0.3,
            line_gate_m: 0.15,
            max_angle_deg: 20.0,
            angular_step_rad: 0.005,
            gap_factor: 3.0,
            min_gap_m: 0.2,
            max_gap_m: 1.5,
            min_length_m: 1.5,
            line_lateral_m: 0.12,
            min_offset_m: 0.3,
            hole_gap_factor: 3.0,
            camera_height_m: 1.2,
            continue_length_m: 0.3,
        }
    }
}

/// One straight piece of static structure in the 2D ego frame.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StructureSegment {
    /// One end, m.
    pub a: DVec2,
    /// The other end, m.
    pub b: DVec2,
    /// Its point nearest the wearer (what the methods assess), m.
    pub nearest: DVec2,
    /// Clusters merged into it.
    pub pieces: u32,
    /// Points of those clusters.
    pub points: u32,
}

/// Reused buffers, and last frame's segments.
#[derive(Clone, Debug, Default)]
pub struct StructureScratch {
    pieces: Vec<Piece>,
    seeds: Vec<usize>,
    members: Vec<(f64, usize)>,
    previous: Vec<(DVec2, DVec2)>,
}

/// Where a line to gather pieces on comes from.
#[derive(Clone, Copy)]
enum LineSeed {
    /// A piece of this frame.
    Piece(usize),
    /// Last frame's segment (mean, direction).
    Previous(DVec2, DVec2),
}

#[derive(Clone, Copy, Debug)]
struct Piece {
    cluster: usize,
    footprint: Footprint,
    /// Bounding box of the footprint.
    min: DVec2,
    max: DVec2,
    /// The cluster's footprint point nearest the wearer.
    nearest: DVec2,
    axis: DVec2,
    along: f64,
    across: f64,
    used: bool,
}

/// Merges hole regions (`holes`, ground-projected) whose bounding boxes are
/// closer than `hole_gap_factor` × the ground's sample spacing at their
/// range (clamped to `min_gap_m`…`max_gap_m`): the rows of one far
/// drop-off become one region. Deterministic: regions join towards the
/// lower index, and the result keeps the order of the first member.
pub fn merge_hole_regions(holes: &mut Vec<Cluster>, params: &StructureParams, parent: &mut Vec<usize>) {
    if !params.enabled || params.hole_gap_factor <= 0.0 || holes.len() < 2 {
        return;
    }
    let n = holes.len();
    parent.clear();
    parent.extend(0..n);
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    let h = params.camera_height_m.max(0.1);
    for i in 0..n {
        for j in i + 1..n {
            let (a, b) = (&holes[i], &holes[j]);
            let gap =
                (a.min.truncate() - b.max.truncate()).max(b.min.truncate() - a.max.truncate()).max(glam::Vec2::ZERO);
            let r = a.nearest_xy.length().min(b.nearest_xy.length()) as f64;
            let spacing = r * params.angular_step_rad * (r * r + h * h).sqrt() / h;
            let allowed =
                (params.hole_gap_factor * spacing).clamp(params.min_gap_m, params.max_gap_m.max(params.min_gap_m));
            if (gap.length() as f64) <= allowed {
                let (ra, rb) = (root(parent, i), root(parent, j));
                if ra != rb {
                    parent[ra.max(rb)] = ra.min(rb);
                }
            }
        }
    }
    let mut merged = 0;
    for i in 0..n {
        let r = root(parent, i);
        if r != i {
            holes[r] = holes[r].merged(&holes[i]);
            merged += 1;
        }
    }
    if merged > 0 {
        let mut k = 0;
        holes.retain(|_| {
            let keep = parent[k] == k;
            k += 1;
            keep
        });
    }
}

/// The segments among `clusters` into `out` (cleared first);
/// `absorbed[i]` says whether cluster i is part of one. `frame_yaw` is how
/// far the vest turned since the last call (rad), so that last frame's
/// segments are continued where they now are.
pub fn find_segments(
    clusters: &[Cluster],
    params: &StructureParams,
    frame_yaw: f64,
    s: &mut StructureScratch,
    out: &mut Vec<StructureSegment>,
    absorbed: &mut Vec<bool>,
) {
    out.clear();
    absorbed.clear();
    absorbed.resize(clusters.len(), false);
    if !params.enabled {
        s.previous.clear();
        return;
    }
    s.pieces.clear();
    for (i, c) in clusters.iter().enumerate() {
        let (axis, along, across) = c.footprint.axis();
        if c.footprint.n >= 2.0 && across <= params.piece_lateral_m && along.is_finite() {
            s.pieces.push(Piece {
                cluster: i,
                footprint: c.footprint,
                min: c.min.truncate().as_dvec2(),
                max: c.max.truncate().as_dvec2(),
                nearest: c.nearest_xy.as_dvec2(),
                axis,
                along,
                across,
                used: false,
            });
        }
    }
    let seed_sigma = params.seed_length_m / (2.0 * 3f64.sqrt());
    s.seeds.clear();
    s.seeds.extend((0..s.pieces.len()).filter(|&k| {
        let p = &s.pieces[k];
        p.along >= seed_sigma && p.along >= 3.0 * p.across
    }));
    let pieces = &s.pieces;
    s.seeds.sort_by(|&a, &b| pieces[b].along.total_cmp(&pieces[a].along).then(a.cmp(&b)));
    // Last frame's segments first, turned with the vest (the walk's
    // translation within a frame is well inside the line gate).
    let turn = if frame_yaw.is_finite() { DVec2::from_angle(-frame_yaw) } else { DVec2::X };
    let previous = std::mem::take(&mut s.previous);
    for &(a, b) in &previous {
        let (a, b) = (turn.rotate(a), turn.rotate(b));
        let dir = (b - a).normalize_or_zero();
        if dir != DVec2::ZERO {
            grow_line(LineSeed::Previous(0.5 * (a + b), dir), params.continue_length_m, params, s, out, absorbed);
        }
    }
    for si in 0..s.seeds.len() {
        let seed = s.seeds[si];
        if s.pieces[seed].used {
            continue;
        }
        grow_line(LineSeed::Piece(seed), params.min_length_m, params, s, out, absorbed);
        // A seed that made no segment stays an object (`absorbed` is still
        // false) and seeds no other line.
        s.pieces[seed].used = true;
    }
    s.previous = previous;
    s.previous.clear();
    s.previous.extend(out.iter().map(|g| (g.a, g.b)));
}

/// Gathers the pieces on the line from `seed`, refits it, and makes each
/// run of them at least `min_length` long a segment.
fn grow_line(
    seed: LineSeed,
    min_length: f64,
    params: &StructureParams,
    s: &mut StructureScratch,
    out: &mut Vec<StructureSegment>,
    absorbed: &mut [bool],
) {
    let cos_max = params.max_angle_deg.to_radians().cos();
    let (seed_piece, (mut mean, mut dir), mut band) = match seed {
        LineSeed::Piece(k) => {
            (Some(k), (s.pieces[k].footprint.mean(), s.pieces[k].axis), half_width(s.pieces[k].across))
        }
        LineSeed::Previous(m, d) => (None, (m, d), 0.0),
    };
    for _ in 0..2 {
        gather(&s.pieces, seed_piece, Line { mean, dir, half_width: band }, params, cos_max, &mut s.members);
        if s.members.is_empty() {
            return;
        }
        let pooled = s.members.iter().fold(Footprint::default(), |acc, &(_, k)| acc.pooled(&s.pieces[k].footprint));
        mean = pooled.mean();
        // One column alone has no direction of its own: keep the line's.
        if s.members.len() > 1 || seed_piece.is_some() {
            let (axis, _, across) = pooled.axis();
            dir = axis;
            band = half_width(across);
        }
    }
    gather(&s.pieces, seed_piece, Line { mean, dir, half_width: band }, params, cos_max, &mut s.members);
    // Along the line, in order of their means; each piece spans its
    // bounding box projected on the line (the points are denser near the
    // wearer, so a spread-based span would misplace the ends).
    for m in s.members.iter_mut() {
        m.0 = (s.pieces[m.1].footprint.mean() - mean).dot(dir);
    }
    s.members.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let mut start = 0;
    let mut reach = f64::NEG_INFINITY;
    for j in 0..=s.members.len() {
        let split = j == s.members.len() || {
            let (lo, _) = span(&s.pieces[s.members[j].1], mean, dir);
            let gap = lo - reach;
            let mid = mean + dir * (0.5 * (lo + reach));
            j > start && gap > allowed_gap(mid, dir, params)
        };
        if split {
            let run = &s.members[start..j];
            if let Some(seg) = segment_of(run, &s.pieces, mean, dir, min_length, params) {
                for &(_, k) in run {
                    s.pieces[k].used = true;
                    absorbed[s.pieces[k].cluster] = true;
                }
                out.push(seg);
            }
            start = j;
            reach = f64::NEG_INFINITY;
        }
        if j < s.members.len() {
            reach = reach.max(span(&s.pieces[s.members[j].1], mean, dir).1);
        }
    }
}

/// Half the width of a uniform band of σ `across` (√3 σ).
fn half_width(across: f64) -> f64 {
    3f64.sqrt() * across
}

/// A line pieces gather on: through `mean` along `dir`, `half_width` each
/// side of it (a wall's face is thin, a kerb's top 30 cm wide).
#[derive(Clone, Copy)]
struct Line {
    mean: DVec2,
    dir: DVec2,
    half_width: f64,
}

/// The unused pieces that lie on `line` (and the seed itself), into
/// `members` as (0, piece).
///
/// A piece joins when its mean is within `line_gate_m` of the line and it
/// points along the line or lies inside its band (√3 σ each side of its
/// mean across the line, within the gate plus the line's half-width). The
/// band matters for wide structure: the far end of a kerb is seen as short
/// patches across its width, elongated the other way, while a person beside
/// a thin wall spans more than its band.
fn gather(
    pieces: &[Piece],
    seed: Option<usize>,
    line: Line,
    params: &StructureParams,
    cos_max: f64,
    members: &mut Vec<(f64, usize)>,
) {
    members.clear();
    let normal = line.dir.perp();
    for (k, p) in pieces.iter().enumerate() {
        let is_seed = seed == Some(k);
        if !is_seed && p.used {
            continue;
        }
        let off = p.footprint.mean() - line.mean;
        let across = off.perp_dot(line.dir).abs();
        let elongated = p.along >= 2.0 * p.across;
        let spread = (p.along * p.axis.dot(normal)).hypot(p.across * p.axis.perp().dot(normal));
        let in_band = across + half_width(spread) <= params.line_gate_m + line.half_width;
        let aligned = !elongated || p.axis.dot(line.dir).abs() >= cos_max || in_band;
        if is_seed || (across <= params.line_gate_m && aligned) {
            members.push((0.0, k));
        }
    }
}

/// The piece's extent along the line through `mean` along `dir`: its
/// bounding box's corners projected (thin pieces: within their width).
fn span(p: &Piece, mean: DVec2, dir: DVec2) -> (f64, f64) {
    let corners = [p.min, DVec2::new(p.min.x, p.max.y), DVec2::new(p.max.x, p.min.y), p.max];
    corners.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), c| {
        let t = (*c - mean).dot(dir);
        (lo.min(t), hi.max(t))
    })
}

/// The widest gap at `at` on a line along `dir` that sampling explains.
fn allowed_gap(at: DVec2, dir: DVec2, params: &StructureParams) -> f64 {
    let r = at.length();
    if r < 1e-6 {
        return params.min_gap_m;
    }
    // sin of the angle between the line of sight and the surface.
    let sin = (at / r).perp_dot(dir).abs().max(1e-3);
    (params.gap_factor * r * params.angular_step_rad / sin)
        .clamp(params.min_gap_m, params.max_gap_m.max(params.min_gap_m))
}

/// The run of pieces as a segment, if long and straight enough.
fn segment_of(
    run: &[(f64, usize)],
    pieces: &[Piece],
    mean: DVec2,
    dir: DVec2,
    min_length: f64,
    params: &StructureParams,
) -> Option<StructureSegment> {
    let pooled = run.iter().fold(Footprint::default(), |acc, &(_, k)| acc.pooled(&pieces[k].footprint));
    let (_, _, across) = pooled.axis();
    let (lo, hi) = run.iter().fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), &(_, k)| {
        let (a, b) = span(&pieces[k], mean, dir);
        (lo.min(a), hi.max(b))
    });
    // NaN lengths (no finite bounds) are no segment.
    let long_enough = (hi - lo).is_finite() && hi - lo >= min_length;
    if !long_enough || across > params.line_lateral_m {
        return None;
    }
    // The ends on the run's own line: through the members' pooled mean.
    let m = pooled.mean();
    if m.perp_dot(dir).abs() < params.min_offset_m {
        return None;
    }
    // The line runs through the middle of the points, but what the wearer
    // meets is the near edge (the ground truth's nearest point): a kerb's
    // top is 30 cm wide, a wall's face a few cm of noise. Move the line
    // towards the wearer as far as the pieces' nearest points lie off it,
    // at most its half-width.
    let to_wearer = if m.perp_dot(dir) > 0.0 { dir.perp() } else { -dir.perp() };
    let edge =
        run.iter().map(|&(_, k)| (pieces[k].nearest - m).dot(to_wearer)).fold(0.0, f64::max).min(half_width(across));
    let m = m + to_wearer * edge;
    let shift = (m - mean).dot(dir);
    let a = m + dir * (lo - shift);
    let b = m + dir * (hi - shift);
    let ab = b - a;
    let u = if ab.length_squared() > 0.0 { (-a.dot(ab) / ab.length_squared()).clamp(0.0, 1.0) } else { 0.0 };
    Some(StructureSegment {
        a,
        b,
        nearest: a + ab * u,
        pieces: run.len() as u32,
        points: run.iter().map(|&(_, k)| pieces[k].footprint.n as u32).sum(),
    })
}

#[cfg(test)]
mod tests {
    use super::super::cluster::{ClusterParams, ClusterScratch, cluster_points};
    use super::*;
    use glam::Vec3;

    fn clusters(points: &[Vec3]) -> Vec<Cluster> {
        let mut out = Vec::new();
        cluster_points(points, &ClusterParams::default(), &mut ClusterScratch::default(), &mut out);
        out
    }

    /// The segments of `cs` on a first frame.
    fn fresh_segments(cs: &[Cluster], params: &StructureParams) -> (Vec<StructureSegment>, Vec<bool>) {
        let (mut segs, mut absorbed) = (Vec::new(), Vec::new());
        find_segments(cs, params, 0.0, &mut StructureScratch::default(), &mut segs, &mut absorbed);
        (segs, absorbed)
    }

    fn column(x: f32, y: f32, out: &mut Vec<Vec3>) {
        for k in 0..20 {
            out.push(Vec3::new(x, y, 0.1 + 0.1 * k as f32));
        }
    }

    /// The visible near half of a body of radius r at (x, y), as the
    /// cameras sample it (every 5 cm of arc).
    fn body(x: f32, y: f32, r: f32, out: &mut Vec<Vec3>) {
        let facing = (-y).atan2(-x);
        for i in -6..=6 {
            let a = facing + i as f32 * 0.25;
            for k in 0..17 {
                out.push(Vec3::new(x + r * a.cos(), y + r * a.sin(), 0.1 + 0.1 * k as f32));
            }
        }
    }

    /// A wall along y = 0.6 from `from` to `to` m as a stride-3 image
    /// samples it: columns r·Δθ/sin α ≈ 0.005·x²/0.6 m apart, dense near the
    /// wearer and a row of separate columns (clusters) beyond about 3.5 m.
    fn grazing_wall(from: f32, to: f32, out: &mut Vec<Vec3>) {
        let mut x = from;
        while x <= to {
            column(x, 0.6 + 0.01 * (x * 7.0).sin(), out);
            x += 0.005 * x * x / 0.6;
        }
    }

    #[test]
    fn a_wall_at_a_grazing_angle_is_one_segment_on_its_line() {
        let mut pts = Vec::new();
        grazing_wall(1.5, 8.0, &mut pts);
        let cs = clusters(&pts);
        assert!(cs.len() > 10, "the wall is in pieces: {}", cs.len());
        let (segs, absorbed) = fresh_segments(&cs, &StructureParams::default());
        assert_eq!(segs.len(), 1, "{segs:?}");
        let g = segs[0];
        for p in [g.a, g.b, g.nearest] {
            assert!((p.y - 0.6).abs() < 0.1, "{p} is off the wall's line");
        }
        let far = pts.iter().map(|p| p.x as f64).fold(0.0, f64::max);
        assert!((g.a.x.min(g.b.x) - 1.5).abs() < 0.1 && (g.a.x.max(g.b.x) - far).abs() < 0.1, "{g:?}");
        assert!((g.nearest.x - 1.5).abs() < 0.1, "{g:?}");
        assert!(absorbed.iter().all(|&a| a), "every piece is the wall's");
    }

    /// A kerb 30 cm wide, its near edge along y = −0.95, from x = 0.5 to
    /// 7.5 m, as a stride-3 image samples it: rows across its top and its
    /// near face r·Δθ/sin α apart, dense near the wearer and, beyond about
    /// 4.5 m, separate patches elongated across the kerb.
    fn kerb(out: &mut Vec<Vec3>) {
        let mut x = 0.5f32;
        while x <= 7.5 {
            for k in 0..=6 {
                out.push(Vec3::new(x, -0.95 - 0.05 * k as f32, 0.14));
            }
            out.push(Vec3::new(x, -0.95, 0.1));
            x += (0.005 * x * x / 1.1).max(0.05);
        }
    }

    #[test]
    fn a_wide_kerb_and_its_far_patches_are_one_segment_at_its_near_edge() {
        let mut pts = Vec::new();
        kerb(&mut pts);
        let cs = clusters(&pts);
        assert!(cs.len() > 5, "the far kerb is in patches: {}", cs.len());
        let (segs, absorbed) = fresh_segments(&cs, &StructureParams::default());
        assert_eq!(segs.len(), 1, "{segs:?}");
        let g = segs[0];
        assert!(absorbed.iter().all(|&a| a), "every patch is the kerb's: {absorbed:?}");
        assert!((g.a.x.min(g.b.x) - 0.5).abs() < 0.1 && g.a.x.max(g.b.x) > 7.0, "{g:?}");
        // The near edge, not the middle line at −1.1.
        assert!((g.nearest.y + 0.95).abs() < 0.03 && (g.nearest.x - 0.5).abs() < 0.1, "{g:?}");
    }

    #[test]
    fn people_side_by_side_and_a_pole_stay_objects() {
        let mut pts = Vec::new();
        // Five people abreast 6 m ahead, 0.8 m apart (0.35 m gaps).
        for k in -2..=2 {
            body(6.0, k as f32 * 0.8, 0.22, &mut pts);
        }
        // A pole of radius 5 cm.
        body(3.0, -1.5, 0.05, &mut pts);
        let cs = clusters(&pts);
        assert_eq!(cs.len(), 6);
        let (segs, absorbed) = fresh_segments(&cs, &StructureParams::default());
        assert!(segs.is_empty(), "{segs:?}");
        assert!(absorbed.iter().all(|&a| !a));
    }

    #[test]
    fn a_wall_whose_visible_part_shortens_stays_structure_and_off_switches_it_off() {
        let params = StructureParams::default();
        let mut s = StructureScratch::default();
        let (mut segs, mut absorbed) = (Vec::new(), Vec::new());
        let wall = |from: f32, to: f32| {
            let mut pts = Vec::new();
            grazing_wall(from, to, &mut pts);
            clusters(&pts)
        };
        find_segments(&wall(1.0, 4.0), &params, 0.0, &mut s, &mut segs, &mut absorbed);
        assert_eq!(segs.len(), 1);
        // Its end is near: 0.75 m of it left in view, below min_length_m,
        // after a small turn of the vest.
        find_segments(&wall(1.0, 1.75), &params, 0.01, &mut s, &mut segs, &mut absorbed);
        assert_eq!(segs.len(), 1, "continued from the last frame");
        // A fresh start does not know it.
        find_segments(&wall(1.0, 1.75), &params, 0.0, &mut StructureScratch::default(), &mut segs, &mut absorbed);
        assert!(segs.is_empty());
        let off = StructureParams { enabled: false, ..params };
        find_segments(&wall(1.0, 8.0), &off, 0.0, &mut s, &mut segs, &mut absorbed);
        assert!(segs.is_empty() && absorbed.iter().all(|&a| !a));
    }

    #[test]
    fn a_body_smeared_along_the_line_of_sight_is_not_a_wall() {
        // Depth noise at 6 m spreads a pole's points 2 m along its ray.
        let mut pts = Vec::new();
        for k in 0..60 {
            let r = 5.0 + k as f32 * 2.0 / 60.0;
            let dir = Vec3::new(0.97, 0.243, 0.0).normalize();
            for h in 0..5 {
                pts.push(dir * r + Vec3::new(0.0, 0.0, 0.3 + 0.08 * h as f32));
            }
        }
        let cs = clusters(&pts);
        assert_eq!(cs.len(), 1);
        let (segs, absorbed) = fresh_segments(&cs, &StructureParams::default());
        assert!(segs.is_empty() && !absorbed[0], "{segs:?}");
        let radial = StructureParams { min_offset_m: 0.0, ..Default::default() };
        assert_eq!(fresh_segments(&cs, &radial).0.len(), 1, "without the offset rule it would be");
    }

    #[test]
    fn the_rows_of_a_far_drop_off_are_one_hole_region_and_a_near_slab_stays_its_own() {
        // The lower level beyond a step 4.5 m ahead, seen from 1.2 m: rows
        // r²·Δθ/h apart along the line of sight (0.1 m at 5 m, 0.27 m at
        // 8 m), each row 2 m wide; and a missing slab 0.6 m across at 2.2 m.
        let mut pts = Vec::new();
        let mut r = 4.5f32;
        while r <= 8.0 {
            for k in 0..40 {
                pts.push(Vec3::new(r, -1.0 + k as f32 * 0.05, 0.0));
            }
            r += 0.005 * r * r / 1.2;
        }
        for i in 0..12 {
            for k in 0..12 {
                pts.push(Vec3::new(1.9 + i as f32 * 0.05, -0.75 + k as f32 * 0.05, 0.0));
            }
        }
        let mut holes = clusters(&pts);
        assert!(holes.len() > 5, "the far rows fall apart: {}", holes.len());
        let mut parent = Vec::new();
        merge_hole_regions(&mut holes, &StructureParams::default(), &mut parent);
        assert_eq!(holes.len(), 2, "{holes:?}");
        let far = holes.iter().find(|h| h.centroid.x > 4.0).unwrap();
        assert!((far.nearest_xy.x - 4.5).abs() < 0.05 && far.max.x > 7.5, "{far:?}");
        let slab = holes.iter().find(|h| h.centroid.x < 4.0).unwrap();
        assert_eq!(slab.points, 144);
        let off = StructureParams { hole_gap_factor: 0.0, ..Default::default() };
        let mut again = clusters(&pts);
        let n = again.len();
        merge_hole_regions(&mut again, &off, &mut parent);
        assert_eq!(again.len(), n, "0 switches the merge off");
    }

    #[test]
    fn absurd_parameters_are_refused_with_their_key() {
        use crate::perception::stage::PerceptionParams;
        use pedrisk_components::param_table::ParamTable;
        let structure = StructureParams { line_gate_m: f64::NAN, ..Default::default() };
        let e = PerceptionParams { structure, ..Default::default() }.validate().unwrap_err();
        assert!(e.message.starts_with("perception.structure.line_gate_m"), "{}", e.message);
        let structure = StructureParams { max_gap_m: -1.0, ..Default::default() };
        let e = PerceptionParams { structure, ..Default::default() }.validate().unwrap_err();
        assert_eq!(e.key, "perception.structure.max_gap_m");
        assert!(PerceptionParams::default().validate().is_ok());
    }
}
