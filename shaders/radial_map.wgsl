// Radial cube-map evaluation: the GPU-ready form of a polyblob (crates/field/src/cubemap.rs).
// CPU reference: vistel_field::RadialCubeMap::ratio — the test
// crates/gpu/tests/radial_map.rs compares the two on lavapipe.
//
// For p = P − s with major axis m, face coordinates c = p / |p_m|; the map stores
// S(c) = |c| / r(ω) at N×N face-corner texels; the distance ratio is |p_m| · S(c).

// Rust twin: vistel_field::RadialTexel (16 bytes).
struct RadialTexel {
    inv_radius: f32,
    u: f32,
    v: f32,
    blend: f32,
}

// Rust twin: vistel_gpu::radial::RadialParams (32 bytes).
struct RadialParams {
    centre: vec3<f32>,
    resolution: u32,
    count: u32,
    texel_offset: u32,
    _pad: vec2<u32>,
}

@group(0) @binding(0) var<storage, read> texels: array<RadialTexel>;
@group(0) @binding(1) var<uniform> params: RadialParams;
@group(0) @binding(2) var<storage, read> points: array<vec4<f32>>;
@group(0) @binding(3) var<storage, read_write> results: array<vec4<f32>>;

fn texel_s(face: u32, i: u32, j: u32) -> f32 {
    let n = params.resolution;
    return texels[params.texel_offset + (face * n + j) * n + i].inv_radius;
}

// Component `k` of `v` (dynamic index without a local variable).
fn comp(v: vec3<f32>, k: u32) -> f32 {
    return select(select(v.z, v.y, k == 1u), v.x, k == 0u);
}

fn unit_axis(k: u32) -> vec3<f32> {
    return vec3<f32>(select(0.0, 1.0, k == 0u), select(0.0, 1.0, k == 1u), select(0.0, 1.0, k == 2u));
}

// Distance ratio |sP| / |sP'| (x) and its gradient (yzw) at world point `world`.
fn radial_ratio(world: vec3<f32>) -> vec4<f32> {
    var q = world - params.centre;
    if dot(q, q) == 0.0 {
        return vec4<f32>(0.0);
    }
    let aq = abs(q);
    var m = 2u;
    if aq.x >= aq.y && aq.x >= aq.z {
        m = 0u;
    } else if aq.y >= aq.z {
        m = 1u;
    }
    let a = (m + 1u) % 3u;
    let b = (m + 2u) % 3u;
    let pm = comp(aq, m);
    let sgn = select(1.0, -1.0, comp(q, m) < 0.0);
    let face = 2u * m + select(0u, 1u, comp(q, m) < 0.0);
    let cu = comp(q, a) / pm;
    let cv = comp(q, b) / pm;
    let scale = f32(params.resolution - 1u);
    let x = clamp((cu + 1.0) * 0.5 * scale, 0.0, scale);
    let y = clamp((cv + 1.0) * 0.5 * scale, 0.0, scale);
    let i = min(u32(floor(x)), params.resolution - 2u);
    let j = min(u32(floor(y)), params.resolution - 2u);
    let fx = x - f32(i);
    let fy = y - f32(j);
    let s00 = texel_s(face, i, j);
    let s10 = texel_s(face, i + 1u, j);
    let s01 = texel_s(face, i, j + 1u);
    let s11 = texel_s(face, i + 1u, j + 1u);
    let sv = (1.0 - fx) * (1.0 - fy) * s00 + fx * (1.0 - fy) * s10 + (1.0 - fx) * fy * s01 + fx * fy * s11;
    let half_n = 0.5 * scale;
    let ds_du = ((1.0 - fy) * (s10 - s00) + fy * (s11 - s01)) * half_n;
    let ds_dv = ((1.0 - fx) * (s01 - s00) + fx * (s11 - s10)) * half_n;
    let du = unit_axis(a) / pm - unit_axis(m) * (cu * sgn / pm);
    let dv = unit_axis(b) / pm - unit_axis(m) * (cv * sgn / pm);
    let grad = (du * ds_du + dv * ds_dv) * pm + unit_axis(m) * (sgn * sv);
    return vec4<f32>(pm * sv, grad);
}

@compute @workgroup_size(64)
fn eval_points(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let index = id.x + id.y * groups.x * 64u;
    if index >= params.count {
        return;
    }
    results[index] = radial_ratio(points[index].xyz);
}
