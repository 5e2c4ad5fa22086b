//! Local flat-earth NED frame around a reference point, and its geodetic outputs.

use serde::{Deserialize, Serialize};

/// WGS-84 semi-major axis, m (NIMA TR8350.2).
const WGS84_A: f64 = 6_378_137.0;
/// WGS-84 first eccentricity squared.
const WGS84_E2: f64 = 6.694_379_990_14e-3;

/// Geodetic position.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Geodetic {
    pub lat_deg: f64,
    pub lon_deg: f64,
    /// Altitude above mean sea level, m.
    pub alt_m: f64,
}

/// The NED frame's origin. North and east distances map to latitude and longitude with the
/// meridian and prime-vertical radii of curvature at the origin (flat-earth approximation:
/// good to a few metres over the tens of kilometres of a glide).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NedOrigin {
    origin: Geodetic,
    m_per_rad_lat: f64,
    m_per_rad_lon: f64,
}

impl NedOrigin {
    pub fn new(origin: Geodetic) -> Self {
        let phi = origin.lat_deg.to_radians();
        let s2 = 1.0 - WGS84_E2 * phi.sin().powi(2);
        let r_meridian = WGS84_A * (1.0 - WGS84_E2) / s2.powf(1.5);
        let r_prime_vertical = WGS84_A / s2.sqrt();
        Self {
            origin,
            m_per_rad_lat: r_meridian + origin.alt_m,
            m_per_rad_lon: (r_prime_vertical + origin.alt_m) * phi.cos(),
        }
    }


    pub fn to_geodetic(&self, north_m: f64, east_m: f64, down_m: f64) -> Geodetic {
        Geodetic {
            lat_deg: self.origin.lat_deg + (north_m / self.m_per_rad_lat).to_degrees(),
            lon_deg: self.origin.lon_deg + (east_m / self.m_per_rad_lon).to_degrees(),
            alt_m: self.origin.alt_m - down_m,
        }
    }

    pub fn to_ned(&self, p: Geodetic) -> [f64; 3] {
        [
            (p.lat_deg - self.origin.lat_deg).to_radians() * self.m_per_rad_lat,
            (p.lon_deg - self.origin.lon_deg).to_radians() * self.m_per_rad_lon,
            self.origin.alt_m - p.alt_m,
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_arc_minute_of_latitude_is_about_a_nautical_mile() {
        let o = NedOrigin::new(Geodetic { lat_deg: 49.0, lon_deg: 2.5, alt_m: 0.0 });
        let p = o.to_geodetic(1852.0, 0.0, 0.0);
        // At 49° N a minute of latitude is 1853.50 m (WGS-84 meridian radius 6 371 849 m).
        assert!(((p.lat_deg - 49.0) * 60.0 - 1852.0 / 1853.50).abs() < 1e-5);
        let back = o.to_ned(o.to_geodetic(1234.5, -987.6, -300.0));
        assert!((back[0] - 1234.5).abs() < 1e-6 && (back[1] + 987.6).abs() < 1e-6 && (back[2] + 300.0).abs() < 1e-9);
    }
}
