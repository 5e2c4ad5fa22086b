//! The glide guidance environments: interface contract, determinism, bad input, curriculum
//! settings, vectorised stepping, recording, and the classical baseline's performance.

use glidepath_actor::demo::{evaluate, run_demo, DemoArgs};
use glidepath_actor::env::{
    Env, EnvError, GlideConfig, GlideEnv, GlideReward, GlideSettings, GlideVariant, HeadingAction, Interval, Outcome, Space, VecEnv,
};
use glidepath_actor::guidance::{DubinsGuidance, GuidanceInput};
use glidepath_actor::record::{EpisodeRecorder, EPISODE_START_TOPIC, EPISODE_TOPIC, LOCATION_TOPIC, STEP_TOPIC};

fn env(variant: GlideVariant) -> GlideEnv {
    GlideEnv::new(GlideConfig { variant, ..GlideConfig::default() }).expect("valid config")
}

#[test]
fn spaces_match_paper_004() {
    for (variant, obs, act) in [(GlideVariant::Default, 13, 1), (GlideVariant::Wind, 16, 1), (GlideVariant::TwoActions, 17, 2)] {
        let mut e = env(variant);
        assert_eq!(e.observation_space().flat_dim(), obs);
        assert_eq!(*e.action_space(), Space::uniform_box(act, -1.0, 1.0));
        assert_eq!(e.reset(Some(1), None).unwrap().len(), obs);
    }
}

#[test]
fn same_seed_same_episode_different_seed_different_episode() {
    let run = |seed| {
        let mut e = env(GlideVariant::Wind);
        let settings = GlideSettings { turbulence_w20_kt: 15.0, ..GlideSettings::paper_phase(4) };
        let mut obs = vec![e.reset(Some(seed), Some(&settings)).unwrap()];
        for k in 0..200 {
            let a = [((k as f32) * 0.01).sin()];
            match e.step(&a) {
                Ok(s) => obs.push(s.obs),
                Err(EnvError::NeedsReset) => break,
                Err(err) => panic!("{err}"),
            }
        }
        obs
    };
    assert_eq!(run(42), run(42));
    assert_ne!(run(42)[0], run(43)[0]);
}

#[test]
fn initial_state_follows_the_settings() {
    let mut e = env(GlideVariant::Wind);
    let settings = GlideSettings {
        spawn_radius_km: 1.5,
        wind_speed_fpm: Interval::new(3000.0, 3000.0),
        initial_altitude_ft: Interval::new(2500.0, 3500.0),
        ..GlideSettings::default()
    };
    for seed in 0..50 {
        let obs = e.reset(Some(seed), Some(&settings)).unwrap();
        let horizontal_km = (obs[3].powi(2) + obs[4].powi(2)).sqrt();
        assert!(horizontal_km <= 1.5 + 1e-4, "target within the spawn radius: {horizontal_km}");
        assert!((2500.0..=3500.0).contains(&obs[7]), "height {} ft", obs[7]);
        // Wind from the east or the west at 3000 ft/min = 50 ft/s, across a north runway.
        assert!(obs[13].abs() < 1e-3 && (obs[14].abs() - 50.0).abs() < 1e-3, "wind {:?}", &obs[13..15]);
        assert!((obs[10] - 65.0 * 1.6878 * 1.046).abs() < 3.0, "TAS at best glide: {} ft/s", obs[10]);
    }
}

