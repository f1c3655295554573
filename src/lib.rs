//! The `vistel` application library: what the binary's commands are built from, shared with
//! the end-to-end tests in `tests/`.

pub mod live;
pub mod lod;
pub mod meeting;
pub mod mesher;
pub mod stage;
pub mod ui;
