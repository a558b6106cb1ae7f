//! Deprojection of depth images and their fusion into one cloud in the ego
//! frame, with voxel downsampling.
//!
//! Deprojection follows RealSense: Z = depth·scale, X = (u − cx)·Z/fx,
//! Y = (v − cy)·Z/fy in the camera's optical frame, then `ego_from_camera`.
//! Pixels with depth 0 (invalid) or outside [min, max] are skipped. The
//! voxel grid averages the points of each voxel; the stage feeds it while
//! deprojecting, so the full-resolution cloud is never stored.

use glam::{Vec3, Vec3A};

pub use pedrisk_components::perception::DepthCameraModel;

/// Calls `visit(pixel index, point in the ego frame)` for every valid
/// pixel of one depth image, every `stride`-th pixel in each direction.
/// Returns how many were visited. An image whose size does not match the
/// model, or a model that is not valid, visits nothing.
pub fn deproject_each(
    cam: &DepthCameraModel,
    depth: &[u16],
    stride: usize,
    range_m: (f32, f32),
    mut visit: impl FnMut(usize, Vec3),
) -> usize {
    let k = &cam.intrinsics;
    let (w, h) = (k.width as usize, k.height as usize);
    if !cam.is_valid() || depth.len() != w * h {
        return 0;
    }
    let stride = stride.max(1);
    let mut n = 0;
    let m = cam.ego_from_camera.matrix3;
    let t: Vec3A = cam.ego_from_camera.translation;
    for v in (0..h).step_by(stride) {
        let yn = (v as f32 - k.cy) / k.fy;
        // The ray direction in the ego frame for this row, per unit of Z.
        let row: Vec3A = m.y_axis * yn + m.z_axis;
        for u in (0..w).step_by(stride) {
            let i = v * w + u;
            let d = depth[i];
            if d == 0 {
                continue;
            }
            let z = d as f32 * cam.depth_scale;
            if z < range_m.0 || z > range_m.1 {
                continue;
            }
            let xn = (u as f32 - k.cx) / k.fx;
            visit(i, (t + (row + m.x_axis * xn) * z).into());
            n += 1;
        }
    }
    n
}

/// Reused buffers of [`fuse_image`]: one sample row's valid columns and
/// depths, and per sample column its normalised x and which thinning
/// factors it is a multiple of.
#[derive(Clone, Debug, Default)]
pub struct FuseScratch {
    cols: Vec<u32>,
    depth: Vec<u16>,
    xn: Vec<f32>,
    multiples: Vec<u8>,
    /// One sample row's points, handed to the grid as a run (in registers'
    /// layout: the key and the sum read them as one load each).
    points: Vec<Vec3A>,
}

/// Largest depth-adaptive thinning, in sample steps along each axis.
pub const MAX_THINNING: usize = 4;

/// How [`fuse_image`] samples an image: every `stride`-th pixel, and near
/// surfaces thinned further so that a voxel of `voxel_m` still gets about
/// `samples_per_voxel` samples along each image axis. At depth z one voxel
/// spans f·v/z pixels, so a surface at 1 m gets 21 pixels per 5 cm voxel
/// with a 424 px focal length: at stride 3 that is 7 samples along each
/// axis, 49 per voxel face, all averaged into one centroid. Thinning by t
/// keeps a sample when its row and column indices (in stride steps) are both
/// multiples of t, with t the largest (up to [`MAX_THINNING`]) that keeps
/// `samples_per_voxel`; `samples_per_voxel = 0` keeps every stride-th pixel.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FuseSampling {
    /// Every n-th pixel in each direction.
    pub stride: usize,
    /// Samples per voxel edge kept at least when thinning (0: no thinning).
    pub samples_per_voxel: f32,
    /// The voxel edge the samples feed, m.
    pub voxel_m: f32,
}

impl FuseSampling {
    /// Every `stride`-th pixel, no thinning.
    pub fn uniform(stride: usize) -> Self {
        Self { stride, samples_per_voxel: 0.0, voxel_m: 0.05 }
    }

    /// Depths at or below which the thinning is at least 2, 3, 4, m, for a
    /// focal length `f_px`.
    fn thresholds(&self, f_px: f32) -> [f32; MAX_THINNING - 1] {
        // Zero, negative or NaN: no thinning.
        if self.samples_per_voxel.is_nan() || self.samples_per_voxel <= 0.0 {
            return [f32::NEG_INFINITY; MAX_THINNING - 1];
        }
        // Samples per voxel edge at depth z and thinning t: f·v / (z·stride·t).
        let k = f_px * self.voxel_m / (self.samples_per_voxel * self.stride.max(1) as f32);
        std::array::from_fn(|i| k / (i + 2) as f32)
    }
}

