//! The link/joint tree as a format loader produces it (names, not indices),
//! and its validation and compilation into a [`KinematicModel`]: one root, no
//! cycles, one parent per link, mimic chains resolved to an independent joint,
//! the configuration layout, and the joint-mask relation.

use std::collections::{BTreeMap, HashMap, VecDeque};
use std::path::PathBuf;
use std::sync::Arc;

use super::error::{EmbodimentError, Result};
use super::mano::ManoSkin;
use super::model::{BaseKind, BodyKind, ConfigLayout, ConfigSlot, Geometry, Joint, JointDrive, JointKind, KinematicModel, Link, Pose64};

#[derive(Debug, Clone)]
pub struct RawLink {
    pub name: String,
    pub geometry: Vec<Geometry>,
    pub visual: Vec<Geometry>,
}

#[derive(Debug, Clone)]
pub struct RawMimic {
    pub leader: String,
    pub multiplier: f64,
    pub offset: f64,
}

#[derive(Debug, Clone)]
pub struct RawJoint {
    pub name: String,
    pub kind: JointKind,
    pub parent: String,
    pub child: String,
    /// `parent_T_joint`.
    pub origin: Pose64,
    pub lower: Vec<f64>,
    pub upper: Vec<f64>,
    pub velocity_limit: Option<f64>,
    pub effort_limit: Option<f64>,
    pub mimic: Option<RawMimic>,
    /// Held at this value (composite bodies); takes no configuration slot.
    pub locked: Option<f64>,
}

/// A tree read from one file, with the source position of each named element for errors.
#[derive(Debug, Clone)]
pub struct RawTree {
    pub name: String,
    pub file: PathBuf,
    pub links: Vec<RawLink>,
    pub joints: Vec<RawJoint>,
    /// `"link:NAME"` / `"joint:NAME"` -> (line, column) in `file`.
    pub positions: HashMap<String, (usize, usize)>,
}

impl RawTree {
    pub(crate) fn err(&self, key: &str, msg: impl Into<String>) -> EmbodimentError {
        match self.positions.get(key) {
            Some(&(l, c)) => EmbodimentError::at(&self.file, l, c, msg),
            None => EmbodimentError::new(&self.file, msg),
        }
    }

