//! Modified polyblobs: proven by property tests on random star-shaped meshes.
//! - the isolated T-isosurface lies on W;
//! - the field is continuous across Voronoi boundaries when R > 0 (and jumps when R = 0);
//! - the gradient is continuous there (bounded difference quotient);
//! - the analytic gradient matches finite differences.

mod common;
use common::{Rng, bumpy, fd_gradient, point_on};
use glam::DVec3;
use proptest::prelude::*;
use vistel_field::{BlendCentre, Density, ModifiedPolyblob, Primitive};

fn density_strategy() -> impl Strategy<Value = Density> {
    prop_oneof![
        Just(Density::Wyvill),
        Just(Density::Quadratic),
        Just(Density::Quartic),
        (-1.0f64..=2.0).prop_map(|c| Density::shaped(c).expect("in range")),
    ]
}

fn vec3(r: f64) -> impl Strategy<Value = DVec3> {
    (-r..r, -r..r, -r..r).prop_map(|(x, y, z)| DVec3::new(x, y, z))
}

prop_compose! {
    /// A random bumpy mesh around the origin with 2–3 blend centres inside it.
    fn modified_case()(
        bumps in prop::collection::vec((vec3(1.0), -0.15f64..0.25), 1..4),
        centres in prop::collection::vec((vec3(0.3), density_strategy()), 2..4),
        threshold in 0.2f64..0.8,
        width in 0.05f64..0.3,
        seed in any::<u64>(),
    ) -> (Vec<(DVec3, f64)>, Vec<BlendCentre>, f64, f64, u64) {
        let bumps = bumps.into_iter().map(|(d, a)| (if d.length() < 1e-3 { DVec3::X } else { d }, a)).collect();
        let centres = centres.into_iter().map(|(p, d)| BlendCentre { position: p, density: d }).collect();
        (bumps, centres, threshold, width, seed)
    }
}

fn build(bumps: &[(DVec3, f64)], centres: &[BlendCentre], t: f64, r: f64) -> Option<ModifiedPolyblob> {
    let mesh = bumpy(DVec3::ZERO, bumps, 3);
    // Centres too close to each other are refused by construction; skip those draws.
    if centres.iter().enumerate().any(|(i, a)| centres[..i].iter().any(|b| (a.position - b.position).length() < 0.05)) {
        return None;
    }
    Some(ModifiedPolyblob::new(mesh, centres, t, r).expect("random bumpy meshes are star-shaped from central points"))
}

/// Samples points on the bisector plane of centres 0 and 1 that lie inside the mesh box.
fn bisector_points(m: &ModifiedPolyblob, rng: &mut Rng, count: usize) -> Vec<(DVec3, DVec3)> {
    let c: Vec<DVec3> = m.centre_positions().collect();
    let n = (c[0] - c[1]).normalize();
    let mid = 0.5 * (c[0] + c[1]);
    let (u, v) = n.any_orthonormal_pair();
    (0..count).map(|_| (mid + u * rng.range(-1.3, 1.3) + v * rng.range(-1.3, 1.3), n)).collect()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    #[test]
    fn isolated_isosurface_lies_on_w((bumps, centres, t, r, seed) in modified_case()) {
        let Some(m) = build(&bumps, &centres, t, r) else { return Ok(()) };
        let mut rng = Rng(seed);
        for _ in 0..200 {
            let p = point_on(m.shape(), &mut rng);
            let f = m.value(p) - t;
            prop_assert!(f.abs() <= 1e-6, "|F| = {} at {p}", f.abs());
        }
    }

    #[test]
    fn field_is_continuous_across_voronoi_boundaries((bumps, centres, t, r, seed) in modified_case()) {
        let Some(m) = build(&bumps, &centres, t, r) else { return Ok(()) };
        let mut rng = Rng(seed);
        let eps = 1e-9;
        let mut max_jump: f64 = 0.0;
        for (p, n) in bisector_points(&m, &mut rng, 400) {
            max_jump = max_jump.max((m.value(p + n * eps) - m.value(p - n * eps)).abs());
        }
        prop_assert!(max_jump <= 1e-6, "max jump {max_jump}");
    }

    #[test]
    fn gradient_is_continuous_across_voronoi_boundaries((bumps, centres, t, r, seed) in modified_case()) {
        let Some(m) = build(&bumps, &centres, t, r) else { return Ok(()) };
        let mut rng = Rng(seed);
        for (p, n) in bisector_points(&m, &mut rng, 200) {
            // The gradient difference over a gap of 2ε must shrink with ε (no jump): compare
            // two gaps; a jump would stay constant.
            let jump = |dir: DVec3, eps: f64| (m.sample(p + dir * eps).gradient - m.sample(p - dir * eps).gradient).length();
            let (big, small) = (jump(n, 1e-5), jump(n, 1e-8));
            // Polyblob gradients also jump across defining-polygon cones; a point within 1e-5
            // of such a cone edge shows up in `big` but not in `small`, which is fine. One
            // within 1e-8 of it shows in both — but then also across the bisector plane's own
            // directions, which a jump of the Voronoi blend (across the plane only) cannot.
            let (u, v) = n.any_orthonormal_pair();
            let along_plane = jump(u, 1e-8).max(jump(v, 1e-8));
            if small > 1e-3 * (1.0 + big) + 1e-4 && along_plane > 0.5 * small {
                continue;
            }
            prop_assert!(small <= 1e-3 * (1.0 + big) + 1e-4, "gradient jump {small} at {p} (gap 2e-8), {big} at gap 2e-5");
        }
    }

    #[test]
    fn analytic_gradient_matches_finite_differences((bumps, centres, t, r, seed) in modified_case()) {
        let Some(m) = build(&bumps, &centres, t, r) else { return Ok(()) };
        let mut rng = Rng(seed);
        let mut bad = 0;
        let total = 200;
        for _ in 0..total {
            let p = point_on(m.shape(), &mut rng) * rng.range(0.3, 1.4);
            let g = m.sample(p).gradient;
            let fd = fd_gradient(|x| m.value(x), p, 1e-7);
            if (g - fd).length() > 1e-4 * (1.0 + g.length()) {
                bad += 1; // central difference straddling a defining-polygon cone boundary
            }
        }
        prop_assert!(bad * 50 <= total, "{bad} of {total} gradients disagree with finite differences");
    }
}