/// The first raw depth value d ≥ 1 whose depth `d · scale` passes `test`,
/// or 2¹⁶ when none does. `test` must be false up to some depth and true
/// beyond it: `d · scale` is monotonic in d (scale > 0), so a test on the
/// depth in metres becomes a comparison of the raw value, bit for bit the
/// same decision.
fn first_raw(scale: f32, test: impl Fn(f32) -> bool) -> u32 {
    let (mut lo, mut hi) = (1u32, 1 << 16);
    // The answer is in [lo, hi]: values below lo fail.
    while lo < hi {
        let mid = (lo + hi) / 2;
        if test(mid as f32 * scale) { hi = mid } else { lo = mid + 1 }
    }
    lo
}

/// `!(z <= bound)`: true beyond the bound and for a NaN bound.
fn not_at_most(z: f32, bound: f32) -> bool {
    z.partial_cmp(&bound).is_none_or(std::cmp::Ordering::is_gt)
}

/// The raw depth values d of [`deproject_each`]'s test `d != 0` and
/// `lo ≤ d·scale ≤ hi`, as `(first, last)`; None when no value passes.
fn raw_range(range_m: (f32, f32), scale: f32) -> Option<(u32, u32)> {
    let first = first_raw(scale, |z| z >= range_m.0);
    // The last value with z ≤ hi is one before the first with !(z ≤ hi)
    // (the negation keeps a NaN bound false for every depth, as the test is).
    let last = first_raw(scale, |z| not_at_most(z, range_m.1)) as i64 - 1;
    (first as i64 <= last).then_some((first, last as u32))
}

/// Deprojects one depth image sampled as `sampling` says (with no thinning,
/// the pixels of [`deproject_each`]), rotated by `level` after
/// `ego_from_camera`, and adds the points to `grid`. Returns how many points
/// were added.
///
/// Three things make it faster than `deproject_each` feeding
/// `grid.add(level * p)`, measured with `cargo bench --bench perception`:
/// - `level` is folded into the camera's transform once per image instead
///   of a quaternion rotation per point (a fifth of fusion's time). The
///   points equal the per-point form up to float rounding.
/// - Each sample row is first compacted to its valid samples without a
///   branch per pixel: about half the pixels are invalid or out of range,
///   in no predictable pattern, and the mispredicted branch on the depth
///   value was the hottest instruction of fusion (perf annotate).
/// - Near surfaces are thinned ([`FuseSampling`]): most of their samples
///   only add to a voxel that already has several, and the voxel insertion
///   is what fusion spends its time on. The thinning is decided in the same
///   branch-free compaction (three depth comparisons and a bit test).
pub fn fuse_image(
    cam: &DepthCameraModel,
    depth: &[u16],
    sampling: FuseSampling,
    range_m: (f32, f32),
    level: glam::Quat,
    grid: &mut VoxelGrid,
    scratch: &mut FuseScratch,
) -> usize {
    let k = &cam.intrinsics;
    let (w, h) = (k.width as usize, k.height as usize);
    if !cam.is_valid() || depth.len() != w * h {
        return 0;
    }
    let stride = sampling.stride.max(1);
    let scale = cam.depth_scale;
    let Some((first, last)) = raw_range(range_m, scale) else { return 0 };
    let ncols = w.div_ceil(stride);
    let FuseScratch { cols, depth: ds, xn, multiples, points } = scratch;
    cols.clear();
    cols.resize(ncols, 0);
    ds.clear();
    ds.resize(ncols, 0);
    xn.clear();
    xn.extend((0..w).step_by(stride).map(|u| (u as f32 - k.cx) / k.fx));
    // Bit t set when the index is a multiple of t (t = 1..=MAX_THINNING).
    let multiple_bits = |i: usize| (1..=MAX_THINNING).fold(0u8, |b, t| b | ((i.is_multiple_of(t) as u8) << t));
    multiples.clear();
    multiples.extend((0..ncols).map(multiple_bits));
    let thresholds = sampling.thresholds(k.fx.min(k.fy));
    let thinned = thresholds[0] > f32::NEG_INFINITY;
    // Thinning t applies below the first raw depth that is not within its threshold.
    let thin_below = thresholds.map(|t| first_raw(scale, |z| not_at_most(z, t)));
    let row_test = RowTest { first, span: last - first, thin_below };
    let level_from_camera = glam::Affine3A::from_quat(level) * cam.ego_from_camera;
    let m = level_from_camera.matrix3;
    let t: Vec3A = level_from_camera.translation;
    let mut total = 0;
    for (r, v) in (0..h).step_by(stride).enumerate() {
        let line = &depth[v * w..(v + 1) * w];
        // Touch every cache line of the next sample row first: these loads
        // do not depend on each other, so their misses overlap (safe code's
        // prefetch, as in `VoxelGrid::add_run`).
        if let Some(next) = depth.get((v + stride) * w..(v + stride + 1) * w) {
            std::hint::black_box(next.iter().step_by(32).fold(0u16, |a, &d| a ^ d));
        }
        let n = if thinned {
            row_test.compact::<true>(line, stride, multiples, multiple_bits(r), cols, ds)
        } else {
            row_test.compact::<false>(line, stride, multiples, 0, cols, ds)
        };
        let yn = (v as f32 - k.cy) / k.fy;
        let row: Vec3A = m.y_axis * yn + m.z_axis;
        points.clear();
        points.extend(cols[..n].iter().zip(&ds[..n]).map(|(&c, &d)| {
            let z = d as f32 * scale;
            t + (row + m.x_axis * xn[c as usize]) * z
        }));
        grid.add_run(points);
        total += n;
    }
    total
}

