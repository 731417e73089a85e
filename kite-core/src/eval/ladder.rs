//! The ceiling ladder: where a cell loses success between the source's own
//! demonstration and the learnt decoder.
//!
//! Every rung drives the target through the same closed loop
//! ([`crate::runtime::run_episode_filtered`]), on the same held-out scenes, with
//! the same controller and success detector as Oracle Intent; only what
//! produces the command at decision step k differs (frame k + 1 of the source's
//! held-out demonstration, as for Oracle Intent):
//!
//! | rung | command | cells |
//! |---|---|---|
//! | `replay-commanded` | the source's recorded command q_target at frame k + 1 | self |
//! | `replay-measured` | the source's recorded measured q at frame k + 1 | self |
//! | `labelled-ik` | DLS IK from the measured q landing the labels' own template points on their requested contacts (no learnt decoder) | self |
//! | `oracle` | the learnt decoder on the labels' intents | all |
//! | `full` | the policy's intents through the learnt decoder | all |
//!
//! `kite eval --ladder` runs the two replays without the press
//! ([`crate::runtime::press`]; a recorded command already carries the source's
//! squeeze) and the other rungs with it. The first three need the source's own body (its configuration layout and
//! template indices), so they run on self cells only.
//!
//! The rungs that replay frames use a two-value "intent" (episode, frame) and a
//! [`LadderDecoder`] that reads the recorded frame: the loop, its holds, its
//! recording and its diagnostics are the ones every other mode uses.

use std::path::Path;

use nalgebra::{Point3, Vector3};

use super::{input, EvalError};
use crate::contact::labels::Labels;
use crate::embodiment::KinematicModel;
use crate::geometry::Template;
use crate::ik::{dls_ik, IkOptions};
use crate::runtime::press::ContactRequest;
use crate::runtime::{Decoder, IntentSource, RuntimeError};
use crate::sim::demos::read_demos;
use crate::sim::Observation;

/// A rung below the learnt decoder.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Rung {
    ReplayCommanded,
    ReplayMeasured,
    LabelledIk,
}

impl Rung {
    pub fn from_mode(mode: &str) -> Option<Rung> {
        match mode {
            "replay-commanded" => Some(Rung::ReplayCommanded),
            "replay-measured" => Some(Rung::ReplayMeasured),
            "labelled-ik" => Some(Rung::LabelledIk),
            _ => None,
        }
    }
    pub fn mode(self) -> &'static str {
        match self {
            Rung::ReplayCommanded => "replay-commanded",
            Rung::ReplayMeasured => "replay-measured",
            Rung::LabelledIk => "labelled-ik",
        }
    }
}

/// The modes of the ladder, bottom to top (what `kite eval --ladder` runs).
pub const LADDER_MODES: [&str; 5] = ["replay-commanded", "replay-measured", "labelled-ik", "oracle", "full"];

/// One held-out source episode as the rungs replay it.
#[derive(Debug, Clone)]
pub struct FrameEpisode {
    pub seed: u64,
    /// Measured source configuration per frame.
    pub q: Vec<Vec<f64>>,
    /// Commanded source configuration per frame (the measured one where none was recorded).
    pub q_target: Vec<Vec<f64>>,
    /// The labels' template indices and their requested contacts per frame.
    pub indices: Vec<usize>,
    pub contacts: Vec<Vec<[f64; 6]>>,
}

/// The labelled episodes of `labels` with their recorded frames from `demos`.
pub fn frame_episodes(labels: &Labels, demos: &Path) -> Result<Vec<FrameEpisode>, EvalError> {
    let d = read_demos(demos).map_err(input)?;
    labels
        .episodes
        .iter()
        .map(|l| {
            let ep = d
                .episodes
                .iter()
                .find(|e| e.seed == l.meta.seed)
                .ok_or_else(|| input(format!("{}: no episode with seed {} (the labels' episode {})", demos.display(), l.meta.seed, l.meta.episode)))?;
            if ep.frames.len() != l.contacts.len() {
                return Err(input(format!("{}: episode {} has {} frames, its labels {}", demos.display(), ep.episode, ep.frames.len(), l.contacts.len())));
            }
            Ok(FrameEpisode {
                seed: l.meta.seed,
                q: ep.frames.iter().map(|f| f.q.clone()).collect(),
                q_target: ep.frames.iter().map(|f| f.q_target.clone().unwrap_or_else(|| f.q.clone())).collect(),
                indices: l.meta.indices.clone(),
                contacts: l.contacts.clone(),
            })
        })
        .collect()
}

