//! Foliage with depth (`[[foliage]]`): a clump of small flat leaf cards scattered through
//! the outer shell of an ellipsoid — a tree's crown, a bush, a stretch of hedge.
//!
//! The paper's trees failure (§V-B: "the similarity in appearance of features throughout
//! a tree cause the feature tracker to frequently fail on these objects") needs leaves
//! at many distances from the camera. A texture on a box or a billboard is rigid: its
//! windows keep their look as the robot moves, and KLT tracks them well. Leaves at
//! different depths slide over one another with the viewpoint (parallax), so a window's
//! content changes, and the next leaf looks like the last one: the conditions under
//! which a tracker drifts onto the wrong leaf.
//!
//! The scatter is a pure function of the element's fields (its own small generator,
//! not a crate's, so that a dependency update never moves a leaf of a committed world).

use serde::Deserialize;

use crate::model::Material;

/// A clump of leaf cards in the shell of an ellipsoid. Visual only: it never collides
/// (a robot that drives into a bush is off its route anyway), and the feature census
/// counts it as vegetation whatever its texture.
#[derive(Clone, Debug, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Foliage {
    /// Centre of the ellipsoid, world `[x, y, z]`, metres (a crown's centre is above
    /// its trunk, not on the ground).
    #[serde(deserialize_with = "crate::exact::array")]
    pub center_m: [f64; 3],
    /// Semi-axes of the ellipsoid along its own x, y and z (world z), metres.
    #[serde(deserialize_with = "crate::exact::array")]
    pub radii_m: [f64; 3],
    /// Rotation of the ellipsoid's x axis from world +x about +z, degrees (a hedge
    /// along a curving path).
    #[serde(default)]
    pub yaw_deg: f64,
    /// Length of one leaf card, metres: a lozenge half as wide as it is long. A card
    /// may stand for one large leaf or a spray of small ones (its texture).
    pub leaf_m: f64,
    /// Number of leaf cards.
    pub leaves: u32,
    /// Leaves lie between this fraction of the radii and the surface (0 < depth ≤ 1):
    /// the thickness of the leafy shell; the inside of a crown is never seen.
    #[serde(default = "default_depth")]
    pub depth: f64,
    /// Each card's brightness is the tint times a factor drawn from 1 ± this (0..1):
    /// leaves catch the light differently.
    #[serde(default = "default_shade_spread")]
    pub shade_spread: f64,
    /// Seed of the scatter (positions, orientations, shades).
    #[serde(default)]
    pub seed: u64,
    pub material: Material,
}

fn default_depth() -> f64 {
    0.4
}

fn default_shade_spread() -> f64 {
    0.3
}

/// The most cards one clump may hold (a crown of a few metres needs a few thousand).
pub const MAX_LEAVES: u32 = 200_000;

/// One leaf card: a lozenge with corners `center ± along` and `center ± across`, seen
/// from the side its normal `along × across` points to.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Leaf {
    pub center_m: [f64; 3],
    /// Half the card's length, as a vector, metres.
    pub along_m: [f64; 3],
    /// Half the card's width, as a vector, metres.
    pub across_m: [f64; 3],
    /// Brightness factor of this card (multiplies the material's tint).
    pub shade: f32,
    /// How the card flutters in a wind (`[wind]`).
    pub flutter: Flutter,
}

/// A card's own flutter: in a wind of sway `A` and period `T` it is displaced by
/// `A · direction · sin(2π t / (T · period_factor) + phase)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Flutter {
    /// Unit vector.
    pub direction: [f64; 3],
    /// Radians, 0..2π.
    pub phase: f64,
    /// 0.75..1.25: leaves do not flutter in step.
    pub period_factor: f64,
}

