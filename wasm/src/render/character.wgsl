// The skinned character: linear-blend skinning by 22 joint matrices (a uniform array: WebGL2 has no storage
// buffers), lit by a sun and a sky/ground hemisphere.

struct Frame {
    clip_from_world: mat4x4<f32>,
    eye_in_world: vec4<f32>,
    sun_dir: vec4<f32>,
    sky_colour: vec4<f32>,
    blobs: array<vec4<f32>, 8>,
    params: vec4<f32>,
};

struct Joints {
    world_from_bind: array<mat4x4<f32>, 22>,
};

@group(0) @binding(0) var<uniform> frame: Frame;
@group(1) @binding(0) var<uniform> joints: Joints;

struct VIn {
    @location(0) position: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) colour: vec3<f32>,
    @location(3) joints: vec4<u32>,
    @location(4) weights: vec4<f32>,
};

struct VOut {
    @builtin(position) clip: vec4<f32>,
    @location(0) world: vec3<f32>,
    @location(1) normal: vec3<f32>,
    @location(2) colour: vec3<f32>,
};

fn joint(i: u32) -> mat4x4<f32> {
    return joints.world_from_bind[min(i, 21u)];
}

@vertex
fn vs_main(in: VIn) -> VOut {
    let skin = joint(in.joints.x) * in.weights.x + joint(in.joints.y) * in.weights.y
        + joint(in.joints.z) * in.weights.z + joint(in.joints.w) * in.weights.w;
    let world = skin * vec4<f32>(in.position, 1.0);
    var out: VOut;
    out.world = world.xyz;
    out.clip = frame.clip_from_world * world;
    out.normal = (skin * vec4<f32>(in.normal, 0.0)).xyz;
    out.colour = in.colour;
    return out;
}

@fragment
fn fs_main(in: VOut) -> @location(0) vec4<f32> {
    let n = normalize(in.normal);
    let v = normalize(frame.eye_in_world.xyz - in.world);
    let sun = max(dot(n, frame.sun_dir.xyz), 0.0);
    let hemi = mix(vec3<f32>(0.30, 0.28, 0.26), vec3<f32>(0.62, 0.70, 0.82), n.z * 0.5 + 0.5);
    // A soft rim keeps the silhouette readable against the floor.
    let rim = pow(1.0 - max(dot(n, v), 0.0), 3.0) * 0.25;
    // Darker close to the floor: cheap contact occlusion.
    let ao = mix(0.55, 1.0, smoothstep(0.0, 0.25, in.world.z));
    let lit = in.colour * (hemi * 0.75 * ao + vec3<f32>(1.0, 0.96, 0.88) * sun * 0.85) + vec3<f32>(rim);
    return vec4<f32>(lit, 1.0);
}
