"""Tests of crash_analysis.viz.scene: grid, label placement, tyre marks and rest positions."""

import math
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
from rerun.chunk import RrdReader

from crash_analysis.core.contact import Footprint
from crash_analysis.viz import scene


def read_static(path):
    """Return {entity path: {column: first row's value}} of an .rrd's static chunks."""
    out: dict[str, dict] = {}
    reader = RrdReader(path)
    (store,) = reader.recordings()
    for chunk in reader.stream(store=store).to_chunks():
        if chunk.is_static:
            batch = chunk.to_record_batch()
            row = out.setdefault(chunk.entity_path, {})
            for name in batch.schema.names:
                row[name] = batch.column(name).to_pylist()[0]
    return out


def write_rrd(path: Path, log) -> Path:
    rec = rr.RecordingStream('crash_analysis', recording_id='scene-test', send_properties=False)
    rec.save(str(path))
    log(rec)
    rec.flush()
    rec.disconnect()
    return path


def sliding_car(t: int = 50):
    """Return wheel paths (T, 4, 2) of a car sliding straight along x at 10 m/s, 100 Hz, and a
    sliding mask: the front wheels slide from sample 10 to 29, the rear ones at 40 and 41 only.
    """
    x = np.arange(t) * 0.1
    offsets = np.array([[1.4, 0.8], [1.4, -0.8], [-1.4, 0.8], [-1.4, -0.8]])
    wheels = np.stack([np.stack([x, np.zeros(t)], axis=1) + o for o in offsets], axis=1)
    sliding = np.zeros((t, 4), bool)
    sliding[10:30, :2] = True
    sliding[40:42, 2:] = True
    return wheels, sliding


def test_tyre_marks_are_the_sliding_stretches_of_each_wheel_path():
    wheels, sliding = sliding_car()
    marks = scene.tyre_mark_strips_m(wheels, sliding)
    # Front wheels: sliding at samples 10..29 leaves a mark from sample 10 to 30, 2.0 m long.
    # Rear wheels: samples 40, 41 -> a mark from 40 to 42, 0.2 m.
    lengths = sorted(round(float(np.hypot(*(m[-1] - m[0]))), 9) for m in marks)
    assert lengths == [0.2, 0.2, 2.0, 2.0]
    front_left = next(m for m in marks if m[0, 1] == 0.8 and m[0, 0] > 1.4)
    np.testing.assert_allclose(front_left[0], [1.4 + 1.0, 0.8])
    np.testing.assert_allclose(front_left[-1], [1.4 + 3.0, 0.8])


def test_a_wheel_sliding_only_at_the_last_sample_leaves_no_mark():
    wheels, _ = sliding_car(5)
    sliding = np.zeros((5, 4), bool)
    sliding[-1, 0] = True
    assert scene.tyre_mark_strips_m(wheels, sliding) == []


@pytest.mark.parametrize(
    ('wheels', 'sliding', 'match'),
    [
        (np.zeros((5, 3, 2)), np.zeros((5, 4), bool), r'shape \(T, 4, 2\), got \(5, 3, 2\)'),
        (np.zeros((5, 4, 2)), np.zeros((4, 4), bool), r'bool array of shape \(5, 4\)'),
        (np.zeros((5, 4, 2)), np.zeros((5, 4)), r'bool array of shape \(5, 4\)'),
    ],
)
def test_tyre_marks_refuse_arrays_of_the_wrong_shape(wheels, sliding, match):
    with pytest.raises(ValueError, match=match):
        scene.tyre_mark_strips_m(wheels, sliding)


