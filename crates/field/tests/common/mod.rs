//! Shared helpers for the field tests.
#![allow(dead_code)]

use glam::DVec3;
use vistel_field::{TriMesh, shapes};

/// A bumpy closed mesh star-shaped from `centre`: radius `1 + Σ aᵢ (ω·dᵢ)²` style bumps.
pub fn bumpy(centre: DVec3, bumps: &[(DVec3, f64)], subdiv: u32) -> TriMesh {
    shapes::radial_mesh("bumpy", centre, subdiv, |w| {
        1.0 + bumps.iter().map(|(d, a)| a * w.dot(d.normalize()).powi(2)).sum::<f64>()
    })
    .expect("radial meshes are valid")
}

/// Deterministic pseudo-random numbers (SplitMix64) for sweeps outside proptest.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }
    pub fn vec(&mut self, lo: f64, hi: f64) -> DVec3 {
        DVec3::new(self.range(lo, hi), self.range(lo, hi), self.range(lo, hi))
    }
    pub fn unit(&mut self) -> DVec3 {
        loop {
            let v = self.vec(-1.0, 1.0);
            if v.length_squared() > 1e-4 && v.length_squared() <= 1.0 {
                return v.normalize();
            }
        }
    }
}

/// A random point on the surface of `mesh` (uniform triangle, uniform barycentric).
pub fn point_on(mesh: &TriMesh, rng: &mut Rng) -> DVec3 {
    let t = ((rng.next_f64() * mesh.triangles().len() as f64) as usize).min(mesh.triangles().len() - 1);
    let [a, b, c] = mesh.corners(t);
    let (mut u, mut v) = (rng.next_f64(), rng.next_f64());
    if u + v > 1.0 {
        u = 1.0 - u;
        v = 1.0 - v;
    }
    a + (b - a) * u + (c - a) * v
}

/// Central-difference gradient.
pub fn fd_gradient(f: impl Fn(DVec3) -> f64, p: DVec3, h: f64) -> DVec3 {
    DVec3::new(
        f(p + DVec3::X * h) - f(p - DVec3::X * h),
        f(p + DVec3::Y * h) - f(p - DVec3::Y * h),
        f(p + DVec3::Z * h) - f(p - DVec3::Z * h),
    ) / (2.0 * h)
}