/// Which samples of a row [`fuse_image`] keeps, on raw depth values.
struct RowTest {
    /// Valid raw depths are `first ..= first + span`.
    first: u32,
    span: u32,
    /// Thinning is at least t + 2 for raw depths below `thin_below[t]`.
    thin_below: [u32; MAX_THINNING - 1],
}

impl RowTest {
    /// Whether a raw depth is valid and inside the range: one subtraction
    /// and compare, which the compiler keeps as arithmetic where the float
    /// form `d != 0 && z >= lo && z <= hi` compiled to branches.
    #[inline]
    fn valid(&self, raw: u32) -> bool {
        raw.wrapping_sub(self.first) <= self.span
    }

    /// Compacts one sample row (depth, and which thinning factors its
    /// column index is a multiple of) to the kept samples' column indices
    /// and raw depths, without a branch per sample (see [`fuse_image`]);
    /// returns how many. An index loop: `step_by` zipped with the column
    /// bits compiled to an iterator state machine spilled to the stack.
    #[inline]
    fn compact<const THINNED: bool>(
        &self,
        line: &[u16],
        stride: usize,
        column_bits: &[u8],
        row_bits: u8,
        cols: &mut [u32],
        ds: &mut [u16],
    ) -> usize {
        let ncols = cols.len().min(ds.len()).min(column_bits.len()).min(line.len().div_ceil(stride));
        let mut n = 0;
        for c in 0..ncols {
            let d = line[c * stride];
            let raw = d as u32;
            cols[n] = c as u32;
            ds[n] = d;
            let valid = self.valid(raw);
            let kept = if THINNED {
                let [b2, b3, b4] = self.thin_below;
                let thinning = 1 + (raw < b2) as u32 + (raw < b3) as u32 + (raw < b4) as u32;
                (row_bits & column_bits[c]) >> thinning & 1 == 1
            } else {
                true
            };
            n += (valid & kept) as usize;
        }
        n
    }
}

/// Appends the valid pixels of one depth image, deprojected into the ego
/// frame, to `out` (see [`deproject_each`]).
pub fn deproject_into(
    cam: &DepthCameraModel,
    depth: &[u16],
    stride: usize,
    range_m: (f32, f32),
    out: &mut Vec<Vec3>,
) -> usize {
    deproject_each(cam, depth, stride, range_m, |_, p| out.push(p))
}

/// An open-addressing table of occupied voxels, filled point by point and
/// reused between frames (no allocation once it has grown).
///
/// The table holds 4-byte indices into a dense accumulator list, so that
/// for a 75 000-point frame it stays at 512 KiB and in cache; voxels come
/// out in the order they were first touched, which is deterministic for a
/// given input (sorting them by key was a quarter of the time, measured).
#[derive(Clone, Debug, Default)]
pub struct VoxelGrid {
    table: Vec<u32>,
    /// (key, sum, count) per occupied voxel, in first-touch order.
    voxels: Vec<(u64, Vec3, u32)>,
    inv: f32,
    last: Option<(u64, u32)>,
    /// Direct-mapped cache of recently touched voxels (key, index), small
    /// enough for L1: the voxels of the row above are usually still in it,
    /// so most points skip the table, whose probes miss the cache.
    recent: Vec<(u64, u32)>,
    /// The keys of the run being added ([`VoxelGrid::add_run`]).
    run_keys: Vec<u64>,
}

