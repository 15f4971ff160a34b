"""Roles and DDS settings of a graph over hosts (fivesix_tracking.hosts)."""

import pytest

from fivesix_tracking.hosts import HostsError, check_role, host_env, in_role, parse_peers


def test_roles_split_the_graph_and_all_keeps_it_whole():
    assert in_role("cameras", "segmenter") and in_role("cameras", "synthetic_workcell") and in_role("cameras", "player")
    assert not in_role("cameras", "fusion") and not in_role("cameras", "tracker")
    assert in_role("robot", "fusion") and in_role("robot", "tracker") and not in_role("robot", "segmenter")
    assert all(in_role("all", n) for n in ("player", "segmenter", "fusion", "tracker"))


def test_unknown_role_is_a_clear_error():
    with pytest.raises(HostsError, match="unknown role 'robots'.*cameras"):
        check_role("robots")


def test_peers_parse_and_reject_garbage():
    assert parse_peers("10.0.0.2,10.0.0.3") == ["10.0.0.2", "10.0.0.3"]
    assert parse_peers("robot-pc; cam1.local ::1") == ["robot-pc", "cam1.local", "::1"]
    assert parse_peers(None) == [] and parse_peers("") == []
    with pytest.raises(HostsError, match="'10.0.0.x/y'"):
        parse_peers("10.0.0.x/y")


def test_host_env_only_for_a_split_graph_or_peers():
    base = {"PATH": "/bin"}
    assert host_env(base, "all") == base
    env = host_env(base, "robot", profile="/p/hosts.xml")
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "SUBNET" and env["FASTRTPS_DEFAULT_PROFILES_FILE"] == "/p/hosts.xml"
    assert "ROS_STATIC_PEERS" not in env
    env = host_env(base, "all", ["10.0.0.2", "10.0.0.3"])
    assert env["ROS_STATIC_PEERS"] == "10.0.0.2;10.0.0.3"


def test_host_env_keeps_what_the_user_set():
    base = {"ROS_AUTOMATIC_DISCOVERY_RANGE": "LOCALHOST", "FASTRTPS_DEFAULT_PROFILES_FILE": "/mine.xml"}
    env = host_env(base, "cameras", profile="/p/hosts.xml")
    assert env["ROS_AUTOMATIC_DISCOVERY_RANGE"] == "LOCALHOST" and env["FASTRTPS_DEFAULT_PROFILES_FILE"] == "/mine.xml"


def test_a_profile_from_the_environment_across_hosts_is_warned_about():
    from fivesix_tracking.hosts import profile_warning

    hosts = "/x/config/fastdds_hosts.xml"
    shm = {"FASTRTPS_DEFAULT_PROFILES_FILE": "/x/config/fastdds_shm.xml"}
    w = profile_warning(shm, "robot", ["10.0.0.1"], hosts)
    assert w is not None and "fastdds_shm.xml (from the environment) across hosts" in w and "4 MB" in w
    assert profile_warning(shm, "all", [], hosts) is None  # one host: the shared-memory profile is right
    assert profile_warning({}, "robot", [], hosts) is None  # none set: the launcher picks the cross-host one
    assert profile_warning({"FASTDDS_DEFAULT_PROFILES_FILE": hosts}, "cameras", [], hosts) is None
