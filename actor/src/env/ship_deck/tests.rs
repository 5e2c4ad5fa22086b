use super::guidance::DeckGuidance;
use super::*;

fn calm() -> ShipDeckConfig {
    ShipDeckConfig::default()
}

fn env(config: ShipDeckConfig) -> ShipDeckEnv {
    ShipDeckEnv::new(config).expect("env")
}

fn start(forward_m: f64, starboard_m: f64, height_m: f64) -> ShipDeckStart {
    ShipDeckStart { forward_m, starboard_m, height_m, yaw_from_ship_deg: 0.0, speed_mps: 0.0 }
}

/// Fly the baseline to the end of the episode; the last step.
fn fly_baseline(e: &mut ShipDeckEnv, seed: u64, from: Option<&ShipDeckStart>) -> Step<ShipDeckInfo> {
    e.reset(Some(seed), from).expect("reset");
    let g = DeckGuidance::default();
    let mut held = VelocityCommand::default();
    loop {
        let a = g.action(e, &held).expect("running");
        let s = e.step(&a).expect("step");
        held = s.info.command;
        if s.terminated || s.truncated {
            return s;
        }
    }
}

#[test]
fn table_1_actions_step_the_held_command_and_clip_it() {
    let mut e = env(calm());
    e.reset(Some(0), Some(&start(30.0, 0.0, 10.0))).unwrap();
    let step = |e: &mut ShipDeckEnv, a: u32| e.step(&[a as f32]).unwrap().info.command;
    let c0 = step(&mut e, 8);
    assert_eq!(c0, VelocityCommand::default(), "hover keeps the (still) command");
    let deg = |c: &VelocityCommand| c.yaw_rate_rad_s.to_degrees();
    let expect = [(0, (0.25, 0.0, 0.0, 0.0)), (1, (0.25, 0.25, 0.0, 0.0)), (2, (0.25, 0.25, 0.25, 0.0)), (3, (0.0, 0.25, 0.25, 0.0)), (4, (0.0, 0.0, 0.25, 0.0)), (5, (0.0, 0.0, 0.0, 0.0)), (6, (0.0, 0.0, 0.0, 1.0)), (7, (0.0, 0.0, 0.0, 0.0))];
    for (a, (f, r, u, y)) in expect {
        let c = step(&mut e, a);
        assert!((c.forward_mps - f).abs() < 1e-12 && (c.right_mps - r).abs() < 1e-12 && (c.up_mps - u).abs() < 1e-12 && (deg(&c) - y).abs() < 1e-9, "action {a}: {c:?}");
    }
    for _ in 0..30 {
        step(&mut e, 0);
    }
    for _ in 0..10 {
        step(&mut e, 6);
    }
    let c = step(&mut e, 8);
    assert!((c.forward_mps - 5.0).abs() < 1e-12 && (deg(&c) - 5.0).abs() < 1e-9, "clipped to ±5: {c:?}");
    assert!(matches!(e.step(&[9.0]), Err(EnvError::InvalidAction { .. })));
    assert!(matches!(e.step(&[1.5]), Err(EnvError::InvalidAction { .. })));
}

#[test]
fn the_continuous_variant_scales_by_five_and_clips_to_its_box() {
    let mut e = env(ShipDeckConfig { actions: ShipDeckActions::Continuous, ..calm() });
    assert_eq!(*e.action_space(), Space::uniform_box(4, -1.0, 1.0));
    e.reset(Some(0), Some(&start(30.0, 0.0, 10.0))).unwrap();
    let c = e.step(&[0.5, -2.0, 0.1, 1.0]).unwrap().info.command;
    assert!((c.forward_mps - 2.5).abs() < 1e-6 && (c.right_mps + 5.0).abs() < 1e-9 && (c.up_mps - 0.5).abs() < 1e-6 && (c.yaw_rate_rad_s.to_degrees() - 5.0).abs() < 1e-9, "{c:?}");
    assert!(e.step(&[0.0, 0.0, f32::NAN, 0.0]).is_err() && e.step(&[0.0]).is_err());
}

