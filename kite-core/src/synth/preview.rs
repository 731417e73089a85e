//! `kite synth --preview K`: a PNG of the first K examples of a dataset, each
//! the body at q_contact (its template points in grey) with the selected
//! contacts (red) and their normals; examples are laid out on a grid in the
//! x-z plane, each re-centred on the centroid of its points.

use std::path::{Path, PathBuf};

use nalgebra::Vector3;

use super::store::SynthError;
use super::Sampler;
use crate::embodiment::model::Pose64;
use crate::embodiment::Embodiment;
use crate::geometry::Template;
use crate::viz::png::{render, Scene, ScenePoint, Segment, View};

pub const CONTACT_NORMAL_M: f64 = 0.02;

/// Most examples one preview picture draws.
pub const MAX_PREVIEW_EXAMPLES: usize = 64;

/// Refuses a preview of `k` examples outside [1, [`MAX_PREVIEW_EXAMPLES`]].
pub fn check_preview_count(k: usize) -> Result<(), SynthError> {
    if (1..=MAX_PREVIEW_EXAMPLES).contains(&k) {
        Ok(())
    } else {
        Err(SynthError::Invalid(format!("--preview {k}: a preview draws between 1 and {MAX_PREVIEW_EXAMPLES} examples")))
    }
}

pub fn preview_png(body: &Embodiment, template: &Template, seed: u64, k: usize, path: &Path) -> Result<PathBuf, SynthError> {
    check_preview_count(k)?;
    let model = &body.model;
    let sampler = Sampler::new(model, template);
    let plan = model.fk_plan::<f64>();
    let mut scene = Scene {
        title: format!("{}: synthesized examples 0..{} (seed {seed}) at q_contact; red = requested contacts with normals", model.name, k),
        points: Vec::new(),
        segments: Vec::new(),
        legend: vec![("body surface (template)".into(), [150, 150, 150]), ("contact c".into(), [220, 30, 30])],
    };
    let mut scratch = super::Scratch::default();
    let mut spacing = 0.0f64;
    let examples: Vec<_> = (0..k as u64).map(|i| sampler.example(seed, i, &mut scratch)).collect();
    // Lay the examples out along x with a gap that fits the body.
    let mut all = Vec::new();
    for e in &examples {
        let mut ps: Vec<Pose64> = vec![Pose64::identity(); plan.n_links()];
        plan.forward(&e.q_contact, &mut ps);
        let (pts, _) = template.world_all(model, &e.q_contact, &ps);
        let c = pts.iter().fold(Vector3::zeros(), |a, p| a + p.coords) / pts.len().max(1) as f64;
        let ext = pts.iter().map(|p| (p.coords - c).norm()).fold(0.0, f64::max);
        spacing = spacing.max(2.2 * ext);
        all.push((pts, c));
    }
    let cols = (k as f64).sqrt().ceil().max(1.0) as usize;
    for (j, (e, (pts, c))) in examples.iter().zip(&all).enumerate() {
        let shift = Vector3::new((j % cols) as f64 * spacing, 0.0, -((j / cols) as f64) * spacing) - c;
        for p in pts {
            scene.points.push(ScenePoint { p: p + shift, colour: [150, 150, 150], radius_px: 1.6 });
        }
        for ct in e.contacts.iter().take(e.k) {
            let p = nalgebra::Point3::new(ct[0], ct[1], ct[2]) + shift;
            let n = Vector3::new(ct[3], ct[4], ct[5]);
            scene.points.push(ScenePoint { p, colour: [220, 30, 30], radius_px: 5.0 });
            scene.segments.push(Segment { a: p, b: p + n * CONTACT_NORMAL_M, colour: [220, 30, 30], width_px: 2.0 });
        }
    }
    render(&scene, &[View::Front, View::Iso], 640, path).map_err(|e| SynthError::Io { path: path.to_path_buf(), message: e.to_string() })?;
    Ok(path.to_path_buf())
}
