//! Foxglove's 3D panel as JSON: the pieces of a `foxglove.SceneUpdate` message (its
//! schema is recognised by name; the JSON schema written beside it only documents).

use serde_json::{Value, json};

/// The `foxglove.SceneUpdate` schema as written to an MCAP file.
pub fn scene_update_schema() -> Vec<u8> {
    json!({"title": "foxglove.SceneUpdate", "type": "object", "properties": {"deletions": {"type": "array"}, "entities": {"type": "array"}}}).to_string().into_bytes()
}

pub fn time(ns: u64) -> Value {
    json!({"sec": ns / 1_000_000_000, "nsec": ns % 1_000_000_000})
}

pub fn color(rgb: [f64; 3], a: f64) -> Value {
    json!({"r": rgb[0], "g": rgb[1], "b": rgb[2], "a": a})
}

pub const IDENTITY: fn() -> Value = || pose([0.0; 3], [1.0, 0.0, 0.0, 0.0]);

/// A pose from a position and a quaternion (w, x, y, z).
pub fn pose(p: [f64; 3], q: [f64; 4]) -> Value {
    json!({"position": {"x": p[0], "y": p[1], "z": p[2]}, "orientation": {"w": q[0], "x": q[1], "y": q[2], "z": q[3]}})
}

/// An entity in `frame` with only the primitives given (every other list empty, as the
/// schema has them). Lifetime 0 keeps it until an entity of the same id replaces it.
pub fn entity(frame: &str, id: &str, ns: u64, primitives: &[(&str, Value)]) -> Value {
    let mut e = json!({
        "timestamp": time(ns), "frame_id": frame, "id": id, "lifetime": time(0), "frame_locked": false, "metadata": [],
        "arrows": [], "cubes": [], "spheres": [], "cylinders": [], "lines": [], "triangles": [], "texts": [], "models": []
    });
    for (kind, v) in primitives {
        e[*kind] = v.clone();
    }
    e
}
