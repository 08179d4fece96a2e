//! Mouse and keys: window events become camera moves, sphere steering and [`Action`]s.
//! Knows winit's events but no window, so tests feed it events directly.

use glam::{Vec3, Vec3A};
use winit::event::{ElementState, MouseButton, MouseScrollDelta, WindowEvent};
use winit::keyboard::{Key, NamedKey};

use crate::render::camera::Camera;

/// What a key or a button asks the viewer to do.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Action {
    TogglePause,
    Step,
    Reset,
    CutUnderSphere,
    TogglePanel,
    Screenshot,
}

/// Metres the wheel moves the sphere in depth per line.
const WHEEL_DEPTH_M: f32 = 0.05;
/// Degrees the camera turns per pixel of right-drag.
const ORBIT_DEG_PER_PX: f32 = 0.3;

/// The mouse's state between events.
#[derive(Debug, Default)]
pub struct Controls {
    cursor: Option<(f32, f32)>,
    left: bool,
    right: bool,
    middle: bool,
    shift: bool,
    ctrl: bool,
    /// Where the drags have put the sphere (it follows at a limited speed).
    pub sphere_target: Option<Vec3A>,
}

/// The camera's right and up vectors in the world.
fn basis(camera: &Camera) -> (Vec3, Vec3, Vec3) {
    let forward = (camera.target - camera.eye()).normalize_or(Vec3::NEG_Z);
    let right = forward.cross(Vec3::Y).normalize_or(Vec3::X);
    let up = right.cross(forward);
    (forward, right, up)
}

impl Controls {
    /// Handles a pointer event in a window of `size` pixels. `sphere` is the sphere's centre
    /// now (None: the scene has none). Returns the sphere's new target when it moved.
    pub fn window_event(
        &mut self,
        event: &WindowEvent,
        size: (u32, u32),
        camera: &mut Camera,
        sphere: Option<Vec3A>,
    ) -> Option<Vec3A> {
        let mut moved = None;
        match event {
            WindowEvent::ModifiersChanged(m) => {
                self.shift = m.state().shift_key();
                self.ctrl = m.state().control_key();
            }
            WindowEvent::CursorLeft { .. } => self.cursor = None,
            WindowEvent::MouseInput { state, button, .. } => {
                let down = *state == ElementState::Pressed;
                match button {
                    MouseButton::Left => {
                        self.left = down;
                        if down {
                            self.sphere_target = self.sphere_target.or(sphere);
                        }
                    }
                    MouseButton::Right => self.right = down,
                    MouseButton::Middle => self.middle = down,
                    _ => {}
                }
            }
            WindowEvent::CursorMoved { position, .. } => {
                let now = (position.x as f32, position.y as f32);
                if let Some(last) = self.cursor {
                    let (dx, dy) = (now.0 - last.0, now.1 - last.1);
                    moved = self.drag(dx, dy, size, camera, sphere);
                }
                self.cursor = Some(now);
            }
            WindowEvent::MouseWheel { delta, .. } => {
                let lines = match delta {
                    MouseScrollDelta::LineDelta(_, y) => *y,
                    MouseScrollDelta::PixelDelta(p) => p.y as f32 / 40.0,
                };
                if let Some(c) = self.sphere_target.or(sphere) {
                    let (forward, _, _) = basis(camera);
                    let t = c + Vec3A::from(forward) * (lines * WHEEL_DEPTH_M);
                    self.sphere_target = Some(t);
                    moved = Some(t);
                }
            }
            _ => {}
        }
        moved
    }

    fn drag(
        &mut self,
        dx: f32,
        dy: f32,
        size: (u32, u32),
        camera: &mut Camera,
        sphere: Option<Vec3A>,
    ) -> Option<Vec3A> {
        let (forward, right, up) = basis(camera);
        let pan = self.middle || (self.left && self.shift);
        if pan {
            // The target moves with the cursor at the target's depth.
            let m_per_px = 2.0 * camera.distance_m * (camera.fov_deg.to_radians() * 0.5).tan()
                / size.1.max(1) as f32;
            camera.target += (-right * dx + up * dy) * m_per_px;
            return None;
        }
        if self.right {
            camera.yaw_deg -= dx * ORBIT_DEG_PER_PX;
            camera.pitch_deg = (camera.pitch_deg + dy * ORBIT_DEG_PER_PX).clamp(-89.0, 89.0);
            return None;
        }
        if self.left {
            let c = self.sphere_target.or(sphere)?;
            // Metres per pixel at the sphere's depth, so the sphere stays under the cursor.
            let depth = (Vec3::from(c) - camera.eye()).dot(forward).max(0.05);
            let m_per_px =
                2.0 * depth * (camera.fov_deg.to_radians() * 0.5).tan() / size.1.max(1) as f32;
            let t = if self.ctrl {
                // Ctrl-drag moves it in depth.
                c + Vec3A::from(forward) * (-dy * m_per_px)
            } else {
                c + Vec3A::from(right * dx - up * dy) * m_per_px
            };
            self.sphere_target = Some(t);
            return Some(t);
        }
        None
    }

    /// A key pressed (when egui did not take it).
    pub fn key(&mut self, key: &Key) -> Option<Action> {
        match key {
            Key::Named(NamedKey::Space) => Some(Action::TogglePause),
            Key::Named(NamedKey::F1) => Some(Action::TogglePanel),
            Key::Named(NamedKey::F12) => Some(Action::Screenshot),
            Key::Character(c) => match c.as_str() {
                "." => Some(Action::Step),
                "r" | "R" => Some(Action::Reset),
                "c" | "C" => Some(Action::CutUnderSphere),
                _ => None,
            },
            _ => None,
        }
    }

    /// Forgets the sphere target (after a reset or a new scene).
    pub fn forget_sphere(&mut self) {
        self.sphere_target = None;
    }
}
