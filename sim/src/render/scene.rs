//! What the camera sees, from the physics: every collider of every body drawn as its own
//! shape (parry's triangle meshes), so the picture and the collisions are one geometry.

use hvs_control::camera::Intrinsics;
use hvs_control::vision::MarkerModel;
use nalgebra::{Isometry3, Point3};
use rapier3d::prelude::*;

use super::gpu::Vertex;
use crate::world::SimWorld;

/// One collider as flat-shaded triangles in its own frame.
#[derive(Debug, Clone)]
struct Part {
    collider: ColliderHandle,
    /// (position, normal) per vertex, three per triangle, collider frame.
    local: Vec<([f32; 3], [f32; 3])>,
    color: [f32; 3],
    /// The marker board (drawn last, then redrawn with its squares).
    board: bool,
}

/// One body's triangles in the body's own frame, for viewers that pose the bodies themselves
/// (`hvs run --rrd`): the triangles [`SceneGeometry::vertices`] draws, grouped by body.
#[derive(Debug, Clone, PartialEq)]
pub struct BodyMesh {
    /// The URDF link's name, or `ground`, `board`, `table`, `bottle` (see [`SimWorld::body_pose`]).
    pub name: String,
    /// A link of the robot (else a body of the scene).
    pub robot: bool,
    /// A fixed body (it never moves).
    pub fixed: bool,
    /// Three vertices per triangle, flat-shaded, body frame (m).
    pub positions: Vec<[f32; 3]>,
    /// The triangles' normals, one per vertex.
    pub normals: Vec<[f32; 3]>,
    /// Linear RGB, as the renderer shades it.
    pub color: [f32; 3],
}

/// The scene's triangles, built once from a world's colliders; [`SceneGeometry::vertices`]
/// places them at the colliders' current poses.
#[derive(Debug, Clone)]
pub struct SceneGeometry {
    parts: Vec<Part>,
    marker: MarkerModel,
}

fn mesh_of(shape: &dyn Shape) -> Option<(Vec<Vector>, Vec<[u32; 3]>)> {
    if let Some(c) = shape.as_cuboid() {
        return Some(c.to_trimesh());
    }
    if let Some(b) = shape.as_ball() {
        return Some(b.to_trimesh(24, 12));
    }
    if let Some(c) = shape.as_cylinder() {
        return Some(c.to_trimesh(40));
    }
    None
}

impl SceneGeometry {
    /// Triangles for every cuboid, ball and cylinder collider of `world`.
    pub fn new(world: &SimWorld) -> Self {
        let colors = world.body_colors();
        let mut parts = Vec::new();
        for (handle, collider) in world.physics.colliders.iter() {
            let Some(body) = collider.parent() else {
                continue;
            };
            let Some((vertices, triangles)) = mesh_of(collider.shape()) else {
                continue;
            };
            let color = colors.get(&body).copied().unwrap_or([0.6, 0.6, 0.6]);
            // The loader places URDF shapes with a pose relative to their body: keep it.
            let local_pose = collider
                .position_wrt_parent()
                .copied()
                .unwrap_or(Pose::IDENTITY);
            let mut local = Vec::with_capacity(3 * triangles.len());
            for [a, b, c] in triangles {
                let (pa, pb, pc) = (
                    vertices[a as usize],
                    vertices[b as usize],
                    vertices[c as usize],
                );
                let n = (pb - pa).cross(pc - pa).normalize_or_zero();
                for p in [pa, pb, pc] {
                    let q = local_pose * p;
                    let m = local_pose.rotation * n;
                    local.push(([q.x, q.y, q.z], [m.x, m.y, m.z]));
                }
            }
            parts.push(Part {
                collider: handle,
                local,
                color,
                board: body == world.scene_bodies.board,
            });
        }
        // Draw in a fixed order (handles are allocated deterministically), the board last.
        parts.sort_by_key(|p| (p.board, p.collider.into_raw_parts()));
        Self {
            parts,
            marker: MarkerModel::default(),
        }
    }

    /// The triangles at the colliders' current poses (world frame), written to `out`; returns
    /// the range of the marker board's vertices (the last ones).
    pub fn vertices(&self, world: &SimWorld, out: &mut Vec<Vertex>) -> std::ops::Range<u32> {
        out.clear();
        let mut board_start = None;
        for part in &self.parts {
            let Some(collider) = world.physics.colliders.get(part.collider) else {
                continue;
            };
            let Some(body) = collider.parent().and_then(|b| world.physics.bodies.get(b)) else {
                continue;
            };
            let pose = *body.position();
            if part.board && board_start.is_none() {
                board_start = Some(out.len() as u32);
            }
            for (p, n) in &part.local {
                let q = pose * Vector::new(p[0], p[1], p[2]);
                let m = pose.rotation * Vector::new(n[0], n[1], n[2]);
                out.push(Vertex {
                    position: [q.x, q.y, q.z],
                    normal: [m.x, m.y, m.z],
                    color: part.color,
                });
            }
        }
        let end = out.len() as u32;
        board_start.unwrap_or(end)..end
    }

