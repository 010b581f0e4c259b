//! The headless renderer: the eye-in-hand camera's view of the simulated scene.
//!
//! - [`Renderer`]: wgpu, off-screen, any adapter (Mesa's CPU drivers on servers), RGB8 readback.
//! - [`SceneGeometry`]: the physics colliders as triangles, placed at their current poses.
//! - [`projection`]: the OpenCV pinhole model as a clip-space matrix.

pub use gpu::{FrameInputs, RenderError, Renderer, SCENE_WGSL, Vertex, projection};
pub use scene::{MARKER_LEVELS, SceneGeometry};

mod gpu;
mod scene;
