//! Pictures of a template: a PNG with three orthographic views (points
//! coloured by link, normals as short ticks, body tokens larger), and an MCAP
//! file (Foxglove: PointCloud of the points coloured by link, SceneUpdate lines
//! for the normals, PointCloud of the tokens) for interactive viewing.

use std::path::{Path, PathBuf};

use super::{BodyTokens, GeometryError, Template};
use crate::embodiment::Embodiment;
use crate::viz::png::{palette, render, Scene, ScenePoint, Segment, View};

/// Normal ticks are this long, metres.
pub const NORMAL_TICK_M: f64 = 0.004;

fn viz_err(e: crate::viz::VizError) -> GeometryError {
    GeometryError::Io { path: e.path().to_path_buf(), message: e.to_string() }
}

/// Colour of link `l` among the body's links with template points.
fn link_colours(template: &Template, n_links: usize) -> Vec<[u8; 3]> {
    let mut used: Vec<usize> = template.points.iter().map(|p| p.link).collect();
    used.sort_unstable();
    used.dedup();
    (0..n_links).map(|l| used.iter().position(|&u| u == l).map(palette).unwrap_or([128, 128, 128])).collect()
}

/// Writes `template.png` and `template.mcap` into `dir`; returns their paths.
pub fn template_pictures(body: &Embodiment, template: &Template, tokens: &BodyTokens, dir: &Path) -> Result<Vec<PathBuf>, GeometryError> {
    let model = &body.model;
    let colours = link_colours(template, model.links.len());
    let mut scene = Scene {
        title: format!("{}: surface template, {} points, {} body tokens (canonical configuration)", model.name, template.len(), tokens.len()),
        points: Vec::new(),
        segments: Vec::new(),
        legend: Vec::new(),
    };
    for (i, (p, n)) in template.canonical_positions.iter().zip(&template.canonical_normals).enumerate() {
        let c = colours[template.points[i].link];
        scene.points.push(ScenePoint { p: *p, colour: c, radius_px: 2.2 });
        scene.segments.push(Segment { a: *p, b: p + n * NORMAL_TICK_M, colour: c, width_px: 0.8 });
    }
    for &i in &tokens.indices {
        scene.points.push(ScenePoint { p: template.canonical_positions[i], colour: [20, 20, 20], radius_px: 5.0 });
    }
    let mut links: Vec<usize> = template.points.iter().map(|p| p.link).collect();
    links.sort_unstable();
    links.dedup();
    for l in links {
        scene.legend.push((model.links[l].name.clone(), colours[l]));
    }
    scene.legend.push(("body token".into(), [20, 20, 20]));
    let png = dir.join("template.png");
    render(&scene, &[View::Front, View::Side, View::Top], 560, &png).map_err(viz_err)?;

    let mcap_path = dir.join("template.mcap");
    let mut w = crate::viz::mcap::McapWriter::create(&mcap_path).map_err(viz_err)?;
    let pts: Vec<[f32; 3]> = template.canonical_positions.iter().map(|p| [p.x as f32, p.y as f32, p.z as f32]).collect();
    let cols: Vec<[u8; 4]> = template
        .points
        .iter()
        .map(|p| {
            let c = colours[p.link];
            [c[0], c[1], c[2], 255]
        })
        .collect();
    w.point_cloud("/template/points", 0, "world", &pts, Some(&cols)).map_err(viz_err)?;
    let segs: Vec<([f32; 3], [f32; 3])> = template
        .canonical_positions
        .iter()
        .zip(&template.canonical_normals)
        .map(|(p, n)| {
            let b = p + n * NORMAL_TICK_M;
            ([p.x as f32, p.y as f32, p.z as f32], [b.x as f32, b.y as f32, b.z as f32])
        })
        .collect();
    w.lines("/template/normals", 0, "world", "normals", &segs, [0.1, 0.1, 0.1, 0.8], 0.0005).map_err(viz_err)?;
    let tok: Vec<[f32; 3]> = tokens.indices.iter().map(|&i| pts[i]).collect();
    w.point_cloud("/template/tokens", 0, "world", &tok, None).map_err(viz_err)?;
    w.finish().map_err(viz_err)?;
    Ok(vec![png, mcap_path])
}
