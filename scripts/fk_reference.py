#!/usr/bin/env python3
"""Independent forward-kinematics reference data for KITE, computed with pinocchio.

For each body below this reads the URDF with pinocchio (fixed base), samples N configurations with a fixed
numpy seed and writes

  tests/data/fk_reference/<body>.npz   (float64 arrays)
      joint_values      (N, J)        independent joints (not fixed, not mimic), uniform within their limits
                                      (continuous joints: [-pi, pi]); column order = json "joint_names"
      base_translation  (N, 3)        floating-base translation, uniform in [-0.4, 0.4]^3
      base_rotation     (N, 3, 3)     floating-base rotation, uniform on SO(3) (normalised Gaussian quaternion)
      link_positions    (N, L, 3)     world position of every URDF link frame; row order = json "link_names"
      link_rotations    (N, L, 3, 3)  world rotation of every URDF link frame
  tests/data/fk_reference/<body>.json  {"urdf", "generator", "seed", "joint_names", "link_names", "mimic", ...}

with world_T_link = base_T * (pinocchio BODY frame placement of the link). Mimic followers are not
sampled: their values are computed here from the URDF <mimic> tags (follower = multiplier * leader +
offset, following chains where the leader is itself a mimic) and written into pinocchio's q, so
pinocchio treats every joint as independent and the coupling is this script's job, as it is KITE's.

Rerunning gives byte-identical files (fixed seed, fixed zip timestamps).

Usage: .venv/bin/python scripts/fk_reference.py [--n N] [--seed S] [--out DIR] [BODY ...]
Needs scripts/python-env.sh (pinocchio) and, for the vendor_* bodies, scripts/vendor-assets.sh.
"""
import argparse
import io
import json
import math
import os
import sys
import xml.etree.ElementTree as ET
import zipfile

import numpy as np

try:
    import pinocchio as pin
except ImportError:  # pragma: no cover
    sys.exit("fk_reference.py: pinocchio is not installed; run scripts/python-env.sh and use .venv/bin/python")

ROOT = os.path.abspath(os.path.join(os.path.dirname(__file__), ".."))

BODIES = {
    "robotiq_2f85": "embodiments/models/robotiq_2f85/robotiq_2f85.urdf",
    "barrett": "embodiments/models/barrett/barrett.urdf",
    "allegro": "embodiments/models/allegro/allegro.urdf",
    "wuji": "embodiments/models/wuji/wuji.urdf",
    "vendor_allegro_right": ".deps/vendor/example-robot-data/robots/allegro_hand_description/urdf/allegro_right_hand.urdf",
    "vendor_f5d6_right": ".deps/vendor/dexmate-urdf/robots/hands/f5d6_hand/f5d6_right.urdf",
    "vendor_dexs_gripper": ".deps/vendor/dexmate-urdf/robots/hands/dexs_gripper/dexs_gripper.urdf",
    "vendor_inspire_right": ".deps/vendor/fourier-robot-descriptions/assets/urdf/inspire_right_hand.urdf",
}
DEFAULT_N = 1000
DEFAULT_SEED = 20240607
ZIP_DATE = (1980, 1, 1, 0, 0, 0)


def parse_urdf(path):
    """Links (document order), joints {name: dict}, independent joint names (document order), mimic map."""
    root = ET.parse(path).getroot()
    links = [l.get("name") for l in root.findall("link")]
    joints = {}
    order = []
    for j in root.findall("joint"):
        name = j.get("name")
        lim = j.find("limit")
        mim = j.find("mimic")
        joints[name] = {
            "type": j.get("type"),
            "lower": float(lim.get("lower", 0.0)) if lim is not None else None,
            "upper": float(lim.get("upper", 0.0)) if lim is not None else None,
            "mimic": None if mim is None else (mim.get("joint"), float(mim.get("multiplier", 1.0)),
                                               float(mim.get("offset", 0.0))),
        }
        order.append(name)
    independent = [n for n in order if joints[n]["type"] != "fixed" and joints[n]["mimic"] is None]
    mimic = {n: list(joints[n]["mimic"]) for n in order if joints[n]["mimic"] is not None}
    return links, joints, independent, mimic


def joint_bounds(j):
    if j["type"] == "continuous":
        return -math.pi, math.pi
    if j["lower"] is None:
        raise ValueError("joint without <limit>")
    return j["lower"], j["upper"]


def resolve_mimic(values, mimic):
    """values: {independent joint: value}; returns values for all movable joints (chains followed)."""
    out = dict(values)

    def get(name, depth=0):
        if name in out:
            return out[name]
        if depth > len(mimic) or name not in mimic:
            raise ValueError(f"mimic chain through {name!r} does not reach an independent joint")
        leader, mul, off = mimic[name]
        out[name] = mul * get(leader, depth + 1) + off
        return out[name]

    for n in mimic:
        get(n)
    return out


def quat_to_matrix(q):
    w, x, y, z = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def set_joint(model, q, name, value):
    jid = model.getJointId(name)
    if jid >= model.njoints:
        raise KeyError(f"pinocchio model has no joint {name!r}")
    jm = model.joints[jid]
    if jm.nq == 1:
        q[jm.idx_q] = value
    elif jm.nq == 2:  # continuous (unbounded revolute): cos, sin
        q[jm.idx_q] = math.cos(value)
        q[jm.idx_q + 1] = math.sin(value)
    else:
        raise ValueError(f"joint {name!r} with nq={jm.nq} is not supported")


