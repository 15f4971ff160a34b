"""The ROS 2 node graph (DESIGN, "Node graph and topics"): thin rclpy nodes around the core.

Modules:

* :mod:`.msgs` - the only place converting numpy <-> rclpy messages (images, camera_info,
  clouds, stamps, ground truth); bad input raises :class:`~.msgs.MessageError` naming the topic;
* :mod:`.raw` - the hot message path: raw (CDR) subscriptions read through numpy views
  (:mod:`fivesix_tracking.wire`), pre-serialized clouds, images and joints for ``publish(bytes)``;
  :mod:`.envelope_markers` - the tracker's marker arrays from a serialized template;
* :mod:`.qos` - sensor-data QoS for ``/kinect2_*/sd/*``, reliable for our outputs;
* :mod:`.markers` - the tracker's ``visualization_msgs/Marker`` s (envelope, joints, body);
* :mod:`.runtime` - process set-up and the entry helper :func:`~.runtime.run_node`, the node
  base :class:`~.runtime.FivesixNode`, typed parameters :class:`~.runtime.Param`, the check of
  unknown parameters :func:`~.runtime.reject_unknown_parameters`;
* :mod:`.workers` - the newest-item worker thread and the rate window every node uses;
* :mod:`.segmenter_node`, :mod:`.fusion_node`, :mod:`.tracker_node`: the pipeline's nodes, each
  around one shared core step (:class:`~fivesix_tracking.detection.camera_stage.CameraStage`,
  :class:`~fivesix_tracking.set_fusion.SetFusion`, the tracker), as the offline pipeline;
* :mod:`.player_node` (``player``), :mod:`.synthetic_workcell_node` (``synthetic_workcell``):
  the two sources.

Adding a node (segmenter, fusion, tracker): a module ``fivesix_tracking/nodes/<name>_node.py``
that the launcher (``fivesix_tracking.launcher.NODES``, already listing ``segmenter_node``,
``fusion_node`` and ``tracker_node``) starts as soon as it exists::

    NODE_NAME = "fusion"
    PARAMS = (Param("voxel_size", 0.01, "voxel edge (m)", check=lambda v: v > 0,
                    expected="metres > 0"), ...)

    class FusionNode(FivesixNode):
        NODE_NAME = NODE_NAME

        def __init__(self, *, context=None, cli_args=None, **kwargs):
            super().__init__(NODE_NAME, context=context, cli_args=cli_args, **kwargs)
            self.params = self.declare_params(PARAMS)
            self.cameras = self.declare_camera_table()   # from the shared params file
            self.core = ...                              # the ROS-free algorithm object
            self.pub = self.create_publisher(PointCloud2, "/fivesix/person/points", RELIABLE_QOS)
            for cam in self.cameras:
                topic = f"/{cam.base_name}/person/points"
                self.create_subscription(PointCloud2, topic,
                                         drop_bad_messages(self, topic, partial(self.on_cloud, cam)),
                                         RELIABLE_QOS)

        def on_cloud(self, cam, msg):
            xyz = msgs.cloud_to_xyz(msg, ...)            # MessageError -> one line, dropped
            ...                                          # feed fivesix_tracking.sync / the core
            self.pub.publish(msgs.xyz_to_cloud(fused, msgs.header_ns(msg), "workcell", ...))

        def stop(self):                                  # end own threads, if any
            ...

    make_node = FusionNode                               # for `fivesix launch --single-process`

    def main(argv=None) -> int:
        return run_node(FusionNode, argv)

    if __name__ == "__main__":
        sys.exit(main())

and a console script ``fusion_node = fivesix_tracking.nodes.fusion_node:main`` in setup.py.
A per-camera node (the segmenter) is started once per camera as ``segmenter_<camera>`` with
``-p camera:=<camera>``. Outputs carry the stamp of the input they were computed from
(``msgs.header_ns(msg)``), never ``now()``.
"""

# A node process handles SIGINT/SIGTERM from its first import on (nodes/stopping.py): this
# package is imported before any node module, by `python -m` and by the console scripts.
from . import stopping as _stopping  # noqa: E402

_stopping.install_early()
