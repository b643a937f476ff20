//! The plant's look for Foxglove's 3D panel: a `foxglove.SceneUpdate` (the SDK's typed
//! message) with one entity per [`Visual`] — per MuJoCo geom — frame-locked to its body's
//! frame, so the recording writes it once and the per-step cost stays the transforms.
//!
//! MuJoCo's primitives map onto Foxglove's: box → cube (Foxglove sizes are full extents,
//! MuJoCo's are half), sphere and ellipsoid → sphere, cylinder → cylinder, capsule →
//! cylinder plus a sphere at each end, plane → a thin cube; DubinsRejoin's arrows and
//! circles → arrow and line-loop primitives.

use foxglove::messages::{
    ArrowPrimitive, Color, CubePrimitive, CylinderPrimitive, Duration, KeyValuePair, LinePrimitive, Point3, Pose,
    Quaternion, SceneEntity, SceneUpdate, SpherePrimitive, Timestamp, Vector3, line_primitive,
};
use plant_sim::scene::{Shape, Visual};

pub const TOPIC: &str = "/scene";

/// Segments of a drawn circle.
const CIRCLE_SEGMENTS: usize = 64;
/// Thickness of a drawn plane (m): its top face is the plane.
const PLANE_THICKNESS: f64 = 0.002;

fn v3(p: [f64; 3]) -> Option<Vector3> {
    Some(Vector3 { x: p[0], y: p[1], z: p[2] })
}

/// A pose from MuJoCo's position and (w, x, y, z) quaternion; Foxglove orders x, y, z, w.
fn pose(pos: [f64; 3], q: [f64; 4]) -> Option<Pose> {
    Some(Pose { position: v3(pos), orientation: Some(Quaternion { x: q[1], y: q[2], z: q[3], w: q[0] }) })
}

/// A timestamp from nanoseconds since the Unix epoch.
pub fn timestamp(ns: u64) -> Timestamp {
    Timestamp::new((ns / 1_000_000_000) as u32, (ns % 1_000_000_000) as u32)
}

fn rgba(c: [f32; 4]) -> Option<Color> {
    Some(Color { r: c[0].into(), g: c[1].into(), b: c[2].into(), a: c[3].into() })
}

fn meta(key: &str, value: &str) -> KeyValuePair {
    KeyValuePair { key: key.into(), value: value.into() }
}

/// `v` rotated by the unit quaternion `q` (w, x, y, z).
fn rotate(q: [f64; 4], v: [f64; 3]) -> [f64; 3] {
    let [w, x, y, z] = q;
    // v + 2w (u × v) + 2 u × (u × v), u = (x, y, z).
    let c = [y * v[2] - z * v[1], z * v[0] - x * v[2], x * v[1] - y * v[0]];
    let cc = [y * c[2] - z * c[1], z * c[0] - x * c[2], x * c[1] - y * c[0]];
    [v[0] + 2.0 * (w * c[0] + cc[0]), v[1] + 2.0 * (w * c[1] + cc[1]), v[2] + 2.0 * (w * c[2] + cc[2])]
}

fn offset(v: &Visual, local: [f64; 3]) -> [f64; 3] {
    let r = rotate(v.quat, local);
    [v.pos[0] + r[0], v.pos[1] + r[1], v.pos[2] + r[2]]
}

fn kind(shape: &Shape) -> &'static str {
    match shape {
        Shape::Box { .. } => "box",
        Shape::Sphere { .. } => "sphere",
        Shape::Capsule { .. } => "capsule",
        Shape::Cylinder { .. } => "cylinder",
        Shape::Ellipsoid { .. } => "ellipsoid",
        Shape::Plane { .. } => "plane",
        Shape::Arrow { .. } => "arrow",
        Shape::Circle { .. } => "circle",
    }
}

