// The scene seen by the eye-in-hand camera.
//
// Geometry arrives in world coordinates (flat-shaded triangles, one colour each); the uniform
// `view_proj` maps world points to clip space through the OpenCV pinhole model built from
// (fx, fy, cx, cy), with pixel (0, 0) the centre of the top-left pixel.
//
// Two fragment entry points, one pipeline each, so that no fragment pays for work it does not
// need (a software rasterizer runs both sides of a branch):
// - `fs_solid`: lit flat colour, for every triangle, the marker board included (white);
// - `fs_squares`: the board's four dark squares, which are not triangles: each fragment takes
//   the exact area of its pixel that each square covers, from the squares' corners projected
//   analytically on the CPU (turned into edge lines and bounding boxes there). It redraws the
//   board's own triangles with the depth test `Equal` (same vertex shader, `@invariant`
//   position: the same depths), once per square, each time clipped by a scissor rectangle to
//   that square's bounding box, so it runs on a few thousand pixels, not on the whole board.
//   The edges of a square stay straight under a pinhole camera, so the coverage is exact along
//   the edges (the coverage of a unit pixel cut by a line has a closed form), and the depth test
//   still hides the squares behind whatever stands in front of the board.
//
// Both write the luma (R8, the grey image the detector reads: 0.2126 R + 0.7152 G + 0.0722 B of
// the colour before quantization) and, when asked for, the lit colour (RGBA8).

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
};

struct VertexOut {
    @builtin(position) @invariant clip: vec4<f32>,
    @location(0) @interpolate(flat) normal: vec3<f32>,
    @location(1) @interpolate(flat) color: vec3<f32>,
};

// The grey target first: the grey-only pipelines have just that one (a render pass whose first
// colour attachment is absent does not clear the others on wgpu's GL backend).
struct FragmentOut {
    @location(0) luma: vec4<f32>,
    @location(1) color: vec4<f32>,
};

@vertex
fn vs_main(v: VertexIn) -> VertexOut {
    var out: VertexOut;
    out.clip = frame.view_proj * vec4<f32>(v.position, 1.0);
    out.normal = v.normal;
    out.color = v.color;
    return out;
}

fn shade(normal: vec3<f32>) -> f32 {
    let n = normalize(normal);
    return 0.55 + 0.45 * abs(dot(n, frame.light_dir.xyz));
}

fn lit(color: vec3<f32>) -> FragmentOut {
    var out: FragmentOut;
    out.color = vec4<f32>(color, 1.0);
    out.luma = vec4<f32>(dot(color, vec3<f32>(0.2126, 0.7152, 0.0722)), 0.0, 0.0, 1.0);
    return out;
}

@fragment
fn fs_solid(in: VertexOut) -> FragmentOut {
    return lit(in.color * shade(in.normal));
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
fn fs_squares(in: VertexOut) -> FragmentOut {
    // Pixel coordinates: fragment positions are pixel centres at (i + 0.5, j + 0.5).
    let px = in.clip.xy - vec2<f32>(0.5, 0.5);
    // All four squares (their boxes rarely overlap; where they do, every pass writes the same
    // value). Unrolled with constant indices: software rasterizers are slow at dynamically
    // indexed uniform arrays.
    let dark = square_coverage(px, 0u) + square_coverage(px, 1u) + square_coverage(px, 2u) + square_coverage(px, 3u);
    let grey = mix(frame.params.y, frame.params.z, clamp(dark, 0.0, 1.0));
    return lit(vec3<f32>(grey) * shade(in.normal));
}
