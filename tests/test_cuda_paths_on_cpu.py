"""The code paths only CUDA takes, run on every device (so on the CPU of CI) beside the CPU's.

Each test steps a small dam break (:func:`~warp_erosion.bench.solver.standard_scene` of 343
particles: 7³, so that the tiled launches' blocks of 128 and 256 threads leave a partial last
block) with either solver, or a column eroding a slab (:data:`ERODING`, 320 particles), twice from one developed state (a checkpoint after :data:`DEVELOP_FRAMES` frames: the
column collapsing, particles at the walls and off the lattice), once with a device choice as the
CPU makes it and once as CUDA makes it, and compares:

- ``Workspace.cuda_variants`` (the hot loops written once, not ``split_walls``; the tiled
  reductions in blocks of :data:`~warp_erosion.passes.dfsph.SOLVE_BLOCK` and
  :data:`~warp_erosion.kernels.diagnostics.CHECK_BLOCK`) with DFSPH's ``Solve.by_row`` 0, under
  ``wp.config.enable_cpu_blocks`` (Warp's CPU backend otherwise runs a tiled launch one thread a
  block, whatever block_dim asks);
- the neighbour grid's cells of h/2 (``Simulation(cell_ratio=0.5)``, CUDA's default) against h;
- the CUDA-graph path's time loop (``Simulation.use_graph``: frames replayed as captured graphs)
  against the plain one, the graphs emulated (:class:`_EmulatedGraphs`).

Not run on the CPU: real CUDA graphs (capture, replay, conditional nodes) and ``fast_math`` (the
CPU build ignores it).
"""

from __future__ import annotations

import copy
import functools

import numpy as np
import pytest
import warp as wp

from warp_erosion.bench.solver import standard_scene
from warp_erosion.config import load_scene_config
from warp_erosion.kernels.diagnostics import CHECK_BLOCK
from warp_erosion.passes.dfsph import SOLVE_BLOCK, _solve
from warp_erosion.scene import Scene
from warp_erosion.solver import Simulation

COUNT = 343
"""Particles of the dam break: 2 × 128 + 87 and 256 + 87, a partial last block of both sizes."""

DEVELOP_FRAMES = 3
"""Frames (0.1 s) run from the lattice before the state the tests start from."""

FRAMES = 2
"""Frames each test's runs step from the developed state."""

CASES = ("wcsph", "dfsph", "periodic", "eroding")


ERODING = {
    "name": "eroding_slab",
    "simulation": {"fps": 50},
    "domain": {"lower": [0.0, 0.0, 0.0], "upper": [0.16, 0.2, 0.16], "walls": "box"},
    "fluid": {"spacing": 0.02, "block": [{"lower": [0.0, 0.04, 0.0], "upper": [0.08, 0.16, 0.16]}]},
    "solid": [
        {
            "mesh": "box",
            "name": "slab",
            "scale": [0.16, 0.04, 0.16],
            "translation": [0.08, 0.02, 0.08],
            "erosion_rate": 50.0,
            "critical_stress": 0.0,
        }
    ],
}
"""A column of water falling beside and onto an eroding slab (volume-sampled box): solids,
Akinci boundary masses, the erosion law every :attr:`Simulation.erosion_interval` steps."""


def _scene_data(case: str) -> dict:
    """``case``: "wcsph" or "dfsph" (the dam break with that solver), "periodic" (DFSPH's, the
    column filling the box across its periodic z: images in the lists, walls on x and y alone)
    or "eroding" (WCSPH)."""
    if case == "eroding":
        return copy.deepcopy(ERODING)
    data = standard_scene(COUNT)
    data["fluid"]["solver"] = "wcsph" if case == "wcsph" else "dfsph"
    if case == "periodic":
        data["domain"]["periodic"] = ["z"]
    return data


def _is_dfsph(case: str) -> bool:
    return case in ("dfsph", "periodic")