def test_log_tyre_marks_draws_faint_paths_and_dark_thick_marks(tmp_path):
    wheels, sliding = sliding_car()
    path = write_rrd(
        tmp_path / 'marks.rrd',
        lambda rec: scene.log_tyre_marks(
            rec, '/vehicles/audi/tyre_marks', wheels, sliding, (0, 150, 255)
        ),
    )
    static = read_static(path)
    paths = static['/vehicles/audi/tyre_marks/paths']
    marks = static['/vehicles/audi/tyre_marks/marks']
    assert len(paths['LineStrips2D:strips']) == 4
    assert all(len(p) == 50 for p in paths['LineStrips2D:strips'])
    assert len(marks['LineStrips2D:strips']) == 4
    (path_rgba,), (mark_rgba,) = paths['LineStrips2D:colors'], marks['LineStrips2D:colors']
    assert path_rgba & 0xFF < 0x80 and mark_rgba & 0xFF == 0xFF  # faint vs opaque
    path_rgb = [(path_rgba >> s) & 0xFF for s in (24, 16, 8)]
    mark_rgb = [(mark_rgba >> s) & 0xFF for s in (24, 16, 8)]
    assert sum(mark_rgb) < sum(path_rgb)  # dark
    (path_radius,), (mark_radius,) = paths['LineStrips2D:radii'], marks['LineStrips2D:radii']
    assert mark_radius == pytest.approx(scene.TYRE_WIDTH_M / 2) and mark_radius > path_radius


def test_log_rest_position_draws_the_pose_labelled(tmp_path):
    footprint = Footprint(length_m=5.0, width_m=1.9)
    yaw = math.radians(37.0)
    path = write_rrd(
        tmp_path / 'rest.rrd',
        lambda rec: scene.log_rest_position(
            rec,
            '/vehicles/audi/rest',
            np.array([12.34, -4.51]),
            yaw,
            scene.rest_label('audi', np.array([12.34, -4.51]), yaw),
            footprint=footprint,
        ),
    )
    static = read_static(path)
    (label,) = static['/vehicles/audi/rest/label']['Points2D:labels']
    assert label == 'audi at rest (12.3, -4.5) m, 37 deg'
    (vector,) = static['/vehicles/audi/rest/heading']['Arrows2D:vectors']
    assert math.atan2(vector[1], vector[0]) == pytest.approx(yaw, abs=1e-6)
    (outline,) = static['/vehicles/audi/rest/outline']['LineStrips2D:strips']
    outline = np.array(outline)
    # A closed 5.0 x 1.9 m rectangle about the CG: sides 5.0 and 1.9 m, centre at the CG.
    sides = np.hypot(*np.diff(outline, axis=0).T)
    np.testing.assert_allclose(sorted(sides), [1.9, 1.9, 5.0, 5.0], atol=1e-5)
    np.testing.assert_allclose(outline[:4].mean(axis=0), [12.34, -4.51], atol=1e-5)
    # Above the outline: the label's box (hanging below its anchor) clears the outline's top.
    (anchor,) = static['/vehicles/audi/rest/label']['Points2D:positions']
    size = scene.label_size(label, scene.TYPICAL_METRES_PER_PX)
    assert anchor[1] - size.gap_m - size.height_m == pytest.approx(outline[:, 1].max(), abs=1e-5)


def test_the_rest_label_gives_the_yaw_in_minus_180_to_180():
    assert scene.rest_label('mazda', np.array([0.0, 0.0]), math.radians(350.0)).endswith(
        ', -10 deg'
    )


def test_log_rest_position_without_text_draws_no_label(tmp_path):
    path = write_rrd(
        tmp_path / 'rest.rrd',
        lambda rec: scene.log_rest_position(rec, '/vehicles/a/rest', np.zeros(2), 0.0, ''),
    )
    static = read_static(path)
    assert '/vehicles/a/rest/cg' in static and '/vehicles/a/rest/label' not in static


def test_log_rest_position_refuses_a_bad_pose(tmp_path):
    rec = rr.RecordingStream('crash_analysis', recording_id='bad', send_properties=False)
    with pytest.raises(ValueError, match='position_m must be 2 finite metres'):
        scene.log_rest_position(rec, '/vehicles/a/rest', np.array([np.nan, 0.0]), 0.0, 'a')
    with pytest.raises(ValueError, match='yaw_rad must be finite, got inf'):
        scene.log_rest_position(rec, '/vehicles/a/rest', np.array([0.0, 0.0]), math.inf, 'a')