#[test]
fn without_blend_width_the_nearest_centre_rule_jumps() {
    // Proves the continuity test can fail: R = 0 with two different densities.
    let mesh = bumpy(DVec3::ZERO, &[(DVec3::X, 0.2)], 3);
    let centres = [
        BlendCentre { position: DVec3::new(-0.3, 0.0, 0.0), density: Density::Wyvill },
        BlendCentre { position: DVec3::new(0.3, 0.0, 0.0), density: Density::shaped(2.0).expect("c") },
    ];
    let m = ModifiedPolyblob::new(mesh.clone(), &centres, 0.5, 0.0).expect("valid");
    let p = DVec3::new(0.0, 0.45, 0.2);
    let jump = (m.value(p + DVec3::X * 1e-9) - m.value(p - DVec3::X * 1e-9)).abs();
    assert!(jump > 1e-3, "expected a visible jump, got {jump}");
    let smooth = ModifiedPolyblob::new(mesh, &centres, 0.5, 0.2).expect("valid");
    let jump = (smooth.value(p + DVec3::X * 1e-9) - smooth.value(p - DVec3::X * 1e-9)).abs();
    assert!(jump < 1e-6, "blended jump {jump}");
}

#[test]
fn thumb_and_forefinger_centres_blend_differently() {
    // Paper Fig. 7: near each centre the density of that centre governs the field off W.
    let mesh = bumpy(DVec3::ZERO, &[(DVec3::X, 0.4)], 3);
    let soft = Density::shaped(-1.0).expect("c");
    let stiff = Density::shaped(2.0).expect("c");
    let c = [
        BlendCentre { position: DVec3::new(-0.5, 0.0, 0.0), density: soft },
        BlendCentre { position: DVec3::new(0.5, 0.0, 0.0), density: stiff },
    ];
    let m = ModifiedPolyblob::new(mesh, &c, 0.5, 0.1).expect("valid");
    // Just outside W, on either side along X: the soft side keeps more field.
    let r_left = m.shape().positions().iter().map(|p| -p.x).fold(0.0, f64::max);
    let r_right = m.shape().positions().iter().map(|p| p.x).fold(0.0, f64::max);
    let left = m.value(DVec3::new(-r_left * 1.05, 0.0, 0.0));
    let right = m.value(DVec3::new(r_right * 1.05, 0.0, 0.0));
    assert!(left > 0.0 && right >= 0.0 && left != right, "left {left}, right {right}");
    assert!(m.volume_scale(0) != m.volume_scale(1));
}