def save_npz_deterministic(path, arrays):
    """Like np.savez_compressed, but with fixed zip metadata so identical data gives identical bytes."""
    tmp = path + ".tmp"
    with zipfile.ZipFile(tmp, "w", compression=zipfile.ZIP_DEFLATED) as zf:
        for key, arr in arrays.items():
            buf = io.BytesIO()
            np.lib.format.write_array(buf, np.ascontiguousarray(arr), allow_pickle=False)
            info = zipfile.ZipInfo(key + ".npy", date_time=ZIP_DATE)
            info.compress_type = zipfile.ZIP_DEFLATED
            info.create_system = 3
            info.external_attr = 0o644 << 16
            zf.writestr(info, buf.getvalue())
    os.replace(tmp, path)


def generate(body, urdf_rel, n, seed, out_dir):
    urdf = os.path.join(ROOT, urdf_rel)
    if not os.path.isfile(urdf):
        hint = " (run scripts/vendor-assets.sh)" if urdf_rel.startswith(".deps/") else ""
        raise FileNotFoundError(f"{urdf_rel} not found{hint}")
    links, joints, independent, mimic = parse_urdf(urdf)
    model = pin.buildModelFromUrdf(urdf)
    data = model.createData()
    frame_ids = []
    for l in links:
        fid = model.getFrameId(l, pin.BODY)
        if fid >= model.nframes:
            raise KeyError(f"{body}: pinocchio has no BODY frame for link {l!r}")
        frame_ids.append(fid)

    rng = np.random.default_rng(seed)
    lo = np.array([joint_bounds(joints[j])[0] for j in independent], dtype=np.float64)
    hi = np.array([joint_bounds(joints[j])[1] for j in independent], dtype=np.float64)
    joint_values = rng.uniform(lo, hi, size=(n, len(independent)))
    base_translation = rng.uniform(-0.4, 0.4, size=(n, 3))
    quats = rng.standard_normal(size=(n, 4))
    quats /= np.linalg.norm(quats, axis=1, keepdims=True)
    base_rotation = np.stack([quat_to_matrix(qq) for qq in quats])

    link_positions = np.empty((n, len(links), 3))
    link_rotations = np.empty((n, len(links), 3, 3))
    movable = [name for name, j in joints.items() if j["type"] != "fixed"]
    for i in range(n):
        vals = resolve_mimic(dict(zip(independent, joint_values[i])), mimic)
        q = pin.neutral(model)
        for name in movable:
            set_joint(model, q, name, vals[name])
        pin.framesForwardKinematics(model, data, q)
        R0, t0 = base_rotation[i], base_translation[i]
        for k, fid in enumerate(frame_ids):
            M = data.oMf[fid]
            link_rotations[i, k] = R0 @ M.rotation
            link_positions[i, k] = R0 @ M.translation + t0

    os.makedirs(out_dir, exist_ok=True)
    save_npz_deterministic(os.path.join(out_dir, body + ".npz"), {
        "joint_values": joint_values,
        "base_translation": base_translation,
        "base_rotation": base_rotation,
        "link_positions": link_positions,
        "link_rotations": link_rotations,
    })
    meta = {
        "urdf": urdf_rel,
        "generator": f"pinocchio {pin.__version__}",
        "numpy": np.__version__,
        "seed": seed,
        "n_samples": n,
        "joint_names": independent,
        "joint_lower": lo.tolist(),
        "joint_upper": hi.tolist(),
        "link_names": links,
        "mimic": mimic,
        "convention": "world_T_link = [base_rotation | base_translation] * pinocchio_oMf(link, BODY frame); "
                      "mimic follower = multiplier * leader + offset (chains followed); joints sampled "
                      "uniformly within URDF limits, continuous joints in [-pi, pi]",
    }
    with open(os.path.join(out_dir, body + ".json"), "w") as fh:
        json.dump(meta, fh, indent=1)
        fh.write("\n")
    return len(links), len(independent), len(mimic)


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("bodies", nargs="*", help=f"subset of {', '.join(BODIES)} (default: all)")
    ap.add_argument("--n", type=int, default=DEFAULT_N)
    ap.add_argument("--seed", type=int, default=DEFAULT_SEED)
    ap.add_argument("--out", default=os.path.join(ROOT, "tests", "data", "fk_reference"))
    args = ap.parse_args()
    bodies = args.bodies or list(BODIES)
    for b in bodies:
        if b not in BODIES:
            sys.exit(f"fk_reference.py: unknown body {b!r} (known: {', '.join(BODIES)})")
    for b in bodies:
        try:
            nl, nj, nm = generate(b, BODIES[b], args.n, args.seed, args.out)
        except Exception as e:  # noqa: BLE001
            sys.exit(f"fk_reference.py: {b}: {e}")
        print(f"{b}: {nl} links, {nj} independent joints, {nm} mimic joints, {args.n} samples")


if __name__ == "__main__":
    main()
