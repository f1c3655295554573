// Marching tetrahedra, or marching cubes (`extract_cubes`), on the GPU: every cell of every
// grid in one submission of two passes — `classify` lists the cells the surface crosses (an
// atomic append), `extract` makes their triangles, one invocation per listed cell (a SIMD
// rasterizer runs a workgroup's lanes in step: cells in grid order leave most lanes of the
// triangle-making code idle, the list keeps them busy) — triangles appended to one buffer
// with an atomic counter (an overflow flag tells the host to grow the buffer and retry),
// then indirect draw arguments. CPU reference: vistel_polygonize::extract_linear
// (extract_linear_cubes for `extract_cubes`) — crates/gpu/tests/extract.rs compares them on
// lavapipe. The cell split, case handling and orientation are those of
// crates/polygonize/src/tetra.rs (marching cubes: the case table of
// crates/polygonize/src/cubes.rs, uploaded as `cube_table`), so the result is closed
// wherever the CPU's is.

// Rust twin: vistel_gpu::extract::GridDesc (64 bytes).
struct GridDesc {
    // Origin (xyz) and cell size (w).
    origin_cell: vec4<f32>,
    // Grid points along x, y, z; offset of the first sample in `values`.
    points: vec4<u32>,
    // First cell of this grid in the dispatch (x); yzw unused.
    first_cell: vec4<u32>,
    // Linear RGBA colour of the surface.
    color: vec4<f32>,
}

// Rust twin: vistel_gpu::extract::ExtractParams (16 bytes).
struct ExtractParams {
    grids: u32,
    cells: u32,
    // Triangles `triangles` can hold.
    capacity: u32,
    _pad: u32,
}

// Whether the output is a surface to draw, each vertex's normal from the sampled field's
// gradient; false: the corners and where each triangle came from, nothing else — for the
// polygonizer, which welds the positions (the gradients are a third of the shader's work,
// the render vertices three times the bytes to read back).
override WITH_NORMALS: bool = true;

@group(0) @binding(0) var<storage, read> grids: array<GridDesc>;
@group(0) @binding(1) var<storage, read> values: array<f32>;
// Three render vertices per triangle, 12 words each (the bits of floats) in the layout of
// vistel_scene::Vertex (position, normal, uv, colour): drawable as it is; uv.x holds the
// grid index. Built for welding (`WITH_NORMALS = false`), twelve words per triangle instead
// (see `emit`).
@group(0) @binding(2) var<storage, read_write> triangles: array<u32>;
// [0]: triangles made (may exceed the capacity), [1]: 1 when some did not fit, [2]: cells
// listed in `crossed`.
@group(0) @binding(3) var<storage, read_write> counter: array<atomic<u32>, 3>;
@group(0) @binding(4) var<uniform> params: ExtractParams;
// Indirect draw arguments: vertex count, instance count, first vertex, first instance.
@group(0) @binding(5) var<storage, read_write> draw: array<u32, 4>;
// The cells the surface crosses (dispatch cell indices), as `classify` found them.
@group(0) @binding(6) var<storage, read_write> crossed: array<u32>;
// The workgroups of `extract` (x, y, z), written by `plan` for an indirect dispatch.
@group(0) @binding(7) var<storage, read_write> work: array<u32, 3>;
// Marching cubes' table (vistel_gpu::extract::cube_table): words 0..=256 where each sign
// case's triangles start (case c: words table[c]..table[c + 1]), then one word per
// triangle, its three edges as corner pairs (inside corner first, 3 bits each: edge q at
// bits 6q..6q+5), counter-clockwise seen from outside. Read by `extract_cubes` alone (both
// extraction entry points bind it: they share `extract_listed`).
@group(0) @binding(8) var<storage, read> cube_table: array<u32>;

