# The Inspire right hand as Fourier publishes it (PyPI package
# fourier-robot-descriptions 0.2.7, fetched by scripts/vendor-assets.sh): STL
# meshes named by ../ paths, six mimic joints.
name: vendor_inspire_right
kind: urdf
base: floating
urdf:
  path: ../../.deps/vendor/fourier-robot-descriptions/assets/urdf/inspire_right_hand.urdf
