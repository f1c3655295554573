//! Level of detail by projected size: a participant whose grid cell would span only a few
//! pixels on screen is polygonized at a coarser cell. The model makes that cheap — the same
//! retained faces and baked joint grids serve every cell; only the regions' layout is made
//! per cell (`vistel_polygonize::Layout`) — and the polygonization gets cheaper with it
//! (about 0.6× of the work at 1.5 cells, 0.35× at 2 cells, on the meeting's poses).

use glam::{Quat, Vec3};
use vistel_avatar::{Body, Pose};
use vistel_scene::{EyeView, StereoRig};

/// The cells of the levels of detail, as multiples of the finest (level 0).
pub const STEPS: [f64; 3] = [1.0, 1.5, 2.0];

/// The cell of level `level` for a finest cell `cell` (the finest past the last level).
pub fn cell_of(cell: f64, level: usize) -> f64 {
    cell * STEPS.get(level).copied().unwrap_or(1.0)
}

/// The largest a participant's cell may appear (pixels) before a finer level is used, by
/// default in the window and the headless demo: at 8 pixels the coarser skins look as the
/// finest do at a meeting's distances (the skins' normals come from the field, smooth at any
/// cell; compared by eye on `vistel render --lod`).
pub const DEFAULT_MAX_PIXELS: f32 = 8.0;

/// A command line's vertex lighting: the longest a skin's edges may appear (pixels) for it to
/// be lit at its vertices, none for per-pixel lighting always.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VertexLighting(pub Option<f32>);

impl Default for VertexLighting {
    /// The renderer's default limit.
    fn default() -> Self {
        VertexLighting(Some(vistel_gpu::vertex_lit::DEFAULT_MAX_PIXELS))
    }
}

impl std::fmt::Display for VertexLighting {
    /// As the command line takes it (`off`, or the pixels).
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.0 {
            Some(px) => write!(f, "{px}"),
            None => f.write_str("off"),
        }
    }
}

/// Parses a command line's vertex lighting (`--vertex-lighting`): `off`, or the longest a
/// live skin's edges may appear (0.5 to 100 pixels) for it to be lit at its vertices
/// (`vistel_gpu::SceneRenderer::set_vertex_lighting`).
pub fn parse_vertex_lighting(s: &str) -> Result<VertexLighting, String> {
    if s == "off" {
        return Ok(VertexLighting(None));
    }
    parse_max_pixels(s)
        .map(|px| VertexLighting(Some(px)))
        .map_err(|_| format!("`{s}`: give `off` or the longest a lit-at-vertices edge may appear, 0.5 to 100 pixels"))
}

/// Parses a command line's largest projected cell (`--lod`): 0.5 to 100 pixels.
pub fn parse_max_pixels(s: &str) -> Result<f32, String> {
    match s.parse::<f32>() {
        Ok(px) if px.is_finite() && (0.5..=100.0).contains(&px) => Ok(px),
        _ => Err(format!("`{s}`: give the largest a cell may appear on screen, 0.5 to 100 pixels")),
    }
}

/// Where the participants are seen from, for choosing their levels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LodView {
    /// The eye (the left one of a stereo pair: both see a participant at about one size).
    pub eye: EyeView,
    /// Height of the eye's image in pixels.
    pub height: u32,
    /// The largest a cell may appear, in pixels.
    pub max_pixels: f32,
}

impl LodView {
    /// The view of `rig`'s left eye on an image of `width`×`height` pixels.
    pub fn of_rig(rig: &StereoRig, width: u32, height: u32, max_pixels: f32) -> Self {
        let aspect = width.max(1) as f32 / height.max(1) as f32;
        LodView { eye: rig.eye(vistel_scene::Eye::Left, aspect), height, max_pixels }
    }

    /// How many pixels a metre spans at `at` (`None` behind the eye or at it).
    pub fn pixels_per_metre(&self, at: Vec3) -> Option<f32> {
        let depth = -(self.eye.view * at.extend(1.0)).z;
        let focal = self.eye.projection.y_axis.y * 0.5 * self.height as f32;
        (depth > 1e-3 && focal.is_finite()).then(|| focal / depth)
    }

    /// The level (index into [`STEPS`]) for a participant at `at` whose finest cell is `cell`:
    /// the coarsest whose cell appears no larger than [`LodView::max_pixels`], the finest
    /// where even that appears larger; the coarsest for one behind the eye.
    pub fn level(&self, cell: f64, at: Vec3) -> usize {
        let Some(ppm) = self.pixels_per_metre(at) else { return STEPS.len() - 1 };
        STEPS.iter().rposition(|&s| (cell * s) as f32 * ppm <= self.max_pixels).unwrap_or(0)
    }
}

/// How far past [`LodView::max_pixels`] (either way, as a factor) a participant keeps the
/// level it had, so that one seen at about the limit does not switch every frame.
pub const HYSTERESIS: f32 = 1.15;

impl LodView {
    /// [`LodView::level`] for a participant that had level `previous`: kept while its cell
    /// appears within [`HYSTERESIS`] of the limit either way, else the nearest level that
    /// does.
    pub fn level_after(&self, cell: f64, at: Vec3, previous: Option<usize>) -> usize {
        let Some(previous) = previous else { return self.level(cell, at) };
        let with = |max_pixels: f32| LodView { max_pixels, ..*self }.level(cell, at);
        let (low, high) = (with(self.max_pixels / HYSTERESIS), with(self.max_pixels * HYSTERESIS));
        previous.clamp(low, high.max(low))
    }
}

