//! The link tree: one root, no loops, one moving branch; fixed links merged into bodies.

use std::collections::{HashMap, HashSet};

use roxmltree::Node;

use super::{JointData, LinkData, Reader, UrdfError};
use crate::dynamics::Dynamics;
use crate::model::{BodyInertia, Frame, Joint, Pose, RobotModel, Rotor, RotorModel, Vec3};

/// The `<link>` and `<joint>` elements of a document.
struct Elements<'a, 'input> {
    links: HashMap<String, LinkData<'a, 'input>>,
    /// Link names in document order (the root is the first without a parent joint).
    link_order: Vec<String>,
    joints: Vec<JointData<'a, 'input>>,
}

/// Parent and children of every link.
struct Tree<'l> {
    root: &'l str,
    /// The joint whose child each link is.
    parent_joint: HashMap<String, usize>,
    /// The joints whose parent each link is, in document order.
    children: HashMap<String, Vec<usize>>,
}

impl<'a, 'input> Reader<'a, 'input> {
    /// Reads the whole document into a model: elements, tree, locks, chain, checks.
    pub(super) fn read(&self) -> Result<RobotModel, UrdfError> {
        let robot = self.doc.root_element();
        if robot.tag_name().name() != "robot" {
            return Err(self.structure(robot, format!("root element is <{}>, expected <robot>", robot.tag_name().name())));
        }
        self.check_not_xacro()?;
        let robot_name = robot.attribute("name").unwrap_or("robot").to_string();
        let Elements { links, link_order, mut joints } = self.elements(robot)?;
        let tree = self.tree(robot, &links, &link_order, &joints)?;
        self.apply_locks(&mut joints, tree.root)?;
        let has_moving = self.moving_subtrees(&tree, &links, &link_order, &joints)?;
        let (model_joints, frames) = self.chain(&tree, &links, &joints, &has_moving)?;
        if model_joints.is_empty() {
            return Err(self.structure(robot, "no revolute or continuous joints: nothing moves"));
        }
        // Chain order must be base to tip: the depth-first walk pushes a joint only once its
        // parent body exists, so indices already increase along the chain.
        let model = RobotModel {
            name: robot_name,
            base_link: tree.root.to_string(),
            joints: model_joints,
            frames,
            gravity: Vec3::new(0.0, 0.0, -9.81),
            rotor_model: RotorModel::Armature,
            balanced_inertias: self.balanced.take(),
        };
        // Each <inertial> was checked on its own; fixed links merged into their parents can
        // still make a body that is not physical (e.g. a child mass 1e200 m away: the parallel
        // axis term swamps the tensor). Found by tests/urdf_fuzz.rs.
        model.check_physical().map_err(|e| self.structure(robot, format!("after merging fixed links: {e}")))?;
        self.check_mass_matrix(&model, &links, &joints, &tree.children)?;
        Ok(model)
    }

    /// The `<link>` and `<joint>` elements, in document order; everything else is ignored.
    fn elements(&self, robot: Node<'a, 'input>) -> Result<Elements<'a, 'input>, UrdfError> {
        let mut links: HashMap<String, LinkData<'a, 'input>> = HashMap::new();
        let mut link_order: Vec<String> = Vec::new();
        let mut joints: Vec<JointData<'a, 'input>> = Vec::new();
        for node in robot.children().filter(|n| n.is_element()) {
            match node.tag_name().name() {
                "link" => {
                    let name = self.required_attr(node, "link", "name")?.to_string();
                    if links.contains_key(&name) {
                        return Err(self.bad_attr(node, &format!("link '{name}'"), "name", "a link of this name already exists"));
                    }
                    let inertial = self.inertial(node, &name)?;
                    link_order.push(name.clone());
                    links.insert(name, LinkData { node, inertial });
                }
                "joint" => joints.push(self.joint(node, &joints)?),
                // Ignored: appearance, simulation and hardware-interface descriptions.
                _ => {}
            }
        }
        if links.is_empty() {
            return Err(self.structure(robot, "no <link> elements"));
        }
        Ok(Elements { links, link_order, joints })
    }

