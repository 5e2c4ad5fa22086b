//! Ship-deck episodes as a Foxglove 3D scene (MCAP, JSON `foxglove.SceneUpdate`): the
//! sea, the hull and superstructure, the pad and its marker moving with the ship, the UAV
//! and its track, one message per decision.
//!
//! Frame `world`: x north, y west, z up (NED turned right-handed with z up), metres.
//! Channel `/ship_deck/scene`; each episode's entities carry its label, so several
//! episodes (a policy's and the baseline's) play in one file one after another.

use std::collections::BTreeMap;
use std::io::{Seek, Write};

use nalgebra::{UnitQuaternion, Vector3};
use serde_json::{Value, json};

use super::{ShipDeckEnv, ShipDeckInfo};
use crate::foxglove::{self, color, pose};
use crate::record::RecordError;

pub const SCENE_TOPIC: &str = "/ship_deck/scene";
const FRAME: &str = "world";

fn to_world(v: Vector3<f64>) -> [f64; 3] {
    [v.x, -v.y, -v.z]
}

/// A NED orientation in the z-up frame: conjugation by the half turn about x.
fn orientation(q: UnitQuaternion<f64>) -> [f64; 4] {
    [q.w, q.i, -q.j, -q.k]
}

pub struct SceneWriter<W: Write + Seek> {
    writer: mcap::Writer<W>,
    channel: u16,
    sequence: u32,
    /// Where the next episode's time starts, ns.
    offset_ns: u64,
    last_ns: u64,
    track: Vec<[f64; 3]>,
}

impl<W: Write + Seek> SceneWriter<W> {
    pub fn new(out: W) -> Result<Self, RecordError> {
        let mut writer = mcap::Writer::new(out)?;
        let schema = writer.add_schema("foxglove.SceneUpdate", "jsonschema", &foxglove::scene_update_schema())?;
        let channel = writer.add_channel(schema, SCENE_TOPIC, "json", &BTreeMap::new())?;
        Ok(Self { writer, channel, sequence: 0, offset_ns: 0, last_ns: 0, track: vec![] })
    }

    /// Start the next episode, a second after the last one ended.
    pub fn next_episode(&mut self) {
        self.offset_ns = self.last_ns + 1_000_000_000;
        self.track.clear();
    }

    /// The scene after one step of `env`, labelled `label`.
    pub fn step(&mut self, env: &ShipDeckEnv, info: &ShipDeckInfo, label: &str) -> Result<(), RecordError> {
        let ns = self.offset_ns + (info.time_s * 1e9) as u64;
        let p = &env.config().ship;
        let ship_q = orientation(UnitQuaternion::from_rotation_matrix(&info.ship.rotation()));
        let boxed = |centre: Vector3<f64>, size: [f64; 3], rgb: [f64; 3], a: f64| {
            json!({"pose": pose(to_world(info.ship.to_world(centre)), ship_q), "size": {"x": size[0], "y": size[1], "z": size[2]}, "color": color(rgb, a)})
        };
        let deck = -p.freeboard_m;
        let hull = boxed(Vector3::new(0.0, 0.0, (p.draft_m + deck) / 2.0), [p.length_m, p.beam_m, p.freeboard_m + p.draft_m], [0.55, 0.55, 0.6], 1.0);
        let sx = (p.superstructure_aft_m + p.superstructure_fore_m) / 2.0;
        let superstructure = boxed(Vector3::new(sx, 0.0, deck - p.superstructure_height_m / 2.0), [p.superstructure_fore_m - p.superstructure_aft_m, p.beam_m - 1.0, p.superstructure_height_m], [0.9, 0.9, 0.9], 1.0);
        let marker = boxed(Vector3::new(p.pad_x_m, 0.0, deck - 0.03), [p.marker_side_m, p.marker_side_m, 0.04], [0.05, 0.05, 0.05], 1.0);
        let pad = json!([{"pose": pose(to_world(info.ship.to_world(Vector3::new(p.pad_x_m, 0.0, deck - 0.01))), ship_q), "size": {"x": 2.0 * p.pad_radius_m, "y": 2.0 * p.pad_radius_m, "z": 0.02}, "bottom_scale": 1.0, "top_scale": 1.0, "color": color([1.0, 0.85, 0.1], 1.0)}]);
        let centre = info.ship.position_ned;
        let sea = json!([{"pose": pose([centre.x, -centre.y, 0.0], [1.0, 0.0, 0.0, 0.0]), "size": {"x": 400.0, "y": 400.0, "z": 0.02}, "color": color([0.1, 0.3, 0.6], 0.5)}]);
        let uav_at = to_world(info.uav.position_ned);
        self.track.push(uav_at);
        let uav_q = orientation(UnitQuaternion::from_euler_angles(0.0, 0.0, info.uav.yaw_rad));
        let uav = json!([{"pose": pose(uav_at, uav_q), "size": {"x": 0.45, "y": 0.45, "z": 0.12}, "color": color([1.0, 0.3, 0.1], 1.0)}]);
        let track = json!([{"type": 0, "pose": foxglove::IDENTITY(), "thickness": 2.0, "scale_invariant": true, "points": self.track.iter().map(|p| json!({"x": p[0], "y": p[1], "z": p[2]})).collect::<Vec<_>>(), "color": color([1.0, 0.3, 0.1], 0.9), "colors": [], "indices": []}]);
        let mut text = format!("{label}  t {:.1} s  d {:.1} m", info.time_s, info.distance_m);
        if let Some(o) = info.outcome {
            text += &format!("  {}", o.name());
        }
        let label_text = json!([{"pose": pose([uav_at[0], uav_at[1], uav_at[2] + 1.5], [1.0, 0.0, 0.0, 0.0]), "billboard": true, "font_size": 14.0, "scale_invariant": true, "color": color([1.0, 1.0, 1.0], 1.0), "text": text}]);
        let entities: Vec<Value> = vec![
            foxglove::entity(FRAME, "sea", ns, &[("cubes", sea)]),
            foxglove::entity(FRAME, "ship", ns, &[("cubes", json!([hull, superstructure, marker])), ("cylinders", pad)]),
            foxglove::entity(FRAME, "uav", ns, &[("cubes", uav), ("texts", label_text)]),
            foxglove::entity(FRAME, "track", ns, &[("lines", track)]),
        ];
        self.sequence += 1;
        let header = mcap::records::MessageHeader { channel_id: self.channel, sequence: self.sequence, log_time: ns, publish_time: ns };
        self.writer.write_to_known_channel(&header, &serde_json::to_vec(&json!({"deletions": [], "entities": entities}))?)?;
        self.last_ns = ns;
        Ok(())
    }

