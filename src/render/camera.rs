//! The orbit camera: yaw and pitch around a target at a distance.

use glam::{Mat4, Vec3};

use crate::scene::CameraDesc;

#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Camera {
    pub yaw_deg: f32,
    pub pitch_deg: f32,
    pub distance_m: f32,
    pub target: Vec3,
    pub fov_deg: f32,
}

impl From<&CameraDesc> for Camera {
    fn from(c: &CameraDesc) -> Self {
        Self {
            yaw_deg: c.yaw_deg,
            pitch_deg: c.pitch_deg,
            distance_m: c.distance_m,
            target: Vec3::from(c.target_m),
            fov_deg: c.fov_deg,
        }
    }
}

impl Camera {
    pub fn eye(&self) -> Vec3 {
        let (yaw, pitch) = (self.yaw_deg.to_radians(), self.pitch_deg.to_radians());
        self.target
            + Vec3::new(
                pitch.cos() * yaw.sin(),
                pitch.sin(),
                pitch.cos() * yaw.cos(),
            ) * self.distance_m
    }

    /// Clip from world, in wgpu's clip space (y up, depth 0..1).
    pub fn view_proj(&self, aspect: f32) -> Mat4 {
        let proj = glam::camera::rh::proj::directx::perspective(
            self.fov_deg.to_radians(),
            aspect,
            (self.distance_m * 0.01).max(1e-3),
            self.distance_m * 20.0 + 10.0,
        );
        proj * glam::camera::rh::view::look_at_mat4(self.eye(), self.target, Vec3::Y)
    }

    /// Where a world point lands in a `width` × `height` image (pixels, y down).
    pub fn project(&self, p: Vec3, width: u32, height: u32) -> Option<(f32, f32)> {
        let c = self.view_proj(width as f32 / height as f32) * p.extend(1.0);
        if c.w <= 0.0 {
            return None;
        }
        let ndc = c.truncate() / c.w;
        Some((
            (ndc.x * 0.5 + 0.5) * width as f32,
            (0.5 - ndc.y * 0.5) * height as f32,
        ))
    }
}
