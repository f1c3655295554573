//! # vistel-scene — what the renderer draws
//!
//! Meshes and materials, the meeting room the project builds itself (no external files),
//! seats around the table, lighting, and the camera and stereo projection math (off-axis
//! frusta for a physical screen, or parallel axes).

pub mod camera;
pub mod gltf_room;
pub mod mesh;
pub mod nametag;
pub mod room;
pub mod scene;

pub use camera::{
    CameraPose, Eye, EyeView, PhysicalScreen, StereoProjection, StereoRig, frustum, orthographic, perspective,
};
pub use gltf_room::{RoomError, load_room};
pub use mesh::{Mesh, MeshBuilder, Vertex};
pub use nametag::add_name_card;
pub use room::meeting_room;
pub use scene::{Instance, Lighting, Material, Scene, Seat, Texture};