const RECENT: usize = 1024;

/// Not a voxel key (keys use 63 bits): a point that is not finite or out of range.
const NO_KEY: u64 = u64::MAX;

/// The table slot a key's probe starts at (Fibonacci hashing).
#[inline]
pub(super) fn home_slot(key: u64, mask: usize) -> usize {
    (key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 32) as usize & mask
}

/// Marks an empty table slot.
const EMPTY: u32 = u32::MAX;

/// floor() without the libm call (baseline x86-64 has no SSE4.1 `roundps`:
/// `f32::floor` was 11 % of fusion time). Exact for |x| < 2³¹.
#[inline]
fn floor_i32(x: f32) -> i32 {
    let i = x as i32;
    i - ((i as f32) > x) as i32
}

/// A point's voxel key, or [`NO_KEY`] for a point that is not finite or out
/// of range: the definition, used one point at a time ([`VoxelGrid::add`]);
/// a row's keys are [`voxel_key_or_none_a`]'s, the same bit for bit.
#[inline]
fn voxel_key_or_none(p: Vec3, inv: f32) -> u64 {
    // 21 bits per axis around the origin: ±52 km at 5 cm, far beyond any range.
    const LIM: f32 = (1 << 20) as f32;
    let q = p * inv;
    // Also false for NaN.
    let inside = q.x.abs() < LIM && q.y.abs() < LIM && q.z.abs() < LIM;
    let f = |x: f32| (floor_i32(x) + (1 << 20)) as u32 as u64;
    let key = f(q.x) << 42 | f(q.y) << 21 | f(q.z);
    if inside { key } else { NO_KEY }
}

/// [`voxel_key_or_none`] of a point in a vector register, the same key bit
/// for bit, with no float-to-integer conversion. The scalar form spent most
/// of its instructions on the saturating `f32 as i32` (a NaN and two range
/// fix-ups per axis), and the row's key pass was a fifth of fusion's time
/// (perf annotate). Here the three axes are scaled, floored and tested in
/// one register (glam's SSE2 floor), and each integer is read from the bits
/// of a float: for an integer y with 0 ≤ y < 2²³, y + 2²³ is exact and its
/// low 23 bits are y.
#[inline]
fn voxel_key_or_none_a(p: Vec3A, inv: f32) -> u64 {
    const LIM: f32 = (1 << 20) as f32;
    const BIAS: f32 = ((1 << 23) + (1 << 20)) as f32;
    let q = p * inv;
    // Also false for NaN.
    let inside = q.abs().cmplt(Vec3A::splat(LIM)).all();
    // floor(q) + 2²⁰ in [0, 2²¹) for an inside point: exact, as is adding 2²³.
    let f = q.floor() + Vec3A::splat(BIAS);
    let bits = |x: f32| (x.to_bits() & 0x1F_FFFF) as u64;
    let key = bits(f.x) << 42 | bits(f.y) << 21 | bits(f.z);
    if inside { key } else { NO_KEY }
}

#[inline]
fn voxel_key(p: Vec3, inv: f32) -> Option<u64> {
    Some(voxel_key_or_none(p, inv)).filter(|&k| k != NO_KEY)
}

impl VoxelGrid {
    /// Starts a frame of voxels of edge `voxel_m`, sized for about
    /// `expected` occupied voxels (more are accepted: the table doubles
    /// and keeps its size for the next frames).
    pub fn begin(&mut self, voxel_m: f32, expected: usize) {
        self.inv = 1.0 / voxel_m;
        // Load factor at most 1/2.
        let cap = (2 * expected + 2).next_power_of_two().max(64).max(self.table.len());
        self.table.clear();
        self.table.resize(cap, EMPTY);
        self.voxels.clear();
        self.last = None;
        self.recent.clear();
        self.recent.resize(RECENT, (u64::MAX, EMPTY));
    }

    /// Adds one point; non-finite points are dropped.
    #[inline]
    pub fn add(&mut self, p: Vec3) {
        self.add_indexed(p);
    }

