//! Writes the demo's character asset: `cargo run --example make_character [OUT]` (default
//! `web/public/character.glb` in the repository), the mannequin generated from the canonical rig.

use std::path::PathBuf;

fn main() -> std::io::Result<()> {
    let out = std::env::args_os().nth(1).map(PathBuf::from).unwrap_or_else(|| {
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("..").join("web").join("public").join("character.glb")
    });
    let mesh = comet::render::character::mannequin();
    let bytes = comet::render::glb::write_glb(&mesh, "mannequin");
    if let Some(dir) = out.parent() {
        std::fs::create_dir_all(dir)?;
    }
    std::fs::write(&out, &bytes)?;
    println!(
        "{}: {} vertices, {} triangles, {} bytes",
        out.display(),
        mesh.vertex_count(),
        mesh.triangle_count(),
        bytes.len()
    );
    Ok(())
}
