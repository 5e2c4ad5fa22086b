//! Paper 000 Fig. 6 as a Foxglove scene: expert and agent approaches in 3-D, written to
//! MCAP (JSON messages with `foxglove.*` schema names, which Foxglove's 3D panel draws).
//!
//! Frame `runway`: x along the final-approach course towards the threshold (metres, the
//! threshold at 0, the approach at negative x), y the cross-track offset (metres, right of
//! the centreline positive, as XTE), z the height above the runway (metres) times
//! [`VERTICAL_EXAGGERATION`] — 3,000 ft over 15 NM is a 2° slope, flat at true scale.
//! Channels:
//! - `/pilot/tracks` (`foxglove.SceneUpdate`): one message at time 0 with every
//!   trajectory as a line strip, coloured by who flew it, and a threshold marker.
//! - `/pilot/aircraft` (`foxglove.SceneUpdate`): one message per second of flight with a
//!   sphere where each trajectory is at that second, so the approaches play side by side.

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use serde_json::{Value, json};

use super::features::STATE_DIM;
use crate::foxglove::{self, color, IDENTITY};
use crate::record::RecordError;

pub const TRACKS_TOPIC: &str = "/pilot/tracks";
pub const AIRCRAFT_TOPIC: &str = "/pilot/aircraft";
pub const VERTICAL_EXAGGERATION: f64 = 5.0;

const FRAME: &str = "runway";
const METRES_PER_NM: f64 = 1852.0;
const METRES_PER_FT: f64 = 0.3048;

/// Trajectories flown by one controller (or the experts), drawn in one colour.
pub struct TrajectorySet<'a> {
    pub name: &'a str,
    /// Red, green, blue in [0, 1].
    pub rgb: [f64; 3],
    pub trajectories: &'a [Vec<[f64; STATE_DIM]>],
}

/// A state's position in the `runway` frame.
pub fn position(s: &[f64; STATE_DIM]) -> Value {
    json!({"x": -s[0] * METRES_PER_NM, "y": s[1] * METRES_PER_NM, "z": s[2] * METRES_PER_FT * VERTICAL_EXAGGERATION})
}

fn entity(id: &str, ns: u64, primitives: &[(&str, Value)]) -> Value {
    foxglove::entity(FRAME, id, ns, primitives)
}

/// Write the scene of `sets` to `out`.
pub fn write_scene<W: Write + Seek>(out: W, sets: &[TrajectorySet]) -> Result<(), RecordError> {
    let mut writer = mcap::Writer::new(out)?;
    let s = writer.add_schema("foxglove.SceneUpdate", "jsonschema", &foxglove::scene_update_schema())?;
    let none = BTreeMap::new();
    let tracks = writer.add_channel(s, TRACKS_TOPIC, "json", &none)?;
    let aircraft = writer.add_channel(s, AIRCRAFT_TOPIC, "json", &none)?;
    let mut sequence = 0;
    let mut write = |writer: &mut mcap::Writer<W>, channel_id: u16, ns: u64, msg: &Value| -> Result<(), RecordError> {
        sequence += 1;
        let header = mcap::records::MessageHeader { channel_id, sequence, log_time: ns, publish_time: ns };
        writer.write_to_known_channel(&header, &serde_json::to_vec(msg)?)?;
        Ok(())
    };

    let mut entities = vec![entity(
        "threshold",
        0,
        &[
            ("cubes", json!([{"pose": IDENTITY(), "size": {"x": 60.0, "y": 60.0, "z": 2.0}, "color": color([1.0, 1.0, 1.0], 1.0)}])),
            ("texts", json!([{"pose": IDENTITY(), "billboard": true, "font_size": 14.0, "scale_invariant": true, "color": color([1.0, 1.0, 1.0], 1.0), "text": "threshold"}])),
        ],
    )];
    for set in sets {
        for (i, states) in set.trajectories.iter().enumerate() {
            let line = json!([{
                "type": 0, "pose": IDENTITY(), "thickness": 2.0, "scale_invariant": true,
                "points": states.iter().map(position).collect::<Vec<_>>(), "color": color(set.rgb, 0.8), "colors": [], "indices": []
            }]);
            entities.push(entity(&format!("{} {i}", set.name), 0, &[("lines", line)]));
        }
    }
    write(&mut writer, tracks, 0, &json!({"deletions": [], "entities": entities}))?;

    // States are one second apart (1 Hz data, one MDP step per second).
    let longest = sets.iter().flat_map(|s| s.trajectories.iter().map(Vec::len)).max().unwrap_or(0);
    for t in 0..longest {
        let ns = t as u64 * 1_000_000_000;
        let mut entities = Vec::new();
        for set in sets {
            let spheres: Vec<Value> = set
                .trajectories
                .iter()
                .filter_map(|states| states.get(t))
                .map(|s| json!({"pose": {"position": position(s), "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}}, "size": {"x": 150.0, "y": 150.0, "z": 150.0}, "color": color(set.rgb, 1.0)}))
                .collect();
            // Lifetime 0 keeps an entity until it is replaced: the same id every second.
            entities.push(entity(set.name, ns, &[("spheres", Value::Array(spheres))]));
        }
        write(&mut writer, aircraft, ns, &json!({"deletions": [], "entities": entities}))?;
    }
    writer.finish()?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_scene_holds_every_track_and_plays_every_second() {
        let approach = |from: f64, n: usize| -> Vec<[f64; STATE_DIM]> {
            (0..n).map(|k| {
                let mut s = [0.0; STATE_DIM];
                s[0] = from - 0.04 * k as f64;
                s[2] = s[0] * 318.0;
                s
            }).collect()
        };
        let experts = vec![approach(10.0, 30), approach(9.0, 20)];
        let agent = vec![approach(8.0, 40)];
        let sets = [
            TrajectorySet { name: "experts", rgb: [0.2, 0.4, 1.0], trajectories: &experts },
            TrajectorySet { name: "agent", rgb: [1.0, 0.5, 0.0], trajectories: &agent },
        ];
        let mut buf = std::io::Cursor::new(Vec::new());
        write_scene(&mut buf, &sets).unwrap();
        let bytes = buf.into_inner();
        let mut per_topic = BTreeMap::<String, Vec<Value>>::new();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            assert_eq!(m.channel.schema.as_ref().map(|s| s.name.as_str()), Some("foxglove.SceneUpdate"));
            per_topic.entry(m.channel.topic.clone()).or_default().push(serde_json::from_slice(&m.data).unwrap());
        }
        let tracks = &per_topic[TRACKS_TOPIC];
        assert_eq!(tracks.len(), 1);
        let entities = tracks[0]["entities"].as_array().unwrap();
        assert_eq!(entities.len(), 1 + 3, "the threshold and one line per trajectory");
        let first = &entities[1]["lines"][0]["points"][0];
        assert_eq!((first["x"].as_f64(), first["z"].as_f64()), (Some(-18_520.0), Some(10.0 * 318.0 * METRES_PER_FT * VERTICAL_EXAGGERATION)));
        // One message per second of the longest trajectory; a finished one has no sphere.
        let aircraft = &per_topic[AIRCRAFT_TOPIC];
        assert_eq!(aircraft.len(), 40);
        assert_eq!(aircraft[25]["entities"][0]["spheres"].as_array().unwrap().len(), 1, "one expert approach is over at 25 s");
        assert_eq!(aircraft[25]["entities"][1]["spheres"].as_array().unwrap().len(), 1);
    }
}
