"""The board's supervisor (firmware/rfpt_ctrl_core, rfpt_sup.h) against the host's.

``rfpt_sup`` is the C++ port of :class:`rfpt_controller.supervisor.Supervisor` on the controller
core's block hook, for the controller on the board. Over the shared open-loop input vectors
(test/vectors/native_vectors.*) a core supervised by it steps exactly as one supervised by the Python
class: the same command every step, the same grade, the same degrades and safe stops at the same
times (the faulted replays of the ``supervised`` cases degrade and end in a latched stop, PWM 0).
"""
from __future__ import annotations

import ctypes

import pytest

from rfpt_common.cparams import fill_struct
from rfpt_common.faults import BY_NAME
from rfpt_controller.native import NativeRfptController, _Api
from rfpt_controller.params import CONTROLLER_PARAMS
from rfpt_tools import native_vectors

pytestmark = pytest.mark.unit

VECTORS = native_vectors.load()
KINDS = {1: 'degrade', 2: 'safe_stop'}
CODES = {f.code: f.reason for f in BY_NAME.values()}


class SupEvent(ctypes.Structure):
    _fields_ = [('kind', ctypes.c_int), ('fault', ctypes.c_int), ('t_s', ctypes.c_double), ('value', ctypes.c_double)]


class BoardSupervisor:
    """``rfpt_sup`` over ctypes, supervising a :class:`NativeRfptController` in place of its Python one."""

    def __init__(self, ctrl: NativeRfptController):
        self.api = api = _Api.get()
        lib = self.lib = api.lib
        lib.rfpt_sup_sizeof.restype = lib.rfpt_sup_alignof.restype = ctypes.c_size_t
        lib.rfpt_sup_init.restype = ctypes.c_void_p
        lib.rfpt_sup_init.argtypes = [ctypes.c_void_p, ctypes.c_size_t, ctypes.c_void_p]
        for fn in ('rfpt_sup_configure', 'rfpt_sup_attach'):
            getattr(lib, fn).argtypes = [ctypes.c_void_p, ctypes.c_void_p]
        lib.rfpt_sup_reset.argtypes = [ctypes.c_void_p]
        lib.rfpt_sup_grade.argtypes = lib.rfpt_sup_event_count.argtypes = [ctypes.c_void_p]
        lib.rfpt_sup_get_event.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.POINTER(SupEvent)]
        size, align = lib.rfpt_sup_sizeof(), lib.rfpt_sup_alignof()
        self._mem = ctypes.create_string_buffer(size + align)
        addr = ctypes.addressof(self._mem)
        self.h = addr + (-addr) % align
        assert lib.rfpt_sup_init(self.h, size, ctypes.byref(self._struct(ctrl.params)))
        ctrl.set_block_hook(None)
        assert lib.rfpt_sup_attach(self.h, ctrl.handle) == 0

    def _struct(self, params):
        return fill_struct(CONTROLLER_PARAMS, self.api.params_struct(), params)

    def configure(self, params) -> None:
        assert self.lib.rfpt_sup_configure(self.h, ctypes.byref(self._struct(params))) == 0

    def reset(self) -> None:
        self.lib.rfpt_sup_reset(self.h)

    @property
    def grade(self) -> int:
        return self.lib.rfpt_sup_grade(self.h)

    def events(self) -> list[tuple]:
        out = []
        for i in range(self.lib.rfpt_sup_event_count(self.h)):
            ev = SupEvent()
            assert self.lib.rfpt_sup_get_event(self.h, i, ctypes.byref(ev)) == 0
            out.append((KINDS[ev.kind], CODES[ev.fault], ev.t_s))
        return out


@pytest.mark.parametrize('case', VECTORS['controller'], ids=lambda c: c['name'])
def test_the_board_supervisor_steps_as_the_hosts(case):
    host, board = NativeRfptController(case['controller']), NativeRfptController(case['controller'])
    sup = BoardSupervisor(board)
    events = {step: (kind, arg) for step, kind, arg in case['events']}
    cols = [case['data'][c].tolist() for c in native_vectors.CONTROLLER_COLUMNS]
    host_events = []
    for k, row in enumerate(zip(*cols)):
        if k in events:
            kind, arg = events[k]
            if kind == 'set':
                sup.configure(board.set_params(arg))
                host.set_params(arg)
            elif kind == 'enable':
                host.enabled = board.enabled = arg
            else:
                host_events += host.supervisor.events
                host.reset()
                board.reset()
                sup.reset()
        a, b = host.step(*row), board.step(*row)
        assert a == b, f'step {k}: host {a!r}, board {b!r}'
        assert host.supervisor.grade == sup.grade, f'step {k}: grade'
        assert host.internal_values() == board.internal_values(), f'step {k}'
    want = [(e.kind, e.reason, e.t_s) for e in host.supervisor.events]
    assert sup.events() == want
    if 'supervised' in case['name']:
        kinds = [e.kind for e in host_events + host.supervisor.events]
        assert 'degrade' in kinds and 'safe_stop' in kinds, kinds


def test_a_window_the_board_cannot_hold_is_refused():
    # the host library holds the spec's longest windows; this one is longer than the spec allows
    ctrl = NativeRfptController({})
    ctrl.params = dict(ctrl.params, saturation_stop_window_s=600.01)
    api = _Api.get()
    lib = api.lib
    BoardSupervisor(NativeRfptController({}))   # declares the signatures
    mem = ctypes.create_string_buffer(lib.rfpt_sup_sizeof() + 16)
    addr = ctypes.addressof(mem)
    st = fill_struct(CONTROLLER_PARAMS, api.params_struct(), ctrl.params)
    assert not lib.rfpt_sup_init(addr + (-addr) % 16, lib.rfpt_sup_sizeof(), ctypes.byref(st))
