//! PILOT's ADS-B import on small files written here: gaps, duplicates, bad rows, jumps,
//! out-of-order rows, partial and foreign approaches, and the altitude correction.

use std::fmt::Write as _;
use std::path::PathBuf;

use glidepath_actor::pilot::adsb::{read_state_vectors, RowRejection};
use glidepath_actor::pilot::approach::{cut_approaches, k_fold_split, split_by_flight, AltitudeCorrection, DropReason, ImportConfig, ImportError, SampleRule};
use glidepath_actor::pilot::features::approach_states;
use glidepath_actor::pilot::runway::{Runway, RunwayPosition};

const HEADER: &str = "timestamp,icao24,callsign,latitude,longitude,altitude,groundspeed,track,vertical_rate,onground,squawk\n";
const T0: i64 = 1_633_608_000;

fn runway() -> Runway {
    Runway { name: "TEST 27".into(), lat_deg: 49.0, lon_deg: 2.5, elevation_ft: 300.0, course_deg: 270.0, glide_path_deg: 3.0 }
}

/// A day with QNH ≈ 1026 hPa: barometric altitudes read 350 ft low.
const BARO_LOW_FT: f64 = 350.0;

struct Flight {
    icao: &'static str,
    callsign: &'static str,
    start: i64,
    from_nm: f64,
    to_nm: f64,
    cross_nm: f64,
}

/// Rows of a straight-in 140 kt approach on the 3° path, one per second.
fn approach_rows(f: &Flight) -> Vec<(i64, String)> {
    let frame = runway().frame();
    let gs = 140.0;
    let n = ((f.from_nm - f.to_nm) / gs * 3600.0) as i64;
    (0..=n)
        .map(|k| {
            let d = f.from_nm - gs * k as f64 / 3600.0;
            let (lat, lon) = frame.geodetic(RunwayPosition { along_nm: d, cross_nm: f.cross_nm });
            let height = d * 6076.12 * 3f64.to_radians().tan();
            let baro = height + 300.0 - BARO_LOW_FT;
            let t = f.start + k;
            (t, format!("{t},{},{},{lat:.7},{lon:.7},{baro:.0},{gs},270.0,-742.0,False,1000\n", f.icao, f.callsign))
        })
        .collect()
}

fn ground_rows() -> String {
    let frame = runway().frame();
    let mut s = String::new();
    for k in 0..20 {
        let (lat, lon) = frame.geodetic(RunwayPosition { along_nm: -0.5 - 0.01 * k as f64, cross_nm: 0.2 });
        writeln!(s, "{},ground{k:02},,{lat:.7},{lon:.7},{},10.0,90.0,0.0,True,", T0 + k, 300.0 - BARO_LOW_FT).unwrap();
    }
    s
}

