//! The headless renderer: the eye-in-hand camera's view of the simulated scene.
//!
//! - [`Renderer`]: wgpu, off-screen, any adapter (Mesa's CPU drivers on servers); reads back the
//!   grey image the detector uses, and the RGB8 one when asked ([`Readback`]).
//! - [`SceneGeometry`]: the physics colliders as triangles, placed at their current poses (or
//!   per body in its own frame, [`BodyMesh`], for viewers).
//! - [`projection`]: the OpenCV pinhole model as a clip-space matrix.

pub use error::RenderError;
pub use gpu::{FrameInputs, Readback, RenderedFrame, Renderer, SCENE_WGSL, Vertex, projection};
pub use lens::Lens;
pub use readback::encode_jpeg;
pub use scene::{BodyMesh, MARKER_LEVELS, SceneGeometry};

mod error;
mod gpu;
mod lens;
mod readback;
mod scene;
mod uniform;