def _dam_break(device: str, case: str, **kw) -> Simulation:
    sim = Simulation(Scene(load_scene_config(_scene_data(case)), device=device), device=device, **kw)
    sim.use_graph = False
    return sim


@functools.cache
def _developed(device: str, case: str) -> dict:
    """The checkpoint of ``case`` after :data:`DEVELOP_FRAMES` frames (the defaults)."""
    sim = _dam_break(device, case)
    for _ in range(DEVELOP_FRAMES):
        sim.advance_frame()
    return sim.checkpoint()


def _from_developed(device: str, case: str, **kw) -> Simulation:
    sim = _dam_break(device, case, **kw)
    sim.restore(_developed(device, case))
    return sim


def _by_id(sim: Simulation, name: str) -> np.ndarray:
    values = getattr(sim.state, name).numpy()
    return values[np.argsort(sim.state.ids.numpy())]


def _end(sim: Simulation) -> dict:
    """What a run leaves that the choices under test could change."""
    return {
        "steps": sim.step_count,
        "dt": sim.dt,
        "max_speed": sim.max_speed,
        "max_acceleration": sim.max_acceleration,
        "detached": sim.detached_count,
        **{name: _by_id(sim, name) for name in ("positions", "velocities", "density", "phase")},
        **({"remaining": _by_id(sim, "remaining")} if sim.features.erosion else {}),
    }


def _assert_same_end(a: dict, b: dict) -> None:
    for name, value in a.items():
        if isinstance(value, np.ndarray):
            np.testing.assert_array_equal(value, b[name], err_msg=name)
        else:
            assert value == b[name], name


def _cuda_variants(sim: Simulation) -> None:
    """Switch ``sim``'s passes to the launches the other kind of device makes."""
    ws = sim.workspace
    ws.cuda_variants = not ws.cuda_variants
    if sim.features.dfsph:
        _solve(ws).by_row = 0 if ws.cuda_variants else 1


@wp.kernel
def _report_block_dim(out: wp.array(dtype=wp.int32)):
    block, lane = wp.tid()
    if block == 0 and lane == 0:
        out[0] = wp.block_dim()


@pytest.fixture
def cpu_blocks(device, monkeypatch):
    """Tiled launches on the CPU run the block_dim they ask for (cooperative fibers), as on CUDA;
    a launch asking for 1 still runs one thread a block. Checked: were the setting gone (another
    Warp), the CUDA variants would silently run blocks of 1."""
    monkeypatch.setattr(wp.config, "enable_cpu_blocks", True)
    for block in (1, SOLVE_BLOCK, CHECK_BLOCK):
        seen = wp.zeros(1, dtype=wp.int32, device=device)
        wp.launch_tiled(_report_block_dim, dim=[2], inputs=[seen], block_dim=block, device=device)
        assert int(seen.numpy()[0]) == block


@pytest.mark.parametrize("case", CASES)
def test_cuda_launch_variants_step_alike(device, case, cpu_blocks):
    """The device's own launches and the other kind's step bit for bit alike.

    Bit-identical, because per particle the arithmetic is the same in the same order: a particle
    away from every wall runs the walled loop with no image to add (``wall_mask`` 0) where the
    split loop leaves the image loop out; the column and row layouts of DFSPH's pair
    coefficients hold the same values at other addresses; a block's maxima and integer counts do
    not depend on its size. Only the solves' residual sums (tile sums, then one atomic a block,
    against one atomic a particle) are added in another order: they agree to float32 round-off
    (rtol 1e-5: sums of ≤ 343 positive terms, each rounding ≤ 6e-8 relative) and, since none lies
    at its tolerance here, stop the solves after the same iterations."""
    runs = []
    for flip in (False, True):
        sim = _from_developed(device, case)
        if flip:
            _cuda_variants(sim)
        for _ in range(FRAMES):
            sim.advance_frame()
        runs.append((sim.workspace.cuda_variants, _end(sim), sim.solver_stats))
    (cuda_a, end_a, stats_a), (cuda_b, end_b, stats_b) = runs
    assert cuda_a != cuda_b and end_a["steps"] > 0
    assert np.abs(end_a["velocities"]).max() > 0.1  # the column is falling
    _assert_same_end(end_a, end_b)
    if _is_dfsph(case):
        for solve in ("density", "divergence"):
            a, b = stats_a[solve], stats_b[solve]
            for key in ("iterations", "max_iterations", "steps", "capped", "max_source"):
                assert a[key] == b[key], (solve, key)
            for key in ("residual", "max_residual", "mean_residual"):
                assert a[key] == pytest.approx(b[key], rel=1e-5), (solve, key)


