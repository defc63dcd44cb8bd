//! A visual check without a viewer: two orthographic views (side: x right, z up; top: x
//! right, y up) of the world, the arm's collision capsules and the held object, as a PNG.

use nalgebra::{Vector2, Vector3};

use crate::collision::{arm_capsules, ARM_CAPSULES};
use crate::kinematics::forward;
use crate::sim::ArmState;
use crate::world::Placement;

/// Pixels per metre.
pub const SCALE: f64 = 250.0;
/// Size of one view, pixels.
pub const VIEW_W: usize = 300;
/// Size of one view, pixels.
pub const VIEW_H: usize = 300;
/// Background colour.
pub const BACKGROUND: [u8; 3] = [250, 250, 250];
/// Colour of the arm.
pub const ARM: [u8; 3] = [230, 120, 30];
/// Colour of fixtures (cabinet, rack).
pub const FIXTURE: [u8; 3] = [170, 170, 170];
/// Colour of the table.
pub const TABLE: [u8; 3] = [228, 218, 196];
/// Colour of drawers and handles.
pub const DRAWER: [u8; 3] = [120, 80, 40];
/// Colour of objects.
pub const OBJECT: [u8; 3] = [40, 90, 200];
/// Colour of the held object.
pub const HELD: [u8; 3] = [200, 30, 60];

/// An RGB image.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Image {
    /// Width, pixels.
    pub width: usize,
    /// Height, pixels.
    pub height: usize,
    /// Row-major RGB.
    pub rgb: Vec<u8>,
}

impl Image {
    /// The colour at a pixel.
    pub fn at(&self, x: usize, y: usize) -> [u8; 3] {
        let i = (y * self.width + x) * 3;
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }

    /// Encodes as PNG.
    pub fn to_png(&self) -> Result<Vec<u8>, png::EncodingError> {
        let mut out = Vec::new();
        let mut enc = png::Encoder::new(&mut out, self.width as u32, self.height as u32);
        enc.set_color(png::ColorType::Rgb);
        enc.set_depth(png::BitDepth::Eight);
        let mut w = enc.write_header()?;
        w.write_image_data(&self.rgb)?;
        w.finish()?;
        Ok(out)
    }
}

/// Which view.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum View {
    /// Looking along +y: x to the right, z up. Left half of the image.
    Side,
    /// Looking down: x to the right, y up. Right half.
    Top,
}

/// Pixel of a base-frame point in a view (column, row), in the full image.
pub fn project(view: View, p: &Vector3<f64>) -> (f64, f64) {
    // Both views show x from -0.3 to 0.9 m; the side view z from -0.1 to 1.1 m, the top view
    // y from -0.6 to 0.6 m.
    let col = (p.x + 0.3) * SCALE;
    match view {
        View::Side => (col, (1.1 - p.z) * SCALE),
        View::Top => (col + VIEW_W as f64, (0.6 - p.y) * SCALE),
    }
}

struct Canvas {
    img: Image,
}

impl Canvas {
    fn fill(&mut self, view: View, inside: &dyn Fn(Vector2<f64>) -> bool, colour: [u8; 3]) {
        let x0 = if view == View::Side { 0 } else { VIEW_W };
        for row in 0..VIEW_H {
            for col in 0..VIEW_W {
                // Pixel centre back to view-plane metres.
                let u = (col as f64 + 0.5) / SCALE - 0.3;
                let v = match view {
                    View::Side => 1.1 - (row as f64 + 0.5) / SCALE,
                    View::Top => 0.6 - (row as f64 + 0.5) / SCALE,
                };
                if inside(Vector2::new(u, v)) {
                    let i = (row * self.img.width + x0 + col) * 3;
                    self.img.rgb[i..i + 3].copy_from_slice(&colour);
                }
            }
        }
    }

    fn boxed(&mut self, center: [f64; 3], half: [f64; 3], yaw: f64, colour: [u8; 3]) {
        let (s, c) = yaw.sin_cos();
        let hx = (c * half[0]).abs() + (s * half[1]).abs();
        let side = move |p: Vector2<f64>| {
            (p.x - center[0]).abs() <= hx && (p.y - center[2]).abs() <= half[2]
        };
        self.fill(View::Side, &side, colour);
        let top = move |p: Vector2<f64>| {
            let d = p - Vector2::new(center[0], center[1]);
            let lx = c * d.x + s * d.y;
            let ly = -s * d.x + c * d.y;
            lx.abs() <= half[0] && ly.abs() <= half[1]
        };
        self.fill(View::Top, &top, colour);
    }

    fn capsule(&mut self, a: &Vector3<f64>, b: &Vector3<f64>, r: f64, colour: [u8; 3]) {
        for view in [View::Side, View::Top] {
            let pick = |p: &Vector3<f64>| match view {
                View::Side => Vector2::new(p.x, p.z),
                View::Top => Vector2::new(p.x, p.y),
            };
            let (a2, b2) = (pick(a), pick(b));
            let inside = move |p: Vector2<f64>| {
                let ab = b2 - a2;
                let t = if ab.norm_squared() < 1e-12 {
                    0.0
                } else {
                    ((p - a2).dot(&ab) / ab.norm_squared()).clamp(0.0, 1.0)
                };
                (p - (a2 + ab * t)).norm() <= r
            };
            self.fill(view, &inside, colour);
        }
    }
}

/// Renders the arm and its world.
pub fn render(state: &ArmState) -> Image {
    let width = 2 * VIEW_W;
    let mut canvas = Canvas {
        img: Image {
            width,
            height: VIEW_H,
            rgb: BACKGROUND.repeat(width * VIEW_H),
        },
    };
    for (i, f) in state.world.fixtures.iter().enumerate() {
        canvas.boxed(
            f.center,
            f.half_extents,
            0.0,
            if i == 0 { TABLE } else { FIXTURE },
        );
    }
    for d in &state.world.drawers {
        for (center, half) in d.boxes() {
            canvas.boxed(center, half, 0.0, DRAWER);
        }
    }
    for o in &state.world.objects {
        match o.placement {
            Placement::Resting => canvas.boxed(o.center, o.half_extents, o.yaw, OBJECT),
            Placement::Held | Placement::WithPerson { .. } => {}
        }
    }
    let caps = arm_capsules(&forward(&state.q), state.gripper);
    for c in caps.iter().take(ARM_CAPSULES) {
        canvas.capsule(&c.a, &c.b, c.radius, ARM);
    }
    // The held object in front of the gripper that holds it.
    for o in state
        .world
        .objects
        .iter()
        .filter(|o| o.placement == Placement::Held)
    {
        canvas.boxed(o.center, o.half_extents, o.yaw, HELD);
    }
    canvas.img
}
