// Per-frame field evaluation from the baked joint grids (paper §6): for every point of every
// sampling grid of the frame (a region of one participant's object), in one dispatch, the
// object's field F = Σ f − T over the segments placed in the pose (or, where the object
// restricts blending, the largest of its neighbourhoods' sums, see `restricted`), each looked
// up in its own rest frame in the grids baked once per avatar (crates/avatar/src/bake.rs).
// The grids come cut into bricks of at most 8³ points, each with only the segments whose
// support reaches it and the mask zones near it. CPU reference:
// vistel_gpu::field_grid::evaluate_cpu (and the avatar's PosedBody::with_grids) —
// crates/gpu/tests/field_grid.rs compares them on lavapipe. The values feed
// shaders/extract.wgsl without leaving the GPU.

// Rust twin: vistel_gpu::field_grid::BakedGridDesc (64 bytes). One baked box grid.
struct BakedGridDesc {
    // Rest-frame position of node (0, 0, 0) (xyz) and the node spacing (w).
    origin_cell: vec4<f32>,
    // Nodes along x, y, z; first node in `ratios`.
    dims_offset: vec4<u32>,
    // The density as a polynomial in u = g², ascending (kind 0).
    density: vec4<f32>,
    // x: density kind (0: even polynomial above, 1: (1 − g)²); yzw unused.
    kind: vec4<u32>,
}

// Rust twin: vistel_gpu::field_grid::SegmentInstance (112 bytes). A segment in the pose.
struct SegmentInstance {
    // The rotation taking world directions to the segment's rest frame (quaternion xyzw).
    to_rest: vec4<f32>,
    // The pose's translation t (rest point r sits at R r + t); w unused.
    translation: vec4<f32>,
    // The segment's support box in its rest frame (xyz; w unused): zero outside.
    support_min: vec4<f32>,
    support_max: vec4<f32>,
    // x: first grid in `grids`, y: grid count; z, w unused (the partner masks are each
    // brick's, in `entries`).
    grids: vec4<u32>,
    // A contracted muscle's scaling in the rest frame: unit axis (xyz), 1 / its scale along
    // the axis (w); (1, 0, 0, 1) for the other segments.
    scale_axis: vec4<f32>,
    // The scaling's centre (xyz), 1 / its scale across the axis (w).
    scale_centre: vec4<f32>,
}

// Rust twin: vistel_gpu::field_grid::SampleJob (128 bytes). One brick (at most 8³ points) of
// a sampling grid of the frame, with the segments that reach it and the zones near it.
struct SampleJob {
    // World position of point (0, 0, 0) (xyz), spacing (w).
    origin_cell: vec4<f32>,
    // Points along x, y, z; first output value.
    points: vec4<u32>,
    // x: first entry in `entries`, y: entry count (the segments it places), z: how many of
    // them, first, reach its points (the others reach only one cell past them towards +x,
    // +y, +z, where `refine` reads the field; `evaluate` reads them as zero), w: 1 where
    // blending is restricted to the entries' masks (see `restricted`), 0 for Σf.
    instances: vec4<u32>,
    // x: the object's threshold T; y: 1 for the ratio form g* − f⁻¹(Σf) (see `evaluate`),
    // 0 for F itself; z: the ratio form's density kind (as BakedGridDesc.kind.x); w: g* = f⁻¹(T).
    threshold: vec4<f32>,
    // The ratio form's density as a polynomial in u = g² (kind 0).
    density: vec4<f32>,
    // x: first mask zone in `balls` (three vec4 each, see `zone_distance`), y: zone count
    // (0: every point is evaluated; otherwise only points within 1.75 cells of a zone, the
    // rest are NaN, "not sampled"); z: first crease in `balls` (three vec4 each, see
    // `crease_value`), w: crease count.
    mask: vec4<u32>,
    // The blend graph's links in `balls`, two vec4 each (see `local_share`, `restricted`):
    // x: the first, y: local blends, z: contacts after them.
    links: vec4<u32>,
    // The value of point (i, j, k) goes to points.w + k strides.y + j strides.x + i (a brick
    // of a region's grid writes into the grid's values).
    strides: vec4<u32>,
}

