// The scene seen by the eye-in-hand camera.
//
// Geometry arrives in world coordinates (flat-shaded triangles, one colour each); the uniform
// `view_proj` maps world points to clip space through the OpenCV pinhole model built from
// (fx, fy, cx, cy), with pixel (0, 0) the centre of the top-left pixel.
//
// The marker board (kind 1) is white with four dark squares that are not triangles: each
// fragment takes the exact area of its pixel that each square covers, from the squares' corners
// projected analytically on the CPU (turned into edge lines and bounding boxes there). The edges of a square stay straight under a pinhole
// camera, so this is exact along the edges (the coverage of a unit pixel cut by a line has a
// closed form), and the depth test still hides the board behind whatever stands in front.

struct Frame {
    view_proj: mat4x4<f32>,
    // Direction towards the light, world frame (w unused).
    light_dir: vec4<f32>,
    // The 16 edges of the four squares (square i, edge k at 4i + k), precomputed on the CPU:
    // a: (inward unit normal x, y, offset c, h), b: (g, 1/p, 1/(2pq), unused), with the signed
    // distance of a pixel centre x to the edge d = n·x − c and p = max(|nx|, |ny|),
    // q = min(|nx|, |ny|), h = (p + q)/2, g = (p − q)/2.
    edges_a: array<vec4<f32>, 16>,
    edges_b: array<vec4<f32>, 16>,
    // Pixel bounding box of each square grown by 1 px: (u min, v min, u max, v max).
    boxes: array<vec4<f32>, 4>,
    // x: number of squares to draw (0 or 4), y: board grey level, z: square grey level.
    params: vec4<f32>,
};

@group(0) @binding(0) var<uniform> frame: Frame;

struct VertexIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) color: vec3<f32>,
    @location(3) kind: u32,
};

struct VertexOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) normal: vec3<f32>,
    @location(1) color: vec3<f32>,
    @location(2) @interpolate(flat) kind: u32,
};

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    var out: VertexOut;
    out.clip = frame.view_proj * vec4<f32>(v.position, 1.0);
    out.normal = v.normal;
    out.color = v.color;
    out.kind = v.kind;
    return out;
}

// Fraction of a unit pixel on the inner side of edge `e`, for a pixel centred at `px`: the area
// of a unit square cut by a straight line, in closed form.
fn edge_coverage(px: vec2<f32>, e: u32) -> f32 {
    let a = frame.edges_a[e];
    let b = frame.edges_b[e];
    let d = dot(a.xy, px) - a.z;
    let h = a.w;
    if d >= h {
        return 1.0;
    }
    if d <= -h {
        return 0.0;
    }
    if abs(d) <= b.x {
        return 0.5 + d * b.y;
    }
    if d > 0.0 {
        let t = h - d;
        return 1.0 - t * t * b.z;
    }
    let t = h + d;
    return t * t * b.z;
}

// Area of the pixel centred at `px` covered by square `i`: the product of its four edges'
// coverages, exact along the edges (the approximation is within a pixel of a corner only).
fn square_coverage(px: vec2<f32>, i: u32) -> f32 {
    let box = frame.boxes[i];
    if px.x < box.x || px.y < box.y || px.x > box.z || px.y > box.w {
        return 0.0;
    }
    return edge_coverage(px, 4u * i) * edge_coverage(px, 4u * i + 1u) * edge_coverage(px, 4u * i + 2u)
        * edge_coverage(px, 4u * i + 3u);
}

@fragment
fn fs_main(in: VertexOut) -> @location(0) vec4<f32> {
    let n = normalize(in.normal);
    let shade = 0.55 + 0.45 * abs(dot(n, frame.light_dir.xyz));
    var color = in.color;
    if in.kind == 1u {
        // Pixel coordinates: fragment positions are pixel centres at (i + 0.5, j + 0.5).
        let px = in.clip.xy - vec2<f32>(0.5, 0.5);
        var dark = 0.0;
        // Unrolled with constant indices: software rasterizers are slow at dynamically indexed
        // uniform arrays.
        if frame.params.x > 0.0 {
            dark = square_coverage(px, 0u) + square_coverage(px, 1u) + square_coverage(px, 2u) + square_coverage(px, 3u);
        }
        color = vec3<f32>(mix(frame.params.y, frame.params.z, clamp(dark, 0.0, 1.0)));
    }
    return vec4<f32>(color * shade, 1.0);
}
