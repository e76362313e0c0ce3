"""The front camera on constructed scenes: exact pixels, occlusion, visibility, the ground."""

import numpy as np
import pytest

from coopdrive.config import ConfigError
from coopdrive.sensors.camera import CameraFrame, FrontCamera
from coopdrive.sim.truth import GroundMap
from coopdrive.sensors.config import CameraConfig
from coopdrive.sensors.ground import GroundLabel, GroundTexture

ORIGIN, EAST = np.array([0.0, 0.0]), 0.0


def test_image_shape_and_type(scene):
    frame = FrontCamera(CameraConfig()).render(scene.snapshot([scene.car(0, 0)]), 0)
    assert isinstance(frame, CameraFrame)
    assert frame.image.shape == (3, 64, 192) and frame.image.dtype == np.uint8
    assert frame.instance.shape == (64, 192) and frame.pixel_count.shape == (1,)
    assert frame.pixel_count[0] == 0 and not frame.visible[0]  # the ego's own box is not drawn


def test_a_box_lands_on_known_pixels(scene):
    # f = 96 / tan(50 deg) = 80.55 px; near face at 20 m, half width 1 m -> u in 96 +- 4.03,
    # so columns 92..99; rows from the horizon (32) down to the foot at 32 + 80.55 * 1.5 / 20 = 38.04
    snap = scene.snapshot([scene.car(22.25, 0.0, size=(4.5, 2.0, 1.5))])
    frame = FrontCamera(CameraConfig()).render_from(snap, ORIGIN, EAST)
    rows, cols = np.nonzero(frame.instance == 0)
    assert (cols.min(), cols.max()) == (92, 99)
    assert (rows.min(), rows.max()) == (32, 37)
    assert frame.pixel_count[0] == 8 * 6 == rows.size and frame.visible[0]


def test_a_car_behind_a_building_is_hidden_until_it_moves_into_view(scene):
    cam = FrontCamera(CameraConfig(), None, [scene.building(15, -5, 25, 5, height=10.0)])
    hidden = cam.render_from(scene.snapshot([scene.car(40, 0)]), ORIGIN, EAST)
    assert hidden.pixel_count[0] == 0 and not hidden.visible[0]
    assert (hidden.instance == -2).sum() > 500  # the building fills the middle of the image
    shown = cam.render_from(scene.snapshot([scene.car(40, 20)]), ORIGIN, EAST)
    assert shown.visible[0] and shown.pixel_count[0] >= 10
    assert not np.array_equal(hidden.image, shown.image)


def test_a_truck_hides_the_car_behind_it_and_the_nearer_wins(scene):
    truck = scene.car(15, 0, size=(12.0, 2.5, 3.5))
    snap = scene.snapshot([truck, scene.car(35, 0), scene.car(35, 10)])
    frame = FrontCamera(CameraConfig()).render_from(snap, ORIGIN, EAST)
    assert frame.visible.tolist() == [True, False, True]
    # a car in front of the truck covers part of it
    snap2 = scene.snapshot([truck, scene.car(6, 0)])
    frame2 = FrontCamera(CameraConfig()).render_from(snap2, ORIGIN, EAST)
    assert frame2.pixel_count[1] > 0 and frame2.pixel_count[0] < frame.pixel_count[0]


def test_rendering_is_deterministic(scene):
    snap = scene.snapshot([scene.car(0, 0), scene.car(20, 3, 1.0), scene.car(30, -4, 2.0)])
    cam = FrontCamera(CameraConfig(), _map(), [scene.building(10, 8, 20, 18)])
    a, b = cam.render(snap, 0), cam.render(snap, 0)
    np.testing.assert_array_equal(a.image, b.image)
    np.testing.assert_array_equal(a.instance, b.instance)


def _map():
    road = np.array([[-50, -5], [100, -5], [100, 5], [-50, 5]], float)
    lines = (np.array([[-50, -1.75], [100, -1.75]]), np.array([[-50, 1.75], [100, 1.75]]))
    cross = np.array([[30, -5], [32, -5], [32, 5], [30, 5]], float)
    return GroundMap(road_polygons=(road,), lane_lines=lines, lane_line_dashed=(False, True), crosswalks=(cross,))


def test_ground_shows_road_lane_lines_and_sky(scene):
    frame = FrontCamera(CameraConfig(), _map()).render(scene.snapshot([scene.car(0, 0)]), 0)
    img = frame.image.astype(int)
    assert img[2, 0, 0] > img[0, 0, 0]  # sky: blue above
    bottom = img[:, -1, :].sum(axis=0)  # (W,) brightness of the bottom row
    # the solid line 1.75 m right of the camera meets the bottom row (z = 3.84 m) at u ~ 132.8
    assert int(np.argmax(bottom[96:])) + 96 in range(130, 136)
    assert bottom[96] < bottom[132]  # road between the lines is darker than paint


def test_ground_texture_labels():
    tex = GroundTexture(_map(), 0.1)
    lab = tex.lookup(np.array([0.0, 0.0, 0.0, 80.0, 31.0, 31.0]), np.array([0.0, -1.75, 20.0, 0.0, 0.25, 0.75]))
    assert lab.tolist() == [GroundLabel.ROAD, GroundLabel.LANE_MARKING, GroundLabel.OFF_ROAD,
                            GroundLabel.ROAD, GroundLabel.CROSSWALK, GroundLabel.ROAD]  # zebra: 0.5 m stripes
    assert tex.lookup(np.array([1e4]), np.array([1e4]))[0] == GroundLabel.OFF_ROAD
    dashed = tex.lookup(np.arange(0.0, 45.0, 0.5) + 0.05, np.full(90, 1.75))
    assert 0 < (dashed == GroundLabel.LANE_MARKING).mean() < 0.6  # 3 m on, 6 m off


def test_ground_map_validation():
    with pytest.raises(ConfigError, match="lane_line_dashed"):
        GroundMap(lane_lines=(np.zeros((2, 2)),), lane_line_dashed=(True, False))
    with pytest.raises(ConfigError, match="road_polygons"):
        GroundMap(road_polygons=(np.zeros((2, 2)),))


def test_cameras_can_share_one_texture(scene):
    snap = scene.snapshot([scene.car(0, 0), scene.car(20, 1)])
    tex = GroundTexture(_map(), CameraConfig().ground_resolution_m)
    a = FrontCamera(CameraConfig(), tex).render(snap, 0)
    b = FrontCamera(CameraConfig(), _map()).render(snap, 0)
    np.testing.assert_array_equal(a.image, b.image)
