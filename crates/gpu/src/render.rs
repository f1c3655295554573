//! The renderer: lit, textured, shadowed scenes with MSAA 4×, rendered per eye and composed
//! for a stereo display, headless (read back to RGBA8) or into a window's texture.

use crate::device::GpuContext;
use crate::error::{GpuError, Result};
use crate::layer::{self, LayerKey, RoomLayer};
use crate::relit;
use crate::vertex_lit;
use bytemuck::{Pod, Zeroable};
use glam::{Mat4, Vec3};
use std::str::FromStr;
use std::time::Instant;
use vistel_scene::{CameraPose, Eye, EyeView, Mesh, Scene, StereoRig, orthographic};
use wgpu::util::DeviceExt;

/// Colour format of eye and output images.
pub const COLOR_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Rgba8UnormSrgb;
const DEPTH_FORMAT: wgpu::TextureFormat = wgpu::TextureFormat::Depth32Float;
/// The eyes' depth with a stencil (every WebGPU device has it): the room layer tags each
/// sample with the static draw it shows, and the relit pass redraws a triangle only on its
/// own draw's samples (see `relit_depth`). 24-bit depth, packed with the stencil: the layer
/// frame copies the layer's depths in every frame, and on lavapipe four bytes a sample
/// instead of `Depth32FloatStencil8`'s eight made a four-participant frame 7% faster
/// (docs/results.md); 24 bits resolve 10 µm at the table, 3 m from the eye.
const EYE_DEPTH_STENCIL: wgpu::TextureFormat = wgpu::TextureFormat::Depth24PlusStencil8;

/// A draw's stencil tag in the room layer (1–255; 0 where nothing static shows).
fn stencil_tag(draw: usize) -> u32 {
    (draw % 255) as u32 + 1
}
/// MSAA sample count.
pub const SAMPLES: u32 = 4;
const SHADOW_SIZE: u32 = 1024;
/// The largest share of the eye images the room layer's relit pass may cover (its scissor
/// rectangles' areas: [`relit::ScreenTiles::rects`]); beyond it the frame is drawn
/// directly. Measured on lavapipe (`cargo bench --bench render`): a share costs about what
/// drawing the room once does, so the layer stops paying near the whole image; four seated
/// participants' shadows reach about two fifths of it at 640×360.
const RELIT_SHARE: f64 = 0.8;
const OBJECT_STRIDE: u64 = 256;

/// Per-view uniforms. WGSL twin: `View` in `shaders/lit.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct ViewUniform {
    /// World → clip of the eye.
    pub view_proj: [[f32; 4]; 4],
    /// World → clip of the key light's shadow map.
    pub light_view_proj: [[f32; 4]; 4],
    /// Eye position (w unused).
    pub eye: [f32; 4],
    /// Direction towards the key light.
    pub key_dir: [f32; 4],
    /// Key light radiance.
    pub key_color: [f32; 4],
    /// Direction towards the fill light.
    pub fill_dir: [f32; 4],
    /// Fill radiance.
    pub fill_color: [f32; 4],
    /// Ambient from above.
    pub sky: [f32; 4],
    /// Ambient from below.
    pub ground: [f32; 4],
}
const _: () = assert!(std::mem::size_of::<ViewUniform>() == 240);

/// Per-object uniforms. WGSL twin: `Object` in `shaders/lit.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct ObjectUniform {
    /// Model → world.
    pub model: [[f32; 4]; 4],
    /// Inverse transpose of `model`.
    pub normal_matrix: [[f32; 4]; 4],
    /// Material base colour.
    pub base_color: [f32; 4],
    /// Emissive radiance (rgb) and roughness (w).
    pub emissive_roughness: [f32; 4],
}
const _: () = assert!(std::mem::size_of::<ObjectUniform>() == 160);

/// Compose parameters. WGSL twin: `Compose` in `shaders/compose.wgsl`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Pod, Zeroable)]
pub struct ComposeUniform {
    /// The layout, as `compose.wgsl` numbers it: 0 mono (and separate), 1 side by side, 2 side
    /// by side at half width, 3 top-bottom, 4 anaglyph, 5 row-interleaved.
    pub mode: u32,
    /// Output width.
    pub out_width: u32,
    /// Output height.
    pub out_height: u32,
    /// Padding.
    pub pad: u32,
}
const _: () = assert!(std::mem::size_of::<ComposeUniform>() == 16);

/// How the output frame is laid out for a display.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StereoMode {
    /// One centred eye.
    Mono,
    /// Left and right side by side, each at full width (output 2W × H).
    SideBySide,
    /// Side by side squeezed into W × H (frame-compatible 3D TVs).
    SideBySideHalf,
    /// Left above right (W × 2H).
    TopBottom,
    /// Red-cyan anaglyph (Dubois).
    Anaglyph,
    /// Even rows left, odd rows right (line-interleaved displays).
    Interleaved,
    /// Two separate images.
    Separate,
}

impl StereoMode {
    /// Every mode, with its command-line name.
    pub const ALL: [(StereoMode, &'static str); 7] = [
        (StereoMode::Mono, "mono"),
        (StereoMode::SideBySide, "sbs"),
        (StereoMode::SideBySideHalf, "sbs-half"),
        (StereoMode::TopBottom, "top-bottom"),
        (StereoMode::Anaglyph, "anaglyph"),
        (StereoMode::Interleaved, "interleaved"),
        (StereoMode::Separate, "separate"),
    ];

    /// The command-line name.
    pub fn name(self) -> &'static str {
        Self::ALL.iter().find(|(m, _)| *m == self).map_or("mono", |(_, n)| n)
    }

    fn shader_mode(self) -> u32 {
        match self {
            StereoMode::Mono | StereoMode::Separate => 0,
            StereoMode::SideBySide => 1,
            StereoMode::SideBySideHalf => 2,
            StereoMode::TopBottom => 3,
            StereoMode::Anaglyph => 4,
            StereoMode::Interleaved => 5,
        }
    }

    /// Output size for eyes of `w × h`.
    pub fn output_size(self, w: u32, h: u32) -> (u32, u32) {
        match self {
            StereoMode::SideBySide => (2 * w, h),
            StereoMode::TopBottom => (w, 2 * h),
            _ => (w, h),
        }
    }

    /// Eye image size for an output of `ow × oh` (the inverse of
    /// [`StereoMode::output_size`], at least 1 × 1).
    pub fn eye_size(self, ow: u32, oh: u32) -> (u32, u32) {
        let (w, h) = match self {
            StereoMode::SideBySide => (ow / 2, oh),
            StereoMode::TopBottom => (ow, oh / 2),
            _ => (ow, oh),
        };
        (w.max(1), h.max(1))
    }
}

impl FromStr for StereoMode {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        Self::ALL.iter().find(|(_, n)| *n == s).map(|(m, _)| *m).ok_or_else(|| {
            let names: Vec<&str> = Self::ALL.iter().map(|(_, n)| *n).collect();
            format!("unknown stereo mode `{s}`; use one of: {}", names.join(", "))
        })
    }
}

/// An RGBA8 (sRGB) image read back from the GPU.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Image {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width · height · 4` bytes, rows from the top.
    pub rgba: Vec<u8>,
}

/// CPU-side timings of one frame's stages, in milliseconds (each stage waits for the GPU).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct FrameTimings {
    /// Shadow map and both eyes.
    pub render_ms: f64,
    /// Stereo composition.
    pub compose_ms: f64,
    /// Copy back to the CPU.
    pub readback_ms: f64,
    /// GPU time of the shadow map and both eyes, from timestamp queries (when the adapter
    /// supports them).
    pub gpu_render_ms: Option<f64>,
    /// How the static room was drawn this frame.
    pub room: RoomDraw,
    /// How many draws were vertex-lit this frame ([`SceneRenderer::set_vertex_lighting`]).
    pub vertex_lit_draws: usize,
    /// With the room layer on and its view held or about to be: the share of the eye images
    /// inside the relit pass's scissor rectangles — the tiles where the changing casters'
    /// shadows can reach a room surface the room itself does not hide (the layer is used up
    /// to 0.8, see [`crate::relit`]); none for a moving view or casters of unknown bounds
    /// (drawn directly either way).
    pub relit_share: Option<f64>,
    /// The replaced meshes' triangles the room hid and the eyes' passes left out (summed over
    /// the eyes; only while the room layer is reused, whose depths tell).
    pub hidden_triangles: usize,
}

/// Per draw, a range of an index buffer to draw it by (none: its mesh's own indices).
type DrawRanges = Vec<Option<std::ops::Range<u32>>>;

/// One scissor rectangle of the relit pass with the draws whose triangles may cover it
/// and their ranges of [`Relit::indices`].
type ScissoredDraws = (relit::Rect, Vec<(usize, std::ops::Range<u32>)>);

/// What the room layer's relit pass draws again ([`SceneRenderer::relit_region`]).
struct Relit {
    /// The static draws' triangles that meet the casters' shadow volumes ([`crate::relit`]),
    /// a triangle list in each draw's model space.
    vertices: Vec<vistel_scene::Vertex>,
    /// Indices into it, per eye and scissor rectangle and draw ...
    indices: Vec<u32>,
    /// ... per eye: the rectangles (the tiles the volumes' parts fall on), each with the
    /// draws whose triangles may cover it and their ranges of `indices`.
    eyes: Vec<Vec<ScissoredDraws>>,
    /// The changing casters' boxes in shadow-map space, for the relit shader's test.
    receivers: layer::ReceiversUniform,
    /// The share of the eye images the rectangles cover.
    share: f64,
}

/// How a frame drew the static part of the scene (see [`crate::layer`]).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub enum RoomDraw {
    /// Drawn with the participants, as every frame whose view differs from the last one's.
    #[default]
    Direct,
    /// Drawn into the room layer (the view was the same as the last frame's), then used.
    LayerBuilt,
    /// The room layer reused: only the participants and the room pixels their shadows may
    /// reach were drawn.
    LayerReused,
}

