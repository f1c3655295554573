//! # vistel-avatar — the layered human figure
//!
//! Skeleton → muscle and skin (paper §3): the canonical skeleton's rest offsets, poses and
//! forward kinematics, motion sources (BVH, glTF clips, procedural gestures), and the bodies
//! built from the field core's primitives (the procedural human, imported glTF figures).

pub mod bake;
pub mod body;
pub mod bvh;
pub mod error;
pub mod gestures;
pub mod gltf_clip;
pub mod gltf_skin;
pub mod import;
pub mod layers;
pub mod parts;
pub mod posed;
pub mod proportions;
pub mod skeleton;

pub use bake::{BakedBody, BakedSegment, BoxRole, FieldGrid, GridSettings, GridTexel, PlannedBox, SurfaceError};
pub use body::{BlendJoint, Blending, Body, BodyObject, BodySkin, Segment, Wrinkle};
pub use bvh::{BvhClip, Retarget};
pub use error::{AvatarError, Result};
pub use gestures::Gestures;
pub use gltf_clip::GltfClip;
pub use gltf_skin::SkinnedFigure;
pub use import::{GltfRig, ImportReport, ImportedBody, PartReport, Repair};
pub use layers::{Actuation, Layer, LayerKind};
pub use posed::PosedBody;
pub use proportions::BodyParams;
pub use skeleton::{Joint, Pose, Skeleton, canonical, parse_flex};
