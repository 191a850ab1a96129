"""``sim``: the rig in simulation, a PVT drive on the stepped plant, and the rig's camera.

:class:`SimRig` is a :class:`~terrain_jump.hardware.interface.HardwarePlugin`
that behaves as a Copley drive in PVT mode driving the hopper of DESIGN.md
section 3: segments (PVT points) go into a buffer of ``buffer_depth`` slots;
after :meth:`SimRig.start_motion` a servo thread takes them out one at a
time, when the drive starts interpolating towards them, and advances a
:class:`~terrain_jump.simulation.plant.Plant` in servo steps of
``1 / servo_rate_hz``. The plant receives the drive's cubic Hermite
segments as they start (:meth:`Plant.append` takes PVT points and joins them
by the same cubic); a segment longer than :data:`WHOLE_SEGMENT_MAX_S` goes in
servo-step pieces, the segment's cubic evaluated at each step's end (a cubic
Hermite piece through exact values and slopes of a cubic is that cubic, so
the curve is the same), so that an abort holds within one servo step.

Pacing: with ``realtime`` the servo thread keeps the plant's clock on the
wall clock (point 0 at the instant of ``start_motion``); when the next point
is not in the buffer by the time the drive needs it, that is a buffer
underrun: counted, latched as a fault, and the drive holds the last point.
Without ``realtime`` the plant advances as fast as it can, whenever the
points it needs are in the buffer, and waits (no underrun) when they are not.
A machine too slow for the servo rate makes the plant's clock lag the wall
clock (the drive then consumes its buffer later than a real one would):
:attr:`SimRig.max_lag_s` says by how much at worst.

After the command ends (the last point executed, an underrun, an emergency
stop, a deactivation), the command holds its position and the plant goes on
(landing, settling) until the robot is at rest, then the servo thread idles.
Every :meth:`SimRig.prepare_motion` starts from rest again: a fresh plant in
static equilibrium on the terrain, as the lab re-levels the grains between
jumps. A disabled sim drive still holds its position (the model has no
unpowered motor).

Camera: the ball on the rod, z_r - z_r(rest), at ``camera_rate_hz`` on the
plant's clock, with Gaussian noise of ``camera_noise_px`` pixels, rounded to
whole pixels of ``metres_per_pixel``, handed out by
:meth:`SimRig.take_camera_samples`. Frames come while the plant runs (from
``start_motion`` until the robot is at rest again), as a camera triggered
with the jump would record; with ``camera_pretrigger_s`` the first ones are
preceded by that much of the ball at rest, timed before point 0 (a high-speed
camera's pre-trigger buffer: the rest height the apex is measured from).

Model mismatch: the ``*_scale`` parameters multiply terrain and drive
parameters of the rig's parameter set (:meth:`ModelParams.scaled`); the plan
was made for the unscaled set.
"""

from __future__ import annotations

import collections
import math
import threading
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from terrain_jump.errors import ParameterError
from terrain_jump.hardware.interface import (
    ActuatorState,
    BufferStatus,
    CallbackReturn,
    CameraSamples,
    HardwareError,
    HardwarePlugin,
    PluginConfig,
    ReadResult,
    Result,
    ReturnType,
    Segment,
    SegmentSchedule,
    SegmentTiming,
    WriteResult,
    declared_parameters,
)
from terrain_jump.parameter_spec import ParameterDefault, ParameterSpec
from terrain_jump.params import ModelParams
from terrain_jump.simulation.plant import Plant, SimulationError

__all__ = ["MISMATCH_FACTORS", "SimRig", "SimRigConfigError"]