/// The (episode, frame) "intent" of the replaying rungs: frame k + 1 at step k,
/// the last frame held after the demonstration ends (as [`crate::runtime::LabelIntents`]).
pub struct FrameIntents<'a> {
    pub episodes: &'a [FrameEpisode],
    current: Option<usize>,
}

impl<'a> FrameIntents<'a> {
    pub fn new(episodes: &'a [FrameEpisode]) -> Self {
        FrameIntents { episodes, current: None }
    }
}

impl IntentSource for FrameIntents<'_> {
    fn reset(&mut self, episode_seed: u64) -> Result<(), RuntimeError> {
        self.current = Some(
            self.episodes
                .iter()
                .position(|e| e.seed == episode_seed)
                .ok_or_else(|| RuntimeError::Config(format!("no held-out source episode with seed {episode_seed}")))?,
        );
        Ok(())
    }
    fn next(&mut self, _obs: &Observation, step: usize) -> Result<Option<Vec<f32>>, RuntimeError> {
        let i = self.current.ok_or_else(|| RuntimeError::Config("next() before reset()".into()))?;
        let frames = self.episodes[i].q.len();
        // Exact in f32 for fewer than 2^24 episodes and frames.
        Ok(Some(vec![i as f32, (step + 1).min(frames.saturating_sub(1)) as f32]))
    }
    fn z_dim(&self) -> Option<usize> {
        Some(2)
    }
    fn describe(&self) -> String {
        "recorded source frames".into()
    }
}

/// The (episode, frame) of a [`FrameIntents`] intent.
fn frame_of(episodes: &[FrameEpisode], z: &[f32]) -> Option<(usize, usize)> {
    let (e, f) = (*z.first()? as usize, *z.get(1)? as usize);
    (e < episodes.len() && f < episodes[e].q.len()).then_some((e, f))
}

/// A rung's command for a (episode, frame) intent (see the module docs).
pub struct LadderDecoder<'a> {
    pub rung: Rung,
    pub episodes: &'a [FrameEpisode],
    pub model: &'a KinematicModel,
    pub template: &'a Template,
    pub ik: IkOptions,
}

impl Decoder for LadderDecoder<'_> {
    fn dof(&self) -> usize {
        self.model.dof()
    }
    fn z_dim(&self) -> usize {
        2
    }
    fn decode(&self, z: &[f32], q: &[f64]) -> Result<Vec<f64>, RuntimeError> {
        let (e, f) = frame_of(self.episodes, z).ok_or_else(|| RuntimeError::Decoder(format!("frame intent {z:?} is outside the held-out episodes")))?;
        let ep = &self.episodes[e];
        Ok(match self.rung {
            Rung::ReplayCommanded => ep.q_target[f].clone(),
            Rung::ReplayMeasured => ep.q[f].clone(),
            Rung::LabelledIk => {
                let targets: Vec<Point3<f64>> = ep.contacts[f].iter().map(|c| Point3::new(c[0], c[1], c[2])).collect();
                dls_ik(self.model, self.template, q, &ep.indices, &targets, &self.ik).q
            }
        })
    }
}

/// The requested contacts of a (episode, frame) intent, each with the labels' own template point.
pub fn frame_requests(episodes: &[FrameEpisode], z: &[f32]) -> Vec<ContactRequest> {
    let Some((e, f)) = frame_of(episodes, z) else { return Vec::new() };
    let ep = &episodes[e];
    ep.contacts[f]
        .iter()
        .zip(&ep.indices)
        .map(|(c, &i)| ContactRequest { position: Point3::new(c[0], c[1], c[2]), normal: Vector3::new(c[3], c[4], c[5]), point: Some(i) })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frame_intents_step_through_the_frames_and_hold_the_last() {
        let ep = FrameEpisode { seed: 7, q: vec![vec![0.0]; 3], q_target: vec![vec![1.0]; 3], indices: vec![], contacts: vec![vec![]; 3] };
        let eps = [ep];
        let mut s = FrameIntents::new(&eps);
        assert!(s.reset(8).is_err(), "an unknown seed is refused");
        s.reset(7).unwrap();
        let obs = Observation { time_s: 0.0, points: vec![] };
        let frames: Vec<Vec<f32>> = (0..4).map(|k| s.next(&obs, k).unwrap().unwrap()).collect();
        assert_eq!(frames, vec![vec![0.0, 1.0], vec![0.0, 2.0], vec![0.0, 2.0], vec![0.0, 2.0]]);
        assert_eq!(frame_of(&eps, &[0.0, 2.0]), Some((0, 2)));
        assert_eq!(frame_of(&eps, &[1.0, 0.0]), None);
        assert_eq!(frame_of(&eps, &[0.0, 3.0]), None);
    }
}