#[test]
fn resets_follow_the_settings_and_repeat_for_a_seed() {
    let mut e = env(calm());
    for seed in 0..40 {
        e.reset(Some(seed), None).unwrap();
        let (uav, ship, _) = e.world().unwrap();
        let pose = ship.pose(0.0);
        let pad = pose.to_world(e.pad_ship());
        let s = uav.state();
        let d = (s.position_ned - pad).xy().norm();
        let h = pad.z - s.position_ned.z;
        assert!(d <= 160.0 + 1e-9, "seed {seed}: {d} m");
        assert!((5.0..=20.0).contains(&h) || (h >= 8.0 && d < 25.0), "seed {seed}: {h} m above the deck at {d} m");
        assert!((s.velocity_ned.norm() - 1.0).abs() < 1e-9);
    }
    let names = ShipDeckObservation::Relative.names();
    let run = |seed| {
        let mut e = env(ShipDeckConfig { settings: ShipDeckSettings { sea_state_min: 4, sea_state_max: 4, vessel_speed_mps: 5.0, turbulence_w20_mps: 8.0, ..Default::default() }, ..calm() });
        let mut obs = vec![e.reset(Some(seed), None).unwrap()];
        for i in 0..50 {
            obs.push(e.step(&[(i % 9) as f32]).unwrap().obs);
        }
        obs
    };
    let (a, b, c) = (run(3), run(3), run(4));
    assert_eq!(a, b);
    assert_ne!(a, c);
    assert_eq!(a[0].len(), names.len());
    assert_eq!(env(ShipDeckConfig { observation: ShipDeckObservation::Paper, ..calm() }).observation_space().flat_dim(), 8);
}

#[test]
fn the_reward_is_the_sum_of_section_4_2_5_s_terms() {
    // Hovering 30 m ahead of the pad, 10 m up, facing away: no marker, no obstacle ahead.
    let mut e = env(calm());
    e.reset(Some(1), Some(&ShipDeckStart { yaw_from_ship_deg: 0.0, ..start(40.0, 20.0, 10.0) })).unwrap();
    let s = e.step(&[8.0]).unwrap();
    let m = 4500.0;
    assert!(!s.info.marker_visible && s.obs[6] == 1.0, "{:?}", s.obs);
    let want = -1.0 / m - s.info.distance_m / (200.0 * m);
    assert!((s.reward - want).abs() < 1e-12, "{} against {want}", s.reward);
    // Above the pad looking down at it, facing aft (away from the superstructure): the
    // marker bonus cancels the time penalty.
    e.reset(Some(1), Some(&ShipDeckStart { yaw_from_ship_deg: 180.0, ..start(0.0, 0.0, 4.0) })).unwrap();
    let s = e.step(&[8.0]).unwrap();
    assert!(s.info.marker_visible && s.obs[7] == 1.0);
    let want = -s.info.distance_m / (200.0 * m);
    assert!((s.reward - want).abs() < 1e-9, "{} against {want}", s.reward);
    // Facing the superstructure from 6 m aft of it, at its height: the frontal sensor.
    let aft = ShipParams::default().superstructure_aft_m - ShipParams::default().pad_x_m;
    e.reset(Some(1), Some(&start(aft - 6.0, 0.0, 3.0))).unwrap();
    let s = e.step(&[8.0]).unwrap();
    let front = s.obs[6] * 20.0;
    assert!((front - 6.0).abs() < 0.1, "front distance {front} m");
    let penalty = (1.0 / front as f64) / m;
    let want = -1.0 / m - s.info.distance_m / (200.0 * m) - penalty + if s.info.marker_visible { 1.0 / m } else { 0.0 };
    assert!((s.reward - want).abs() < 1e-6, "{} against {want}", s.reward);
}

#[test]
fn potential_shaping_pays_the_distance_closed() {
    let plain = ShipDeckConfig { actions: ShipDeckActions::Continuous, ..calm() };
    let shaped = ShipDeckConfig { shaping_per_m: 0.05, ..plain.clone() };
    let run = |c: ShipDeckConfig| {
        let mut e = env(c);
        e.reset(Some(4), Some(&start(60.0, 0.0, 10.0))).unwrap();
        let d0 = e.sense(e.episode.as_ref().unwrap()).distance;
        let (mut ret, mut d) = (0.0, d0);
        for _ in 0..50 {
            let s = e.step(&[-0.6, 0.0, 0.0, 0.0]).unwrap();
            ret += s.reward;
            d = s.info.distance_m;
        }
        (ret, d0 - d)
    };
    let ((a, _), (b, closed)) = (run(plain), run(shaped));
    assert!(closed > 5.0 && (b - a - 0.05 * closed).abs() < 1e-9, "{a} {b} {closed}");
}

