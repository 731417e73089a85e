//! pi as an intent source: observation o_t and the previous intent -> z_t
//! (paper Eq. `high-policy`). A `contact-slots` policy (the w/o-Latent ablation)
//! predicts raw contacts, which psi maps into Z for the same decoder.

use std::path::Path;

use super::{IntentSource, RuntimeError};
use crate::contact::labels::checkpoint_id;
use crate::plugin::runtime::PsiEncoder;
use crate::policy::retarget::{RetargetInfo, SLOT_FEATURES};
use crate::policy::Policy;
use crate::sim::Observation;

pub struct PolicyIntents {
    policy: Policy,
    info: RetargetInfo,
    /// psi for a `contact-slots` policy.
    psi: Option<PsiEncoder>,
    z_dim: usize,
    prev: Vec<f32>,
    name: String,
}

fn cfg(e: impl std::fmt::Display) -> RuntimeError {
    RuntimeError::Config(e.to_string())
}

impl PolicyIntents {
    /// The policy checkpoint `dir` (from `kite retarget-policy`), checked against the
    /// latent checkpoint `latent` whose decoders it will drive.
    pub fn load(dir: &Path, latent: &Path) -> Result<PolicyIntents, RuntimeError> {
        let policy = Policy::load(dir).map_err(cfg)?;
        let info = RetargetInfo::load(dir).map_err(cfg)?;
        let id = checkpoint_id(latent).map_err(cfg)?;
        policy.expect(&info.target_kind, &id).map_err(|e| cfg(format!("{}: {e}", dir.display())))?;
        let z_dim_of_latent = crate::latent::train::Checkpoint::read_info(latent).map_err(cfg)?.model.z_dim;
        let (psi, z_dim) = match info.target_kind.as_str() {
            "latent" => (None, policy.meta().target_dim),
            _ => {
                let slots = info.slots.ok_or_else(|| cfg(format!("{}: a contact-slots policy without a slot count", dir.display())))?;
                if slots * SLOT_FEATURES != policy.meta().target_dim {
                    return Err(cfg(format!("{}: {slots} slots but targets of {} values", dir.display(), policy.meta().target_dim)));
                }
                (Some(PsiEncoder::from_checkpoint(latent).map_err(cfg)?), z_dim_of_latent)
            }
        };
        let prev = info.initial_target.clone();
        Ok(PolicyIntents { policy, info, psi, z_dim, prev, name: dir.display().to_string() })
    }

    pub fn info(&self) -> &RetargetInfo {
        &self.info
    }
}

impl IntentSource for PolicyIntents {
    fn reset(&mut self, episode_seed: u64) -> Result<(), RuntimeError> {
        self.policy.reset(episode_seed);
        self.prev = self.info.initial_target.clone();
        Ok(())
    }
    fn next(&mut self, obs: &Observation, _step: usize) -> Result<Option<Vec<f32>>, RuntimeError> {
        let cloud: Vec<[f32; 3]> = obs.points.iter().map(|p| [p[0] as f32, p[1] as f32, p[2] as f32]).collect();
        let a = self.policy.act(&cloud, &self.prev).map_err(|e| RuntimeError::Config(format!("policy {}: {e}", self.name)))?;
        self.prev = a.clone();
        match &self.psi {
            None => Ok(Some(a)),
            Some(psi) => {
                // Predicted slots: (position, normal), the normal renormalised.
                let contacts: Vec<[f64; 6]> = a
                    .chunks_exact(SLOT_FEATURES)
                    .map(|c| {
                        let n = (c[3] as f64).hypot(c[4] as f64).hypot(c[5] as f64).max(1e-9);
                        [c[0] as f64, c[1] as f64, c[2] as f64, c[3] as f64 / n, c[4] as f64 / n, c[5] as f64 / n]
                    })
                    .collect();
                if contacts.iter().flatten().any(|v| !v.is_finite()) {
                    // Not encodable: a non-finite intent, which the loop holds on.
                    return Ok(Some(vec![f32::NAN; self.z_dim]));
                }
                let mut z = psi.encode_batch(&[contacts]).map_err(|e| RuntimeError::Decoder(e.to_string()))?;
                Ok(Some(z.swap_remove(0)))
            }
        }
    }
    fn z_dim(&self) -> Option<usize> {
        Some(self.z_dim)
    }
    fn describe(&self) -> String {
        format!("policy {} ({})", self.name, self.info.target_kind)
    }
}
