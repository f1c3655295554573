//! The GPU radial-map evaluation (`shaders/radial_map.wgsl`) against its CPU reference
//! (`vistel_field::RadialCubeMap::ratio`), on the CPU adapter (lavapipe).

use glam::{DVec3, Vec3};
use vistel_field::{Density, Polyblob, RadialCubeMap, shapes};
use vistel_gpu::{AdapterPreference, GpuContext, GpuError, RadialEvaluator};

fn context() -> GpuContext {
    match GpuContext::headless(AdapterPreference::Cpu) {
        Ok(c) => c,
        Err(e) => panic!("GPU tests need an adapter: {e}"),
    }
}

#[test]
fn gpu_matches_cpu_reference() {
    let ctx = context();
    eprintln!("adapter: {}", ctx.describe());
    let mesh =
        shapes::radial_mesh("bumpy", DVec3::new(0.1, 0.2, -0.1), 3, |d| 0.2 * (1.0 + 0.3 * d.x * d.x - 0.2 * d.y))
            .expect("mesh");
    let blob = Polyblob::new(mesh, DVec3::new(0.12, 0.18, -0.08), Density::Wyvill).expect("valid");
    let map = blob.radial_form(RadialCubeMap::DEFAULT_RESOLUTION);
    let eval = RadialEvaluator::new(&ctx).expect("pipeline");
    // Points on a lattice around the centre, offset slightly so no point sits exactly on a
    // face seam or texel edge, where the (piecewise bilinear) gradient legitimately jumps and
    // f32 and f64 may pick different sides. Values are compared everywhere, seams included.
    let c = blob.centre().as_vec3() + Vec3::new(0.00123, 0.00071, 0.00037);
    let mut pts = Vec::new();
    for i in -12..=12 {
        for j in -12..=12 {
            for k in -12..=12 {
                pts.push(c + Vec3::new(i as f32, j as f32, k as f32) * 0.021);
            }
        }
    }
    let gpu = eval.evaluate(&ctx, &map, &pts).expect("evaluates");
    assert_eq!(gpu.len(), pts.len());
    let mut max_rel = 0.0f64;
    for (p, g) in pts.iter().zip(&gpu) {
        let (r, grad) = map.ratio(p.as_dvec3());
        let scale = 1.0 + r.abs();
        max_rel = max_rel.max((g[0] as f64 - r).abs() / scale);
        let dg = (DVec3::new(g[1] as f64, g[2] as f64, g[3] as f64) - grad).length() / (1.0 + grad.length());
        assert!(dg < 1e-3, "gradient at {p}: gpu {g:?} cpu {grad}");
    }
    eprintln!("max relative ratio difference GPU vs CPU: {max_rel:.2e} over {} points", pts.len());
    assert!(max_rel < 1e-5, "GPU and CPU differ by {max_rel}");
}

#[test]
fn empty_input_and_missing_adapters_are_handled() {
    let ctx = context();
    let eval = RadialEvaluator::new(&ctx).expect("pipeline");
    let mesh = shapes::ellipsoid("e", DVec3::ZERO, DVec3::ONE, 1).expect("mesh");
    let map = RadialCubeMap::bake_mesh(&mesh, DVec3::ZERO, 4).expect("map");
    assert!(eval.evaluate(&ctx, &map, &[]).expect("empty is fine").is_empty());
    let e = GpuContext::headless_with_backends(AdapterPreference::Cpu, wgpu::Backends::empty()).unwrap_err();
    assert!(matches!(e, GpuError::NoAdapter { .. }));
    assert!(e.to_string().contains("mesa-vulkan-drivers"), "{e}");
}