#[test]
fn the_step_limit_is_a_failure_and_the_curriculum_sets_it() {
    let mut e = env(calm());
    let mut named = BTreeMap::new();
    named.insert("max_steps".to_string(), 5.0);
    e.apply_settings(&named).unwrap();
    e.reset(Some(0), Some(&start(50.0, 0.0, 10.0))).unwrap();
    let mut last = None;
    for _ in 0..5 {
        last = Some(e.step(&[8.0]).unwrap());
    }
    let s = last.unwrap();
    assert!(s.truncated && !s.terminated && s.info.outcome == Some(ShipDeckOutcome::TimeLimit));
    assert!(s.reward < -10.0 + 1e-9 && s.reward > -10.5, "{}", s.reward);
    assert_eq!(e.step(&[8.0]).unwrap_err(), EnvError::NeedsReset);
    assert_eq!(ShipDeckEnv::outcome(&s.info), Some(("time_limit", false)));
}

/// Continuous commands held from a chosen start until the episode ends.
fn hold(e: &mut ShipDeckEnv, from: &ShipDeckStart, action: [f32; 4]) -> Step<ShipDeckInfo> {
    e.reset(Some(2), Some(from)).unwrap();
    loop {
        let s = e.step(&action).unwrap();
        if s.terminated || s.truncated {
            return s;
        }
    }
}

#[test]
fn touchdowns_are_judged_by_place_speed_and_the_marker() {
    let mut e = env(ShipDeckConfig { actions: ShipDeckActions::Continuous, ..calm() });
    let s = hold(&mut e, &start(0.0, 0.0, 2.0), [0.0, 0.0, -0.06, 0.0]);
    assert_eq!(s.info.outcome, Some(ShipDeckOutcome::Landed), "{:?}", s.info.touchdown);
    let t = s.info.touchdown.unwrap();
    assert!(t.position_error_m < 0.05 && (t.relative_descent_mps - 0.3).abs() < 0.02 && t.marker_visible, "{t:?}");
    assert!(s.reward > 9.9 && s.terminated);
    assert_eq!(ShipDeckEnv::outcome(&s.info), Some(("landed", true)));
    // The same touchdown under a stricter limit, set by name as a curriculum phase sets it.
    e.apply_settings(&BTreeMap::from([("max_touchdown_descent_mps".to_string(), 0.25)])).unwrap();
    let s = hold(&mut e, &start(0.0, 0.0, 2.0), [0.0, 0.0, -0.06, 0.0]);
    assert_eq!(s.info.outcome, Some(ShipDeckOutcome::HardLanding), "{:?}", s.info.touchdown);
    assert!((s.info.touchdown.unwrap().relative_descent_mps - 0.3).abs() < 0.02 && s.reward < -9.9);
    e.apply_settings(&BTreeMap::from([("max_touchdown_descent_mps".to_string(), 0.5)])).unwrap();
    let s = hold(&mut e, &start(0.0, 0.0, 3.0), [0.0, 0.0, -0.3, 0.0]);
    assert_eq!(s.info.outcome, Some(ShipDeckOutcome::HardLanding));
    assert!(s.info.touchdown.unwrap().relative_descent_mps > 1.0 && s.reward < -9.9);
    let s = hold(&mut e, &start(6.0, 0.0, 2.0), [0.0, 0.0, -0.06, 0.0]);
    assert_eq!(s.info.outcome, Some(ShipDeckOutcome::OffPad));
    // On the pad, 2 m forward of its centre, facing forward (away from it): the forward
    // camera misses it.
    let s = hold(&mut e, &start(2.0, 0.0, 0.3), [0.0, 0.0, -0.06, 0.0]);
    assert_eq!(s.info.outcome, Some(ShipDeckOutcome::MarkerNotVisible), "{:?}", s.info.touchdown);
    let s = hold(&mut e, &start(0.0, 12.0, 5.0), [0.0, 0.0, -0.2, 0.0]);
    assert_eq!(s.info.outcome, Some(ShipDeckOutcome::Ocean));
    assert!(s.obs[5] == 1.0, "the collision flag");
    let aft = ShipParams::default().superstructure_aft_m - ShipParams::default().pad_x_m;
    let s = hold(&mut e, &start(aft - 3.0, 0.0, 3.0), [0.4, 0.0, 0.0, 0.0]);
    assert_eq!(s.info.outcome, Some(ShipDeckOutcome::Superstructure));
    // Flying into the hull's side below the deck from outside it.
    let s = hold(&mut e, &start(0.0, 6.0, 0.5), [0.0, 0.0, -0.16, 0.0]);
    assert!(matches!(s.info.outcome, Some(ShipDeckOutcome::Ocean)));
    let s = hold(&mut e, &start(0.0, 0.0, 30.0), [0.0, 0.0, 1.0, 0.0]);
    assert_eq!(s.info.outcome, Some(ShipDeckOutcome::Ceiling));
    let s = hold(&mut e, &start(150.0, 0.0, 10.0), [1.0, 0.0, 0.0, 0.0]);
    assert_eq!(s.info.outcome, Some(ShipDeckOutcome::OutOfBounds));
}

