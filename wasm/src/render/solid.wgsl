// Instanced solids: goal spheres and rings, skeleton joints (spheres) and bones (boxes). One model matrix and
// one colour per instance.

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
    @location(1) normal: vec3<f32>,
    @location(2) model_0: vec4<f32>,
    @location(3) model_1: vec4<f32>,
    @location(4) model_2: vec4<f32>,
    @location(5) model_3: vec4<f32>,
    @location(6) colour: vec4<f32>,
};

struct VOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) colour: vec4<f32>,
};

@vertex
fn vs_main(in: VIn) -> VOut {
    let model = mat4x4<f32>(in.model_0, in.model_1, in.model_2, in.model_3);
    let world = model * vec4<f32>(in.position, 1.0);
    // Rotation × scale: dividing by the squared scale gives the inverse transpose for normals.
    let scale = vec3<f32>(length(in.model_0.xyz), length(in.model_1.xyz), length(in.model_2.xyz));
    let n = in.normal / max(scale * scale, vec3<f32>(1e-8));
    var out: VOut;
    out.world = world.xyz;
    out.clip = frame.clip_from_world * world;
    out.normal = (model * vec4<f32>(n, 0.0)).xyz;
    out.colour = in.colour;
    return out;
}

@fragment
fn fs_main(in: VOut) -> @location(0) vec4<f32> {
    let n = normalize(in.normal);
    let sun = max(dot(n, frame.sun_dir.xyz), 0.0);
    let hemi = mix(0.45, 0.85, n.z * 0.5 + 0.5);
    return vec4<f32>(in.colour.rgb * (hemi * 0.7 + sun * 0.5), in.colour.a);
}
