//! Unit meshes for the instanced solids: a sphere (joints, goals), an octahedral bone along +Z (0..1) and a
//! flat ring (goal footprints). Interleaved position + normal, built once.

use glam::Vec3;

/// Floats per vertex: position, normal.
pub const VERTEX_FLOATS: usize = 6;

#[derive(Clone, Debug, Default, PartialEq)]
pub struct ShapeMesh {
    pub vertices: Vec<f32>,
    pub indices: Vec<u32>,
}

/// Index range of one shape inside the shared buffers.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ShapeRange {
    pub first_index: u32,
    pub index_count: u32,
}

impl ShapeMesh {
    fn vertex(&mut self, p: Vec3, n: Vec3) {
        self.vertices.extend_from_slice(&[p.x, p.y, p.z, n.x, n.y, n.z]);
    }

    fn vertex_count(&self) -> u32 {
        (self.vertices.len() / VERTEX_FLOATS) as u32
    }

    /// Appends `other`, returning its range. Indices are rebased here because WebGL2 cannot draw with a base
    /// vertex.
    pub fn append(&mut self, other: &ShapeMesh) -> ShapeRange {
        let range = ShapeRange { first_index: self.indices.len() as u32, index_count: other.indices.len() as u32 };
        let base = self.vertex_count();
        self.vertices.extend_from_slice(&other.vertices);
        self.indices.extend(other.indices.iter().map(|i| i + base));
        range
    }
}

/// A UV sphere of radius 1.
pub fn sphere(rings: u32, segments: u32) -> ShapeMesh {
    let mut m = ShapeMesh::default();
    for r in 0..=rings {
        let phi = std::f32::consts::PI * r as f32 / rings as f32;
        for s in 0..=segments {
            let theta = std::f32::consts::TAU * s as f32 / segments as f32;
            let n = Vec3::new(phi.sin() * theta.cos(), phi.sin() * theta.sin(), phi.cos());
            m.vertex(n, n);
        }
    }
    let stride = segments + 1;
    for r in 0..rings {
        for s in 0..segments {
            let a = r * stride + s;
            let (b, c, d) = (a + 1, a + stride, a + stride + 1);
            // Rings run from +Z down, so this order is counter-clockwise from outside; the pole bands get one
            // triangle per segment, not a degenerate second one.
            if r + 1 != rings {
                m.indices.extend([a, c, d]);
            }
            if r != 0 {
                m.indices.extend([a, d, b]);
            }
        }
    }
    m
}

/// An octahedral bone from the origin to +Z·1, half-width 1 at its waist (scaled per instance), flat shaded.
pub fn bone() -> ShapeMesh {
    let mut m = ShapeMesh::default();
    let waist_z = 0.18;
    let ring = [
        Vec3::new(1.0, 0.0, waist_z),
        Vec3::new(0.0, 1.0, waist_z),
        Vec3::new(-1.0, 0.0, waist_z),
        Vec3::new(0.0, -1.0, waist_z),
    ];
    for i in 0..4 {
        let (a, b) = (ring[i], ring[(i + 1) % 4]);
        for tri in [[Vec3::ZERO, b, a], [Vec3::Z, a, b]] {
            let n = (tri[1] - tri[0]).cross(tri[2] - tri[0]).normalize();
            let base = m.vertex_count();
            for p in tri {
                m.vertex(p, n);
            }
            m.indices.extend([base, base + 1, base + 2]);
        }
    }
    m
}

/// A flat torus in the XY plane: radius 1, tube radius `tube`.
pub fn ring(tube: f32, segments: u32, sides: u32) -> ShapeMesh {
    let mut m = ShapeMesh::default();
    for s in 0..=segments {
        let theta = std::f32::consts::TAU * s as f32 / segments as f32;
        let radial = Vec3::new(theta.cos(), theta.sin(), 0.0);
        for k in 0..=sides {
            let phi = std::f32::consts::TAU * k as f32 / sides as f32;
            let n = radial * phi.cos() + Vec3::Z * phi.sin();
            m.vertex(radial + n * tube, n);
        }
    }
    let stride = sides + 1;
    for s in 0..segments {
        for k in 0..sides {
            let a = s * stride + k;
            let (b, c, d) = (a + 1, a + stride, a + stride + 1);
            m.indices.extend([a, c, d, a, d, b]);
        }
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outward_fraction(m: &ShapeMesh, centre_of: impl Fn(Vec3) -> Vec3) -> f32 {
        let p = |i: u32| {
            let k = i as usize * VERTEX_FLOATS;
            Vec3::new(m.vertices[k], m.vertices[k + 1], m.vertices[k + 2])
        };
        let mut good = 0;
        let mut total = 0;
        for t in m.indices.chunks_exact(3) {
            let (a, b, c) = (p(t[0]), p(t[1]), p(t[2]));
            let face = (b - a).cross(c - a);
            if face.length() < 1e-6 {
                continue;
            }
            let mid = (a + b + c) / 3.0;
            total += 1;
            if face.dot(mid - centre_of(mid)) > 0.0 {
                good += 1;
            }
        }
        good as f32 / total as f32
    }

    #[test]
    fn shapes_wind_counter_clockwise_outside() {
        assert_eq!(outward_fraction(&sphere(8, 12), |_| Vec3::ZERO), 1.0);
        assert_eq!(outward_fraction(&bone(), |_| Vec3::new(0.0, 0.0, 0.18)), 1.0);
        let torus_centre = |p: Vec3| Vec3::new(p.x, p.y, 0.0).normalize();
        assert_eq!(outward_fraction(&ring(0.05, 24, 6), torus_centre), 1.0);
    }

    #[test]
    fn append_keeps_ranges_apart() {
        let mut all = ShapeMesh::default();
        let a = all.append(&sphere(4, 6));
        let b = all.append(&bone());
        assert_eq!(a.first_index, 0);
        assert_eq!(b.first_index, a.index_count);
        let sphere_vertices = (sphere(4, 6).vertices.len() / VERTEX_FLOATS) as u32;
        let bone_indices = &all.indices[b.first_index as usize..];
        assert_eq!(bone_indices.iter().min().copied(), Some(sphere_vertices));
        assert!(all.indices.iter().all(|&i| (i as usize) < all.vertices.len() / VERTEX_FLOATS));
    }
}
