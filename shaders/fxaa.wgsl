// Post-process anti-aliasing of the viewport (FXAA, after Timothy Lottes' fast approximate
// anti-aliasing): one full-screen pass over the rendered scene that finds edges by their luma
// contrast and blends along them. On a software GPU 4× multisampling costs 3–4× the frame; this
// costs one pass, and pixels away from edges load five texels and return.

@group(0) @binding(0) var scene: texture_2d<f32>;
@group(0) @binding(1) var linear: sampler;

struct Out {
    @builtin(position) clip: vec4<f32>,
    @location(0) uv: vec2<f32>,
};

// One triangle covering the screen: vertices 0, 1, 2 at uv (0,0), (2,0), (0,2).
@vertex
fn vs_fullscreen(@builtin(vertex_index) i: u32) -> Out {
    let uv = vec2<f32>(f32((i << 1u) & 2u), f32(i & 2u));
    var out: Out;
    out.clip = vec4<f32>(uv.x * 2.0 - 1.0, 1.0 - uv.y * 2.0, 0.0, 1.0);
    out.uv = uv;
    return out;
}

fn luma(c: vec3<f32>) -> f32 {
    return dot(c, vec3<f32>(0.299, 0.587, 0.114));
}

fn at(uv: vec2<f32>) -> vec4<f32> {
    return textureSampleLevel(scene, linear, uv, 0.0);
}

// One texel, unfiltered, clamped to the image: the edge test reads five of these for every
// pixel, and on a software GPU a filtered sample costs several times a load.
fn texel(p: vec2<i32>, offset: vec2<i32>) -> vec4<f32> {
    let last = vec2<i32>(textureDimensions(scene)) - vec2<i32>(1);
    return textureLoad(scene, clamp(p + offset, vec2<i32>(0), last), 0);
}

// Below this contrast (relative to the brightest neighbour) a pixel is not on an edge.
const EDGE_THRESHOLD: f32 = 0.125;
// Flat dark regions: never treat contrast below this as an edge.
const EDGE_THRESHOLD_MIN: f32 = 0.03;
const REDUCE_MUL: f32 = 0.125;
const REDUCE_MIN: f32 = 1.0 / 128.0;
// The longest blend along an edge, in pixels.
const SPAN_MAX: f32 = 8.0;

@fragment
fn fs_fxaa(in: Out) -> @location(0) vec4<f32> {
    let size = 1.0 / vec2<f32>(textureDimensions(scene));
    let p = vec2<i32>(in.clip.xy);
    let centre = texel(p, vec2<i32>(0, 0));
    let l_m = luma(centre.rgb);
    let l_nw = luma(texel(p, vec2<i32>(-1, -1)).rgb);
    let l_ne = luma(texel(p, vec2<i32>(1, -1)).rgb);
    let l_sw = luma(texel(p, vec2<i32>(-1, 1)).rgb);
    let l_se = luma(texel(p, vec2<i32>(1, 1)).rgb);
    let l_min = min(l_m, min(min(l_nw, l_ne), min(l_sw, l_se)));
    let l_max = max(l_m, max(max(l_nw, l_ne), max(l_sw, l_se)));
    if l_max - l_min < max(EDGE_THRESHOLD_MIN, l_max * EDGE_THRESHOLD) {
        return centre;
    }
    // The edge's direction: across the gradient of luma.
    var dir = vec2<f32>(-((l_nw + l_ne) - (l_sw + l_se)), (l_nw + l_sw) - (l_ne + l_se));
    let reduce = max((l_nw + l_ne + l_sw + l_se) * 0.25 * REDUCE_MUL, REDUCE_MIN);
    let scale = 1.0 / (min(abs(dir.x), abs(dir.y)) + reduce);
    dir = clamp(dir * scale, vec2<f32>(-SPAN_MAX), vec2<f32>(SPAN_MAX)) * size;
    let near = 0.5 * (at(in.uv + dir * (1.0 / 3.0 - 0.5)).rgb + at(in.uv + dir * (2.0 / 3.0 - 0.5)).rgb);
    let far = near * 0.5 + 0.25 * (at(in.uv - dir * 0.5).rgb + at(in.uv + dir * 0.5).rgb);
    let l_far = luma(far);
    // The wider blend crossed into another surface: keep the narrow one.
    if l_far < l_min || l_far > l_max {
        return vec4<f32>(near, centre.a);
    }
    return vec4<f32>(far, centre.a);
}