    /// Adds a run of points (one sample row of an image), as [`Self::add`]
    /// would one by one, in the same order and with the same result.
    ///
    /// Why a run: fusion's time is the table probe of a voxel the recent
    /// cache does not hold, and that load misses the cache (perf annotate:
    /// a fifth of the grid's time on the one compare after it). Added one
    /// by one, each miss waits for the previous point's. Here the run's
    /// keys are computed first and their home slots read in a loop whose
    /// loads do not depend on each other, so the misses overlap; the
    /// insertion pass then finds those lines in the cache. (Safe code: a
    /// plain load is the prefetch, and the workspace denies `unsafe`.)
    pub fn add_run(&mut self, points: &[Vec3A]) {
        let mut keys = std::mem::take(&mut self.run_keys);
        keys.clear();
        keys.extend(points.iter().map(|&p| voxel_key_or_none_a(p, self.inv)));
        let mask = self.table.len().wrapping_sub(1);
        if !self.table.is_empty() {
            // Every key's slot, repeats and NO_KEY too: a test for a new key
            // here was a mispredicted branch (four in ten samples repeat the
            // previous voxel), and a repeat's slot is already in L1.
            let seen = keys.iter().fold(0u32, |seen, &k| seen ^ self.table[home_slot(k, mask)]);
            std::hint::black_box(seen);
        }
        for (&p, &k) in points.iter().zip(&keys) {
            if k != NO_KEY {
                self.add_key(p.into(), k);
            }
        }
        self.run_keys = keys;
    }

    /// Adds `points` one by one as [`Self::add_indexed`] would, and appends
    /// each one's voxel index to `indices` (`u32::MAX` for a point it drops).
    /// The keys come from the vector form, [`voxel_key_or_none_a`] (the
    /// scalar key's saturating conversions were a third of the clustering's
    /// voxel pass).
    pub fn add_each_indexed(&mut self, points: &[Vec3], indices: &mut Vec<u32>) {
        for &p in points {
            let k = voxel_key_or_none_a(p.into(), self.inv);
            indices.push(if k == NO_KEY { u32::MAX } else { self.add_key(p, k) });
        }
    }

    /// Adds one point and returns the index of its voxel (None for a
    /// non-finite point).
    #[inline]
    pub fn add_indexed(&mut self, p: Vec3) -> Option<u32> {
        let key = voxel_key(p, self.inv)?;
        Some(self.add_key(p, key))
    }

    /// Adds point `p` of voxel `key`; returns the voxel's index.
    ///
    /// Inlined into the row loop: four in ten samples repeat the previous
    /// voxel and most others are in the recent cache, and as a call each
    /// paid its pushes and pops (perf annotate). The table probe stays out
    /// of line. Measured 0.91× (criterion, 12 interleaved pairs), bit for
    /// bit the same output.
    #[inline(always)]
    fn add_key(&mut self, p: Vec3, key: u64) -> u32 {
        // Points arrive in scanline order: most share the previous voxel.
        if let Some((k, i)) = self.last
            && k == key
        {
            let v = &mut self.voxels[i as usize];
            v.1 += p;
            v.2 += 1;
            return i;
        }
        let h = key.wrapping_mul(0x9E37_79B9_7F4A_7C15);
        let r = (h >> 54) as usize & (RECENT - 1);
        if self.recent[r].0 == key {
            let i = self.recent[r].1;
            let v = &mut self.voxels[i as usize];
            v.1 += p;
            v.2 += 1;
            self.last = Some((key, i));
            return i;
        }
        self.add_key_from_table(p, key, r)
    }

    /// [`Self::add_key`] of a voxel in neither the last nor the recent slot
    /// `r`: the table probe, and the insertion of a new voxel.
    #[inline(never)]
    fn add_key_from_table(&mut self, p: Vec3, key: u64, r: usize) -> u32 {
        if 2 * self.voxels.len() + 2 > self.table.len() {
            self.grow();
        }
        let i = match self.slot(key) {
            Ok(i) => {
                let v = &mut self.voxels[i as usize];
                v.1 += p;
                v.2 += 1;
                i
            }
            Err(s) => {
                let i = self.voxels.len() as u32;
                self.table[s] = i;
                self.voxels.push((key, p, 1));
                i
            }
        };
        self.last = Some((key, i));
        self.recent[r] = (key, i);
        i
    }

    /// The voxel with this key, or the empty slot where it would go.
    #[inline]
    fn slot(&self, key: u64) -> Result<u32, usize> {
        let mask = self.table.len() - 1;
        // Fibonacci hashing, linear probing.
        let mut s = home_slot(key, mask);
        loop {
            match self.table[s] {
                EMPTY => return Err(s),
                i if self.voxels[i as usize].0 == key => return Ok(i),
                _ => s = (s + 1) & mask,
            }
        }
    }

