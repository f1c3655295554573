// The farthest depth of each screen tile of a multisampled depth image: every sample of
// the tile's pixels, their greatest depth (the room layer's depths, read once per layer, so
// the CPU can leave out receivers the room hides; `crates/gpu/src/tile_depth.rs`, whose
// `tile_max_depth` is the CPU reference).

struct TileParams {
    // Image width and height in pixels, tiles per row, samples per pixel.
    size: vec2<u32>,
    tiles_x: u32,
    samples: u32,
}

@group(0) @binding(0) var depth_image: texture_depth_multisampled_2d;
@group(0) @binding(1) var<uniform> params: TileParams;
@group(0) @binding(2) var<storage, read_write> farthest: array<f32>;

// The tile's greatest depth as bits (depths are not negative, so their bits order as they do).
var<workgroup> tile_bits: atomic<u32>;

// One workgroup per tile of 16 × 16 pixels (`TILE` in `crates/gpu/src/relit.rs`).
@compute @workgroup_size(16, 16)
fn tile_farthest(
    @builtin(workgroup_id) tile: vec3<u32>,
    @builtin(local_invocation_id) local: vec3<u32>,
    @builtin(local_invocation_index) index: u32,
) {
    if index == 0u {
        atomicStore(&tile_bits, 0u);
    }
    workgroupBarrier();
    let pixel = tile.xy * 16u + local.xy;
    if pixel.x < params.size.x && pixel.y < params.size.y {
        var d = 0.0;
        for (var s = 0u; s < params.samples; s++) {
            d = max(d, textureLoad(depth_image, vec2<i32>(pixel), i32(s)));
        }
        atomicMax(&tile_bits, bitcast<u32>(max(d, 0.0)));
    }
    workgroupBarrier();
    if index == 0u {
        farthest[tile.y * params.tiles_x + tile.x] = bitcast<f32>(atomicLoad(&tile_bits));
    }
}