#[test]
fn bad_actions_and_settings_are_clear_errors() {
    let mut e = env(GlideVariant::Default);
    assert_eq!(e.step(&[0.0]), Err(EnvError::NeedsReset));
    e.reset(Some(0), None).unwrap();
    for (a, needle) in [(vec![1.5f32], "outside"), (vec![f32::NAN], "not finite"), (vec![0.0, 0.0], "expected 1")] {
        let err = e.step(&a).unwrap_err().to_string();
        assert!(err.contains(needle), "{err}");
    }
    assert!(e.step(&[0.0]).is_ok(), "a refused action leaves the episode usable");

    let bad = [
        (GlideSettings { spawn_radius_km: -1.0, ..Default::default() }, "spawn_radius_km"),
        (GlideSettings { wind_speed_fpm: Interval::new(600.0, 300.0), ..Default::default() }, "wind_speed_fpm"),
        (GlideSettings { initial_altitude_ft: Interval::new(3500.0, 2500.0), ..Default::default() }, "initial_altitude_ft"),
        (GlideSettings { wind_from_deg: vec![], ..Default::default() }, "wind_from_deg"),
        (GlideSettings { turbulence_w20_kt: f64::NAN, ..Default::default() }, "turbulence_w20_kt"),
    ];
    for (s, field) in bad {
        let err = e.set_settings(s.clone()).unwrap_err().to_string();
        assert!(err.contains(field) && err.contains("invalid environment setting"), "{err}");
        assert!(e.reset(None, Some(&s)).is_err());
    }
    assert_eq!(e.settings(), &GlideSettings::default(), "refused settings change nothing");
    let cfg = GlideConfig { agent_hz: 0.0, ..GlideConfig::default() };
    assert!(GlideEnv::new(cfg).err().unwrap().to_string().contains("agent_hz"));
}

#[test]
fn curriculum_settings_change_between_episodes_without_rebuilding() {
    let mut e = env(GlideVariant::Default);
    let near = |e: &mut GlideEnv, seed| {
        let o = e.reset(Some(seed), None).unwrap();
        (o[3].powi(2) + o[4].powi(2)).sqrt()
    };
    let d0: f32 = (0..40).map(|s| near(&mut e, s)).fold(0.0, f32::max);
    e.set_settings(GlideSettings::paper_phase(3)).unwrap();
    let d3: f32 = (0..40).map(|s| near(&mut e, s)).fold(0.0, f32::max);
    assert!(d0 <= 0.5 + 1e-4 && d3 > 1.0, "max spawn distance {d0} km then {d3} km");
}

/// The wind's direction is a curriculum setting: one interval of directions, whichever
/// bound is named, and the wind each episode draws comes from inside it.
#[test]
fn wind_directions_are_curriculum_settings() {
    use glidepath_actor::env::Tunable;
    let mut e = env(GlideVariant::Wind);
    let named = |pairs: &[(&str, f64)]| pairs.iter().map(|&(k, v)| (k.to_owned(), v)).collect::<std::collections::BTreeMap<_, _>>();
    e.apply_settings(&named(&[("wind_speed_min_fpm", 1000.0), ("wind_speed_max_fpm", 2000.0), ("wind_from_min_deg", 200.0), ("wind_from_max_deg", 220.0)])).unwrap();
    assert_eq!(e.settings().wind_from_deg, vec![Interval::new(200.0, 220.0)]);
    for seed in 0..20 {
        e.reset(Some(seed), None).unwrap();
        let from = e.wind().from_deg;
        assert!((200.0..=220.0).contains(&from), "wind from {from}°");
    }
    let e2 = e.apply_settings(&named(&[("wind_from_min_deg", 230.0)])).err().expect("min above max is refused");
    assert!(e2.to_string().contains("wind_from_deg"), "{e2}");
}

#[test]
fn runway_heading_only_rotates_the_frame() {
    let fly = |heading_deg: f64| {
        let mut e = GlideEnv::new(GlideConfig { runway_heading_deg: heading_deg, ..GlideConfig::default() }).unwrap();
        let mut obs = e.reset(Some(5), None).unwrap();
        for k in 0..150 {
            obs = e.step(&[(k as f32 * 0.02).cos() * 0.5]).unwrap().obs;
        }
        obs
    };
    let (a, b) = (fly(0.0), fly(137.0));
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        assert!((x - y).abs() < 1e-3 * x.abs().max(1.0), "obs {i}: {x} vs {y}");
    }
}

