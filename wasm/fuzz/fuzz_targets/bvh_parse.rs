//! Fuzz target: the BVH reader on arbitrary bytes must return `Ok` or `Err`, never panic or run away.
#![no_main]

use comet::bvh::{self, ImportOptions, UpAxis, Units};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    // The first byte picks the options, so both detection and the explicit paths are reached.
    let (options, text) = match data.split_first() {
        Some((&flags, rest)) => (
            ImportOptions {
                units: (flags & 1 != 0).then_some(Units::Centimetres),
                up: (flags & 2 != 0).then_some(UpAxis::Z),
                root_offset_added: flags & 4 != 0,
            },
            rest,
        ),
        None => (ImportOptions::default(), data),
    };
    if let Ok(import) = bvh::parse(text, &options) {
        let m = &import.motion;
        assert_eq!(m.local_rotations.len(), m.frame_count * m.joint_count());
        // The writer must accept whatever the reader produced.
        let _ = bvh::write(m, &bvh::ExportOptions::default());
    }
});
