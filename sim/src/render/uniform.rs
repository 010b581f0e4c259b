//! The frame's uniform block and the marker squares' edge constants the shader reads.

use bytemuck::{Pod, Zeroable};

/// The uniform block, following WGSL uniform layout rules (672 bytes).
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub(super) struct FrameUniform {
    pub(super) view_proj: [f32; 16],
    pub(super) light_dir: [f32; 4],
    pub(super) edges_a: [[f32; 4]; 16],
    pub(super) edges_b: [[f32; 4]; 16],
    pub(super) boxes: [[f32; 4]; 4],
    pub(super) params: [f32; 4],
}

/// The shader's edge constants and bounding boxes of the four squares (see `scene.wgsl`).
pub(super) fn marker_edges(corners: &[[f64; 2]; 16], uniform: &mut FrameUniform) {
    for s in 0..4 {
        let c: [nalgebra::Vector2<f64>; 4] = std::array::from_fn(|k| {
            nalgebra::Vector2::new(corners[4 * s + k][0], corners[4 * s + k][1])
        });
        let cross = |a: nalgebra::Vector2<f64>, b: nalgebra::Vector2<f64>| a.x * b.y - a.y * b.x;
        let orientation =
            (cross(c[1] - c[0], c[2] - c[0]) + cross(c[2] - c[0], c[3] - c[0])).signum();
        for k in 0..4 {
            let (a, b) = (c[k], c[(k + 1) % 4]);
            let e = b - a;
            let n = nalgebra::Vector2::new(-e.y, e.x).normalize() * orientation;
            let (p, q) = (n.x.abs().max(n.y.abs()), n.x.abs().min(n.y.abs()));
            let inv_2pq = if q > 1e-12 { 1.0 / (2.0 * p * q) } else { 0.0 };
            uniform.edges_a[4 * s + k] = [
                n.x as f32,
                n.y as f32,
                n.dot(&a) as f32,
                (0.5 * (p + q)) as f32,
            ];
            uniform.edges_b[4 * s + k] = [
                (0.5 * (p - q)) as f32,
                (1.0 / p) as f32,
                inv_2pq as f32,
                0.0,
            ];
        }
        let (lo, hi) = c
            .iter()
            .fold((c[0], c[0]), |(lo, hi), p| (lo.inf(p), hi.sup(p)));
        uniform.boxes[s] = [
            (lo.x - 1.0) as f32,
            (lo.y - 1.0) as f32,
            (hi.x + 1.0) as f32,
            (hi.y + 1.0) as f32,
        ];
    }
}
