// Composes the two eye images into the output frame for a stereo display.
// Modes (Rust twin: vistel_gpu::render::StereoMode as u32):
// 0 left eye only (mono), 1 side-by-side full width, 2 side-by-side half width (squeezed),
// 3 top-bottom, 4 red-cyan anaglyph (Dubois least-squares matrices), 5 row-interleaved.

// Rust twin: vistel_gpu::render::ComposeUniform (16 bytes).
struct Compose {
    mode: u32,
    out_width: u32,
    out_height: u32,
    _pad: u32,
}

@group(0) @binding(0) var left_eye: texture_2d<f32>;
@group(0) @binding(1) var right_eye: texture_2d<f32>;
@group(0) @binding(2) var eye_sampler: sampler;
@group(0) @binding(3) var<uniform> params: Compose;

struct FullscreenOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) uv: vec2<f32>,
}

@vertex
fn vs_fullscreen(@builtin(vertex_index) i: u32) -> FullscreenOut {
    let uv = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u));
    var out: FullscreenOut;
    out.clip = vec4<f32>(uv.x * 2.0 - 1.0, 1.0 - uv.y * 2.0, 0.0, 1.0);
    out.uv = uv;
    return out;
}

// Dubois red-cyan matrices (rows act on linear RGB).
fn dubois(l: vec3<f32>, r: vec3<f32>) -> vec3<f32> {
    let red = dot(vec3<f32>(0.456, 0.500, 0.176), l) + dot(vec3<f32>(-0.043, -0.088, -0.002), r);
    let green = dot(vec3<f32>(-0.040, -0.038, -0.016), l) + dot(vec3<f32>(0.378, 0.734, -0.018), r);
    let blue = dot(vec3<f32>(-0.015, -0.021, -0.005), l) + dot(vec3<f32>(-0.072, -0.113, 1.226), r);
    return clamp(vec3<f32>(red, green, blue), vec3<f32>(0.0), vec3<f32>(1.0));
}

@fragment
fn fs_compose(in: FullscreenOut) -> @location(0) vec4<f32> {
    let uv = in.uv;
    switch params.mode {
        case 1u, 2u: {
            if uv.x < 0.5 {
                return textureSampleLevel(left_eye, eye_sampler, vec2<f32>(uv.x * 2.0, uv.y), 0.0);
            }
            return textureSampleLevel(right_eye, eye_sampler, vec2<f32>(uv.x * 2.0 - 1.0, uv.y), 0.0);
        }
        case 3u: {
            if uv.y < 0.5 {
                return textureSampleLevel(left_eye, eye_sampler, vec2<f32>(uv.x, uv.y * 2.0), 0.0);
            }
            return textureSampleLevel(right_eye, eye_sampler, vec2<f32>(uv.x, uv.y * 2.0 - 1.0), 0.0);
        }
        case 4u: {
            let l = textureSampleLevel(left_eye, eye_sampler, uv, 0.0).rgb;
            let r = textureSampleLevel(right_eye, eye_sampler, uv, 0.0).rgb;
            return vec4<f32>(dubois(l, r), 1.0);
        }
        case 5u: {
            let row = u32(floor(in.clip.y));
            if (row & 1u) == 0u {
                return textureSampleLevel(left_eye, eye_sampler, uv, 0.0);
            }
            return textureSampleLevel(right_eye, eye_sampler, uv, 0.0);
        }
        default: {
            return textureSampleLevel(left_eye, eye_sampler, uv, 0.0);
        }
    }
}
