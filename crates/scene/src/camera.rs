//! Cameras and stereo projection: two eye cameras separated by the inter-pupillary distance,
//! with off-axis (asymmetric frustum) projection for a physical screen of known size and
//! viewer distance, or a parallel-axis mode.
//!
//! Conventions: right-handed, Y up, the camera looks along its local −Z; clip depth in
//! `[0, 1]` (wgpu).

use glam::{Mat4, Quat, Vec3, Vec4};

/// Where the viewer's head is and where it looks, in the virtual room.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CameraPose {
    /// Head (midpoint between the eyes) in world space.
    pub position: Vec3,
    /// Orientation: local −Z is the viewing direction, +Y up.
    pub orientation: Quat,
}

impl CameraPose {
    /// A pose at `eye` looking at `target` with world +Y up.
    pub fn look_at(eye: Vec3, target: Vec3) -> Self {
        let f = (target - eye).normalize_or(Vec3::NEG_Z);
        let up = if f.cross(Vec3::Y).length_squared() < 1e-8 { Vec3::Z } else { Vec3::Y };
        let right = f.cross(up).normalize();
        let true_up = right.cross(f);
        let rot = Quat::from_mat3(&glam::Mat3::from_cols(right, true_up, -f));
        CameraPose { position: eye, orientation: rot.normalize() }
    }

    /// The camera's right vector.
    pub fn right(&self) -> Vec3 {
        self.orientation * Vec3::X
    }
}

/// A physical display: what off-axis stereo needs to know.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PhysicalScreen {
    /// Visible width in metres.
    pub width: f32,
    /// Visible height in metres.
    pub height: f32,
    /// Distance from the viewer's eyes to the screen plane, metres.
    pub viewer_distance: f32,
}

impl PhysicalScreen {
    /// VISTEL's 70-inch 16:9 display viewed from 2 m.
    pub const VISTEL_70_INCH: PhysicalScreen = PhysicalScreen { width: 1.55, height: 0.87, viewer_distance: 2.0 };

    /// A screen of the given width whose height follows the image aspect ratio.
    pub fn with_aspect(width: f32, aspect: f32, viewer_distance: f32) -> Self {
        PhysicalScreen { width, height: width / aspect.max(1e-6), viewer_distance }
    }
}

/// How the two eye projections are made.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StereoProjection {
    /// Asymmetric frusta through the edges of a physical screen: zero parallax at the screen.
    OffAxis(PhysicalScreen),
    /// Parallel eye axes with symmetric frusta of the given vertical field of view (radians):
    /// zero parallax at infinity.
    Parallel {
        /// Vertical field of view in radians.
        fov_y: f32,
    },
}

/// Which eye.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Eye {
    /// The left eye (at −IPD/2 along the camera's right vector).
    Left,
    /// The right eye.
    Right,
    /// The midpoint (mono rendering).
    Centre,
}

impl Eye {
    fn offset(self) -> f32 {
        match self {
            Eye::Left => -0.5,
            Eye::Right => 0.5,
            Eye::Centre => 0.0,
        }
    }
}

/// A stereo camera rig.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StereoRig {
    /// The head pose.
    pub pose: CameraPose,
    /// Inter-pupillary distance in metres (adult mean ≈ 0.063).
    pub ipd: f32,
    /// Projection mode.
    pub projection: StereoProjection,
    /// Near plane distance.
    pub near: f32,
    /// Far plane distance.
    pub far: f32,
}

/// View and projection matrices of one eye.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EyeView {
    /// World → eye.
    pub view: Mat4,
    /// Eye → clip.
    pub projection: Mat4,
    /// Eye position in world space.
    pub position: Vec3,
}

impl EyeView {
    /// `projection · view`.
    pub fn view_projection(&self) -> Mat4 {
        self.projection * self.view
    }

    /// Normalised device coordinates of a world point (`None` behind the eye).
    pub fn project(&self, p: Vec3) -> Option<Vec3> {
        let c = self.view_projection() * Vec4::from((p, 1.0));
        (c.w > 0.0).then(|| c.truncate() / c.w)
    }
}

/// An off-axis perspective projection (right-handed, depth 0..1) from the frustum's extents
/// on the near plane.
pub fn frustum(left: f32, right: f32, bottom: f32, top: f32, near: f32, far: f32) -> Mat4 {
    let r = far / (near - far);
    Mat4::from_cols(
        Vec4::new(2.0 * near / (right - left), 0.0, 0.0, 0.0),
        Vec4::new(0.0, 2.0 * near / (top - bottom), 0.0, 0.0),
        Vec4::new((right + left) / (right - left), (top + bottom) / (top - bottom), r, -1.0),
        Vec4::new(0.0, 0.0, r * near, 0.0),
    )
}