const CORNER = array<vec3<u32>, 8>(
    vec3<u32>(0u, 0u, 0u), vec3<u32>(1u, 0u, 0u), vec3<u32>(0u, 1u, 0u), vec3<u32>(1u, 1u, 0u),
    vec3<u32>(0u, 0u, 1u), vec3<u32>(1u, 0u, 1u), vec3<u32>(0u, 1u, 1u), vec3<u32>(1u, 1u, 1u),
);
// The six Kuhn tetrahedra (paths from corner 0 to corner 7).
const TETS = array<vec4<u32>, 6>(
    vec4<u32>(0u, 1u, 3u, 7u), vec4<u32>(0u, 1u, 5u, 7u), vec4<u32>(0u, 2u, 3u, 7u),
    vec4<u32>(0u, 2u, 6u, 7u), vec4<u32>(0u, 4u, 5u, 7u), vec4<u32>(0u, 4u, 6u, 7u),
);

var<private> g_index: u32;
// The cell being extracted (its dispatch index) and the triangle of it being emitted.
var<private> g_cell: u32;
var<private> g_order: u32;
var<private> g_desc: GridDesc;

fn point_index(c: vec3<u32>) -> u32 {
    let p = g_desc.points;
    return p.w + (c.z * p.y + c.y) * p.x + c.x;
}

fn position(c: vec3<u32>) -> vec3<f32> {
    return g_desc.origin_cell.xyz + vec3<f32>(c) * g_desc.origin_cell.w;
}

// The surface point on the edge between grid points a and b (lower index first, so that
// the cells sharing the edge compute the same point): the nearer, from the inside end, of
// the linear zero and the zero extrapolated from the inside end and its neighbour one step
// further in — the linear zero overshoots where the samples flatten out beyond every
// support (CPU reference and why: vistel_polygonize::extract_linear).
fn edge_point(a: vec3<u32>, b: vec3<u32>) -> vec3<f32> {
    var lo = a;
    var hi = b;
    if (point_index(b) < point_index(a)) {
        lo = b;
        hi = a;
    }
    let pa = position(lo);
    let pb = position(hi);
    let va = values[point_index(lo)];
    let vb = values[point_index(hi)];
    let lo_inside = va > 0.0;
    let i = select(hi, lo, lo_inside);
    let o = select(lo, hi, lo_inside);
    let vi = select(vb, va, lo_inside);
    let vo = select(va, vb, lo_inside);
    let q = 2 * vec3<i32>(i) - vec3<i32>(o);
    if (all(q >= vec3<i32>(0)) && all(q < vec3<i32>(g_desc.points.xyz))) {
        let vp = values[point_index(vec3<u32>(q))];
        // (False for a NaN: a sample left out.)
        if (vp > vi) {
            let inward = vi / (vp - vi);
            if (inward < vi / (vi - vo)) {
                return position(i) + (position(o) - position(i)) * inward;
            }
        }
    }
    return pa + (pb - pa) * (va / (va - vb));
}

// The sampled field's gradient at grid point c (central differences, one-sided at the
// border); zero where a neighbour is not sampled.
fn gradient(c: vec3<u32>) -> vec3<f32> {
    var g = vec3<f32>(0.0);
    let n = g_desc.points.xyz;
    for (var axis = 0u; axis < 3u; axis++) {
        var lo = c;
        var hi = c;
        if (c[axis] > 0u) {
            lo[axis] = c[axis] - 1u;
        }
        if (c[axis] + 1u < n[axis]) {
            hi[axis] = c[axis] + 1u;
        }
        let a = values[point_index(lo)];
        let b = values[point_index(hi)];
        if (is_nan(a) || is_nan(b)) {
            return vec3<f32>(0.0);
        }
        g[axis] = (b - a) / (f32(hi[axis] - lo[axis]) * g_desc.origin_cell.w);
    }
    return g;
}

fn is_nan(v: f32) -> bool {
    // Tested on the bits: compilers may fold `v != v` away.
    return (bitcast<u32>(v) & 0x7fffffffu) > 0x7f800000u;
}

