//! Every WGSL file beside the renderer parses, validates with naga (without optional capabilities, as on
//! WebGL2) and translates to GLSL ES 3.00 for WebGL2; the shared uniform structs have the sizes the Rust
//! side uploads.

use std::path::PathBuf;

use naga::back::glsl;
use naga::valid::{Capabilities, ValidationFlags, Validator};

fn shader_dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("src").join("render")
}

fn all_shaders() -> Vec<(String, String)> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(shader_dir()).expect("render dir") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|e| e == "wgsl") {
            let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            out.push((name, std::fs::read_to_string(&path).expect("read wgsl")));
        }
    }
    out.sort();
    out
}

fn parse_and_validate(name: &str, source: &str) -> (naga::Module, naga::valid::ModuleInfo) {
    let module =
        naga::front::wgsl::parse_str(source).unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(source)));
    let info = Validator::new(ValidationFlags::all(), Capabilities::empty())
        .validate(&module)
        .unwrap_or_else(|e| panic!("{name}: {}", e.emit_to_string(source)));
    (module, info)
}

#[test]
fn every_shader_validates_and_translates_to_webgl2_glsl() {
    let shaders = all_shaders();
    assert!(shaders.len() >= 4, "found {:?}", shaders.iter().map(|s| &s.0).collect::<Vec<_>>());
    for (name, source) in &shaders {
        let (module, info) = parse_and_validate(name, source);
        assert!(module.entry_points.len() >= 2, "{name}: a vertex and a fragment stage");
        for ep in &module.entry_points {
            let options = glsl::Options {
                version: glsl::Version::Embedded { version: 300, is_webgl: true },
                writer_flags: glsl::WriterFlags::ADJUST_COORDINATE_SPACE,
                ..Default::default()
            };
            let pipeline =
                glsl::PipelineOptions { shader_stage: ep.stage, entry_point: ep.name.clone(), multiview: None };
            let mut out = String::new();
            let mut writer = glsl::Writer::new(&mut out, &module, &info, &options, &pipeline, Default::default())
                .unwrap_or_else(|e| panic!("{name}/{}: {e}", ep.name));
            writer.write().unwrap_or_else(|e| panic!("{name}/{}: {e}", ep.name));
            assert!(out.starts_with("#version 300 es"), "{name}/{}", ep.name);
        }
    }
}

#[test]
fn broken_shader_is_rejected() {
    // The check above must be able to fail: a type error is caught by validation, not only parsing.
    let source = "@fragment fn fs_main() -> @location(0) vec4<f32> { let x: f32 = 1u; return vec4<f32>(x); }";
    assert!(
        naga::front::wgsl::parse_str(source).is_err() || {
            let module = naga::front::wgsl::parse_str(source).expect("parsed");
            Validator::new(ValidationFlags::all(), Capabilities::empty()).validate(&module).is_err()
        }
    );
}

#[test]
fn uniform_structs_match_the_uploaded_sizes() {
    for (name, source) in all_shaders() {
        let (module, _) = parse_and_validate(&name, &source);
        let mut layouter = naga::proc::Layouter::default();
        layouter.update(module.to_ctx()).expect("layout");
        let mut found_frame = false;
        for (handle, ty) in module.types.iter() {
            let size = layouter[handle].size;
            match ty.name.as_deref() {
                Some("Frame") => {
                    assert_eq!(size, 256, "{name}: Frame");
                    found_frame = true;
                }
                Some("Joints") => assert_eq!(size, 22 * 64, "{name}: Joints"),
                _ => {}
            }
        }
        // The present pass reads the resolved frame and nothing else.
        assert!(found_frame || name == "present.wgsl", "{name} declares the shared Frame uniform");
    }
}
