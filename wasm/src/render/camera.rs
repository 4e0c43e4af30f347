//! The orbit camera (Z-up world) and picking: a pixel's ray and where it meets the floor (z = 0).

use glam::camera::rh::{proj::directx, view};
use glam::{Mat4, Vec2, Vec3, Vec4};

/// A camera orbiting `target`: `yaw` about +Z (0 looks from +X towards −X), `pitch` above the horizon.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrbitCamera {
    pub target_in_world: Vec3,
    pub yaw_rad: f32,
    pub pitch_rad: f32,
    pub distance_m: f32,
    pub fov_y_rad: f32,
}

impl Default for OrbitCamera {
    fn default() -> Self {
        // Three-quarter front view of a standing character facing +X.
        Self {
            target_in_world: Vec3::new(0.0, 0.0, 0.9),
            yaw_rad: 0.6,
            pitch_rad: 0.25,
            distance_m: 4.0,
            fov_y_rad: 45f32.to_radians(),
        }
    }
}

/// Near and far planes, metres: the floor quad reaches 60 m.
pub const NEAR_M: f32 = 0.05;
pub const FAR_M: f32 = 200.0;

impl OrbitCamera {
    /// Pitch is clamped short of the poles so `look_at` keeps a valid up vector.
    pub fn eye_in_world(&self) -> Vec3 {
        let pitch = self.pitch_rad.clamp(-1.5, 1.5);
        let dir = Vec3::new(pitch.cos() * self.yaw_rad.cos(), pitch.cos() * self.yaw_rad.sin(), pitch.sin());
        self.target_in_world + dir * self.distance_m.max(NEAR_M * 2.0)
    }

    pub fn view_from_world(&self) -> Mat4 {
        view::look_at_mat4(self.eye_in_world(), self.target_in_world, Vec3::Z)
    }

    /// Depth 0..1, y up in clip space (wgpu's convention on every backend).
    pub fn clip_from_view(&self, viewport: Viewport) -> Mat4 {
        directx::perspective(self.fov_y_rad, viewport.aspect(), NEAR_M, FAR_M)
    }

    pub fn clip_from_world(&self, viewport: Viewport) -> Mat4 {
        self.clip_from_view(viewport) * self.view_from_world()
    }
}

/// A render target's size in pixels (the same pixels the pointer positions are in).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Viewport {
    pub width_px: f32,
    pub height_px: f32,
}

impl Viewport {
    pub fn aspect(self) -> f32 {
        if self.height_px > 0.0 {
            (self.width_px / self.height_px).max(1e-3)
        } else {
            1.0
        }
    }
}

/// A half-line in world space; `direction` has unit length.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ray {
    pub origin_in_world: Vec3,
    pub direction_in_world: Vec3,
}

/// The ray through pixel (`px`, `py`), origin top-left as in DOM events. `None` for an empty viewport or a
/// degenerate camera.
pub fn ray_from_pixel(camera: &OrbitCamera, viewport: Viewport, px: f32, py: f32) -> Option<Ray> {
    if !(viewport.width_px > 0.0 && viewport.height_px > 0.0) || !px.is_finite() || !py.is_finite() {
        return None;
    }
    let ndc = Vec2::new(2.0 * px / viewport.width_px - 1.0, 1.0 - 2.0 * py / viewport.height_px);
    let world_from_clip = camera.clip_from_world(viewport).inverse();
    let near = world_from_clip * Vec4::new(ndc.x, ndc.y, 0.0, 1.0);
    let far = world_from_clip * Vec4::new(ndc.x, ndc.y, 1.0, 1.0);
    if near.w.abs() < 1e-12 || far.w.abs() < 1e-12 {
        return None;
    }
    let near = near.truncate() / near.w;
    let far = far.truncate() / far.w;
    let direction = (far - near).try_normalize()?;
    near.is_finite().then_some(Ray { origin_in_world: near, direction_in_world: direction })
}

/// Where the pixel's ray meets the floor plane z = 0, for click-to-target; `None` when it looks at or above
/// the horizon.
pub fn floor_point_from_pixel(camera: &OrbitCamera, viewport: Viewport, px: f32, py: f32) -> Option<Vec3> {
    let ray = ray_from_pixel(camera, viewport, px, py)?;
    // A nearly horizontal ray would hit the floor kilometres away, beyond the drawn ground.
    if ray.direction_in_world.z > -1e-4 {
        return None;
    }
    let t = -ray.origin_in_world.z / ray.direction_in_world.z;
    (t >= 0.0).then(|| {
        let p = ray.origin_in_world + ray.direction_in_world * t;
        Vec3::new(p.x, p.y, 0.0)
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    const VIEW: Viewport = Viewport { width_px: 800.0, height_px: 600.0 };

    #[test]
    fn centre_pixel_hits_the_target_projected_on_the_floor() {
        // The target on the floor: the centre ray passes through it.
        let camera = OrbitCamera { target_in_world: Vec3::new(1.0, -2.0, 0.0), ..OrbitCamera::default() };
        let p = floor_point_from_pixel(&camera, VIEW, 400.0, 300.0).expect("hit");
        assert!((p - camera.target_in_world).length() < 1e-3, "{p}");
    }

    #[test]
    fn picked_point_projects_back_to_its_pixel() {
        let camera = OrbitCamera { yaw_rad: 2.1, pitch_rad: 0.7, distance_m: 6.0, ..OrbitCamera::default() };
        for (px, py) in [(100.0, 500.0), (700.0, 420.0), (400.0, 590.0)] {
            let p = floor_point_from_pixel(&camera, VIEW, px, py).expect("hit");
            let clip = camera.clip_from_world(VIEW) * p.extend(1.0);
            let ndc = clip.truncate() / clip.w;
            let back = Vec2::new((ndc.x + 1.0) * 0.5 * VIEW.width_px, (1.0 - ndc.y) * 0.5 * VIEW.height_px);
            assert!((back - Vec2::new(px, py)).length() < 0.05, "{px},{py} -> {back}");
            assert_eq!(p.z, 0.0);
        }
    }

    #[test]
    fn lower_pixels_land_closer_to_the_camera() {
        let camera = OrbitCamera::default();
        let eye = camera.eye_in_world();
        let a = floor_point_from_pixel(&camera, VIEW, 400.0, 400.0).expect("hit");
        let b = floor_point_from_pixel(&camera, VIEW, 400.0, 590.0).expect("hit");
        assert!((b - eye).length() < (a - eye).length());
    }

    #[test]
    fn sky_and_bad_input_give_none() {
        let camera = OrbitCamera { pitch_rad: 0.1, ..OrbitCamera::default() };
        assert_eq!(floor_point_from_pixel(&camera, VIEW, 400.0, 0.0), None, "above the horizon");
        let below = OrbitCamera { target_in_world: Vec3::new(0.0, 0.0, -1.0), pitch_rad: -0.5, ..camera };
        assert_eq!(floor_point_from_pixel(&below, VIEW, 400.0, 300.0), None, "camera below the floor looking up");
        assert_eq!(floor_point_from_pixel(&camera, Viewport { width_px: 0.0, height_px: 600.0 }, 1.0, 1.0), None);
        assert_eq!(floor_point_from_pixel(&camera, VIEW, f32::NAN, 1.0), None);
    }
}
