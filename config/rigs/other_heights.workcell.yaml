# fivesix_tracking: the ROS 2 params file of the rig config/rigs/other_heights.yaml (issue 11), made from
# config/workcell.yaml by synth.rig.rig_params_text: the camera table and per-camera blocks are this rig's.
#
#   fivesix launch --synthetic                      (uses this file by default)
#   ros2 run fivesix_tracking fusion_node --ros-args --params-file config/workcell.yaml
#
# Units: metres, seconds, radians (REP-103), depth in millimetres where a key says _mm; hue is
# OpenCV's 0..179 (degrees / 2), saturation and value 0..255. Every node reads the /** block (the
# camera table); a value of the wrong type or out of range, a missing camera entry, or a key no
# node knows ends the node at start-up with one line naming the key and what was expected.
#
# On the command line, -p key:=value does not beat a value of a node's block below: name the
# node, -p <node>:<key>:=<value> (e.g. -p tracker:body_config:=DIR/body.yaml); the segmenter.*
# values (in /**) take -p segmenter.<key>:=<value> after --params-file.
#
# ROS parameters are flat: a workcell box is 6 numbers [xmin, xmax, ymin, ymax, zmin, zmax] (m,
# workcell frame), and .nan (a list: [.nan]) switches an optional value off.
#
# The camera table is the one `fivesix synth --subject 1 --action 1` writes with --rig for this rig:
# calibrated extrinsics, about 5 mm / 0.3 deg off the rendering poses (as the thesis reports).

