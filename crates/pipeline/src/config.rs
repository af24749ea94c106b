use crate::PipelineError;
use crate::stages::{dedupe, thin, upsample};
use scanforge_geom::{Aabb, PointCloud};
use serde::{Deserialize, Serialize};

/// A job's pipeline configuration: one section per stage. Unknown keys are errors.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize, utoipa::ToSchema)]
#[serde(default, deny_unknown_fields)]
pub struct PipelineConfig {
    pub thin: thin::Params,
    pub dedupe: dedupe::Params,
    pub upsample: upsample::Params,
}

impl PipelineConfig {
    /// Parses a user's JSON configuration; the message names the offending key.
    pub fn from_json(text: &str) -> Result<Self, PipelineError> {
        let config: PipelineConfig =
            serde_json::from_str(text).map_err(|e| PipelineError::InvalidConfig(e.to_string()))?;
        config.validate()?;
        Ok(config)
    }

    /// Every derived default fixed for the survey's world-frame clouds: the thinning voxel from
    /// their extent, dedupe's `r` from that voxel.
    pub fn resolved(&self, world: &[PointCloud]) -> PipelineConfig {
        let bounds = world
            .iter()
            .filter_map(PointCloud::bounds)
            .reduce(|a, b| a.union(&b))
            .unwrap_or(Aabb { min: [0.0; 3], max: [0.0; 3] });
        let voxel = self.thin.voxel_for(&bounds);
        PipelineConfig {
            thin: self.thin.resolved(&bounds),
            dedupe: self.dedupe.resolved(voxel),
            upsample: self.upsample.clone(),
        }
    }

    pub fn validate(&self) -> Result<(), PipelineError> {
        self.thin.validate()?;
        self.dedupe.validate()?;
        self.upsample.validate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn unknown_and_out_of_range_keys_are_named() {
        let err = PipelineConfig::from_json(r#"{"thinn": {}}"#).expect_err("must be refused").to_string();
        assert!(err.contains("thinn"), "{err}");
        let err =
            PipelineConfig::from_json(r#"{"thin": {"voxel_size_m": -1}}"#).expect_err("must be refused").to_string();
        assert!(err.contains("thin.voxel_size_m"), "{err}");
        assert_eq!(PipelineConfig::from_json("{}").expect("empty is default"), PipelineConfig::default());
    }
}