#[test]
fn the_deck_heaves_at_sea_state_4_and_the_ship_makes_its_speed() {
    let mut e = env(ShipDeckConfig { settings: ShipDeckSettings { sea_state_min: 4, sea_state_max: 4, vessel_speed_mps: 5.0, ..Default::default() }, ..calm() });
    e.reset(Some(5), Some(&start(0.0, 0.0, 8.0))).unwrap();
    let (mut lo, mut hi) = (f64::MAX, f64::MIN);
    let mut first = None;
    for _ in 0..200 {
        let s = e.step(&[8.0]).unwrap();
        let z = s.info.pad_ned.z;
        lo = lo.min(z);
        hi = hi.max(z);
        first.get_or_insert(s.info.ship.position_ned);
        if s.terminated {
            break;
        }
    }
    assert!(hi - lo > 0.3, "the pad heaves {} m", hi - lo);
    let (_, ship, t) = e.world().unwrap();
    let moved = (ship.pose(t).position_ned - first.unwrap()).xy().norm();
    assert!((moved - 5.0 * (t - 0.1)).abs() < 0.01, "{moved} m in {t} s");
}

#[test]
fn the_relative_observation_carries_the_decks_heave_rate_and_acceleration() {
    let mut e = env(ShipDeckConfig { settings: ShipDeckSettings { sea_state_min: 5, sea_state_max: 5, ..Default::default() }, ..calm() });
    let names = ShipDeckObservation::Relative.names();
    let at = |n: &str| names.iter().position(|m| *m == n).expect(n);
    let (v_up, pad_v_up, pad_a_up) = (at("v_up"), at("pad_v_up"), at("pad_a_up"));
    let first = e.reset(Some(3), Some(&start(0.0, 0.0, 8.0))).unwrap();
    // The deck's own vertical speed: the pad's relative to the UAV plus the UAV's.
    let deck_v = |o: &[f32]| f64::from(o[pad_v_up] + o[v_up]) * MAX_SPEED_MPS;
    let mut obs = vec![first];
    for _ in 0..80 {
        obs.push(e.step(&[8.0]).unwrap().obs);
    }
    let dt = e.config().decision_interval_s;
    let (mut err2, mut sig2) = (0.0, 0.0);
    for w in obs.windows(3) {
        let differenced = (deck_v(&w[2]) - deck_v(&w[0])) / (2.0 * dt);
        let reported = f64::from(w[1][pad_a_up]) * G_MPS2;
        err2 += (differenced - reported).powi(2);
        sig2 += reported.powi(2);
    }
    assert!(sig2.sqrt() / (obs.len() as f64).sqrt() > 0.1, "the deck accelerates at sea state 5: rms {} m/s²", (sig2 / obs.len() as f64).sqrt());
    assert!(err2 < 0.01 * sig2, "the reported acceleration is the heave rate's slope: error² {err2} vs signal² {sig2}");
}