/// An orthographic projection (right-handed, depth 0..1).
pub fn orthographic(left: f32, right: f32, bottom: f32, top: f32, near: f32, far: f32) -> Mat4 {
    Mat4::from_cols(
        Vec4::new(2.0 / (right - left), 0.0, 0.0, 0.0),
        Vec4::new(0.0, 2.0 / (top - bottom), 0.0, 0.0),
        Vec4::new(0.0, 0.0, 1.0 / (near - far), 0.0),
        Vec4::new(-(right + left) / (right - left), -(top + bottom) / (top - bottom), near / (near - far), 1.0),
    )
}

impl CameraPose {
    /// World → camera matrix.
    pub fn view_matrix(&self) -> Mat4 {
        Mat4::from_rotation_translation(self.orientation, self.position).inverse()
    }
}

/// A symmetric perspective projection (right-handed, depth 0..1).
pub fn perspective(fov_y: f32, aspect: f32, near: f32, far: f32) -> Mat4 {
    let t = near * (0.5 * fov_y).tan();
    frustum(-t * aspect, t * aspect, -t, t, near, far)
}

impl StereoRig {
    /// The view of one eye for an image of the given aspect ratio (width / height; used by
    /// the parallel mode, while the off-axis mode follows the screen).
    pub fn eye(&self, eye: Eye, aspect: f32) -> EyeView {
        let shift = eye.offset() * self.ipd;
        let position = self.pose.position + self.pose.right() * shift;
        let view = Mat4::from_rotation_translation(self.pose.orientation, position).inverse();
        let (n, f) = (self.near, self.far);
        let projection = match self.projection {
            StereoProjection::Parallel { fov_y } => perspective(fov_y, aspect, n, f),
            StereoProjection::OffAxis(s) => {
                // Screen edges relative to this eye, scaled onto the near plane.
                let k = n / s.viewer_distance;
                frustum(
                    (-0.5 * s.width - shift) * k,
                    (0.5 * s.width - shift) * k,
                    -0.5 * s.height * k,
                    0.5 * s.height * k,
                    n,
                    f,
                )
            }
        };
        EyeView { view, projection, position }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn rig(projection: StereoProjection) -> StereoRig {
        StereoRig {
            pose: CameraPose::look_at(Vec3::new(0.0, 1.2, 3.0), Vec3::new(0.0, 1.2, 0.0)),
            ipd: 0.064,
            projection,
            near: 0.05,
            far: 50.0,
        }
    }

    #[test]
    fn off_axis_disparity_follows_the_screen_geometry() {
        let s = PhysicalScreen::VISTEL_70_INCH;
        let r = rig(StereoProjection::OffAxis(s));
        let (l, rt) = (r.eye(Eye::Left, 16.0 / 9.0), r.eye(Eye::Right, 16.0 / 9.0));
        for d in [1.0f32, 2.0, 4.0, 10.0] {
            let p = Vec3::new(0.0, 1.2, 3.0 - d);
            let (pl, pr) = (l.project(p).expect("in front"), rt.project(p).expect("in front"));
            // Physical disparity on the screen (metres): ipd · (1 − D/d).
            let disparity = (pr.x - pl.x) * 0.5 * s.width;
            let expected = r.ipd * (1.0 - s.viewer_distance / d);
            assert!((disparity - expected).abs() < 1e-5, "d = {d}: {disparity} vs {expected}");
            assert!((pl.y - pr.y).abs() < 1e-6, "no vertical disparity");
        }
    }

    #[test]
    fn parallel_axes_converge_at_infinity() {
        let r = rig(StereoProjection::Parallel { fov_y: 0.8 });
        let (l, rt) = (r.eye(Eye::Left, 1.5), r.eye(Eye::Right, 1.5));
        let far = Vec3::new(0.0, 1.2, -1000.0);
        assert!((l.project(far).expect("f").x - rt.project(far).expect("f").x).abs() < 1e-3);
        let near = Vec3::new(0.0, 1.2, 1.0);
        assert!(l.project(near).expect("n").x > rt.project(near).expect("n").x);
    }

    #[test]
    fn frustum_maps_near_corners_and_depth_range() {
        let m = frustum(-0.1, 0.3, -0.2, 0.1, 0.5, 10.0);
        let ndc = |p: Vec3| {
            let c = m * Vec4::from((p, 1.0));
            c.truncate() / c.w
        };
        let a = ndc(Vec3::new(-0.1, -0.2, -0.5));
        assert!((a - Vec3::new(-1.0, -1.0, 0.0)).length() < 1e-5, "{a}");
        let b = ndc(Vec3::new(0.3 * 20.0, 0.1 * 20.0, -10.0));
        assert!((b - Vec3::new(1.0, 1.0, 1.0)).length() < 1e-4, "{b}");
    }

    #[test]
    fn look_at_faces_the_target() {
        let p = CameraPose::look_at(Vec3::new(1.0, 2.0, 3.0), Vec3::ZERO);
        let f = p.orientation * Vec3::NEG_Z;
        assert!((f - (-Vec3::new(1.0, 2.0, 3.0)).normalize()).length() < 1e-5);
    }
}
