//! Surfaces that lie in one plane: a billboard in a box's face or in another billboard,
//! a box's face flush with another box's facing the same way (books flush with their
//! shelf, walls overlapping at a corner, paving slabs overlapping at one height), and a
//! box's top or a ground plane at the height of a ground plane it overlaps (a slab or a
//! rug laid flush with the floor, two ground patches at one height). The
//! depth test cannot order two surfaces at the same depth, so which one
//! shows changes from pixel to pixel, from pose to pose and between GL and Vulkan
//! (z-fighting): stripes that the tracker takes for texture and that no real wall has.
//! A world hangs a poster a centimetre off its wall and lets walls meet end to side.

use crate::{Billboard, BoxObject, Heightfield, Plane};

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
        box_faces(b).map(|(face, _)| face)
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

/// A box's local x and y axes on the ground (unit vectors).
fn box_axes(b: &BoxObject) -> [[f64; 2]; 2] {
    let yaw = b.pose.yaw_deg.to_radians();
    [[yaw.cos(), yaw.sin()], [-yaw.sin(), yaw.cos()]]
}

/// The four side faces of a box, each with the unit normal it faces outwards.
fn box_faces(b: &BoxObject) -> [(Upright, [f64; 2]); 4] {
    let [x, y, z] = b.pose.position_m;
    let [sx, sy, h] = b.size_m;
    let [ax, ay] = box_axes(b);
    let side = |normal: [f64; 2], offset: f64, along: [f64; 2], half_width: f64| {
        let face = Upright {
            base: [x + normal[0] * offset, y + normal[1] * offset],
            along,
            half_width,
            z: [z, z + h],
        };
        let sign = offset.signum();
        (face, [normal[0] * sign, normal[1] * sign])
    };
    [
        side(ax, sx / 2.0, ay, sy / 2.0),
        side(ax, -sx / 2.0, ay, sy / 2.0),
        side(ay, sy / 2.0, ax, sx / 2.0),
        side(ay, -sy / 2.0, ax, sx / 2.0),
    ]
}

/// The corners of a rectangle on the ground: centre `[x, y]`, half sides `[hx, hy]`
/// along the unit `axes`.
fn rectangle([x, y]: [f64; 2], [hx, hy]: [f64; 2], [ax, ay]: [[f64; 2]; 2]) -> [[f64; 2]; 4] {
    [[hx, hy], [-hx, hy], [-hx, -hy], [hx, -hy]]
        .map(|[u, v]| [x + ax[0] * u + ay[0] * v, y + ax[1] * u + ay[1] * v])
}

/// The corners of a box's footprint on the ground.
fn footprint(b: &BoxObject) -> [[f64; 2]; 4] {
    let [x, y, _] = b.pose.position_m;
    rectangle([x, y], [b.size_m[0] / 2.0, b.size_m[1] / 2.0], box_axes(b))
}

/// A ground plane's sides' directions: world x and y.
const WORLD_AXES: [[f64; 2]; 2] = [[1.0, 0.0], [0.0, 1.0]];

/// The corners of a ground plane's rectangle (its sides run along world x and y).
fn plane_corners(p: &Plane) -> [[f64; 2]; 4] {
    rectangle(
        p.center_m,
        [p.size_m[0] / 2.0, p.size_m[1] / 2.0],
        WORLD_AXES,
    )
}

/// Whether two convex quadrilaterals on the ground, with their sides along `axes_a` and
/// `axes_b`, overlap by more than [`MIN_GAP_M`] (they do unless one of their sides'
/// normals separates them).
fn footprints_overlap(
    a: &[[f64; 2]; 4],
    axes_a: [[f64; 2]; 2],
    b: &[[f64; 2]; 4],
    axes_b: [[f64; 2]; 2],
) -> bool {
    [axes_a, axes_b].iter().flatten().all(|axis| {
        let span = |p: &[[f64; 2]; 4]| {
            let d = p.map(|q| q[0] * axis[0] + q[1] * axis[1]);
            (
                d.iter().copied().fold(f64::INFINITY, f64::min),
                d.iter().copied().fold(f64::NEG_INFINITY, f64::max),
            )
        };
        let ((a0, a1), (b0, b1)) = (span(a), span(b));
        a1.min(b1) - a0.max(b0) > MIN_GAP_M
    })
}

