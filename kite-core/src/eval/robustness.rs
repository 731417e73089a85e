//! Initialization robustness (paper Sec. 4.4, table "Initialization
//! robustness"): the same Oracle intent sequences drive a target's decoder from
//! perturbed starting poses of its floating base.
//!
//! A perturbation moves the base of the task's initial configuration, per
//! episode (drawn from the episode seed, so every row sees the same scenes):
//!
//! - a shift of `shift_m` in a uniformly random horizontal direction (horizontal
//!   so that the hand never starts inside the table);
//! - a rotation of `rotation_deg` about a uniformly random axis through the
//!   base origin (the wrist), or, for `flip`, 180 degrees about the hand's long
//!   axis (from the base origin to the centroid of its links at the initial
//!   configuration), which turns the palm to face the other way.
//!
//! The rows and the paper's figures (Wuji): base 100, 5 cm and 30 degrees 100,
//! 20 cm and 60 degrees 81, flipped 180 degrees 62, 30 cm shift 37.

use std::fmt::Write as _;
use std::path::Path;

use nalgebra::{Rotation3, Unit, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::Serialize;

use super::{input, CellResult, EvalError};
use crate::embodiment::{rotation_from_6d, rotation_to_6d, BaseKind, Embodiment, FLOATING_BASE_DOF};
use crate::io::write_atomic;
use crate::viz::bars::{bar_chart, BarChart, BarGroup};

/// One starting-pose perturbation of the base.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct InitPerturbation {
    pub label: &'static str,
    /// Horizontal shift of the base, metres.
    pub shift_m: f64,
    /// Rotation about a random axis through the base origin, degrees (ignored with `flip`).
    pub rotation_deg: f64,
    /// 180 degrees about the hand's long axis instead of a random axis.
    pub flip: bool,
    /// The paper's success rate for this row (Wuji), percent.
    pub paper_pct: f64,
}

/// The paper's five rows, in its order.
pub const PAPER_INIT_ROWS: [InitPerturbation; 5] = [
    InitPerturbation { label: "base", shift_m: 0.0, rotation_deg: 0.0, flip: false, paper_pct: 100.0 },
    InitPerturbation { label: "5 cm, 30 deg", shift_m: 0.05, rotation_deg: 30.0, flip: false, paper_pct: 100.0 },
    InitPerturbation { label: "20 cm, 60 deg", shift_m: 0.20, rotation_deg: 60.0, flip: false, paper_pct: 81.0 },
    InitPerturbation { label: "flipped 180 deg", shift_m: 0.0, rotation_deg: 180.0, flip: true, paper_pct: 62.0 },
    InitPerturbation { label: "30 cm shift", shift_m: 0.30, rotation_deg: 0.0, flip: false, paper_pct: 37.0 },
];

/// Mixed into the episode seed so the perturbation's draws are their own stream.
const PERTURBATION_STREAM: u64 = 0x1A17_0B05_7A21_5EED;

