//! The farthest depth of each screen tile of a multisampled depth image
//! (`shaders/tile_depth.wgsl`), read once when the room layer is drawn: a receiver the room
//! hides in a tile (nearer depths at every sample) is not drawn again there by the relit pass
//! ([`crate::relit::ScreenTiles`]). [`tile_max_depth`] is its CPU reference.

use crate::error::Result;
use crate::relit::TILE;
use bytemuck::{Pod, Zeroable};
use wgpu::util::DeviceExt;

/// Uniform parameters of `tile_farthest`. WGSL twin: `TileParams` in
/// `shaders/tile_depth.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct TileParams {
    /// Image width and height in pixels.
    pub size: [u32; 2],
    /// Tiles per row.
    pub tiles_x: u32,
    /// Samples per pixel.
    pub samples: u32,
}
const _: () = assert!(std::mem::size_of::<TileParams>() == 16);

/// Tiles per row and per column of a `w × h` image.
pub fn tiles(w: u32, h: u32) -> (u32, u32) {
    (w.div_ceil(TILE).max(1), h.div_ceil(TILE).max(1))
}

/// The CPU reference: per tile of [`TILE`] pixels (rows of tiles from the top), the
/// greatest of its pixels' sample depths; `depths` holds `samples` depths per pixel, pixels
/// row by row from the top left. Negative depths count as 0, as in the shader; a `depths`
/// shorter than the image counts its missing samples as 0.
pub fn tile_max_depth(depths: &[f32], w: u32, h: u32, samples: u32) -> Vec<f32> {
    let (tx, ty) = tiles(w, h);
    let mut out = vec![0.0f32; (tx * ty) as usize];
    for y in 0..h {
        for x in 0..w {
            let first = ((y * w + x) * samples) as usize;
            let d = (0..samples as usize).filter_map(|s| depths.get(first + s)).fold(0.0f32, |m, &d| m.max(d));
            let t = &mut out[((y / TILE) * tx + x / TILE) as usize];
            *t = t.max(d);
        }
    }
    out
}

/// The compute pipeline of `shaders/tile_depth.wgsl`.
#[derive(Debug)]
pub struct TileDepth {
    pipeline: wgpu::ComputePipeline,
    layout: wgpu::BindGroupLayout,
}

impl TileDepth {
    /// Builds the pipeline.
    pub fn new(d: &wgpu::Device) -> Result<Self> {
        let module = crate::shader::module(d, "tile_depth.wgsl")?;
        let layout = d.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("tile depth"),
            entries: &[
                wgpu::BindGroupLayoutEntry {
                    binding: 0,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Depth,
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: true,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Uniform,
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 2,
                    visibility: wgpu::ShaderStages::COMPUTE,
                    ty: wgpu::BindingType::Buffer {
                        ty: wgpu::BufferBindingType::Storage { read_only: false },
                        has_dynamic_offset: false,
                        min_binding_size: None,
                    },
                    count: None,
                },
            ],
        });
        let pipeline_layout = d.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("tile depth"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let pipeline = d.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some("tile_depth.tile_farthest"),
            layout: Some(&pipeline_layout),
            module: &module,
            entry_point: Some("tile_farthest"),
            compilation_options: Default::default(),
            cache: None,
        });
        Ok(TileDepth { pipeline, layout })
    }

    /// Records the pass over `depth` (multisampled, with a depth aspect and
    /// `TEXTURE_BINDING` usage) into `enc`, and a copy of its result into a new buffer to
    /// map once the work is done: one `f32` per tile, as [`tile_max_depth`] orders them.
    pub fn record(&self, d: &wgpu::Device, enc: &mut wgpu::CommandEncoder, depth: &wgpu::Texture) -> wgpu::Buffer {
        let (w, h) = (depth.width(), depth.height());
        let (tx, ty) = tiles(w, h);
        let params = TileParams { size: [w, h], tiles_x: tx, samples: depth.sample_count() };
        let uniform = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("tile depth params"),
            contents: bytemuck::bytes_of(&params),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let size = u64::from(tx * ty) * 4;
        let out = d.create_buffer(&wgpu::BufferDescriptor {
            label: Some("tile depths"),
            size,
            usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let read = d.create_buffer(&wgpu::BufferDescriptor {
            label: Some("tile depths readback"),
            size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let view = depth
            .create_view(&wgpu::TextureViewDescriptor { aspect: wgpu::TextureAspect::DepthOnly, ..Default::default() });
        let group = d.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("tile depth"),
            layout: &self.layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(&view) },
                wgpu::BindGroupEntry { binding: 1, resource: uniform.as_entire_binding() },
                wgpu::BindGroupEntry { binding: 2, resource: out.as_entire_binding() },
            ],
        });
        {
            let mut pass = enc
                .begin_compute_pass(&wgpu::ComputePassDescriptor { label: Some("tile depth"), timestamp_writes: None });
            pass.set_pipeline(&self.pipeline);
            pass.set_bind_group(0, &group, &[]);
            pass.dispatch_workgroups(tx, ty, 1);
        }
        enc.copy_buffer_to_buffer(&out, 0, &read, 0, size);
        read
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_reference_takes_every_sample_of_each_tile() {
        // 20 × 17 pixels, 2 samples: tiles of 16 → 2 × 2 tiles, the last ones partial.
        let (w, h, s) = (20u32, 17u32, 2u32);
        let mut depths = vec![0.1f32; (w * h * s) as usize];
        depths[((3 * w + 5) * s + 1) as usize] = 0.7; // tile (0, 0), second sample
        depths[((16 * w + 19) * s) as usize] = 0.9; // tile (1, 1), the corner pixel
        depths[((2 * w + 17) * s) as usize] = -3.0; // negative: as 0, below the others
        assert_eq!(tile_max_depth(&depths, w, h, s), vec![0.7, 0.1, 0.1, 0.9]);
        assert_eq!(tiles(0, 0), (1, 1));
        assert_eq!(tile_max_depth(&[], 0, 0, 4), vec![0.0]);
    }
}
