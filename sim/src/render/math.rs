//! The small linear algebra the renderer, its mesh builder and the census share:
//! row-major 4×4 matrices, 3-vectors, and poses as matrices and quaternions.
//!
//! Each function fixes its floating-point operation order: rendered frames are compared
//! bit for bit (ARCHITECTURE.md, "Determinism"), so a helper must not be "simplified"
//! into one that rounds differently.

use crate::camera::Pose3;

/// A 4×4 matrix, row-major, f64.
pub type Mat4 = [[f64; 4]; 4];

pub fn mat_mul(a: &Mat4, b: &Mat4) -> Mat4 {
    let mut r = [[0.0; 4]; 4];
    for (i, row) in r.iter_mut().enumerate() {
        for (j, v) in row.iter_mut().enumerate() {
            *v = (0..4).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    r
}

/// The matrix that maps points as `p` does.
pub fn pose_to_mat(p: &Pose3) -> Mat4 {
    let r = &p.rotation;
    let t = &p.translation_m;
    [
        [r[0][0], r[0][1], r[0][2], t[0]],
        [r[1][0], r[1][1], r[1][2], t[1]],
        [r[2][0], r[2][1], r[2][2], t[2]],
        [0.0, 0.0, 0.0, 1.0],
    ]
}

/// Column-major f32, as WGSL's `mat4x4` reads it.
pub fn to_gpu(m: &Mat4) -> [[f32; 4]; 4] {
    let mut c = [[0.0f32; 4]; 4];
    for (i, row) in m.iter().enumerate() {
        for (j, v) in row.iter().enumerate() {
            c[j][i] = *v as f32;
        }
    }
    c
}

pub fn add<const N: usize>(a: [f64; N], b: [f64; N]) -> [f64; N] {
    std::array::from_fn(|k| a[k] + b[k])
}

pub fn sub<const N: usize>(a: [f64; N], b: [f64; N]) -> [f64; N] {
    std::array::from_fn(|k| a[k] - b[k])
}

pub fn scale(a: [f64; 3], k: f64) -> [f64; 3] {
    [a[0] * k, a[1] * k, a[2] * k]
}

pub fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

pub fn cross(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

pub fn norm(a: [f64; 3]) -> f64 {
    dot(a, a).sqrt()
}

/// `a` at unit length, each component divided by the length (the sun's frame).
pub fn normalize(a: [f64; 3]) -> [f64; 3] {
    let n = norm(a).max(1e-30);
    [a[0] / n, a[1] / n, a[2] / n]
}

/// `a` at unit length, each component multiplied by the reciprocal of the length: the
/// meshes' vertex normals. It can round differently from [`normalize`] in the last bit,
/// and the vertex data (so every frame) depends on it, so the two stay apart.
pub fn unit_normal(a: [f64; 3]) -> [f64; 3] {
    let n = norm(a).max(1e-30);
    scale(a, 1.0 / n)
}

/// Rotation matrix → unit quaternion `[w, x, y, z]`.
pub fn quat_from(r: &[[f64; 3]; 3]) -> [f64; 4] {
    let tr = r[0][0] + r[1][1] + r[2][2];
    let q = if tr > 0.0 {
        let s = (tr + 1.0).sqrt() * 2.0;
        [
            0.25 * s,
            (r[2][1] - r[1][2]) / s,
            (r[0][2] - r[2][0]) / s,
            (r[1][0] - r[0][1]) / s,
        ]
    } else if r[0][0] > r[1][1] && r[0][0] > r[2][2] {
        let s = (1.0 + r[0][0] - r[1][1] - r[2][2]).sqrt() * 2.0;
        [
            (r[2][1] - r[1][2]) / s,
            0.25 * s,
            (r[0][1] + r[1][0]) / s,
            (r[0][2] + r[2][0]) / s,
        ]
    } else if r[1][1] > r[2][2] {
        let s = (1.0 + r[1][1] - r[0][0] - r[2][2]).sqrt() * 2.0;
        [
            (r[0][2] - r[2][0]) / s,
            (r[0][1] + r[1][0]) / s,
            0.25 * s,
            (r[1][2] + r[2][1]) / s,
        ]
    } else {
        let s = (1.0 + r[2][2] - r[0][0] - r[1][1]).sqrt() * 2.0;
        [
            (r[1][0] - r[0][1]) / s,
            (r[0][2] + r[2][0]) / s,
            (r[1][2] + r[2][1]) / s,
            0.25 * s,
        ]
    };
    let n = q.iter().map(|v| v * v).sum::<f64>().sqrt();
    q.map(|v| v / n)
}

/// Pose between `a` (f = 0) and `b` (f = 1): linear position, normalised-lerp rotation.
pub fn interpolate(a: &Pose3, b: &Pose3, f: f64) -> Pose3 {
    let (qa, mut qb) = (quat_from(&a.rotation), quat_from(&b.rotation));
    if qa.iter().zip(&qb).map(|(x, y)| x * y).sum::<f64>() < 0.0 {
        qb = qb.map(|v| -v);
    }
    let q: Vec<f64> = qa.iter().zip(&qb).map(|(x, y)| x + (y - x) * f).collect();
    let t = a.translation_m;
    let u = b.translation_m;
    Pose3::from_quaternion(
        [q[0], q[1], q[2], q[3]],
        [
            t[0] + (u[0] - t[0]) * f,
            t[1] + (u[1] - t[1]) * f,
            t[2] + (u[2] - t[2]) * f,
        ],
    )
}