    /// Validates the tree and compiles it into a kinematic model.
    pub fn build(&self, kind: BodyKind, base: BaseKind, skin: Option<Arc<ManoSkin>>) -> Result<KinematicModel> {
        if self.joints.is_empty() && base == BaseKind::Fixed {
            return Err(EmbodimentError::new(
                &self.file,
                "the body has no joints and a fixed base: it cannot move; expected at least one joint or `base: floating`",
            ));
        }
        if self.links.is_empty() {
            return Err(EmbodimentError::new(&self.file, "the model has no links"));
        }
        let mut link_ix: HashMap<&str, usize> = HashMap::new();
        for (i, l) in self.links.iter().enumerate() {
            if link_ix.insert(l.name.as_str(), i).is_some() {
                return Err(self.err(&format!("link:{}", l.name), format!("link `{}` is defined twice; link names must be unique", l.name)));
            }
        }
        let mut joint_ix: HashMap<&str, usize> = HashMap::new();
        for (i, j) in self.joints.iter().enumerate() {
            if joint_ix.insert(j.name.as_str(), i).is_some() {
                return Err(self.err(&format!("joint:{}", j.name), format!("joint `{}` is defined twice; joint names must be unique", j.name)));
            }
        }
        // Parent/child references and one parent joint per link.
        let mut parent_joint: Vec<Option<usize>> = vec![None; self.links.len()];
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); self.links.len()];
        for (ji, j) in self.joints.iter().enumerate() {
            let key = format!("joint:{}", j.name);
            let p = *link_ix
                .get(j.parent.as_str())
                .ok_or_else(|| self.err(&key, format!("joint `{}` names parent link `{}`, which does not exist", j.name, j.parent)))?;
            let c = *link_ix
                .get(j.child.as_str())
                .ok_or_else(|| self.err(&key, format!("joint `{}` names child link `{}`, which does not exist", j.name, j.child)))?;
            if p == c {
                return Err(self.err(&key, format!("joint `{}` joins link `{}` to itself", j.name, j.parent)));
            }
            if let Some(other) = parent_joint[c] {
                return Err(self.err(
                    &key,
                    format!("link `{}` is the child of two joints (`{}` and `{}`); a URDF must be a tree", j.child, self.joints[other].name, j.name),
                ));
            }
            parent_joint[c] = Some(ji);
            children[p].push(ji);
        }
        let roots: Vec<usize> = (0..self.links.len()).filter(|&l| parent_joint[l].is_none()).collect();
        if roots.is_empty() {
            return Err(EmbodimentError::new(&self.file, "no root link: every link is the child of a joint, so the joints form a cycle"));
        }
        if roots.len() > 1 {
            let names: Vec<String> = roots.iter().map(|&r| format!("`{}`", self.links[r].name)).collect();
            return Err(self.err(
                &format!("link:{}", self.links[roots[1]].name),
                format!("several root links ({}): the model must be a single tree joined by joints", names.join(", ")),
            ));
        }
        // Topological order by breadth-first search from the root.
        let root = roots[0];
        let mut order = Vec::with_capacity(self.links.len());
        let mut queue = VecDeque::from([root]);
        while let Some(l) = queue.pop_front() {
            order.push(l);
            for &ji in &children[l] {
                queue.push_back(link_ix[self.joints[ji].child.as_str()]);
            }
        }
        if order.len() != self.links.len() {
            let cyc: Vec<String> = (0..self.links.len()).filter(|l| !order.contains(l)).map(|l| format!("`{}`", self.links[l].name)).collect();
            return Err(EmbodimentError::new(&self.file, format!("the joints form a cycle through links {}; expected a tree", cyc.join(", "))));
        }
        let mut new_link = vec![0usize; self.links.len()];
        for (ni, &oi) in order.iter().enumerate() {
            new_link[oi] = ni;
        }
        // Joints in the order their child links appear.
        let joint_order: Vec<usize> = order[1..].iter().map(|&l| parent_joint[l].unwrap()).collect();
        let mut new_joint = vec![0usize; self.joints.len()];
        for (ni, &oi) in joint_order.iter().enumerate() {
            new_joint[oi] = ni;
        }

        // Configuration layout.
        let mut slots = Vec::new();
        if base == BaseKind::Floating {
            for n in ["base_x", "base_y", "base_z"] {
                slots.push(ConfigSlot { name: n.into(), joint: None, lower: -f64::INFINITY, upper: f64::INFINITY });
            }
            for n in ["base_r11", "base_r21", "base_r31", "base_r12", "base_r22", "base_r32"] {
                slots.push(ConfigSlot { name: n.into(), joint: None, lower: -1.0, upper: 1.0 });
            }
        }
        // Independent joints take slots in the order the file declares them
        // (for MANO that is the MANO pose order).
        let mut offsets: Vec<Option<usize>> = vec![None; self.joints.len()];
        for oi in 0..self.joints.len() {
            let j = &self.joints[oi];
            if j.mimic.is_some() || j.locked.is_some() || j.kind == JointKind::Fixed {
                continue;
            }
            offsets[oi] = Some(slots.len());
            let dof = j.kind.dof();
            for k in 0..dof {
                let name = if dof == 1 { j.name.clone() } else { format!("{}_{}", j.name, ["x", "y", "z"][k]) };
                slots.push(ConfigSlot { name, joint: Some(new_joint[oi]), lower: j.lower[k], upper: j.upper[k] });
            }
        }

        // Drives, resolving mimic chains.
        let mut joints = Vec::with_capacity(self.joints.len());
        for &oi in &joint_order {
            let j = &self.joints[oi];
            let drive = if j.kind == JointKind::Fixed {
                JointDrive::None
            } else if let Some(v) = j.locked {
                JointDrive::Locked { value: v }
            } else if j.mimic.is_some() {
                self.resolve_mimic(oi, &joint_ix, &offsets, &new_joint)?
            } else {
                JointDrive::Config { offset: offsets[oi].unwrap() }
            };
            joints.push(Joint {
                name: j.name.clone(),
                kind: j.kind.clone(),
                parent_link: new_link[link_ix[j.parent.as_str()]],
                child_link: new_link[link_ix[j.child.as_str()]],
                origin: j.origin,
                drive,
                lower: j.lower.clone(),
                upper: j.upper.clone(),
                velocity_limit: j.velocity_limit,
                effort_limit: j.effort_limit,
            });
        }
        let links = order
            .iter()
            .map(|&oi| {
                let l = &self.links[oi];
                Link { name: l.name.clone(), parent_joint: parent_joint[oi].map(|j| new_joint[j]), geometry: l.geometry.clone(), visual: l.visual.clone() }
            })
            .collect();
        let mut model = KinematicModel { name: self.name.clone(), kind, links, joints, layout: ConfigLayout { base, slots }, slot_affects: Vec::new(), skin };
        if model.dof() == 0 {
            return Err(EmbodimentError::new(&self.file, "the body has no movable joint and a fixed base: expected at least one configuration value"));
        }
        model.compute_slot_affects();
        Ok(model)
    }

    fn resolve_mimic(&self, start: usize, joint_ix: &HashMap<&str, usize>, offsets: &[Option<usize>], new_joint: &[usize]) -> Result<JointDrive> {
        let key = format!("joint:{}", self.joints[start].name);
        let (mut mult, mut off) = (1.0, 0.0);
        let mut seen: BTreeMap<usize, ()> = BTreeMap::new();
        let mut cur = start;
        loop {
            let j = &self.joints[cur];
            let Some(m) = &j.mimic else { break };
            if seen.insert(cur, ()).is_some() {
                return Err(self.err(&key, format!("mimic joints form a cycle starting at `{}`", self.joints[start].name)));
            }
            let leader = *joint_ix
                .get(m.leader.as_str())
                .ok_or_else(|| self.err(&format!("joint:{}", j.name), format!("joint `{}` mimics joint `{}`, which does not exist", j.name, m.leader)))?;
            if self.joints[leader].kind.dof() != 1 {
                return Err(self.err(
                    &format!("joint:{}", j.name),
                    format!(
                        "joint `{}` mimics `{}`, a {} joint; expected a revolute, continuous or prismatic leader",
                        j.name,
                        m.leader,
                        self.joints[leader].kind.name()
                    ),
                ));
            }
            // value(cur) = m * value(leader) + o, with value(leader) = mult' * q + off' ...
            off += mult * m.offset;
            mult *= m.multiplier;
            cur = leader;
        }
        if let Some(v) = self.joints[cur].locked {
            return Ok(JointDrive::Locked { value: mult * v + off });
        }
        Ok(JointDrive::Mimic { leader: new_joint[cur], leader_offset: offsets[cur].expect("an independent leader has a slot"), multiplier: mult, offset: off })
    }
}
