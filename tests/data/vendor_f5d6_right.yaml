# Dexmate's F5D6 right hand as its vendor publishes it (PyPI package dexmate-urdf
# 0.8.4, fetched by scripts/vendor-assets.sh): GLB visual meshes, OBJ collision
# meshes with per-vertex colours, five mimic joints.
name: vendor_f5d6_right
kind: urdf
base: floating
urdf:
  path: ../../.deps/vendor/dexmate-urdf/robots/hands/f5d6_hand/f5d6_right.urdf
