"""Objects, the grasp task and the contact arrays: bad input is refused naming the field."""

from __future__ import annotations

import math

import numpy as np
import pydantic
import pytest

import softtwin as st
from softtwin.contact.forces import hertz_stiffness
from softtwin.contact.objects import Box, Cylinder, make_object, make_task
from softtwin.contact.params import LAYOUT_COLUMNS, contact_arrays, finger_placements, grasp_centre


@pytest.mark.parametrize(
    "fields,field",
    [
        (dict(radius=-0.01), "object.radius"),
        (dict(radius=0.0), "object.radius"),
        (dict(mass=-0.05), "object.mass"),
        (dict(mass=float("nan")), "object.mass"),
        (dict(mu=-0.1), "object.mu"),
        (dict(crush_force=0.0), "object.crush_force"),
        (dict(poisson=0.7), "object.poisson"),
        (dict(colour="red"), "object.colour"),
        (dict(kind="sphere"), "object.kind"),
    ],
)
def test_bad_cylinder_fields_are_refused_by_name(fields, field):
    data = dict(kind="cylinder", radius=0.03, mass=0.05) | fields
    with pytest.raises(st.ConfigError, match=field.replace(".", r"\.")):
        make_object(data)


@pytest.mark.parametrize(
    "fields,field",
    [
        (dict(width=-0.02), "object.width"),
        (dict(depth=0.0), "object.depth"),
        (dict(angle=4.0), "object.angle"),
    ],
)
def test_bad_box_fields_are_refused_by_name(fields, field):
    with pytest.raises(st.ConfigError, match=field.replace(".", r"\.")):
        make_object(dict(kind="box", width=0.04, depth=0.03, mass=0.1) | fields)


def test_missing_fields_are_named():
    with pytest.raises(st.ConfigError, match=r"object\.radius: Field required"):
        make_object(kind="cylinder", mass=0.05)
    with pytest.raises(st.ConfigError, match=r"object\.mass"):
        make_object(kind="box", width=0.04, depth=0.03)


@pytest.mark.parametrize(
    "fields,field",
    [
        (dict(lift_height=-1.0), "task.lift_height"),
        (dict(hold_time=-1.0), "task.hold_time"),
        (dict(slip_tolerance=0.0), "task.slip_tolerance"),
        (dict(support_mu=-0.2), "task.support_mu"),
        (dict(target=-0.5), "task.target"),
    ],
)
def test_bad_task_fields_are_refused_by_name(fields, field):
    with pytest.raises(st.ConfigError, match=field.replace(".", r"\.")):
        make_task(fields)


def test_objects_are_frozen_and_validated_models():
    obj = make_object(kind="cylinder", radius=0.03, mass=0.05)
    assert isinstance(obj, Cylinder) and obj.mu == 0.5
    with pytest.raises(pydantic.ValidationError):
        obj.radius = 0.1  # type: ignore[misc]
    data = obj.model_dump()
    del data["radius"]
    box = make_object(data | dict(kind="box", width=0.04, depth=0.02))
    assert isinstance(box, Box) and box.half_width == pytest.approx(math.hypot(0.04, 0.02) / 2)


def test_default_layout_is_two_opposed_fingers(paper):
    places = finger_placements(paper)
    assert len(places) == 2
    (b0, a0, s0), (b1, a1, s1) = places
    assert b0 == (-paper.contact.spacing / 2, 0.0) and b1 == (paper.contact.spacing / 2, 0.0)
    assert s0 == -s1
    assert grasp_centre(paper) == pytest.approx((0.0, paper.contact.length / 2))
    three = st.load_config("three-finger")
    assert [p[2] for p in finger_placements(three)] == [-1, 1, -1]