#[test]
fn vectorised_runner_steps_a_batch_and_autoresets() {
    let envs = (0..4).map(|_| env(GlideVariant::Default)).collect();
    let mut venv = VecEnv::new(envs).unwrap();
    let obs = venv.reset(Some(10)).unwrap();
    assert_eq!(obs.len(), 4 * 13);
    // The batch equals four single environments seeded 10..14.
    let mut single = env(GlideVariant::Default);
    assert_eq!(&obs[13..26], single.reset(Some(11), None).unwrap().as_slice());
    let mut finished = 0;
    for _ in 0..2000 {
        let s = venv.step(&[0.0, 0.5, -0.5, 1.0]).unwrap();
        for i in 0..4 {
            if s.terminated[i] || s.truncated[i] {
                finished += 1;
                assert!(s.infos[i].metrics.is_some() && s.final_obs[i].is_some());
                assert!((s.obs[i * 13 + 7] - 2500.0) > -1e-3, "row {i} restarted at its initial height");
            }
        }
        if finished >= 4 {
            break;
        }
    }
    assert!(finished >= 4, "every glide ends within 400 s");
    assert!(venv.step(&[0.0; 3]).unwrap_err().to_string().contains("expected 4"));
}

#[test]
fn terminal_rewards_follow_section_5_12() {
    let mut e = env(GlideVariant::Default);
    e.reset(Some(3), None).unwrap();
    // Circle at full left bank until the ground: never at target.
    let m = loop {
        let s = e.step(&[-1.0]).unwrap();
        if let Some(m) = s.info.metrics {
            break m;
        }
    };
    assert_eq!(m.outcome, Outcome::GroundContact);
    assert!(!m.at_target && m.distance_km > 0.1);
    assert!(m.time_s > 150.0 && m.time_s < 300.0, "a 2500–3500 ft glide lasts 3–5 minutes: {}", m.time_s);
}

/// The classical baseline must solve the calm task: measured 100 % at-target and 0.2°
/// heading error over 100 episodes (see BENCHMARKS.md for the demo figures). Over 30
/// episodes the thresholds leave room for a few failures.
#[test]
fn baseline_guidance_reaches_the_target_in_calm_air() {
    for variant in [GlideVariant::Default, GlideVariant::TwoActions] {
        let args = DemoArgs {
            variant, episodes: 30, wind_fpm: 0.0, spawn_radius_km: 2.0, turbulence_kt: 0.0, seed: 100, physics_hz: 120.0, mcap: None,
        };
        let t = run_demo(&args).unwrap();
        assert!(t.at_target_rate() >= 0.9, "{variant:?}: {t}");
        assert!(t.heading_error_deg().0 < 5.0, "{variant:?}: {t}");
    }
}

#[test]
fn baseline_guidance_copes_with_paper_wind() {
    let args = DemoArgs {
        variant: GlideVariant::Wind, episodes: 30, wind_fpm: 3000.0, spawn_radius_km: 2.0, turbulence_kt: 0.0, seed: 200,
        physics_hz: 120.0, mcap: None,
    };
    let t = run_demo(&args).unwrap();
    // Paper 004 Table 8 (learned TD3, 0–3000 ft/min): 15 % at-target. Measured for the
    // baseline: 76 % over 100 episodes, seed 0.
    assert!(t.at_target_rate() >= 0.5, "{t}");
    // Every episode ends one way: lined up, at the target otherwise, on the ground, or
    // out of time.
    let e = t.ends();
    assert_eq!(e.lined_up + e.at_target_not_lined_up + e.ground_contact + e.time_limit, 30, "{e:?}");
    assert_eq!(e.lined_up + e.at_target_not_lined_up, (t.at_target_rate() * 30.0).round() as usize, "{e:?}");
    assert!(e.ground_contact_turned_away <= e.ground_contact, "{e:?}");
}

