//! Reference-image comparison for image tests: a committed PNG, a tolerance on the mean and
//! the 99th percentile of the per-pixel difference, `<name>-actual.png` and
//! `<name>-diff.png` written beside the reference on a mismatch, and `VISTEL_BLESS=1` to
//! regenerate.

use crate::render::Image;
use std::path::Path;

/// Largest mean per-pixel difference (0–255 scale) accepted.
pub const MEAN_TOLERANCE: f64 = 1.5;
/// Largest 99th-percentile per-pixel difference accepted.
pub const P99_TOLERANCE: u8 = 16;

fn save(img: &Image, path: &Path) -> Result<(), String> {
    image::save_buffer(path, &img.rgba, img.width, img.height, image::ColorType::Rgba8)
        .map_err(|e| format!("writing {}: {e}", path.display()))
}

/// Per-pixel difference: the largest channel difference.
pub fn difference(a: &Image, b: &Image) -> Vec<u8> {
    a.rgba
        .chunks(4)
        .zip(b.rgba.chunks(4))
        .map(|(p, q)| (0..3).map(|k| p[k].abs_diff(q[k])).max().unwrap_or(0))
        .collect()
}

/// [`difference`] at the pixels `mask` marks only (e.g. where an object shows).
pub fn difference_where(a: &Image, b: &Image, mask: &[bool]) -> Vec<u8> {
    difference(a, b).into_iter().zip(mask).filter(|&(_, &m)| m).map(|(d, _)| d).collect()
}

/// Mean and 99th percentile of a difference.
pub fn stats(d: &[u8]) -> (f64, u8) {
    let mean = d.iter().map(|&v| v as f64).sum::<f64>() / d.len().max(1) as f64;
    let mut s = d.to_vec();
    s.sort_unstable();
    (mean, s.get((s.len() * 99 / 100).min(s.len().saturating_sub(1))).copied().unwrap_or(0))
}

/// Compares `img` with `dir/<name>.png` (or writes it under `VISTEL_BLESS`).
pub fn check(dir: &Path, name: &str, img: &Image) -> Result<(), String> {
    let path = dir.join(format!("{name}.png"));
    if std::env::var_os("VISTEL_BLESS").is_some() {
        return save(img, &path);
    }
    let actual = dir.join(format!("{name}-actual.png"));
    let reference = match image::open(&path) {
        Ok(r) => r.to_rgba8(),
        Err(e) => {
            save(img, &actual)?;
            return Err(format!(
                "missing reference {} ({e}): run with VISTEL_BLESS=1 to create it (actual image written beside it)",
                path.display()
            ));
        }
    };
    let reference = Image { width: reference.width(), height: reference.height(), rgba: reference.into_raw() };
    if (reference.width, reference.height) != (img.width, img.height) {
        save(img, &actual)?;
        return Err(format!(
            "{name}: {}x{} but the reference is {}x{}",
            img.width, img.height, reference.width, reference.height
        ));
    }
    let d = difference(&reference, img);
    let (mean, p99) = stats(&d);
    if mean > MEAN_TOLERANCE || p99 > P99_TOLERANCE {
        save(img, &actual)?;
        let rgba = d.iter().flat_map(|&v| [v.saturating_mul(8), 0, 0, 255]).collect();
        save(&Image { width: img.width, height: img.height, rgba }, &dir.join(format!("{name}-diff.png")))?;
        return Err(format!(
            "{name}: differs from its reference (mean {mean:.2}, p99 {p99}); see {name}-actual.png and {name}-diff.png in {}",
            dir.display()
        ));
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mismatches_are_reported_with_actual_and_diff_images() {
        let dir = std::env::temp_dir().join(format!("vistel-ref-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let grey = Image { width: 8, height: 8, rgba: vec![128; 256] };
        save(&grey, &dir.join("t.png")).expect("writes");
        assert!(check(&dir, "t", &grey).is_ok());
        let mut off = grey.clone();
        off.rgba.iter_mut().step_by(4).for_each(|v| *v = 200);
        let e = check(&dir, "t", &off).expect_err("differs");
        assert!(e.contains("mean"), "{e}");
        assert!(dir.join("t-actual.png").exists() && dir.join("t-diff.png").exists());
        let small = Image { width: 4, height: 4, rgba: vec![0; 64] };
        assert!(check(&dir, "t", &small).is_err());
        assert!(check(&dir, "missing", &grey).expect_err("no reference").contains("VISTEL_BLESS"));
        let _ = std::fs::remove_dir_all(&dir);
    }
}