// Rust twin: vistel_gpu::field_grid::FieldParams (16 bytes).
struct FieldParams {
    jobs: u32,
    points: u32,
    _pad: vec2<u32>,
}

// Each baked grid's distance ratios g (vistel_avatar::GridTexel::value), one per node.
@group(0) @binding(0) var<storage, read> ratios: array<f32>;
@group(0) @binding(1) var<storage, read> grids: array<BakedGridDesc>;
@group(0) @binding(2) var<storage, read> instances: array<SegmentInstance>;
@group(0) @binding(3) var<storage, read> jobs: array<SampleJob>;
@group(0) @binding(4) var<storage, read_write> values: array<f32>;
// Lookups of a point inside a segment's support but outside all its grids (the CPU
// evaluates those exactly; here they count as outside the segment): [0] counts the lookups,
// [1] the points with at least one, and [2..] lists those points' value indices (as many as
// fit), so that the caller can evaluate them exactly and patch their values.
@group(0) @binding(5) var<storage, read_write> misses: array<atomic<u32>>;
@group(0) @binding(6) var<uniform> params: FieldParams;
// Mask zones of the jobs (see `zone_distance`), then their creases.
@group(0) @binding(7) var<storage, read> balls: array<vec4<f32>>;
// Per brick, per segment it places (SampleJob.instances.xy): x the placement in
// `instances` (shared by the bricks of a grid), y, z where the job restricts blending the
// brick-local primitives it blends with (bits 0–31, 32–63; the brick's segments, then its
// creases; vistel_field::BlendGraph); w unused.
@group(0) @binding(8) var<storage, read> entries: array<vec4<u32>>;

fn rotate(q: vec4<f32>, v: vec3<f32>) -> vec3<f32> {
    let t = 2.0 * cross(q.xyz, v);
    return v + q.w * t + cross(q.xyz, t);
}

// Signed distance from `p` to the mask zone at `at` (vistel_polygonize::Zone::distance):
// three vec4 — a ball: centre (xyz), radius (w ≥ 0), unused, unused; a box with rounded
// edges: centre (xyz), w = −1; the rotation world → box (a unit quaternion); half extents
// (xyz) and the edges' radius (w).
fn zone_distance(at: u32, p: vec3<f32>) -> f32 {
    let a = balls[at];
    if (a.w >= 0.0) {
        return length(p - a.xyz) - a.w;
    }
    let h = balls[at + 2u];
    let d = abs(rotate(balls[at + 1u], p - a.xyz)) - (h.xyz - vec3<f32>(h.w));
    return length(max(d, vec3<f32>(0.0))) + min(max(d.x, max(d.y, d.z)), 0.0) - h.w;
}

fn density_of(c: vec4<f32>, kind: u32, g_in: f32) -> f32 {
    let g = clamp(g_in, 0.0, 1.0);
    if (kind == 1u) {
        return (1.0 - g) * (1.0 - g);
    }
    let u = g * g;
    return clamp(((c.w * u + c.z) * u + c.y) * u + c.x, 0.0, 1.0);
}

fn density(desc: BakedGridDesc, g: f32) -> f32 {
    return density_of(desc.density, desc.kind.x, g);
}