impl Flutter {
    /// The card's flutter, from the clump's seed and the card's index alone (a
    /// generator of its own, so that the scatter of the cards is what it is without wind).
    fn of_card(seed: u64, index: u32) -> Flutter {
        let mut rng = SplitMix(seed ^ 0x2545_f491_4f6c_dd1d ^ (u64::from(index) << 20));
        // Mix the index in before drawing: neighbouring indices give unrelated flutters.
        rng.next_u64();
        Flutter {
            direction: rng.unit_vector(),
            phase: rng.next_f64() * std::f64::consts::TAU,
            period_factor: 0.75 + 0.5 * rng.next_f64(),
        }
    }
}

/// How far a card's normal may lean from the clump's outward normal: it is the outward
/// normal plus this times a random unit vector, normalised. Leaves face the light and
/// the outside, but not all the same way; below 1, none faces inwards.
pub const TILT: f64 = 0.9;

impl Foliage {
    /// The clump's cards, in bands of height and then around the centre, so that
    /// consecutive cards lie near one another (the renderer culls runs of them).
    pub fn leaves(&self) -> Vec<Leaf> {
        let mut rng = SplitMix(self.seed ^ 0x9e37_79b9_7f4a_7c15);
        let [rx, ry, rz] = self.radii_m;
        let inner = (1.0 - self.depth).clamp(0.0, 1.0);
        let (sin, cos) = self.yaw_deg.to_radians().sin_cos();
        let yaw = |v: [f64; 3]| [cos * v[0] - sin * v[1], sin * v[0] + cos * v[1], v[2]];
        let mut out: Vec<(i64, f64, Leaf)> = (0..self.leaves)
            .map(|index| {
                // Uniform in the shell's volume: r³ uniform between inner³ and 1.
                let d = rng.unit_vector();
                let r = (inner.powi(3) + rng.next_f64() * (1.0 - inner.powi(3))).cbrt();
                let local = [d[0] * r * rx, d[1] * r * ry, d[2] * r * rz];
                // The ellipsoid's outward normal there, tilted at random.
                let outward = unit([
                    local[0] / (rx * rx),
                    local[1] / (ry * ry),
                    local[2] / (rz * rz),
                ]);
                let tilt = rng.unit_vector();
                let normal = unit(add(outward, scale(tilt, TILT)));
                // A random direction in the card's plane.
                let helper = if normal[2].abs() < 0.9 {
                    [0.0, 0.0, 1.0]
                } else {
                    [1.0, 0.0, 0.0]
                };
                let t0 = unit(cross(helper, normal));
                let t1 = cross(normal, t0);
                let a = rng.next_f64() * std::f64::consts::TAU;
                let along_dir = add(scale(t0, a.cos()), scale(t1, a.sin()));
                let across_dir = cross(normal, along_dir);
                let shade = 1.0 + self.shade_spread * (2.0 * rng.next_f64() - 1.0);
                let leaf = Leaf {
                    center_m: add(self.center_m, yaw(local)),
                    along_m: yaw(scale(along_dir, self.leaf_m / 2.0)),
                    across_m: yaw(scale(across_dir, self.leaf_m / 4.0)),
                    shade: shade as f32,
                    flutter: Flutter::of_card(self.seed, index),
                };
                let band = (4.0 * local[2] / rz).floor() as i64;
                (band, local[1].atan2(local[0]), leaf)
            })
            .collect();
        out.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
        out.into_iter().map(|(_, _, leaf)| leaf).collect()
    }
}

/// SplitMix64 (Steele, Lea & Flood 2014): small, fast and fixed forever.
struct SplitMix(u64);

