//! Views: each is a struct holding only UI state and a `ui()` method; none touches a socket.

mod camera;
mod connect;

pub use camera::CameraView;
pub use connect::{ConnectAction, ConnectView};