/// The height of a box's top.
fn top(b: &BoxObject) -> f64 {
    b.pose.position_m[2] + b.size_m[2]
}

/// Whether two boxes' tops lie at one height and overlap there by more than
/// [`MIN_GAP_M`].
fn tops_coincide(a: &BoxObject, b: &BoxObject) -> bool {
    (top(a) - top(b)).abs() < MIN_GAP_M
        && footprints_overlap(&footprint(a), box_axes(a), &footprint(b), box_axes(b))
}

/// The first earlier box of `boxes` that box `i` shares a surface with: a side face in
/// the plane of one of the other's facing the same way, or a top at the other's height,
/// overlapping it. (Faces back to back, as where two boxes abut, face away from each
/// other and never show together.)
pub fn box_in_a_plane(i: usize, boxes: &[BoxObject]) -> Option<usize> {
    let me = &boxes[i];
    let mine = box_faces(me);
    // Boxes whose footprints' circumcircles are apart share nothing: a cheap first test
    // keeps a world of many boxes quick to check.
    let reach = |b: &BoxObject| 0.5 * b.size_m[0].hypot(b.size_m[1]);
    boxes[..i].iter().position(|other| {
        let [dx, dy] = [0, 1].map(|k| other.pose.position_m[k] - me.pose.position_m[k]);
        if dx.hypot(dy) > reach(me) + reach(other) + MIN_GAP_M {
            return false;
        }
        let theirs = box_faces(other);
        let sides = mine.iter().any(|(f, n)| {
            theirs
                .iter()
                .any(|(g, m)| n[0] * m[0] + n[1] * m[1] > 0.5 && f.coincides(g))
        });
        sides || tops_coincide(me, other)
    })
}

/// The first ground plane of `planes` that a box's top lies in (at its height, within
/// [`MIN_GAP_M`], overlapping it). Both face up, so both show from above. (A box's
/// bottom on a plane faces down and is never seen from above.)
pub fn box_top_on_a_plane(b: &BoxObject, planes: &[Plane]) -> Option<usize> {
    planes.iter().position(|p| {
        (top(b) - p.z_m).abs() < MIN_GAP_M
            && footprints_overlap(&footprint(b), box_axes(b), &plane_corners(p), WORLD_AXES)
    })
}

/// The first earlier ground plane of `planes` that plane `i` overlaps at its height.
pub fn plane_in_a_plane(i: usize, planes: &[Plane]) -> Option<usize> {
    let me = &planes[i];
    planes[..i].iter().position(|other| {
        (other.z_m - me.z_m).abs() < MIN_GAP_M
            && footprints_overlap(
                &plane_corners(me),
                WORLD_AXES,
                &plane_corners(other),
                WORLD_AXES,
            )
    })
}

