# A three-camera rig (issue 11): other serials' places, heights and angles than the default.
#   fivesix synth --rig config/rigs/three_cameras.yaml --subject 1 --action 1 --out out/rig3
#   fivesix eval --dataset motions --rig config/rigs/three_cameras.yaml
# Its params file for the node graph: three_cameras.workcell.yaml (same cameras, calibrated poses).
cameras:
  - name: kinect2_5            # behind the clinician, high, looking over the shoulder
    serial: "001530565347"
    position: [-0.55, 0.60, 2.45]
    look_at: [0.15, 0.0, 1.15]
    near: true
  - name: kinect2_6            # across the table on the right, lower
    serial: "017436750747"
    position: [1.60, -1.25, 1.95]
    look_at: [0.10, 0.0, 1.15]
    near: false
  - name: kinect2_7            # on the left at head height, side-on
    serial: "002061565347"
    position: [0.20, 1.60, 1.75]
    look_at: [0.05, 0.0, 1.20]
    near: true