// The g in [0, 1] with f(g) = t (f decreases from 1 at g = 0 to 0 at g = 1). Every even
// density is the shaped family (1 − u)² (1 + k u) in u = g², k its u³ coefficient (c.w);
// as in vistel_field::Density::inverse, v = 1 − u solves v² (1 + k − k v) = t by Newton's
// method from v₀ = √(t / (1 + k)), kept inside a bracket (a step leaving it bisects):
// about four steps where bisecting g to f32 precision took 24.
fn density_inverse(c: vec4<f32>, kind: u32, t_in: f32) -> f32 {
    let t = clamp(t_in, 0.0, 1.0);
    if (kind == 1u) {
        return 1.0 - sqrt(t);
    }
    if (t <= 0.0) {
        return 1.0;
    }
    if (t >= 1.0) {
        return 0.0;
    }
    let k = c.w;
    var lo = 0.0;
    var hi = 1.0;
    var v = clamp(sqrt(t / max(1.0 + k, 1e-6)), 0.0, 1.0);
    for (var it = 0u; it < 12u; it = it + 1u) {
        let r = v * v * (1.0 + k - k * v) - t;
        if (r == 0.0) {
            break;
        }
        if (r < 0.0) {
            lo = max(lo, v);
        } else {
            hi = min(hi, v);
        }
        let d = v * (2.0 * (1.0 + k) - 3.0 * k * v);
        var next = 0.5 * (lo + hi);
        if (d > 0.0) {
            let newton = v - r / d;
            if (newton >= lo && newton <= hi) {
                next = newton;
            }
        }
        let step = abs(next - v);
        v = next;
        if (step <= 2e-7 * v) {
            break;
        }
    }
    return sqrt(max(1.0 - v, 0.0));
}

// The baked value of grid `gi` at rest-frame point `r`, or a negative number outside it.
fn lookup(gi: u32, r: vec3<f32>) -> f32 {
    let desc = grids[gi];
    let n = desc.dims_offset.xyz;
    let u = (r - desc.origin_cell.xyz) / desc.origin_cell.w;
    let top = vec3<f32>(n - vec3<u32>(1u));
    if (any(u < vec3<f32>(0.0)) || any(u > top)) {
        return -1.0;
    }
    let cell = min(vec3<u32>(u), n - vec3<u32>(2u));
    let t = u - vec3<f32>(cell);
    var g = 0.0;
    for (var c = 0u; c < 8u; c = c + 1u) {
        let d = vec3<u32>(c & 1u, (c >> 1u) & 1u, (c >> 2u) & 1u);
        let w3 = select(vec3<f32>(1.0) - t, t, d == vec3<u32>(1u));
        let w = w3.x * w3.y * w3.z;
        let k = cell + d;
        g = g + w * ratios[desc.dims_offset.w + (k.z * n.y + k.y) * n.x + k.x];
    }
    return density(desc, g);
}

// A placed segment's density at world point `p`: 0 outside its support, −1 inside it but
// outside all its grids (a miss).
fn instance_value(inst: SegmentInstance, p: vec3<f32>) -> f32 {
    let r_placed = rotate(inst.to_rest, p - inst.translation.xyz);
    // Undo a muscle's contraction (vistel_field::AxialScale::unscale).
    let v = r_placed - inst.scale_centre.xyz;
    let along = inst.scale_axis.xyz * dot(v, inst.scale_axis.xyz);
    let r = inst.scale_centre.xyz + along * inst.scale_axis.w + (v - along) * inst.scale_centre.w;
    if (any(r < inst.support_min.xyz) || any(r > inst.support_max.xyz)) {
        return 0.0;
    }
    for (var k = 0u; k < inst.grids.y; k = k + 1u) {
        let g = lookup(inst.grids.x + k, r);
        if (g >= 0.0) {
            return g;
        }
    }
    return -1.0;
}

// A wrinkle by directional blending (vistel_field::Crease): its value −(1 − β) min(fa, fb)
// from the two segments' values. Three vec4 at `at` in `balls`: the plane's point (xyz) and
// half-width (w); its unit normal towards the crease side (xyz); the job-local instances of
// the two segments (x, y, as floats) and the crease's depth (z).
fn crease_value(at: u32, p: vec3<f32>) -> f32 {
    let plane = balls[at];
    let normal = balls[at + 1u].xyz;
    let pair = balls[at + 2u];
    let s = clamp((dot(normal, p - plane.xyz) + plane.w) / (2.0 * plane.w), 0.0, 1.0);
    let weight = pair.z * s * s * (3.0 - 2.0 * s);
    if (weight <= 0.0) {
        return 0.0;
    }
    return -weight * min(vals[u32(pair.x)], vals[u32(pair.y)]);
}

