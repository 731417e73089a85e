//! Malformed bodies: each gives an error that names the file and the problem
//! (with line and column where the format has them), and none panics.

use std::path::Path;

use kite_core::embodiment::Embodiment;

const GOOD_URDF: &str = r#"<robot name="r">
  <link name="a"><collision><geometry><box size="0.1 0.1 0.1"/></geometry></collision></link>
  <link name="b"/>
  <joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>
</robot>"#;

const GOOD_YAML: &str = "name: r\nkind: urdf\nurdf:\n  path: r.urdf\n";

struct Case {
    name: &'static str,
    yaml: String,
    urdf: Option<String>,
    extra: Vec<(&'static str, Vec<u8>)>,
    /// The file the error must name.
    file: &'static str,
    /// Text the message must contain.
    expect: &'static [&'static str],
}

fn case(name: &'static str, yaml: &str, urdf: Option<&str>, file: &'static str, expect: &'static [&'static str]) -> Case {
    Case { name, yaml: yaml.to_string(), urdf: urdf.map(str::to_string), extra: vec![], file, expect }
}

fn urdf_case(name: &'static str, urdf: &str, expect: &'static [&'static str]) -> Case {
    case(name, GOOD_YAML, Some(urdf), "r.urdf", expect)
}

/// The good URDF with its link's box replaced by the mesh file `file` holding `bytes`.
fn mesh_case(name: &'static str, file: &'static str, bytes: &[u8], expect: &'static [&'static str]) -> Case {
    let mut c = urdf_case(name, &GOOD_URDF.replace(r#"<box size="0.1 0.1 0.1"/>"#, &format!(r#"<mesh filename="{file}"/>"#)), expect);
    c.extra.push((file, bytes.to_vec()));
    c
}

fn cases() -> Vec<Case> {
    let with_joint = |joint: &str| {
        GOOD_URDF.replace(
            r#"<joint name="j" type="revolute"><parent link="a"/><child link="b"/><axis xyz="0 0 1"/>
    <limit lower="-1" upper="1" effort="1" velocity="1"/></joint>"#,
            joint,
        )
    };
    let mut v = vec![
        case("yaml: wrong type", "name: r\nkind: urdf\ntemplate:\n  points: many\nurdf:\n  path: r.urdf\n", Some(GOOD_URDF), "body.yaml:4:", &["template.points", "invalid type"]),
        case("yaml: unknown key", "name: r\nkind: urdf\nnmae: typo\nurdf:\n  path: r.urdf\n", Some(GOOD_URDF), "body.yaml:3:", &["unknown field `nmae`"]),
        case("yaml: unknown nested key", "name: r\nkind: urdf\nurdf:\n  path: r.urdf\n  pakages: {}\n", Some(GOOD_URDF), "body.yaml:5:", &["unknown field `pakages`"]),
        case("yaml: missing kind", "name: r\nurdf:\n  path: r.urdf\n", Some(GOOD_URDF), "body.yaml", &["missing field `kind`"]),
        case("yaml: unknown kind", "name: r\nkind: robot\nurdf:\n  path: r.urdf\n", Some(GOOD_URDF), "body.yaml:2:", &["unknown variant `robot`", "urdf"]),
        case("yaml: kind without its section", "name: r\nkind: urdf\n", None, "body.yaml", &["`kind: urdf` needs a `urdf:` section"]),
        case("yaml: empty file", "", None, "body.yaml", &["missing field"]),
        case("yaml: not a mapping", "- just\n- a list\n", None, "body.yaml", &["invalid type: sequence"]),
        case("yaml: bad body name", "name: Wuji Hand\nkind: urdf\nurdf:\n  path: r.urdf\n", Some(GOOD_URDF), "body.yaml", &["field `name`", "[a-z0-9_]+"]),
        case("yaml: zero template points", "name: r\nkind: urdf\ntemplate:\n  points: 0\nurdf:\n  path: r.urdf\n", Some(GOOD_URDF), "body.yaml", &["template.points", "between 6 and 65536"]),
        case("yaml: fewer template points than K_syn draws", "name: r\nkind: urdf\ntemplate:\n  points: 5\nurdf:\n  path: r.urdf\n", Some(GOOD_URDF), "body.yaml", &["template.points", "5 template points", "between 6 and 65536"]),
        case("yaml: more template points than any body needs", "name: r\nkind: urdf\ntemplate:\n  points: 100000000000000\nurdf:\n  path: r.urdf\n", Some(GOOD_URDF), "body.yaml", &["template.points", "100000000000000 template points", "between 6 and 65536"]),
        case("yaml: negative count", "name: r\nkind: urdf\ntokens:\n  count: -3\nurdf:\n  path: r.urdf\n", Some(GOOD_URDF), "body.yaml:4:", &["tokens.count", "expected usize"]),
        case("yaml: NaN limit override", "name: r\nkind: urdf\nurdf:\n  path: r.urdf\n  joint_limits:\n    j: [.nan, 1.0]\n", Some(GOOD_URDF), "body.yaml", &["urdf.joint_limits", "finite"]),
        case("yaml: limit override for a missing joint", "name: r\nkind: urdf\nurdf:\n  path: r.urdf\n  joint_limits:\n    nope: [0.0, 1.0]\n", Some(GOOD_URDF), "r.urdf", &["joint `nope`"]),
        case("yaml: missing URDF file", "name: r\nkind: urdf\nurdf:\n  path: missing.urdf\n", None, "body.yaml", &["urdf.path", "missing.urdf", "does not exist"]),
        case("yaml: a limit override beyond any joint", "name: r\nkind: urdf\nurdf:\n  path: r.urdf\n  joint_limits:\n    j: [-1.0e308, 1.0e308]\n", Some(GOOD_URDF), "body.yaml", &["urdf.joint_limits", "beyond any joint", "at most 100 rad"]),
        urdf_case("urdf: a box of 1e308 m", &GOOD_URDF.replace("0.1 0.1 0.1", "1e308 0.1 0.1"), &["r.urdf:2:", "size=\"1e308 0.1 0.1\"", "beyond any robot", "at most 10 m"]),
        urdf_case("urdf: a link offset of 1e12 m", &GOOD_URDF.replace("<axis xyz=\"0 0 1\"/>", "<origin xyz=\"1e12 0 0\"/><axis xyz=\"0 0 1\"/>"), &["r.urdf:4:", "xyz=\"1e12 0 0\"", "beyond any robot"]),
        urdf_case("urdf: a joint limit of 1e308 rad", &GOOD_URDF.replace("upper=\"1\"", "upper=\"1e308\""), &["r.urdf:5:", "upper=\"1e308\"", "at most 100 rad"]),
        urdf_case("urdf: not XML", "<robot name=\"r\"><link name=\"a\"></robot>", &["r.urdf:1:", "not well-formed XML"]),
        urdf_case("urdf: root is not robot", "<model name=\"r\"/>", &["r.urdf:1:1", "root element is <model>, expected <robot>"]),
        urdf_case("urdf: unknown joint type", &with_joint(r#"<joint name="j" type="hinge"><parent link="a"/><child link="b"/></joint>"#), &["r.urdf:4:", "unknown type `hinge`"]),
        urdf_case("urdf: floating joint inside", &with_joint(r#"<joint name="j" type="floating"><parent link="a"/><child link="b"/></joint>"#), &["r.urdf:4:", "`floating`", "base: floating"]),
        urdf_case("urdf: lower above upper", &with_joint(r#"<joint name="j" type="revolute"><parent link="a"/><child link="b"/><limit lower="1" upper="-1" effort="1" velocity="1"/></joint>"#), &["r.urdf:4:", "lower limit 1 is above upper limit -1"]),
        urdf_case("urdf: NaN origin", &with_joint(r#"<joint name="j" type="fixed"><origin xyz="0 nan 0"/><parent link="a"/><child link="b"/></joint>"#), &["r.urdf:4:", "xyz=\"0 nan 0\"", "3 finite numbers"]),
        urdf_case("urdf: e-notation overflow", &with_joint(r#"<joint name="j" type="revolute"><parent link="a"/><child link="b"/><limit lower="-1e400" upper="1" effort="1" velocity="1"/></joint>"#), &["r.urdf:4:", "lower=\"-1e400\"", "finite"]),
        urdf_case("urdf: two numbers for xyz", &with_joint(r#"<joint name="j" type="fixed"><origin xyz="0 1"/><parent link="a"/><child link="b"/></joint>"#), &["r.urdf:4:", "expected 3 finite numbers"]),
        urdf_case("urdf: revolute without limit", &with_joint(r#"<joint name="j" type="revolute"><parent link="a"/><child link="b"/></joint>"#), &["r.urdf:4:", "has no <limit"]),
        urdf_case("urdf: zero axis", &with_joint(r#"<joint name="j" type="continuous"><parent link="a"/><child link="b"/><axis xyz="0 0 0"/></joint>"#), &["r.urdf:4:", "no direction"]),
        urdf_case("urdf: unknown parent link", &with_joint(r#"<joint name="j" type="fixed"><parent link="nope"/><child link="b"/></joint>"#), &["r.urdf:4:", "parent link `nope`, which does not exist"]),
        urdf_case("urdf: two roots", "<robot name=\"r\"><link name=\"a\"/><link name=\"b\"/><link name=\"c\"/>\n<joint name=\"j\" type=\"fixed\"><parent link=\"a\"/><child link=\"b\"/></joint></robot>", &["r.urdf", "several root links", "`a`", "`c`"]),
        urdf_case("urdf: cycle", "<robot name=\"r\"><link name=\"a\"/><link name=\"b\"/>\n<joint name=\"j1\" type=\"fixed\"><parent link=\"a\"/><child link=\"b\"/></joint>\n<joint name=\"j2\" type=\"fixed\"><parent link=\"b\"/><child link=\"a\"/></joint></robot>", &["r.urdf", "cycle"]),
        urdf_case("urdf: cycle below a root", "<robot name=\"r\"><link name=\"r0\"/><link name=\"a\"/><link name=\"b\"/>\n<joint name=\"j0\" type=\"fixed\"><parent link=\"r0\"/><child link=\"a\"/></joint>\n<joint name=\"j1\" type=\"fixed\"><parent link=\"a\"/><child link=\"b\"/></joint>\n<joint name=\"j2\" type=\"fixed\"><parent link=\"b\"/><child link=\"a\"/></joint></robot>", &["r.urdf:4:", "link `a` is the child of two joints"]),
        urdf_case("urdf: duplicate link", "<robot name=\"r\"><link name=\"a\"/>\n<link name=\"a\"/></robot>", &["r.urdf:2:", "link `a` is defined twice"]),
        urdf_case("urdf: mimic of unknown joint", &with_joint(r#"<joint name="j" type="revolute"><parent link="a"/><child link="b"/><limit lower="-1" upper="1" effort="1" velocity="1"/><mimic joint="ghost"/></joint>"#), &["r.urdf:4:", "mimics joint `ghost`, which does not exist"]),
        urdf_case("urdf: mimic cycle", "<robot name=\"r\"><link name=\"a\"/><link name=\"b\"/><link name=\"c\"/>\n<joint name=\"j1\" type=\"continuous\"><parent link=\"a\"/><child link=\"b\"/><mimic joint=\"j2\"/></joint>\n<joint name=\"j2\" type=\"continuous\"><parent link=\"b\"/><child link=\"c\"/><mimic joint=\"j1\"/></joint></robot>", &["r.urdf:2:", "mimic joints form a cycle"]),
        urdf_case("urdf: missing mesh", &GOOD_URDF.replace(r#"<box size="0.1 0.1 0.1"/>"#, r#"<mesh filename="meshes/palm.stl"/>"#), &["r.urdf:2:", "link `a`", "palm.stl", "not found"]),
        urdf_case("urdf: unresolved package", &GOOD_URDF.replace(r#"<box size="0.1 0.1 0.1"/>"#, r#"<mesh filename="package://no_such_pkg/palm.stl"/>"#), &["r.urdf:2:", "no_such_pkg", "packages"]),
        urdf_case("urdf: unsupported mesh format", &GOOD_URDF.replace(r#"<box size="0.1 0.1 0.1"/>"#, r#"<mesh filename="palm.fbx"/>"#), &["r.urdf:2:", "unsupported mesh format `.fbx`"]),
        urdf_case("urdf: negative radius", &GOOD_URDF.replace(r#"<box size="0.1 0.1 0.1"/>"#, r#"<sphere radius="-0.1"/>"#), &["r.urdf:2:", "radius", "positive"]),
        urdf_case("urdf: unknown shape", &GOOD_URDF.replace(r#"<box size="0.1 0.1 0.1"/>"#, r#"<cone radius="0.1"/>"#), &["r.urdf:2:", "unknown geometry <cone>"]),
        urdf_case("urdf: empty geometry", &GOOD_URDF.replace(r#"<box size="0.1 0.1 0.1"/>"#, ""), &["r.urdf:2:", "<geometry> in link `a` is empty"]),
        case("urdf: no joints and a fixed base", "name: r\nkind: urdf\nbase: fixed\nurdf:\n  path: r.urdf\n", Some("<robot name=\"r\"><link name=\"a\"/></robot>"), "r.urdf", &["no joints", "fixed base"]),
        case("urdf: only fixed joints and a fixed base", "name: r\nkind: urdf\nbase: fixed\nurdf:\n  path: r.urdf\n", Some("<robot name=\"r\"><link name=\"a\"/><link name=\"b\"/><joint name=\"j\" type=\"fixed\"><parent link=\"a\"/><child link=\"b\"/></joint></robot>"), "r.urdf", &["no movable joint"]),
        case("mano: missing model", "name: h\nkind: mano\nmano:\n  model: nope.npz\n", None, "body.yaml", &["mano.model", "nope.npz", "does not exist"]),
        case("composite: unknown locked joint", "name: c\nkind: composite\ncomposite:\n  body: inner.yaml\n  lock:\n    ghost: 0.1\n", Some(GOOD_URDF), "body.yaml", &["composite.lock", "joint `ghost`"]),
        case("composite: lock outside limits", "name: c\nkind: composite\ncomposite:\n  body: inner.yaml\n  lock:\n    j: 2.5\n", Some(GOOD_URDF), "body.yaml", &["composite.lock", "outside its limits"]),
        case("composite: tool on a missing link", "name: c\nkind: composite\ncomposite:\n  body: inner.yaml\n  tools:\n    - name: stick\n      link: nowhere\n      geometry:\n        - shape: { sphere: { radius: 0.01 } }\n", Some(GOOD_URDF), "body.yaml", &["composite.tools.stick.link", "`nowhere`"]),
        case("composite: shape naming two kinds", "name: c\nkind: composite\ncomposite:\n  body: inner.yaml\n  tools:\n    - name: stick\n      link: a\n      geometry:\n        - shape: { sphere: { radius: 0.01 }, box: { size: [1, 1, 1] } }\n", Some(GOOD_URDF), "body.yaml:", &["exactly one of box"]),
    ];
    v.push(mesh_case(
        "urdf: corrupt mesh file",
        "bad.obj",
        b"v 1 2\nf 1 2 9\nthis is not an obj file\n",
        &["r.urdf:2:", "bad.obj:1:", "`v` expects 3 numbers"],
    ));
    v.push(mesh_case(
        "urdf: OBJ face naming a vertex that does not exist",
        "face.obj",
        b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 5\n",
        &["r.urdf:2:", "face.obj:4:", "vertex \"5\"", "3 are defined above"],
    ));
    v.push(mesh_case("urdf: corrupt GLB", "hand.glb", b"glTF\x02\x00\x00\x00 truncated", &["r.urdf:2:", "hand.glb", "cannot parse glTF"]));
    let mut npz = case("mano: not an npz", "name: h\nkind: mano\nmano:\n  model: m.npz\n", None, "m.npz", &["not a readable .npz"]);
    npz.extra.push(("m.npz", b"PK\x03\x04 truncated".to_vec()));
    v.push(npz);
    v
}

#[test]
fn malformed_inputs_give_clear_errors_and_never_panic() {
    let cases = cases();
    assert!(cases.len() >= 20);
    let mut report = Vec::new();
    let mut failures = Vec::new();
    for c in &cases {
        let dir = tempfile::tempdir().unwrap();
        let d = dir.path();
        std::fs::write(d.join("body.yaml"), &c.yaml).unwrap();
        if let Some(u) = &c.urdf {
            std::fs::write(d.join("r.urdf"), u).unwrap();
            std::fs::write(d.join("inner.yaml"), GOOD_YAML).unwrap();
        }
        for (name, bytes) in &c.extra {
            std::fs::write(d.join(name), bytes).unwrap();
        }
        let path = d.join("body.yaml");
        let result = std::panic::catch_unwind(|| Embodiment::load(&path));
        let Ok(result) = result else {
            failures.push(format!("case `{}` panicked", c.name));
            continue;
        };
        let err = match result {
            Ok(_) => {
                failures.push(format!("case `{}` loaded without error", c.name));
                continue;
            }
            Err(e) => e.to_string(),
        };
        let shown = err.replace(&format!("{}/", d.display()), "");
        if !shown.contains(c.file) {
            failures.push(format!("case `{}`: the error does not name `{}`: {shown}", c.name, c.file));
        }
        for e in c.expect {
            if !shown.contains(e) {
                failures.push(format!("case `{}`: expected `{e}` in: {shown}", c.name));
            }
        }
        report.push(format!("{:<42} {shown}", c.name));
    }
    assert!(failures.is_empty(), "{} failure(s):\n{}", failures.len(), failures.join("\n"));
    println!("{} malformed inputs, each refused with:\n{}", cases.len(), report.join("\n"));
}

#[test]
fn a_missing_yaml_names_the_path() {
    let e = Embodiment::load(Path::new("/nonexistent/body.yaml")).unwrap_err().to_string();
    assert!(e.contains("/nonexistent/body.yaml") && e.contains("no such file"), "{e}");
}
