# rosdep keys hexabio needs that ros/rosdistro's rosdep/base.yaml and python.yaml do not define
# (checked against rosdistro 8468e88, 2026-08-22): pip keys, named as rosdistro names its own.
# A lab machine adds them once, then `rosdep install --from-paths ros_ws/src --ignore-src`:
#   echo "yaml file://$PWD/tools/rosdep.yaml" \
#     | sudo tee /etc/ros/rosdep/sources.list.d/50-hexabio.list && rosdep update
python3-ezc3d-pip:
  debian:
    pip:
      packages: [ezc3d]
  ubuntu:
    pip:
      packages: [ezc3d]
python3-foxglove-sdk-pip:
  debian:
    pip:
      packages: [foxglove-sdk]
  ubuntu:
    pip:
      packages: [foxglove-sdk]
python3-lz4-pip:
  debian:
    pip:
      packages: [lz4]
  ubuntu:
    pip:
      packages: [lz4]
python3-mcap-pip:
  debian:
    pip:
      packages: [mcap]
  ubuntu:
    pip:
      packages: [mcap]
python3-osqp-pip:
  debian:
    pip:
      packages: [osqp]
  ubuntu:
    pip:
      packages: [osqp]
python3-plotly-pip:
  debian:
    pip:
      packages: [plotly]
  ubuntu:
    pip:
      packages: [plotly]
python3-zstandard-pip:
  debian:
    pip:
      packages: [zstandard]
  ubuntu:
    pip:
      packages: [zstandard]