#[test]
fn episodes_record_to_mcap_and_read_back() {
    let mut e = env(GlideVariant::Wind);
    e.set_settings(GlideSettings::paper_phase(2)).unwrap();
    let mut buf = std::io::Cursor::new(Vec::new());
    let mut rec = EpisodeRecorder::new(&mut buf).unwrap();
    let guidance = DubinsGuidance::default();
    let eps: Vec<_> = evaluate(&mut e, 2, 9, Some(&mut rec), |e, _| Ok(guidance.act(e))).unwrap().into_iter().map(|f| f.metrics).collect();
    rec.finish().unwrap();
    let bytes = buf.into_inner();
    let (mut steps, mut fixes, mut episodes, mut starts, mut last_time) = (0, 0, Vec::new(), Vec::new(), 0);
    for msg in mcap::MessageStream::new(&bytes).unwrap() {
        let msg = msg.unwrap();
        assert!(msg.log_time >= last_time || msg.channel.topic == EPISODE_TOPIC, "one timeline");
        last_time = last_time.max(msg.log_time);
        let v: serde_json::Value = serde_json::from_slice(&msg.data).unwrap();
        match msg.channel.topic.as_str() {
            STEP_TOPIC => {
                steps += 1;
                assert!(v["lat_deg"].is_number() && v["wind_east_mps"].is_number() && v["action"].is_array());
            }
            LOCATION_TOPIC => {
                fixes += 1;
                assert_eq!(msg.channel.schema.as_ref().unwrap().name, "foxglove.LocationFix");
            }
            EPISODE_TOPIC => episodes.push(v),
            EPISODE_START_TOPIC => starts.push(v["seed"].as_u64()),
            t => panic!("unexpected topic {t}"),
        }
    }
    assert_eq!(episodes.len(), 2);
    assert_eq!(starts, [Some(9), Some(10)], "each episode's reset seed is recorded");
    assert_eq!(steps, fixes);
    let expected_steps: f64 = eps.iter().map(|m| (m.time_s * 5.0).ceil() + 1.0).sum();
    assert!((steps as f64 - expected_steps).abs() <= 2.0, "{steps} steps vs {expected_steps}");
    assert_eq!(episodes[1]["at_target"].as_bool(), Some(eps[1].at_target));
}

/// Arriving at the target from Area 1 aligned with the runway earns 9 + r_b (Eq. 7) on top
/// of the on-track dense reward.
#[test]
fn an_aligned_arrival_earns_the_target_bonus() {
    let mut e = env(GlideVariant::Default);
    let g = DubinsGuidance::default();
    e.reset(Some(1), None).unwrap();
    let last = loop {
        let s = e.step(&g.act(&e)).unwrap();
        if s.info.metrics.is_some() {
            break s;
        }
    };
    let m = last.info.metrics.unwrap();
    assert!(m.at_target && last.info.area == 1 && m.heading_error_deg < 2.0, "{m:?}");
    assert!(last.reward > 9.0 && last.reward < 12.0, "final reward {}", last.reward);
}