    /// The triangles of every body in its own frame, one mesh per body with colliders, in the
    /// order they are drawn.
    pub fn body_meshes(&self, world: &SimWorld) -> Vec<BodyMesh> {
        let mut meshes: Vec<(RigidBodyHandle, BodyMesh)> = Vec::new();
        for part in &self.parts {
            let Some(handle) = world
                .physics
                .colliders
                .get(part.collider)
                .and_then(|c| c.parent())
            else {
                continue;
            };
            let Some(name) = world.body_name(handle) else {
                continue;
            };
            let i = match meshes.iter().position(|(h, _)| *h == handle) {
                Some(i) => i,
                None => {
                    let fixed = world
                        .physics
                        .bodies
                        .get(handle)
                        .is_some_and(|b| b.is_fixed());
                    meshes.push((
                        handle,
                        BodyMesh {
                            robot: world.bodies.contains_key(&name),
                            name,
                            fixed,
                            positions: Vec::new(),
                            normals: Vec::new(),
                            color: part.color,
                        },
                    ));
                    meshes.len() - 1
                }
            };
            let mesh = &mut meshes[i].1;
            for (p, n) in &part.local {
                mesh.positions.push(*p);
                mesh.normals.push(*n);
            }
        }
        meshes.into_iter().map(|(_, m)| m).collect()
    }

    /// The 16 square corners of the marker projected with `k` from a camera at
    /// `world_from_camera`, or `None` if any is not in front of the camera.
    pub fn marker_corners(
        &self,
        world_from_marker: &Isometry3<f64>,
        world_from_camera: &Isometry3<f64>,
        k: &Intrinsics,
    ) -> Option<[[f64; 2]; 16]> {
        let camera_from_marker = world_from_camera.inverse() * world_from_marker;
        let mut out = [[0.0; 2]; 16];
        for s in 0..4 {
            for (c, corner) in self.marker.square_corners(s).iter().enumerate() {
                let p = camera_from_marker * Point3::new(corner.x, corner.y, 0.0);
                if p.z <= 1e-3 {
                    return None;
                }
                let px = k.project(&p);
                out[4 * s + c] = [px.x, px.y];
            }
        }
        Some(out)
    }
}

impl SimWorld {
    /// Colours (linear RGB) and shader kinds of the bodies.
    fn body_colors(&self) -> std::collections::HashMap<RigidBodyHandle, [f32; 3]> {
        let mut colors = std::collections::HashMap::new();
        for (name, &handle) in &self.bodies {
            let c = match name.as_str() {
                "chassis_link" => [0.95, 0.75, 0.1],
                n if n.ends_with("wheel_link") => [0.08, 0.08, 0.08],
                "wrist_3_link" | "left_finger_link" | "right_finger_link" => [0.2, 0.2, 0.22],
                n if n == "shoulder_link" || n.starts_with("wrist") => [0.45, 0.62, 0.8],
                _ => [0.6, 0.62, 0.65],
            };
            colors.insert(handle, c);
        }
        colors.insert(self.scene_bodies.ground, [0.62, 0.6, 0.56]);
        colors.insert(self.scene_bodies.board, [MARKER_LEVELS[0]; 3]);
        colors.insert(self.scene_bodies.table, [0.25, 0.38, 0.7]);
        // A clear water bottle: light, as the paper's.
        colors.insert(self.bottle, [0.8, 0.9, 0.95]);
        colors
    }
}

/// Marker grey levels: the white board and its black squares (linear, before shading).
pub const MARKER_LEVELS: [f32; 2] = [0.95, 0.06];

impl SimWorld {
    /// Renders what a camera at `world_from_camera` with intrinsics `k` sees of this world, read
    /// back as `readback` asks.
    pub fn render_view_frame(
        &self,
        geometry: &SceneGeometry,
        renderer: &mut super::Renderer,
        world_from_camera: &Isometry3<f64>,
        k: &Intrinsics,
        scratch: &mut Vec<Vertex>,
        readback: super::Readback,
    ) -> Result<super::RenderedFrame, super::RenderError> {
        let board = geometry.vertices(self, scratch);
        let corners = geometry.marker_corners(
            &self.scenario.true_world_from_marker(),
            world_from_camera,
            k,
        );
        let inputs = super::FrameInputs {
            vertices: scratch,
            board,
            world_from_camera: *world_from_camera,
            intrinsics: *k,
            marker_corners_px: corners,
            marker_levels: MARKER_LEVELS,
        };
        renderer.render_frame(&inputs, readback)
    }

    /// Renders what a camera at `world_from_camera` with intrinsics `k` sees of this world, in
    /// colour.
    pub fn render_view(
        &self,
        geometry: &SceneGeometry,
        renderer: &mut super::Renderer,
        world_from_camera: &Isometry3<f64>,
        k: &Intrinsics,
        scratch: &mut Vec<Vertex>,
    ) -> Result<image::RgbImage, super::RenderError> {
        let frame = self.render_view_frame(
            geometry,
            renderer,
            world_from_camera,
            k,
            scratch,
            super::Readback::GreyAndColour,
        )?;
        frame
            .colour
            .ok_or_else(|| super::RenderError::Gpu("the colour image was not read back".into()))
    }

    /// The ground-truth pose of the eye-in-hand camera, for rendering.
    pub(crate) fn camera_for_render(&self) -> Result<Isometry3<f64>, super::RenderError> {
        self.true_world_from_camera()
            .ok_or_else(|| super::RenderError::Gpu("the robot has no wrist_3_link".into()))
    }

    /// Renders the eye-in-hand camera's view (the ground-truth camera pose, the scenario's
    /// intrinsics) in colour.
    pub fn render_camera(
        &self,
        geometry: &SceneGeometry,
        renderer: &mut super::Renderer,
        scratch: &mut Vec<Vertex>,
    ) -> Result<image::RgbImage, super::RenderError> {
        let camera = self.camera_for_render()?;
        self.render_view(
            geometry,
            renderer,
            &camera,
            &self.scenario.intrinsics(),
            scratch,
        )
    }
}
