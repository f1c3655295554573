//! Typed errors of the GPU layer.

/// What can go wrong setting up or using the GPU.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    /// No adapter at all: no driver, or no backend enabled.
    #[error(
        "no GPU adapter found (backends tried: {backends}). Install a Vulkan driver: on Debian, \
         `apt-get install mesa-vulkan-drivers` gives the lavapipe software renderer; or set \
         WGPU_BACKEND to a backend your system has"
    )]
    NoAdapter {
        /// The backends that were enabled.
        backends: String,
    },
    /// `VISTEL_ADAPTER` named an adapter that does not exist.
    #[error("no adapter matches VISTEL_ADAPTER={wanted:?}; available: {available}")]
    AdapterNotFound {
        /// The requested name fragment.
        wanted: String,
        /// Adapters that exist.
        available: String,
    },
    /// wgpu could not make a surface for the window (no display server, or a display the
    /// drivers cannot present to).
    #[error(
        "cannot draw into the window: {0}. Is a display running (DISPLAY or WAYLAND_DISPLAY set)? \
         Without one, use the headless mode (--headless)"
    )]
    Surface(String),
    /// The adapter refused to create a device.
    #[error("adapter `{adapter}` could not create a device: {source}")]
    RequestDevice {
        /// Adapter name.
        adapter: String,
        /// wgpu's reason.
        #[source]
        source: wgpu::RequestDeviceError,
    },
    /// A shader file name that the library does not have.
    #[error("unknown shader `{0}` (not in shaders/ or not registered in vistel_gpu::shader::SHADERS)")]
    UnknownShader(String),
    /// An `#include` cycle.
    #[error("shader include cycle: {0}")]
    IncludeCycle(String),
    /// naga rejected a shader.
    #[error("shader `{name}` is invalid: {message}")]
    InvalidShader {
        /// Shader file name.
        name: String,
        /// naga's message, with location.
        message: String,
    },
    /// Waiting for the GPU failed or timed out.
    #[error("waiting for the GPU failed: {0}")]
    Poll(String),
    /// Mapping a read-back buffer failed.
    #[error("reading back GPU results failed: {0}")]
    Readback(String),
    /// Input the GPU stage cannot take.
    #[error("{0}")]
    InvalidInput(String),
}

/// Result alias of the GPU layer.
pub type Result<T> = std::result::Result<T, GpuError>;
