"""The fivesix node graph for a full ROS 2 install: ``ros2 launch fivesix_tracking workcell.launch.py``.

Arguments:
    source: ``synthetic`` (the live synthetic workcell, the default), ``bag`` (play ``bag``) or
        ``live`` (real Kinects publish the camera topics; only the algorithm nodes start).
        Anything else is an error before any node starts.
    bag: for ``source:=bag``, a rosbag2 directory or a ``fivesix synth`` output directory.
    params_file: the ROS 2 params file of every node (default: the ``workcell.yaml`` beside a
        ``fivesix synth`` bag, else the installed ``config/workcell.yaml``).
    role: ``all`` (the default), or one host's share of a graph over hosts: ``cameras`` (the
        source and the segmenters) or ``robot`` (fusion and the tracker); see fivesix_tracking.hosts.
    peers: the other hosts' addresses, comma-separated (``ROS_STATIC_PEERS``); a split role or
        peers also set SUBNET discovery and the cross-host Fast DDS profile unless set.
    transport: the segmenters' image transport: ``auto`` (the default: a bag's own layout, raw
        Images or image_transport's ``compressedDepth`` / ``compressed`` topics, per camera; for
        ``live``, the params file's), ``raw`` or ``compressed``.

What runs is :func:`fivesix_tracking.launcher.graph_plan`, the plan ``fivesix launch`` runs
too: the same nodes (one segmenter per camera of ``params_file``), the same per-node
parameters (for a bag: ``use_sim_time`` everywhere, the player's ``/clock``, its waiting for
every segmenter, the tracker's ``body_config`` from a synth directory's ``body.yaml``, the
segmenters' ``segmenter.transport`` from the bag's layout), the
same environment (the shared-memory Fast DDS profile, malloc thresholds, localhost discovery,
each unless already set). As with ``fivesix launch`` (fivesix_tracking.supervision), a node that
dies is named with what happens: a segmenter, fusion or the tracker is respawned by launch_ros
(``respawn``, a fixed ``respawn_delay`` of 2 s where ``fivesix launch`` backs off, at most 5
times in the run where ``fivesix launch`` counts 60 s windows); a segmenter out of respawns is
left down, fusion or the tracker out of respawns stop the graph; a source's exit ends it (the
player at the end of its bag: a normal end). A SIGINT that reached only the launch process (a
supervisor's) is passed to every node, which then stops within 3 s.
"""

from __future__ import annotations

import os
import signal
from functools import partial

from launch import LaunchDescription
from launch.actions import DeclareLaunchArgument, EmitEvent, LogInfo, OpaqueFunction, RegisterEventHandler
from launch.event_handlers import OnProcessExit, OnShutdown
from launch.events import Shutdown
from launch.substitutions import LaunchConfiguration
from launch_ros.actions import Node

from fivesix_tracking.hosts import ROLES, HostsError, parse_peers
from fivesix_tracking.launcher import PACKAGE, SOURCES, TRANSPORT_CHOICES, LaunchError, clean_stale_shm, graph_plan
from fivesix_tracking.supervision import (DEGRADE, MEANWHILE, POLICY, ROS2_LAUNCH_DELAY_S, SOURCE, STARTUP_ERROR,
                                          exit_text, node_role)


def _on_exit(name: str, spec_name: str, exits: list, event, context):
    """A node's exit: said, with what happens (fivesix_tracking.supervision's policy). launch_ros
    respawns a segmenter, fusion and the tracker itself (``respawn``, after ``respawn_delay``, at
    most ``respawn_max_retries`` times); out of respawns a segmenter is left down, fusion or the
    tracker stop the graph, and a source's exit ends it."""
    if context.is_shutdown:
        return None  # the graph is stopping: every node ends
    code = event.returncode
    if code is not None and code < 0:  # killed: its Fast DDS shared-memory files stay (ROS_NOTES)
        clean_stale_shm()
    role = node_role(spec_name)
    what = f"{name} {exit_text(code)}"
    if role == SOURCE:
        why = f"{name} finished" if code == 0 else f"{what}; a source is not restarted"
        return [LogInfo(msg=f"{why}; stopping the graph"), EmitEvent(event=Shutdown(reason=why))]
    if code == STARTUP_ERROR:  # a restart would fail the same way
        why = f"{what} (a start-up error, which a restart would repeat)"
        return [LogInfo(msg=f"{why}: stopping the graph"), EmitEvent(event=Shutdown(reason=why))]
    exits.append(code)
    if len(exits) <= POLICY.max_restarts:
        return [LogInfo(msg=f"{what}; restarting it in {ROS2_LAUNCH_DELAY_S:g} s (restart {len(exits)} of at most "
                            f"{POLICY.max_restarts}); {MEANWHILE.get(spec_name, MEANWHILE[role])}")]
    if role == DEGRADE:
        return [LogInfo(msg=f"{what}; {POLICY.max_restarts} restarts already: not restarted again, the graph goes on "
                            "without it (fusion fuses the other cameras and reports it missing)")]
    why = f"{what}; {POLICY.max_restarts} restarts already"
    return [LogInfo(msg=f"{why}: stopping the graph"), EmitEvent(event=Shutdown(reason=why))]