#[test]
fn the_relative_observation_repeats_the_pads_height_and_closing_speed_at_touchdown_scale() {
    let mut e = env(ShipDeckConfig { settings: ShipDeckSettings { sea_state_min: 5, sea_state_max: 5, ..Default::default() }, ..calm() });
    let names = ShipDeckObservation::Relative.names();
    let at = |n: &str| names.iter().position(|m| *m == n).expect(n);
    let (up, v_up, up_near, v_up_near) = (at("pad_up"), at("pad_v_up"), at("pad_up_near"), at("pad_v_up_near"));
    let mut obs = vec![e.reset(Some(3), Some(&start(0.0, 0.0, 8.0))).unwrap()];
    // Down at one of Table 1's steps (0.25 m/s) until the deck is reached: from 8 m
    // (clamped) into the last metres.
    for i in 0..400 {
        let step = e.step(&[if i == 0 { 5.0 } else { 8.0 }]).unwrap();
        obs.push(step.obs);
        if step.terminated || step.truncated {
            break;
        }
    }
    let (mut clamped, mut near) = (0, 0);
    for o in &obs {
        let (h, v) = (f64::from(o[up]) * 50.0, f64::from(o[v_up]) * MAX_SPEED_MPS);
        assert!((f64::from(o[up_near]) - (h / 5.0).clamp(-1.0, 1.0)).abs() < 1e-5 && (f64::from(o[v_up_near]) - v.clamp(-1.0, 1.0)).abs() < 1e-5, "{o:?}");
        if h.abs() > 5.0 { clamped += 1 } else { near += 1 }
    }
    assert!(clamped > 0 && near > 0, "the descent starts above the clamp and ends inside it: {clamped} / {near}");
}

fn imaging(config: ShipDeckConfig) -> ShipDeckConfig {
    ShipDeckConfig { observation: ShipDeckObservation::Image, renderer: Some(ShipDeckRenderer::Raster), ..config }
}

#[test]
fn the_image_observation_shows_sky_sea_and_the_marker_when_it_is_detected() {
    let config = ShipDeckConfig { actions: ShipDeckActions::Continuous, settings: ShipDeckSettings { sea_state_min: 4, sea_state_max: 4, vessel_speed_mps: 2.5, ..Default::default() }, ..calm() };
    let mut e = env(imaging(config.clone()));
    // The same world without the camera, stepped alongside.
    let mut twin = env(config);
    let pixels = 64 * 64;
    let features = ShipDeckObservation::Relative.names().len();
    let Space::Box { low, high } = e.observation_space().clone() else { panic!("a box") };
    assert_eq!(low.len(), pixels + features);
    assert!(low[..pixels].iter().all(|v| *v == 0.0) && high[..pixels].iter().all(|v| *v == 1.0) && low[pixels].is_infinite());
    // Far out with the camera 20° down: the horizon crosses the image 32·tan 20° = 11.6
    // rows above its centre, sky above it, sea below.
    let mut level = env(imaging(ShipDeckConfig { camera: CameraConfig { pitch_down_deg: 20.0, ..CameraConfig::default() }, ..calm() }));
    let first = level.reset(Some(2), Some(&ShipDeckStart { yaw_from_ship_deg: 90.0, ..start(-150.0, 0.0, 10.0) })).unwrap();
    let sky_rows: Vec<usize> = (0..64).filter(|r| first[r * 64..(r + 1) * 64].iter().all(|v| *v > 0.8)).collect();
    assert_eq!(sky_rows, (0..20).collect::<Vec<_>>(), "sky rows");
    assert!(first[21 * 64..pixels].iter().filter(|v| **v == 0.2).count() > 40 * 64, "sea below the horizon");
    // The baseline's approach: the marker's white pixels appear whenever the detector
    // flag is up; when it is down they are absent or only one or two, the marker spanning
    // less than the flag's 2 px.
    let flag = pixels + ShipDeckObservation::Relative.names().iter().position(|n| *n == "marker_visible").unwrap();
    let g = DeckGuidance::default();
    let mut held = VelocityCommand::default();
    let (mut obs, mut seen, mut steps) = (e.reset(Some(2), None).unwrap(), 0, 0);
    let mut twin_obs = twin.reset(Some(2), None).unwrap();
    loop {
        let white = obs[..pixels].iter().filter(|v| **v == 1.0).count();
        let visible = obs[flag] == 1.0;
        assert!(if visible { white > 0 } else { white <= 2 }, "step {steps}: flag {visible}, {white} marker pixels");
        seen += usize::from(visible);
        steps += 1;
        assert_eq!(obs[pixels..], twin_obs[..], "the features follow the picture unchanged");
        let action = g.action(&e, &held).unwrap();
        twin_obs = twin.step(&action).unwrap().obs;
        let s = e.step(&action).unwrap();
        held = s.info.command;
        obs = s.obs;
        if s.terminated || s.truncated {
            assert_eq!(s.info.outcome, Some(ShipDeckOutcome::Landed));
            break;
        }
    }
    assert!(seen > 100, "the marker detected on {seen} of {steps} steps");
}