/// The potential-shaped reward with γ = 1 telescopes: an episode's return is the paper's
/// sparse reward plus per_km · (d_0 − d_T). Flying away from the target costs reward
/// every step once turned away; the baseline's landing earns more than the crash.
#[test]
fn potential_reward_telescopes_and_pays_only_for_closing_on_the_target() {
    let per_km = 10.0;
    let shaped = |gamma| {
        GlideEnv::new(GlideConfig { reward: GlideReward::Potential { gamma, per_km }, ..GlideConfig::default() }).unwrap()
    };
    let mut e = shaped(1.0);
    e.reset(Some(4), None).unwrap();
    let d0 = e.geometry().distance_km;
    let (mut ret, mut step) = (0.0, 0);
    // Fly the bearing pointing away from the target.
    let m = loop {
        let g = e.geometry();
        let s = e.step(&e.action_for_heading(g.y_m.atan2(g.x_m))).unwrap();
        ret += s.reward;
        step += 1;
        if let Some(m) = s.info.metrics {
            break m;
        }
        // After the first 30 s (turned away, and far enough that the sink no longer
        // shortens the 3-D distance) every step costs reward.
        assert!(step < 150 || s.reward < 0.0, "step {step}: moving away earned {}", s.reward);
    };
    assert_eq!(m.outcome, Outcome::GroundContact);
    let sparse = -6.0 * m.distance_km;
    assert!((ret - (sparse + per_km * (d0 - m.distance_km))).abs() < 1e-6, "return {ret} vs telescoped sum");
    assert!(ret < 0.0);

    // The Dubins baseline's landing, scored the same way, beats the crash.
    let mut e = shaped(1.0);
    let guidance = DubinsGuidance::default();
    e.reset(Some(4), None).unwrap();
    let mut landed = 0.0;
    let m = loop {
        let s = e.step(&guidance.act(&e)).unwrap();
        landed += s.reward;
        if let Some(m) = s.info.metrics {
            break m;
        }
    };
    assert!(m.at_target && landed > ret + 9.0, "landing {landed} vs crash {ret}");

    let bad = GlideConfig { reward: GlideReward::Potential { gamma: 1.5, per_km }, ..GlideConfig::default() };
    assert!(GlideEnv::new(bad).err().unwrap().to_string().contains("reward.gamma"));
}

fn landing_env(heading_action: HeadingAction) -> GlideEnv {
    let reward = GlideReward::Landing { per_km: 2.0, heading_scale_deg: 30.0 };
    GlideEnv::new(GlideConfig { agent_hz: 1.0, reward, heading_action, ..GlideConfig::default() }).unwrap()
}

/// Φ of the landing reward at the env's current state, computed as the env must.
fn landing_potential(e: &GlideEnv) -> f64 {
    -2.0 * DubinsGuidance::default().approach_mismatch_m(&GuidanceInput::from_env(e), 100.0) / 1000.0
}

/// Fly one episode; its return, Φ at the start and at the end, and its metrics.
fn fly_landing(e: &mut GlideEnv, act: &dyn Fn(&GlideEnv) -> Vec<f32>) -> (f64, f64, f64, glidepath_actor::env::EpisodeMetrics) {
    let phi0 = landing_potential(e);
    let mut ret = 0.0;
    loop {
        let s = e.step(&act(e)).unwrap();
        ret += s.reward;
        if let Some(m) = s.info.metrics {
            assert!(s.terminated);
            return (ret, phi0, landing_potential(e), m);
        }
    }
}

