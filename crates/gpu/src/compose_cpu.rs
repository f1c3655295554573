//! CPU reference of the stereo composition in `shaders/compose.wgsl`.

use crate::render::{Image, StereoMode};

fn to_linear(c: u8) -> f32 {
    let c = c as f32 / 255.0;
    if c <= 0.04045 { c / 12.92 } else { ((c + 0.055) / 1.055).powf(2.4) }
}

fn to_srgb(c: f32) -> u8 {
    let c = c.clamp(0.0, 1.0);
    let s = if c <= 0.003_130_8 { 12.92 * c } else { 1.055 * c.powf(1.0 / 2.4) - 0.055 };
    (s * 255.0).round() as u8
}

fn texel(img: &Image, x: u32, y: u32) -> [f32; 3] {
    let i = ((y.min(img.height - 1) * img.width + x.min(img.width - 1)) * 4) as usize;
    [to_linear(img.rgba[i]), to_linear(img.rgba[i + 1]), to_linear(img.rgba[i + 2])]
}

/// Composes two eye images as the GPU does (linear-light filtering and matrices).
/// Both eyes must have the same size; `Mono` and `Separate` return the left image.
pub fn compose(mode: StereoMode, left: &Image, right: &Image) -> Image {
    let (w, h) = (left.width, left.height);
    let (ow, oh) = mode.output_size(w, h);
    let mut rgba = Vec::with_capacity((ow * oh * 4) as usize);
    for y in 0..oh {
        for x in 0..ow {
            let c = match mode {
                StereoMode::SideBySide => {
                    if x < w {
                        texel(left, x, y)
                    } else {
                        texel(right, x - w, y)
                    }
                }
                StereoMode::TopBottom => {
                    if y < h {
                        texel(left, x, y)
                    } else {
                        texel(right, x, y - h)
                    }
                }
                StereoMode::SideBySideHalf => {
                    let (img, sx) = if x < w / 2 { (left, 2 * x) } else { (right, 2 * (x - w / 2)) };
                    let (a, b) = (texel(img, sx, y), texel(img, sx + 1, y));
                    [0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), 0.5 * (a[2] + b[2])]
                }
                StereoMode::Anaglyph => {
                    let (l, r) = (texel(left, x, y), texel(right, x, y));
                    let dot = |m: [f32; 3], v: [f32; 3]| m[0] * v[0] + m[1] * v[1] + m[2] * v[2];
                    [
                        dot([0.456, 0.500, 0.176], l) + dot([-0.043, -0.088, -0.002], r),
                        dot([-0.040, -0.038, -0.016], l) + dot([0.378, 0.734, -0.018], r),
                        dot([-0.015, -0.021, -0.005], l) + dot([-0.072, -0.113, 1.226], r),
                    ]
                }
                StereoMode::Interleaved => {
                    if y % 2 == 0 {
                        texel(left, x, y)
                    } else {
                        texel(right, x, y)
                    }
                }
                StereoMode::Mono | StereoMode::Separate => texel(left, x, y),
            };
            rgba.extend([to_srgb(c[0]), to_srgb(c[1]), to_srgb(c[2]), 255]);
        }
    }
    Image { width: ow, height: oh, rgba }
}
