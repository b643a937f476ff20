//! The plant's look for Foxglove's 3D panel: a `foxglove.SceneUpdate` (JSON) with one
//! entity per [`Visual`] — per MuJoCo geom — frame-locked to its body's frame, so the
//! recording writes it once and the per-step cost stays the transforms.
//!
//! MuJoCo's primitives map onto Foxglove's: box → cube (Foxglove sizes are full extents,
//! MuJoCo's are half), sphere and ellipsoid → sphere, cylinder → cylinder, capsule →
//! cylinder plus a sphere at each end, plane → a thin cube; DubinsRejoin's arrows and
//! circles → arrow and line-loop primitives.

use plant_sim::scene::{Shape, Visual};
use serde_json::{Value, json};

pub const TOPIC: &str = "/scene";
pub const SCHEMA_NAME: &str = "foxglove.SceneUpdate";

/// Segments of a drawn circle.
const CIRCLE_SEGMENTS: usize = 64;
/// Thickness of a drawn plane (m): its top face is the plane.
const PLANE_THICKNESS: f64 = 0.002;

/// A JSON Schema for the SceneUpdate messages this module writes (Foxglove recognizes the
/// message by its schema name; readers validate against this).
pub fn schema() -> String {
    let num = json!({"type": "number"});
    let vec3 = json!({"type": "object", "properties": {"x": num, "y": num, "z": num}, "required": ["x", "y", "z"]});
    let quat = json!({"type": "object", "properties": {"x": num, "y": num, "z": num, "w": num},
                      "required": ["x", "y", "z", "w"]});
    let color = json!({"type": "object", "properties": {"r": num, "g": num, "b": num, "a": num},
                       "required": ["r", "g", "b", "a"]});
    let time = json!({"type": "object", "properties": {"sec": {"type": "integer", "minimum": 0},
                      "nsec": {"type": "integer", "minimum": 0, "maximum": 999_999_999}}, "required": ["sec", "nsec"]});
    let pose = json!({"type": "object", "properties": {"position": vec3, "orientation": quat},
                      "required": ["position", "orientation"]});
    let primitive = |extra: Value| {
        let mut props = json!({"pose": pose, "color": color});
        for (k, v) in extra.as_object().expect("an object") {
            props[k] = v.clone();
        }
        let required: Vec<&String> = props.as_object().expect("an object").keys().collect();
        json!({"type": "array", "items": {"type": "object", "properties": props, "required": required}})
    };
    let any_array = json!({"type": "array"});
    json!({
        "title": SCHEMA_NAME,
        "type": "object",
        "properties": {
            "deletions": any_array,
            "entities": {"type": "array", "items": {"type": "object", "properties": {
                "timestamp": time, "frame_id": {"type": "string"}, "id": {"type": "string"}, "lifetime": time,
                "frame_locked": {"type": "boolean"}, "metadata": any_array,
                "cubes": primitive(json!({"size": vec3})),
                "spheres": primitive(json!({"size": vec3})),
                "cylinders": primitive(json!({"size": vec3, "bottom_scale": num, "top_scale": num})),
                "arrows": primitive(json!({"shaft_length": num, "shaft_diameter": num, "head_length": num,
                                           "head_diameter": num})),
                "lines": primitive(json!({"type": {"type": "integer"}, "thickness": num,
                                          "scale_invariant": {"type": "boolean"},
                                          "points": {"type": "array", "items": vec3},
                                          "colors": any_array, "indices": any_array})),
                "triangles": any_array, "texts": any_array, "models": any_array,
            }, "required": ["timestamp", "frame_id", "id", "lifetime", "frame_locked", "metadata", "cubes", "spheres",
                            "cylinders", "arrows", "lines", "triangles", "texts", "models"]}},
        },
        "required": ["deletions", "entities"],
    })
    .to_string()
}

fn v3(p: [f64; 3]) -> Value {
    json!({"x": p[0], "y": p[1], "z": p[2]})
}

