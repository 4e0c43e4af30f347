// The present pass: the frame, resolved from the multisampled target into an sRGB texture of the renderer's own,
// copied texel for texel onto the canvas through its sRGB view. Reading the texture decodes to linear light and
// writing the view encodes again, so the canvas holds the same sRGB bytes as the resolved frame.

@group(0) @binding(0) var resolved: texture_2d<f32>;

struct VOut {
    @builtin(position) clip: vec4<f32>,
};

// One triangle that covers the screen: (-1, -1), (3, -1), (-1, 3).
@vertex
fn vs_main(@builtin(vertex_index) index: u32) -> VOut {
    let corner = vec2<f32>(f32((index << 1u) & 2u), f32(index & 2u));
    var out: VOut;
    out.clip = vec4<f32>(corner * 2.0 - 1.0, 0.0, 1.0);
    return out;
}

@fragment
fn fs_main(in: VOut) -> @location(0) vec4<f32> {
    return textureLoad(resolved, vec2<i32>(in.clip.xy), 0);
}
