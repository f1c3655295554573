//! Vertex lighting for meshes whose triangles cover a few pixels.
//!
//! On a software rasterizer (llvmpipe, lavapipe's core) the fragment shader runs over whole
//! blocks of pixels, so a triangle a few pixels across pays for many more fragments than it
//! covers; the lit shader's shadow taps and highlight make such a fragment expensive. A
//! participant seen across the room is thousands of such triangles. Where a mesh's edges
//! appear no longer than a few pixels, its colour is computed at the vertices
//! (`vs_vertex_lit` in `shaders/lit.wgsl`) and interpolated: the lighting varies little
//! across a triangle that small, and the per-pixel colour is what the renderer draws for
//! everything else. [`edge_pixels`] is the test; the renderer applies it to the meshes
//! replaced each frame (the participants) with untextured, single-sided materials.

use crate::layer::{Bounds, corners, largest_scale};
use glam::{Mat4, Vec3};
use vistel_scene::{EyeView, Mesh};

/// The default longest on-screen edge, in pixels, of a mesh drawn with vertex lighting
/// (`SceneRenderer::set_vertex_lighting`): the meeting's skins at 640×360 are all under it;
/// at about 17 px (1280×720) a near figure's highlight and shadow edges soften visibly in a
/// 2× crop (docs/results.md, "Skins lit at their vertices, and the room layer with four
/// participants").
pub const DEFAULT_MAX_PIXELS: f32 = 10.0;

/// The root-mean-square length of a mesh's triangle edges (model units), or none for a
/// mesh without triangles. The mean of squares leans towards the long edges, so a mesh
/// with a few large faces among many small ones is not taken for a fine one.
pub fn rms_edge(mesh: &Mesh) -> Option<f32> {
    let p = |i: u32| mesh.vertices.get(i as usize).map(|v| Vec3::from_array(v.position));
    let (mut sum, mut n) = (0.0f64, 0u64);
    for t in mesh.indices.chunks_exact(3) {
        let (Some(a), Some(b), Some(c)) = (p(t[0]), p(t[1]), p(t[2])) else { continue };
        for (u, v) in [(a, b), (b, c), (c, a)] {
            sum += f64::from(u.distance_squared(v));
            n += 1;
        }
    }
    let rms = (sum / n as f64).sqrt() as f32;
    (n > 0 && rms.is_finite()).then_some(rms)
}

/// How long, in pixels, an edge of model length `edge` can appear in an image `w × h` of
/// `view` when it lies in `world` (the mesh's bounds placed by `model`): at the bounds'
/// nearest depth, along the image axis that magnifies more. Infinite when the bounds reach
/// the eye's plane (nothing small there).
pub fn edge_pixels(edge: f32, model: Mat4, world: Bounds, view: &EyeView, w: u32, h: u32) -> f32 {
    let scale = largest_scale(model);
    let nearest = corners(world).iter().map(|&c| -view.view.transform_point3(c).z).fold(f32::INFINITY, f32::min);
    if nearest.is_nan() || nearest <= 0.0 {
        return f32::INFINITY;
    }
    let p = view.projection;
    let per_unit = (p.x_axis.x.abs() * w as f32).max(p.y_axis.y.abs() * h as f32) * 0.5 / nearest;
    edge * scale * per_unit
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::{Vec2, Vec4};
    use vistel_scene::{MeshBuilder, frustum, perspective};

    fn square(size: f32) -> Mesh {
        let mut b = MeshBuilder::new();
        b.quad(
            Vec3::ZERO,
            Vec3::new(size, 0.0, 0.0),
            Vec3::new(size, size, 0.0),
            Vec3::new(0.0, size, 0.0),
            Vec4::ONE,
            Vec2::ONE,
        );
        b.finish()
    }

    #[test]
    fn rms_edge_of_a_square_counts_its_diagonal() {
        let m = square(2.0);
        // Two triangles: each has two sides of 2 and a diagonal of 2√2.
        let expected = ((4.0 + 4.0 + 8.0) / 3.0f32).sqrt();
        assert!((rms_edge(&m).expect("has triangles") - expected).abs() < 1e-5);
        assert_eq!(rms_edge(&Mesh::default()), None);
        let broken = Mesh { vertices: m.vertices.clone(), indices: vec![0, 1, 99] };
        assert_eq!(rms_edge(&broken), None, "a triangle referring past the vertices is skipped");
    }

    #[test]
    fn edge_pixels_matches_a_projected_edge() {
        let (w, h) = (640, 360);
        let view = EyeView {
            view: vistel_scene::CameraPose::look_at(Vec3::new(0.0, 0.0, 3.0), Vec3::ZERO).view_matrix(),
            projection: perspective(50f32.to_radians(), w as f32 / h as f32, 0.1, 50.0),
            position: Vec3::new(0.0, 0.0, 3.0),
        };
        // A 1 cm vertical edge at the origin, 3 m away.
        let a = view.project(Vec3::ZERO).expect("in front");
        let b = view.project(Vec3::new(0.0, 0.01, 0.0)).expect("in front");
        let measured = (b.y - a.y).abs() * h as f32 * 0.5;
        let flat = (Vec3::splat(-0.005), Vec3::splat(0.005) * Vec3::new(1.0, 1.0, 0.0));
        let est = edge_pixels(0.01, Mat4::IDENTITY, flat, &view, w, h);
        assert!((est - measured).abs() / measured < 0.01, "{est} px against {measured}");
        // Scaled by the model, nearer: longer; reaching the eye: unbounded.
        assert!((edge_pixels(0.01, Mat4::from_scale(Vec3::splat(2.0)), flat, &view, w, h) - 2.0 * est).abs() < 1e-3);
        let near = (Vec3::new(0.0, 0.0, 1.5), Vec3::new(0.0, 0.0, 1.5));
        assert!(edge_pixels(0.01, Mat4::IDENTITY, near, &view, w, h) > 1.9 * est);
        let behind = (Vec3::ZERO, Vec3::new(0.0, 0.0, 4.0));
        assert_eq!(edge_pixels(0.01, Mat4::IDENTITY, behind, &view, w, h), f32::INFINITY);
        // An off-axis frustum of the same vertical extent magnifies the same.
        let t = 0.1 * (25f32.to_radians()).tan();
        let aspect = w as f32 / h as f32;
        let off = EyeView { projection: frustum(-0.2 * t * aspect, 1.8 * t * aspect, -t, t, 0.1, 50.0), ..view };
        let est_off = edge_pixels(0.01, Mat4::IDENTITY, flat, &off, w, h);
        assert!((est_off - est).abs() / est < 0.05, "{est_off} px off-axis against {est}");
    }
}