def _forward_sigint(nodes, event, context):
    """launch does not signal its processes after a SIGINT of its own (it assumes the terminal
    sent one to the whole process group): a SIGINT sent to the launch process alone would
    leave the nodes running until the SIGTERM 5 s later. Send it (the nodes ignore a
    duplicate)."""
    if not getattr(event, "due_to_sigint", False) or context.noninteractive:
        return None  # launch sends SIGINT itself
    for node in nodes:
        pid = (node.process_details or {}).get("pid")
        if pid is not None and node.return_code is None:
            try:
                os.kill(pid, signal.SIGINT)
            except ProcessLookupError:
                pass
    return None


def _graph(context):
    source = LaunchConfiguration("source").perform(context)
    try:
        gp = graph_plan(source, bag=LaunchConfiguration("bag").perform(context),
                        params_file=LaunchConfiguration("params_file").perform(context),
                        role=LaunchConfiguration("role").perform(context),
                        peers=parse_peers(LaunchConfiguration("peers").perform(context)),
                        transport=LaunchConfiguration("transport").perform(context))
    except (LaunchError, HostsError) as exc:
        raise RuntimeError(f"workcell.launch.py: {exc}") from None
    actions = [LogInfo(msg=line) for line in gp.summary()]
    nodes = []
    for inst in gp.instances:
        params = [str(gp.params_file)] if gp.params_file is not None else []
        if inst.params:
            params.append({k: list(v) if isinstance(v, tuple) else v for k, v in inst.params})
        respawn = node_role(inst.spec.name) != SOURCE
        node = Node(package=PACKAGE, executable=inst.spec.module, name=inst.name, namespace="/",
                    output="screen", parameters=params, additional_env=gp.env, respawn=respawn,
                    respawn_delay=ROS2_LAUNCH_DELAY_S if respawn else None,
                    respawn_max_retries=POLICY.max_restarts if respawn else -1)
        nodes.append(node)
        actions.append(node)
        actions.append(RegisterEventHandler(OnProcessExit(
            target_action=node, on_exit=partial(_on_exit, inst.name, inst.spec.name, []))))
    actions.append(RegisterEventHandler(OnShutdown(on_shutdown=partial(_forward_sigint, nodes))))
    return actions


def generate_launch_description() -> LaunchDescription:
    """The launch arguments (see the module docstring) and the graph of ``graph_plan``."""
    return LaunchDescription([
        DeclareLaunchArgument("source", default_value="synthetic", choices=list(SOURCES),
                              description="where the camera topics come from: " + " | ".join(SOURCES)),
        DeclareLaunchArgument("bag", default_value="",
                              description="for source:=bag: a rosbag2 directory or a `fivesix synth` output directory"),
        DeclareLaunchArgument("params_file", default_value="",
                              description="every node's params file (default: the workcell.yaml beside a "
                                          "`fivesix synth` bag, else the installed config/workcell.yaml)"),
        DeclareLaunchArgument("role", default_value="all", choices=list(ROLES),
                              description="this host's nodes: all | cameras (source + segmenters) | robot "
                                          "(fusion + tracker)"),
        DeclareLaunchArgument("peers", default_value="",
                              description="the other hosts' addresses, comma-separated (ROS_STATIC_PEERS)"),
        DeclareLaunchArgument("transport", default_value="auto", choices=list(TRANSPORT_CHOICES),
                              description="the segmenters' image transport: auto (a bag's own layout, else the "
                                          "params file's) | raw | compressed"),
        OpaqueFunction(function=_graph),
    ])