// The outward normal at the surface point of edge (a, b): the sampled gradient interpolated
// along the edge (the field is positive inside, so outward is down the gradient); the face
// normal `face` where the gradient is unknown.
fn edge_normal(a: vec3<u32>, b: vec3<u32>, face: vec3<f32>) -> vec3<f32> {
    var lo = a;
    var hi = b;
    if (point_index(b) < point_index(a)) {
        lo = b;
        hi = a;
    }
    let va = values[point_index(lo)];
    let vb = values[point_index(hi)];
    let g = mix(gradient(lo), gradient(hi), va / (va - vb));
    if (dot(g, g) < 1e-20) {
        return face;
    }
    return -normalize(g);
}

fn write_vertex(at: u32, p: vec3<f32>, n: vec3<f32>) {
    let base = 12u * at;
    let words = array<f32, 12>(
        p.x, p.y, p.z, n.x, n.y, n.z, f32(g_index), 0.0, g_desc.color.x, g_desc.color.y, g_desc.color.z,
        g_desc.color.w,
    );
    for (var k = 0u; k < 12u; k++) {
        triangles[base + k] = bitcast<u32>(words[k]);
    }
}

fn mid(a: vec3<u32>, b: vec3<u32>) -> vec3<f32> {
    return 0.5 * (position(a) + position(b));
}

// Appends triangle (e0, e1, e2) (edges as corner pairs, inside first), its last two
// vertices swapped where `flip` says.
fn emit(e0: array<vec3<u32>, 2>, e1: array<vec3<u32>, 2>, e2: array<vec3<u32>, 2>, flip: bool) {
    let slot = atomicAdd(&counter[0], 1u);
    if (slot >= params.capacity) {
        atomicMax(&counter[1], 1u);
        return;
    }
    var edges = array(e0, e1, e2);
    if (flip) {
        edges = array(e0, e2, e1);
    }
    var p: array<vec3<f32>, 3>;
    for (var q = 0u; q < 3u; q++) {
        p[q] = edge_point(edges[q][0], edges[q][1]);
    }
    if (!WITH_NORMALS) {
        // For welding, twelve words: the corners, then the grid, the cell (its dispatch
        // index) and the triangle's place among the cell's — where it came from, the order
        // the atomic append scrambles, restored by a sort on two integers.
        let base = 12u * slot;
        for (var q = 0u; q < 3u; q++) {
            triangles[base + 3u * q] = bitcast<u32>(p[q].x);
            triangles[base + 3u * q + 1u] = bitcast<u32>(p[q].y);
            triangles[base + 3u * q + 2u] = bitcast<u32>(p[q].z);
        }
        triangles[base + 9u] = g_index;
        triangles[base + 10u] = g_cell;
        triangles[base + 11u] = g_order;
        return;
    }
    var face = cross(p[1] - p[0], p[2] - p[0]);
    face = select(vec3<f32>(0.0, 1.0, 0.0), normalize(face), dot(face, face) > 1e-30);
    for (var q = 0u; q < 3u; q++) {
        write_vertex(3u * slot + q, p[q], edge_normal(edges[q][0], edges[q][1], face));
    }
}

// A cell's triangles before they are emitted: per triangle its three edges as corner-slot
// pairs (inside first; 3 bits each, edge q at bits 6q..6q+5), and bit 18 set where its last
// two vertices are to be swapped. A cell makes at most two per tetrahedron.
var<private> g_tri_edges: array<u32, 12>;
var<private> g_tris: u32;

fn edge_bits(a: u32, b: u32) -> u32 {
    return a | (b << 3u);
}

// The midpoint of the edge of corner slots `e` (6 bits, as in `g_tri_edges`).
fn slot_mid(e: u32) -> vec3<f32> {
    return mid(g_corner[e & 7u], g_corner[(e >> 3u) & 7u]);
}

// Lists triangle (e0, e1, e2) of a tetrahedron, oriented so that its normal points away
// from `inner`, as the CPU does (decided on the edge midpoints).
fn push_triangle(e0: u32, e1: u32, e2: u32, inner: vec3<f32>) {
    let a = slot_mid(e0);
    let b = slot_mid(e1);
    let c = slot_mid(e2);
    let flip = dot(cross(b - a, c - a), a - inner) < 0.0;
    g_tri_edges[g_tris] = e0 | (e1 << 6u) | (e2 << 12u) | (select(0u, 1u, flip) << 18u);
    g_tris++;
}

