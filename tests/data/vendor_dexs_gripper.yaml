# Dexmate's DexS gripper as its vendor publishes it (PyPI package dexmate-urdf
# 0.8.4, fetched by scripts/vendor-assets.sh): GLB visual meshes, OBJ collision
# meshes, a mimic joint.
name: vendor_dexs_gripper
kind: urdf
base: floating
urdf:
  path: ../../.deps/vendor/dexmate-urdf/robots/hands/dexs_gripper/dexs_gripper.urdf