    /// The index of the voxel `(dx, dy, dz)` voxels away from voxel `i`, if
    /// it is occupied.
    #[inline]
    pub fn neighbour(&self, i: u32, (dx, dy, dz): (i32, i32, i32)) -> Option<u32> {
        let key = self.voxels[i as usize].0;
        let off = ((dx as i64) << 42) + ((dy as i64) << 21) + dz as i64;
        self.slot(key.wrapping_add(off as u64)).ok()
    }

    fn grow(&mut self) {
        let cap = self.table.len() * 2;
        self.table.clear();
        self.table.resize(cap, EMPTY);
        let mask = cap - 1;
        for (i, v) in self.voxels.iter().enumerate() {
            let mut s = home_slot(v.0, mask);
            while self.table[s] != EMPTY {
                s = (s + 1) & mask;
            }
            self.table[s] = i as u32;
        }
    }

    /// The key of voxel `i`: its integer coordinates, offset by 2²⁰ so
    /// that they are positive, as 21-bit fields x, y, z from the top.
    #[inline]
    pub fn key(&self, i: u32) -> u64 {
        self.voxels[i as usize].0
    }

    /// Number of occupied voxels so far.
    pub fn len(&self) -> usize {
        self.voxels.len()
    }

    /// Whether no point has been added.
    pub fn is_empty(&self) -> bool {
        self.voxels.is_empty()
    }

    /// Appends the voxel centroids to `out`.
    pub fn finish_into(&self, out: &mut Vec<Vec3>) {
        out.extend(self.voxels.iter().map(|&(_, sum, n)| sum / n as f32));
    }
}