/// One entity: the visual's primitives, in `frame`.
fn entity(v: &Visual, frame: &str, stamp_ns: u64) -> SceneEntity {
    let color = rgba(v.rgba);
    let mut e = SceneEntity {
        timestamp: Some(timestamp(stamp_ns)),
        frame_id: frame.into(),
        id: format!("{}/{}", frame, v.name),
        lifetime: Some(Duration::new(0, 0)),
        frame_locked: true,
        metadata: vec![meta("shape", kind(&v.shape)), meta("name", &v.name)],
        ..Default::default()
    };
    let here = pose(v.pos, v.quat);
    match v.shape {
        Shape::Box { half } => {
            e.cubes.push(CubePrimitive { pose: here, size: v3(half.map(|h| 2.0 * h)), color });
        }
        Shape::Sphere { radius } => {
            e.spheres.push(SpherePrimitive { pose: here, size: v3([2.0 * radius; 3]), color });
        }
        Shape::Ellipsoid { radii } => {
            e.spheres.push(SpherePrimitive { pose: here, size: v3(radii.map(|r| 2.0 * r)), color });
        }
        Shape::Cylinder { radius, half_length } | Shape::Capsule { radius, half_length } => {
            e.cylinders.push(CylinderPrimitive {
                pose: here,
                size: v3([2.0 * radius, 2.0 * radius, 2.0 * half_length]),
                bottom_scale: 1.0,
                top_scale: 1.0,
                color,
            });
            if matches!(v.shape, Shape::Capsule { .. }) {
                for end in [-half_length, half_length] {
                    let at = pose(offset(v, [0.0, 0.0, end]), v.quat);
                    e.spheres.push(SpherePrimitive { pose: at, size: v3([2.0 * radius; 3]), color });
                }
            }
        }
        Shape::Plane { half } => {
            let below = offset(v, [0.0, 0.0, -PLANE_THICKNESS / 2.0]);
            let size = v3([2.0 * half[0], 2.0 * half[1], PLANE_THICKNESS]);
            e.cubes.push(CubePrimitive { pose: pose(below, v.quat), size, color });
        }
        Shape::Arrow { length, width } => {
            e.arrows.push(ArrowPrimitive {
                pose: here,
                shaft_length: 0.7 * length,
                shaft_diameter: 0.3 * width,
                head_length: 0.3 * length,
                head_diameter: width,
                color,
            });
        }
        Shape::Circle { radius } => {
            let points = (0..CIRCLE_SEGMENTS)
                .map(|k| {
                    let a = std::f64::consts::TAU * k as f64 / CIRCLE_SEGMENTS as f64;
                    Point3 { x: radius * a.cos(), y: radius * a.sin(), z: 0.0 }
                })
                .collect();
            e.lines.push(LinePrimitive {
                r#type: line_primitive::Type::LineLoop as i32,
                pose: here,
                thickness: 3.0,
                scale_invariant: true,
                points,
                color,
                ..Default::default()
            });
        }
    }
    e
}

/// The SceneUpdate of `visuals`, each in its body's frame (`body_names[0]` is the world).
pub fn scene_update(visuals: &[Visual], body_names: &[String], stamp_ns: u64) -> SceneUpdate {
    let entities = visuals
        .iter()
        .map(|v| {
            let frame = if v.body == 0 { "world".to_string() } else { frame_name(body_names, v.body) };
            entity(v, &frame, stamp_ns)
        })
        .collect();
    SceneUpdate { deletions: vec![], entities }
}

/// The frame of a body's ghost (its pose in the offline-predicted episode).
pub fn ghost_frame(body_frame: &str) -> String {
    format!("ghost/{body_frame}")
}

/// How opaque the ghost is: present, but plainly not the robot.
const GHOST_ALPHA: f32 = 0.3;

/// A translucent copy of every visual on a moving body, in the bodies' ghost frames.
pub fn ghost_entities(visuals: &[Visual], body_names: &[String], stamp_ns: u64) -> Vec<SceneEntity> {
    visuals
        .iter()
        .filter(|v| v.body != 0)
        .map(|v| {
            let ghost = Visual { rgba: [v.rgba[0], v.rgba[1], v.rgba[2], GHOST_ALPHA], ..v.clone() };
            let mut e = entity(&ghost, &ghost_frame(&frame_name(body_names, v.body)), stamp_ns);
            e.metadata.push(meta("ghost", "offline prediction"));
            e
        })
        .collect()
}

/// The paths vehicles (bodies drawn as arrows: DubinsRejoin's aircraft) have flown so
/// far, as world-frame line strips in their colours, replacing the previous trail entities
/// (same ids).
#[derive(Debug, Default)]
pub struct Trails {
    bodies: Vec<(usize, String, [f32; 4])>,
    points: Vec<Vec<[f64; 3]>>,
}

