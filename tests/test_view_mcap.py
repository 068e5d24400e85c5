"""swarmnav export --mcap: the run as a ROS 2 bag, read back with the mcap reader and ROS 2's
message definitions (mcap-ros2-support), message for message against trajectory.npz."""

import math
from pathlib import Path

import numpy as np
import pytest

from _view_util import FRAMES, make_grid_run, make_run, write_run_folder
from swarmnav.cli import main
from swarmnav.planning.maps import load_occupancy_grid
from swarmnav.viz.viewer import load_run

pytest.importorskip("mcap_ros2.decoder")


def read(path: Path) -> list[tuple[str, str, int, object]]:
    """(topic, schema name, log time, decoded message) of every message, in time order."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        return [(c.topic, s.name, m.log_time, msg)
                for s, c, m, msg in reader.iter_decoded_messages()]  # fmt: skip


def export(folder: Path, out: Path, capsys) -> str:
    with pytest.raises(SystemExit) as exit_:
        main(["export", str(folder), "--mcap", str(out)])
    text = capsys.readouterr()
    assert exit_.value.code == 0, text.err
    return text.out


def test_the_bag_holds_every_frame_of_the_run(tmp_path, capsys):
    folder = write_run_folder(tmp_path / "run", make_run(differential=True))
    out = export(folder, tmp_path / "run.mcap", capsys)
    assert "/robots 5" in out and "/ellipses 5" in out and "/plan 1" in out
    messages = read(tmp_path / "run.mcap")
    traj = np.load(folder / "trajectory.npz")
    kinds = {topic: kind for topic, kind, _, _ in messages}
    assert kinds == {"/robots": "geometry_msgs/msg/PoseArray",
                     "/ellipses": "visualization_msgs/msg/MarkerArray",
                     "/plan": "visualization_msgs/msg/MarkerArray"}  # fmt: skip
    robots = [(t, m) for topic, _, t, m in messages if topic == "/robots"]
    assert len(robots) == FRAMES
    for k, (t, msg) in enumerate(robots):
        assert t == round(traj["time"][k] * 1e9)
        assert msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec == t
        assert msg.header.frame_id == "map"
        xy = np.array([(p.position.x, p.position.y) for p in msg.poses])
        np.testing.assert_array_equal(xy, traj["positions"][k])
        yaw = np.array([2 * math.atan2(p.orientation.z, p.orientation.w) for p in msg.poses])
        np.testing.assert_allclose(np.cos(yaw), np.cos(traj["headings"][k]), atol=1e-12)
    ellipses = [m for topic, _, _, m in messages if topic == "/ellipses"]
    for k, msg in enumerate(ellipses):
        for g, marker in enumerate(msg.markers):
            x, y, th, s, t = traj["params"][k, g]
            assert (marker.ns, marker.id, marker.type) == ("ellipses", g, 3)  # a cylinder
            assert (marker.pose.position.x, marker.pose.position.y) == (x, y)
            assert (marker.scale.x, marker.scale.y) == (2 * s, 2 * t)
            assert 2 * math.atan2(marker.pose.orientation.z, marker.pose.orientation.w) == (
                pytest.approx(th)
            )
    (plan,) = [m for topic, _, _, m in messages if topic == "/plan"]
    by_ns = {}
    for marker in plan.markers:
        by_ns.setdefault(marker.ns, []).append(marker)
    assert [(p.x, p.y) for p in by_ns["paths"][0].points] == [(-6, -4), (0, -6), (6, -4)]
    assert (by_ns["goals"][1].pose.position.x, by_ns["goals"][1].pose.position.y) == (-6, 4)
    assert len(by_ns["obstacles"][0].points) == 8  # the square's four sides


def test_a_grid_map_is_an_occupancy_grid(tmp_path, capsys):
    folder = make_grid_run(tmp_path / "grid")
    export(folder, tmp_path / "grid.mcap", capsys)
    (grid_msg,) = [m for topic, kind, _, m in read(tmp_path / "grid.mcap") if topic == "/map"]
    grid = load_occupancy_grid(load_run(folder).scenario.map.grid)
    h, w = grid.shape
    assert (grid_msg.info.width, grid_msg.info.height) == (w, h)
    assert grid_msg.info.resolution == pytest.approx(grid.resolution)
    cells = np.frombuffer(bytes(np.asarray(grid_msg.data, dtype=np.int8)), np.int8).reshape(h, w)
    np.testing.assert_array_equal(cells == 100, grid.occupied)
    assert set(np.unique(cells)) <= {0, 100}


def test_a_bad_run_folder_or_mcap_is_one_line(tmp_path, capsys):
    folder = write_run_folder(tmp_path / "run", make_run())
    (tmp_path / "taken").mkdir()
    for args, starts in ((["export", str(tmp_path / "nope"), "--mcap", "x.mcap"], "RUN_DIR: "),
                         (["export", str(folder), "--mcap", str(tmp_path / "taken")], "--mcap: "),
                         (["export", str(folder)], "--mcap: missing")):  # fmt: skip
        with pytest.raises(SystemExit) as exit_:
            main(args)
        err = capsys.readouterr().err
        assert exit_.value.code == 2 and err.startswith(f"error: {starts}") and err.count("\n") == 1
