// The floor (z = 0): a large quad with an anti-aliased metre grid, soft blob shadows under the body and fog.

struct Frame {
    clip_from_world: mat4x4<f32>,
    eye_in_world: vec4<f32>,
    // xyz: unit vector towards the sun.
    sun_dir: vec4<f32>,
    sky_colour: vec4<f32>,
    // Per blob: floor xy, radius (m), darkness 0..1.
    blobs: array<vec4<f32>, 8>,
    // x: blob count.
    params: vec4<f32>,
};

@group(0) @binding(0) var<uniform> frame: Frame;

const HALF_SIZE_M: f32 = 60.0;

struct VOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
};

@vertex
fn vs_main(@builtin(vertex_index) index: u32) -> VOut {
    // Two triangles from the vertex index: no vertex buffer.
    var corners = array<vec2<f32>, 6>(
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, -1.0), vec2<f32>(1.0, 1.0),
        vec2<f32>(-1.0, -1.0), vec2<f32>(1.0, 1.0), vec2<f32>(-1.0, 1.0),
    );
    let xy = corners[index % 6u] * HALF_SIZE_M;
    var out: VOut;
    out.world = vec3<f32>(xy, 0.0);
    out.clip = frame.clip_from_world * vec4<f32>(out.world, 1.0);
    return out;
}

// 1 where a grid line of spacing `cell` passes, anti-aliased over about one pixel.
fn grid_line(p: vec2<f32>, cell: f32, width_px: f32) -> f32 {
    let q = p / cell;
    let d = abs(fract(q - 0.5) - 0.5) / max(fwidth(q), vec2<f32>(1e-5));
    return 1.0 - clamp(min(d.x, d.y) - width_px * 0.5 + 0.5, 0.0, 1.0);
}

@fragment
fn fs_main(in: VOut) -> @location(0) vec4<f32> {
    let p = in.world.xy;
    let distance_m = length(in.world - frame.eye_in_world.xyz);
    var colour = vec3<f32>(0.50, 0.52, 0.55);
    // Lines thin out with distance before they alias.
    let fade = 1.0 - smoothstep(8.0, 40.0, distance_m);
    colour = mix(colour, vec3<f32>(0.44, 0.46, 0.49), grid_line(p, 0.25, 1.0) * fade * 0.6);
    colour = mix(colour, vec3<f32>(0.33, 0.35, 0.38), grid_line(p, 1.0, 1.5) * fade);
    // The world axes: +X (facing at rest) reddish, +Y greenish.
    let axis = vec2<f32>(abs(p.y), abs(p.x)) / max(fwidth(p), vec2<f32>(1e-5));
    colour = mix(colour, vec3<f32>(0.62, 0.30, 0.28), (1.0 - clamp(axis.x - 0.75, 0.0, 1.0)) * step(0.0, p.x) * fade);
    colour = mix(colour, vec3<f32>(0.30, 0.55, 0.32), (1.0 - clamp(axis.y - 0.75, 0.0, 1.0)) * step(0.0, p.y) * fade);

    var shade = 1.0;
    let count = u32(frame.params.x);
    for (var i = 0u; i < 8u; i = i + 1u) {
        if (i >= count) {
            break;
        }
        let blob = frame.blobs[i];
        let r = length(p - blob.xy) / max(blob.z, 1e-3);
        let s = 1.0 - smoothstep(0.0, 1.0, r);
        shade = shade * (1.0 - blob.w * s * s);
    }
    colour = colour * shade;

    let fog = 1.0 - exp(-distance_m * 0.035);
    return vec4<f32>(mix(colour, frame.sky_colour.rgb, clamp(fog, 0.0, 1.0)), 1.0);
}