/// The landing reward's shaping is potential-based: every episode's return is its
/// terminal value (paper-style outcome reward + Φ(s_T)) minus Φ(s₀), whatever the
/// policy did. The baseline's lined-up landing keeps nearly all of the 10 and Φ(s_T)
/// near 0; a crosswise dive into the target sphere is charged the loop back onto the
/// final, and ends below the landing.
#[test]
fn landing_reward_telescopes_and_values_a_lined_up_arrival() {
    let mut e = landing_env(HeadingAction::AboutRunway);
    e.reset(Some(4), None).unwrap();
    // Hold 270° (runway frame) until the ground.
    let (ret, phi0, phi_t, m) = fly_landing(&mut e, &|_| vec![-0.5]);
    assert!(phi0 < 0.0, "a start 2500 ft up is far from a lined-up glide: Φ {phi0}");
    assert_eq!(m.outcome, Outcome::GroundContact);
    assert!((ret - (-6.0 * m.distance_km + phi_t - phi0)).abs() < 1e-9, "return {ret}, Φ0 {phi0}, Φ_T {phi_t}");

    let guidance = DubinsGuidance::default();
    e.reset(Some(4), None).unwrap();
    let (landed, phi0, phi_t, m) = fly_landing(&mut e, &|e| guidance.act(e));
    assert!(m.at_target && m.lined_up && m.heading_error_deg < 2.0, "{m:?}");
    let outcome_reward = landed + phi0 - phi_t;
    assert!(outcome_reward > 9.0 && outcome_reward <= 10.0, "a lined-up arrival earns near 10: {outcome_reward}");
    assert!(phi_t > -0.5, "the baseline arrives with its glide matched: Φ_T {phi_t}");
    assert!(landed > ret + 9.0);

    // Straight at the target from a start beside the centreline: it arrives crosswise.
    let mut crosswise = (0..40).find_map(|seed| {
        e.reset(Some(seed), None).unwrap();
        let (ret, phi0, phi_t, m) = fly_landing(&mut e, &|e| {
            let g = e.geometry();
            e.action_for_heading((-g.y_m).atan2(-g.x_m))
        });
        (m.at_target && m.heading_error_deg > 45.0).then_some((ret - phi_t + phi0, phi_t, m))
    });
    let (outcome_reward, phi_t, m) = crosswise.take().expect("a crosswise arrival among 40 starts");
    assert!(!m.lined_up && (outcome_reward - 2.0).abs() < 1e-9, "crosswise arrival's outcome reward {outcome_reward}");
    assert!(phi_t < -2.0, "the loop back onto the final is charged: Φ_T {phi_t}");

    assert!(GlideEnv::new(GlideConfig { reward: GlideReward::Landing { per_km: 2.0, heading_scale_deg: 0.0 }, ..GlideConfig::default() })
        .err()
        .unwrap()
        .to_string()
        .contains("reward.heading_scale_deg"));
}

/// The approach mismatch stays as it was while the baseline flies its plan and grows
/// when the aircraft flies away from the runway instead.
#[test]
fn the_approach_mismatch_holds_on_the_baselines_glide_and_grows_off_it() {
    let guidance = DubinsGuidance::default();
    let mismatch = |e: &GlideEnv| guidance.approach_mismatch_m(&GuidanceInput::from_env(e), 100.0);
    let mut planned = landing_env(HeadingAction::AboutRunway);
    let mut away = landing_env(HeadingAction::AboutRunway);
    planned.reset(Some(11), None).unwrap();
    away.reset(Some(11), None).unwrap();
    let start = mismatch(&planned);
    for _ in 0..120 {
        planned.step(&guidance.act(&planned)).unwrap();
        // Hold the reciprocal of the runway heading.
        away.step(&[1.0]).unwrap();
    }
    let (on_plan, off_plan) = (mismatch(&planned), mismatch(&away));
    assert!(on_plan <= start + 100.0, "the baseline's plan: {start} m → {on_plan} m");
    assert!(off_plan > on_plan + 500.0, "flying away: {off_plan} m against {on_plan} m on the plan");
}

/// `heading_action = "about_runway"` puts the runway heading at action 0 and keeps the
/// Dubins baseline's landings as they were.
#[test]
fn the_runway_centred_heading_action_maps_zero_to_the_runway_heading() {
    let e = landing_env(HeadingAction::AboutRunway);
    assert_eq!(e.action_for_heading(0.0), vec![0.0]);
    assert!((e.action_for_heading(90f64.to_radians())[0] - 0.5).abs() < 1e-6);
    assert!((e.action_for_heading(270f64.to_radians())[0] + 0.5).abs() < 1e-6);
    let paper = landing_env(HeadingAction::Paper);
    assert_eq!(paper.action_for_heading(0.0), vec![-1.0]);
    let args = |variant| DemoArgs { variant, episodes: 10, wind_fpm: 0.0, spawn_radius_km: 2.0, turbulence_kt: 0.0, seed: 100, physics_hz: 120.0, mcap: None };
    let t = run_demo(&args(GlideVariant::Default)).unwrap();
    assert!(t.at_target_rate() >= 0.9, "{t}");
    // The baseline through the runway-centred action lands as well.
    let guidance = DubinsGuidance::default();
    let mut e = landing_env(HeadingAction::AboutRunway);
    let flights = evaluate::<std::io::Cursor<Vec<u8>>>(&mut e, 10, 100, None, |e, _| Ok(guidance.act(e))).unwrap();
    let landed = flights.iter().filter(|f| f.metrics.at_target && f.metrics.heading_error_deg < 5.0).count();
    assert!(landed >= 9, "{landed} of 10 lined-up arrivals");
    // Arrival metrics are reported: centreline, sink and speed within a glide's range.
    for f in flights.iter().filter(|f| f.metrics.at_target) {
        let m = f.metrics;
        assert!(m.cross_track_m.abs() < 100.0 && m.height_ft < 330.0, "{m:?}");
        assert!(m.sink_rate_fpm > 200.0 && m.sink_rate_fpm < 1500.0 && m.airspeed_kt > 55.0 && m.airspeed_kt < 75.0, "{m:?}");
    }
}