/// Replaces `points` by the centroids of their occupied voxels of size
/// `voxel_m`, in first-touch order. Non-finite points are dropped.
pub fn voxel_downsample(points: &mut Vec<Vec3>, voxel_m: f32, grid: &mut VoxelGrid) {
    grid.begin(voxel_m, points.len());
    for p in points.iter() {
        grid.add(*p);
    }
    points.clear();
    grid.finish_into(points);
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{Affine3A, Mat3A};

    fn forward_camera(w: u32, h: u32) -> DepthCameraModel {
        // Optical z → ego x, optical x → −y, optical y → −z, 1.3 m up.
        let m = Mat3A::from_cols(Vec3A::new(0.0, -1.0, 0.0), Vec3A::new(0.0, 0.0, -1.0), Vec3A::new(1.0, 0.0, 0.0));
        DepthCameraModel {
            intrinsics: pedrisk_components::perception::Intrinsics {
                width: w,
                height: h,
                fx: 100.0,
                fy: 100.0,
                cx: (w as f32 - 1.0) / 2.0,
                cy: (h as f32 - 1.0) / 2.0,
            },
            depth_scale: 0.001,
            ego_from_camera: Affine3A { matrix3: m, translation: Vec3A::new(0.0, 0.0, 1.3) },
        }
    }

    #[test]
    fn deprojects_like_realsense_into_the_ego_frame() {
        let cam = forward_camera(5, 5);
        let mut depth = vec![0u16; 25];
        depth[2 * 5 + 2] = 2000; // centre pixel at 2 m
        depth[2 * 5 + 4] = 1000; // two pixels right of centre at 1 m
        let mut out = Vec::new();
        assert_eq!(deproject_into(&cam, &depth, 1, (0.1, 10.0), &mut out), 2);
        assert!((out[0] - Vec3::new(2.0, 0.0, 1.3)).length() < 1e-6);
        // x_opt = 2 px · 1 m / 100 px = 0.02 m to the right = −y in the ego frame.
        assert!((out[1] - Vec3::new(1.0, -0.02, 1.3)).length() < 1e-6);
    }

    #[test]
    fn bad_input_appends_nothing() {
        let mut cam = forward_camera(4, 4);
        let mut out = Vec::new();
        assert_eq!(deproject_into(&cam, &[1000; 15], 1, (0.1, 10.0), &mut out), 0, "wrong size");
        assert_eq!(deproject_into(&cam, &[0; 16], 1, (0.1, 10.0), &mut out), 0, "all invalid");
        cam.intrinsics.fx = f32::NAN;
        assert_eq!(deproject_into(&cam, &[1000; 16], 1, (0.1, 10.0), &mut out), 0, "NaN intrinsics");
        cam.intrinsics.fx = f32::INFINITY;
        assert!(!cam.is_valid());
    }

    /// Every raw depth value is kept or dropped by the raw-value tests
    /// exactly as by the float tests they replace, for range bounds on,
    /// between and beyond the values of several scales, and NaN bounds.
    #[test]
    fn raw_depth_tests_decide_as_the_float_tests() {
        for scale in [0.001f32, 0.000_125, 0.000_1, 0.01, 1.0] {
            for range in [
                (0.2, 8.0),
                (0.3, 10.0),
                (0.0, f32::INFINITY),
                (0.001, 0.002),
                (5.0, 1.0),
                (f32::NAN, 8.0),
                (0.2, f32::NAN),
            ] {
                let bounds = raw_range(range, scale).map(|(first, last)| RowTest {
                    first,
                    span: last - first,
                    thin_below: [0; MAX_THINNING - 1],
                });
                for t in [f32::NEG_INFINITY, 0.0, 0.8, 1.5, 1e9] {
                    let below = first_raw(scale, |z| not_at_most(z, t));
                    for d in 0..=u16::MAX {
                        let z = d as f32 * scale;
                        let float = d != 0 && z >= range.0 && z <= range.1;
                        let raw = bounds.as_ref().is_some_and(|test| test.valid(d as u32));
                        assert_eq!(raw, float, "scale {scale}, range {range:?}, d {d}");
                        if d != 0 {
                            assert_eq!((d as u32) < below, z <= t, "scale {scale}, threshold {t}, d {d}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn a_run_of_points_fills_the_grid_as_one_by_one() {
        // Rows of a noisy surface with invalid points among them, and enough
        // voxels that the table grows in the middle of a run.
        let mut rng = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            rng ^= rng << 13;
            rng ^= rng >> 7;
            rng ^= rng << 17;
            (rng >> 40) as f32 / (1u64 << 24) as f32
        };
        let rows: Vec<Vec<Vec3>> = (0..120)
            .map(|r| {
                (0..300)
                    .map(|c| match (r * 300 + c) % 97 {
                        0 => Vec3::NAN,
                        1 => Vec3::splat(1e30),
                        _ => Vec3::new(1.0 + 6.0 * next(), c as f32 * 0.02 - 3.0, r as f32 * 0.02 + 0.01 * next()),
                    })
                    .collect()
            })
            .collect();
        let (mut one, mut run) = (VoxelGrid::default(), VoxelGrid::default());
        one.begin(0.05, 16);
        run.begin(0.05, 16);
        for row in &rows {
            row.iter().for_each(|&p| one.add(p));
            run.add_run(&row.iter().map(|&p| p.into()).collect::<Vec<_>>());
        }
        let (mut a, mut b) = (Vec::new(), Vec::new());
        one.finish_into(&mut a);
        run.finish_into(&mut b);
        assert!(a.len() > 10_000, "{} voxels", a.len());
        assert_eq!(a.len(), b.len());
        // The same voxels in the same order, bit for bit.
        assert!(a.iter().zip(&b).all(|(p, q)| p.to_array().map(f32::to_bits) == q.to_array().map(f32::to_bits)));
        assert_eq!(one.neighbour(0, (0, 1, 0)), run.neighbour(0, (0, 1, 0)));
    }

    #[test]
    fn voxels_average_and_are_deterministic() {
        let mut pts =
            vec![Vec3::new(0.01, 0.01, 0.01), Vec3::new(0.03, 0.03, 0.03), Vec3::new(0.51, 0.0, 0.0), Vec3::NAN];
        let mut s = VoxelGrid::default();
        voxel_downsample(&mut pts, 0.05, &mut s);
        assert_eq!(pts.len(), 2);
        assert!((pts[0] - Vec3::splat(0.02)).length() < 1e-6);
        let mut a: Vec<Vec3> =
            (0..1000).map(|i| Vec3::new((i % 37) as f32 * 0.013, (i % 11) as f32 * 0.07, 0.0)).collect();
        let mut b: Vec<Vec3> = a.iter().rev().copied().collect();
        voxel_downsample(&mut a, 0.05, &mut s);
        voxel_downsample(&mut b, 0.05, &mut s);
        assert_eq!(a.len(), b.len());
        let key = |p: &Vec3| voxel_key(*p, 20.0).unwrap();
        a.sort_by_key(key);
        b.sort_by_key(key);
        for (p, q) in a.iter().zip(&b) {
            assert!((*p - *q).length() < 1e-5, "the same voxels whatever the input order");
        }
        // The table grows past its first size without losing voxels.
        let mut grid = VoxelGrid::default();
        grid.begin(0.05, 1);
        for i in 0..5000 {
            grid.add(Vec3::new(i as f32 * 0.1, 0.0, 0.0));
            grid.add(Vec3::new(i as f32 * 0.1 + 0.01, 0.0, 0.0));
        }
        assert_eq!(grid.len(), 5000);
        assert_eq!(floor_i32(-0.5), -1);
        assert_eq!(floor_i32(-1.0), -1);
        assert_eq!(floor_i32(2.7), 2);
        assert_eq!(voxel_key(Vec3::new(f32::NAN, 0.0, 0.0), 20.0), None);
        assert_eq!(voxel_key(Vec3::new(6e4, 0.0, 0.0), 20.0), None, "beyond ±52 km");
        assert_eq!(voxel_key(Vec3::new(-5e4, 0.0, 0.0), 20.0).map(|k| k >> 42), Some((1 << 20) - 1_000_000));
    }

    /// The register form of the key is the scalar form bit for bit: on a
    /// dense sweep across voxel boundaries at several voxel sizes, on exact
    /// boundaries, signed zeros, the ±2²⁰-voxel limit and non-finite values.
    #[test]
    fn the_register_key_is_the_scalar_key() {
        let mut special = vec![0.0, -0.0, 1.0, -1.0, 0.05, -0.05, f32::NAN, f32::INFINITY, f32::NEG_INFINITY];
        for inv in [20.0f32, 10.0, 1.0 / 0.03] {
            let lim = (1 << 20) as f32 / inv;
            special.extend([lim, -lim, lim.next_down(), (-lim).next_up(), lim * 1.5, f32::MAX, f32::MIN_POSITIVE]);
        }
        let mut values = special.clone();
        // A sweep from -12 m to 12 m in steps that land on and beside boundaries.
        values.extend((-240_000..240_000).map(|i| i as f32 * 5e-5));
        let mut checked = 0;
        for inv in [20.0f32, 10.0, 1.0 / 0.03] {
            for (i, &x) in values.iter().enumerate() {
                let y = special[i % special.len()];
                let z = values[(i * 7919) % values.len()];
                for p in [Vec3::new(x, y, z), Vec3::new(z, x, y), Vec3::new(y, z, x)] {
                    assert_eq!(voxel_key_or_none_a(p.into(), inv), voxel_key_or_none(p, inv), "{p:?} at {inv}");
                    checked += 1;
                }
            }
        }
        assert!(checked > 4_000_000);
    }

    /// A wall facing the camera at 0.8, 1.5 and 4 m through a 424 px lens
    /// (the D430's at 848 × 480): thinning keeps every occupied voxel and
    /// far fewer samples where they crowd, and none fewer far away.
    #[test]
    fn thinning_keeps_the_voxels_and_drops_crowded_samples() {
        let mut cam = forward_camera(848, 480);
        (cam.intrinsics.fx, cam.intrinsics.fy) = (424.0, 424.0);
        let mut thin = FuseSampling { stride: 3, samples_per_voxel: 2.0, voxel_m: 0.05 };
        let uniform = FuseSampling::uniform(3);
        let mut scratch = FuseScratch::default();
        let mut counts = Vec::new();
        for (z_mm, expect_thinning) in [(800u16, 4), (1500, 2), (4000, 1)] {
            let depth = vec![z_mm; 848 * 480];
            let mut voxels = |sampling| {
                let mut grid = VoxelGrid::default();
                grid.begin(0.05, 1000);
                let n = fuse_image(&cam, &depth, sampling, (0.2, 8.0), glam::Quat::IDENTITY, &mut grid, &mut scratch);
                let mut keys: Vec<u64> = grid.voxels.iter().map(|v| v.0).collect();
                keys.sort_unstable();
                (n, keys)
            };
            let (n_all, all) = voxels(uniform);
            let (n_thin, thinned) = voxels(thin);
            assert_eq!(thinned, all, "{z_mm} mm: the same voxels occupied");
            let ratio = n_all as f64 / n_thin as f64;
            let t = expect_thinning as f64;
            assert!(
                (ratio - t * t).abs() < 0.2 * t * t,
                "{z_mm} mm: {n_all} → {n_thin} samples, expected about 1/{}",
                t * t
            );
            counts.push(n_thin);
        }
        // Off is the uniform stride.
        thin.samples_per_voxel = 0.0;
        let depth = vec![800u16; 848 * 480];
        let mut grid = VoxelGrid::default();
        grid.begin(0.05, 1000);
        let n = fuse_image(&cam, &depth, thin, (0.2, 8.0), glam::Quat::IDENTITY, &mut grid, &mut scratch);
        assert_eq!(n, 283 * 160);
        assert!(counts[0] < counts[2]);
    }
}