struct GpuMesh {
    vertices: wgpu::Buffer,
    indices: wgpu::Buffer,
    count: u32,
    /// Drawn non-indexed by these indirect arguments instead (GPU-made geometry).
    indirect: Option<wgpu::Buffer>,
    /// The vertices' bounds in model space (none for GPU-made geometry, whose vertices the
    /// CPU never sees): orders the draws front to back.
    bounds: Option<(Vec3, Vec3)>,
    /// The root-mean-square edge length (model units; none for GPU-made geometry or no
    /// triangles): whether its triangles look small enough for vertex lighting.
    edge: Option<f32>,
    /// A replaced mesh's vertex positions (model space) and triangles (empty for GPU-made
    /// geometry and the meshes built with the scene): where a changing caster's shadow can
    /// fall is found from these ([`relit::ShadowPrisms`]).
    caster: (Vec<Vec3>, Vec<u32>),
}

/// The bounds of a mesh's vertices (none when it has none).
fn mesh_bounds(m: &Mesh) -> Option<(Vec3, Vec3)> {
    layer::bounds_of(m.vertices.iter().map(|v| Vec3::from_array(v.position)))
}

impl GpuMesh {
    /// New buffers holding `m` (rewritable, see [`SceneRenderer::set_mesh`]).
    fn upload(d: &wgpu::Device, m: &Mesh) -> GpuMesh {
        let usage = wgpu::BufferUsages::COPY_DST;
        GpuMesh {
            vertices: d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("vertices"),
                contents: if m.vertices.is_empty() { &[0u8; 48] } else { bytemuck::cast_slice(&m.vertices) },
                usage: wgpu::BufferUsages::VERTEX | usage,
            }),
            indices: d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("indices"),
                contents: if m.indices.is_empty() { &[0u8; 4] } else { bytemuck::cast_slice(&m.indices) },
                usage: wgpu::BufferUsages::INDEX | usage,
            }),
            count: m.indices.len() as u32,
            indirect: None,
            bounds: mesh_bounds(m),
            edge: vertex_lit::rms_edge(m),
            caster: (Vec::new(), Vec::new()),
        }
    }
}

struct EyeTargets {
    msaa: wgpu::Texture,
    depth: wgpu::Texture,
    resolved: [wgpu::Texture; 2],
    width: u32,
    height: u32,
}

/// Renders one [`Scene`]. Build it once (uploads everything), then render frames.
pub struct SceneRenderer {
    /// The lit pipelines: `lit[0]` for textured materials, `lit[1]` for untextured ones;
    /// each culling back faces (`[0]`) or drawing both sides (`[1]`, double-sided materials).
    lit: [[wgpu::RenderPipeline; 2]; 2],
    /// The eyes' depth format (with a stencil for the room layer's tags where the device has
    /// one).
    eye_depth: wgpu::TextureFormat,
    /// The vertex-lit pipeline for untextured single-sided meshes seen small
    /// ([`SceneRenderer::set_vertex_lighting`]).
    vertex_lit: wgpu::RenderPipeline,
    /// The longest on-screen edge of a replaced mesh drawn with vertex lighting (none: off).
    vertex_lit_px: Option<f32>,
    /// The shadow pipelines, likewise.
    shadow: [wgpu::RenderPipeline; 2],
    /// The room layer's relit pipelines (`fs_relit*`), arranged as `lit`.
    relit: [[wgpu::RenderPipeline; 2]; 2],
    receivers_layout: wgpu::BindGroupLayout,
    /// The static scene per eye, kept while the view stays put.
    layer: Option<RoomLayer>,
    /// The last frame's key when it was drawn directly: an equal key next frame builds the
    /// layer.
    layer_candidate: Option<LayerKey>,
    /// Whether the room layer is used at all ([`SceneRenderer::set_room_layer`]).
    layer_enabled: bool,
    /// Whether headless frames of the modes that only place the eyes (mono, side by side,
    /// top-bottom) are composed by copying them (else by the compose shader).
    compose_by_copy: bool,
    /// Counts the changes of the static set.
    statics_generation: u64,
    /// World size of a shadow-map texel.
    shadow_texel: f32,
    compose: wgpu::RenderPipeline,
    /// Compose pipelines for other target formats (window surfaces), made when first asked.
    compose_for: Vec<(wgpu::TextureFormat, wgpu::RenderPipeline)>,
    compose_module: wgpu::ShaderModule,
    compose_pl: wgpu::PipelineLayout,
    compose_layout: wgpu::BindGroupLayout,
    view_layout: wgpu::BindGroupLayout,
    shadow_view_layout: wgpu::BindGroupLayout,
    meshes: Vec<GpuMesh>,
    /// The scene's meshes as built (the relit pass draws the static ones' triangles again).
    scene_meshes: Vec<Mesh>,
    object_group: wgpu::BindGroup,
    materials: Vec<wgpu::BindGroup>,
    /// Per material: drawn from both sides.
    double_sided: Vec<bool>,
    /// Per material: has a texture of its own (else it is drawn without the lookup).
    textured: Vec<bool>,
    draws: Vec<(usize, usize, u32, bool)>,
    /// Each draw's model → world transform.
    transforms: Vec<Mat4>,
    shadow_map: wgpu::Texture,
    /// The shadow map of the meshes never replaced (the room), drawn once and copied into
    /// `shadow_map` each frame before the replaced ones (the participants) are drawn into it.
    static_shadow: wgpu::Texture,
    /// Whether `static_shadow` holds the current static casters.
    static_ready: bool,
    /// Per mesh: replaced since the renderer was made ([`SceneRenderer::set_mesh`],
    /// [`SceneRenderer::set_gpu_mesh`]), so its shadow is drawn every frame.
    dynamic: Vec<bool>,
    shadow_sampler: wgpu::Sampler,
    /// The tiles' farthest depths of the room layer ([`crate::tile_depth`]).
    tile_depth: crate::tile_depth::TileDepth,
    /// The static draws' triangles as the relit pass selects them, for the view they were
    /// worked out for ([`relit::Receivers`]).
    receivers: Option<(LayerKey, Vec<(usize, relit::Receivers)>)>,
    eye_sampler: wgpu::Sampler,
    light_view_proj: Mat4,
    scene_lighting: vistel_scene::Lighting,
    targets: Option<EyeTargets>,
    clear: wgpu::Color,
}

/// The full-screen pass composing the eye images into a target of `format`.
fn compose_pipeline(
    d: &wgpu::Device,
    module: &wgpu::ShaderModule,
    layout: &wgpu::PipelineLayout,
    format: wgpu::TextureFormat,
) -> wgpu::RenderPipeline {
    d.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
        label: Some("compose"),
        layout: Some(layout),
        vertex: wgpu::VertexState {
            module,
            entry_point: Some("vs_fullscreen"),
            compilation_options: Default::default(),
            buffers: &[],
        },
        fragment: Some(wgpu::FragmentState {
            module,
            entry_point: Some("fs_compose"),
            compilation_options: Default::default(),
            targets: &[Some(format.into())],
        }),
        primitive: Default::default(),
        depth_stencil: None,
        multisample: Default::default(),
        multiview_mask: None,
        cache: None,
    })
}

/// A filterable 2D float texture visible to fragment shaders.
fn float_texture(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Texture {
            sample_type: wgpu::TextureSampleType::Float { filterable: true },
            view_dimension: wgpu::TextureViewDimension::D2,
            multisampled: false,
        },
        count: None,
    }
}

/// A filtering sampler visible to fragment shaders.
fn filtering_sampler(binding: u32) -> wgpu::BindGroupLayoutEntry {
    wgpu::BindGroupLayoutEntry {
        binding,
        visibility: wgpu::ShaderStages::FRAGMENT,
        ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Filtering),
        count: None,
    }
}

fn mat(m: Mat4) -> [[f32; 4]; 4] {
    m.to_cols_array_2d()
}

fn mip_chain(t: &vistel_scene::Texture) -> Vec<(u32, u32, Vec<u8>)> {
    let mut out = vec![(t.width, t.height, t.rgba.clone())];
    while let Some((w, h, px)) = out.last().filter(|(w, h, _)| *w > 1 || *h > 1) {
        let (nw, nh) = ((w / 2).max(1), (h / 2).max(1));
        let mut next = vec![0u8; (nw * nh * 4) as usize];
        for y in 0..nh {
            for x in 0..nw {
                for c in 0..4 {
                    let mut sum = 0u32;
                    for (dx, dy) in [(0, 0), (1, 0), (0, 1), (1, 1)] {
                        let sx = (2 * x + dx).min(w - 1);
                        let sy = (2 * y + dy).min(h - 1);
                        sum += px[((sy * w + sx) * 4 + c) as usize] as u32;
                    }
                    next[((y * nw + x) * 4 + c) as usize] = (sum / 4) as u8;
                }
            }
        }
        out.push((nw, nh, next));
    }
    out
}

