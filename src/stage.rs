//! The room on the GPU for a live meeting: the scene rebuilt when someone joins or leaves,
//! and the participants' skins replaced whenever a batch of meshes is ready. Shared by the
//! window and `vistel demo --headless`.

use crate::live::{Snapshot, on_seat};
use crate::meeting::{RoomScene, room_scene};
use crate::mesher::{Avatars, MeshFrame, Sitter};
use anyhow::Result;
use vistel_gpu::{GpuContext, SceneRenderer};
use vistel_scene::{Mesh, Seat};

/// The room and its renderer.
pub struct Stage {
    room: RoomScene,
    /// The renderer of the room.
    pub renderer: SceneRenderer,
    /// Whether each seat has had a skin yet.
    filled: Vec<bool>,
    /// The renderer's vertex lighting, kept when the room is rebuilt.
    vertex_lighting: Option<f32>,
}

impl Stage {
    /// A room seating `names`.
    pub fn new(ctx: &GpuContext, names: &[String]) -> Result<Stage> {
        let room = room_scene(names);
        let renderer = SceneRenderer::new(ctx, &room.scene)?;
        let filled = vec![false; room.slots.len()];
        let vertex_lighting = Some(vistel_gpu::vertex_lit::DEFAULT_MAX_PIXELS);
        Ok(Stage { room, renderer, filled, vertex_lighting })
    }

    /// Sets the renderer's vertex lighting of the skins (`SceneRenderer::set_vertex_lighting`),
    /// now and after every rebuild.
    pub fn set_vertex_lighting(&mut self, max_pixels: Option<f32>) {
        self.vertex_lighting = max_pixels;
        self.renderer.set_vertex_lighting(max_pixels);
    }

    /// Who sits where.
    pub fn names(&self) -> &[String] {
        &self.room.names
    }

    /// The seats, in order.
    pub fn seats(&self) -> &[Seat] {
        &self.room.scene.seats
    }

    /// Rebuilds the room when the people in `snapshot` differ from those seated; returns
    /// whether it did.
    pub fn follow(&mut self, ctx: &GpuContext, snapshot: &Snapshot) -> Result<bool> {
        let names = snapshot.names();
        if names.is_empty() || names == self.room.names {
            return Ok(false);
        }
        let vertex_lighting = self.vertex_lighting;
        *self = Stage::new(ctx, &names)?;
        self.set_vertex_lighting(vertex_lighting);
        Ok(true)
    }

    /// Everyone on their seat: their avatar's mesher and their pose (participants beyond
    /// the seats are left out).
    pub fn sitters(&self, avatars: &mut Avatars, snapshot: &Snapshot) -> Result<Vec<Sitter>> {
        let mut out = Vec::new();
        for (k, (p, seat)) in snapshot.participants.iter().zip(self.seats()).enumerate() {
            let mesher = avatars.get(&p.name, p.avatar.as_deref());
            let pose = on_seat(mesher.body(), seat, k, p.pose.as_ref())?;
            out.push(Sitter::new(mesher, pose));
        }
        Ok(out)
    }

    /// Puts `frame`'s meshes on the seats (seat 0, ourselves, left empty when `hide_first`:
    /// the seat camera looks out of that head).
    pub fn apply(&mut self, ctx: &GpuContext, frame: &MeshFrame, hide_first: bool) -> Result<()> {
        let empty = Mesh::default();
        for (k, (slot, mesh)) in self.room.slots.iter().zip(&frame.meshes).enumerate() {
            let m = if k == 0 && hide_first { &empty } else { mesh };
            self.renderer.set_mesh(ctx, *slot, m)?;
            self.filled[k] = true;
        }
        Ok(())
    }

    /// Whether every seat has had a skin.
    pub fn complete(&self) -> bool {
        self.filled.iter().all(|&f| f)
    }
}
