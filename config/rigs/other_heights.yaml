# Four cameras at other heights and sides than the default rig (issue 11): one high behind, one low
# on the -y wall, one far on the left, one low across the table.
#   fivesix synth --rig config/rigs/other_heights.yaml --subject 1 --action 1 --out out/rig4
# Its params file for the node graph: other_heights.workcell.yaml (same cameras, calibrated poses).
cameras:
  - name: kinect2_5            # high behind the clinician
    serial: "001530565347"
    position: [-0.50, -0.20, 2.60]
    look_at: [0.20, 0.0, 1.10]
    near: true
  - name: kinect2_6            # low on the right (-y) wall
    serial: "002061565347"
    position: [0.30, -1.35, 1.50]
    look_at: [0.0, 0.10, 1.20]
    near: true
  - name: kinect2_7            # far on the left, mid height
    serial: "017436750747"
    position: [1.50, 1.30, 2.00]
    look_at: [0.10, 0.0, 1.10]
    near: false
  - name: kinect2_8            # low, across the table
    serial: "155954635247"
    position: [2.30, -0.30, 1.70]
    look_at: [0.10, 0.0, 1.15]
    near: false
