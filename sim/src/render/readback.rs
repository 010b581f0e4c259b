//! Off-screen render targets and their readback, with the padded row layout wgpu requires.

use super::error::RenderError;

/// An off-screen target and the buffer it is read back through, with the padded row layout
/// wgpu requires (rows of `COPY_BYTES_PER_ROW_ALIGNMENT` = 256 bytes).
pub(super) struct Target {
    texture: wgpu::Texture,
    pub(super) view: wgpu::TextureView,
    pub(super) readback: wgpu::Buffer,
    bytes_per_pixel: u32,
    padded_row: u32,
}

impl Target {
    pub(super) fn new(
        device: &wgpu::Device,
        extent: wgpu::Extent3d,
        format: wgpu::TextureFormat,
    ) -> Self {
        let bytes_per_pixel = format.block_copy_size(None).unwrap_or(4);
        let texture = device.create_texture(&wgpu::TextureDescriptor {
            label: Some("target"),
            size: extent,
            mip_level_count: 1,
            sample_count: 1,
            dimension: wgpu::TextureDimension::D2,
            format,
            usage: wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC,
            view_formats: &[],
        });
        let view = texture.create_view(&Default::default());
        let align = wgpu::COPY_BYTES_PER_ROW_ALIGNMENT;
        let padded_row = (bytes_per_pixel * extent.width).div_ceil(align) * align;
        let readback = device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: u64::from(padded_row) * u64::from(extent.height),
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        Self {
            texture,
            view,
            readback,
            bytes_per_pixel,
            padded_row,
        }
    }

    pub(super) fn copy(&self, encoder: &mut wgpu::CommandEncoder, extent: wgpu::Extent3d) {
        encoder.copy_texture_to_buffer(
            wgpu::TexelCopyTextureInfo {
                texture: &self.texture,
                mip_level: 0,
                origin: wgpu::Origin3d::ZERO,
                aspect: wgpu::TextureAspect::All,
            },
            wgpu::TexelCopyBufferInfo {
                buffer: &self.readback,
                layout: wgpu::TexelCopyBufferLayout {
                    offset: 0,
                    bytes_per_row: Some(self.padded_row),
                    rows_per_image: Some(extent.height),
                },
            },
            extent,
        );
    }

    /// Unpads the mapped rows into `out`, `channels` bytes per pixel of the `bytes_per_pixel`.
    pub(super) fn unpad(
        &self,
        width: u32,
        channels: usize,
        out: &mut [u8],
    ) -> Result<(), RenderError> {
        let slice = self.readback.slice(..);
        let data = slice
            .get_mapped_range()
            .map_err(|e| RenderError::Gpu(e.to_string()))?;
        let (w, pad, bpp) = (
            width as usize,
            self.padded_row as usize,
            self.bytes_per_pixel as usize,
        );
        for (y, row) in out.chunks_exact_mut(channels * w).enumerate() {
            let src = &data[y * pad..y * pad + bpp * w];
            if channels == bpp {
                row.copy_from_slice(src);
            } else {
                for (dst, px) in row.chunks_exact_mut(channels).zip(src.chunks_exact(bpp)) {
                    dst.copy_from_slice(&px[..channels]);
                }
            }
        }
        Ok(())
    }
}

/// Encodes raw 8-bit pixels (`colour`: grey or RGB) as JPEG of `quality` (1-100). Here, in a
/// crate the dev profile optimises, because the encoder is generic over its writer and so is
/// compiled where it is used: in the command line's unoptimised debug build a 1280x720 frame
/// took 160-200 ms, here about 20.
pub fn encode_jpeg(
    pixels: &[u8],
    width: u32,
    height: u32,
    colour: image::ExtendedColorType,
    quality: u8,
) -> image::ImageResult<Vec<u8>> {
    let mut out = Vec::with_capacity(pixels.len() / 8);
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut out, quality)
        .encode(pixels, width, height, colour)?;
    Ok(out)
}