impl SceneRenderer {
    /// Uploads `scene` and builds the pipelines.
    pub fn new(ctx: &GpuContext, scene: &Scene) -> Result<Self> {
        let d = &ctx.device;
        if scene.instances.iter().any(|i| i.mesh >= scene.meshes.len() || i.material >= scene.materials.len()) {
            return Err(GpuError::InvalidInput("scene instance refers to a missing mesh or material".into()));
        }
        let lit_module = crate::shader::module(d, "lit.wgsl")?;
        let compose_module = crate::shader::module(d, "compose.wgsl")?;
        let uniform = |binding, vis, dynamic| wgpu::BindGroupLayoutEntry {
            binding,
            visibility: vis,
            ty: wgpu::BindingType::Buffer {
                ty: wgpu::BufferBindingType::Uniform,
                has_dynamic_offset: dynamic,
                min_binding_size: None,
            },
            count: None,
        };
        let vf = wgpu::ShaderStages::VERTEX_FRAGMENT;
        let view_layout = d.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("view"),
            entries: &[
                uniform(0, vf, false),
                // (The vertex-lit pipeline shades, shadow included, in the vertex stage.)
                wgpu::BindGroupLayoutEntry {
                    binding: 1,
                    visibility: vf,
                    ty: wgpu::BindingType::Texture {
                        sample_type: wgpu::TextureSampleType::Depth,
                        view_dimension: wgpu::TextureViewDimension::D2,
                        multisampled: false,
                    },
                    count: None,
                },
                wgpu::BindGroupLayoutEntry {
                    binding: 2,
                    visibility: vf,
                    ty: wgpu::BindingType::Sampler(wgpu::SamplerBindingType::Comparison),
                    count: None,
                },
            ],
        });
        let shadow_view_layout = d.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("shadow view"),
            entries: &[uniform(0, wgpu::ShaderStages::VERTEX, false)],
        });
        let object_layout = d.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("object"),
            entries: &[uniform(0, vf, true)],
        });
        let material_layout = d.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("material"),
            entries: &[float_texture(0), filtering_sampler(1)],
        });
        let vertex_layout = wgpu::VertexBufferLayout {
            array_stride: std::mem::size_of::<vistel_scene::Vertex>() as u64,
            step_mode: wgpu::VertexStepMode::Vertex,
            attributes: &wgpu::vertex_attr_array![0 => Float32x3, 1 => Float32x3, 2 => Float32x2, 3 => Float32x4],
        };
        let lit_layout = d.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("lit"),
            bind_group_layouts: &[Some(&view_layout), Some(&object_layout), Some(&material_layout)],
            immediate_size: 0,
        });
        // Both pipelines (and their unculled twins) read the scene's vertices and test depth.
        let vertex_buffers = [Some(vertex_layout.clone())];
        let vertex = |entry: &'static str| wgpu::VertexState {
            module: &lit_module,
            entry_point: Some(entry),
            compilation_options: Default::default(),
            buffers: &vertex_buffers,
        };
        let eye_depth = EYE_DEPTH_STENCIL;
        let tagged = eye_depth.has_stencil_aspect();
        // The eyes' lit pipelines write each draw's tag into the stencil where they pass the
        // depth test (the room layer keeps them).
        let tag = wgpu::StencilFaceState {
            compare: wgpu::CompareFunction::Always,
            fail_op: wgpu::StencilOperation::Keep,
            depth_fail_op: wgpu::StencilOperation::Keep,
            pass_op: wgpu::StencilOperation::Replace,
        };
        let tagging = wgpu::StencilState { front: tag, back: tag, read_mask: 0xff, write_mask: 0xff };
        let depth = |bias: wgpu::DepthBiasState| {
            Some(wgpu::DepthStencilState {
                format: eye_depth,
                depth_write_enabled: Some(true),
                depth_compare: Some(wgpu::CompareFunction::Less),
                stencil: if tagged { tagging.clone() } else { Default::default() },
                bias,
            })
        };
        // Back faces are culled (closed meshes, one-sided walls), except for double-sided
        // materials: on lavapipe that halves the triangles rasterized for the avatars.
        let lit_pipeline = |layout: &wgpu::PipelineLayout,
                            (vertex_entry, fragment): (&'static str, &'static str),
                            cull: Option<wgpu::Face>,
                            depth_stencil: Option<wgpu::DepthStencilState>| {
            // The relit pipelines blend their colour in by its alpha.
            let blend = depth_stencil.as_ref().is_some_and(|d| d.depth_write_enabled == Some(false));
            d.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some(fragment),
                layout: Some(layout),
                vertex: vertex(vertex_entry),
                fragment: Some(wgpu::FragmentState {
                    module: &lit_module,
                    entry_point: Some(fragment),
                    compilation_options: Default::default(),
                    targets: &[Some(wgpu::ColorTargetState {
                        format: COLOR_FORMAT,
                        blend: blend.then_some(wgpu::BlendState {
                            color: wgpu::BlendComponent {
                                src_factor: wgpu::BlendFactor::SrcAlpha,
                                dst_factor: wgpu::BlendFactor::OneMinusSrcAlpha,
                                operation: wgpu::BlendOperation::Add,
                            },
                            alpha: wgpu::BlendComponent {
                                src_factor: wgpu::BlendFactor::Zero,
                                dst_factor: wgpu::BlendFactor::One,
                                operation: wgpu::BlendOperation::Add,
                            },
                        }),
                        write_mask: wgpu::ColorWrites::ALL,
                    })],
                }),
                primitive: wgpu::PrimitiveState { cull_mode: cull, ..Default::default() },
                depth_stencil,
                multisample: wgpu::MultisampleState { count: SAMPLES, ..Default::default() },
                multiview_mask: None,
                cache: None,
            })
        };
        let sides = |layout: &wgpu::PipelineLayout, f: &'static str, depth: Option<wgpu::DepthStencilState>| {
            [
                lit_pipeline(layout, ("vs_main", f), Some(wgpu::Face::Back), depth.clone()),
                lit_pipeline(layout, ("vs_main", f), None, depth),
            ]
        };
        let lit = ["fs_main", "fs_untextured"].map(|f| sides(&lit_layout, f, depth(Default::default())));
        let vertex_lit = lit_pipeline(
            &lit_layout,
            ("vs_vertex_lit", "fs_vertex_lit"),
            Some(wgpu::Face::Back),
            depth(Default::default()),
        );
        // The relit pass lands on the depths the room layer holds (the vertex position is
        // invariant): it tests them, equal passes, and writes none.
        let receivers_layout = d.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("receivers"),
            entries: &[uniform(0, wgpu::ShaderStages::FRAGMENT, false)],
        });
        let relit_layout = d.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("relit"),
            bind_group_layouts: &[
                Some(&view_layout),
                Some(&object_layout),
                Some(&material_layout),
                Some(&receivers_layout),
            ],
            immediate_size: 0,
        });
        // With the stencil, a triangle is drawn again only on the samples its own draw shows
        // in the layer: another surface whose depth ties with it where they touch (a chair's
        // foot on the rug) keeps its samples.
        let own = wgpu::StencilFaceState {
            compare: wgpu::CompareFunction::Equal,
            fail_op: wgpu::StencilOperation::Keep,
            depth_fail_op: wgpu::StencilOperation::Keep,
            pass_op: wgpu::StencilOperation::Keep,
        };
        let relit_depth = Some(wgpu::DepthStencilState {
            format: eye_depth,
            depth_write_enabled: Some(false),
            depth_compare: Some(wgpu::CompareFunction::LessEqual),
            stencil: if tagged {
                wgpu::StencilState { front: own, back: own, read_mask: 0xff, write_mask: 0 }
            } else {
                Default::default()
            },
            bias: Default::default(),
        });
        let relit = ["fs_relit", "fs_relit_untextured"].map(|f| sides(&relit_layout, f, relit_depth.clone()));
        let shadow_layout = d.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("shadow"),
            bind_group_layouts: &[Some(&shadow_view_layout), Some(&object_layout)],
            immediate_size: 0,
        });
        let shadow_culled = |cull: Option<wgpu::Face>| {
            d.create_render_pipeline(&wgpu::RenderPipelineDescriptor {
                label: Some("shadow"),
                layout: Some(&shadow_layout),
                vertex: vertex("vs_shadow"),
                fragment: None,
                primitive: wgpu::PrimitiveState { cull_mode: cull, ..Default::default() },
                depth_stencil: Some(wgpu::DepthStencilState {
                    format: DEPTH_FORMAT,
                    depth_write_enabled: Some(true),
                    depth_compare: Some(wgpu::CompareFunction::Less),
                    stencil: Default::default(),
                    bias: wgpu::DepthBiasState { constant: 2, slope_scale: 2.0, clamp: 0.0 },
                }),
                multisample: Default::default(),
                multiview_mask: None,
                cache: None,
            })
        };
        let shadow = [shadow_culled(Some(wgpu::Face::Back)), shadow_culled(None)];
        let compose_layout = d.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
            label: Some("compose"),
            entries: &[
                float_texture(0),
                float_texture(1),
                filtering_sampler(2),
                uniform(3, wgpu::ShaderStages::FRAGMENT, false),
            ],
        });
        let compose_pl = d.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("compose"),
            bind_group_layouts: &[Some(&compose_layout)],
            immediate_size: 0,
        });
        let compose = compose_pipeline(d, &compose_module, &compose_pl, COLOR_FORMAT);

        // Geometry.
        let meshes = scene.meshes.iter().map(|m| GpuMesh::upload(d, m)).collect();
        let scene_meshes = scene.meshes.clone();
        // Object uniforms at 256-byte strides.
        let mut object_bytes = vec![0u8; (scene.instances.len().max(1) as u64 * OBJECT_STRIDE) as usize];
        let mut draws = Vec::new();
        for (k, inst) in scene.instances.iter().enumerate() {
            let m = &scene.materials[inst.material];
            let u = ObjectUniform {
                model: mat(inst.transform),
                normal_matrix: mat(inst.transform.inverse().transpose()),
                base_color: m.base_color.to_array(),
                emissive_roughness: m.emissive.extend(m.roughness).to_array(),
            };
            let off = k * OBJECT_STRIDE as usize;
            object_bytes[off..off + 160].copy_from_slice(bytemuck::bytes_of(&u));
            draws.push((inst.mesh, inst.material, (k as u64 * OBJECT_STRIDE) as u32, inst.casts_shadow));
        }
        let transforms = scene.instances.iter().map(|i| i.transform).collect();
        let objects = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("objects"),
            contents: &object_bytes,
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let object_group = d.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("objects"),
            layout: &object_layout,
            entries: &[wgpu::BindGroupEntry {
                binding: 0,
                resource: wgpu::BindingResource::Buffer(wgpu::BufferBinding {
                    buffer: &objects,
                    offset: 0,
                    size: wgpu::BufferSize::new(160),
                }),
            }],
        });
        // Textures and materials.
        // Trilinear, and for the materials that ask for it (`Material::anisotropic`) 4×
        // anisotropic.
        let repeat = |anisotropy_clamp: u16| {
            d.create_sampler(&wgpu::SamplerDescriptor {
                label: Some("linear repeat"),
                address_mode_u: wgpu::AddressMode::Repeat,
                address_mode_v: wgpu::AddressMode::Repeat,
                mag_filter: wgpu::FilterMode::Linear,
                min_filter: wgpu::FilterMode::Linear,
                mipmap_filter: wgpu::MipmapFilterMode::Linear,
                anisotropy_clamp,
                ..Default::default()
            })
        };
        let (trilinear, anisotropic) = (repeat(1), repeat(4));
        // Eye images are sampled at texel centres (or halfway between two, for sbs-half):
        // plain bilinear, clamped, no anisotropy.
        let eye_sampler = d.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("eye images"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            ..Default::default()
        });
        let white = vistel_scene::Texture::white();
        let upload = |t: &vistel_scene::Texture| -> Result<wgpu::TextureView> {
            if t.width == 0 || t.height == 0 || t.rgba.len() != (t.width * t.height * 4) as usize {
                return Err(GpuError::InvalidInput(format!("texture `{}` has a bad size or data length", t.name)));
            }
            let chain = mip_chain(t);
            let tex = d.create_texture(&wgpu::TextureDescriptor {
                label: Some(&t.name),
                size: wgpu::Extent3d { width: t.width, height: t.height, depth_or_array_layers: 1 },
                mip_level_count: chain.len() as u32,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: COLOR_FORMAT,
                usage: wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST,
                view_formats: &[],
            });
            for (level, (w, h, px)) in chain.iter().enumerate() {
                ctx.queue.write_texture(
                    wgpu::TexelCopyTextureInfo {
                        texture: &tex,
                        mip_level: level as u32,
                        origin: Default::default(),
                        aspect: Default::default(),
                    },
                    px,
                    wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(w * 4), rows_per_image: Some(*h) },
                    wgpu::Extent3d { width: *w, height: *h, depth_or_array_layers: 1 },
                );
            }
            Ok(tex.create_view(&Default::default()))
        };
        let views = scene.textures.iter().map(&upload).collect::<Result<Vec<_>>>()?;
        let white_view = upload(&white)?;
        let materials = scene
            .materials
            .iter()
            .map(|m| {
                let view = m.texture.and_then(|i| views.get(i)).unwrap_or(&white_view);
                d.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some(&m.name),
                    layout: &material_layout,
                    entries: &[
                        wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(view) },
                        wgpu::BindGroupEntry {
                            binding: 1,
                            resource: wgpu::BindingResource::Sampler(if m.anisotropic {
                                &anisotropic
                            } else {
                                &trilinear
                            }),
                        },
                    ],
                })
            })
            .collect();
        // Shadow map fitted around the scene.
        let shadow_texture = |label: &'static str, usage: wgpu::TextureUsages| {
            d.create_texture(&wgpu::TextureDescriptor {
                label: Some(label),
                size: wgpu::Extent3d { width: SHADOW_SIZE, height: SHADOW_SIZE, depth_or_array_layers: 1 },
                mip_level_count: 1,
                sample_count: 1,
                dimension: wgpu::TextureDimension::D2,
                format: DEPTH_FORMAT,
                usage: wgpu::TextureUsages::RENDER_ATTACHMENT | usage,
                view_formats: &[],
            })
        };
        let shadow_map =
            shadow_texture("shadow map", wgpu::TextureUsages::TEXTURE_BINDING | wgpu::TextureUsages::COPY_DST);
        let static_shadow =
            shadow_texture("static shadow map", wgpu::TextureUsages::COPY_SRC | wgpu::TextureUsages::TEXTURE_BINDING);
        let shadow_sampler = d.create_sampler(&wgpu::SamplerDescriptor {
            label: Some("shadow"),
            mag_filter: wgpu::FilterMode::Linear,
            min_filter: wgpu::FilterMode::Linear,
            compare: Some(wgpu::CompareFunction::LessEqual),
            ..Default::default()
        });
        let (lo, hi) = scene.bounds().unwrap_or((Vec3::splat(-1.0), Vec3::splat(1.0)));
        let centre = 0.5 * (lo + hi);
        let radius = 0.5 * (hi - lo).length().max(1e-3);
        let light = CameraPose::look_at(centre + scene.lighting.key_direction * radius * 2.0, centre);
        let light_view_proj = orthographic(-radius, radius, -radius, radius, 0.01, radius * 4.0) * light.view_matrix();
        let double_sided = scene.materials.iter().map(|m| m.double_sided).collect();
        let textured = scene.materials.iter().map(|m| m.texture.is_some_and(|i| i < views.len())).collect();
        Ok(SceneRenderer {
            double_sided,
            textured,
            scene_meshes,
            eye_depth,
            lit,
            vertex_lit,
            vertex_lit_px: Some(vertex_lit::DEFAULT_MAX_PIXELS),
            shadow,
            relit,
            receivers_layout,
            layer: None,
            layer_candidate: None,
            layer_enabled: true,
            compose_by_copy: true,
            statics_generation: 0,
            shadow_texel: 2.0 * radius / SHADOW_SIZE as f32,
            compose,
            compose_for: Vec::new(),
            compose_module,
            compose_pl,
            compose_layout,
            view_layout,
            shadow_view_layout,
            meshes,
            object_group,
            materials,
            draws,
            transforms,
            shadow_map,
            static_shadow,
            static_ready: false,
            dynamic: vec![false; scene.meshes.len()],
            shadow_sampler,
            tile_depth: crate::tile_depth::TileDepth::new(d)?,
            receivers: None,
            eye_sampler,
            light_view_proj,
            scene_lighting: scene.lighting,
            targets: None,
            clear: wgpu::Color { r: 0.02, g: 0.02, b: 0.03, a: 1.0 },
        })
    }

    /// Replaces the geometry of mesh `index` of the scene (participants re-polygonized or
    /// re-skinned each frame). Rewrites its buffers in place when they are big enough, else
    /// makes bigger ones; the transfer happens with the next [`SceneRenderer::render`].
    pub fn set_mesh(&mut self, ctx: &GpuContext, index: usize, mesh: &Mesh) -> Result<()> {
        let count = self.meshes.len();
        if index >= count {
            return Err(GpuError::InvalidInput(format!("mesh {index} does not exist (the scene has {count})")));
        }
        let n = mesh.vertices.len();
        if let Some(bad) = mesh.indices.iter().find(|&&i| i as usize >= n) {
            return Err(GpuError::InvalidInput(format!("mesh {index}: index {bad} refers past its {n} vertices")));
        }
        if !mesh.indices.len().is_multiple_of(3) || u32::try_from(mesh.indices.len()).is_err() {
            return Err(GpuError::InvalidInput(format!(
                "mesh {index}: {} indices are not a whole number of triangles",
                mesh.indices.len()
            )));
        }
        self.mark_dynamic(index);
        let slot = &mut self.meshes[index];
        let vertex_bytes: &[u8] = bytemuck::cast_slice(&mesh.vertices);
        let index_bytes: &[u8] = bytemuck::cast_slice(&mesh.indices);
        if vertex_bytes.len() as u64 > slot.vertices.size() || index_bytes.len() as u64 > slot.indices.size() {
            *slot = GpuMesh::upload(&ctx.device, mesh);
        } else {
            // An empty mesh (a hidden participant) only sets the count.
            if !index_bytes.is_empty() {
                ctx.queue.write_buffer(&slot.vertices, 0, vertex_bytes);
                ctx.queue.write_buffer(&slot.indices, 0, index_bytes);
            }
            slot.count = mesh.indices.len() as u32;
            slot.indirect = None;
            slot.bounds = mesh_bounds(mesh);
        }
        slot.edge = vertex_lit::rms_edge(mesh);
        slot.caster = (mesh.vertices.iter().map(|v| Vec3::from_array(v.position)).collect(), mesh.indices.clone());
        Ok(())
    }

    /// Makes mesh `index` of the scene the GPU-made geometry in `vertices` (render vertices,
    /// three per triangle, as `extract::GpuSurface` holds them), drawn non-indexed by the
    /// indirect arguments in `draw` — the geometry never visits the CPU.
    pub fn set_gpu_mesh(&mut self, index: usize, vertices: &wgpu::Buffer, draw: &wgpu::Buffer) -> Result<()> {
        let count = self.meshes.len();
        if index >= count {
            return Err(GpuError::InvalidInput(format!("mesh {index} does not exist (the scene has {count})")));
        }
        if !vertices.usage().contains(wgpu::BufferUsages::VERTEX)
            || !draw.usage().contains(wgpu::BufferUsages::INDIRECT)
        {
            return Err(GpuError::InvalidInput("GPU mesh buffers need VERTEX and INDIRECT usage".into()));
        }
        self.mark_dynamic(index);
        let slot = &mut self.meshes[index];
        slot.vertices = vertices.clone();
        slot.indirect = Some(draw.clone());
        slot.count = 0;
        slot.bounds = None;
        slot.edge = None;
        slot.caster = (Vec::new(), Vec::new());
        Ok(())
    }

    /// Notes that mesh `index` changes from frame to frame: the static shadow map is drawn
    /// again without it, and its shadow each frame.
    fn mark_dynamic(&mut self, index: usize) {
        if let Some(d) = self.dynamic.get_mut(index)
            && !*d
        {
            *d = true;
            self.static_ready = false;
            self.statics_generation += 1;
        }
    }

    /// Composes headless frames of mono, side-by-side and top-bottom by copying the eye
    /// images into place (the default: on a software rasterizer the compose pass costs a
    /// few milliseconds a frame, a copy a fraction of one), or, turned off, by the compose
    /// shader as every other mode and every window frame are. Both give the same pixels.
    pub fn set_compose_by_copy(&mut self, on: bool) {
        self.compose_by_copy = on;
    }

    /// Turns the room layer on (the default) or off: with it, a frame whose view is the
    /// same as the last one's draws the static scene from a kept image (see
    /// [`crate::layer`]); without it, every frame draws everything.
    pub fn set_room_layer(&mut self, on: bool) {
        self.layer_enabled = on;
        if !on {
            self.layer = None;
            self.layer_candidate = None;
        }
    }

    /// Draws the replaced meshes (the participants) of untextured, single-sided materials
    /// with their colour computed at the vertices wherever their edges appear at most
    /// `max_pixels` long (the default [`vertex_lit::DEFAULT_MAX_PIXELS`]; none: always per
    /// pixel). On a software rasterizer that is most of such a mesh's cost; see
    /// [`crate::vertex_lit`].
    pub fn set_vertex_lighting(&mut self, max_pixels: Option<f32>) {
        self.vertex_lit_px = max_pixels.filter(|p| p.is_finite() && *p > 0.0);
    }

    /// Per draw, whether this frame draws it with vertex lighting: a replaced mesh of an
    /// untextured single-sided material whose edges appear at most the set length in every
    /// eye.
    fn vertex_lit_draws(&self, views: &[EyeView], w: u32, h: u32) -> Vec<bool> {
        let Some(max) = self.vertex_lit_px else { return vec![false; self.draws.len()] };
        (0..self.draws.len())
            .map(|k| {
                let (mesh, material, ..) = self.draws[k];
                let m = &self.meshes[mesh];
                let plain = self.kinds(material) == (0, 1);
                match (m.edge, m.bounds) {
                    (Some(edge), Some(b)) if plain && self.is_dynamic(k) => {
                        let world = layer::transformed(b, self.transforms[k]);
                        views.iter().all(|v| vertex_lit::edge_pixels(edge, self.transforms[k], world, v, w, h) <= max)
                    }
                    _ => false,
                }
            })
            .collect()
    }

    /// Sets the background colour (linear RGB) behind everything drawn.
    pub fn set_clear_color(&mut self, rgb: Vec3) {
        self.clear = wgpu::Color { r: rgb.x as f64, g: rgb.y as f64, b: rgb.z as f64, a: 1.0 };
    }

    fn targets(&mut self, ctx: &GpuContext, w: u32, h: u32) -> &EyeTargets {
        if self.targets.as_ref().is_none_or(|t| t.width != w || t.height != h) {
            let tex = |label, samples, format, usage| image_texture(&ctx.device, label, (w, h), samples, format, usage);
            // (Copied into from the room layer.)
            let attachment = wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_DST;
            let eye_usage = wgpu::TextureUsages::RENDER_ATTACHMENT
                | wgpu::TextureUsages::TEXTURE_BINDING
                | wgpu::TextureUsages::COPY_SRC;
            self.targets = Some(EyeTargets {
                msaa: tex("eye msaa", SAMPLES, COLOR_FORMAT, attachment),
                depth: tex("eye depth", SAMPLES, self.eye_depth, attachment),
                resolved: [tex("left eye", 1, COLOR_FORMAT, eye_usage), tex("right eye", 1, COLOR_FORMAT, eye_usage)],
                width: w,
                height: h,
            });
        }
        self.targets.as_ref().expect("just created")
    }

    fn view_uniform(&self, eye: &EyeView) -> ViewUniform {
        let l = &self.scene_lighting;
        ViewUniform {
            view_proj: mat(eye.view_projection()),
            light_view_proj: mat(self.light_view_proj),
            eye: eye.position.extend(1.0).to_array(),
            key_dir: l.key_direction.extend(0.0).to_array(),
            key_color: l.key_color.extend(0.0).to_array(),
            fill_dir: l.fill_direction.extend(0.0).to_array(),
            fill_color: l.fill_color.extend(0.0).to_array(),
            sky: l.sky_ambient.extend(0.0).to_array(),
            ground: l.ground_ambient.extend(0.0).to_array(),
        }
    }

    /// A material's pipeline indices: 1 for drawn from both sides (double-sided), and 1 for
    /// without a texture of its own (lit by the untextured entry).
    fn kinds(&self, material: usize) -> (usize, usize) {
        let flag = |v: &[bool]| usize::from(v.get(material).copied().unwrap_or(false));
        (flag(&self.double_sided), 1 - flag(&self.textured))
    }

    /// Draws the placements in `order` (in the shadow pass, `lit` none, only the shadow
    /// casters), with the pipeline each one's material needs: back faces culled or not
    /// (double-sided materials), textured or not (`lit`'s two kinds), or the vertex-lit
    /// one for the draws `vertex_lit` marks (by draw; empty: none). The draws `visible`
    /// gives a range of its index buffer are drawn by those indices instead of their
    /// mesh's ([`SceneRenderer::visible_draws`]).
    fn draw_all(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        lit: Option<&[[wgpu::RenderPipeline; 2]; 2]>,
        order: &[usize],
        vertex_lit: &[bool],
        visible: Option<(&wgpu::Buffer, &DrawRanges)>,
    ) {
        let mut bound = None;
        for (k, &(mesh, material, offset, casts)) in order.iter().map(|&k| (k, &self.draws[k])) {
            if lit.is_none() && !casts {
                continue;
            }
            let m = &self.meshes[mesh];
            if m.count == 0 && m.indirect.is_none() {
                continue;
            }
            let (sides, untextured) = self.kinds(material);
            // (The shadow pipelines do not sample textures: only the sides matter there.)
            let plain = if lit.is_some() { untextured } else { 0 };
            // (Kind 2: vertex-lit.)
            let kind = if lit.is_some() && vertex_lit.get(k).copied().unwrap_or(false) { 2 } else { plain };
            if bound != Some((sides, kind)) {
                pass.set_pipeline(match lit {
                    Some(_) if kind == 2 => &self.vertex_lit,
                    Some(lit) => &lit[plain][sides],
                    None => &self.shadow[sides],
                });
                bound = Some((sides, kind));
            }
            pass.set_bind_group(1, &self.object_group, &[offset]);
            if lit.is_some() {
                pass.set_bind_group(2, &self.materials[material], &[]);
                pass.set_stencil_reference(stencil_tag(k));
            }
            pass.set_vertex_buffer(0, m.vertices.slice(..));
            let subset = visible.and_then(|(buffer, ranges)| Some((buffer, ranges.get(k)?.clone()?)));
            match (&m.indirect, subset) {
                (Some(args), _) => pass.draw_indirect(args, 0),
                (None, Some((buffer, range))) => {
                    if !range.is_empty() {
                        pass.set_index_buffer(buffer.slice(..), wgpu::IndexFormat::Uint32);
                        pass.draw_indexed(range, 0, 0..1);
                    }
                }
                (None, None) => {
                    pass.set_index_buffer(m.indices.slice(..), wgpu::IndexFormat::Uint32);
                    pass.draw_indexed(0..m.count, 0, 0..1);
                }
            }
        }
    }

    /// Per eye, the triangles of the replaced meshes among `draws` that the room does not
    /// hide (`farthest`: the layer's tiles' farthest depths per eye; [`relit::ScreenTiles::visible`]):
    /// their indices, and per eye and draw its range of them (none for a draw whose
    /// triangles the CPU does not hold). A hidden triangle fails the depth test at every
    /// sample, so leaving it out changes nothing drawn. Also how many were left out.
    fn visible_draws(
        &self,
        views: &[EyeView],
        w: u32,
        h: u32,
        farthest: &[std::sync::Arc<[f32]>],
        draws: &[usize],
    ) -> (Vec<u32>, Vec<DrawRanges>, usize) {
        let (mut indices, mut eyes, mut hidden) = (Vec::new(), Vec::new(), 0);
        for (e, v) in views.iter().enumerate() {
            let tiles = relit::ScreenTiles::new(v.view_projection(), w, h, farthest.get(e).cloned());
            let mut ranges = vec![None; self.draws.len()];
            for &k in draws {
                let m = &self.meshes[self.draws[k].0];
                if m.indirect.is_some() || m.caster.1.len() != m.count as usize {
                    continue;
                }
                let start = indices.len();
                tiles.visible(&m.caster.0, self.transforms[k], &m.caster.1, &mut indices);
                hidden += (m.caster.1.len() - (indices.len() - start)) / 3;
                ranges[k] = Some(start as u32..indices.len() as u32);
            }
            eyes.push(ranges);
        }
        (indices, eyes, hidden)
    }

    /// Draws the relit pass's static triangles (`vertices`, by `indices`) inside each of
    /// one eye's rectangles, each with its draw's placement and material; the scissor left
    /// at the whole `w × h` image.
    fn draw_relit(
        &self,
        pass: &mut wgpu::RenderPass<'_>,
        vertices: &wgpu::Buffer,
        indices: &wgpu::Buffer,
        rects: &[ScissoredDraws],
        w: u32,
        h: u32,
    ) {
        pass.set_vertex_buffer(0, vertices.slice(..));
        pass.set_index_buffer(indices.slice(..), wgpu::IndexFormat::Uint32);
        let mut bound = None;
        for ([x, y, rw, rh], draws) in rects {
            pass.set_scissor_rect(*x, *y, *rw, *rh);
            for (k, range) in draws {
                let (_, material, offset, _) = self.draws[*k];
                let (sides, plain) = self.kinds(material);
                if bound != Some((sides, plain)) {
                    pass.set_pipeline(&self.relit[plain][sides]);
                    bound = Some((sides, plain));
                }
                pass.set_bind_group(1, &self.object_group, &[offset]);
                pass.set_bind_group(2, &self.materials[material], &[]);
                pass.set_stencil_reference(stencil_tag(*k));
                pass.draw_indexed(range.clone(), 0, 0..1);
            }
        }
        pass.set_scissor_rect(0, 0, w, h);
    }

    /// The draws front to back as seen from `eye`, by the distance to their bounds' centres
    /// (GPU-made geometry, whose bounds the CPU does not know, first: it is the participants).
    /// A software rasterizer tests depth before it shades, so what is drawn behind something
    /// already drawn costs little.
    fn front_to_back(&self, eye: Vec3) -> Vec<usize> {
        let key = |k: usize| -> f32 {
            let (mesh, ..) = self.draws[k];
            match self.meshes[mesh].bounds {
                Some((lo, hi)) => self.transforms[k].transform_point3((lo + hi) * 0.5).distance(eye),
                None => 0.0,
            }
        };
        let mut order: Vec<(f32, usize)> = (0..self.draws.len()).map(|k| (key(k), k)).collect();
        order.sort_by(|a, b| a.0.total_cmp(&b.0));
        order.into_iter().map(|(_, k)| k).collect()
    }

    /// How this frame draws the static scene: from the room layer when it holds `key`,
    /// into it first when the last frame had the same key, else directly (and `key` is
    /// remembered); directly as well when the room is to be drawn again
    /// ([`SceneRenderer::relit_region`]) over more than [`RELIT_SHARE`] of the image, or
    /// cannot be bounded. The region is worked out only for a key the layer holds or is
    /// to be built for (a moving view pays nothing for it).
    fn room_draw(&mut self, key: &LayerKey, views: &[EyeView], w: u32, h: u32) -> (RoomDraw, Option<Relit>) {
        let held = self.layer.as_ref().and_then(|l| l.key.as_ref()) == Some(key);
        let candidate = self.layer_candidate.as_ref() == Some(key);
        // (The layer's tiles' farthest depths, when it holds this view: what the room hides.)
        let farthest = self.layer.as_ref().filter(|_| held).and_then(|l| l.farthest.clone());
        let region = (held || candidate).then(|| self.relit_region(key, views, w, h, farthest.as_deref())).flatten();
        let small = region.as_ref().is_some_and(|r| r.share <= RELIT_SHARE);
        let how = if small && held {
            RoomDraw::LayerReused
        } else if small && candidate {
            RoomDraw::LayerBuilt
        } else {
            if !held {
                self.layer_candidate = Some(key.clone());
            }
            RoomDraw::Direct
        };
        (how, region)
    }

    /// Whether draw `k`'s mesh changes from frame to frame ([`SceneRenderer::set_mesh`]).
    fn is_dynamic(&self, k: usize) -> bool {
        self.dynamic.get(self.draws[k].0).copied().unwrap_or(false)
    }

    /// What the relit pass draws again this frame: the static triangles that meet the
    /// changing casters' shadow volumes ([`crate::relit`]), and the casters' boxes in
    /// shadow-map space. None when a caster's bounds are unknown (GPU-made geometry): its
    /// shadow may fall anywhere, and the frame is drawn directly.
    fn relit_region(
        &mut self,
        key: &LayerKey,
        views: &[EyeView],
        w: u32,
        h: u32,
        farthest: Option<&[std::sync::Arc<[f32]>]>,
    ) -> Option<Relit> {
        let mut casters = Vec::new();
        let mut volumes = relit::ShadowPrisms::new(self.light_view_proj);
        // The shadow filter reaches 1.5 texels from the shading point; that point is 1 cm
        // off the surface along its normal.
        let reach = 2.5;
        let margin = 0.01 + reach * self.shadow_texel;
        // The static draws with something to draw, and the changing casters' shapes.
        let mut statics = Vec::new();
        let mut shapes = Vec::new();
        for (k, &(mesh, _, _, casts)) in self.draws.iter().enumerate() {
            let m = &self.meshes[mesh];
            let model = self.transforms[k];
            let drawn = m.count > 0 || m.indirect.is_some();
            match (m.bounds, self.is_dynamic(k)) {
                (Some(_), false) if drawn => statics.push(k),
                (bounds, true) if casts && drawn => {
                    let b = bounds.filter(|_| !m.caster.0.is_empty())?;
                    casters.push(layer::transformed(b, model));
                    shapes.push((&m.caster.0[..], model, &m.caster.1[..]));
                }
                _ => {}
            }
        }
        volumes.add_all(&shapes, margin);
        drop(shapes);
        let receivers = layer::receivers(&casters, self.light_view_proj, reach / SHADOW_SIZE as f32);
        // How far on a surface through `p` (normal `n`) a pixel's centre can be from its
        // samples, in any eye: three quarters of a pixel at that distance, stretched as
        // the surface turns from the eye (to 50× at grazing).
        let pixel = |p: Vec3, n: Vec3| -> f32 {
            views
                .iter()
                .map(|v| {
                    let distance = -v.view.transform_point3(p).z;
                    let size = (2.0 / (v.projection.x_axis.x.abs() * w as f32))
                        .max(2.0 / (v.projection.y_axis.y.abs() * h as f32));
                    let facing = n.dot((p - v.position).normalize_or_zero()).abs().max(0.02);
                    0.75 * size * distance.max(0.0) / facing
                })
                .fold(0.0, f32::max)
        };
        let mut vertices = Vec::new();
        let mut pieces = Vec::new();
        let mut tiles: Vec<relit::ScreenTiles> = views
            .iter()
            .enumerate()
            .map(|(k, v)| relit::ScreenTiles::new(v.view_projection(), w, h, farthest.and_then(|f| f.get(k)).cloned()))
            .collect();
        // The static draws' triangles in the light's view and on the eyes, worked out once
        // per view.
        if self.receivers.as_ref().is_none_or(|(held, _)| held != key) {
            let all = statics
                .iter()
                .map(|&k| {
                    let (model, mesh) = (self.transforms[k], &self.scene_meshes[self.draws[k].0]);
                    (k, relit::Receivers::new(&volumes, mesh, model, pixel, &tiles))
                })
                .collect();
            self.receivers = Some((key.clone(), all));
        }
        let (_, all) = self.receivers.as_ref().expect("just made");
        // The draws in parallel, each marking tiles of its own (merged in order after).
        let picked: Vec<(usize, Vec<vistel_scene::Vertex>, Vec<relit::ScreenTiles>)> = if volumes.is_empty() {
            Vec::new()
        } else {
            use rayon::prelude::*;
            all.par_iter()
                .map(|(k, receivers)| {
                    let (mut out, mut marked) = (Vec::new(), tiles.clone());
                    volumes.select(receivers, &mut out, &mut marked);
                    (*k, out, marked)
                })
                .collect()
        };
        for (k, out, marked) in picked {
            if !out.is_empty() {
                let start = vertices.len() as u32;
                vertices.extend(out);
                pieces.push((k, start..vertices.len() as u32));
                for (t, m) in tiles.iter_mut().zip(&marked) {
                    t.merge(m);
                }
            }
        }
        // Per eye, per rectangle, the draws' triangles that may cover it.
        let mut indices = Vec::new();
        let mut eyes = Vec::new();
        let mut share = 0.0;
        for t in &tiles {
            let rects = t.rects();
            share += relit::ScreenTiles::share(&rects, w, h) / views.len().max(1) as f64;
            // Per draw, per rectangle, its triangles' vertex indices.
            let mut binned: Vec<Vec<Vec<u32>>> = pieces
                .iter()
                .map(|(k, range)| {
                    let mut lists = vec![Vec::new(); rects.len()];
                    let triangles = &vertices[range.start as usize..range.end as usize];
                    t.bin(&rects, triangles, self.transforms[*k], range.start, &mut lists);
                    lists
                })
                .collect();
            let mut eye = Vec::new();
            for (r, rect) in rects.into_iter().enumerate() {
                let mut draws = Vec::new();
                for ((k, _), lists) in pieces.iter().zip(&mut binned) {
                    let list = std::mem::take(&mut lists[r]);
                    if !list.is_empty() {
                        let start = indices.len() as u32;
                        indices.extend(list);
                        draws.push((*k, start..indices.len() as u32));
                    }
                }
                if !draws.is_empty() {
                    eye.push((rect, draws));
                }
            }
            eyes.push(eye);
        }
        Some(Relit { vertices, indices, eyes, receivers, share })
    }

    /// Records the key light's shadow map: the static casters' map (drawn again only when a
    /// mesh became dynamic) copied in, then the dynamic casters drawn over it. `queries`
    /// gets the frame's first timestamp.
    fn shadow_pass(
        &mut self,
        d: &wgpu::Device,
        enc: &mut wgpu::CommandEncoder,
        view: &wgpu::Buffer,
        queries: Option<&wgpu::QuerySet>,
    ) {
        let group = d.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("shadow view"),
            layout: &self.shadow_view_layout,
            entries: &[wgpu::BindGroupEntry { binding: 0, resource: view.as_entire_binding() }],
        });
        let (statics, dynamics): (Vec<usize>, Vec<usize>) = (0..self.draws.len()).partition(|&k| !self.is_dynamic(k));
        let mut stamp = queries.map(|q| wgpu::RenderPassTimestampWrites {
            query_set: q,
            beginning_of_pass_write_index: Some(0),
            end_of_pass_write_index: None,
        });
        let mut pass =
            |target: &wgpu::Texture, load: wgpu::LoadOp<f32>, order: &[usize], enc: &mut wgpu::CommandEncoder| {
                let view = target.create_view(&Default::default());
                let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                    label: Some("shadow"),
                    color_attachments: &[],
                    depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
                        view: &view,
                        depth_ops: Some(wgpu::Operations { load, store: wgpu::StoreOp::Store }),
                        stencil_ops: None,
                    }),
                    timestamp_writes: stamp.take(),
                    occlusion_query_set: None,
                    multiview_mask: None,
                });
                pass.set_bind_group(0, &group, &[]);
                self.draw_all(&mut pass, None, order, &[], None);
            };
        if !self.static_ready {
            pass(&self.static_shadow, wgpu::LoadOp::Clear(1.0), &statics, enc);
        }
        enc.copy_texture_to_texture(
            self.static_shadow.as_image_copy(),
            self.shadow_map.as_image_copy(),
            self.static_shadow.size(),
        );
        pass(&self.shadow_map, wgpu::LoadOp::Load, &dynamics, enc);
        self.static_ready = true;
    }

    /// Renders a frame: the shadow map, each eye the mode needs at `w × h`, and the composed
    /// output(s), read back as images (two for [`StereoMode::Separate`], else one).
    pub fn render(
        &mut self,
        ctx: &GpuContext,
        rig: &StereoRig,
        mode: StereoMode,
        w: u32,
        h: u32,
    ) -> Result<(Vec<Image>, FrameTimings)> {
        let mut timings = self.render_eyes(ctx, rig, mode, w, h)?;
        let (ow, oh) = mode.output_size(w, h);
        let d = &ctx.device;
        let t = self.targets.as_ref().expect("render_eyes made the targets");
        let start = Instant::now();
        let images = if mode == StereoMode::Separate {
            timings.compose_ms = 0.0;
            let images = vec![read_texture(ctx, &t.resolved[0], w, h)?, read_texture(ctx, &t.resolved[1], w, h)?];
            timings.readback_ms = start.elapsed().as_secs_f64() * 1e3;
            images
        } else {
            let usage =
                wgpu::TextureUsages::RENDER_ATTACHMENT | wgpu::TextureUsages::COPY_SRC | wgpu::TextureUsages::COPY_DST;
            let out = image_texture(d, "output", (ow, oh), 1, COLOR_FORMAT, usage);
            // Where each eye goes when the mode only places them, in pixels.
            let places: Option<&[(usize, u32, u32)]> = match mode {
                StereoMode::Mono => Some(&[(0, 0, 0)]),
                StereoMode::SideBySide => Some(&[(0, 0, 0), (1, w, 0)]),
                StereoMode::TopBottom => Some(&[(0, 0, 0), (1, 0, h)]),
                _ => None,
            };
            match places.filter(|_| self.compose_by_copy) {
                Some(places) => {
                    let mut enc = d.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("compose") });
                    for &(eye, x, y) in places {
                        enc.copy_texture_to_texture(
                            t.resolved[eye].as_image_copy(),
                            wgpu::TexelCopyTextureInfo {
                                texture: &out,
                                mip_level: 0,
                                origin: wgpu::Origin3d { x, y, z: 0 },
                                aspect: wgpu::TextureAspect::All,
                            },
                            wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
                        );
                    }
                    ctx.queue.submit([enc.finish()]);
                }
                None => self.compose_into(ctx, mode, &out.create_view(&Default::default()), COLOR_FORMAT, ow, oh)?,
            }
            ctx.wait()?;
            timings.compose_ms = start.elapsed().as_secs_f64() * 1e3;
            let r = Instant::now();
            let img = read_texture(ctx, &out, ow, oh)?;
            timings.readback_ms = r.elapsed().as_secs_f64() * 1e3;
            vec![img]
        };
        Ok((images, timings))
    }

    /// Renders the shadow map and each eye the mode needs at `w × h` into the renderer's
    /// eye targets, and waits for the GPU; [`SceneRenderer::compose_into`] then draws them
    /// into any target (a window's surface). Timings: `render_ms` (and `gpu_render_ms`).
    pub fn render_eyes(
        &mut self,
        ctx: &GpuContext,
        rig: &StereoRig,
        mode: StereoMode,
        w: u32,
        h: u32,
    ) -> Result<FrameTimings> {
        let max = ctx.device.limits().max_texture_dimension_2d;
        let (ow, oh) = mode.output_size(w, h);
        if w == 0 || h == 0 || ow > max || oh > max {
            return Err(GpuError::InvalidInput(format!(
                "image size {w}x{h} ({ow}x{oh} for {}) is outside 1..={max} per side on this device",
                mode.name()
            )));
        }
        let mut timings = FrameTimings::default();
        let start = Instant::now();
        let aspect = w as f32 / h as f32;
        let eyes: Vec<Eye> = if mode == StereoMode::Mono { vec![Eye::Centre] } else { vec![Eye::Left, Eye::Right] };
        let views: Vec<EyeView> = eyes.iter().map(|&e| rig.eye(e, aspect)).collect();
        let d = &ctx.device;
        let uniforms: Vec<ViewUniform> = views.iter().map(|v| self.view_uniform(v)).collect();
        let view_buffers: Vec<wgpu::Buffer> = uniforms
            .iter()
            .map(|u| {
                d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("view"),
                    contents: bytemuck::bytes_of(u),
                    usage: wgpu::BufferUsages::UNIFORM,
                })
            })
            .collect();
        let c = self.clear;
        let key = LayerKey {
            views: uniforms.iter().flat_map(|u| bytemuck::bytes_of(u).iter().copied()).collect(),
            size: (w, h),
            clear: [c.r, c.g, c.b, c.a].map(f64::to_bits),
            statics: self.statics_generation,
        };
        // Drawing the room again where the participants' shadows may fall costs about what
        // drawing it costs, per pixel (on a software rasterizer, more than half of it is
        // rasterization and depth testing): the layer pays only while that region is small.
        let region = if self.layer_enabled {
            let (how, region) = self.room_draw(&key, &views, w, h);
            timings.room = how;
            timings.relit_share = region.as_ref().map(|r| r.share);
            region
        } else {
            None
        };
        let vertex_lit = self.vertex_lit_draws(&views, w, h);
        timings.vertex_lit_draws = vertex_lit.iter().filter(|&&v| v).count();
        let queries = d.features().contains(wgpu::Features::TIMESTAMP_QUERY).then(|| {
            d.create_query_set(&wgpu::QuerySetDescriptor {
                label: Some("frame timestamps"),
                ty: wgpu::QueryType::Timestamp,
                count: 2,
            })
        });
        let mut enc = d.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("frame") });
        self.shadow_pass(d, &mut enc, &view_buffers[0], queries.as_ref());
        let view_groups = |shadow: &wgpu::Texture| -> Vec<wgpu::BindGroup> {
            let shadow_view = shadow.create_view(&Default::default());
            view_buffers
                .iter()
                .map(|b| {
                    d.create_bind_group(&wgpu::BindGroupDescriptor {
                        label: Some("view"),
                        layout: &self.view_layout,
                        entries: &[
                            wgpu::BindGroupEntry { binding: 0, resource: b.as_entire_binding() },
                            wgpu::BindGroupEntry {
                                binding: 1,
                                resource: wgpu::BindingResource::TextureView(&shadow_view),
                            },
                            wgpu::BindGroupEntry {
                                binding: 2,
                                resource: wgpu::BindingResource::Sampler(&self.shadow_sampler),
                            },
                        ],
                    })
                })
                .collect()
        };
        let frame_groups = view_groups(&self.shadow_map);
        // One order for both eyes, from between them (they are centimetres apart).
        let centre = views.iter().map(|v| v.position).sum::<Vec3>() / views.len().max(1) as f32;
        let order = self.front_to_back(centre);
        let (dynamics, statics): (Vec<usize>, Vec<usize>) = order.iter().partition(|&&k| self.is_dynamic(k));
        let mut farthest_reads: Vec<wgpu::Buffer> = Vec::new();
        if timings.room == RoomDraw::LayerBuilt {
            let static_groups = view_groups(&self.static_shadow);
            if self.layer.as_ref().is_none_or(|l| l.colour[0].width() != w || l.colour[0].height() != h) {
                self.layer = Some(RoomLayer::new(d, w, h, SAMPLES, COLOR_FORMAT, self.eye_depth));
            }
            let l = self.layer.as_ref().expect("just made");
            for (k, group) in static_groups.iter().enumerate() {
                let colour = l.colour[k].create_view(&Default::default());
                let depth = l.depth[k].create_view(&Default::default());
                let mut pass = eye_pass(&mut enc, &colour, &depth, None, Some(self.clear), None);
                pass.set_bind_group(0, group, &[]);
                self.draw_all(&mut pass, Some(&self.lit), &statics, &[], None);
            }
            // Its tiles' farthest depths, read back once the frame is done.
            farthest_reads =
                (0..static_groups.len()).map(|k| self.tile_depth.record(d, &mut enc, &l.depth[k])).collect();
            let l = self.layer.as_mut().expect("just made");
            l.key = Some(key);
            l.farthest = None;
        }
        self.targets(ctx, w, h);
        let t = self.targets.as_ref().expect("targets exist");
        let msaa_view = t.msaa.create_view(&Default::default());
        let depth_view = t.depth.create_view(&Default::default());
        let last_stamp = |k: usize| {
            queries.as_ref().filter(|_| k + 1 == frame_groups.len()).map(|q| wgpu::RenderPassTimestampWrites {
                query_set: q,
                beginning_of_pass_write_index: None,
                end_of_pass_write_index: Some(1),
            })
        };
        match (timings.room, self.layer.as_ref(), region) {
            (RoomDraw::LayerBuilt | RoomDraw::LayerReused, Some(l), Some(region)) => {
                // The participants' triangles the room hides left out, once its depths are
                // known (not in the frame that draws it).
                let visible = l.farthest.as_ref().filter(|_| timings.room == RoomDraw::LayerReused).map(|f| {
                    let (indices, eyes, hidden) = self.visible_draws(&views, w, h, f, &dynamics);
                    timings.hidden_triangles = hidden;
                    let buffer = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                        label: Some("visible triangles"),
                        contents: if indices.is_empty() { &[0u8; 4] } else { bytemuck::cast_slice(&indices) },
                        usage: wgpu::BufferUsages::INDEX,
                    });
                    (buffer, eyes)
                });
                let receivers = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                    label: Some("receivers"),
                    contents: bytemuck::bytes_of(&region.receivers),
                    usage: wgpu::BufferUsages::UNIFORM,
                });
                let triangles = (!region.indices.is_empty()).then(|| {
                    let vertices = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                        label: Some("relit triangles"),
                        contents: bytemuck::cast_slice(&region.vertices),
                        usage: wgpu::BufferUsages::VERTEX,
                    });
                    let indices = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                        label: Some("relit indices"),
                        contents: bytemuck::cast_slice(&region.indices),
                        usage: wgpu::BufferUsages::INDEX,
                    });
                    (vertices, indices)
                });
                let receivers = d.create_bind_group(&wgpu::BindGroupDescriptor {
                    label: Some("receivers"),
                    layout: &self.receivers_layout,
                    entries: &[wgpu::BindGroupEntry { binding: 0, resource: receivers.as_entire_binding() }],
                });
                for (k, group) in frame_groups.iter().enumerate() {
                    enc.copy_texture_to_texture(
                        l.colour[k].as_image_copy(),
                        t.msaa.as_image_copy(),
                        l.colour[k].size(),
                    );
                    enc.copy_texture_to_texture(l.depth[k].as_image_copy(), t.depth.as_image_copy(), l.depth[k].size());
                    let resolve = t.resolved[k].create_view(&Default::default());
                    let mut pass = eye_pass(&mut enc, &msaa_view, &depth_view, Some(&resolve), None, last_stamp(k));
                    pass.set_bind_group(0, group, &[]);
                    // The room drawn again before the participants, which then meet the room's
                    // depths as in a directly drawn frame (the room first there too).
                    pass.set_bind_group(3, &receivers, &[]);
                    if let (Some((vertices, indices)), Some(rects)) = (&triangles, region.eyes.get(k)) {
                        self.draw_relit(&mut pass, vertices, indices, rects, w, h);
                    }
                    let visible = visible.as_ref().and_then(|(b, eyes)| Some((b, eyes.get(k)?)));
                    self.draw_all(&mut pass, Some(&self.lit), &dynamics, &vertex_lit, visible);
                }
            }
            _ => {
                for (k, group) in frame_groups.iter().enumerate() {
                    let resolve = t.resolved[k].create_view(&Default::default());
                    let mut pass =
                        eye_pass(&mut enc, &msaa_view, &depth_view, Some(&resolve), Some(self.clear), last_stamp(k));
                    pass.set_bind_group(0, group, &[]);
                    // The room first, as the layer has it: where a participant touches the
                    // room (a foot on the rug) and their depths tie, the room keeps the sample
                    // in either way of drawing.
                    self.draw_all(&mut pass, Some(&self.lit), &statics, &vertex_lit, None);
                    self.draw_all(&mut pass, Some(&self.lit), &dynamics, &vertex_lit, None);
                }
            }
        }
        let stamps = queries.as_ref().map(|q| {
            let resolve = d.create_buffer(&wgpu::BufferDescriptor {
                label: Some("timestamps"),
                size: 16,
                usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            });
            let read = d.create_buffer(&wgpu::BufferDescriptor {
                label: Some("timestamps readback"),
                size: 16,
                usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            enc.resolve_query_set(q, 0..2, &resolve, 0);
            enc.copy_buffer_to_buffer(&resolve, 0, &read, 0, 16);
            read
        });
        ctx.queue.submit([enc.finish()]);
        ctx.wait()?;
        timings.render_ms = start.elapsed().as_secs_f64() * 1e3;
        if !farthest_reads.is_empty() {
            let farthest = farthest_reads
                .iter()
                .map(|b| ctx.read_buffer(b).map(|bytes| bytemuck::pod_collect_to_vec::<u8, f32>(&bytes).into()))
                .collect::<Result<Vec<_>>>()?;
            if let Some(l) = self.layer.as_mut() {
                l.farthest = Some(farthest);
            }
        }
        if let Some(read) = stamps {
            let data = ctx.read_buffer(&read)?;
            let t: &[u64] = bytemuck::cast_slice(&data);
            let period = ctx.queue.get_timestamp_period() as f64;
            if t.len() == 2 && t[1] >= t[0] {
                timings.gpu_render_ms = Some((t[1] - t[0]) as f64 * period / 1e6);
            }
        }

        Ok(timings)
    }

    /// Composes the last rendered eyes into `target` of `format` (e.g. a window's surface
    /// texture; an sRGB format keeps the colours the images have). `Separate` shows the
    /// left eye.
    pub fn compose_into(
        &mut self,
        ctx: &GpuContext,
        mode: StereoMode,
        target: &wgpu::TextureView,
        format: wgpu::TextureFormat,
        ow: u32,
        oh: u32,
    ) -> Result<()> {
        if format != COLOR_FORMAT && !self.compose_for.iter().any(|(f, _)| *f == format) {
            let p = compose_pipeline(&ctx.device, &self.compose_module, &self.compose_pl, format);
            self.compose_for.push((format, p));
        }
        let pipeline = match self.compose_for.iter().find(|(f, _)| *f == format) {
            Some((_, p)) => p,
            None => &self.compose,
        };
        let t = self.targets.as_ref().ok_or_else(|| GpuError::InvalidInput("compose before render".into()))?;
        let d = &ctx.device;
        let params = ComposeUniform { mode: mode.shader_mode(), out_width: ow, out_height: oh, pad: 0 };
        let ub = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("compose"),
            contents: bytemuck::bytes_of(&params),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let (lv, rv) = (t.resolved[0].create_view(&Default::default()), t.resolved[1].create_view(&Default::default()));
        let group = d.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("compose"),
            layout: &self.compose_layout,
            entries: &[
                wgpu::BindGroupEntry { binding: 0, resource: wgpu::BindingResource::TextureView(&lv) },
                wgpu::BindGroupEntry { binding: 1, resource: wgpu::BindingResource::TextureView(&rv) },
                wgpu::BindGroupEntry { binding: 2, resource: wgpu::BindingResource::Sampler(&self.eye_sampler) },
                wgpu::BindGroupEntry { binding: 3, resource: ub.as_entire_binding() },
            ],
        });
        let mut enc = d.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("compose") });
        {
            let mut pass = enc.begin_render_pass(&wgpu::RenderPassDescriptor {
                label: Some("compose"),
                color_attachments: &[Some(wgpu::RenderPassColorAttachment {
                    view: target,
                    depth_slice: None,
                    resolve_target: None,
                    ops: wgpu::Operations {
                        load: wgpu::LoadOp::Clear(wgpu::Color::BLACK),
                        store: wgpu::StoreOp::Store,
                    },
                })],
                depth_stencil_attachment: None,
                timestamp_writes: None,
                occlusion_query_set: None,
                multiview_mask: None,
            });
            pass.set_pipeline(pipeline);
            pass.set_bind_group(0, &group, &[]);
            pass.draw(0..3, 0..1);
        }
        ctx.queue.submit([enc.finish()]);
        Ok(())
    }
}

