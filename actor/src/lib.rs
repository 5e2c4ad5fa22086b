//! Glidepath actor: the simulators and environments an actor process runs.
//!
//! - [`fdm`]: flight-dynamics core (6-DoF, atmosphere, wind, aircraft data, autopilot).
//! - [`env`]: the Gymnasium-style environment interface, the glide guidance environments
//!   of paper 004, and the vectorised runner.
//! - [`guidance`]: the classical (non-learning) baseline guidance.
//! - [`record`]: MCAP episode recording; [`resimulation`]: re-simulating a recorded episode.
//! - [`pilot`]: PILOT's ADS-B import (paper 000).

pub mod env;
pub mod fdm;
pub mod demo;
pub mod guidance;
pub mod pilot;
pub mod f16_record;
pub mod foxglove;
pub mod record;
pub mod resimulation;