fn write(name: &str, text: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("glidepath-pilot-import-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let p = dir.join(name);
    std::fs::write(&p, text).unwrap();
    p
}

#[test]
fn import_cleans_cuts_and_reports_every_rule() {
    let mut text = String::from(HEADER);
    text += &ground_rows();
    // A: clean, but its rows come last-first and one is duplicated.
    let mut a = approach_rows(&Flight { icao: "aaaaaa", callsign: "AAA1", start: T0, from_nm: 16.0, to_nm: 1.0, cross_nm: 0.0 });
    a.push(a[100].clone());
    a.reverse();
    // B: a 6 s gap (filled), a position jump, a stale position, bad rows and a landing
    // on the ground after the approach.
    let mut b = approach_rows(&Flight { icao: "bbbbbb", callsign: "BBB2", start: T0 + 2000, from_nm: 15.5, to_nm: 0.8, cross_nm: 0.01 });
    b.drain(100..106);
    let jump = b[200].1.replacen(",49.0", ",49.5", 1);
    b[200].1 = jump;
    let (t, row) = b[300].clone();
    let prev_pos: Vec<&str> = b[299].1.split(',').collect();
    let mut stale: Vec<String> = row.split(',').map(str::to_string).collect();
    stale[3] = prev_pos[3].into();
    stale[4] = prev_pos[4].into();
    b[300] = (t, stale.join(","));
    b.push((T0 + 9000, format!("{},bbbbbb,BBB2,49.0,2.49,-50,120,270,0,True,\n", T0 + 2000 + b.len() as i64)));
    b.push((0, format!("{},bbbbbb,BBB2,49.0,abc,1000,140,270,-700,False,\n", T0 + 2100)));
    b.push((0, format!("{},bbbbbb,BBB2,,2.5,1000,140,270,-700,False,\n", T0 + 2101)));
    // C: a 40 s gap (dropped), D: recorded only from 8 NM (dropped), E: the parallel
    // runway 0.2 NM to the right (dropped), F: an overflight.
    let mut c = approach_rows(&Flight { icao: "cccccc", callsign: "CCC3", start: T0 + 4000, from_nm: 16.0, to_nm: 1.0, cross_nm: 0.0 });
    c.drain(150..190);
    let d = approach_rows(&Flight { icao: "dddddd", callsign: "DDD4", start: T0 + 6000, from_nm: 8.0, to_nm: 1.0, cross_nm: 0.0 });
    let e = approach_rows(&Flight { icao: "eeeeee", callsign: "EEE5", start: T0 + 7000, from_nm: 16.0, to_nm: 1.0, cross_nm: 0.2 });
    let mut fl = String::new();
    for k in 0..100 {
        writeln!(fl, "{},ffffff,FFF6,{},2.5,35000,450,0,0,False,", T0 + k, 48.5 + 0.002 * k as f64).unwrap();
    }
    for rows in [&a, &b, &c, &d, &e] {
        for (_, r) in rows.iter() {
            text += r;
        }
    }
    text += &fl;
    let (vectors, read) = read_state_vectors(&write("day.csv", &text)).unwrap();
    assert_eq!(read.rejected[&RowRejection::NotNumeric("longitude")], 1, "{read}");
    assert_eq!(read.rejected[&RowRejection::Missing("latitude")], 1, "{read}");
    assert!(read.out_of_order > 100, "{read}");

    let (approaches, report) = cut_approaches(&vectors, &runway(), &ImportConfig::default()).unwrap();
    let text = report.to_string();
    assert!((report.altitude_correction_ft - BARO_LOW_FT).abs() < 1e-9, "{text}");
    let outcome = |icao: &str| report.flights.iter().find(|f| f.flight.starts_with(icao)).unwrap();
    assert!(outcome("aaaaaa").outcome.is_ok() && outcome("bbbbbb").outcome.is_ok(), "{text}");
    assert_eq!(outcome("aaaaaa").removed[&SampleRule::Duplicate], 1);
    let rb = &outcome("bbbbbb").removed;
    assert_eq!((rb[&SampleRule::PositionJump], rb[&SampleRule::StalePosition], rb[&SampleRule::OnGround]), (1, 1, 1), "{text}");
    assert!(matches!(outcome("cccccc").outcome, Err(DropReason::Gap { seconds, .. }) if seconds > 39.0), "{text}");
    assert!(matches!(outcome("dddddd").outcome, Err(DropReason::StartsTooClose { start_nm }) if (start_nm - 8.0).abs() < 0.01), "{text}");
    assert_eq!(outcome("eeeeee").outcome, Err(DropReason::NotOnFinal));
    assert_eq!(outcome("ffffff").outcome, Err(DropReason::NotOnFinal));
    assert_eq!(report.kept(), 2);
    assert!(text.contains("dropped, gap: 1") && text.contains("position jump"), "{text}");

    // The kept approaches: 1 Hz, from inside 15 NM to the final fix, corrected heights on
    // the 3° path, the 6 s gap filled in line.
    for ap in &approaches {
        assert!(ap.fixes.windows(2).all(|w| w[1].time_s - w[0].time_s == 1.0));
        let first = ap.fixes.first().unwrap();
        assert!(first.along_nm <= 15.0 && first.along_nm > 14.9, "{}", first.along_nm);
        for x in &ap.fixes {
            let on_path = x.along_nm * 6076.12 * 3f64.to_radians().tan();
            assert!((x.height_ft - on_path).abs() < 1.0, "{} ft vs {on_path} at {} NM", x.height_ft, x.along_nm);
        }
        let s = approach_states(ap, 270.0);
        assert!(s.iter().all(|s| (s[5] - 318.0).abs() < 1.0 && s[6].abs() < 1e-6 && s[7].abs() < 1e-6));
    }
    let b = approaches.iter().find(|a| a.flight.starts_with("bbbbbb")).unwrap();
    assert_eq!(b.fixes.len(), (b.fixes.last().unwrap().time_s - b.fixes[0].time_s) as usize + 1);
}

#[test]
fn altitude_corrections_and_bad_settings_are_explained() {
    let mut text = String::from(HEADER);
    for (_, r) in approach_rows(&Flight { icao: "aaaaaa", callsign: "AAA1", start: T0, from_nm: 16.0, to_nm: 1.0, cross_nm: 0.0 }) {
        text += &r;
    }
    let (vectors, _) = read_state_vectors(&write("no-ground.csv", &text)).unwrap();
    let e = cut_approaches(&vectors, &runway(), &ImportConfig::default()).unwrap_err();
    assert!(matches!(&e, ImportError::Altitude(m) if m.contains("0 on-ground readings") && m.contains("QNH")), "{e}");
    // QNH 1026 hPa through the standard atmosphere: +346 ft (the 27 ft/hPa rule of thumb
    // gives 344).
    let qnh = ImportConfig { altitude: AltitudeCorrection::Qnh { hpa: 1026.0 }, ..ImportConfig::default() };
    let (_, report) = cut_approaches(&vectors, &runway(), &qnh).unwrap();
    assert!((report.altitude_correction_ft - 346.3).abs() < 0.1, "{}", report.altitude_correction_ft);
    let bad = ImportConfig { altitude: AltitudeCorrection::Qnh { hpa: 10.0 }, ..ImportConfig::default() };
    assert!(cut_approaches(&vectors, &runway(), &bad).unwrap_err().to_string().contains("import.altitude.hpa"));
    // A runway nobody flew to: no approach, and the report says why.
    let other = Runway { course_deg: 90.0, ..runway() };
    let offset = ImportConfig { altitude: AltitudeCorrection::Offset { ft: 350.0 }, ..ImportConfig::default() };
    let e = cut_approaches(&vectors, &other, &offset).unwrap_err().to_string();
    assert!(e.contains("no usable approach to TEST 27") && e.contains("1 not on final"), "{e}");
}

#[test]
fn flights_split_three_ways_without_sharing_a_flight() {
    let mut text = String::from(HEADER);
    text += &ground_rows();
    for i in 0..10 {
        let icao: &'static str = Box::leak(format!("a{i:05}").into_boxed_str());
        for (_, r) in approach_rows(&Flight { icao, callsign: "X", start: T0 + 1000 * i, from_nm: 16.0, to_nm: 1.0, cross_nm: 0.0 }) {
            text += &r;
        }
    }
    let (vectors, _) = read_state_vectors(&write("ten.csv", &text)).unwrap();
    let (approaches, _) = cut_approaches(&vectors, &runway(), &ImportConfig::default()).unwrap();
    assert_eq!(approaches.len(), 10);
    let s = split_by_flight(&approaches, 0.7, 0.15, 0).unwrap();
    assert_eq!((s.train.len(), s.validation.len(), s.test.len()), (6, 2, 2));
    let mut all: Vec<&String> = s.train.iter().chain(&s.validation).chain(&s.test).collect();
    all.sort();
    all.dedup();
    assert_eq!(all.len(), 10);
    assert_eq!(split_by_flight(&approaches, 0.7, 0.15, 0).unwrap(), s, "seeded");
    assert_ne!(split_by_flight(&approaches, 0.7, 0.15, 1).unwrap(), s);
    // Cross-validation: over four folds every flight is held out exactly once, never
    // trained on in its own fold.
    let mut held_out = Vec::new();
    for fold in 0..4 {
        let f = k_fold_split(&approaches, 4, fold, 0.15, 0).unwrap();
        assert!((2..=3).contains(&f.test.len()) && f.validation.len() == 2 && !f.train.is_empty(), "{f:?}");
        assert!(f.test.iter().all(|n| !f.train.contains(n) && !f.validation.contains(n)));
        held_out.extend(f.test);
    }
    held_out.sort();
    let mut names: Vec<String> = approaches.iter().map(|a| a.flight.clone()).collect();
    names.sort();
    assert_eq!(held_out, names);
    let e = k_fold_split(&approaches, 11, 0, 0.15, 0).unwrap_err();
    assert!(e.to_string().contains("10 flights cannot be split into 11 folds"), "{e}");
    assert!(k_fold_split(&approaches, 4, 4, 0.15, 0).is_err(), "the fold must be one of the folds");
}

/// Rows along straight legs between runway-frame waypoints (distance to go NM, cross NM,
/// height ft) at 140 kt, one per second.
fn path_rows(icao: &str, start: i64, waypoints: &[(f64, f64, f64)]) -> Vec<String> {
    path_rows_to(&runway(), icao, start, waypoints)
}

fn path_rows_to(runway: &Runway, icao: &str, start: i64, waypoints: &[(f64, f64, f64)]) -> Vec<String> {
    let frame = runway.frame();
    let step_nm = 140.0 / 3600.0;
    let mut rows = Vec::new();
    let mut t = start;
    for w in waypoints.windows(2) {
        let ((a0, c0, h0), (a1, c1, h1)) = (w[0], w[1]);
        let len = (a1 - a0).hypot(c1 - c0);
        // Track of the leg in the runway frame: distance to go shrinking is the course.
        let track = (runway.course_deg + (c1 - c0).atan2(a0 - a1).to_degrees()).rem_euclid(360.0);
        let n = (len / step_nm).round() as i64;
        for k in 0..n {
            let f = k as f64 / n as f64;
            let (lat, lon) = frame.geodetic(RunwayPosition { along_nm: a0 + (a1 - a0) * f, cross_nm: c0 + (c1 - c0) * f });
            let baro = h0 + (h1 - h0) * f + 300.0 - BARO_LOW_FT;
            rows.push(format!("{t},{icao},{icao},{lat:.7},{lon:.7},{baro:.0},140,{track:.1},-700,False,\n"));
            t += 1;
        }
    }
    rows
}

#[test]
fn a_downwind_leg_is_not_part_of_the_approach_and_a_gap_on_final_ends_it() {
    let mut text = String::from(HEADER);
    text += &ground_rows();
    // Downwind from 3 to 14 NM, 1 NM right of the centreline, a base leg, then final.
    for r in path_rows("dddddd", T0, &[(3.0, 1.0, 3000.0), (14.0, 1.0, 3000.0), (14.0, 0.0, 3000.0), (1.0, 0.0, 318.0)]) {
        text += &r;
    }
    // Straight in, coverage lost for 20 s at 1.5 NM, back at 1.3 NM.
    let straight = path_rows("ssssss", T0 + 5000, &[(16.0, 0.0, 5093.0), (1.0, 0.0, 318.0)]);
    let cut = straight.len() - ((0.5 * 3600.0 / 140.0) as usize);
    for (i, r) in straight.iter().enumerate() {
        if !(cut..cut + 20).contains(&i) {
            text += r;
        }
    }
    let (vectors, _) = read_state_vectors(&write("legs.csv", &text)).unwrap();
    let (approaches, report) = cut_approaches(&vectors, &runway(), &ImportConfig::default()).unwrap();
    assert_eq!(approaches.len(), 2, "{report}");
    let d = approaches.iter().find(|a| a.flight.starts_with("dddddd")).unwrap();
    let first = d.fixes[0].along_nm.hypot(d.fixes[0].cross_nm);
    assert!(first > 12.9 && first < 14.1, "the approach begins at the turn to base, not on the downwind: {first}");
    assert!(d.fixes.iter().all(|x| x.along_nm > 12.9 || x.cross_nm.abs() < 0.01), "no downwind fix kept");
    let s = approaches.iter().find(|a| a.flight.starts_with("ssssss")).unwrap();
    let last = s.fixes.last().unwrap().along_nm;
    assert!((last - 1.5).abs() < 0.05, "ends at the fix before the gap on final: {last}");
}

#[test]
fn pooled_runways_split_each_runways_flights_on_their_own() {
    use glidepath_actor::pilot::dataset::{PilotDataset, SplitConfig};
    use glidepath_actor::pilot::mdp::{EmpiricalMdp, MdpConfig};
    // The reciprocal runway, its touchdown point 0.8 NM east.
    let east = Runway { name: "TEST 09".into(), lon_deg: 2.52, course_deg: 90.0, ..runway() };
    let mut runways = String::new();
    for r in [runway(), east.clone()] {
        writeln!(runways, "[[runway]]\n{}", toml::to_string(&r).unwrap()).unwrap();
    }
    let runways = write("pool-runways.toml", &runways);
    let mut text = String::from(HEADER);
    text += &ground_rows();
    for i in 0..5 {
        for r in path_rows(&format!("w{i:05}"), T0 + 1000 * i, &[(16.0, 0.0, 5093.0), (1.0, 0.0, 318.0)]) {
            text += &r;
        }
    }
    for i in 0..2 {
        for r in path_rows_to(&east, &format!("e{i:05}"), T0 + 10_000 + 1000 * i, &[(16.0, 0.0, 5093.0), (1.0, 0.0, 318.0)]) {
            text += &r;
        }
    }
    let adsb = write("pool.csv", &text);
    let names = ["27".to_owned(), "TEST 09".to_owned()];
    let (d, _, reports) = PilotDataset::import(&adsb, &runways, &names, ImportConfig::default(), SplitConfig::default()).unwrap();
    assert_eq!((d.runways.len(), reports.len(), d.approaches.len()), (2, 2, 7));
    let count = |set: &[String], r: &str| d.set_on(set, r).count();
    // 27's five flights split three ways; 09's two, too few to split, all train.
    assert_eq!((count(&d.split.train, "TEST 27"), count(&d.split.validation, "TEST 27"), count(&d.split.test, "TEST 27")), (3, 1, 1));
    assert_eq!((count(&d.split.train, "TEST 09"), count(&d.split.validation, "TEST 09"), count(&d.split.test, "TEST 09")), (2, 0, 0));
    // Each approach is runway-relative with its own course: both fly a track error of 0.
    let train = d.with_courses(&d.split.train).unwrap();
    assert_eq!(train.iter().filter(|(_, c)| *c == 90.0).count(), 2);
    for (a, course) in &train {
        assert!(approach_states(a, *course).iter().all(|s| s[6].abs() < 0.5), "{} against {course}", a.flight);
    }
    let mdp = EmpiricalMdp::build(train, MdpConfig::default()).unwrap();
    assert_eq!(mdp.starts.len(), 5);
    // Alone, a runway too small to split is refused by name, and so is a split into more
    // folds than any runway has flights.
    let e = PilotDataset::import(&adsb, &runways, &["09".to_owned()], ImportConfig::default(), SplitConfig::default()).unwrap_err();
    assert!(e.to_string().contains("2 approaches to TEST 09 cannot be split") && e.to_string().contains("at least 3"), "{e}");
    let folds = SplitConfig { folds: 6, ..SplitConfig::default() };
    let e = PilotDataset::import(&adsb, &runways, &names, ImportConfig::default(), folds).unwrap_err();
    assert!(e.to_string().contains("5 approaches to TEST 27 cannot be split into 6 folds"), "{e}");
    let folds = SplitConfig { folds: 5, fold: 4, ..SplitConfig::default() };
    let (cv, _, _) = PilotDataset::import(&adsb, &runways, &names, ImportConfig::default(), folds).unwrap();
    let held_out = |r: &str| cv.set_on(&cv.split.test, r).count();
    assert_eq!((held_out("TEST 27"), held_out("TEST 09")), (1, 0), "leave one flight out; 09 trains only");
    // A runway named that nobody flew to, or one not defined, is refused by name.
    let e = PilotDataset::import(&adsb, &runways, &["27".to_owned(), "09".to_owned(), "TEST 99".to_owned()], ImportConfig::default(), SplitConfig::default()).unwrap_err();
    assert!(e.to_string().contains("TEST 99") && e.to_string().contains("TEST 27, TEST 09"), "{e}");
}
