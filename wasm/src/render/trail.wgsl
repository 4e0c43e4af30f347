// Joint trails: camera-facing ribbons built on the CPU, fading with age (alpha per vertex).

struct Frame {
    clip_from_world: mat4x4<f32>,
    eye_in_world: vec4<f32>,
    sun_dir: vec4<f32>,
    sky_colour: vec4<f32>,
    blobs: array<vec4<f32>, 8>,
    params: vec4<f32>,
};

@group(0) @binding(0) var<uniform> frame: Frame;

struct VIn {
    @location(0) position: vec3<f32>,
    @location(1) colour: vec4<f32>,
};

struct VOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) colour: vec4<f32>,
};

@vertex
fn vs_main(in: VIn) -> VOut {
    var out: VOut;
    out.clip = frame.clip_from_world * vec4<f32>(in.position, 1.0);
    out.colour = in.colour;
    return out;
}

@fragment
fn fs_main(in: VOut) -> @location(0) vec4<f32> {
    return in.colour;
}
