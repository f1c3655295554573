//! # vistel-field — the implicit muscle-and-skin layer
//!
//! The primitives of Singh, Ohya and Kishino (1994): polyblobs (closed meshes used as
//! implicit primitives), modified polyblobs (a wanted isolated shape `W` with several blend
//! centres), analytic offset surfaces and superellipsoids, implicit objects that blend,
//! muscles that contract ([`Stretched`]), and contact between objects that do not (Gascuel
//! 1993). Along a ray every polyblob field is piecewise polynomial, which gives the exact ray
//! intersection of the paper's §4. A radial
//! cube-map form ([`RadialCubeMap`]) lets a GPU evaluate the same fields without a BVH.
//!
//! Conventions: `f64` throughout (`glam::DVec3`), metres, inside where `F > 0`.
//!
//! ```
//! use vistel_field::{Density, Polyblob, Primitive, shapes};
//! use glam::DVec3;
//! let cube = shapes::ellipsoid("ball", DVec3::ZERO, DVec3::splat(1.0), 2)?;
//! let blob = Polyblob::new(cube, DVec3::ZERO, Density::Wyvill)?;
//! assert!((blob.value(DVec3::ZERO) - 1.0).abs() < 1e-12);
//! # Ok::<(), vistel_field::FieldError>(())
//! ```

pub mod aabb;
pub mod analytic;
pub mod attributes;
pub mod contact;
pub mod crease;
pub mod cubemap;
pub mod density;
pub mod directional;
pub mod error;
pub mod graph;
pub mod mesh;
pub mod modified;
mod near_index;
pub mod object;
pub mod poly;
pub mod polyblob;
pub mod primitive;
pub mod radial;
pub mod rigid;
pub mod shapes;
pub mod stretch;

pub use aabb::Aabb;
pub use analytic::{CurveOffset, PointOffset, SegmentOffset, Superellipsoid};
pub use attributes::Attributes;
pub use contact::{ContactLaw, ContactPair, ObjectSet};
pub use crease::{Crease, CreasePlane};
pub use cubemap::{RadialCubeMap, RadialTexel};
pub use density::{Density, Shape};
pub use directional::DirectionalBlend;
pub use error::{FieldError, Result};
pub use graph::{BlendGraph, GraphContact, LOCAL_FADE_START, LocalBlend, MAX_GRAPH_PRIMITIVES};
pub use mesh::TriMesh;
pub use modified::{BlendCentre, ModifiedPolyblob, ModifiedSample, RadialModifiedPolyblob};
pub use object::{ImplicitObject, SurfaceHit};
pub use poly::Poly;
pub use polyblob::{Polyblob, PolyblobSample};
pub use primitive::{FieldSample, Piece, Primitive};
pub use radial::{DIRECTION_TABLE_RESOLUTION, DirectionTable, RadialHit, RadialMesh};
pub use rigid::Rigid;
pub use stretch::{AxialScale, Stretched};