/// An eye's render pass into `colour` (multisampled) and `depth`: cleared to `clear` (and
/// the far plane), else both loaded; resolved into `resolve` when given (else the colour
/// is kept); the depth is kept only when there is no resolve target (the room layer).
fn eye_pass<'e>(
    enc: &'e mut wgpu::CommandEncoder,
    colour: &wgpu::TextureView,
    depth: &wgpu::TextureView,
    resolve: Option<&wgpu::TextureView>,
    clear: Option<wgpu::Color>,
    timestamp_writes: Option<wgpu::RenderPassTimestampWrites<'e>>,
) -> wgpu::RenderPass<'e> {
    let keep = if resolve.is_some() { wgpu::StoreOp::Discard } else { wgpu::StoreOp::Store };
    enc.begin_render_pass(&wgpu::RenderPassDescriptor {
        label: Some("eye"),
        color_attachments: &[Some(wgpu::RenderPassColorAttachment {
            view: colour,
            depth_slice: None,
            resolve_target: resolve,
            ops: wgpu::Operations { load: clear.map_or(wgpu::LoadOp::Load, wgpu::LoadOp::Clear), store: keep },
        })],
        depth_stencil_attachment: Some(wgpu::RenderPassDepthStencilAttachment {
            view: depth,
            depth_ops: Some(wgpu::Operations {
                load: if clear.is_some() { wgpu::LoadOp::Clear(1.0) } else { wgpu::LoadOp::Load },
                store: keep,
            }),
            stencil_ops: depth.texture().format().has_stencil_aspect().then_some(wgpu::Operations {
                load: if clear.is_some() { wgpu::LoadOp::Clear(0) } else { wgpu::LoadOp::Load },
                store: keep,
            }),
        }),
        timestamp_writes,
        occlusion_query_set: None,
        multiview_mask: None,
    })
}