/// How many poses between two trail updates (each update resends the whole path).
pub const TRAIL_EVERY: usize = 5;

impl Trails {
    pub fn new(visuals: &[Visual], body_names: &[String]) -> Trails {
        let bodies: Vec<(usize, String, [f32; 4])> = visuals
            .iter()
            .filter(|v| matches!(v.shape, Shape::Arrow { .. }))
            .map(|v| (v.body, frame_name(body_names, v.body), v.rgba))
            .collect();
        let points = vec![vec![]; bodies.len()];
        Trails { bodies, points }
    }

    pub fn is_empty(&self) -> bool {
        self.bodies.is_empty()
    }

    /// Adds the bodies' positions (3 per body, world first); every [`TRAIL_EVERY`] poses,
    /// returns the SceneUpdate that draws the trails so far.
    pub fn push(&mut self, positions: &[f64], stamp_ns: u64) -> Option<SceneUpdate> {
        for ((body, _, _), path) in self.bodies.iter().zip(&mut self.points) {
            if let Some(p) = positions.get(3 * body..3 * body + 3) {
                path.push([p[0], p[1], p[2]]);
            }
        }
        if self.points.first().is_none_or(|p| p.len() % TRAIL_EVERY != 1) {
            return None;
        }
        let entities = self
            .bodies
            .iter()
            .zip(&self.points)
            .map(|((_, name, c), path)| {
                let line = LinePrimitive {
                    r#type: line_primitive::Type::LineStrip as i32,
                    pose: pose([0.0; 3], [1.0, 0.0, 0.0, 0.0]),
                    thickness: 2.0,
                    scale_invariant: true,
                    points: path.iter().map(|p| Point3 { x: p[0], y: p[1], z: p[2] }).collect(),
                    color: rgba([c[0], c[1], c[2], 0.8]),
                    ..Default::default()
                };
                SceneEntity {
                    timestamp: Some(timestamp(stamp_ns)),
                    frame_id: "world".into(),
                    id: format!("trail/{name}"),
                    lifetime: Some(Duration::new(0, 0)),
                    frame_locked: false,
                    metadata: vec![meta("trail", name)],
                    lines: vec![line],
                    ..Default::default()
                }
            })
            .collect();
        Some(SceneUpdate { deletions: vec![], entities })
    }
}

/// The transform tree's name for body `b` (as `/plant/transforms` publishes it).
pub fn frame_name(body_names: &[String], b: usize) -> String {
    body_names.get(b).filter(|n| !n.is_empty()).cloned().unwrap_or_else(|| format!("body{b}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quaternions_rotate_like_mujoco() {
        // 90° about z takes x to y.
        let h = std::f64::consts::FRAC_1_SQRT_2;
        let r = rotate([h, 0.0, 0.0, h], [1.0, 0.0, 0.0]);
        assert!((r[0]).abs() < 1e-12 && (r[1] - 1.0).abs() < 1e-12 && r[2].abs() < 1e-12, "{r:?}");
    }

    #[test]
    fn a_capsule_is_a_cylinder_with_two_end_spheres_along_its_axis() {
        let v = Visual {
            name: "shin".into(),
            body: 2,
            shape: Shape::Capsule { radius: 0.05, half_length: 0.2 },
            pos: [1.0, 0.0, 0.0],
            // 90° about y: the capsule's axis (local z) points along +x.
            quat: [std::f64::consts::FRAC_1_SQRT_2, 0.0, std::f64::consts::FRAC_1_SQRT_2, 0.0],
            rgba: [1.0, 0.0, 0.0, 1.0],
        };
        let names = vec!["world".to_string(), "torso".into(), "thigh".into()];
        let scene = scene_update(&[v], &names, 5);
        let e = &scene.entities[0];
        assert_eq!(e.frame_id, "thigh");
        assert_eq!(e.cylinders[0].size.as_ref().unwrap().z, 0.4);
        let xs: Vec<f64> = e.spheres.iter().map(|s| s.pose.as_ref().unwrap().position.as_ref().unwrap().x).collect();
        assert!((xs[0] - 0.8).abs() < 1e-12 && (xs[1] - 1.2).abs() < 1e-12, "{xs:?}");
    }
}
