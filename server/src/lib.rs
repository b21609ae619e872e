//! omicam: the vision server of an omnidirectional (mirror) camera robot.
//!
//! Data flows one way: a [`source`] yields camera frames; the [`vision`] pipeline turns each into
//! class masks and ranked detections; the [`core`] frame loop publishes the newest result; the
//! [`net`] server streams it to any number of clients as protocol `Frame`s; [`client`] is the
//! other end, used by `omicam watch`, the tests and the omicontrol app.
//!
//! Design decision: the vision is synchronous and pure (a function of frame and compiled
//! config), and the frame loop never waits for the network: a slow client misses frames, it
//! never slows capture or another client.

pub mod bench;
pub mod camera_control;
pub mod client;
pub mod config_edit;
pub mod core;
pub mod debug_images;
pub mod frame_message;
pub mod frame_set;
pub mod host;
pub mod ini;
pub mod link;
pub mod logging;
pub mod net;
pub mod profiles;
pub mod record;
pub mod source;
pub mod token;
pub mod watch;
pub mod workers;

pub use omicam_core::{
    atomic_file, calibrate, config, coords, exposure, field, frame, jpeg, localise, parallel, rng, vision,
};
pub use omicam_world as world;
