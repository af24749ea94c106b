//! One module per resource, each owning its routes.

pub mod health;
pub mod jobs;
pub mod page;
pub mod upload;
