//! The 3D world the cameras see, in the world frame (z up, metres): a
//! ground plane (optionally sloped) with pits for holes and drop-offs, and
//! primitives with analytic ray intersections. `f32` throughout: at 10 m its
//! resolution is 1 µm, far below the millimetre depth unit.

use glam::{Vec2, Vec3};

/// Ground-truth instance labels in the mask images.
pub const LABEL_NONE: u16 = 0;
pub const LABEL_GROUND: u16 = 1;
/// Objects, obstacles and holes are labelled `LABEL_FIRST_INSTANCE + index`
/// into the scene's instance table (objects first, then obstacles in file
/// order); 2 is reserved.
pub const LABEL_FIRST_INSTANCE: u16 = 3;

/// Surface materials: the share of pixels a stereo camera fails to match on
/// them (low texture, dark, specular), for the `realsense` noise profile.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Deserialize, serde::Serialize)]
#[serde(rename_all = "snake_case")]
pub enum Material {
    Asphalt,
    Concrete,
    WhiteWall,
    Fabric,
    DarkFabric,
    Metal,
    Glass,
    Wood,
    Foliage,
}

impl Material {
    /// Probability that a pixel on this surface has no depth.
    pub fn invalid_probability(self) -> f32 {
        match self {
            Material::Asphalt => 0.01,
            Material::Concrete => 0.01,
            Material::WhiteWall => 0.15,
            Material::Fabric => 0.02,
            Material::DarkFabric => 0.12,
            Material::Metal => 0.08,
            Material::Glass => 0.5,
            Material::Wood => 0.02,
            Material::Foliage => 0.05,
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Shape {
    /// Vertical cylinder with a top cap.
    Cylinder {
        center: Vec2,
        radius: f32,
        z0: f32,
        z1: f32,
    },
    Sphere {
        center: Vec3,
        radius: f32,
    },
    /// Box rotated by `yaw` about z: `half` extents in its own x/y, its
    /// bottom and top `z0`, `z1` at its centre and sheared by `tilt` (dz per
    /// m along world x and y), so that a box standing on sloped ground
    /// follows it: a level 14 m kerb on a 2 % slope would sink into the
    /// ground at one end while its ground truth stays.
    Box {
        center: Vec2,
        half: Vec2,
        cos: f32,
        sin: f32,
        z0: f32,
        z1: f32,
        tilt: Vec2,
    },
}

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Primitive {
    pub shape: Shape,
    pub label: u16,
    pub material: Material,
}

/// A rectangular pit in flat ground (a missing slab, a step down when large).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Pit {
    pub center: Vec2,
    pub half: Vec2,
    pub cos: f32,
    pub sin: f32,
    pub depth: f32,
    /// Instance label of the surfaces inside the pit.
    pub label: u16,
}

impl Pit {
    fn local(&self, p: Vec2) -> Vec2 {
        let d = p - self.center;
        Vec2::new(self.cos * d.x + self.sin * d.y, -self.sin * d.x + self.cos * d.y)
    }

    pub fn contains(&self, p: Vec2) -> bool {
        let l = self.local(p);
        l.x.abs() <= self.half.x && l.y.abs() <= self.half.y
    }
}

/// Ground: z = slope · (x, y), with pits cut out of it (pits need flat ground).
#[derive(Clone, Debug, PartialEq)]
pub struct Ground {
    /// Gradient of the ground height (dz/dx, dz/dy).
    pub slope: Vec2,
    pub material: Material,
    pub pits: Vec<Pit>,
}

impl Default for Ground {
    fn default() -> Self {
        Self { slope: Vec2::ZERO, material: Material::Asphalt, pits: Vec::new() }
    }
}

/// A ray o + t·d; `d` need not be unit length (the renderer uses d with an
/// optical z component of 1 so that t is the depth Z).
#[derive(Clone, Copy, Debug)]
pub struct Ray {
    pub o: Vec3,
    pub d: Vec3,
}

impl Ray {
    pub fn at(&self, t: f32) -> Vec3 {
        self.o + self.d * t
    }
}

/// Nearest hit of the ground (label ground, or the pit's label) with t > `t_min`.
pub fn intersect_ground(g: &Ground, ray: &Ray, t_min: f32) -> Option<(f32, u16)> {
    // Plane z − s·xy = 0 ⇒ (o_z + t d_z) − s·(o_xy + t d_xy) = 0.
    let num = ray.o.z - g.slope.dot(ray.o.truncate());
    let den = ray.d.z - g.slope.dot(ray.d.truncate());
    if den >= 0.0 {
        return None; // parallel or looking up at the ground from above
    }
    let t = -num / den;
    if t <= t_min {
        return None;
    }
    let hit = ray.at(t).truncate();
    for pit in &g.pits {
        if pit.contains(hit) {
            // The ray enters the pit through its open top; it ends where it
            // leaves the pit's box through a wall or the floor.
            let o = pit.local(ray.o.truncate());
            let d = Vec2::new(pit.cos * ray.d.x + pit.sin * ray.d.y, -pit.sin * ray.d.x + pit.cos * ray.d.y);
            let mut t_exit = f32::INFINITY;
            for (oi, di, h) in [(o.x, d.x, pit.half.x), (o.y, d.y, pit.half.y)] {
                if di != 0.0 {
                    t_exit = t_exit.min(((if di > 0.0 { h } else { -h }) - oi) / di);
                }
            }
            // Floor at z = −depth (flat ground).
            t_exit = t_exit.min((-pit.depth - ray.o.z) / ray.d.z);
            return Some((t_exit.max(t), pit.label));
        }
    }
    Some((t, LABEL_GROUND))
}

/// Nearest intersection with t > `t_min`.
pub fn intersect(shape: &Shape, ray: &Ray, t_min: f32) -> Option<f32> {
    match *shape {
        Shape::Sphere { center, radius } => {
            let oc = ray.o - center;
            let a = ray.d.length_squared();
            let b = oc.dot(ray.d);
            let c = oc.length_squared() - radius * radius;
            let disc = b * b - a * c;
            if disc < 0.0 {
                return None;
            }
            let sq = disc.sqrt();
            let t0 = (-b - sq) / a;
            if t0 > t_min {
                return Some(t0);
            }
            let t1 = (-b + sq) / a;
            (t1 > t_min).then_some(t1)
        }
        Shape::Cylinder { center, radius, z0, z1 } => {
            let o = ray.o.truncate() - center;
            let d = ray.d.truncate();
            let mut best = f32::INFINITY;
            let a = d.length_squared();
            if a > 0.0 {
                let b = o.dot(d);
                let c = o.length_squared() - radius * radius;
                let disc = b * b - a * c;
                if disc >= 0.0 {
                    let sq = disc.sqrt();
                    for t in [(-b - sq) / a, (-b + sq) / a] {
                        let z = ray.o.z + ray.d.z * t;
                        if t > t_min && z >= z0 && z <= z1 {
                            best = best.min(t);
                            break;
                        }
                    }
                }
            }
            // Caps.
            if ray.d.z != 0.0 {
                for z in [z1, z0] {
                    let t = (z - ray.o.z) / ray.d.z;
                    if t > t_min && t < best && (o + d * t).length_squared() <= radius * radius {
                        best = t;
                    }
                }
            }
            best.is_finite().then_some(best)
        }
        Shape::Box { center, half, cos, sin, z0, z1, tilt } => {
            let p = ray.o.truncate() - center;
            // In the box's sheared frame (z less the tilt's rise) it is
            // axis-aligned. With no tilt the rise is ±0 and the hit is the
            // level box's, bit for bit.
            let o = Vec3::new(cos * p.x + sin * p.y, -sin * p.x + cos * p.y, ray.o.z - 0.5 * (z0 + z1) - tilt.dot(p));
            let d = Vec3::new(
                cos * ray.d.x + sin * ray.d.y,
                -sin * ray.d.x + cos * ray.d.y,
                ray.d.z - tilt.dot(ray.d.truncate()),
            );
            let h = Vec3::new(half.x, half.y, 0.5 * (z1 - z0));
            let inv = d.recip();
            let ta = (-h - o) * inv;
            let tb = (h - o) * inv;
            let t_near = ta.min(tb).max_element();
            let t_far = ta.max(tb).min_element();
            if t_near > t_far || t_far <= t_min {
                return None;
            }
            if t_near > t_min { Some(t_near) } else { Some(t_far) }
        }
    }
}

/// World-space axis-aligned bounds of a shape, for culling.
pub fn bounds(shape: &Shape) -> (Vec3, Vec3) {
    match *shape {
        Shape::Sphere { center, radius } => (center - Vec3::splat(radius), center + Vec3::splat(radius)),
        Shape::Cylinder { center, radius, z0, z1 } => {
            (center.extend(z0) - Vec3::new(radius, radius, 0.0), center.extend(z1) + Vec3::new(radius, radius, 0.0))
        }
        Shape::Box { center, half, cos, sin, z0, z1, tilt } => {
            let ex =
                Vec2::new((cos * half.x).abs() + (sin * half.y).abs(), (sin * half.x).abs() + (cos * half.y).abs());
            let rise = tilt.abs().dot(ex);
            ((center - ex).extend(z0 - rise), (center + ex).extend(z1 + rise))
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ray(o: [f32; 3], d: [f32; 3]) -> Ray {
        Ray { o: Vec3::from(o), d: Vec3::from(d) }
    }

    #[test]
    fn sphere_cylinder_box_against_analytic_hits() {
        let s = Shape::Sphere { center: Vec3::new(5.0, 0.0, 1.0), radius: 0.5 };
        assert!((intersect(&s, &ray([0.0, 0.0, 1.0], [1.0, 0.0, 0.0]), 0.0).unwrap() - 4.5).abs() < 1e-5);
        assert!(intersect(&s, &ray([0.0, 0.0, 1.0], [-1.0, 0.0, 0.0]), 0.0).is_none());
        // Grazing at a 0.3 m offset: x = 5 − √(0.25 − 0.09) = 4.6.
        assert!((intersect(&s, &ray([0.0, 0.3, 1.0], [1.0, 0.0, 0.0]), 0.0).unwrap() - 4.6).abs() < 1e-5);

        let c = Shape::Cylinder { center: Vec2::new(3.0, 0.0), radius: 0.2, z0: 0.0, z1: 1.5 };
        assert!((intersect(&c, &ray([0.0, 0.0, 1.0], [1.0, 0.0, 0.0]), 0.0).unwrap() - 2.8).abs() < 1e-5);
        assert!(intersect(&c, &ray([0.0, 0.0, 2.0], [1.0, 0.0, 0.0]), 0.0).is_none(), "passes over the top");
        // Looking straight down onto the cap.
        assert!((intersect(&c, &ray([3.0, 0.0, 3.0], [0.0, 0.0, -1.0]), 0.0).unwrap() - 1.5).abs() < 1e-5);
        // Direction not unit: t scales inversely.
        assert!((intersect(&c, &ray([0.0, 0.0, 1.0], [2.0, 0.0, 0.0]), 0.0).unwrap() - 1.4).abs() < 1e-5);

        // A 1 × 2 × 0.8 m box 4 m ahead, turned by (cos, sin) of its yaw, on ground rising by `tilt`.
        let box_at = |(cos, sin): (f32, f32), tilt: Vec2| Shape::Box {
            center: Vec2::new(4.0, 0.0),
            half: Vec2::new(0.5, 1.0),
            cos,
            sin,
            z0: 0.0,
            z1: 0.8,
            tilt,
        };
        let b = box_at((1.0, 0.0), Vec2::ZERO);
        assert!((intersect(&b, &ray([0.0, 0.0, 0.5], [1.0, 0.0, 0.0]), 0.0).unwrap() - 3.5).abs() < 1e-5);
        assert!(intersect(&b, &ray([0.0, 0.0, 0.9], [1.0, 0.0, 0.0]), 0.0).is_none());
        // Rotated by 90°: the long side now faces the ray, 1 m from the centre.
        let r = box_at((0.0, 1.0), Vec2::ZERO);
        assert!((intersect(&r, &ray([0.0, 0.0, 0.5], [1.0, 0.0, 0.0]), 0.0).unwrap() - 3.0).abs() < 1e-5);

        // On ground rising 10 % along x: at the near face (x = 3.5) the box
        // spans z −0.05 to 0.75, and its top is 0.8 + 0.1·(x − 4).
        let t = box_at((1.0, 0.0), Vec2::new(0.1, 0.0));
        let hit = |z: f32| intersect(&t, &ray([0.0, 0.0, z], [1.0, 0.0, 0.0]), 0.0);
        assert!((hit(0.77).unwrap() - 3.7).abs() < 1e-5, "over the near face, onto the rising top");
        assert!((hit(-0.03).unwrap() - 3.5).abs() < 1e-5, "below the level box's bottom");
        assert!(hit(0.86).is_none(), "over the far end's top (0.85)");
        let (lo, hi) = bounds(&t);
        assert!((lo.z + 0.05).abs() < 1e-6 && (hi.z - 0.85).abs() < 1e-6, "{lo} {hi}");
    }

    #[test]
    fn ground_and_pits() {
        let mut g = Ground::default();
        // From 1.3 m up, looking 45° down: ground at 1.3 m ahead.
        let r = ray([0.0, 0.0, 1.3], [1.0, 0.0, -1.0]);
        let (t, l) = intersect_ground(&g, &r, 0.0).unwrap();
        assert!((t - 1.3).abs() < 1e-5 && l == LABEL_GROUND);
        assert!(intersect_ground(&g, &ray([0.0, 0.0, 1.3], [1.0, 0.0, 0.1]), 0.0).is_none());
        // A 0.15 m step down starting at x = 1 m: the ray continues to the lower floor.
        g.pits.push(Pit {
            center: Vec2::new(11.0, 0.0),
            half: Vec2::new(10.0, 10.0),
            cos: 1.0,
            sin: 0.0,
            depth: 0.15,
            label: 7,
        });
        let (t, l) = intersect_ground(&g, &r, 0.0).unwrap();
        assert!((t - 1.45).abs() < 1e-5 && l == 7, "{t}");
        // A steep ray into a narrow slab hits the pit's far wall, not its floor.
        g.pits[0] =
            Pit { center: Vec2::new(1.35, 0.0), half: Vec2::new(0.1, 0.3), cos: 1.0, sin: 0.0, depth: 0.5, label: 7 };
        let (t, l) = intersect_ground(&g, &r, 0.0).unwrap();
        assert!((t - 1.45).abs() < 1e-5 && l == 7, "{t}");
        // Sloped ground rising 10 % along x.
        let g = Ground { slope: Vec2::new(0.1, 0.0), ..Ground::default() };
        let (t, _) = intersect_ground(&g, &r, 0.0).unwrap();
        assert!((t - 1.3 / 1.1).abs() < 1e-5);
    }
}