def test_contact_arrays_hold_the_layout_and_hertz_stiffness(paper):
    obj = make_object(kind="cylinder", radius=0.03, mass=0.05)
    ca = contact_arrays(paper, obj)
    assert ca.layout.shape == (2, len(LAYOUT_COLUMNS))
    # unit axes, bending normal perpendicular to the axis
    for row in ca.layout:
        assert math.hypot(row[2], row[3]) == pytest.approx(1.0)
        assert row[2] * row[4] + row[3] * row[5] == pytest.approx(0.0, abs=1e-15)
    c = paper.contact
    k = hertz_stiffness(c.modulus, c.poisson, obj.modulus, obj.poisson, c.radius, obj.radius)
    assert ca.field("k") == pytest.approx(k)
    assert ca.field("lam") == pytest.approx(1.5 * c.damping * k)
    assert ca.field("inv_mass") == pytest.approx(1 / 0.05)
    assert ca.start == pytest.approx(grasp_centre(paper))
    fixed = contact_arrays(paper, make_object(obj, fixed=True))
    assert fixed.field("inv_mass") == 0.0


def test_an_object_wider_than_the_opening_is_refused(paper):
    opening = paper.contact.spacing - 2 * paper.contact.radius  # between straight fingers
    obj = make_object(kind="cylinder", radius=0.51 * opening, mass=0.05)
    with pytest.raises(st.ConfigError, match=r"object\.radius.*wider than the opening") as err:
        contact_arrays(paper, obj)
    assert "allowed: object.radius <" in str(err.value)
    contact_arrays(paper, make_object(obj, radius=0.49 * opening))  # just fits
    box = make_object(kind="box", width=1.01 * opening, depth=0.02, mass=0.05)
    with pytest.raises(st.ConfigError, match=r"object\.width"):
        contact_arrays(paper, box)


def test_an_object_on_a_finger_base_is_refused(paper):
    bx = -paper.contact.spacing / 2
    obj = make_object(kind="cylinder", radius=0.005, mass=0.05, position=(bx, 0.01))
    with pytest.raises(st.ConfigError, match=r"object\.position.*lies on finger 0"):
        contact_arrays(paper, obj)
    # overlapping the base region from the side
    obj = make_object(obj, position=(bx + 0.009, 0.006))
    with pytest.raises(st.ConfigError, match=r"object\.radius.*overlaps finger 0"):
        contact_arrays(paper, obj)


def test_an_object_in_the_palm_is_refused(paper):
    obj = make_object(kind="cylinder", radius=0.02, mass=0.05, position=(0.0, 0.01))
    with pytest.raises(st.ConfigError, match=r"object\.position.*palm"):
        contact_arrays(paper, obj)
    no_palm = paper.with_updates({"contact.palm_y": None})
    contact_arrays(no_palm, obj)  # without a palm it is allowed


def test_layout_must_match_the_fingers(paper):
    with pytest.raises(st.ConfigError, match=r"contact\.layout has 1 entries"):
        paper.with_updates({"contact.layout": [{"base": [0.0, 0.0], "direction": 1.5, "bend": 1}]})
    with pytest.raises(st.ConfigError, match=r"contact\.layout\.0\.bend"):
        paper.with_updates(
            {
                "contact.layout": [
                    {"base": [0.0, 0.0], "direction": 1.5, "bend": 2},
                    {"base": [0.1, 0.0], "direction": 1.5, "bend": 1},
                ]
            }
        )
    cfg = paper.with_updates(
        {
            "contact.layout": [
                {"base": [-0.05, 0.0], "direction": 1.6, "bend": -1},
                {"base": [0.05, 0.0], "direction": 1.5, "bend": 1},
            ]
        }
    )
    ca = contact_arrays(cfg, make_object(kind="cylinder", radius=0.02, mass=0.05))
    np.testing.assert_allclose(ca.layout[:, :2], [[-0.05, 0.0], [0.05, 0.0]])


def test_every_preset_loads_with_a_contact_section():
    for name in st.list_presets():
        cfg = st.load_config(name)
        assert cfg.contact.length > 0
        contact_arrays(cfg, make_object(kind="cylinder", radius=0.02, mass=0.05))
