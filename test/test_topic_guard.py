"""Expected publishers of a safety topic (fivesix_tracking.topic_guard)."""

from fivesix_tracking.topic_guard import TopicGuard


def test_only_the_expected_node_is_ok():
    g = TopicGuard("/fivesix/person/points", ["fusion"])
    r = g.check([("/", "fusion")])
    assert r.ok and not r.missing and r.count == 1


def test_a_second_publisher_is_named():
    g = TopicGuard("/fivesix/joints", ["tracker"])
    r = g.check([("/", "tracker"), ("/", "rogue"), ("/lab", "rogue")])
    assert not r.ok and r.unexpected == ("/lab/rogue", "/rogue")
    assert "unexpected publisher(s) /lab/rogue, /rogue" in r.text() and "tracker" in r.text()


def test_a_missing_publisher_is_not_a_spoof():
    r = TopicGuard("/fivesix/person/points", ["fusion"]).check([])
    assert r.ok and r.missing == ("fusion",) and "no publisher fusion" in r.text()


def test_a_namespaced_expectation_matches_only_that_namespace():
    g = TopicGuard("/kinect2_1/person/points", ["/cell/segmenter_kinect2_1"])
    assert g.check([("/cell", "segmenter_kinect2_1")]).ok
    assert not g.check([("/", "segmenter_kinect2_1")]).ok


def test_one_node_with_two_publishers_is_one_name():
    r = TopicGuard("/x", ["a"]).check([("/", "b"), ("/", "b")])
    assert r.unexpected == ("/b",) and r.count == 2


def test_a_publisher_whose_node_is_not_known_yet_is_left_out():
    from fivesix_tracking.topic_guard import UNKNOWN_NAME

    g = TopicGuard("/kinect2_1/person/points", ["segmenter_kinect2_1"])
    r = g.check([("/", "segmenter_kinect2_1"), ("_NODE_NAMESPACE_UNKNOWN_", UNKNOWN_NAME)])
    assert r.ok and r.count == 1