    pub fn finish(mut self) -> Result<(), RecordError> {
        self.writer.finish()?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::super::guidance::DeckGuidance;
    use super::super::{ShipDeckActions, ShipDeckConfig, ShipDeckOutcome};
    use super::*;
    use crate::env::Env;

    #[test]
    fn a_landing_plays_in_the_scene_with_deck_marker_and_track() {
        let mut env = ShipDeckEnv::new(ShipDeckConfig { actions: ShipDeckActions::Continuous, ..Default::default() }).unwrap();
        env.reset(Some(1), None).unwrap();
        let g = DeckGuidance::default();
        let mut buf = std::io::Cursor::new(Vec::new());
        let mut scene = SceneWriter::new(&mut buf).unwrap();
        let mut steps = 0;
        let last = loop {
            let a = g.action(&env, &Default::default()).unwrap();
            let s = env.step(&a).unwrap();
            scene.step(&env, &s.info, "baseline").unwrap();
            steps += 1;
            if s.terminated || s.truncated {
                break s;
            }
        };
        assert_eq!(last.info.outcome, Some(ShipDeckOutcome::Landed));
        scene.finish().unwrap();
        let bytes = buf.into_inner();
        let messages: Vec<Value> = mcap::MessageStream::new(&bytes).unwrap().map(|m| serde_json::from_slice(&m.unwrap().data).unwrap()).collect();
        assert_eq!(messages.len(), steps);
        let end = &messages[steps - 1]["entities"];
        let ids: Vec<&str> = end.as_array().unwrap().iter().map(|e| e["id"].as_str().unwrap()).collect();
        assert_eq!(ids, ["sea", "ship", "uav", "track"]);
        assert_eq!(end[1]["cubes"].as_array().unwrap().len(), 3, "hull, superstructure, marker");
        assert_eq!(end[3]["lines"][0]["points"].as_array().unwrap().len(), steps, "the track so far");
        // At touchdown the UAV sits on the marker: z is the deck's height (up), 2 m.
        let (uav, marker) = (&end[2]["cubes"][0]["pose"]["position"], &end[1]["cubes"][2]["pose"]["position"]);
        assert!((uav["z"].as_f64().unwrap() - 2.0).abs() < 0.05 && (uav["x"].as_f64().unwrap() - marker["x"].as_f64().unwrap()).abs() < 0.5, "{uav} {marker}");
        assert!(end[2]["texts"][0]["text"].as_str().unwrap().ends_with("landed"));
    }
}