    /// Tree structure: every link has at most one parent joint, exactly one root.
    fn tree<'l>(
        &self,
        robot: Node<'_, '_>,
        links: &HashMap<String, LinkData<'_, '_>>,
        link_order: &'l [String],
        joints: &[JointData<'_, '_>],
    ) -> Result<Tree<'l>, UrdfError> {
        let mut parent_joint: HashMap<String, usize> = HashMap::new();
        let mut children: HashMap<String, Vec<usize>> = HashMap::new();
        for (ji, j) in joints.iter().enumerate() {
            for (attr, link) in [("parent", &j.parent), ("child", &j.child)] {
                if !links.contains_key(link) {
                    let el = j.node.children().find(|c| c.has_tag_name(attr)).unwrap_or(j.node);
                    return Err(self.bad_attr(el, &format!("joint '{}'", j.name), "link", format!("no link named '{link}'")));
                }
            }
            if let Some(&other) = parent_joint.get(&j.child) {
                return Err(self.structure(
                    j.node,
                    format!(
                        "link '{}' is the child of both joint '{}' and joint '{}': closed loops are not supported",
                        j.child, joints[other].name, j.name
                    ),
                ));
            }
            parent_joint.insert(j.child.clone(), ji);
            children.entry(j.parent.clone()).or_default().push(ji);
        }
        let roots: Vec<&String> = link_order.iter().filter(|l| !parent_joint.contains_key(l.as_str())).collect();
        let root = match roots.as_slice() {
            [] => {
                return Err(self.structure(robot, "no root link: every link has a parent joint, so the joints form a loop"));
            }
            [root] => root.as_str(),
            [first, second, ..] => {
                return Err(self.structure(
                    links[second.as_str()].node,
                    format!(
                        "second root: links '{first}' and '{second}' both have no parent joint; a URDF must be one connected tree"
                    ),
                ));
            }
        };
        Ok(Tree { root, parent_joint, children })
    }

    /// Which subtrees contain moving joints (iterative post-order from the root); a link the
    /// walk does not reach is on a loop.
    fn moving_subtrees<'j>(
        &self,
        tree: &Tree<'j>,
        links: &HashMap<String, LinkData<'_, '_>>,
        link_order: &[String],
        joints: &'j [JointData<'_, '_>],
    ) -> Result<HashMap<&'j str, bool>, UrdfError> {
        let mut has_moving: HashMap<&str, bool> = HashMap::new();
        let mut visited: HashSet<&str> = HashSet::new();
        let mut stack: Vec<(&str, bool)> = vec![(tree.root, false)];
        while let Some((link, expanded)) = stack.pop() {
            if expanded {
                let moving = tree
                    .children
                    .get(link)
                    .into_iter()
                    .flatten()
                    .any(|&ji| joints[ji].is_moving() || has_moving.get(joints[ji].child.as_str()).copied().unwrap_or(false));
                has_moving.insert(link, moving);
                continue;
            }
            visited.insert(link);
            stack.push((link, true));
            for &ji in tree.children.get(link).into_iter().flatten() {
                stack.push((joints[ji].child.as_str(), false));
            }
        }
        if let Some(orphan) = link_order.iter().find(|l| !visited.contains(l.as_str())) {
            return Err(self.structure(
                links[orphan.as_str()].node,
                format!("link '{orphan}' is not reachable from the root link '{}': its joints form a loop", tree.root),
            ));
        }
        Ok(has_moving)
    }

    /// Walks the chain, merging fixed links into the body they are attached to. A link
    /// without `<inertial>` has zero mass (the specification).
    fn chain(
        &self,
        tree: &Tree<'_>,
        links: &HashMap<String, LinkData<'_, '_>>,
        joints: &[JointData<'_, '_>],
        has_moving: &HashMap<&str, bool>,
    ) -> Result<(Vec<Joint>, Vec<Frame>), UrdfError> {
        let root = tree.root;
        let mut model_joints: Vec<Joint> = Vec::new();
        let mut frames: Vec<Frame> = Vec::new();
        // (link, pose of the link in the current body's frame, body index or None for the base)
        let mut todo: Vec<(&str, Pose, Option<usize>)> = vec![(root, Pose::IDENTITY, None)];
        while let Some((link, pose_in_body, body)) = todo.pop() {
            let data = &links[link];
            if let Some(b) = body {
                let is_body_link = model_joints[b].link_name == link;
                if let Some((inertia, node)) = &data.inertial {
                    let inertia = self.check_physical(link, inertia, *node)?;
                    let placed = inertia.transformed(&pose_in_body);
                    let merged = model_joints[b].body.merged(&placed);
                    if !is_body_link && let Err(e) = merged.validate().and_then(|()| merged.check_plausible()) {
                        // The fixed joint that put this link where it is.
                        let fixed = joints[tree.parent_joint[link]].node;
                        return Err(self.structure(
                            fixed,
                            format!(
                                "merging fixed link '{link}' into the body of joint '{}' gives a non-physical body: {e}",
                                model_joints[b].name
                            ),
                        ));
                    }
                    model_joints[b].body = merged;
                }
                if !is_body_link {
                    frames.push(Frame { name: link.to_string(), joint: Some(b), placement: pose_in_body });
                }
            } else {
                if let Some((inertia, node)) = &data.inertial {
                    // The base's own inertia does not enter a fixed-base model, but a
                    // non-physical one is still an error in the file.
                    self.check_physical(link, inertia, *node)?;
                }
                if link != root {
                    frames.push(Frame { name: link.to_string(), joint: None, placement: pose_in_body });
                }
            }

            let kids = tree.children.get(link).map(Vec::as_slice).unwrap_or(&[]);
            let moving: Vec<usize> =
                kids.iter().copied().filter(|&ji| joints[ji].is_moving() || has_moving[joints[ji].child.as_str()]).collect();
            if moving.len() > 1 {
                let names: Vec<&str> = moving.iter().map(|&ji| joints[ji].name.as_str()).collect();
                return Err(self.structure(
                    joints[moving[1]].node,
                    format!(
                        "link '{link}' has several branches with moving joints (through joints {}): only serial chains are \
                         supported; lock the moving joints of all branches but one in `[robot] locked_joints` (a gripper's \
                         fingers, say)",
                        names.join(", ")
                    ),
                ));
            }
            // Push fixed subtrees last so that they are processed before the moving branch
            // (order does not matter for the result, only for the frames' order); the rev()
            // walks the chain depth-first in document order.
            for &ji in kids.iter().rev() {
                let j = &joints[ji];
                if j.is_moving() {
                    let idx = model_joints.len();
                    model_joints.push(Joint {
                        name: j.name.clone(),
                        link_name: j.child.clone(),
                        placement: pose_in_body.compose(&j.origin),
                        axis: j.axis,
                        body: BodyInertia::ZERO,
                        rotor: Rotor::NONE,
                        limits: j.limits,
                    });
                    todo.push((j.child.as_str(), Pose::IDENTITY, Some(idx)));
                } else {
                    todo.push((j.child.as_str(), pose_in_body.compose(&j.origin), body));
                }
            }
        }
        Ok((model_joints, frames))
    }

    /// The model must have an invertible mass matrix at `q = 0` (without rotors: a URDF
    /// carries none), or forward dynamics is undefined. Names the joint and its massless links.
    fn check_mass_matrix(
        &self,
        model: &RobotModel,
        links: &HashMap<String, LinkData<'_, '_>>,
        joints: &[JointData<'_, '_>],
        children: &HashMap<String, Vec<usize>>,
    ) -> Result<(), UrdfError> {
        let mut dynamics = Dynamics::new(model.clone().with_rotor_model(RotorModel::None));
        let Err(source) = dynamics.check_mass_matrix(&vec![0.0; model.dof()]) else { return Ok(()) };
        let joint = &model.joints[source.joint];
        // The links the joint moves: its child and every link below it.
        let mut moved = vec![joint.link_name.clone()];
        let mut k = 0;
        while k < moved.len() {
            for &ji in children.get(&moved[k]).into_iter().flatten() {
                moved.push(joints[ji].child.clone());
            }
            k += 1;
        }
        let massless: Vec<&str> = moved
            .iter()
            .filter(|l| links[l.as_str()].inertial.as_ref().is_none_or(|(b, _)| b.mass == 0.0))
            .map(String::as_str)
            .collect();
        let without: Vec<&str> = massless.iter().copied().filter(|l| links[*l].inertial.is_none()).collect();
        let mut hint = String::new();
        if links.values().all(|l| l.inertial.as_ref().is_none_or(|(b, _)| b.mass == 0.0)) {
            hint.push_str("; no link of this file has mass: it describes kinematics only, not dynamics");
        } else if !massless.is_empty() && source.no_inertia {
            hint.push_str(&format!("; massless links it moves: {}", massless.join(", ")));
            if !without.is_empty() {
                hint.push_str(&format!(
                    " ({} without <inertial>, which the URDF specification reads as zero mass)",
                    without.join(", ")
                ));
            }
        }
        hint.push_str(&format!(
            "; give its links an <inertial>, or lock the joint with `[robot] locked_joints = {{ {} = 0.0 }}`",
            joint.name
        ));
        Err(UrdfError::SingularMassMatrix { location: self.loc(links[&joint.link_name].node), source, hint })
    }
}
