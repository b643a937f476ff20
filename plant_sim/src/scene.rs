//! What a plant looks like: one [`Visual`] per drawable part, fixed in one body's frame, as
//! the model describes it (for MuJoCo: every geom, with its type, size, local pose and
//! colour). Viewers draw these once and move them with the body frames each step, so the
//! per-step cost of showing the robot stays the transforms.

/// A primitive shape in its own frame (the axis of capsules and cylinders is local z).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Shape {
    /// Half-extents.
    Box {
        half: [f64; 3],
    },
    Sphere {
        radius: f64,
    },
    Capsule {
        radius: f64,
        half_length: f64,
    },
    Cylinder {
        radius: f64,
        half_length: f64,
    },
    Ellipsoid {
        radii: [f64; 3],
    },
    /// An infinite ground plane drawn over ± half (MuJoCo's size 0 means unbounded).
    Plane {
        half: [f64; 2],
    },
    /// Along local +x: a vehicle's heading.
    Arrow {
        length: f64,
        width: f64,
    },
    /// In the local x-y plane.
    Circle {
        radius: f64,
    },
}

/// One drawable part of a plant.
#[derive(Debug, Clone, PartialEq)]
pub struct Visual {
    /// The MuJoCo geom name (or the part's), `geom{i}` when unnamed.
    pub name: String,
    /// Index into [`crate::AnyPlant::body_names`]: the frame it moves with (0: the world).
    pub body: usize,
    pub shape: Shape,
    /// Pose in the body frame: position and orientation (w, x, y, z).
    pub pos: [f64; 3],
    pub quat: [f64; 4],
    pub rgba: [f32; 4],
}

/// The plane's extent where MuJoCo says "infinite" (size 0).
pub const UNBOUNDED_PLANE_HALF: f64 = 20.0;