impl InitPerturbation {
    /// The base pose of `q0` perturbed for the episode with `seed` (joints unchanged).
    pub fn apply(&self, body: &Embodiment, q0: &[f64], seed: u64) -> Result<Vec<f64>, EvalError> {
        let m = &body.model;
        if m.layout.base != BaseKind::Floating {
            return Err(input(format!("body `{}`: initialization perturbations move a floating base, and this body has a fixed one", m.name)));
        }
        if q0.len() != m.dof() {
            return Err(input(format!("body `{}`: an initial configuration of {} values, expected {}", m.name, q0.len(), m.dof())));
        }
        let mut rng = ChaCha8Rng::seed_from_u64(seed ^ PERTURBATION_STREAM);
        let mut q = q0.to_vec();
        let heading: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        q[0] += self.shift_m * heading.cos();
        q[1] += self.shift_m * heading.sin();
        let r0 = Rotation3::from_matrix_unchecked(rotation_from_6d(&q0[3..FLOATING_BASE_DOF]));
        let turn = if self.flip {
            let poses = m.fk_plan::<f64>().poses(q0);
            let centroid = poses.iter().map(|p| p.translation.vector).sum::<Vector3<f64>>() / poses.len().max(1) as f64;
            let axis = centroid - Vector3::new(q0[0], q0[1], q0[2]);
            let axis = Unit::try_new(axis, 1e-6)
                .ok_or_else(|| input(format!("body `{}`: its links' centroid is at the base origin, so it has no long axis to flip about", m.name)))?;
            Rotation3::from_axis_angle(&axis, std::f64::consts::PI)
        } else if self.rotation_deg != 0.0 {
            let v = Vector3::new(rng.sample::<f64, _>(StandardNormal), rng.sample(StandardNormal), rng.sample(StandardNormal));
            let axis = Unit::try_new(v, 1e-9).unwrap_or(Vector3::z_axis());
            Rotation3::from_axis_angle(&axis, self.rotation_deg.to_radians())
        } else {
            Rotation3::identity()
        };
        q[3..FLOATING_BASE_DOF].copy_from_slice(&rotation_to_6d((turn * r0).matrix()));
        Ok(q)
    }
}

/// Markdown of the rows beside the paper's.
pub fn markdown(rows: &[(InitPerturbation, CellResult)]) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "| initialization | ours: success | paper | decoder contact error (mm) | measured contact error (mm) |");
    let _ = writeln!(s, "|---|---|---|---|---|");
    for (p, r) in rows {
        let mm = |v| super::table::opt(v, 1);
        let _ = writeln!(
            s,
            "| {} | **{:.0}%** ({}/{}) | {:.0}% | {} | {} |",
            p.label,
            r.success_pct(),
            r.successes(),
            r.episodes.len(),
            p.paper_pct,
            mm(r.mean_decoder_contact_mm()),
            mm(r.mean_measured_contact_mm())
        );
    }
    s
}