impl SplitMix {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform on the unit sphere (Marsaglia's method via z and an angle).
    fn unit_vector(&mut self) -> [f64; 3] {
        let z = 2.0 * self.next_f64() - 1.0;
        let a = self.next_f64() * std::f64::consts::TAU;
        let s = (1.0 - z * z).max(0.0).sqrt();
        [s * a.cos(), s * a.sin(), z]
    }
}

fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

fn scale(a: [f64; 3], k: f64) -> [f64; 3] {
    a.map(|c| c * k)
}

fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

fn unit(a: [f64; 3]) -> [f64; 3] {
    let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
    if n > 0.0 {
        scale(a, 1.0 / n)
    } else {
        [0.0, 0.0, 1.0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn clump(seed: u64) -> Foliage {
        Foliage {
            center_m: [10.0, -2.0, 4.0],
            radii_m: [2.0, 1.5, 3.0],
            yaw_deg: 30.0,
            leaf_m: 0.3,
            leaves: 2000,
            depth: 0.4,
            shade_spread: 0.3,
            seed,
            material: Material::default(),
        }
    }

    fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
        a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
    }

    #[test]
    fn leaves_fill_the_shell_face_outwards_and_have_the_asked_size() {
        let f = clump(3);
        let leaves = f.leaves();
        assert_eq!(leaves.len(), 2000);
        let mut outward = 0;
        for l in &leaves {
            // Into the ellipsoid's frame (yawed 30°), in units of its radii.
            let (sin, cos) = f.yaw_deg.to_radians().sin_cos();
            let [dx, dy, dz] = [0, 1, 2].map(|k| l.center_m[k] - f.center_m[k]);
            let unyaw = |v: [f64; 3]| [cos * v[0] + sin * v[1], -sin * v[0] + cos * v[1], v[2]];
            let frame = [cos * dx + sin * dy, -sin * dx + cos * dy, dz];
            let local = [0, 1, 2].map(|k| frame[k] / f.radii_m[k]);
            let r = dot(local, local).sqrt();
            assert!((0.6 - 1e-9..=1.0 + 1e-9).contains(&r), "radius {r}");
            assert!((2.0 * dot(l.along_m, l.along_m).sqrt() - 0.3).abs() < 1e-9);
            assert!((4.0 * dot(l.across_m, l.across_m).sqrt() - 0.3).abs() < 1e-9);
            assert!(dot(l.along_m, l.across_m).abs() < 1e-9);
            let spread = f.shade_spread as f32;
            assert!((1.0 - spread..=1.0 + spread).contains(&l.shade));
            let gradient = [0, 1, 2].map(|k| local[k] / f.radii_m[k]);
            if dot(unyaw(cross(l.along_m, l.across_m)), gradient) > 0.0 {
                outward += 1;
            }
        }
        // The tilt is below 1, so every card faces out of the ellipsoid.
        assert_eq!(outward, leaves.len());
    }

    #[test]
    fn each_card_flutters_its_own_way() {
        let leaves = clump(3).leaves();
        let (mut phases, mut factors) = (Vec::new(), Vec::new());
        let mut mean_direction = [0.0; 3];
        for l in &leaves {
            let fl = l.flutter;
            assert!((dot(fl.direction, fl.direction).sqrt() - 1.0).abs() < 1e-9);
            assert!((0.0..std::f64::consts::TAU).contains(&fl.phase));
            assert!((0.75..=1.25).contains(&fl.period_factor));
            phases.push(fl.phase);
            factors.push(fl.period_factor);
            mean_direction = add(mean_direction, scale(fl.direction, 1.0 / 2000.0));
        }
        // Spread over their ranges, not in step: uniform phases have a standard
        // deviation of 2π/√12 ≈ 1.81, uniform factors 0.5/√12 ≈ 0.144.
        let sd = |v: &[f64]| {
            let m = v.iter().sum::<f64>() / v.len() as f64;
            (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt()
        };
        assert!((sd(&phases) - 1.81).abs() < 0.1, "phase sd {}", sd(&phases));
        assert!(
            (sd(&factors) - 0.144).abs() < 0.01,
            "factor sd {}",
            sd(&factors)
        );
        // Directions all round: their mean is near zero (1/√2000 ≈ 0.02 per axis).
        assert!(dot(mean_direction, mean_direction).sqrt() < 0.08);
    }

    #[test]
    fn the_scatter_depends_on_the_seed_alone() {
        assert_eq!(clump(5).leaves(), clump(5).leaves());
        assert_ne!(clump(5).leaves(), clump(6).leaves());
    }
}