// The triangles of the tetrahedron of corner slots `k` (the case handling of the CPU's
// `tetra`), listed for `extract` to emit: one emitting loop per cell instead of a copy of
// `emit` for every case of every tetrahedron, which a SIMD rasterizer's compute runs masked
// for every crossed cell.
fn tetra(k: vec4<u32>, corner: array<vec3<u32>, 8>, inside: array<bool, 8>) {
    let v = array<u32, 4>(k.x, k.y, k.z, k.w);
    var ins: array<u32, 4>;
    var outs: array<u32, 4>;
    var ni = 0u;
    var no = 0u;
    for (var q = 0u; q < 4u; q++) {
        if (inside[v[q]]) {
            ins[ni] = v[q];
            ni++;
        } else {
            outs[no] = v[q];
            no++;
        }
    }
    if (ni == 1u) {
        let i = ins[0];
        push_triangle(edge_bits(i, outs[0]), edge_bits(i, outs[1]), edge_bits(i, outs[2]), position(corner[i]));
    } else if (ni == 3u) {
        let o = outs[0];
        let inner = (position(corner[ins[0]]) + position(corner[ins[1]]) + position(corner[ins[2]])) / 3.0;
        push_triangle(edge_bits(ins[0], o), edge_bits(ins[1], o), edge_bits(ins[2], o), inner);
    } else if (ni == 2u) {
        let i0 = ins[0];
        let i1 = ins[1];
        let o0 = outs[0];
        let o1 = outs[1];
        let inner = 0.5 * (position(corner[i0]) + position(corner[i1]));
        push_triangle(edge_bits(i0, o0), edge_bits(i0, o1), edge_bits(i1, o1), inner);
        push_triangle(edge_bits(i0, o0), edge_bits(i1, o1), edge_bits(i1, o0), inner);
    }
}

// The cell's corners and which lie inside (for `tetra`).
var<private> g_corner: array<vec3<u32>, 8>;
var<private> g_inside: array<bool, 8>;

// The grid of dispatch cell `cell`: the last whose first cell is at most `cell` (first
// cells ascend; a grid of no cells shares its first cell with the next), by bisection — a
// meeting's frame has hundreds of grids.
fn grid_of(cell: u32) -> u32 {
    var g = 0u;
    var hi = max(params.grids, 1u);
    while (hi - g > 1u) {
        let m = (g + hi) / 2u;
        if (grids[m].first_cell.x <= cell) {
            g = m;
        } else {
            hi = m;
        }
    }
    return g;
}

// The grid point at the lowest corner of dispatch cell `cell`, in the grid of `points` points
// whose first cell is `first`.
fn cell_base(points: vec4<u32>, first: u32, cell: u32) -> vec3<u32> {
    let local = cell - first;
    let cx = points.x - 1u;
    let cy = points.y - 1u;
    return vec3<u32>(local % cx, (local / cx) % cy, local / (cx * cy));
}

// Loads dispatch cell `cell` (its grid, corners and their signs); whether the surface
// crosses it (corners on both sides, none of them left out).
fn load_cell(cell: u32) -> bool {
    let g = grid_of(cell);
    g_index = g;
    g_desc = grids[g];
    let base = cell_base(g_desc.points, g_desc.first_cell.x, cell);
    var any_in = false;
    var any_out = false;
    for (var c = 0u; c < 8u; c++) {
        g_corner[c] = base + CORNER[c];
        let value = values[point_index(g_corner[c])];
        // NaN: a sample left out (see `sample_where`): skip the cell.
        if (is_nan(value)) {
            return false;
        }
        g_inside[c] = value > 0.0;
        any_in = any_in || g_inside[c];
        any_out = any_out || !g_inside[c];
    }
    return any_in && any_out;
}

