//! One file per stage, each with one public entry point and, where it has options, a `Params`
//! with defaults and validation (house style).

pub mod dedupe;
pub mod merge;
pub mod thin;
pub mod to_world;
pub mod upsample;
