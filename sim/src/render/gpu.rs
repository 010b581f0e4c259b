//! The headless wgpu renderer: off-screen colour, grey and depth targets, two pipelines (lit
//! solids; the marker's analytic squares on the board only), and readback with the padded row
//! layout wgpu requires, of the grey image alone unless the colour one is asked for.

use std::sync::{Arc, Mutex};

use bytemuck::{Pod, Zeroable};

use super::error::RenderError;
use super::readback::Target;
use super::uniform::{FrameUniform, marker_edges};
use hvs_control::camera::Intrinsics;
use image::{GrayImage, RgbImage};
use nalgebra::{Isometry3, Matrix4};

/// The scene shader (`shaders/scene.wgsl`).
pub const SCENE_WGSL: &str = include_str!("../../../shaders/scene.wgsl");

/// Near and far clipping distances (m).
const NEAR: f64 = 0.01;
const FAR: f64 = 60.0;

/// One vertex: world position, normal and colour. `#[repr(C)]` following WGSL vertex rules
/// (36 bytes).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Pod, Zeroable)]
pub struct Vertex {
    /// World position (m).
    pub position: [f32; 3],
    /// Face normal (unit).
    pub normal: [f32; 3],
    /// Linear RGB in [0, 1].
    pub color: [f32; 3],
}

/// Everything one frame needs.
#[derive(Debug, Clone)]
pub struct FrameInputs<'a> {
    /// Triangles in world coordinates (three vertices each).
    pub vertices: &'a [Vertex],
    /// The vertices of `vertices` that are the marker board's triangles (drawn white, then
    /// redrawn with its squares where they are).
    pub board: std::ops::Range<u32>,
    /// Camera pose (OpenCV optical frame) in the world.
    pub world_from_camera: Isometry3<f64>,
    /// Intrinsics; their size must be the renderer's.
    pub intrinsics: Intrinsics,
    /// The 16 square corners in pixels (squares in marker order, corners top-left, top-right,
    /// bottom-right, bottom-left), or `None` when the marker is not in front of the camera.
    pub marker_corners_px: Option<[[f64; 2]; 16]>,
    /// Grey levels of the board and of its squares.
    pub marker_levels: [f32; 2],
}

/// The OpenCV pinhole projection as a wgpu clip-space matrix: with clip = P·X (X in the camera
/// frame), NDC x = (2u + 1)/W − 1 and y = 1 − (2v + 1)/H for u = fx·X/Z + cx, v = fy·Y/Z + cy,
/// so pixel (0, 0) is the centre of the top-left pixel; depth maps [NEAR, FAR] to [0, 1].
pub fn projection(k: &Intrinsics) -> Matrix4<f64> {
    let (w, h) = (f64::from(k.width), f64::from(k.height));
    let (a, b) = (FAR / (FAR - NEAR), -FAR * NEAR / (FAR - NEAR));
    Matrix4::new(
        2.0 * k.fx / w,
        0.0,
        (2.0 * k.cx + 1.0) / w - 1.0,
        0.0, //
        0.0,
        -2.0 * k.fy / h,
        1.0 - (2.0 * k.cy + 1.0) / h,
        0.0, //
        0.0,
        0.0,
        a,
        b, //
        0.0,
        0.0,
        1.0,
        0.0,
    )
}

/// What a frame is read back as.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Readback {
    /// The grey image only (what the detector reads): a quarter of the colour image's bytes.
    Grey,
    /// The grey image and the colour image (for saving frames).
    GreyAndColour,
}

/// One rendered frame.
#[derive(Debug, Clone)]
pub struct RenderedFrame {
    /// The luma of the lit colour (0.2126 R + 0.7152 G + 0.0722 B, before quantization).
    pub grey: GrayImage,
    /// The colour image, when asked for.
    pub colour: Option<RgbImage>,
}

/// A headless renderer of fixed size.
pub struct Renderer {
    gpu: OneAtATime<Gpu>,
    vertex_capacity: u64,
    width: u32,
    height: u32,
    adapter: String,
    errors: Arc<Mutex<Vec<String>>>,
}

/// The renderer's GPU objects.
struct Gpu {
    device: wgpu::Device,
    queue: wgpu::Queue,
    /// The two pipelines (lit solids, the board's squares) writing colour and grey, and the
    /// same writing grey only.
    with_colour: [wgpu::RenderPipeline; 2],
    grey_only: [wgpu::RenderPipeline; 2],
    bind_group: wgpu::BindGroup,
    uniform: wgpu::Buffer,
    colour: Target,
    luma: Target,
    depth_view: wgpu::TextureView,
    vertices: wgpu::Buffer,
}

/// Held while a renderer's GPU objects are released.
static TEARDOWN: Mutex<()> = Mutex::new(());