/// Where a posed participant is, for its projected size: the middle of the trunk.
pub fn participant_centre(body: &Body, pose: &Pose) -> Vec3 {
    let hips = body.skeleton.joints().first().map_or(Vec3::ZERO, |j| j.offset);
    let rotation = if pose.root_rotation.is_finite() { pose.root_rotation.normalize() } else { Quat::IDENTITY };
    let root = if pose.root_position.is_finite() { pose.root_position } else { Vec3::ZERO };
    root + rotation * (hips + Vec3::Y * 0.25)
}

#[cfg(test)]
mod tests {
    use super::*;
    use vistel_scene::{CameraPose, StereoProjection};

    fn view(max_pixels: f32) -> LodView {
        let rig = StereoRig {
            pose: CameraPose::look_at(Vec3::new(0.0, 1.2, 0.0), Vec3::new(0.0, 1.2, -1.0)),
            ipd: 0.063,
            projection: StereoProjection::Parallel { fov_y: 50f32.to_radians() },
            near: 0.05,
            far: 50.0,
        };
        LodView::of_rig(&rig, 640, 360, max_pixels)
    }

    #[test]
    fn projected_cell_limits_are_numbers_of_pixels() {
        assert_eq!(parse_max_pixels("6"), Ok(6.0));
        for bad in ["0", "-3", "NaN", "inf", "101", "six", ""] {
            assert!(parse_max_pixels(bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn a_metre_spans_half_the_pixels_at_twice_the_distance() {
        let v = view(6.0);
        let near = v.pixels_per_metre(Vec3::new(0.0, 1.2, -2.0)).expect("in front");
        let far = v.pixels_per_metre(Vec3::new(0.3, 1.0, -4.0)).expect("in front");
        assert!((near / far - 2.0).abs() < 1e-3, "{near} {far}");
        // 50° over 360 pixels: at 2 m the view is 1.87 m tall.
        assert!((near - 360.0 / (2.0 * 2.0 * 25f32.to_radians().tan())).abs() < 0.5, "{near}");
        assert_eq!(v.pixels_per_metre(Vec3::new(0.0, 1.2, 1.0)), None, "behind the eye");
    }

    #[test]
    fn farther_participants_get_coarser_cells_and_none_is_coarser_than_the_last_step() {
        let v = view(6.0);
        let levels: Vec<usize> =
            [0.5f32, 1.5, 2.5, 3.5, 6.0, 40.0].iter().map(|&d| v.level(0.02, Vec3::new(0.0, 1.2, -d))).collect();
        assert!(levels.windows(2).all(|w| w[0] <= w[1]), "{levels:?}");
        assert_eq!(levels[0], 0);
        assert_eq!(*levels.last().expect("some"), STEPS.len() - 1);
        assert_eq!(v.level(0.02, Vec3::new(0.0, 1.2, 3.0)), STEPS.len() - 1, "behind: coarsest");
        // The level's cell appears no larger than asked, unless it is the finest.
        for d in [1.0f32, 2.0, 3.0, 5.0] {
            let at = Vec3::new(0.0, 1.2, -d);
            let l = v.level(0.02, at);
            let px = (0.02 * STEPS[l]) as f32 * v.pixels_per_metre(at).expect("in front");
            assert!(l == 0 || px <= 6.0, "{d} m: level {l}, {px} px");
        }
        // A larger allowance coarsens sooner.
        assert!(view(12.0).level(0.02, Vec3::new(0.0, 1.2, -2.0)) >= v.level(0.02, Vec3::new(0.0, 1.2, -2.0)));
    }

    #[test]
    fn a_participant_near_a_limit_keeps_its_level() {
        let v = view(6.0);
        let at = |d: f32| Vec3::new(0.0, 1.2, -d);
        // Find the distance where the level first turns coarser, walking away.
        let mut d = 1.0;
        while v.level(0.02, at(d)) == v.level(0.02, at(1.0)) {
            d += 0.01;
        }
        let (fine, coarse) = (v.level(0.02, at(d - 0.01)), v.level(0.02, at(d)));
        assert!(coarse > fine);
        // Just either side of the limit, each keeps what it had.
        assert_eq!(v.level_after(0.02, at(d + 0.05), Some(fine)), fine);
        assert_eq!(v.level_after(0.02, at(d - 0.05), Some(coarse)), coarse);
        // Well past it, each leaves its level for one the limit allows; without a past, the
        // plain level.
        let farther = v.level_after(0.02, at(d * 1.5), Some(fine));
        assert!(farther > fine && farther <= v.level(0.02, at(d * 1.5)), "{farther}");
        let nearer = v.level_after(0.02, at(d * 0.6), Some(coarse));
        assert!(nearer < coarse && nearer >= v.level(0.02, at(d * 0.6)), "{nearer}");
        assert_eq!(v.level_after(0.02, at(d), None), coarse);
        assert!(v.level_after(0.02, at(d), Some(99)) < STEPS.len());
    }

    #[test]
    fn a_participants_centre_follows_the_root_and_survives_bad_poses() {
        let body = Body::procedural(vistel_avatar::BodyParams::default()).expect("builds");
        let mut pose = Pose::rest(Vec3::new(1.0, 0.0, -2.0));
        let c = participant_centre(&body, &pose);
        assert!((c.x - 1.0).abs() < 0.05 && (c.z + 2.0).abs() < 0.05 && c.y > 1.0 && c.y < 1.4, "{c}");
        pose.root_position = Vec3::NAN;
        pose.root_rotation = Quat::from_xyzw(f32::NAN, 0.0, 0.0, 1.0);
        assert!(participant_centre(&body, &pose).is_finite());
    }
}