/// Random in-space actions under severe turbulence and the strongest paper wind never
/// produce a non-finite observation or reward.
#[test]
fn random_actions_in_severe_weather_stay_finite() {
    use rand::{Rng, SeedableRng};
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(77);
    let mut e = env(GlideVariant::TwoActions);
    let settings = GlideSettings { turbulence_w20_kt: 45.0, ..GlideSettings::paper_phase(4) };
    for ep in 0..3 {
        e.reset(Some(ep), Some(&settings)).unwrap();
        loop {
            let a = [rng.random_range(-1.0..=1.0), rng.random_range(-1.0..=1.0)];
            let s = e.step(&a).unwrap();
            assert!(s.obs.iter().all(|v| v.is_finite()) && s.reward.is_finite());
            if s.terminated || s.truncated {
                break;
            }
        }
    }
}

/// `observe_plan` appends the Dubins baseline's heading command (sin, cos) and approach
/// mismatch: a controller that flies the observed command lands as the baseline does, on
/// the same windy starts, and the plain observations are unchanged.
#[test]
fn the_observed_plan_is_the_baselines_and_flying_it_lands_like_the_baseline() {
    let config = GlideConfig {
        variant: GlideVariant::Wind,
        agent_hz: 1.0,
        heading_action: HeadingAction::AboutRunway,
        settings: GlideSettings { wind_speed_fpm: Interval::new(0.0, 3000.0), spawn_radius_km: 2.0, ..GlideSettings::default() },
        ..GlideConfig::default()
    };
    let mut plain = GlideEnv::new(config.clone()).expect("env");
    let mut planned = GlideEnv::new(GlideConfig { observe_plan: true, ..config }).expect("env");
    assert_eq!(planned.observation_space().flat_dim(), 16 + glidepath_actor::env::glide::PLAN_OBSERVATIONS);
    let (a, b) = (plain.reset(Some(3), None).expect("reset"), planned.reset(Some(3), None).expect("reset"));
    assert_eq!(&b[..16], &a[..]);
    let guidance = DubinsGuidance::default();
    let input = GuidanceInput::from_env(&planned);
    let command = guidance.heading_command(&input);
    assert_eq!(&b[16..], &[command.sin() as f32, command.cos() as f32, (guidance.approach_mismatch_m(&input, 100.0) / 1000.0) as f32]);
    let baseline = evaluate::<std::io::Cursor<Vec<u8>>>(&mut plain, 10, 500, None, |e, _| Ok(guidance.act(e))).expect("baseline");
    let follower = evaluate::<std::io::Cursor<Vec<u8>>>(&mut planned, 10, 500, None, |e, obs| Ok(e.action_for_heading(f64::from(obs[16]).atan2(f64::from(obs[17]))))).expect("follower");
    for (x, y) in baseline.iter().zip(&follower) {
        assert_eq!(x.metrics.outcome, y.metrics.outcome);
        assert!((x.metrics.heading_error_deg - y.metrics.heading_error_deg).abs() < 1.0, "{:?} vs {:?}", x.metrics, y.metrics);
    }
}
