//! A picture of a task scene with a body, without a GL context: the object-only
//! point cloud of both cameras, the body (its links as a skeleton, its geoms as
//! discs at their centres; the MANO hand as its skin vertices), the
//! randomization region on the table, in four orthographic
//! views (`viz::png`), written atomically.

use std::path::Path;

use nalgebra::Point3;

use super::env::MujocoBackend;
use super::error::{Result, SimError};
use super::kinematic::ObjectScene;
use super::mjcf::BODY_GEOM_GROUP;
use super::task::Task;
use crate::embodiment::{BodyKind, Embodiment};
use crate::viz::png::{self, Scene, ScenePoint, Segment, View};

/// Side of one view panel (pixels).
const PANEL_PX: u32 = 480;
const OBJECT_RGB: [u8; 3] = [220, 40, 40];
const BODY_RGB: [u8; 3] = [40, 90, 200];
const REGION_RGB: [u8; 3] = [120, 120, 120];
/// MANO skin vertices drawn (every n-th).
const SKIN_STRIDE: usize = 4;

fn p3(v: [f64; 3]) -> Point3<f64> {
    Point3::new(v[0], v[1], v[2])
}

/// Writes the picture of `body` in the task `task_path` at the initial state of episode `seed`.
pub fn picture(task_path: &Path, body: &str, seed: u64, out_png: &Path) -> Result<()> {
    use super::backend::Backend;
    let task = Task::load(task_path)?;
    let emb = Embodiment::load(task.body_path(body)?)?;
    let mut scene = Scene { title: format!("{} / {} (seed {seed})", task.name(), body), ..Default::default() };
    let cloud = if emb.model.kind == BodyKind::Mano {
        let mut s = ObjectScene::new(&task)?;
        s.reset(seed)?;
        let (init, from) = task.initial_for(&emb);
        let q = super::env::initial_configuration(&from, &emb, &init)?;
        let poses = emb.model.fk_plan::<f64>().poses(&q);
        let skin = emb.model.skin.as_ref().expect("MANO bodies have a skin").vertices(&q, &poses);
        for v in skin.iter().step_by(SKIN_STRIDE) {
            scene.points.push(ScenePoint { p: *v, colour: BODY_RGB, radius_px: 1.5 });
        }
        let (c, _) = s.point_cloud()?;
        c
    } else {
        let mut env = MujocoBackend::with_body(&task, emb)?;
        env.reset(seed)?;
        add_body(&env, &mut scene);
        let (c, _) = env.point_cloud()?;
        c
    };
    for p in &cloud {
        scene.points.push(ScenePoint { p: p3(*p), colour: OBJECT_RGB, radius_px: 2.0 });
    }
    let o = &task.spec.object;
    let (cx, cy, hx, hy) = (o.region_center_m[0], o.region_center_m[1], o.region_size_m[0] * 0.5, o.region_size_m[1] * 0.5);
    let corners = [[cx - hx, cy - hy, 0.0], [cx + hx, cy - hy, 0.0], [cx + hx, cy + hy, 0.0], [cx - hx, cy + hy, 0.0]];
    for i in 0..4 {
        scene.segments.push(Segment { a: p3(corners[i]), b: p3(corners[(i + 1) % 4]), colour: REGION_RGB, width_px: 1.5 });
    }
    scene.legend = vec![("object point cloud".into(), OBJECT_RGB), (body.to_string(), BODY_RGB), ("object region".into(), REGION_RGB)];
    png::render(&scene, &View::ALL, PANEL_PX, out_png).map_err(|e| SimError::in_file(out_png, format!("cannot write the picture: {e}")))
}

/// The simulated body's links (a skeleton) and its geoms (discs at their centres).
fn add_body(env: &MujocoBackend, scene: &mut Scene) {
    let links = env.link_positions();
    let m = &env.body.model;
    for (l, link) in m.links.iter().enumerate() {
        if let Some(parent) = link.parent_link(&m.joints) {
            scene.segments.push(Segment { a: p3(links[parent]), b: p3(links[l]), colour: BODY_RGB, width_px: 2.0 });
        }
    }
    let d = env.data();
    let model = d.model();
    for g in 0..model.geom_group().len() {
        if model.geom_group()[g] == BODY_GEOM_GROUP as i32 {
            let r = model.geom_rbound()[g];
            scene.points.push(ScenePoint { p: p3(d.geom_xpos()[g]), colour: BODY_RGB, radius_px: (r * 400.0).clamp(1.5, 8.0) as f32 });
        }
    }
}

/// Colour of the marks in [`state_picture`].
pub const MARK_RGB: [u8; 3] = [20, 170, 60];

/// A picture of the scene as it is now (e.g. mid-rollout): the body, the object's
/// cloud (or none, when no camera sees it), and `marks` (e.g. the requested
/// contacts, world frame, metres) drawn large under `mark_label`, in four views.
pub fn state_picture(env: &mut MujocoBackend, title: &str, marks: &[[f64; 3]], mark_label: &str, out_png: &Path) -> Result<()> {
    let mut scene = Scene { title: title.to_string(), ..Default::default() };
    add_body(env, &mut scene);
    let cloud = env.point_cloud().map(|c| c.0).unwrap_or_default();
    for p in &cloud {
        scene.points.push(ScenePoint { p: p3(*p), colour: OBJECT_RGB, radius_px: 2.0 });
    }
    for m in marks {
        scene.points.push(ScenePoint { p: p3(*m), colour: MARK_RGB, radius_px: 5.0 });
    }
    scene.legend = vec![("object point cloud".into(), OBJECT_RGB), (env.body.model.name.clone(), BODY_RGB), (mark_label.to_string(), MARK_RGB)];
    png::render(&scene, &View::ALL, PANEL_PX, out_png).map_err(|e| SimError::in_file(out_png, format!("cannot write the picture: {e}")))
}