def test_grid_lines_cover_the_bounds_on_whole_major_steps():
    minor, major = scene.grid_lines_m((-3.2, 7.9, -1.1, 2.0), 1.0, 5.0)
    xs_major = sorted(s[0, 0] for s in major if s[0, 0] == s[1, 0])
    ys_major = sorted(s[0, 1] for s in major if s[0, 1] == s[1, 1])
    assert xs_major == [-5.0, 0.0, 5.0, 10.0] and ys_major == [-5.0, 0.0, 5.0]
    xs_minor = {s[0, 0] for s in minor if s[0, 0] == s[1, 0]}
    assert xs_minor == set(np.arange(-5.0, 10.5, 1.0)) - set(xs_major)
    # Each line spans the whole rounded-out grid.
    assert {(s[0, 1], s[1, 1]) for s in minor if s[0, 0] == s[1, 0]} == {(-5.0, 5.0)}


def test_the_grid_spacing_grows_with_the_scene():
    assert scene.grid_spacing_m((0.0, 40.0, 0.0, 20.0)) == (1.0, 5.0)
    assert scene.grid_spacing_m((0.0, 200.0, 0.0, 20.0)) == (2.0, 10.0)
    assert scene.grid_spacing_m((0.0, 5000.0, 0.0, 20.0)) == (20.0, 100.0)


def test_a_label_the_arrow_crosses_moves_the_least_rows_and_one_it_misses_stays():
    # The box hangs at y in [-0.7, -0.1] under an anchor at y = 0; a row is 0.7 m.
    size = scene.LabelSize(width_m=2.0, height_m=0.6, gap_m=0.1)

    def shaft_at(y):
        return scene.Segment(
            stamp_ns=100, origin_m=np.array([-3.0, y]), vector_m=np.array([6.0, 0])
        )

    anchors = np.array([[0.0, 0.0], [0.0, 0.0], [0.0, 5.0]])
    stamps = np.array([50, 100, 100])
    out = scene.clear_of_segments(anchors, stamps, size, [shaft_at(-0.2)])
    np.testing.assert_array_equal(out[0], [0.0, 0.0])  # before the arrow is drawn
    np.testing.assert_array_equal(out[2], [0.0, 5.0])  # far from it
    # Near the box's top: one row down leaves 0.6 m, more than the 0.3 m margin.
    np.testing.assert_allclose(out[1], [0.0, -0.7])
    # Near its bottom: one row down would still meet it (0.15 m), one row up is clear.
    out = scene.clear_of_segments(anchors, stamps, size, [shaft_at(-0.65)])
    np.testing.assert_allclose(out[1], [0.0, 0.7])


def test_a_label_behind_the_tail_leaves_the_tail_and_shaft_out():
    size = scene.LabelSize(width_m=2.0, height_m=0.6, gap_m=0.1)
    for angle in np.radians([0.0, 30.0, 90.0, 135.0, 200.0, 270.0, 333.0]):
        u = np.array([math.cos(angle), math.sin(angle)])
        arrow = scene.Segment(0, np.array([1.0, 2.0]), 5.0 * u)
        anchor = scene.behind_tail_m(arrow, size)
        centre = anchor - [0.0, size.gap_m + size.height_m / 2]
        # The box's centre is on the arrow's line, behind the tail.
        offset = centre - arrow.origin_m
        assert abs(offset[0] * u[1] - offset[1] * u[0]) < 1e-9 and offset @ u < 0
        # The tail lies outside the box grown by the margin, but only just.
        gap = np.abs(offset) - [size.width_m / 2, size.height_m / 2]
        assert gap.max() > scene.LABEL_MARGIN_M
        assert gap.max() < scene.LABEL_MARGIN_M + 0.05
        # And the shaft misses it: clearing leaves it where it is.
        cleared = scene.clear_of_segments(anchor[None], np.array([0]), size, [arrow])
        np.testing.assert_array_equal(cleared[0], anchor)
