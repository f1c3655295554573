// Lit, textured, shadowed surfaces: the room and the participants.
// Key light with a shadow map (3×3 PCF), fill light, hemispherical ambient, Blinn-Phong
// highlights, emissive materials. Vertex layout: vistel_scene::Vertex.

// Rust twin: vistel_gpu::render::ViewUniform (240 bytes).
struct View {
    view_proj: mat4x4<f32>,
    light_view_proj: mat4x4<f32>,
    eye: vec4<f32>,
    key_dir: vec4<f32>,
    key_color: vec4<f32>,
    fill_dir: vec4<f32>,
    fill_color: vec4<f32>,
    sky: vec4<f32>,
    ground: vec4<f32>,
}

// Rust twin: vistel_gpu::render::ObjectUniform (160 bytes, at 256-byte strides).
struct Object {
    model: mat4x4<f32>,
    normal_matrix: mat4x4<f32>,
    base_color: vec4<f32>,
    // rgb: emissive radiance, w: roughness.
    emissive_roughness: vec4<f32>,
}

@group(0) @binding(0) var<uniform> view: View;
@group(0) @binding(1) var shadow_map: texture_depth_2d;
@group(0) @binding(2) var shadow_sampler: sampler_comparison;
@group(1) @binding(0) var<uniform> object: Object;
@group(2) @binding(0) var albedo_tex: texture_2d<f32>;
@group(2) @binding(1) var albedo_sampler: sampler;

// The casters that change from frame to frame, as boxes in shadow-map space (u, v, depth),
// for the room layer's relit pass. Rust twin: vistel_gpu::layer::ReceiversUniform (528
// bytes).
struct Receivers {
    // x: boxes in use.
    count: vec4<u32>,
    // Least u, least v, nearest depth.
    lo: array<vec4<f32>, 16>,
    // Greatest u, greatest v.
    hi: array<vec4<f32>, 16>,
}
@group(3) @binding(0) var<uniform> receivers: Receivers;

// Rust twin: vistel_scene::Vertex (48 bytes).
struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
    @location(3) color: vec4<f32>,
}

struct VertexOut {
    // Invariant: the room layer's relit pass draws the room again with another pipeline
    // and must land on the depths the layer holds.
    @invariant @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) uv: vec2<f32>,
    @location(3) color: vec4<f32>,
}

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    var out: VertexOut;
    let world = object.model * vec4<f32>(v.position, 1.0);
    out.clip = view.view_proj * world;
    out.world = world.xyz;
    out.normal = (object.normal_matrix * vec4<f32>(v.normal, 0.0)).xyz;
    out.uv = v.uv;
    out.color = v.color;
    return out;
}

@vertex
fn vs_shadow(v: VertexIn) -> @builtin(position) vec4<f32> {
    return view.light_view_proj * object.model * vec4<f32>(v.position, 1.0);
}

// A surface point's shadow-map coordinates (u, v, depth), offset along its normal `n`.
fn light_coords(world: vec3<f32>, n: vec3<f32>) -> vec3<f32> {
    let offset = world + n * 0.01;
    let lc = view.light_view_proj * vec4<f32>(offset, 1.0);
    let ndc = lc.xyz / lc.w;
    return vec3<f32>(ndc.x * 0.5 + 0.5, 0.5 - ndc.y * 0.5, ndc.z);
}

fn shadow_factor(world: vec3<f32>, n: vec3<f32>) -> f32 {
    let c = light_coords(world, n);
    let uv = c.xy;
    if uv.x < 0.0 || uv.x > 1.0 || uv.y < 0.0 || uv.y > 1.0 || c.z > 1.0 {
        return 1.0;
    }
    // Four bilinear comparison taps (each already a 2×2 PCF) half a texel apart.
    let texel = 0.5 / vec2<f32>(textureDimensions(shadow_map));
    var lit = 0.0;
    for (var k = 0; k < 4; k++) {
        let o = vec2<f32>(f32(k & 1) * 2.0 - 1.0, f32(k >> 1u) * 2.0 - 1.0) * texel;
        lit += textureSampleCompareLevel(shadow_map, shadow_sampler, uv + o, c.z - 0.002);
    }
    return lit * 0.25;
}

// The normal of the side of the surface facing the eye.
fn facing(in: VertexOut, front: bool) -> vec3<f32> {
    let n = normalize(in.normal);
    return select(-n, n, front);
}

// The lit colour of a fragment whose surface colour (texture × material × vertex) is `albedo`.
fn shade(in: VertexOut, front: bool, albedo: vec3<f32>) -> vec4<f32> {
    return shade_at(in.world, facing(in, front), albedo);
}