@pytest.mark.parametrize("case", CASES)
def test_cells_of_half_h_step_like_cells_of_h(device, case):
    """CUDA's default grid (cells of h/2) finds the neighbours the CPU's (cells of h) finds, in
    another order: the sums agree to float32 round-off. After one step from the developed state:
    density to rtol 1e-5 (sums of ~30 positive terms, float32 ε 6e-8; measured 2.4e-7), the
    accelerations to 10⁻³ of max |a| (the pressure terms nearly cancel, so their sums' round-off
    is on the scale of the largest term, not of a_i; measured 1.1e-4 and 4.7e-5 of max |a|) and the
    velocities to 1e-4 m/s (measured 9e-7 and 2.6e-6); WCSPH after a frame, the positions to 1e-6 m
    (5e-5 of the 0.02 m spacing; measured 3e-8 after 12 steps). A neighbour missed or counted twice
    is off by a whole term: percents of ρ and of a. Not DFSPH after a frame: its solves stop at a
    tolerance, and a round-off difference in one residual flips an iteration (measured: velocities
    2.6e-6 m/s apart after 1 step, 4e-3 after 5)."""
    half, whole = (_from_developed(device, case, cell_ratio=r) for r in (0.5, 1.0))
    assert half.neighbours.cell_size == pytest.approx(0.5 * whole.neighbours.cell_size)
    half.step()
    whole.step()
    rho_half, rho_whole = _by_id(half, "density"), _by_id(whole, "density")
    np.testing.assert_allclose(rho_half, rho_whole, rtol=1e-5)
    a_half, a_whole = _by_id(half, "accelerations"), _by_id(whole, "accelerations")
    np.testing.assert_allclose(a_half, a_whole, rtol=0.0, atol=1e-3 * np.abs(a_whole).max())
    v_half, v_whole = _by_id(half, "velocities"), _by_id(whole, "velocities")
    np.testing.assert_allclose(v_half, v_whole, rtol=0.0, atol=1e-4)
    assert np.abs(v_whole).max() > 0.5  # the column is collapsing
    if _is_dfsph(case):
        return
    half.advance_frame()
    whole.advance_frame()
    assert half.step_count == whole.step_count
    x_half, x_whole = _by_id(half, "positions"), _by_id(whole, "positions")
    np.testing.assert_allclose(x_half, x_whole, rtol=0.0, atol=1e-6)


