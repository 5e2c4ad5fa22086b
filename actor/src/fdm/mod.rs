//! Flight-dynamics core: 6-DoF rigid body, ISA atmosphere, wind and turbulence, aircraft
//! data, trim and the inner-loop autopilot; the F-16 of paper 003 (`f16`) and the CALC
//! transport of paper 001 (`transport`) on the same core; paper 002's velocity-commanded
//! multirotor (`multirotor`) and the ship it lands on (`sea`).

pub mod aero;
pub mod aircraft;
pub mod atmosphere;
pub mod autopilot;
pub mod coefficients;
pub mod f16;
pub mod geo;
pub mod multirotor;
pub mod rigid_body;
pub mod sea;
pub mod sim;
pub mod transport;
pub mod trim;
pub mod units;
pub mod wind;

pub use aero::{AirData, Controls};
pub use aircraft::{Aircraft, AircraftError};
pub use atmosphere::Atmosphere;
pub use autopilot::{wrap_pi, Autopilot, AutopilotConfig};
pub use geo::{Geodetic, NedOrigin};
pub use rigid_body::RigidBodyState;
pub use sim::{FlightState, SimConfig, Simulation};
pub use trim::{trim_glide, GlideTrim};
pub use wind::{TurbulenceConfig, WindConfig};
