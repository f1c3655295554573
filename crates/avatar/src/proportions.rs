//! Body proportions: the canonical skeleton's rest offsets for a parametric human.

use crate::error::{AvatarError, Result};
use crate::skeleton::{Skeleton, canonical};
use glam::Vec3;
use vistel_humanoid::{ALL, BONE_COUNT, Bone, Side};

/// Parameters of the procedural human.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BodyParams {
    /// Standing height in metres (1.2 – 2.2).
    pub height: f32,
    /// Girth relative to average (0.7 – 1.5).
    pub build: f32,
    /// Shoulder width relative to average (0.8 – 1.25).
    pub shoulders: f32,
    /// Hip width relative to average (0.8 – 1.25).
    pub hips: f32,
    /// Leg length relative to average (0.85 – 1.15).
    pub legs: f32,
}

impl Default for BodyParams {
    fn default() -> Self {
        BodyParams { height: 1.70, build: 1.0, shoulders: 1.0, hips: 1.0, legs: 1.0 }
    }
}

impl BodyParams {
    /// Checks every parameter's range.
    pub fn validate(&self) -> Result<()> {
        for (name, v, min, max) in [
            ("height", self.height, 1.2, 2.2),
            ("build", self.build, 0.7, 1.5),
            ("shoulders", self.shoulders, 0.8, 1.25),
            ("hips", self.hips, 0.8, 1.25),
            ("legs", self.legs, 0.85, 1.15),
        ] {
            if !(v.is_finite() && v >= min && v <= max) {
                return Err(AvatarError::BodyParameter { name, value: v, min, max });
            }
        }
        Ok(())
    }

    /// Rest offsets (from each bone's parent joint; the hips' from the floor origin) for a
    /// T-pose facing +Z.
    pub fn offsets(&self) -> [Vec3; BONE_COUNT] {
        use Bone::*;
        let s = self.height / 1.70;
        let leg = self.legs;
        let mut o = [Vec3::ZERO; BONE_COUNT];
        let mut set = |b: Bone, v: Vec3| o[b.index()] = v * s;
        set(Hips, Vec3::new(0.0, 0.92 * leg, 0.0));
        set(Spine, Vec3::new(0.0, 0.10, 0.0));
        set(Chest, Vec3::new(0.0, 0.14, 0.0));
        set(UpperChest, Vec3::new(0.0, 0.13, 0.0));
        set(Neck, Vec3::new(0.0, 0.12, 0.0));
        set(Head, Vec3::new(0.0, 0.10, 0.0));
        set(Jaw, Vec3::new(0.0, 0.0, 0.03));
        for side in [Side::Left, Side::Right] {
            let x = if side == Side::Left { 1.0 } else { -1.0 };
            let b = |n: &str| {
                Bone::from_name(&format!("{}{n}", if side == Side::Left { "left" } else { "right" })).unwrap_or(Hips)
            };
            set(b("Eye"), Vec3::new(0.032 * x, 0.07, 0.09));
            set(b("UpperLeg"), Vec3::new(0.09 * x * self.hips, -0.05, 0.0));
            set(b("LowerLeg"), Vec3::new(0.0, -0.42 * leg, 0.0));
            set(b("Foot"), Vec3::new(0.0, -0.40 * leg, 0.0));
            set(b("Toes"), Vec3::new(0.0, -0.045, 0.13));
            set(b("Shoulder"), Vec3::new(0.03 * x, 0.10, 0.0));
            set(b("UpperArm"), Vec3::new(0.15 * x * self.shoulders, 0.0, 0.0));
            set(b("LowerArm"), Vec3::new(0.28 * x, 0.0, 0.0));
            set(b("Hand"), Vec3::new(0.25 * x, 0.0, 0.0));
            set(b("ThumbMetacarpal"), Vec3::new(0.025 * x, -0.01, 0.03));
            set(b("ThumbProximal"), Vec3::new(0.035 * x, 0.0, 0.02));
            set(b("ThumbDistal"), Vec3::new(0.03 * x, 0.0, 0.01));
            for (f, z, len) in
                [("Index", 0.03, 1.0), ("Middle", 0.01, 1.08), ("Ring", -0.01, 1.0), ("Little", -0.03, 0.8)]
            {
                set(b(&format!("{f}Proximal")), Vec3::new(0.09 * x, 0.0, z));
                set(b(&format!("{f}Intermediate")), Vec3::new(0.04 * x * len, 0.0, 0.0));
                set(b(&format!("{f}Distal")), Vec3::new(0.025 * x * len, 0.0, 0.0));
            }
        }
        o
    }

    /// The canonical skeleton with these proportions.
    pub fn skeleton(&self) -> Result<Skeleton> {
        self.validate()?;
        canonical(&self.offsets())
    }

    /// Rest direction of every bone: towards its primary child (the next joint along the
    /// limb), or along its own offset for tips.
    pub fn bone_directions(&self) -> [Vec3; BONE_COUNT] {
        let o = self.offsets();
        let mut d = [Vec3::ZERO; BONE_COUNT];
        for b in ALL {
            d[b.index()] = match primary_child(b) {
                Some(c) => o[c.index()],
                None => {
                    if b == Bone::Head {
                        Vec3::Y
                    } else {
                        o[b.index()]
                    }
                }
            };
        }
        d
    }
}

/// The child that continues a bone's chain.
pub fn primary_child(b: Bone) -> Option<Bone> {
    use Bone::*;
    match b {
        Hips => Some(Spine),
        UpperChest => Some(Neck),
        LeftHand => Some(LeftMiddleProximal),
        RightHand => Some(RightMiddleProximal),
        Head | LeftEye | RightEye | Jaw => None,
        _ => ALL.iter().copied().find(|c| c.parent() == Some(b)),
    }
}
