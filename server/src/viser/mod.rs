//! The viser-compatible viewer (`shared/design/viser-protocol.md`): the official viser 1.1.1
//! web client at `/viewer/{job_id}/`, talking to our websocket at `/viewer/{job_id}`.

pub mod job_scene;
pub mod messages;
pub mod routes;
pub mod scene;
pub mod wire;
