//! # vistel-avatar — the layered human figure
//!
//! Skeleton → muscle and skin (paper §3): the canonical skeleton's rest offsets, poses and
//! forward kinematics, motion sources (BVH now; glTF clips and procedural gestures next), and
//! the bodies built from the field core's primitives.

pub mod bake;
pub mod body;
pub mod bvh;
pub mod error;
pub mod gestures;
pub mod posed;
pub mod proportions;
pub mod skeleton;

pub use bake::{BakedBody, BakedSegment, BoxRole, FieldGrid, GridSettings, GridTexel, PlannedBox, SurfaceError};
pub use body::{BlendJoint, Body, BodyObject, Segment};
pub use bvh::{BvhClip, Retarget};
pub use error::{AvatarError, Result};
pub use gestures::Gestures;
pub use posed::PosedBody;
pub use proportions::BodyParams;
pub use skeleton::{Joint, Pose, Skeleton, canonical, parse_flex};