/**:
  ros__parameters:
    workcell_frame: workcell          # the fused frame: +Z up, +X the way the clinician faces
    cameras: [kinect2_5, kinect2_6, kinect2_7, kinect2_8]
    kinect2_5:
      base_name: kinect2_5
      translation: [-0.505408, -0.197819, 2.600094]   # camera -> workcell (m), calibrated
      rotation: [-0.777033253, 0.588384486, -0.13305287, 0.179777516]   # unit quaternion x y z w
      near: true
      segmentation: colour

    kinect2_6:
      base_name: kinect2_6
      translation: [0.302857, -1.350539, 1.499154]   # camera -> workcell (m), calibrated
      rotation: [-0.771096028, -0.078699761, 0.066735472, 0.628302188]   # unit quaternion x y z w
      near: true
      segmentation: colour

    kinect2_7:
      base_name: kinect2_7
      translation: [1.503744, 1.301301, 1.997046]   # camera -> workcell (m), calibrated
      rotation: [-0.339436982, -0.772055924, 0.49272404, 0.214325001]   # unit quaternion x y z w
      near: false
      segmentation: colour

    kinect2_8:
      base_name: kinect2_8
      translation: [2.305803, -0.301406, 1.703969]   # camera -> workcell (m), calibrated
      rotation: [-0.594868575, -0.516279214, 0.404987721, 0.464297424]   # unit quaternion x y z w
      near: false
      segmentation: colour

    # ---- segmenter (one node a camera, segmenter_<camera>) --------------------------------
    # Here, under /**, because every segmenter_<camera> node reads it (a params file cannot
    # name them all in one block); a segmenter_<camera>: block below overrides one camera.
    segmenter:
      use_points: false               # also sync /B/sd/points and take points from that cloud
      publish_mask: true              # publish /B/person/mask (mono8 0/255)
      queue_size: 5                   # ApproximateTime queue per stream (messages)
      max_interval: 0.1               # largest stamp spread of a synced depth + colour set (s)
      # No two frames of a stream closer than this (s): half the frame period, 0.1 at 5 Hz (use
      # 0.015 at 30 Hz). Lets ApproximateTime emit a set once complete; 0 = unknown, and each set
      # waits for the next frame (a frame period more latency).
      inter_message_lower_bound: 0.1
      diagnostics_period: 1.0         # s between /diagnostics messages
      log_throttle: 5.0               # s: at most one warning per kind of dropped input
      min_valid_depth: 0.02           # a depth image with less depth than this share of pixels (all zero, NaN) is a blind camera: reported, not segmented
      transport: raw                  # raw Image topics, or compressed: image_transport's compressedDepth + compressed (fivesix launch --transport)
      detection:
        colour:                       # colour seeds (thesis 3.2.1.1.1-2)
          gown: {h: [93, 126], s: [60, 255], v: [40, 255]}      # blue gown, HSV box
          glove: {h: [150, 178], s: [45, 170], v: [110, 255]}   # pink gloves
          table: {h: [55, 90], s: [55, 255], v: [40, 255]}      # green drape (never the person)
          min_group_px: 10            # groups smaller than this (px) are removed ...
          close_px: 5                 # ... then a closing with this ellipse (px, odd; 0 = off) ...
          min_blob_px: 50             # ... then blobs smaller than this (px) are removed ...
          gown_blobs: 1               # ... and the largest gown blob(s) kept
          glove_blobs: 2              # ... and the two largest glove blobs
          table_open_px: 3            # table specks go by an opening (px, odd; 0 = off) ...
          table_min_group_px: 0       # ... or by group size as the thesis did (px; 0 = off)
          split_depth_mm: 100.0       # blobs are split where depth jumps this much (mm; 0 = off)
          gown_join_m: 0.6            # gown pieces this close to the largest one are kept (m)
          seed_zone: [-0.8, 1.3, -1.45, 2.0, 0.02, 2.6]   # blobs compete only in this box ([.nan] = off)
        growing:                      # region growing (thesis Algorithm 1, 3.2.1.1.3)
          depth_step_mm: 100.0        # grow while |depth(seed) - depth(neighbour)| < this (mm)
          neighbourhood: 8            # 4 (von Neumann) or 8 (Moore)
          adjacency: 1                # neighbour distance (px, thesis Fig. 3.17)
          max_iterations: 200000      # seeds processed before giving up (a runaway grow)
          bridge_holes: 2             # look through this many pixels without depth (0 = thesis)
          flying_margin_mm: 50.0      # a grown pixel this far inside its neighbours' depth range grows nothing (0 = thesis)
          seed_erode_px: 5            # shrink the colour mask so every seed is on the person (px)
          table_dilate_px: 9          # grow the table mask over colour/depth lag (px) ...
          table_front_mm: 30.0        # ... but not onto what is this far in front of it (mm)
          table_max_height_m: 1.12    # green above this height (m) is not the table (.nan = off)
          close_px: 5                 # closing of the final mask (px, odd)
          points_before_close: true   # points from the mask before the closing
          remove_uncoloured_rows: true   # drop the top/bottom strips the colour camera misses
          floor_margin_m: 0.04        # pixels this close to the floor (m) are excluded ...
          use_floor: true             # ... when true (needs the extrinsics)
        background:                   # depth background subtraction (thesis 3.2.1.2)
          # threshold_mm is per camera (100 near, 50 far): see the segmenter_<camera> blocks
          n_frames: 1                 # frames the model is learnt from (thesis: the first)
          percentile: 50.0            # per-pixel statistic of the valid depths (50 = median)
          new_depth_max_mm: 3500.0    # no model depth, frame nearer than this (mm): foreground
          fill_holes_px: 7            # small holes of the model filled from around (px; 0 = off)
          open_px: 3                  # opening of the foreground (px, odd)
          close_px: 5                 # closing of the foreground (px, odd)
          min_group_px: 10            # groups smaller than this (px) are removed
          min_blob_px: 150            # blobs kept have at least this many pixels ...
          max_blobs: 6                # ... at most this many of the largest ...
          min_blob_ratio: 0.02        # ... each at least this share of the largest
          points_before_close: true   # points only from foreground pixels, not the closing's
          seed_erode_px: 5            # the kept blobs' interiors, eroded by this (px, odd), seed their grow ...
          grow_bridge: 2              # ... over the raw foreground, through this many holes (-1 = off)
          grow_step_mm: 100.0         # ... with this depth step (mm)
          reveal_mm: 150.0            # where a frame sees this much further, the model takes it (mm; 0 = off)
          use_floor: true             # exclude the floor band (growing.floor_margin_m)
        robot:                        # the ceiling robot by region growing (thesis appendix A)
          # seed_box is per camera: see the segmenter_<camera> blocks
          seed_depth_mm: [500.0, 2100.0]   # seeds: seed-box pixels with depth in [low, high] (mm)
          depth_step_mm: 60.0         # its grow's depth step (mm)
          neighbourhood: 8            # 4 or 8
          adjacency: 1                # neighbour distance (px)
          max_iterations: 100000      # seeds processed before giving up
          close_px: 3                 # closing of the robot mask (px, odd)
          remove_dilate_px: 5         # the robot mask kept out of the person is dilated by this (px)
          zone: [0.42, 2.4, -1.45, 1.45, 1.05, 2.9]   # the robot grows only in this box ([.nan] = off)
          base_m: [1.05, 0.0, 2.32]   # the robot's base (m): a camera without seed_box seeds in its projection ([.nan] = off)
          seed_radius_m: 0.15         # ... of a ball this big about it (m), which the arm fills in any pose
        points:                       # mask -> 3D points (thesis 3.2.2)
          min_depth_mm: 500           # Kinect v2 range (mm)
          max_depth_mm: 4500
          max_distance_from_centre_m: 1.6   # points this far from the cloud's median go (m; 0 = off)
          workcell_box: [-0.8, 1.3, -1.45, 2.0, 0.02, 2.6]   # points outside this box go ([.nan] = off)
        roi:                          # segmentation in a window around the last frame's masks (issue 14; colour mode)
          enabled: true               # false: every frame over the whole image (the thesis)
          max_speed_mps: 2.5          # the window: the last masks grown by this speed x the frame interval ...
          pad_px: 10                  # ... plus this (px)
          edge_px: 8                  # a result this close to the window's edge: the frame again over the whole image (px)
          full_every: 15              # a whole-image pass at least every this many frames
          max_dt_s: 0.5               # ... and after a gap longer than this (s)
          max_fraction: 0.65          # ... and when the window would cover more of the image than this
          default_dt_s: 0.2           # the frame interval when the frames carry no stamps (s)

# ---- per-camera segmenter values -----------------------------------------------------------
# background.threshold_mm: 100 for the near cameras, 50 for the far ones (thesis 3.2.1.2).
segmenter_kinect2_5:
  ros__parameters:
    segmenter:
      detection:
        background: {threshold_mm: 100.0}
segmenter_kinect2_6:
  ros__parameters:
    segmenter:
      detection:
        background: {threshold_mm: 100.0}
segmenter_kinect2_7:
  ros__parameters:
    segmenter:
      detection:
        background: {threshold_mm: 50.0}
segmenter_kinect2_8:
  ros__parameters:
    segmenter:
      detection:
        background: {threshold_mm: 50.0}

# ---- the synthetic workcell renders this rig (fivesix launch --synthetic) ----------------
synthetic_workcell:
  ros__parameters:
    rig: config/rigs/other_heights.yaml

# ---- fusion (thesis 3.2.3) -------------------------------------------------------------------
fusion:
  ros__parameters:
    slop: 0.1                         # clouds within this of a set's first stamp join it (s; half a 5 Hz period)
    # A set short of a live camera (a dropped frame) goes out once a cloud arrives stamped more
    # than slop + timeout after its first (s): with 0.05 at 5 Hz, the next frame's first cloud
    # (200 ms later); a camera later than that loses its frame. 30 Hz: slop 0.03, timeout 0.033
    # (the cameras' clocks are up to 30 ms apart: with slop 0.016 most sets lack a camera;
    # measured on a 30 Hz synth bag, bench/graph_bench.py: 629 of 733 sets with all four).
    timeout: 0.05
    camera_timeout: 1.0               # a camera silent this long (s) is fused without, and reported
    max_future: 0.5                   # a cloud stamped more than this (s) ahead of the node's clock is dropped
    min_cameras: 1                    # sets with fewer cameras are dropped
    voxel_size_m: 0.015               # voxel grid edge (m; 0 = none)
    voxel_first: true                 # voxel grid before the outlier filter (cheaper)
    outlier_filter: true              # statistical outlier filter (Matlab pcdenoise)
    outlier_k: 4                      # its neighbours (NumNeighbors)
    outlier_std_ratio: 1.0            # its threshold in standard deviations (Threshold)
    knn_cell_m: 0.0                   # k-NN grid cell (m; 0 = automatic)
    knn_max_search_m: 0.1             # k-NN search radius (m)
    # any other node publishing a camera's person cloud is an error: that camera is not fused while it lasts
    expected_input_publishers: ["segmenter_{camera}"]
    diagnostics_period: 1.0           # s between /diagnostics messages
    log_throttle: 5.0                 # s: at most one warning per kind

# ---- tracker (thesis 3.3; DESIGN "Profiles") -------------------------------------------------
tracker:
  ros__parameters:
    # The subject's fixed chest, neck, head and shoulders (thesis 3.3.4): a body.yaml as
    # `fivesix synth` writes it (-p tracker:body_config:=DIR/body.yaml), or, when body_config is empty,
    # the body.* values below: subject 1 (the default synthetic sequence), measured by hand
    # (about 2 cm off), workcell frame (m). The seed needs it; the default estimates the torso from
    # the cloud (body_prior: true takes this body as fixed).
    body_config: ""
    body:
      chest: [0.0355, -0.033, 1.2997]
      neck: [0.0194, -0.0299, 1.4305]
      head: [0.0131, -0.0365, 1.6227]
      right_shoulder: [0.0355, -0.2133, 1.3675]
      left_shoulder: [0.0183, 0.1424, 1.3872]
    profile: default                  # default (our best; DESIGN "Profiles") or seed (the thesis, faithfully, for comparison)
    # The profile's values, listed with the seed's (the default's own: tracker/profiles.py). Uncomment a line to
    # override it: a value set here holds whatever the profile, so switching to
    # profile: seed changes only what is not set here.
    # particles: 50                     # per filter (thesis 4.5)
    # sigma_el: 0.2                     # motion noise of the elevation (rad)
    # sigma_az: 0.2                     # motion noise of the azimuth (rad)
    # upper_arm: 0.27                   # bone lengths (m)
    # forearm: 0.27
    # radius: 0.05                      # arm cylinder radius (m; 10 cm wide)
    # min_inner_points: 20              # fewer points in the best particle's cylinder: joint missing
    # elbow_limits: [-1.5707963267948966, 1.5707963267948966, -1.5707963267948966, 1.0471975511965976]   # [el_min, el_max, az_min, az_max] rad: el +-90, az -90..60 deg
    # wrist_limits: [-1.5707963267948966, 1.5707963267948966, -1.5707963267948966, 2.0943951023931953]   # el +-90, az -90..120 deg
    # start_elbow: [0.0, -1.2217304763960306]   # start pose [el, az] (rad): upper arm 20 deg forward of sideways
    # start_wrist: [0.0, 0.3490658503988659]    # forearm at 90 deg to it
    # init_spread: 0.3                  # half-width of the uniform start box (rad)
    # resampling: systematic            # resampling scheme (every frame)
    # boundary: reflect                 # a particle leaving the limits is reflected back
    # grid_cell: 0.1                    # the observation model's point grid cell (m)
    # torso_exclusion: true             # no arm bone may cross the torso box (thesis 3.3.3)
    # torso_depth: 0.24                 # torso box depth (m)
    # torso_height: 0.55                # torso box height (m)
    # head_radius: 0.11                 # head cylinder radius (m)
    # seed: 0                           # random seed of the filters
    # The default profile's own values (tracker/default_tracker.py; the seed ignores them):
    # body_prior: false                 # true: the body above is the (fixed) torso, not estimated
    # min_wrist_points: 15              # fewer forearm points: wrist missing
    # proposals: 12                     # hypotheses towards cloud points one bone length away
    # global_step_deg: 10.0             # the global search's spacing (while an arm is lost)
    # lost_frames: 2                    # frames missing before the global search joins in
    # top_elbows: 3                     # elbows each rooting a wrist search (joint choice)
    # distinct_rad: 0.12                # ... at least this far apart (rad)
    # wrist_particles: 12               # wrist hypotheses from the motion model
    # wrist_weight: 1.0                 # forearm against upper-arm points in the joint choice
    # refine_rounds: 1                  # joint refinement of elbow and wrist
    # refine_samples: 10
    # refine_sigmas: [0.08, 0.04, 0.02]
    # max_flexion_deg: 140.0            # the forearm at most this far from the upper arm's direction
    # own_exclusion: 1.3                # a forearm leaves its upper arm's points (x radius)
    # bins: 3                           # bins along a bone, for empty_penalty
    # empty_penalty: 0.0                # share of a hypothesis's points lost per empty share of bins
    # exclusion: true                   # the second arm counts only points the first did not claim
    # torso_claim: true                 # neither arm counts the trunk's and the head's points
    # torso_margin: 0.01                # the trunk box: the measured trunk plus this a side (m)
    # trunk_top: 0.06                   # ... its top above the shoulder joints (m)
    # claim_radius: 0.8                 # an arm claims the points within this many radii
    # resolve_order: true               # arms close: both orders tried
    # resolve_margin: 0.1               # ... the other order when it explains this share more
    # overlap_penalty: 1.0              # interpenetrating forearms lose up to this share
    # prior_floor: 0.7                  # motion prior: a far hypothesis keeps this share
    # prior_sigma: 0.35                 # ... falling off like a Gaussian of this (rad per 0.2 s)
    # sharpness: 4.0                    # next frame's particle weights: (score / best) ** this
    # max_angular_speed: 12.0           # rad/s
    # measure_radius: true              # cylinder radii from circles fitted to the limbs
    # radius_pad: 0.008                 # ... plus this (m)
    # bone_calibration_s: 6.0           # bones and radii frozen once measured, at the latest then
    # radius_fits: 20                   # circles fitted before the radii freeze
    # horizon_s: 0.3                    # TrackResult.predicted this far ahead (s)
    # torso_sigma: 0.03                 # sigma reported for the torso joints (m)
    # min_joint_sigma: 0.02             # and at least this for the arm joints (m)
    # unsure_confidence: 0.5            # the default: unsure of every joint below this torso fit
    # unsure_jump: 0.12                 # ... or its chest this far off the track's prediction (m)
    # unsure_turn_deg: 30.0             # ... or its yaw this far (deg)
    # unsure_points: 1.5                # an arm unsure with fewer than this x the minimum inner points
    # unsure_sigma: 0.1                 # an unsure joint's sigma at least this (m): a wider envelope
    # The protective envelope (issue 6; tracker/envelope.py): capsules around the tracked arm bones,
    # radius r_bone + envelope_body_margin + envelope_k_sigma x sigma + max_speed x latency, published
    # on /fivesix/arm_cylinders and (predicted) /fivesix/arm_cylinders_predicted.
    prediction_horizon: 0.3           # s after publishing the predicted envelope is for (the tracker's, if it predicts)
    max_speed: 1.6                    # m/s (ISO 13855 hand speed): x latency, and x horizon without a prediction
    envelope_k_sigma: 3.0             # this many of the tracker's joint sigmas (per axis)
    envelope_body_margin: 0.04        # m past the bone's radius: the loose sleeve, the glove
    envelope_hand_length: 0.12        # m: the forearm's capsule goes on past the wrist (the hand)
    envelope_missing: reach           # a missing elbow / wrist: reach (a sphere of all the limb can reach) or drop
    max_latency: 2.0                  # data older than this (s) dropped on arrival; an output this old: envelope invalid
    max_future: 0.5                   # a cloud stamped more than this (s) ahead of the node's clock is dropped
    joint_radius: 0.04                # radius of the joint spheres (m)
    min_person_points: 50             # fewer fused points: nobody there (all joints missing)
    # The fail-safe contract (tracker_node's docstring, fivesix_tracking/failsafe.py): a status at least
    # status_rate times a second, stale / lost input widens the last envelope, never clears it.
    stale_after: 0.5                  # newest output older than this (s): stale, the envelope republished grown
    input_timeout: 1.0                # no usable fused cloud for this long (s): input lost, the envelope invalid
    status_rate: 10.0                 # Hz: the heartbeat on /fivesix/status
    expected_input_publishers: [fusion]   # any other node publishing /fivesix/person/points is an error
    collision_objects: true           # /collision_object (moveit_msgs/CollisionObject) when moveit_msgs imports
    collision_prefix: fivesix_person_ # collision object ids: <prefix>right_upper_arm, ..., torso, head
    diagnostics_period: 1.0           # s between /diagnostics messages
    log_throttle: 5.0                 # s: at most one warning per kind