// Most primitives (segments, then creases) of a job.
const MAX_PRIMITIVES: u32 = 64u;

// Per invocation: each primitive's value at the point (segments, then creases).
var<private> vals: array<f32, 64>;

// Whether bit `j` is set in a 64-bit mask (lo: bits 0–31, hi: 32–63).
fn has_bit(lo: u32, hi: u32, j: u32) -> bool {
    if (j < 32u) {
        return ((lo >> j) & 1u) == 1u;
    }
    return ((hi >> (j - 32u)) & 1u) == 1u;
}

// How much of partner j enters i's sum at p (vistel_field::LocalBlend::weight): 1 unless
// the job lists a local blend of the pair — (centre, reach) and (i, j) in `balls` — then
// 1 − smoothstep(0.6 reach, reach, |p − centre|).
fn local_share(job: SampleJob, i: u32, j: u32, p: vec3<f32>) -> f32 {
    for (var l = 0u; l < job.links.y; l = l + 1u) {
        let at = job.links.x + 2u * l;
        let pair = vec2<u32>(balls[at + 1u].xy);
        if ((pair.x == i && pair.y == j) || (pair.x == j && pair.y == i)) {
            let c = balls[at];
            let s = clamp((length(p - c.xyz) - 0.6 * c.w) / (0.4 * c.w), 0.0, 1.0);
            return 1.0 - s * s * (3.0 - 2.0 * s);
        }
    }
    return 1.0;
}

// Gascuel's contact term G(x) for the other's value x (vistel_field::ContactLaw::term):
// width w, bulge k.
fn contact_term(x: f32, w: f32, k: f32) -> f32 {
    if (x > 0.0) {
        return -x;
    }
    if (x > -w) {
        let u = -x / w;
        let om = 1.0 - u;
        return w * (u * om * om + k * u * u * om * om);
    }
    return 0.0;
}

// Per invocation: each primitive's neighbourhood sum (by its index, as `vals`; set for the
// primitives with a value).
var<private> sums: array<f32, 64>;

// Restricted blending (vistel_field::BlendGraph::combine): max(0, maxᵢ Sᵢ) over the
// primitives with a value, Nᵢ = fᵢ + w(fᵢ) Σ λᵢⱼ fⱼ over i's partners j ≠ i, w = smoothstep(0,
// T/4, f), λ from `local_share`; Sᵢ = Nᵢ + Σ κ G(Nⱼ − T) over i's contacts (κ = 1 − λ for
// partners, 1 for the others). Of the `total` primitives in `vals`, those whose value is
// zero neither win nor add (skipped where they are met, in index order).
fn restricted(job: SampleJob, total: u32, p: vec3<f32>) -> f32 {
    let reach = 0.25 * job.threshold.x;
    let segs = min(job.instances.y, total);
    var best = 0.0;
    for (var i = 0u; i < segs; i = i + 1u) {
        let fi = vals[i];
        if (fi == 0.0) {
            continue;
        }
        let mask = entries[job.instances.x + i].yz;
        var rest = 0.0;
        for (var j = 0u; j < total; j = j + 1u) {
            if (j != i && vals[j] != 0.0 && has_bit(mask.x, mask.y, j)) {
                rest = rest + local_share(job, i, j, p) * vals[j];
            }
        }
        let s = clamp(fi / reach, 0.0, 1.0);
        sums[i] = fi + s * s * (3.0 - 2.0 * s) * rest;
        best = max(best, sums[i]);
    }
    if (job.links.z == 0u) {
        return best;
    }
    // With contacts, the largest Sᵢ (a contact term may lower a sum below another's).
    best = 0.0;
    for (var i = 0u; i < segs; i = i + 1u) {
        if (vals[i] == 0.0) {
            continue;
        }
        let mask = entries[job.instances.x + i].yz;
        var s = sums[i];
        for (var c = 0u; c < job.links.z; c = c + 1u) {
            let at = job.links.x + 2u * (job.links.y + c);
            let law = balls[at];
            let ids = balls[at + 1u];
            let pair = vec2<u32>(ids.xy);
            var j = pair.y;
            if (pair.y == i) {
                j = pair.x;
            } else if (pair.x != i) {
                continue;
            }
            if (j < total && vals[j] != 0.0) {
                var kappa = 1.0;
                if (has_bit(mask.x, mask.y, j)) {
                    kappa = 1.0 - local_share(job, i, j, p);
                }
                // (A crease has no neighbourhood sum of its own: 0.)
                let sj = select(0.0, sums[j], j < segs);
                s = s + kappa * contact_term(sj - job.threshold.x, law.w, ids.z);
            }
        }
        best = max(best, s);
    }
    return best;
}