# A PVT point and a time closer than this are the same instant (far below a servo step).
_TIME_EPS_S = 1e-9
# Segment durations a Copley drive takes: whole milliseconds, 8 bits (notes/copley-amplifier.md).
_SEGMENT_QUANTUM_S = 1e-3
_SEGMENT_MAX_MS = 255
# After the command ends the plant runs on to rest: every body slower than this for
# REST_WINDOW_S (the simulator's criterion), at most SETTLE_MAX_S after the end.
REST_SPEED_M_PER_S = 1e-3
REST_WINDOW_S = 0.15
SETTLE_MAX_S = 10.0
# Segments up to this long go to the plant whole (an abort holds at most this late).
WHOLE_SEGMENT_MAX_S = 0.005
_IDLE_WAIT_S = 0.05  # the servo thread's wait when there is nothing to do
_BATCH_S = 0.001  # longest run of servo steps between two releases of the lock
_MAX_SLEEP_S = 0.005  # longest sleep in one go while pacing (an abort is seen soon)
_CAMERA_KEEP_S = 60.0  # camera samples kept when nobody takes them

#: Mismatch parameter -> the :meth:`ModelParams.scaled` key it multiplies.
MISMATCH_FACTORS: dict[str, str] = {
    "terrain_drag_scale": "terrain.drag_factor",
    "terrain_stiffness_scale": "terrain.penetration_stiffness_n_per_m",
    "terrain_resistance_scale": "terrain.resistive_stress_n_per_m3",
    "drive_position_gain_scale": "drive.position_gain_per_s",
    "drive_velocity_gain_scale": "drive.velocity_gain_a_s_per_m",
    "drive_integral_gain_scale": "drive.velocity_integral_gain_a_per_m",
    "drive_force_constant_scale": "drive.force_constant_n_per_a",
    "drive_peak_current_scale": "drive.peak_current_a",
}
_SCALE_RANGE = (0.1, 10.0)
_MISMATCH_WORDS = {
    "terrain_drag_scale": "the granular drag factor b (eq 11)",
    "terrain_stiffness_scale": "the granular penetration stiffness k_sh (eq 10)",
    "terrain_resistance_scale": "the granular resistive stress sigma_rft (eq 10)",
    "drive_position_gain_scale": "the drive's position gain P_P (eq 5)",
    "drive_velocity_gain_scale": "the drive's velocity gain V_P (eq 6)",
    "drive_integral_gain_scale": "the drive's velocity integral gain V_I (eq 6)",
    "drive_force_constant_scale": "the motor's force constant K_m (eq 6)",
    "drive_peak_current_scale": "the drive's peak current (the force limit)",
}


class SimRigConfigError(HardwareError):
    """The sim rig's parameters cannot make a rig (a mismatch on a terrain without it)."""


_PARAMETERS: tuple[ParameterSpec, ...] = (
    ParameterSpec("servo_rate_hz", 3000,
                  "[Hz] the drive's position/velocity loop rate: the sim's step is its period",
                  int_range=(100, 20000)),
    ParameterSpec("realtime", True,
                  "pace the servo thread on the wall clock (false: as fast as segments come)"),
    ParameterSpec("buffer_depth", 32, "PVT buffer slots (32 on most Copley drives)",
                  int_range=(2, 1024)),
    ParameterSpec("segment_ms", 2,
                  "[ms] preferred segment duration (the sim takes any whole ms, 1..255)",
                  int_range=(1, _SEGMENT_MAX_MS)),
    *(ParameterSpec(name, 1.0, f"model mismatch: multiplies {_MISMATCH_WORDS[name]} of the "
                    f"rig's parameter set", float_range=_SCALE_RANGE)
      for name in MISMATCH_FACTORS),
    ParameterSpec("position_noise_m", 0.0,
                  "[m] std of Gaussian noise on the measured actuator position",
                  float_range=(0.0, 0.01)),
    ParameterSpec("current_noise_a", 0.0, "[A] std of Gaussian noise on the reported current",
                  float_range=(0.0, 10.0)),
    ParameterSpec("saturate_current", True, "limit the motor current at the drive's peak"),
    ParameterSpec("camera_rate_hz", 1000, "[Hz] the camera's frame rate",
                  int_range=(1, 100000)),
    ParameterSpec("camera_noise_px", 0.0,
                  "[px] std of Gaussian noise of the ball tracker, before rounding to pixels",
                  float_range=(0.0, 100.0)),
    ParameterSpec("metres_per_pixel", 1e-4, "[m] the camera's scale at the ball",
                  float_range=(1e-7, 0.1)),
    ParameterSpec("camera_pretrigger_s", 0.0,
                  "[s] frames of the ball at rest handed out with the first frames of a jump, "
                  "timed before its start (a high-speed camera's pre-trigger buffer), so "
                  "the rest height before motion is seen", float_range=(0.0, 10.0)),
    ParameterSpec("seed", 0, "seed of the noise generators (the same seed, the same noise)",
                  int_range=(0, 2**31 - 1)),
)