// The lit colour of surface point `world` with unit normal `n` (facing the eye) and
// surface colour `albedo`.
fn shade_at(world: vec3<f32>, n: vec3<f32>, albedo: vec3<f32>) -> vec4<f32> {
    let v = normalize(view.eye.xyz - world);
    let l = view.key_dir.xyz;
    let shadow = shadow_factor(world, n);
    let key = max(dot(n, l), 0.0) * shadow;
    let fill = max(dot(n, view.fill_dir.xyz), 0.0);
    let ambient = mix(view.ground.rgb, view.sky.rgb, 0.5 + 0.5 * n.y);
    let rough = clamp(object.emissive_roughness.w, 0.05, 1.0);
    let shininess = 2.0 / (rough * rough * rough) + 1.0;
    let h = normalize(l + v);
    // No highlight on the side turned away from the light (seen at a grazing angle, its
    // half vector can still face the normal).
    let spec = select(0.0, pow(max(dot(n, h), 0.0), shininess) * (1.0 - rough) * 0.5 * shadow, dot(n, l) > 0.0);
    let color = albedo * (ambient + view.key_color.rgb * key + view.fill_color.rgb * fill)
        + view.key_color.rgb * spec
        + object.emissive_roughness.rgb;
    return vec4<f32>(color, 1.0);
}

fn textured_albedo(in: VertexOut) -> vec3<f32> {
    return textureSample(albedo_tex, albedo_sampler, in.uv).rgb * object.base_color.rgb * in.color.rgb;
}

// Textured materials.
@fragment
fn fs_main(in: VertexOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    return shade(in, front, textured_albedo(in));
}

// Materials without a texture (the participants' skins, coloured per vertex): the same
// colour as `fs_main` with a white texture, without the texture lookup — on a software
// rasterizer a filtered lookup is a large share of a fragment's cost.
@fragment
fn fs_untextured(in: VertexOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    return shade(in, front, object.base_color.rgb * in.color.rgb);
}

// Vertex lighting (vistel_gpu::render, `SceneRenderer::set_vertex_lighting`): the colour of
// `fs_untextured` computed at the vertices and interpolated, for single-sided untextured
// meshes whose triangles cover a few pixels (participants seen across the room). Their
// drawn triangles face the eye (back faces are culled), so the normal needs no flip. On a
// software rasterizer a small triangle runs its fragment shader over whole blocks of
// pixels, so a shadowed, specular fragment costs far more there than at its vertices.
struct VertexLitOut {
    @invariant @builtin(position) clip: vec4<f32>,
    @location(0) color: vec4<f32>,
}

@vertex
fn vs_vertex_lit(v: VertexIn) -> VertexLitOut {
    let world = object.model * vec4<f32>(v.position, 1.0);
    let n = normalize((object.normal_matrix * vec4<f32>(v.normal, 0.0)).xyz);
    var out: VertexLitOut;
    out.clip = view.view_proj * world;
    out.color = shade_at(world.xyz, n, object.base_color.rgb * v.color.rgb);
    return out;
}

@fragment
fn fs_vertex_lit(in: VertexLitOut) -> @location(0) vec4<f32> {
    return in.color;
}

// Whether the changing casters (`receivers`) may shade this fragment: its shadow-map point
// inside one of their boxes and behind the box's nearest depth. Elsewhere their shadow-map
// texels are not within its filter's reach or not in front of it, so its colour is the
// room layer's.
fn reached_by_casters(in: VertexOut, front: bool) -> bool {
    let c = light_coords(in.world, facing(in, front));
    for (var k = 0u; k < min(receivers.count.x, 16u); k++) {
        let lo = receivers.lo[k];
        let hi = receivers.hi[k];
        if c.x >= lo.x && c.x <= hi.x && c.y >= lo.y && c.y <= hi.y && c.z - 0.002 > lo.z {
            return true;
        }
    }
    return false;
}

// The room layer's relit pass: `fs_main`'s colour where the changing casters may shade the
// fragment, blended in by its alpha (1), and nothing elsewhere (alpha 0). (Not `discard`:
// it would make a software rasterizer test depth after shading, for every hidden fragment.)
@fragment
fn fs_relit(in: VertexOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    if !reached_by_casters(in, front) {
        return vec4<f32>(0.0);
    }
    return shade(in, front, textured_albedo(in));
}

// The same for untextured materials (`fs_untextured`).
@fragment
fn fs_relit_untextured(in: VertexOut, @builtin(front_facing) front: bool) -> @location(0) vec4<f32> {
    if !reached_by_casters(in, front) {
        return vec4<f32>(0.0);
    }
    return shade(in, front, object.base_color.rgb * in.color.rgb);
}