// One workgroup per job (brick): its invocations take the brick's points in turn, so no
// invocation searches for its job.
@compute @workgroup_size(64)
fn evaluate(
    @builtin(workgroup_id) group: vec3<u32>,
    @builtin(local_invocation_index) lane: u32,
    @builtin(num_workgroups) groups: vec3<u32>,
) {
    let j = group.x + group.y * groups.x;
    if (j >= params.jobs) {
        return;
    }
    let job = jobs[j];
    let n = job.points.xyz;
    let count = n.x * n.y * n.z;
    for (var local = lane; local < count; local = local + 64u) {
        evaluate_point(job, local);
    }
}

// The value of point `local` (x fastest) of `job`.
fn evaluate_point(job: SampleJob, local: u32) {
    let n = job.points.xyz;
    let c = vec3<u32>(local % n.x, (local / n.x) % n.y, local / (n.x * n.y));
    let p = job.origin_cell.xyz + vec3<f32>(c) * job.origin_cell.w;
    let out = job.points.w + c.z * job.strides.y + c.y * job.strides.x + c.x;
    if (job.mask.y > 0u) {
        let reach = 1.75 * job.origin_cell.w;
        var near = false;
        for (var b = 0u; b < job.mask.y && !near; b = b + 1u) {
            near = zone_distance(job.mask.x + 3u * b, p) < reach;
        }
        if (!near) {
            values[out] = bitcast<f32>(0x7fc00000u);
            return;
        }
    }
    let sampled = value_at(job, p, job.instances.z);
    if (sampled.misses > 0u) {
        atomicAdd(&misses[0], sampled.misses);
        let slot = atomicAdd(&misses[1], 1u);
        if (slot + 2u < arrayLength(&misses)) {
            atomicStore(&misses[slot + 2u], out);
        }
    }
    values[out] = sampled.value;
}

// A job's value at a point and the lookups that missed there (each read as 0).
struct Sampled {
    value: f32,
    misses: u32,
}

// The value of `job` at world point `p`, in the job's form, its first `reaching` segments
// looked up and the others read as zero: at the brick's points, those that reach them
// (`evaluate`); anywhere within one cell past them towards +x, +y, +z, all (`refine`). The
// numbering, and so the sums, are the same either way.
fn value_at(job: SampleJob, p: vec3<f32>, reaching: u32) -> Sampled {
    let segs = min(job.instances.y, MAX_PRIMITIVES);
    let total = min(segs + job.mask.w, MAX_PRIMITIVES);
    var missed = 0u;
    for (var s = 0u; s < segs; s = s + 1u) {
        if (s >= reaching) {
            vals[s] = 0.0;
            continue;
        }
        let v = instance_value(instances[entries[job.instances.x + s].x], p);
        if (v < 0.0) {
            missed = missed + 1u;
            vals[s] = 0.0;
        } else {
            vals[s] = v;
        }
    }
    for (var k = segs; k < total; k = k + 1u) {
        vals[k] = crease_value(job.mask.z + 3u * (k - segs), p);
    }
    var f = 0.0;
    if (job.instances.w == 1u) {
        f = restricted(job, total, p);
    } else {
        for (var k = 0u; k < total; k = k + 1u) {
            f = f + vals[k];
        }
    }
    // F = Σf − T has the same zero set as g* − f⁻¹(Σf), g* = f⁻¹(T); the latter is close to
    // linear along cell edges (a polyblob's g is linear inside each face's cone), so the
    // extraction's linear vertex placement lands near the surface, and `refine`'s secant
    // steps converge in two or three.
    if (job.threshold.y == 1.0) {
        let kind = u32(job.threshold.z);
        return Sampled(job.threshold.w - density_inverse(job.density, kind, f), missed);
    }
    return Sampled(f - job.threshold.x, missed);
}

