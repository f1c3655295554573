//! The GPU-ready radial cube-map form: its surface error against the exact field, measured
//! per resolution. The stated default resolution keeps the surface error under 0.5% of the
//! primitive's size.

mod common;
use common::*;
use glam::DVec3;
use vistel_field::{BlendCentre, Density, ModifiedPolyblob, Polyblob, Primitive, RadialCubeMap, shapes};

const DEFAULT_RESOLUTION: usize = RadialCubeMap::DEFAULT_RESOLUTION;

/// Max and mean surface error of the map (distance along the ray between the exact surface
/// point and the map's) relative to the primitive's bounding-box diagonal.
fn surface_error(blob: &Polyblob, map: &RadialCubeMap, rng: &mut Rng, n: usize) -> (f64, f64) {
    let size = blob.volume().bounds().diagonal();
    let (mut max, mut sum) = (0.0f64, 0.0);
    for _ in 0..n {
        let q = point_on(blob.volume(), rng);
        let r_exact = (q - blob.centre()).length();
        let (ratio, _) = map.ratio(q);
        // The map puts the surface where its ratio is 1: at r_exact / ratio.
        let err = (r_exact / ratio - r_exact).abs() / size;
        max = max.max(err);
        sum += err;
    }
    (max, sum / n as f64)
}

fn arm() -> Polyblob {
    let limb = shapes::limb("forearm", 0.26, 0.04, 4).expect("limb");
    Polyblob::new(limb, DVec3::new(0.0, 0.13, 0.0), Density::Wyvill).expect("valid")
}

#[test]
fn surface_error_by_resolution_is_reported_and_the_default_is_under_half_a_percent() {
    let mut table = Vec::new();
    let mut worst = 0.0f64;
    for (name, blob) in [
        ("forearm limb (5120 tris)", arm()),
        (
            "bumpy blob (1280 tris)",
            Polyblob::new(bumpy(DVec3::ZERO, &[(DVec3::X, 0.3), (DVec3::Y, -0.2)], 3), DVec3::ZERO, Density::Wyvill)
                .expect("valid"),
        ),
    ] {
        for res in [8, 16, 24, 32, 48, 64] {
            let map = blob.radial_form(res);
            let (max, mean) = surface_error(&blob, &map, &mut Rng(41), 4000);
            table.push(format!(
                "{name:26} N={res:3}  {:7} KiB  max {:.4}%  mean {:.5}%",
                map.byte_size() / 1024,
                100.0 * max,
                100.0 * mean
            ));
            if res == DEFAULT_RESOLUTION {
                worst = worst.max(max);
            }
        }
    }
    println!("radial cube map surface error (relative to bounding-box diagonal):\n{}", table.join("\n"));
    assert!(worst < 0.005, "max surface error {:.3}% at the default N = {DEFAULT_RESOLUTION}", 100.0 * worst);
}

#[test]
fn map_gradient_matches_finite_differences_of_the_map() {
    let blob = arm();
    let map = blob.radial_form(DEFAULT_RESOLUTION);
    let mut rng = Rng(42);
    let mut bad = 0;
    for _ in 0..1000 {
        let p = blob.centre() + (point_on(blob.volume(), &mut rng) - blob.centre()) * rng.range(0.3, 1.2);
        let (_, g) = map.ratio(p);
        let fd = fd_gradient(|x| map.ratio(x).0, p, 1e-8);
        if (g - fd).length() > 1e-4 * (1.0 + g.length()) {
            bad += 1; // straddling a texel boundary
        }
    }
    assert!(bad < 20, "{bad} gradients disagree");
}

#[test]
fn modified_polyblob_radial_form_tracks_the_exact_field() {
    let mesh = bumpy(DVec3::ZERO, &[(DVec3::X, 0.5)], 4);
    let c = [
        BlendCentre { position: DVec3::new(-0.3, 0.0, 0.0), density: Density::Wyvill },
        BlendCentre { position: DVec3::new(0.3, 0.0, 0.0), density: Density::Quartic },
    ];
    let m = ModifiedPolyblob::new(mesh, &c, 0.5, 0.1).expect("valid");
    let form = m.radial_form(DEFAULT_RESOLUTION);
    assert_eq!(form.maps().len(), 2);
    let mut rng = Rng(43);
    let mut max = 0.0f64;
    for _ in 0..3000 {
        let p = point_on(m.shape(), &mut rng) * rng.range(0.5, 1.3);
        max = max.max((form.value(p) - m.value(p)).abs());
    }
    println!("max |F_map − F_exact| = {max:.2e}");
    assert!(max < 5e-3, "radial form deviates by {max}");
    // On W the map form is within the surface tolerance of the threshold.
    for _ in 0..500 {
        let p = point_on(m.shape(), &mut rng);
        assert!((form.value(p) - 0.5).abs() < 5e-3);
    }
}
