"""The view's defaults: localhost binds, blueprint axes and camera, screenshot checks."""

from __future__ import annotations

import argparse
import io
import math

import numpy as np
import pytest
import rerun.blueprint as rrb

from datas.flight import read_flight
from datas.view import ViewTarget, flight_blueprint
from datas.view.blueprint import DEFAULT_EYE, scene_eye
from datas.view.cli import _target, add_view
from datas.view.flight import flight_eye
from datas.view.options import DEFAULT_PORT, LOCALHOST
from datas.view.target import viewer_command, viewer_url
from tests.view.conftest import FIXTURE


def parse_view(*argv: str) -> argparse.Namespace:
    parser = argparse.ArgumentParser(prog="datas")
    add_view(parser.add_subparsers(dest="command", required=True))
    return parser.parse_args(["view", str(FIXTURE), *argv])


class TestLocalhostByDefault:
    def test_the_default_address_is_the_loopback(self):
        assert LOCALHOST == "127.0.0.1"
        assert ViewTarget().bind == LOCALHOST
        assert ViewTarget(serve=True).bind == LOCALHOST

    @pytest.mark.parametrize(
        "argv", [(), ("--serve",), ("--port", "9999"), ("--serve", "--port", "1")]
    )
    def test_datas_view_spawns_and_serves_on_localhost_unless_told(self, argv):
        target = _target(parse_view(*argv))
        assert target.bind == "127.0.0.1"
        assert target.kind in ("spawn", "serve")
        cmd = viewer_command(target, executable="rerun")
        assert cmd[cmd.index("--bind") + 1] == "127.0.0.1"
        assert viewer_url(target.bind, target.port).startswith("rerun+http://127.0.0.1:")

    def test_the_field_network_only_when_asked(self):
        target = _target(parse_view("--serve", "--bind", "0.0.0.0"))
        assert (target.kind, target.bind, target.port) == ("serve", "0.0.0.0", DEFAULT_PORT)
        # a viewer listening on every interface is still reached on localhost
        assert (
            viewer_url(target.bind, target.port) == f"rerun+http://127.0.0.1:{DEFAULT_PORT}/proxy"
        )


def _series_views(bp: rrb.Blueprint) -> list:
    out, todo = [], [bp.root_container]
    while todo:
        c = todo.pop()
        if isinstance(c, rrb.TimeSeriesView):
            out.append(c)
        todo.extend(getattr(c, "contents", None) or [])
    return out


def _link(view) -> int:
    return view.properties["TimeAxis"].link.as_arrow_array().to_pylist()[0]


class TestBlueprint:
    def test_a_recorded_flight_shows_the_whole_flight_in_every_series(self):
        views = _series_views(flight_blueprint())
        assert len(views) >= 8
        for v in views:
            # rerun ignores a view range on a linked axis: each series is its own
            assert _link(v) == rrb.components.LinkAxis.Independent.value
            (r,) = v.properties["TimeAxis"].view_range.as_arrow_array().to_pylist()
            assert r == {"start": None, "end": None}  # both ends unbounded
            assert "VisibleTimeRanges" not in v.properties

    def test_the_live_view_links_its_series_and_shows_a_window(self):
        for v in _series_views(flight_blueprint(live=True)):
            assert _link(v) == rrb.components.LinkAxis.LinkToGlobal.value
            assert "VisibleTimeRanges" in v.properties

    def test_the_camera_is_the_given_eye(self):
        eye = ((1.0, 2.0, 3.0), (4.0, 5.0, 6.0))
        scene = flight_blueprint(eye=eye).root_container.contents[0].contents[0]
        assert isinstance(scene, rrb.Spatial3DView)
        ctl = scene.properties["EyeControls3D"]
        assert ctl.position.as_arrow_array().to_pylist() == [[1.0, 2.0, 3.0]]
        assert ctl.look_target.as_arrow_array().to_pylist() == [[4.0, 5.0, 6.0]]


def _bearing(eye) -> float:
    (px, py, _), (tx, ty, _) = eye
    return math.degrees(math.atan2(px - tx, py - ty)) % 360


class TestSceneEye:
    def test_no_scene_gives_the_default_camera(self):
        assert scene_eye(np.empty((0, 3))) == DEFAULT_EYE
        assert scene_eye([[np.nan, 0.0, 0.0]], 90.0) == DEFAULT_EYE

    @pytest.mark.parametrize("wind_from", [0.0, 77.0, 200.0, 350.0])
    def test_the_camera_stands_crosswind_and_frames_the_scene(self, wind_from):
        pts = np.array([[0.0, 0.0, 0.0], [-30.0, -10.0, 40.0], [-25.0, 10.0, 10.0]])
        eye = scene_eye(pts, wind_from)
        # on the wind's left, 25 deg toward downwind: the wind blows from the picture's right
        off = (_bearing(eye) - (wind_from + 115.0) + 180.0) % 360 - 180.0
        assert abs(off) < 0.5
        position, target = np.array(eye[0]), np.array(eye[1])
        assert np.all(target >= pts.min(axis=0) - 1e-6) and np.all(target <= pts.max(axis=0))
        assert 20.0 < np.linalg.norm(position - target) < 120.0
        assert position[2] > target[2]  # looking down onto it

    def test_the_winch_and_fixed_points_are_always_framed(self):
        rng = np.random.default_rng(1)
        track = np.column_stack(
            [rng.uniform(-40, -30, 500), rng.uniform(-5, 5, 500), rng.uniform(20, 30, 500)]
        )
        (_, target) = scene_eye(track, 90.0)
        assert target[0] == pytest.approx(-20.0, abs=0.5)  # from the winch (x = 0) to -40
        assert target[2] == pytest.approx(15.0, abs=0.5)  # from the ground (z = 0) to 30
        (_, target) = scene_eye(track, 90.0, fixed_m=[[20.0, 0.0, 0.0]])  # e.g. the tower
        assert target[0] == pytest.approx(-10.0, abs=0.5)

    def test_the_fixture_flight_camera(self):
        flight = read_flight(FIXTURE)
        eye = flight_eye(flight)
        assert eye != DEFAULT_EYE
        (_, _, tz) = eye[1]
        assert 10.0 < tz < 35.0  # about half way up the 45 m tether


class TestScreenshotChecks:
    def _png(self, img) -> bytes:
        buf = io.BytesIO()
        img.save(buf, format="PNG")
        return buf.getvalue()

    def test_a_blank_frame_is_refused(self, tmp_path):
        from PIL import Image

        from datas.view.screenshot import _check_and_pack

        blank = self._png(Image.new("RGB", (200, 100), (13, 13, 13)))
        with pytest.raises(RuntimeError, match="blank"):
            _check_and_pack(blank, tmp_path / "x.png", 200, 256, crop_top_bar=True)
        assert not (tmp_path / "x.png").exists()

    def test_the_top_bar_is_cropped_and_the_image_scaled_to_the_window(self, tmp_path):
        from PIL import Image, ImageDraw

        from datas.view.screenshot import _check_and_pack, _top_bar_height

        img = Image.new("RGB", (400, 300), (13, 13, 13))
        d = ImageDraw.Draw(img)
        d.line([(0, 36), (399, 36)], fill=(53, 52, 52))  # the bar's separator
        d.rectangle([50, 100, 300, 250], fill=(200, 120, 40))  # some content
        assert _top_bar_height(img) == 37
        size = _check_and_pack(self._png(img), tmp_path / "v.png", 200, 64, crop_top_bar=True)
        assert size == (200, 132)
        with Image.open(tmp_path / "v.png") as out:
            assert out.size == (200, 132) and out.mode == "P"