class _EmulatedGraphs:
    """CUDA graphs emulated in Python, so that the graph path's time loop runs on any device.

    Inside ``wp.ScopedCapture`` the device work the passes issue is recorded, not run: a launch
    (plain or tiled) with its arguments packed at capture (``record_cmd``), as a graph's kernel
    node freezes them (scalars and structs by value, arrays by address); copies, zeroing,
    fills and scans as calls; ``wp.capture_while(condition, body)`` as a conditional node, its
    body recorded once and replayed while ``condition[0]`` reads non-zero. ``wp.capture_launch``
    replays a record. A read-back to the host inside a capture, which a graph cannot hold,
    raises. ``captures`` and ``replays`` count both."""

    def __init__(self, monkeypatch):
        self.recording: list | None = None
        self.captures = 0
        self.replays = 0
        self.real_numpy = wp.array.numpy
        mp = monkeypatch
        mp.setattr(wp, "ScopedCapture", self._scoped_capture)
        mp.setattr(wp, "capture_launch", self._replay)
        mp.setattr(wp, "capture_while", self._deferred(wp.capture_while, conditional=True))
        for name in ("launch", "launch_tiled"):
            mp.setattr(wp, name, self._deferred(getattr(wp, name), packed=True))
        mp.setattr(wp, "copy", self._deferred(wp.copy))
        mp.setattr(wp.utils, "array_scan", self._deferred(wp.utils.array_scan))
        for name in ("zero_", "fill_"):
            mp.setattr(wp.array, name, self._deferred(getattr(wp.array, name)))
        mp.setattr(wp.array, "numpy", self._host_read())

    def _deferred(self, real, *, packed: bool = False, conditional: bool = False):
        def call(*args, **kwargs):
            if self.recording is None:
                return real(*args, **kwargs)
            if packed:
                self.recording.append(real(*args, **kwargs, record_cmd=True).launch)
            elif conditional:
                condition, body = args
                outer, self.recording = self.recording, []
                body()
                inner, self.recording = self.recording, outer
                self.recording.append(lambda: self._loop(condition, inner))
            else:
                self.recording.append(lambda: real(*args, **kwargs))
            return None

        return call

    def _loop(self, condition, body: list) -> None:
        while self.real_numpy(condition)[0] != 0:
            self._run(body)

    @staticmethod
    def _run(commands: list) -> None:
        for command in commands:
            command()

    def _host_read(self):
        def numpy(array):
            assert self.recording is None, "a read-back to the host inside a captured graph"
            return self.real_numpy(array)

        return numpy

    def _scoped_capture(self, device=None, **kwargs):
        emulator = self

        class Capture:
            def __enter__(self):
                assert emulator.recording is None, "nested capture"
                emulator.recording = []
                return self

            def __exit__(self, *exc):
                self.graph, emulator.recording = emulator.recording, None
                emulator.captures += 1
                return False

        return Capture()

    def _replay(self, graph, stream=None) -> None:
        self.replays += 1
        self._run(graph)


@pytest.mark.parametrize("case", CASES)
def test_graph_path_steps_like_the_plain_path(device, case, monkeypatch):
    """The time loop's CUDA-graph path (each frame's reordering and its steps captured once per
    dt and replayed; DFSPH's solves as conditional nodes) ends bit for bit where the plain path
    ends: the same launches, in the same order, from the same arguments. With the graphs
    emulated (:class:`_EmulatedGraphs`), so that it runs on the CPU: its time loop and the
    passes' capture-safety (no read-back, no host value that changes between replays), not
    CUDA's graph machinery."""
    plain = _from_developed(device, case)
    for _ in range(FRAMES):
        plain.advance_frame()
    graphs = _EmulatedGraphs(monkeypatch)
    replayed = _from_developed(device, case)
    replayed.use_graph = True
    dts, steps = [], []
    for _ in range(FRAMES):
        before = replayed.step_count
        replayed.advance_frame()
        dts.append(replayed.dt)
        steps.append(replayed.step_count - before)
    # A graph holds one step, or with erosion one erosion interval (the rest of a frame plain).
    block = replayed.erosion_interval if replayed.features.erosion else 1
    assert graphs.captures == 1 + len(set(dts))  # the frame start, and the steps at each dt
    assert graphs.replays == sum(1 + n // block for n in steps)
    checks = plain.launch_counts - replayed.launch_counts  # stability checks: with graphs once a frame
    assert set(checks) == {"stability_check"} and replayed.launch_counts["stability_check"] == FRAMES
    assert replayed.launch_counts - plain.launch_counts == {}
    _assert_same_end(_end(plain), _end(replayed))
    assert plain.time == replayed.time
    if _is_dfsph(case):
        assert plain.solver_stats == replayed.solver_stats
