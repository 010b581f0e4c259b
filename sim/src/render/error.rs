//! What can go wrong rendering.

/// What can go wrong rendering.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum RenderError {
    /// No GPU or software adapter.
    #[error(
        "no graphics adapter found ({0}). On Debian, Mesa's CPU drivers provide one: `libegl1 libegl-mesa0 libgl1-mesa-dri` (OpenGL through EGL) or `mesa-vulkan-drivers` (Vulkan). WGPU_BACKEND (vulkan, gl) picks a backend."
    )]
    NoAdapter(String),
    /// The adapter refused a device.
    #[error("cannot open a graphics device on {adapter}: {message}")]
    Device {
        /// The adapter.
        adapter: String,
        /// Why.
        message: String,
    },
    /// The image is larger than the adapter can draw.
    #[error(
        "image size {width}x{height} exceeds the largest texture side {max_side} px of {adapter} (max_texture_dimension_2d)"
    )]
    TooLarge {
        /// Requested width.
        width: u32,
        /// Requested height.
        height: u32,
        /// The adapter's `max_texture_dimension_2d`.
        max_side: u32,
        /// The adapter.
        adapter: String,
    },
    /// The intrinsics do not match the render target.
    #[error("intrinsics are for {got_w}x{got_h} but the renderer draws {w}x{h}")]
    SizeMismatch {
        /// Renderer width.
        w: u32,
        /// Renderer height.
        h: u32,
        /// Intrinsics width.
        got_w: u32,
        /// Intrinsics height.
        got_h: u32,
    },
    /// A GPU operation failed.
    #[error("graphics error: {0}")]
    Gpu(String),
}
