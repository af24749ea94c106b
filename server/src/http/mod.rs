//! One module per resource, each owning its routes.

pub mod health;
pub mod jobs;
pub mod metrics;
pub mod page;
pub mod stages;
pub mod upload;
pub mod uploads;
