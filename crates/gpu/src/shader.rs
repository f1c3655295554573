//! The WGSL shader library: every file in `shaders/`, embedded at compile time, with one
//! include mechanism and naga validation.
//!
//! Include: a line `//! include "name.wgsl"` is replaced by that file's composed source
//! (each file at most once per composition, so shared code can be included from several
//! places). The directive is a WGSL comment, so files stay valid on their own whenever they
//! do not need what they include.

use crate::error::{GpuError, Result};

/// A shader file of the library.
#[derive(Debug, Clone, Copy)]
pub struct ShaderFile {
    /// File name inside `shaders/`.
    pub name: &'static str,
    /// Its source.
    pub source: &'static str,
}

/// Every shader file, in `shaders/` order. A test checks this list against the directory.
pub const SHADERS: &[ShaderFile] = &[
    ShaderFile { name: "compose.wgsl", source: include_str!("../../../shaders/compose.wgsl") },
    ShaderFile { name: "extract.wgsl", source: include_str!("../../../shaders/extract.wgsl") },
    ShaderFile { name: "field_grid.wgsl", source: include_str!("../../../shaders/field_grid.wgsl") },
    ShaderFile { name: "lit.wgsl", source: include_str!("../../../shaders/lit.wgsl") },
    ShaderFile { name: "radial_map.wgsl", source: include_str!("../../../shaders/radial_map.wgsl") },
    ShaderFile { name: "skin.wgsl", source: include_str!("../../../shaders/skin.wgsl") },
    ShaderFile { name: "tile_depth.wgsl", source: include_str!("../../../shaders/tile_depth.wgsl") },
];

const DIRECTIVE: &str = "//! include \"";

/// The source of library shader `name` with its includes resolved.
pub fn compose(name: &str) -> Result<String> {
    compose_from(SHADERS, name)
}

/// The source of `name` from `files` with its includes resolved.
pub fn compose_from(files: &[ShaderFile], name: &str) -> Result<String> {
    let mut out = String::new();
    let mut done = Vec::new();
    let mut stack = Vec::new();
    compose_into(files, name, &mut out, &mut done, &mut stack)?;
    Ok(out)
}

fn compose_into(
    files: &[ShaderFile],
    name: &str,
    out: &mut String,
    done: &mut Vec<String>,
    stack: &mut Vec<String>,
) -> Result<()> {
    if stack.iter().any(|s| s == name) {
        stack.push(name.to_string());
        return Err(GpuError::IncludeCycle(stack.join(" → ")));
    }
    if done.iter().any(|s| s == name) {
        return Ok(());
    }
    let file = files.iter().find(|s| s.name == name).ok_or_else(|| GpuError::UnknownShader(name.to_string()))?;
    stack.push(name.to_string());
    for line in file.source.lines() {
        match line.trim().strip_prefix(DIRECTIVE).and_then(|r| r.strip_suffix('"')) {
            Some(inc) => compose_into(files, inc, out, done, stack)?,
            None => {
                out.push_str(line);
                out.push('\n');
            }
        }
    }
    stack.pop();
    done.push(name.to_string());
    Ok(())
}

/// Parses and validates a composed shader with naga, returning the module.
pub fn validate(name: &str) -> Result<naga::Module> {
    let source = compose(name)?;
    let module = naga::front::wgsl::parse_str(&source)
        .map_err(|e| GpuError::InvalidShader { name: name.to_string(), message: e.emit_to_string(&source) })?;
    naga::valid::Validator::new(naga::valid::ValidationFlags::all(), naga::valid::Capabilities::all())
        .validate(&module)
        .map_err(|e| GpuError::InvalidShader { name: name.to_string(), message: e.emit_to_string(&source) })?;
    Ok(module)
}

/// Creates a wgpu shader module from a composed library shader.
pub fn module(device: &wgpu::Device, name: &str) -> Result<wgpu::ShaderModule> {
    let source = compose(name)?;
    Ok(device.create_shader_module(wgpu::ShaderModuleDescriptor {
        label: Some(name),
        source: wgpu::ShaderSource::Wgsl(source.into()),
    }))
}