/// GPU objects released one renderer at a time, process-wide: two renderers torn down at once
/// in two threads (a batch's workers ending together) crashed Mesa's EGL once in our tests, a
/// double free.
struct OneAtATime<T>(Option<T>);

impl<T> std::ops::Deref for OneAtATime<T> {
    type Target = T;
    fn deref(&self) -> &T {
        self.0.as_ref().expect("present until dropped")
    }
}

impl<T> std::ops::DerefMut for OneAtATime<T> {
    fn deref_mut(&mut self) -> &mut T {
        self.0.as_mut().expect("present until dropped")
    }
}

impl<T> Drop for OneAtATime<T> {
    fn drop(&mut self) {
        let _one = TEARDOWN
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner);
        drop(self.0.take());
    }
}

impl std::fmt::Debug for Renderer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Renderer")
            .field("adapter", &self.adapter)
            .field("size", &(self.width, self.height))
            .finish()
    }
}

const COLOUR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8Unorm;
const LUMA_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::R8Unorm;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;

impl Renderer {
    /// A renderer of `width` x `height` pixels on the first adapter (honouring `WGPU_BACKEND`).
    pub fn new(width: u32, height: u32) -> Result<Self, RenderError> {
        if width == 0 || height == 0 {
            return Err(RenderError::Gpu(format!(
                "image size {width}x{height} must be positive"
            )));
        }
        let instance =
            wgpu::Instance::new(wgpu::InstanceDescriptor::new_without_display_handle_from_env());
        let adapter = pollster::block_on(instance.request_adapter(&wgpu::RequestAdapterOptions {
            power_preference: wgpu::PowerPreference::LowPower,
            force_fallback_adapter: false,
            compatible_surface: None,
            apply_limit_buckets: false,
        }))
        .map_err(|e| RenderError::NoAdapter(e.to_string()))?;
        let info = adapter.get_info();
        let adapter_name = format!("{} ({:?})", info.name, info.backend);
        let max_side = adapter.limits().max_texture_dimension_2d;
        if width > max_side || height > max_side {
            return Err(RenderError::TooLarge {
                width,
                height,
                max_side,
                adapter: adapter_name,
            });
        }
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("hvs renderer"),
            required_features: wgpu::Features::empty(),
            required_limits: wgpu::Limits::downlevel_defaults().using_resolution(adapter.limits()),
            ..Default::default()
        }))
        .map_err(|e| RenderError::Device {
            adapter: adapter_name.clone(),
            message: e.to_string(),
        })?;
        // The default handler panics; keep the message and report it from `render`.
        let errors = Arc::new(Mutex::new(Vec::new()));
        let sink = Arc::clone(&errors);
        device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
            if let Ok(mut v) = sink.lock() {
                v.push(e.to_string());
            }
        }));

        let shader = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("scene.wgsl"),
            source: wgpu::ShaderSource::Wgsl(SCENE_WGSL.into()),
        });
        let uniform = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("frame uniform"),
            size: size_of::<FrameUniform>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let layout = device.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("frame"),
            entries: &[wgpu::BindGroupLayoutEntry {
                binding: 0,
                visibility: wgpu::ShaderStages::VERTEX_FRAGMENT,
                ty: wgpu::BindingType::Buffer {
                    ty: wgpu::BufferBindingType::Uniform,
                    has_dynamic_offset: false,
                    min_binding_size: None,
                },
                count: None,
            }],
        });
        let bind_group = device.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("frame"),
            layout: &layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: uniform.as_entire_binding(),
            }],
        });
        let pipeline_layout = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("scene"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let attributes = wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x3];
        let pipeline = |entry: &str, depth_compare, depth_write, colour: bool| {
            let target = |format| {
                Some(wgpu::ColorTargetState {
                    format,
                    blend: None,
                    write_mask: wgpu::ColorWrites::ALL,
                })
            };
            // The shader writes grey at location 0 and colour at 1 (see `scene.wgsl`).
            let with_colour = [target(LUMA_FORMAT), target(COLOUR_FORMAT)];
            let targets = if colour {
                &with_colour[..]
            } else {
                &with_colour[..1]
            };
            device.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(entry),
                layout: Some(&pipeline_layout),
                vertex: wgpu::VertexState {
                    module: &shader,
                    entry_point: Some("vs_main"),
                    compilation_options: Default::default(),
                    buffers: &[Some(wgpu::VertexBufferLayout {
                        array_stride: size_of::<Vertex>() as u64,
                        step_mode: wgpu::VertexStepMode::Vertex,
                        attributes: &attributes,
                    })],
                },
                // Parry's meshes wind counter-clockwise seen from outside. Seen by the camera,
                // an outside face winds counter-clockwise with the image's y up, clockwise in
                // pixel coordinates (y down); the projection maps pixel y down to NDC y up, so
                // it arrives counter-clockwise in NDC, where wgpu decides the facing.
                primitive: wgpu::PrimitiveState {
                    front_face: wgpu::FrontFace::Ccw,
                    cull_mode: Some(wgpu::Face::Back),
                    ..Default::default()
                },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(depth_write),
                    depth_compare: Some(depth_compare),
                    stencil: Default::default(),
                    bias: Default::default(),
                }),
                multisample: Default::default(),
                fragment: Some(wgpu::FragmentState {
                    module: &shader,
                    entry_point: Some(entry),
                    compilation_options: Default::default(),
                    targets,
                }),
                multiview_mask: None,
                cache: None,
            })
        };
        // The board's own triangles are drawn again by `fs_squares`, where they won the depth test.
        let pipelines = |colour| {
            [
                pipeline("fs_solid", wgpu::CompareFunction::Less, true, colour),
                pipeline("fs_squares", wgpu::CompareFunction::Equal, false, colour),
            ]
        };
        let (with_colour, grey_only) = (pipelines(true), pipelines(false));
        let extent = wgpu::Extent3d {
            width,
            height,
            depth_or_array_layers: 1,
        };
        let depth = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("depth"),
            size: extent,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format: DEPTH_FORMAT,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT,
            view_formats: &[],
        });
        let vertex_capacity = 4096;
        let vertices = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("vertices"),
            size: vertex_capacity * size_of::<Vertex>() as u64,
            usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Ok(Self {
            gpu: OneAtATime(Some(Gpu {
                colour: Target::new(&device, extent, COLOUR_FORMAT),
                luma: Target::new(&device, extent, LUMA_FORMAT),
                depth_view: depth.create_view(&Default::default()),
                device,
                queue,
                with_colour,
                grey_only,
                bind_group,
                uniform,
                vertices,
            })),
            vertex_capacity,
            width,
            height,
            adapter: adapter_name,
            errors,
        })
    }

    /// The adapter's name and backend, e.g. "llvmpipe (LLVM 15.0.6, 256 bits) (Gl)".
    pub fn adapter(&self) -> &str {
        &self.adapter
    }

    /// The image size.
    pub fn size(&self) -> (u32, u32) {
        (self.width, self.height)
    }

    /// Draws one frame and reads it back as RGB8.
    pub fn render(&mut self, frame: &FrameInputs<'_>) -> Result<RgbImage, RenderError> {
        let out = self.render_frame(frame, Readback::GreyAndColour)?;
        out.colour
            .ok_or_else(|| RenderError::Gpu("the colour image was not read back".into()))
    }

    /// Draws one frame and reads back what `readback` asks for.
    pub fn render_frame(
        &mut self,
        frame: &FrameInputs<'_>,
        readback: Readback,
    ) -> Result<RenderedFrame, RenderError> {
        let k = &frame.intrinsics;
        if (k.width, k.height) != (self.width, self.height) {
            return Err(RenderError::SizeMismatch {
                w: self.width,
                h: self.height,
                got_w: k.width,
                got_h: k.height,
            });
        }
        let view_proj = projection(k) * frame.world_from_camera.inverse().to_homogeneous();
        let mut uniform = FrameUniform {
            view_proj: std::array::from_fn(|i| view_proj.as_slice()[i] as f32),
            light_dir: {
                let l = nalgebra::Vector3::new(0.3, -0.7, 0.65).normalize();
                [l.x as f32, l.y as f32, l.z as f32, 0.0]
            },
            edges_a: [[0.0; 4]; 16],
            edges_b: [[0.0; 4]; 16],
            boxes: [[0.0; 4]; 4],
            params: [0.0, frame.marker_levels[0], frame.marker_levels[1], 0.0],
        };
        if let Some(c) = &frame.marker_corners_px {
            marker_edges(c, &mut uniform);
            uniform.params[0] = 4.0;
        }
        self.gpu
            .queue
            .write_buffer(&self.gpu.uniform, 0, bytemuck::bytes_of(&uniform));
        let needed = frame.vertices.len() as u64;
        if needed > self.vertex_capacity {
            self.vertex_capacity = needed.next_power_of_two();
            self.gpu.vertices = self.gpu.device.create_buffer(&wgpu::BufferDescriptor {
                label: Some("vertices"),
                size: self.vertex_capacity * size_of::<Vertex>() as u64,
                usage: wgpu::BufferUsages::VERTEX | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
        }
        if needed > 0 {
            self.gpu.queue.write_buffer(
                &self.gpu.vertices,
                0,
                bytemuck::cast_slice(frame.vertices),
            );
        }
        let board = frame.board.start.min(needed as u32)..frame.board.end.min(needed as u32);
        let colour = readback == Readback::GreyAndColour;
        let mut encoder = self.gpu.device.create_command_encoder(&Default::default());
        {
            // A pale sky-grey background (its luma in the grey target).
            let sky = [0.78, 0.8, 0.83];
            let sky_luma = 0.2126 * sky[0] + 0.7152 * sky[1] + 0.0722 * sky[2];
            let attachment = |view, [r, g, b]: [f64; 3]| {
                Some(wgpu::RenderPassColorAttachment {
                    view,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color { r, g, b, a: 1.0 }),
                        store: wgpu::StoreOp::Store,
                    },
                })
            };
            let attachments = [
                attachment(&self.gpu.luma.view, [sky_luma, 0.0, 0.0]),
                attachment(&self.gpu.colour.view, sky),
            ];
            let mut pass = encoder.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("scene"),
                color_attachments: &attachments[..if colour { 2 } else { 1 }],
                depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                    view: &self.gpu.depth_view,
                    depth_ops: Some(wgpu::Operations {
                        load: wgpu::LoadOp::Clear(1.0),
                        store: wgpu::StoreOp::Discard,
                    }),
                    stencil_ops: None,
                }),
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_bind_group(0, &self.gpu.bind_group, &[]);
            pass.set_vertex_buffer(0, self.gpu.vertices.slice(..));
            let [solid, squares] = if colour {
                &self.gpu.with_colour
            } else {
                &self.gpu.grey_only
            };
            pass.set_pipeline(solid);
            pass.draw(0..needed as u32, 0..1);
            if frame.marker_corners_px.is_some() && !board.is_empty() {
                pass.set_pipeline(squares);
                for b in &uniform.boxes {
                    if let Some([x, y, w, h]) = scissor(b, self.width, self.height) {
                        pass.set_scissor_rect(x, y, w, h);
                        pass.draw(board.clone(), 0..1);
                    }
                }
            }
        }
        let extent = wgpu::Extent3d {
            width: self.width,
            height: self.height,
            depth_or_array_layers: 1,
        };
        self.gpu.luma.copy(&mut encoder, extent);
        if colour {
            self.gpu.colour.copy(&mut encoder, extent);
        }
        let submission = self.gpu.queue.submit([encoder.finish()]);
        let targets: &[&Target] = if colour {
            &[&self.gpu.luma, &self.gpu.colour]
        } else {
            &[&self.gpu.luma]
        };
        let (tx, rx) = std::sync::mpsc::channel();
        for t in targets {
            let tx = tx.clone();
            t.readback
                .slice(..)
                .map_async(wgpu::MapMode::Read, move |r| {
                    let _ = tx.send(r);
                });
        }
        drop(tx);
        self.gpu
            .device
            .poll(wgpu::PollType::Wait {
                submission_index: Some(submission),
                timeout: None,
            })
            .map_err(|e| RenderError::Gpu(e.to_string()))?;
        for _ in targets {
            rx.recv()
                .map_err(|e| RenderError::Gpu(e.to_string()))?
                .map_err(|e| RenderError::Gpu(e.to_string()))?;
        }
        let mut grey = GrayImage::new(self.width, self.height);
        let unpadded = self.gpu.luma.unpad(self.width, 1, &mut grey);
        let colour = if colour {
            let mut rgb = RgbImage::new(self.width, self.height);
            let unpadded = unpadded.and_then(|()| self.gpu.colour.unpad(self.width, 3, &mut rgb));
            self.gpu.colour.readback.unmap();
            unpadded.map(|()| Some(rgb))
        } else {
            unpadded.map(|()| None)
        };
        self.gpu.luma.readback.unmap();
        if let Ok(mut errors) = self.errors.lock()
            && let Some(e) = errors.pop()
        {
            errors.clear();
            return Err(RenderError::Gpu(e));
        }
        Ok(RenderedFrame {
            grey,
            colour: colour?,
        })
    }
}

/// The scissor rectangle `[x, y, width, height]` of the pixels whose centres lie in `bbox`
/// (`[u min, v min, u max, v max]`, pixel-centre coordinates as the shader's), inside the
/// image; `None` when empty.
fn scissor(bbox: &[f32; 4], width: u32, height: u32) -> Option<[u32; 4]> {
    let lo = |v: f32| v.ceil().max(0.0);
    let hi = |v: f32, n: u32| v.floor().min(n as f32 - 1.0);
    let (x0, y0, x1, y1) = (
        lo(bbox[0]),
        lo(bbox[1]),
        hi(bbox[2], width),
        hi(bbox[3], height),
    );
    (x1 >= x0 && y1 >= y0).then(|| {
        [
            x0 as u32,
            y0 as u32,
            (x1 - x0) as u32 + 1,
            (y1 - y0) as u32 + 1,
        ]
    })
}