// Rust twin: vistel_gpu::field_grid::RefineGrid (64 bytes). A job's grid as `refine` reads
// it.
struct RefineGrid {
    // World position of point (0, 0, 0) (xyz), spacing (w).
    origin_cell: vec4<f32>,
    // Points along x, y, z; first value in `values`.
    points: vec4<u32>,
    // x: the grid's first brick in `jobs`, y, z: bricks along x and y; w unused.
    bricks: vec4<u32>,
    // x: first box in `RefineData.boxes` (two vec4 each: min, max), y: box count; zw unused.
    skip: vec4<u32>,
}

// Most grids and skip-box rows one refinement dispatch reads (a frame with more grids is
// refined in several dispatches, each over the whole soup, acting on its own grids).
const REFINE_GRIDS: u32 = 192u;
const REFINE_BOX_ROWS: u32 = 128u;

// Rust twin: vistel_gpu::field_grid::RefineData (14,352 bytes). A uniform (under the 16 KiB a device must allow): the field pass
// already binds the eight storage buffers a stage may have.
struct RefineData {
    // x: vertices in `points`; y: the first grid this dispatch
    // refines, z: how many (at most REFINE_GRIDS); w: the step under which refinement stops
    // (metres, the bits of an f32).
    params: vec4<u32>,
    grids: array<RefineGrid, REFINE_GRIDS>,
    // Boxes where a grid's vertices are left where they are (contact between objects, which
    // the CPU refines: vistel_gpu::polygonize).
    boxes: array<vec4<f32>, REFINE_BOX_ROWS>,
}

// The extracted surfaces' vertices, welded (one per crossed cell edge): position (xyz, the
// bits of f32) and grid (w). (The refinement binds no miss list and no field parameters:
// with these, eight storage buffers, what a stage may have.)
@group(0) @binding(9) var<storage, read_write> points: array<vec4<u32>>;
@group(0) @binding(10) var<uniform> refine_data: RefineData;

// How far off a cell's edge (in cells) a vertex may lie and still be taken to be on it.
const EDGE_TOL: f32 = 1e-3;