// Whether the surface crosses dispatch cell `cell`: `load_cell`'s answer without keeping
// the cell's corners (pass 1 needs nothing else, and on a SIMD rasterizer the private
// corner arrays cost most of the pass).
fn is_crossed(cell: u32) -> bool {
    let g = grid_of(cell);
    let p = grids[g].points;
    let base = cell_base(p, grids[g].first_cell.x, cell);
    let first = p.w + (base.z * p.y + base.y) * p.x + base.x;
    let layer = p.x * p.y;
    var any_in = false;
    var any_out = false;
    for (var c = 0u; c < 8u; c++) {
        let value = values[first + (c & 1u) + ((c >> 1u) & 1u) * p.x + (c >> 2u) * layer];
        if (is_nan(value)) {
            return false;
        }
        any_in = any_in || value > 0.0;
        any_out = any_out || !(value > 0.0);
    }
    return any_in && any_out;
}

// Pass 1, one invocation per cell of every grid: the crossed cells listed.
@compute @workgroup_size(64)
fn classify(@builtin(global_invocation_id) id: vec3<u32>) {
    let cell = id.x + id.y * 65535u * 64u;
    if (cell >= params.cells || !is_crossed(cell)) {
        return;
    }
    crossed[atomicAdd(&counter[2], 1u)] = cell;
}

// One invocation: the workgroups `extract` is dispatched with (rows of 65,535).
@compute @workgroup_size(1)
fn plan() {
    let groups = (atomicLoad(&counter[2]) + 63u) / 64u;
    work[0] = min(groups, 65535u);
    work[1] = (groups + 65534u) / 65535u;
    work[2] = 1u;
}

// Pass 2, one invocation per listed cell: its triangles by marching tetrahedra.
@compute @workgroup_size(64)
fn extract(@builtin(global_invocation_id) id: vec3<u32>) {
    extract_listed(id.x + id.y * 65535u * 64u, false);
}

// Pass 2 by marching cubes (the table in `cube_table`): a third of marching tetrahedra's
// vertices, the surfaces the meeting draws.
@compute @workgroup_size(64)
fn extract_cubes(@builtin(global_invocation_id) id: vec3<u32>) {
    extract_listed(id.x + id.y * 65535u * 64u, true);
}

// The triangles of listed cell `i`, by marching cubes where `cubes` says.
fn extract_listed(i: u32, cubes: bool) {
    if (i >= atomicLoad(&counter[2])) {
        return;
    }
    g_cell = crossed[i];
    if (!load_cell(g_cell)) {
        return;
    }
    // The cell's triangles, as table words (marching cubes: read where the case's start;
    // marching tetrahedra: listed in `g_tri_edges`).
    var first = 0u;
    var count = 0u;
    if (cubes) {
        var signs = 0u;
        for (var c = 0u; c < 8u; c++) {
            signs |= select(0u, 1u << c, g_inside[c]);
        }
        first = cube_table[signs];
        count = cube_table[signs + 1u] - first;
    } else {
        g_tris = 0u;
        for (var t = 0u; t < 6u; t++) {
            tetra(TETS[t], g_corner, g_inside);
        }
        count = g_tris;
    }
    for (var q = 0u; q < count; q++) {
        g_order = q;
        var e = 0u;
        if (cubes) {
            e = cube_table[first + q];
        } else {
            e = g_tri_edges[q];
        }
        let edge = array<vec3<u32>, 6>(
            g_corner[e & 7u], g_corner[(e >> 3u) & 7u], g_corner[(e >> 6u) & 7u],
            g_corner[(e >> 9u) & 7u], g_corner[(e >> 12u) & 7u], g_corner[(e >> 15u) & 7u],
        );
        emit(array(edge[0], edge[1]), array(edge[2], edge[3]), array(edge[4], edge[5]), ((e >> 18u) & 1u) == 1u);
    }
}

// One invocation: the indirect draw arguments for the triangles that fit.
@compute @workgroup_size(1)
fn finish() {
    let made = min(atomicLoad(&counter[0]), params.capacity);
    draw[0] = 3u * made;
    draw[1] = 1u;
    draw[2] = 0u;
    draw[3] = 0u;
}