/// Writes `<stem>.md`, `<stem>.csv` and `<stem>.png` (ours beside the paper's) into `dir`.
pub fn write_rows(dir: &Path, stem: &str, rows: &[(InitPerturbation, CellResult)]) -> Result<(), EvalError> {
    let io = |e: std::io::Error| input(format!("{}: {e}", dir.display()));
    std::fs::create_dir_all(dir).map_err(io)?;
    let cell = rows.first().map(|(_, r)| format!("{} {} -> {}", r.task, r.source, r.target)).unwrap_or_default();
    let md = format!("# Initialization robustness, Oracle Intent, {cell}\n\n{}", markdown(rows));
    write_atomic(&dir.join(format!("{stem}.md")), md.as_bytes()).map_err(io)?;
    let mut csv = String::from("initialization,shift_m,rotation_deg,flip,episodes,successes,success_pct,paper_pct,decoder_contact_mm,measured_contact_mm\n");
    for (p, r) in rows {
        let mm = super::table::csv_opt;
        let _ = writeln!(
            csv,
            "{},{},{},{},{},{},{:.2},{},{},{}",
            p.label,
            p.shift_m,
            p.rotation_deg,
            p.flip,
            r.episodes.len(),
            r.successes(),
            r.success_pct(),
            p.paper_pct,
            mm(r.mean_decoder_contact_mm()),
            mm(r.mean_measured_contact_mm())
        );
    }
    write_atomic(&dir.join(format!("{stem}.csv")), csv.as_bytes()).map_err(io)?;
    let chart = BarChart {
        title: format!("Initialization robustness (Oracle Intent, {cell}): ours vs the paper"),
        y_label: "success (%)".into(),
        series: vec![("ours (this machine)".into(), super::table::OURS_RGB), ("paper (Wuji)".into(), super::table::PAPER_RGB)],
        groups: rows.iter().map(|(p, r)| BarGroup { label: p.label.replace(", ", "\n"), values: vec![Some(r.success_pct()), Some(p.paper_pct)] }).collect(),
        y_max: 100.0,
        y_step: 20.0,
    };
    bar_chart(&chart, 160 + 120 * rows.len() as u32, 440, &dir.join(format!("{stem}.png"))).map_err(input)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn body(name: &str) -> Embodiment {
        Embodiment::load(Path::new(env!("CARGO_MANIFEST_DIR")).join(format!("../embodiments/{name}.yaml"))).unwrap()
    }

    fn base_rotation(q: &[f64]) -> Rotation3<f64> {
        Rotation3::from_matrix_unchecked(rotation_from_6d(&q[3..FLOATING_BASE_DOF]))
    }

    #[test]
    fn perturbations_move_the_base_by_their_shift_and_angle_only() {
        let b = body("wuji");
        let mut q0 = b.model.neutral_configuration();
        q0[..3].copy_from_slice(&[0.1, -0.2, 0.3]);
        let j0 = b.model.layout.joint_offset();
        for p in PAPER_INIT_ROWS {
            let mut headings = Vec::new();
            for seed in 0..20 {
                let q = p.apply(&b, &q0, seed).unwrap();
                assert_eq!(q[j0..], q0[j0..], "{}: joints must not change", p.label);
                let d = Vector3::new(q[0] - q0[0], q[1] - q0[1], q[2] - q0[2]);
                assert!((d.norm() - p.shift_m).abs() < 1e-12 && d.z == 0.0, "{}: shift {d:?}", p.label);
                let angle = (base_rotation(&q0).inverse() * base_rotation(&q)).angle().to_degrees();
                assert!((angle - p.rotation_deg).abs() < 1e-6, "{}: turned {angle} deg", p.label);
                assert_eq!(q, p.apply(&b, &q0, seed).unwrap(), "deterministic in the seed");
                headings.push(d.y.atan2(d.x));
            }
            if p.shift_m > 0.0 {
                headings.dedup();
                assert!(headings.len() > 10, "{}: the shift direction varies with the episode", p.label);
            }
        }
        // The flip turns the palm: the base's axes other than the long axis reverse.
        let flip = PAPER_INIT_ROWS[3];
        let q = flip.apply(&b, &q0, 0).unwrap();
        let (r0, r1) = (base_rotation(&q0), base_rotation(&q));
        let poses = b.model.fk_plan::<f64>().poses(&q0);
        let centroid = poses.iter().map(|p| p.translation.vector).sum::<Vector3<f64>>() / poses.len() as f64;
        let axis = (centroid - Vector3::new(q0[0], q0[1], q0[2])).normalize();
        assert!(((r1 * r0.inverse()) * axis - axis).norm() < 1e-9, "the long axis stays put");
    }

    #[test]
    fn a_fixed_base_body_and_a_wrong_length_are_refused() {
        let e = PAPER_INIT_ROWS[1].apply(&body("wuji"), &[0.0; 2], 0).unwrap_err().to_string();
        assert!(e.contains("2 values, expected"), "{e}");
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(
            dir.path().join("r.urdf"),
            r#"<robot name="r"><link name="a"><collision><geometry><box size="0.02 0.02 0.02"/></geometry></collision></link><link name="b"><collision><geometry><box size="0.02 0.02 0.02"/></geometry></collision></link>
  <joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/><limit lower="-1" upper="1" effort="1" velocity="1"/></joint></robot>"#,
        )
        .unwrap();
        std::fs::write(dir.path().join("r.yaml"), "name: r\nkind: urdf\nbase: fixed\nurdf:\n  path: r.urdf\n").unwrap();
        let b = Embodiment::load(dir.path().join("r.yaml")).unwrap();
        let e = PAPER_INIT_ROWS[1].apply(&b, &b.model.neutral_configuration(), 0).unwrap_err().to_string();
        assert!(e.contains("fixed one"), "{e}");
    }
}
