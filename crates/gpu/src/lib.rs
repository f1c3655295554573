//! # vistel-gpu — the GPU layer
//!
//! wgpu device setup (headless on lavapipe in tests and CI, with a clear error when there is
//! no adapter), the WGSL shader library in `shaders/` with its include mechanism and naga
//! validation, and the compute stages. Every stage has a CPU reference in Rust and a test
//! comparing the two.

pub mod compose_cpu;
pub mod device;
pub mod error;
pub mod extract;
pub mod field_grid;
pub mod layer;
pub mod polygonize;
pub mod radial;
pub mod reference;
pub mod relit;
pub mod render;
pub mod shader;
pub mod skin;
pub mod tile_depth;
pub mod vertex_lit;

pub use device::{AdapterPreference, GpuContext};
pub use error::{GpuError, Result};
pub use radial::{RadialEvaluator, RadialParams};
pub use render::{FrameTimings, Image, RoomDraw, SceneRenderer, StereoMode};