/// A 2D image of `w × h` pixels at `samples` samples, one mip level (eye targets, the room
/// layer, the composed output).
pub(crate) fn image_texture(
    d: &wgpu::Device,
    label: &str,
    (w, h): (u32, u32),
    samples: u32,
    format: wgpu::TextureFormat,
    usage: wgpu::TextureUsages,
) -> wgpu::Texture {
    d.create_texture(&wgpu::TextureDescriptor {
        label: Some(label),
        size: wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
        mip_level_count: 1,
        sample_count: samples,
        dimension: wgpu::TextureDimension::D2,
        format,
        usage,
        view_formats: &[],
    })
}

/// Copies an RGBA8 texture back to the CPU, removing row padding.
fn read_texture(ctx: &GpuContext, tex: &wgpu::Texture, w: u32, h: u32) -> Result<Image> {
    let padded = (w * 4).div_ceil(256) * 256;
    let buf = ctx.device.create_buffer(&wgpu::BufferDescriptor {
        label: Some("readback"),
        size: padded as u64 * h as u64,
        usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
        mapped_at_creation: false,
    });
    let mut enc = ctx.device.create_command_encoder(&wgpu::CommandEncoderDescriptor { label: Some("readback") });
    enc.copy_texture_to_buffer(
        tex.as_image_copy(),
        wgpu::TexelCopyBufferInfo {
            buffer: &buf,
            layout: wgpu::TexelCopyBufferLayout { offset: 0, bytes_per_row: Some(padded), rows_per_image: Some(h) },
        },
        wgpu::Extent3d { width: w, height: h, depth_or_array_layers: 1 },
    );
    ctx.queue.submit([enc.finish()]);
    let data = ctx.read_buffer(&buf)?;
    let mut rgba = Vec::with_capacity((w * h * 4) as usize);
    for row in data.chunks(padded as usize).take(h as usize) {
        rgba.extend_from_slice(&row[..(w * 4) as usize]);
    }
    Ok(Image { width: w, height: h, rgba })
}