@dataclass(frozen=True)
class _Settings:
    servo_rate_hz: int
    realtime: bool
    buffer_depth: int
    segment_ms: int
    position_noise_m: float
    current_noise_a: float
    saturate_current: bool
    camera_rate_hz: int
    camera_noise_px: float
    metres_per_pixel: float
    camera_pretrigger_s: float
    seed: int


def _hermite(a: Segment, b: Segment, t: float) -> tuple[float, float]:
    """z, zdot of the cubic Hermite segment from point a to point b at time t."""
    h = b.time_s - a.time_s
    s = (t - a.time_s) / h
    s2, s3 = s * s, s * s * s
    z = ((2 * s3 - 3 * s2 + 1) * a.position_m + (s3 - 2 * s2 + s) * h * a.velocity_m_per_s
         + (-2 * s3 + 3 * s2) * b.position_m + (s3 - s2) * h * b.velocity_m_per_s)
    zdot = ((6 * s2 - 6 * s) * (a.position_m - b.position_m) / h
            + (3 * s2 - 4 * s + 1) * a.velocity_m_per_s + (3 * s2 - 2 * s) * b.velocity_m_per_s)
    return z, zdot


class SimRig(HardwarePlugin):
    """The simulated rig: a PVT drive on the stepped plant, and the camera (module docstring)."""

    PARAMETERS = _PARAMETERS

    def __init__(self) -> None:
        self._cond = threading.Condition(threading.Lock())
        # Set from any thread without the lock (emergency_stop must not wait for it).
        self._estop = threading.Event()
        self._estop_reason = ""
        self._quit = threading.Event()
        self._thread: threading.Thread | None = None
        self._settings: _Settings | None = None
        self._params: ModelParams | None = None
        self._rng = np.random.default_rng(0)  # sensor noise (read)
        self._camera_rng = np.random.default_rng(1)  # camera noise (servo thread)
        self._camera: collections.deque[tuple[float, float]] = collections.deque()
        self._enabled = False
        self._reset_motion()

    # --- motion bookkeeping (under the lock) ----------------------------------------

    def _reset_motion(self) -> None:
        self._plant: Plant | None = None
        self._queue: collections.deque[Segment] = collections.deque()
        self._prepared = False
        self._started = False
        self._ended = False  # end_motion was called
        self._command_done = False  # the plant's command is finished (holds)
        self._motion_done = False  # the last point was executed after end_motion
        self._fault = ""
        self._next_index = 0  # the index the next written segment must have
        self._last_written: Segment | None = None
        self._prev: Segment | None = None  # the segment being interpolated: prev -> current
        self._current: Segment | None = None
        self._popped = 0
        self._underruns = 0
        self._step = 0  # servo steps made since start_motion
        self._start_wall_s = 0.0
        self._first_sample: tuple[float, float, float] | None = None
        self._received_s = 0.0  # where the plant's command received so far ends
        self._next_camera = 1
        self._quiet_since_s: float | None = None
        self._settled = False
        self._max_lag_s = 0.0

    def _new_plant(self, start_position_m: float = 0.0) -> Plant:
        assert self._params is not None and self._settings is not None
        return Plant(self._params, start_position_m=start_position_m,
                     saturate_current=self._settings.saturate_current)

    # --- lifecycle ---------------------------------------------------------------------

    def on_configure(self, config: PluginConfig) -> CallbackReturn:
        """Read the parameters, build the (mismatched) parameter set, start the servo thread.

        Raises :class:`SimRigConfigError` for a mismatch the terrain cannot take (the
        component reports its text).
        """
        specs = declared_parameters(type(self))
        values: dict[str, ParameterDefault] = {n: s.default for n, s in specs.items()}
        for name, value in config.parameters.items():
            if name not in specs:
                raise SimRigConfigError(f"sim: unknown parameter {name!r}; known: "
                                        f"{sorted(specs)}")
            problem = specs[name].check_value(value)
            if problem:
                raise SimRigConfigError(f"sim: {problem}")
            values[name] = value
        factors = {name: float(values[name]) for name in MISMATCH_FACTORS
                   if float(values[name]) != 1.0}
        if not config.model.terrain.is_granular:
            granular = sorted(n for n in factors if n.startswith("terrain_"))
            if granular:
                raise SimRigConfigError(
                    f"sim: {', '.join(granular)} scale a granular terrain's parameters; the "
                    f"rig's terrain {config.model.terrain.name!r} is rigid and has none")
        try:
            params = config.model.scaled({MISMATCH_FACTORS[n]: f for n, f in factors.items()})
            params.check_ranges("sim mismatch")
        except ParameterError as exc:
            raise SimRigConfigError(f"sim: {exc}") from None
        settings = _Settings(**{name: values[name]  # type: ignore[arg-type]
                                for name in _Settings.__dataclass_fields__})
        with self._cond:
            self._settings, self._params = settings, params
            # Two streams: the camera's depends only on the plant's steps, so one seed
            # gives the same frames however often read() is called.
            sensor_seed, camera_seed = np.random.SeedSequence(settings.seed).spawn(2)
            self._rng = np.random.default_rng(sensor_seed)
            self._camera_rng = np.random.default_rng(camera_seed)
            self._camera = collections.deque(
                maxlen=int(_CAMERA_KEEP_S * settings.camera_rate_hz))
            self._reset_motion()
            self._plant = self._new_plant()
        self._estop.clear()
        self._start_thread()
        return CallbackReturn.SUCCESS

    def on_activate(self) -> CallbackReturn:
        """Enable the drive (it holds its position)."""
        with self._cond:
            self._enabled = True
        return CallbackReturn.SUCCESS

    def on_deactivate(self) -> CallbackReturn:
        """Abort any motion (the command holds), disable, clear a latched stop or fault."""
        with self._cond:
            self._abort_locked()
            self._enabled = False
            self._prepared = False
            self._fault = ""
            self._estop.clear()
            self._estop_reason = ""
            self._cond.notify_all()
        return CallbackReturn.SUCCESS

    def on_cleanup(self) -> CallbackReturn:
        """Stop the servo thread and forget the configuration."""
        self._stop_thread()
        with self._cond:
            self._enabled = False
            self._reset_motion()
            self._settings = self._params = None
        return CallbackReturn.SUCCESS

    def on_shutdown(self) -> CallbackReturn:
        """Stop everything (also from ACTIVE)."""
        with self._cond:
            self._abort_locked()
        return self.on_cleanup()

    def on_error(self) -> CallbackReturn:
        """Hold still and stop the servo thread (safe state), back to UNCONFIGURED."""
        self._estop.set()
        return self.on_cleanup()

    def _start_thread(self) -> None:
        if self._thread is not None and self._thread.is_alive():
            return
        self._quit.clear()
        self._thread = threading.Thread(target=self._run, name="sim-servo", daemon=True)
        self._thread.start()

    def _stop_thread(self) -> None:
        self._quit.set()
        with self._cond:
            self._cond.notify_all()
        if self._thread is not None:
            self._thread.join(timeout=5.0)
        self._thread = None

    # --- state -------------------------------------------------------------------------

    def read(self) -> ReadResult:
        """The actuator now, on the plant's clock (0 at start_motion)."""
        with self._cond:
            plant, settings = self._plant, self._settings
            if plant is None or settings is None or self._params is None:
                return ReadResult(ReturnType.ERROR, "sim: not configured")
            x = plant.state
            t = plant.time_s
            commanded = plant.command_at(t)[0]
            current = plant.forces().motor_n / self._params.drive.force_constant_n_per_a
            position = float(x[0] - x[2])
            if settings.position_noise_m > 0.0:
                position += float(self._rng.normal(0.0, settings.position_noise_m))
            if settings.current_noise_a > 0.0:
                current += float(self._rng.normal(0.0, settings.current_noise_a))
            state = ActuatorState(
                time_s=t, position_m=position, velocity_m_per_s=float(x[1] - x[3]),
                commanded_position_m=float(commanded), current_a=float(current),
                in_motion=self._in_motion_locked(), fault=self._fault_locked())
        return ReadResult(ReturnType.OK, "", state)

    def _in_motion_locked(self) -> bool:
        """Still running through received command (after an abort: until its held end)."""
        if not self._started or self._plant is None:
            return False
        plant = self._plant
        return not self._command_done or plant.time_s < plant.command_end_s - _TIME_EPS_S

    def _fault_locked(self) -> str:
        if self._fault:
            return self._fault
        if self._estop.is_set():
            return f"emergency stop: {self._estop_reason}"
        return ""

    def segment_timing(self) -> SegmentTiming:
        """Whole milliseconds, 1..255 (a Copley drive's PVT segment time), segment_ms preferred."""
        segment_ms = self._settings.segment_ms if self._settings is not None else 2
        return SegmentTiming(default_s=segment_ms * _SEGMENT_QUANTUM_S,
                             min_s=_SEGMENT_QUANTUM_S,
                             max_s=_SEGMENT_MAX_MS * _SEGMENT_QUANTUM_S,
                             quantum_s=_SEGMENT_QUANTUM_S)

    def buffer_status(self) -> BufferStatus:
        """Free slots, executed points (point 0 counts at start), underruns, motion_done."""
        with self._cond:
            depth = self._settings.buffer_depth if self._settings is not None else 0
            return BufferStatus(depth=depth, free_slots=depth - len(self._queue),
                                executed=self._executed_locked(), underruns=self._underruns,
                                motion_done=self._motion_done)

    def _executed_locked(self) -> int:
        if self._plant is None or self._current is None:
            return self._popped
        pending = self._current.time_s > self._plant.time_s + _TIME_EPS_S
        return self._popped - (1 if pending else 0)

    # --- motion ------------------------------------------------------------------------

    def prepare_motion(self, schedule: SegmentSchedule) -> Result:
        """Clear the buffer and start from rest (a fresh plant); nothing moves."""
        with self._cond:
            if not self._enabled:
                return Result.error("sim: the drive is not enabled (activate first)")
            if self._estop.is_set() or self._fault:
                return Result.error(f"sim: {self._fault_locked()} is latched: deactivate first")
            if not self._segment_ok(schedule.segment_duration_s):
                return Result.error(
                    f"sim: segment duration {schedule.segment_duration_s!r} s is not a whole "
                    f"number of ms in 1..{_SEGMENT_MAX_MS}")
            self._reset_motion()
            self._plant = self._new_plant()
            self._prepared = True
            self._cond.notify_all()
        return Result.success()

    def _segment_ok(self, duration_s: float) -> bool:
        return math.isfinite(duration_s) and self.segment_timing().accepts(duration_s)

    def _check_segment(self, seg: Segment, previous: Segment | None) -> str:
        values = (seg.time_s, seg.duration_s, seg.position_m, seg.velocity_m_per_s)
        if not all(math.isfinite(v) for v in values):
            return f"segment {seg.index} has a NaN or infinite value"
        expected = 0 if previous is None else previous.index + 1
        if seg.index != expected:
            return f"segment index {seg.index} where {expected} is next"
        if previous is None:
            if seg.time_s != 0.0 or seg.duration_s != 0.0:
                return (f"point 0 must have time 0 and duration 0, got {seg.time_s!r} s, "
                        f"{seg.duration_s!r} s")
            return ""
        if not self._segment_ok(seg.duration_s):
            return (f"segment {seg.index}: duration {seg.duration_s!r} s is not a whole "
                    f"number of ms in 1..{_SEGMENT_MAX_MS}")
        if abs(previous.time_s + seg.duration_s - seg.time_s) > 1e-9:
            return (f"segment {seg.index}: time {seg.time_s!r} s is not the previous point's "
                    f"{previous.time_s!r} s plus its duration {seg.duration_s!r} s")
        return ""

    def write(self, segments: Sequence[Segment]) -> WriteResult:
        """Queue as many segments as there are free slots (all checked first: a bad one,
        nothing taken)."""
        with self._cond:
            refusal = self._write_refusal_locked()
            if refusal:
                return WriteResult(ReturnType.ERROR, f"sim: {refusal}", 0)
            assert self._settings is not None
            free = self._settings.buffer_depth - len(self._queue)
            taking = list(segments[:free])
            previous = self._last_written
            for seg in taking:
                problem = self._check_segment(seg, previous)
                if problem:
                    return WriteResult(ReturnType.ERROR, f"sim: {problem}", 0)
                previous = seg
            for seg in taking:
                if seg.index == 0 and seg.position_m != 0.0:
                    # Latch the start: the rig rests with the drive settled at point 0.
                    self._plant = self._new_plant(seg.position_m)
                self._queue.append(seg)
            if taking:
                self._last_written = taking[-1]
            self._cond.notify_all()
            return WriteResult(ReturnType.OK, "", len(taking))

    def _write_refusal_locked(self) -> str:
        if not self._enabled:
            return "the drive is not enabled (activate first)"
        if self._estop.is_set() or self._fault:
            return f"{self._fault_locked()} is latched"
        if not self._prepared:
            return "prepare_motion first"
        if self._ended:
            return "end_motion was called: no more segments for this motion"
        return ""

    def start_motion(self) -> Result:
        """Point 0 is now: the servo thread starts consuming the buffer."""
        with self._cond:
            refusal = self._write_refusal_locked()
            if refusal:
                return Result.error(f"sim: {refusal}")
            if self._started:
                return Result.error("sim: the motion has started already")
            if not self._queue or self._queue[0].index != 0:
                return Result.error("sim: write point 0 before start_motion")
            point0 = self._queue.popleft()
            self._prev = self._current = point0
            self._popped = 1
            self._first_sample = (0.0, point0.position_m, point0.velocity_m_per_s)
            self._started = True
            self._start_wall_s = time.perf_counter()
            self._record_pretrigger_locked()
            self._cond.notify_all()
        return Result.success()

    def end_motion(self) -> Result:
        """No more segments: the drive ends on the last point and holds it."""
        with self._cond:
            if not self._prepared:
                return Result.error("sim: no motion prepared")
            if self._last_written is None:
                return Result.error("sim: no segment was written")
            self._ended = True
            self._cond.notify_all()
        return Result.success()

    def emergency_stop(self, reason: str) -> Result:
        """Abort: the servo thread holds the position it has reached (within one servo step).

        Takes no lock: sets an event the servo thread checks at every step.
        """
        self._estop_reason = reason or "no reason given"
        self._estop.set()
        return Result.success()

    def _abort_locked(self) -> None:
        """End the plant's command where it is (it holds from here)."""
        if self._plant is not None and not self._plant.finished:
            self._plant.finish()
        self._command_done = True

    # --- camera ------------------------------------------------------------------------

    def take_camera_samples(self) -> CameraSamples:
        """The ball's tracked heights since the last call (plant clock, metres above rest)."""
        with self._cond:
            samples = list(self._camera)
            self._camera.clear()
        return CameraSamples(time_s=[s[0] for s in samples],
                             rod_height_m=[s[1] for s in samples])

    def _record_pretrigger_locked(self) -> None:
        """The pre-trigger frames: the ball at its rest height (plus the tracker's noise) at
        -k / rate for the last ``camera_pretrigger_s`` before point 0."""
        settings = self._settings
        assert settings is not None
        count = int(round(settings.camera_pretrigger_s * settings.camera_rate_hz))
        for k in range(count, 0, -1):
            self._record_camera_locked(-k / settings.camera_rate_hz, 0.0)

    def _record_camera_locked(self, t_s: float, height_m: float) -> None:
        settings = self._settings
        assert settings is not None
        pixels = height_m / settings.metres_per_pixel
        if settings.camera_noise_px > 0.0:
            pixels += float(self._camera_rng.normal(0.0, settings.camera_noise_px))
        self._camera.append((t_s, round(pixels) * settings.metres_per_pixel))

    # --- the servo thread ----------------------------------------------------------------

    def _run(self) -> None:
        while not self._quit.is_set():
            with self._cond:
                # Steps that are due go in a batch of at most _BATCH_S of work: yielding
                # after every step costs more than the step.
                batch_end = time.perf_counter() + _BATCH_S
                wait_s: float | None = 0.0
                while wait_s == 0.0 and time.perf_counter() < batch_end:
                    try:
                        wait_s = self._servo_locked()
                    except SimulationError as exc:
                        self._fault = f"simulation failed: {exc}"
                        self._abort_locked()
                        self._settled = True
                        wait_s = None
                if wait_s is None:
                    self._cond.wait(_IDLE_WAIT_S)
                    continue
            # Outside the lock: callers get in between batches.
            time.sleep(min(wait_s, _MAX_SLEEP_S))

    def _servo_locked(self) -> float | None:
        """One servo step if one is due: seconds to sleep before the next (None: idle)."""
        plant, settings = self._plant, self._settings
        if plant is None or settings is None or not self._started or self._settled:
            return None
        if plant.halted is not None:
            self._fault = f"simulation stopped: {plant.halted}"
            self._abort_locked()
            self._settled = True
            return None
        dt = 1.0 / settings.servo_rate_hz
        t_a, t_b = self._step * dt, (self._step + 1) * dt
        if settings.realtime:
            late_by = time.perf_counter() - (self._start_wall_s + t_a)
            if late_by < 0.0:
                return -late_by
            if not self._command_done:
                self._max_lag_s = max(self._max_lag_s, late_by)
        samples: list[tuple[float, float, float]] = []
        if not self._command_done:
            if self._estop.is_set():
                self._abort_locked()
                self._queue.clear()  # an abort drops the trajectory's buffer
            else:
                if not settings.realtime and not self._can_step_fast(t_b):
                    return None  # wait for points (fast mode has no clock to be late against)
                samples = self._command_samples(t_a, t_b)
        if samples:
            t, z, v = zip(*samples, strict=True)
            plant.append(t, z, v)
        if self._command_done and not plant.finished:
            plant.finish()
        self._advance_locked(plant, settings, t_b)
        self._step += 1
        if self._command_done:
            self._watch_rest(plant, t_b)
        return 0.0

    def _can_step_fast(self, t_b: float) -> bool:
        current = self._current
        assert current is not None
        return bool(t_b <= current.time_s + _TIME_EPS_S or self._queue or self._ended)

    def _command_samples(self, t_a: float, t_b: float) -> list[tuple[float, float, float]]:
        """The drive's command samples the plant needs to reach t_b, popping points as the
        drive starts interpolating towards them.

        A segment up to WHOLE_SEGMENT_MAX_S long goes to the plant whole when it starts
        (one append per segment, cheap); a longer one in servo-step pieces, so an abort
        holds within one step (the plant cannot take back what it received).
        """
        samples: list[tuple[float, float, float]] = []
        if self._first_sample is not None:
            samples.append(self._first_sample)
            self._first_sample = None
        while t_b > self._received_s + _TIME_EPS_S:
            current, prev = self._current, self._prev
            assert current is not None and prev is not None
            if current.time_s > self._received_s + _TIME_EPS_S:  # not all of it received
                if (current.duration_s <= WHOLE_SEGMENT_MAX_S + _TIME_EPS_S
                        or current.time_s <= t_b + _TIME_EPS_S):
                    samples.append((current.time_s, current.position_m,
                                    current.velocity_m_per_s))
                    self._received_s = current.time_s
                else:
                    samples.append((t_b, *_hermite(prev, current, t_b)))
                    self._received_s = t_b
                continue
            if self._queue:
                self._prev, self._current = current, self._queue.popleft()
                self._popped += 1
                continue
            # No next point: the end of the motion, or an underrun. Either way the drive
            # holds the last point.
            if self._ended:
                self._motion_done = True
            else:
                self._underruns += 1
                self._fault = (f"segment buffer underrun at t = {current.time_s:.4f} s "
                               f"(point {current.index} was the last received)")
            self._command_done = True
            break
        return samples

    def _advance_locked(self, plant: Plant, settings: _Settings, t_b: float) -> None:
        """Advance to t_b; the camera's frames on the way from the rod's motion in the step.

        z_r between the step's ends is the cubic Hermite through its values and
        velocities there (the rod's velocity is continuous, even at a landing): within
        a servo step of ~0.3 ms that is far below a pixel, and saves an integrator
        call per frame.
        """
        t_a, x_a = plant.time_s, plant.state
        plant.advance_to(t_b)
        x_b = plant.state
        rate = settings.camera_rate_hz
        while self._next_camera / rate <= t_b + _TIME_EPS_S:
            t_cam = self._next_camera / rate
            a = Segment(0, t_a, 0.0, float(x_a[2]), float(x_a[3]))
            b = Segment(1, t_b, 0.0, float(x_b[2]), float(x_b[3]))
            z_r = _hermite(a, b, min(max(t_cam, t_a), t_b))[0] if t_b > t_a else b.position_m
            self._record_camera_locked(t_cam, z_r - float(plant.rest_state[2]))
            self._next_camera += 1

    def _watch_rest(self, plant: Plant, t_s: float) -> None:
        """Stop stepping once the robot is at rest (or long after the command ended)."""
        x = plant.state
        quiet = max(abs(x[1]), abs(x[3]), abs(x[5])) < REST_SPEED_M_PER_S
        if not quiet:
            self._quiet_since_s = None
        elif self._quiet_since_s is None:
            self._quiet_since_s = t_s
        end_s = self._current.time_s if self._current is not None else 0.0
        if ((self._quiet_since_s is not None and t_s - self._quiet_since_s >= REST_WINDOW_S)
                or t_s - end_s > SETTLE_MAX_S):
            self._settled = True

    # --- for tests and tools --------------------------------------------------------------

    @property
    def model(self) -> ModelParams | None:
        """The parameter set the rig integrates (with the mismatch applied)."""
        return self._params

    def plant_summary(self) -> Mapping[str, float | None]:
        """The plant's own figures of the last motion (hop height, liftoff and apex times)."""
        with self._cond:
            plant = self._plant
            if plant is None:
                return {"hop_height_m": None, "liftoff_time_s": None, "apex_time_s": None,
                        "time_s": None}
            return {"hop_height_m": plant.hop_height_m, "liftoff_time_s": plant.liftoff_time_s,
                    "apex_time_s": plant.apex_time_s, "time_s": plant.time_s}

    @property
    def max_lag_s(self) -> float:
        """[s] (real time) how far the servo thread fell behind the wall clock at worst
        while the command ran: a machine too slow for the servo rate shows here (the
        plant's clock then lags, and the drive consumes its buffer later than a real one)."""
        with self._cond:
            return self._max_lag_s

    @property
    def settled(self) -> bool:
        """True once the motion has ended and the robot is at rest (the servo thread idles)."""
        with self._cond:
            return self._settled