/// The first cell of a heightfield (row, column: its low-y, low-x corner sample) that
/// lies flat at the height of a ground plane it overlaps (all four corners within
/// [`MIN_GAP_M`] of it), and that plane: terrain laid over a ground plane at one level.
pub fn heightfield_cell_on_a_plane(
    hf: &Heightfield,
    planes: &[Plane],
) -> Option<(usize, usize, usize)> {
    // Rectangular (the loader checks that first).
    let h = &hf.heights_m;
    let cols = h.first().map_or(0, Vec::len);
    for (j, p) in planes.iter().enumerate() {
        let plane = plane_corners(p);
        for r in 0..h.len().saturating_sub(1) {
            for c in 0..cols.saturating_sub(1) {
                let corners = [h[r][c], h[r][c + 1], h[r + 1][c], h[r + 1][c + 1]];
                if corners.iter().any(|z| (z - p.z_m).abs() >= MIN_GAP_M) {
                    continue;
                }
                let [x0, y0] = [0, 1].map(|k| hf.origin_m[k]);
                let (x, y) = (x0 + c as f64 * hf.cell_m, y0 + r as f64 * hf.cell_m);
                let d = hf.cell_m;
                let cell = [[x, y], [x + d, y], [x + d, y + d], [x, y + d]];
                if footprints_overlap(&cell, WORLD_AXES, &plane, WORLD_AXES) {
                    return Some((r, c, j));
                }
            }
        }
    }
    None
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

    fn block(x: f64, y: f64, yaw_deg: f64, size_m: [f64; 3]) -> BoxObject {
        BoxObject {
            pose: Pose {
                position_m: [x, y, 0.0],
                yaw_deg,
            },
            size_m,
            material: material(),
            collide: true,
        }
    }

    #[test]
    fn boxes_side_by_side_or_back_to_back_share_no_surface() {
        // Two walls end to end: their long faces in one plane but not overlapping, their
        // ends back to back; their tops meet along a line.
        let walls = [
            block(0.5, 0.0, 0.0, [1.0, 0.2, 3.0]),
            block(1.5, 0.0, 0.0, [1.0, 0.2, 3.0]),
        ];
        assert_eq!(box_in_a_plane(1, &walls), None);
        // A corner where one wall's end abuts the other's side.
        let corner = [
            block(0.0, 0.0, 0.0, [4.0, 0.2, 3.0]),
            block(1.9, 1.1, 0.0, [0.2, 2.0, 3.0]),
        ];
        assert_eq!(box_in_a_plane(1, &corner), None);
    }

    #[test]
    fn a_face_flush_with_another_facing_the_same_way_is_found() {
        // Books in a shelf, their fronts flush with its front (-x); a centimetre proud,
        // the books' front is in front everywhere.
        let shelf = block(11.6, -3.5, 0.0, [0.4, 1.0, 2.0]);
        let books = |x: f64| BoxObject {
            pose: Pose {
                position_m: [x, -3.5, 0.3],
                yaw_deg: 0.0,
            },
            ..block(0.0, 0.0, 0.0, [0.3, 0.9, 0.3])
        };
        assert_eq!(box_in_a_plane(1, &[shelf.clone(), books(11.55)]), Some(0));
        assert_eq!(box_in_a_plane(1, &[shelf, books(11.54)]), None);
        // Two walls overlapping at an L-joint: their ends flush with each other's sides
        // and their tops at one height over the shared square.
        let joint = [
            block(0.0, 0.0, 0.0, [4.0, 0.2, 3.0]),
            block(1.9, 1.0, 0.0, [0.2, 2.2, 3.0]),
        ];
        assert_eq!(box_in_a_plane(1, &joint), Some(0));
    }

    #[test]
    fn tops_at_one_height_count_only_where_the_footprints_overlap() {
        let slab = |x: f64, y: f64, yaw: f64, h: f64| block(x, y, yaw, [1.5, 2.0, h]);
        let overlapping = [slab(0.0, 0.0, 10.0, 0.01), slab(1.2, 0.3, 14.0, 0.01)];
        assert_eq!(box_in_a_plane(1, &overlapping), Some(0));
        let stepped = [slab(0.0, 0.0, 10.0, 0.01), slab(1.2, 0.3, 14.0, 0.013)];
        assert_eq!(box_in_a_plane(1, &stepped), None);
        // Turned 45°, corner to corner: their bounding squares overlap, the slabs do not.
        // The turned one's edge runs x + y = √2; the other's corner is (1, 1).
        let d = 2.0;
        let diagonal = [
            block(0.0, 0.0, 45.0, [2.0, 2.0, 0.01]),
            block(d, d, 0.0, [2.0, 2.0, 0.01]),
        ];
        assert_eq!(box_in_a_plane(1, &diagonal), None);
    }

    fn ground(center_m: [f64; 2], size_m: [f64; 2], z_m: f64) -> Plane {
        Plane {
            center_m,
            size_m,
            z_m,
            material: material(),
        }
    }

    #[test]
    fn a_box_top_flush_with_a_ground_plane_it_overlaps_is_found() {
        let floor = [ground([0.0, 0.0], [10.0, 10.0], 0.0)];
        // A rug 1 mm thick sunk 1 mm into the floor: its top at the floor's height.
        let sunk = BoxObject {
            pose: Pose {
                position_m: [2.0, 1.0, -0.001],
                yaw_deg: 30.0,
            },
            ..block(0.0, 0.0, 0.0, [2.0, 1.0, 0.001])
        };
        assert_eq!(box_top_on_a_plane(&sunk, &floor), Some(0));
        // Laid on the floor, a centimetre proud: its top is in front everywhere.
        let laid = block(2.0, 1.0, 30.0, [2.0, 1.0, 0.01]);
        assert_eq!(box_top_on_a_plane(&laid, &floor), None);
        // Flush, but beyond the floor's edge (turned 45°, its corner 1 cm past the
        // edge at x = 5): nothing to fight with.
        let beyond = BoxObject {
            pose: Pose {
                position_m: [5.0 + 0.5 * 2f64.sqrt() + 0.01, 0.0, -0.5],
                yaw_deg: 45.0,
            },
            ..block(0.0, 0.0, 0.0, [1.0, 1.0, 0.5])
        };
        assert_eq!(box_top_on_a_plane(&beyond, &floor), None);
        let reaching_in = BoxObject {
            pose: Pose {
                position_m: [5.5, 0.0, -0.5],
                yaw_deg: 45.0,
            },
            ..beyond
        };
        assert_eq!(box_top_on_a_plane(&reaching_in, &floor), Some(0));
    }

    #[test]
    fn ground_planes_overlapping_at_one_height_are_found() {
        let lot = ground([0.0, 0.0], [20.0, 10.0], 0.0);
        let verge = |center_x: f64, z_m: f64| ground([center_x, 0.0], [6.0, 10.0], z_m);
        assert_eq!(
            plane_in_a_plane(1, &[lot.clone(), verge(12.0, 0.0)]),
            Some(0)
        );
        // A kerb's step up, or edge to edge: no overlap at one height.
        assert_eq!(plane_in_a_plane(1, &[lot.clone(), verge(12.0, 0.01)]), None);
        assert_eq!(plane_in_a_plane(1, &[lot, verge(13.0, 0.0)]), None);
    }

    #[test]
    fn a_heightfield_cell_flat_at_a_ground_plane_it_overlaps_is_found() {
        let floor = [ground([0.0, 0.0], [10.0, 10.0], 0.0)];
        // 3 × 3 samples 1 m apart from (2, 2): the cell at row 1, column 0 is flat at the
        // floor's height (within 1 mm), the others rise.
        let terrain = |heights_m: Vec<Vec<f64>>| Heightfield {
            origin_m: [2.0, 2.0],
            cell_m: 1.0,
            heights_m,
            material: material(),
        };
        let flat = terrain(vec![
            vec![0.3, 0.2, 0.1],
            vec![0.001, 0.0, 0.1],
            vec![0.0, -0.001, 0.2],
        ]);
        assert_eq!(heightfield_cell_on_a_plane(&flat, &floor), Some((1, 0, 0)));
        // The same cell a centimetre up, or the terrain beyond the floor: no fight.
        let raised = terrain(vec![
            vec![0.3, 0.2, 0.1],
            vec![0.01, 0.01, 0.1],
            vec![0.01, 0.01, 0.2],
        ]);
        assert_eq!(heightfield_cell_on_a_plane(&raised, &floor), None);
        let beyond = Heightfield {
            origin_m: [5.0, 2.0],
            ..flat
        };
        assert_eq!(heightfield_cell_on_a_plane(&beyond, &floor), None);
    }
}
