"""The kernel's arguments and packed arrays are named: the names match the kernel's signature,
the packing puts each attribute in the row its name says, and no module of the engine's faces
indexes a packed array by a bare number."""

from __future__ import annotations

import ast
import inspect
from pathlib import Path

import numpy as np
import pytest

import softtwin
from softtwin.contact import params as cparams
from softtwin.contact import state as cstate
from softtwin.engine import kernel, reference
from softtwin.engine.rollout import ContactArgs, GripperState, KernelArgs, kernel_arguments
from softtwin.model import params as mparams
from softtwin.model.params import GripperArrays


def _names(fn) -> list[str]:
    return list(inspect.signature(getattr(fn, "py_func", fn)).parameters)


def test_kernel_args_are_the_kernels_parameters_in_order():
    assert list(KernelArgs._fields) == _names(kernel.rollout_kernel)
    assert _names(kernel.rollout_blocks) == ["blk_lo", "blk_hi", *KernelArgs._fields]
    contact = _names(kernel.rollout_kernel_contact)
    assert contact == [*KernelArgs._fields, *ContactArgs._fields]
    ref = _names(reference.rollout_reference)
    assert ref == [*KernelArgs._fields, "contact", *ContactArgs._fields]


def test_kernel_arguments_fill_each_field_from_its_namesake(paper):
    a = GripperArrays.from_config(paper)
    state = GripperState.initial(3, a)
    xi = np.zeros((3, a.n_fingers, 2))
    w = np.zeros((1, a.n_pumps, 4))
    args = kernel_arguments(a, xi, state, w, w.copy(), 0.05, 2, np.zeros(3))
    assert isinstance(args, tuple) and len(args) == len(KernelArgs._fields)
    for name in ("theta", "omega", "phi", "pressure", "direction", "v_last", "cycles", "n_eff"):
        assert getattr(args, name) is getattr(state, name)
    assert args.xi is xi and args.w_cmd is w and args.dt == 0.05 and args.substeps == 2
    part = args.rows(1, 3)
    assert part.theta.shape[0] == 2 and part.w_cmd is w and part.fpar is args.fpar


def test_packed_rows_hold_the_attribute_they_are_named_after(paper):
    a = GripperArrays.from_config(paper)
    pump_of, fpar, ppar, table, spar = a.packed()
    np.testing.assert_array_equal(pump_of, a.pump_of)
    for rows, packed in (
        (mparams.FINGER_ROWS, fpar),
        (mparams.PUMP_ROWS, ppar),
        (mparams.TABLE_ROWS, table),
        (mparams.SCALAR_ROWS, spar),
    ):
        assert packed.shape[0] == len(rows) and packed.flags.c_contiguous
        for r, name in enumerate(rows):
            np.testing.assert_array_equal(packed[r], getattr(a, name))
    assert fpar[mparams.FINGER_GAIN].tolist() == list(a.gain)
    assert ppar[mparams.PUMP_STROKE].tolist() == list(a.stroke)
    assert table[mparams.TABLE_SIGMA_WN].tolist() == list(a.table_sigma_wn)
    assert spar[mparams.SCALAR_CYCLE_THRESHOLD] == a.cycle_threshold


@pytest.mark.parametrize(
    "module, names, prefix",
    [
        (cstate, cstate.OBJ_STATE, "OBJ_"),
        (cparams, cparams.LAYOUT_COLUMNS, "LAY_"),
        (cparams, cparams.OBJECT_FIELDS, "OBJP_"),
    ],
)
def test_column_constants_follow_their_names_tuple(module, names, prefix):
    for k, name in enumerate(names):
        assert getattr(module, prefix + name.upper()) == k
    assert [cstate.OBJ_STATE[c] for c in cstate.OBJ_RECORDED] == ["x", "y", "z", "zb"]


def test_contact_arrays_put_each_entry_under_its_name(paper):
    from softtwin.contact.objects import make_object

    obj = make_object(kind="cylinder", radius=0.03, mass=0.05, mu=0.4)
    ca = cparams.contact_arrays(paper, obj, gravity=9.81)
    assert ca.obj[cparams.OBJP_MASS] == 0.05 and ca.obj[cparams.OBJP_RADIUS] == 0.03
    assert ca.obj[cparams.OBJP_MU] == 0.4 and ca.obj[cparams.OBJP_GRAVITY] == 9.81
    assert ca.layout[0, cparams.LAY_LENGTH] == paper.contact.length
    start = cstate.ContactState.initial(2, ca)
    assert start.obj[0, cstate.OBJ_X] == ca.start[0]
    assert start.obj[0, cstate.OBJ_N_SUPPORT] == pytest.approx(0.05 * 9.81)


# arrays whose columns have names; an integer index into one of them is a bare number
PACKED = {
    "obj",
    "obj_s",
    "obj_par",
    "o",
    "lay",
    "lay_i",
    "fpar",
    "ppar",
    "spar",
    "table",
    "cwork",
    "cwork_s",
    "work",
    "obj_out",
    "c_scr",
    "scratch",
    "xi",
}
ROW_FIRST = {"obj_par", "fpar", "ppar", "spar", "table", "c_scr", "scratch"}
SRC = Path(softtwin.__file__).parent
FACES = [
    "engine/kernel.py",
    "engine/reference.py",
    "engine/rollout.py",
    "contact/dynamics.py",
    "contact/params.py",
    "contact/state.py",
    "grasp.py",
    "envs/grasp.py",
]


def _base(node):
    while isinstance(node, (ast.Subscript, ast.Attribute)):
        if isinstance(node, ast.Attribute):
            return node.attr
        node = node.value
    return node.id if isinstance(node, ast.Name) else None


def _int_index(sl) -> bool:
    parts = sl.elts if isinstance(sl, ast.Tuple) else [sl]
    for p in parts:
        if isinstance(p, ast.Constant) and isinstance(p.value, int):
            return True
        if isinstance(p, ast.Slice) and any(
            isinstance(b, ast.Constant) and b.value not in (None, 0) for b in (p.lower, p.upper)
        ):
            return True
    return False


@pytest.mark.parametrize("path", FACES)
def test_no_bare_column_numbers(path):
    tree = ast.parse((SRC / path).read_text())
    bad = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Subscript) and _base(node.value) in PACKED:
            sl = node.slice
            parts = sl.elts if isinstance(sl, ast.Tuple) else [sl]
            name = _base(node.value)
            if name in ROW_FIRST:  # the named index comes first: fpar[FINGER_GAIN, i]
                named = parts[:1]
            elif len(parts) == 1 and name in ("obj", "xi"):
                continue  # a whole sample's row, obj[s]
            else:  # the sample index may be a number (row 0 of a batch of one), the column not
                named = parts[-1:]
            if any(_int_index(c) for c in named):
                bad.append(f"{path}:{node.lineno}: {ast.unparse(node)}")
    assert not bad, "\n".join(bad)