// Moves each vertex of `points` onto the field along the cell edge it lies on, as the CPU
// path refines its vertices (vistel_polygonize::tetra, `refine_straightened`): safeguarded
// secant steps on the ratio form from the linear placement, the first through the inside
// end, bisecting where a step would leave the bracket. CPU reference:
// vistel_gpu::field_grid::refine_cpu. A vertex on no edge, on an edge whose ends' samples
// do not change sign, with a lookup that misses, or in a skip box stays. The vertices come
// welded (one invocation per edge, not per triangle corner: a sixth of the work). The field
// is read through the brick of the edge's lower end: its segments cover one cell past its
// points.
@compute @workgroup_size(64)
fn refine(@builtin(global_invocation_id) id: vec3<u32>, @builtin(num_workgroups) groups: vec3<u32>) {
    let c = id.x + id.y * groups.x * 64u;
    if (c >= refine_data.params.x) {
        return;
    }
    let vertex = points[c];
    // (A grid index below the dispatch's first wraps past its count.)
    let gi = vertex.w - refine_data.params.y;
    if (gi >= min(refine_data.params.z, REFINE_GRIDS)) {
        return;
    }
    let p = bitcast<vec3<f32>>(vertex.xyz);
    let g = refine_data.grids[gi];
    for (var k = 0u; k < g.skip.y; k = k + 1u) {
        let row = g.skip.x + 2u * k;
        if (row + 1u >= REFINE_BOX_ROWS) {
            break;
        }
        let lo = refine_data.boxes[row].xyz;
        let hi = refine_data.boxes[row + 1u].xyz;
        if (all(p >= lo) && all(p <= hi)) {
            return;
        }
    }
    let n = g.points.xyz;
    let u = (p - g.origin_cell.xyz) / g.origin_cell.w;
    // The cell holding p, and the corners of its edge through p (see
    // vistel_polygonize::cell_edge).
    var cell = vec3<u32>(0u);
    var near_end = vec3<u32>(0u);
    var far_end = vec3<u32>(0u);
    var t = -1.0;
    for (var k = 0u; k < 3u; k = k + 1u) {
        let b = clamp(floor(u[k]), 0.0, f32(n[k]) - 2.0);
        let w = u[k] - b;
        if (!(w >= -EDGE_TOL && w <= 1.0 + EDGE_TOL)) {
            return;
        }
        cell[k] = u32(b);
        if (abs(w) <= EDGE_TOL) {
            continue;
        }
        if (abs(w - 1.0) <= EDGE_TOL) {
            near_end[k] = 1u;
            far_end[k] = 1u;
            continue;
        }
        if (t >= 0.0 && abs(t - w) > EDGE_TOL) {
            return;
        }
        t = w;
        far_end[k] = 1u;
    }
    if (t < 0.0) {
        return;
    }
    let a = cell + near_end;
    let b = cell + far_end;
    let va = values[g.points.w + (a.z * n.y + a.y) * n.x + a.x];
    let vb = values[g.points.w + (b.z * n.y + b.y) * n.x + b.x];
    let a_in = va > 0.0 && vb <= 0.0;
    if (!a_in && !(vb > 0.0 && va <= 0.0)) {
        return;
    }
    // (Bricks of 8³ points: vistel_gpu::field_grid::BRICK.)
    let brick = a / 8u;
    let job = jobs[g.bricks.x + (brick.z * g.bricks.z + brick.y) * g.bricks.y + brick.x];
    let pa = g.origin_cell.xyz + vec3<f32>(a) * g.origin_cell.w;
    let pb = g.origin_cell.xyz + vec3<f32>(b) * g.origin_cell.w;
    // From the inside end: the share s of the edge, the bracket [lo, hi].
    let inside = select(pb, pa, a_in);
    let d = select(pa, pb, a_in) - inside;
    let len = length(d);
    var s = clamp(select(1.0 - t, t, a_in), 1e-6, 1.0 - 1e-6);
    var lo = 0.0;
    var hi = 1.0;
    var prev_s = 0.0;
    var prev_f = select(vb, va, a_in);
    for (var it = 0u; it < 40u; it = it + 1u) {
        let r = value_at(job, inside + d * s, job.instances.y);
        if (r.misses > 0u) {
            return;
        }
        let f = r.value;
        if (f == 0.0) {
            break;
        }
        if (f > 0.0) {
            lo = s;
        } else {
            hi = s;
        }
        var next = 0.5 * (lo + hi);
        if (prev_s != s && f != prev_f) {
            let secant = s - f * (s - prev_s) / (f - prev_f);
            if (secant > lo && secant < hi) {
                next = secant;
            }
        }
        prev_s = s;
        prev_f = f;
        let step = abs(next - s) * len;
        s = next;
        // (The bracket test is vistel_polygonize::secant_along's: in f32 the steps stop it.)
        if (step < bitcast<f32>(refine_data.params.w) || (hi - lo) * len < 1e-12) {
            break;
        }
    }
    let q = inside + d * clamp(s, 1e-6, 1.0 - 1e-6);
    points[c] = vec4<u32>(bitcast<vec3<u32>>(q), vertex.w);
}