/// A pose from MuJoCo's position and (w, x, y, z) quaternion; Foxglove orders x, y, z, w.
fn pose(pos: [f64; 3], q: [f64; 4]) -> Value {
    json!({"position": v3(pos), "orientation": {"x": q[1], "y": q[2], "z": q[3], "w": q[0]}})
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
fn entity(v: &Visual, frame: &str, stamp_ns: u64) -> Value {
    let color = json!({"r": v.rgba[0], "g": v.rgba[1], "b": v.rgba[2], "a": v.rgba[3]});
    let (mut cubes, mut spheres, mut cylinders, mut arrows, mut lines) = (vec![], vec![], vec![], vec![], vec![]);
    let here = pose(v.pos, v.quat);
    match v.shape {
        Shape::Box { half } => {
            cubes.push(json!({"pose": here, "size": v3(half.map(|h| 2.0 * h)), "color": color}));
        }
        Shape::Sphere { radius } => {
            spheres.push(json!({"pose": here, "size": v3([2.0 * radius; 3]), "color": color}));
        }
        Shape::Ellipsoid { radii } => {
            spheres.push(json!({"pose": here, "size": v3(radii.map(|r| 2.0 * r)), "color": color}));
        }
        Shape::Cylinder { radius, half_length } | Shape::Capsule { radius, half_length } => {
            cylinders.push(json!({"pose": here, "size": v3([2.0 * radius, 2.0 * radius, 2.0 * half_length]),
                                  "bottom_scale": 1.0, "top_scale": 1.0, "color": color}));
            if matches!(v.shape, Shape::Capsule { .. }) {
                for end in [-half_length, half_length] {
                    spheres.push(json!({"pose": pose(offset(v, [0.0, 0.0, end]), v.quat),
                                        "size": v3([2.0 * radius; 3]), "color": color}));
                }
            }
        }
        Shape::Plane { half } => {
            let below = offset(v, [0.0, 0.0, -PLANE_THICKNESS / 2.0]);
            cubes.push(json!({"pose": pose(below, v.quat),
                              "size": v3([2.0 * half[0], 2.0 * half[1], PLANE_THICKNESS]), "color": color}));
        }
        Shape::Arrow { length, width } => {
            arrows.push(json!({"pose": here, "shaft_length": 0.7 * length, "shaft_diameter": 0.3 * width,
                               "head_length": 0.3 * length, "head_diameter": width, "color": color}));
        }
        Shape::Circle { radius } => {
            let points: Vec<Value> = (0..CIRCLE_SEGMENTS)
                .map(|k| {
                    let a = std::f64::consts::TAU * k as f64 / CIRCLE_SEGMENTS as f64;
                    v3([radius * a.cos(), radius * a.sin(), 0.0])
                })
                .collect();
            // type 1: LINE_LOOP.
            lines.push(json!({"type": 1, "pose": here, "thickness": 3.0, "scale_invariant": true,
                              "points": points, "color": color, "colors": [], "indices": []}));
        }
    }
    json!({
        "timestamp": {"sec": stamp_ns / 1_000_000_000, "nsec": stamp_ns % 1_000_000_000},
        "frame_id": frame,
        "id": format!("{}/{}", frame, v.name),
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": true,
        "metadata": [{"key": "shape", "value": kind(&v.shape)}, {"key": "name", "value": v.name}],
        "cubes": cubes, "spheres": spheres, "cylinders": cylinders, "arrows": arrows, "lines": lines,
        "triangles": [], "texts": [], "models": [],
    })
}

/// The SceneUpdate of `visuals`, each in its body's frame (`body_names[0]` is the world).
pub fn scene_update(visuals: &[Visual], body_names: &[String], stamp_ns: u64) -> Value {
    let entities: Vec<Value> = visuals
        .iter()
        .map(|v| {
            let frame = if v.body == 0 { "world".to_string() } else { frame_name(body_names, v.body) };
            entity(v, &frame, stamp_ns)
        })
        .collect();
    json!({"deletions": [], "entities": entities})
}

/// The frame of a body's ghost (its pose in the offline-predicted episode).
pub fn ghost_frame(body_frame: &str) -> String {
    format!("ghost/{body_frame}")
}

/// How opaque the ghost is: present, but plainly not the robot.
const GHOST_ALPHA: f32 = 0.3;

/// A translucent copy of every visual on a moving body, in the bodies' ghost frames.
pub fn ghost_entities(visuals: &[Visual], body_names: &[String], stamp_ns: u64) -> Vec<Value> {
    visuals
        .iter()
        .filter(|v| v.body != 0)
        .map(|v| {
            let ghost = Visual { rgba: [v.rgba[0], v.rgba[1], v.rgba[2], GHOST_ALPHA], ..v.clone() };
            let mut e = entity(&ghost, &ghost_frame(&frame_name(body_names, v.body)), stamp_ns);
            e["metadata"]
                .as_array_mut()
                .expect("metadata")
                .push(json!({"key": "ghost", "value": "offline prediction"}));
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
    pub fn push(&mut self, positions: &[f64], stamp_ns: u64) -> Option<Value> {
        for ((body, _, _), path) in self.bodies.iter().zip(&mut self.points) {
            if let Some(p) = positions.get(3 * body..3 * body + 3) {
                path.push([p[0], p[1], p[2]]);
            }
        }
        if self.points.first().is_none_or(|p| p.len() % TRAIL_EVERY != 1) {
            return None;
        }
        let entities: Vec<Value> = self
            .bodies
            .iter()
            .zip(&self.points)
            .map(|((_, name, rgba), path)| {
                let color = json!({"r": rgba[0], "g": rgba[1], "b": rgba[2], "a": 0.8});
                // type 0: LINE_STRIP.
                let line = json!({"type": 0, "pose": pose([0.0; 3], [1.0, 0.0, 0.0, 0.0]), "thickness": 2.0,
                                  "scale_invariant": true, "points": path.iter().map(|p| v3(*p)).collect::<Vec<_>>(),
                                  "color": color, "colors": [], "indices": []});
                json!({
                    "timestamp": {"sec": stamp_ns / 1_000_000_000, "nsec": stamp_ns % 1_000_000_000},
                    "frame_id": "world", "id": format!("trail/{name}"), "lifetime": {"sec": 0, "nsec": 0},
                    "frame_locked": false, "metadata": [{"key": "trail", "value": name}],
                    "cubes": [], "spheres": [], "cylinders": [], "arrows": [], "lines": [line],
                    "triangles": [], "texts": [], "models": [],
                })
            })
            .collect();
        Some(json!({"deletions": [], "entities": entities}))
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
        let e = &scene["entities"][0];
        assert_eq!(e["frame_id"], "thigh");
        assert_eq!(e["cylinders"][0]["size"]["z"], 0.4);
        let xs: Vec<f64> =
            e["spheres"].as_array().unwrap().iter().map(|s| s["pose"]["position"]["x"].as_f64().unwrap()).collect();
        assert!((xs[0] - 0.8).abs() < 1e-12 && (xs[1] - 1.2).abs() < 1e-12, "{xs:?}");
        // The message satisfies the schema the recording stores with it (checked by
        // Python's jsonschema in the MCAP tests); here: it is valid JSON with its parts.
        assert!(serde_json::from_str::<Value>(&schema()).is_ok());
    }
}