#[test]
fn an_image_asked_of_an_env_without_a_renderer_is_refused_by_name() {
    let err = ShipDeckEnv::new(ShipDeckConfig { observation: ShipDeckObservation::Image, ..calm() }).err().expect("refused").to_string();
    assert!(err.contains("observation") && err.contains("renderer"), "{err}");
}

#[test]
fn the_baseline_lands_on_a_calm_deck_and_on_a_moving_one() {
    let mut e = env(ShipDeckConfig { actions: ShipDeckActions::Continuous, ..calm() });
    let landed = (0..6).filter(|&seed| fly_baseline(&mut e, seed, None).info.outcome == Some(ShipDeckOutcome::Landed)).count();
    assert_eq!(landed, 6, "calm, stationary deck");
    let sea = ShipDeckSettings { sea_state_min: 4, sea_state_max: 4, vessel_speed_mps: 2.5, turbulence_w20_mps: 8.0, wind_speed_mps: 4.0, ..Default::default() };
    let mut e = env(ShipDeckConfig { actions: ShipDeckActions::Continuous, settings: sea, ..calm() });
    let outcomes: Vec<_> = (0..20).map(|seed| fly_baseline(&mut e, seed, None).info.outcome).collect();
    assert!(outcomes.iter().filter(|o| **o == Some(ShipDeckOutcome::Landed)).count() >= 19, "{outcomes:?}");
    // The same law through Table 1's steps.
    let mut e = env(calm());
    let landed = (0..4).filter(|&seed| fly_baseline(&mut e, seed, None).info.outcome == Some(ShipDeckOutcome::Landed)).count();
    assert!(landed >= 3, "discrete: {landed} of 4");
}

#[test]
fn bad_settings_are_refused_by_name() {
    let err = |c: ShipDeckConfig| ShipDeckEnv::new(c).err().expect("refused").to_string();
    let sea = |s: ShipDeckSettings| ShipDeckConfig { settings: s, ..calm() };
    let e = err(sea(ShipDeckSettings { sea_state_max: 7, ..Default::default() }));
    assert!(e.contains("sea_state_max") && e.contains("outside the model's range"), "{e}");
    let e = err(sea(ShipDeckSettings { vessel_speed_mps: 12.0, ..Default::default() }));
    assert!(e.contains("vessel_speed_mps") && e.contains("beyond the vessel's limits"), "{e}");
    assert!(err(sea(ShipDeckSettings { sea_state_min: 3, sea_state_max: 2, ..Default::default() })).contains("sea_state_min"));
    for limit in [0.0, -0.5, f64::NAN] {
        assert!(err(sea(ShipDeckSettings { max_touchdown_descent_mps: limit, ..Default::default() })).contains("max_touchdown_descent_mps"));
    }
    assert!(err(ShipDeckConfig { ship: ShipParams { pad_radius_m: 0.5, marker_side_m: 1.5, ..Default::default() }, ..calm() }).contains("ship.marker_side_m"));
    let parsed: Result<ShipDeckConfig, _> = toml::from_str("observation = \"relative\"\nsea_state = 4");
    assert!(parsed.unwrap_err().to_string().contains("sea_state"));
    let mut e = env(calm());
    let mut named = BTreeMap::new();
    named.insert("sea_state_max".to_string(), 2.5);
    assert!(e.apply_settings(&named).unwrap_err().to_string().contains("whole number"));
    named.clear();
    named.insert("wave_height".to_string(), 1.0);
    assert!(e.apply_settings(&named).unwrap_err().to_string().contains("wave_height"));
    assert_eq!(e.settings(), &ShipDeckSettings::default(), "a refused setting changes nothing");
}

