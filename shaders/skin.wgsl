// Linear-blend skinning on the GPU: the baseline the implicit model is compared with.
// CPU reference: vistel_polygonize::SkinnedMesh::skin — crates/gpu/tests/skin.rs compares the
// two on lavapipe.

// Rust twin: vistel_gpu::skin::SkinVertex (80 bytes).
struct SkinVertex {
    position: vec4<f32>,
    normal: vec4<f32>,
    color: vec4<f32>,
    joints: vec4<u32>,
    weights: vec4<f32>,
}

// Rust twin: vistel_gpu::skin::SkinBone (32 bytes): x ↦ rotation · x + translation.
struct SkinBone {
    rotation: vec4<f32>,
    translation: vec4<f32>,
}

// Rust twin: vistel_gpu::skin::SkinParams (16 bytes).
struct SkinParams {
    count: u32,
    bone_count: u32,
    _pad: vec2<u32>,
}

@group(0) @binding(0) var<storage, read> rest: array<SkinVertex>;
@group(0) @binding(1) var<storage, read> bones: array<SkinBone>;
// 12 floats per vertex, the layout of vistel_scene::Vertex: position, normal, uv, colour.
@group(0) @binding(2) var<storage, read_write> skinned: array<f32>;
@group(0) @binding(3) var<uniform> params: SkinParams;

fn rotate(q: vec4<f32>, v: vec3<f32>) -> vec3<f32> {
    let t = 2.0 * cross(q.xyz, v);
    return v + q.w * t + cross(q.xyz, t);
}

@compute @workgroup_size(64)
fn skin(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let i = id.x + id.y * groups.x * 64u;
    if i >= params.count {
        return;
    }
    let v = rest[i];
    var p = vec3<f32>(0.0);
    var n = vec3<f32>(0.0);
    for (var k = 0u; k < 4u; k++) {
        let w = v.weights[k];
        let j = v.joints[k];
        if w == 0.0 || j >= params.bone_count {
            continue;
        }
        let b = bones[j];
        p += (rotate(b.rotation, v.position.xyz) + b.translation.xyz) * w;
        n += rotate(b.rotation, v.normal.xyz) * w;
    }
    let len = length(n);
    n = select(vec3<f32>(0.0, 1.0, 0.0), n / len, len > 0.0);
    let o = i * 12u;
    skinned[o + 0u] = p.x;
    skinned[o + 1u] = p.y;
    skinned[o + 2u] = p.z;
    skinned[o + 3u] = n.x;
    skinned[o + 4u] = n.y;
    skinned[o + 5u] = n.z;
    skinned[o + 6u] = 0.0;
    skinned[o + 7u] = 0.0;
    skinned[o + 8u] = v.color.x;
    skinned[o + 9u] = v.color.y;
    skinned[o + 10u] = v.color.z;
    skinned[o + 11u] = v.color.w;
}
