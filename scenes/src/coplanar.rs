//! Upright rectangles that lie in one plane: a billboard in a box's face or in another
//! billboard. The depth test cannot order two surfaces at the same depth, so which one
//! shows changes from pixel to pixel, from pose to pose and between GL and Vulkan
//! (z-fighting): stripes that the tracker takes for texture and that no real wall has.
//! A world hangs a poster a centimetre off its wall.

use crate::{Billboard, BoxObject};

/// Two rectangles closer than this to one plane count as lying in it. A centimetre
/// apart (the worlds' posters) is far above the depth buffer's resolution at indoor and
/// street distances; a millimetre is not.
pub const MIN_GAP_M: f64 = 0.002;

/// An upright rectangle: the centre of its bottom edge, the unit direction along its
/// width, its half width, and its bottom and top heights.
#[derive(Clone, Copy, Debug)]
pub struct Upright {
    base: [f64; 2],
    along: [f64; 2],
    half_width: f64,
    z: [f64; 2],
}

impl Upright {
    /// A billboard (its local x is along its width).
    pub fn billboard(b: &Billboard) -> Upright {
        let [x, y, z] = b.pose.position_m;
        let yaw = b.pose.yaw_deg.to_radians();
        Upright {
            base: [x, y],
            along: [yaw.cos(), yaw.sin()],
            half_width: b.size_m[0] / 2.0,
            z: [z, z + b.size_m[1]],
        }
    }

    /// The four side faces of a box.
    pub fn box_sides(b: &BoxObject) -> [Upright; 4] {
        let [x, y, z] = b.pose.position_m;
        let [sx, sy, h] = b.size_m;
        let yaw = b.pose.yaw_deg.to_radians();
        let (ax, ay) = ([yaw.cos(), yaw.sin()], [-yaw.sin(), yaw.cos()]);
        let side = |normal: [f64; 2], offset: f64, along: [f64; 2], half_width: f64| Upright {
            base: [x + normal[0] * offset, y + normal[1] * offset],
            along,
            half_width,
            z: [z, z + h],
        };
        [
            side(ax, sx / 2.0, ay, sy / 2.0),
            side(ax, -sx / 2.0, ay, sy / 2.0),
            side(ay, sy / 2.0, ax, sx / 2.0),
            side(ay, -sy / 2.0, ax, sx / 2.0),
        ]
    }

    /// Whether the two lie in one plane (parallel, closer than [`MIN_GAP_M`]) and
    /// overlap there by more than that.
    pub fn coincides(&self, other: &Upright) -> bool {
        let cross = self.along[0] * other.along[1] - self.along[1] * other.along[0];
        if cross.abs() > 1e-6 {
            return false;
        }
        let d = [other.base[0] - self.base[0], other.base[1] - self.base[1]];
        let off_plane = -d[0] * self.along[1] + d[1] * self.along[0];
        if off_plane.abs() >= MIN_GAP_M {
            return false;
        }
        let apart = (d[0] * self.along[0] + d[1] * self.along[1]).abs();
        let overlap_width = self.half_width + other.half_width - apart;
        let overlap_height = self.z[1].min(other.z[1]) - self.z[0].max(other.z[0]);
        overlap_width > MIN_GAP_M && overlap_height > MIN_GAP_M
    }
}

/// What a billboard lies in the plane of.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum InPlaneOf {
    /// A side face of `boxes[j]`.
    BoxFace(usize),
    /// An earlier billboard, `billboards[j]`.
    Billboard(usize),
}

impl std::fmt::Display for InPlaneOf {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            InPlaneOf::BoxFace(j) => write!(f, "a face of box[{j}]"),
            InPlaneOf::Billboard(j) => write!(f, "billboard[{j}]"),
        }
    }
}

/// The first thing billboard `i` of `billboards` lies in: a box's side face or an
/// earlier billboard, if any.
pub fn billboard_in_a_plane(
    i: usize,
    billboards: &[Billboard],
    boxes: &[BoxObject],
) -> Option<InPlaneOf> {
    let me = Upright::billboard(&billboards[i]);
    if let Some(j) = boxes
        .iter()
        .position(|b| Upright::box_sides(b).iter().any(|s| s.coincides(&me)))
    {
        return Some(InPlaneOf::BoxFace(j));
    }
    billboards[..i]
        .iter()
        .position(|b| Upright::billboard(b).coincides(&me))
        .map(InPlaneOf::Billboard)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{Material, Pose};

    fn material() -> Material {
        toml::from_str(r#"texture = "plain""#).unwrap()
    }

    fn billboard(x: f64, y: f64, yaw_deg: f64, width: f64) -> Billboard {
        Billboard {
            pose: Pose {
                position_m: [x, y, 0.5],
                yaw_deg,
            },
            size_m: [width, 1.0],
            material: material(),
        }
    }

    fn wall(yaw_deg: f64) -> BoxObject {
        BoxObject {
            pose: Pose {
                position_m: [0.0, 0.0, 0.0],
                yaw_deg,
            },
            size_m: [4.0, 0.2, 3.0],
            material: material(),
            collide: true,
        }
    }

    #[test]
    fn a_billboard_in_a_wall_face_is_found_and_one_a_centimetre_off_is_not() {
        let boxes = [wall(0.0)];
        for (y, found) in [(0.1, true), (-0.1, true), (0.11, false), (0.0, false)] {
            let b = [billboard(1.0, y, 0.0, 1.0)];
            assert_eq!(
                billboard_in_a_plane(0, &b, &boxes).is_some(),
                found,
                "y = {y}"
            );
        }
        // The same in a wall turned 30°: its face 0.1 m from the centre line.
        let yaw = 30f64.to_radians();
        let boxes = [wall(30.0)];
        let (nx, ny) = (-yaw.sin() * 0.1, yaw.cos() * 0.1);
        let b = [billboard(nx, ny, 30.0, 1.0)];
        assert_eq!(
            billboard_in_a_plane(0, &b, &boxes),
            Some(InPlaneOf::BoxFace(0))
        );
        // In the face's plane but beyond the wall's end: nothing to fight with.
        let b = [billboard(3.0, 0.1, 0.0, 1.0)];
        assert_eq!(billboard_in_a_plane(0, &b, &[wall(0.0)]), None);
    }

    #[test]
    fn two_billboards_overlapping_in_one_plane_are_found_and_side_by_side_are_not() {
        let overlapping = [
            billboard(0.0, 2.0, 90.0, 1.0),
            billboard(0.0, 2.5, 90.0, 1.0),
        ];
        assert_eq!(
            billboard_in_a_plane(1, &overlapping, &[]),
            Some(InPlaneOf::Billboard(0))
        );
        let side_by_side = [
            billboard(0.0, 2.0, 90.0, 1.0),
            billboard(0.0, 3.0, 90.0, 1.0),
        ];
        assert_eq!(billboard_in_a_plane(1, &side_by_side, &[]), None);
        let crossing = [
            billboard(0.0, 2.0, 90.0, 1.0),
            billboard(0.0, 2.0, 0.0, 1.0),
        ];
        assert_eq!(billboard_in_a_plane(1, &crossing, &[]), None);
    }
}
