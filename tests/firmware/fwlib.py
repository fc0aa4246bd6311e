"""The firmware's core and simulated plate through ctypes (firmware/host/testlib.c)."""

from __future__ import annotations

import ctypes as C

import numpy as np

from psychoclick.physics.plate import PlateParameters

F64 = np.ctypeslib.ndpointer(np.float64, flags="C_CONTIGUOUS")
F32 = np.ctypeslib.ndpointer(np.float32, flags="C_CONTIGUOUS")
U8 = np.ctypeslib.ndpointer(np.uint8, flags="C_CONTIGUOUS")
U32 = np.ctypeslib.ndpointer(np.uint32, flags="C_CONTIGUOUS")
U64 = np.ctypeslib.ndpointer(np.uint64, flags="C_CONTIGUOUS")
I32 = np.ctypeslib.ndpointer(np.int32, flags="C_CONTIGUOUS")
SIZE = np.ctypeslib.ndpointer(np.uintp, flags="C_CONTIGUOUS")
INT = np.ctypeslib.ndpointer(np.intc, flags="C_CONTIGUOUS")

_SIGNATURES = {
    "fw_crc32": (C.c_uint32, [C.c_char_p, C.c_size_t]),
    "fw_slip_encode": (C.c_size_t, [U8, C.c_char_p, C.c_size_t]),
    "fw_slip_frames": (C.c_size_t, [C.c_char_p, C.c_size_t, U8, SIZE, INT, C.c_size_t]),
    "fw_threshold_above": (C.c_float, [C.c_double]),
    "fw_threshold_below": (C.c_float, [C.c_double]),
    "fw_click": (None, [F32, C.c_uint32, C.c_double, C.c_double, C.c_double, C.c_uint, I32]),
    "fw_mulhi64": (C.c_uint64, [C.c_uint64, C.c_uint64]),
    "fw_draws": (None, [C.c_uint64, U64, C.c_size_t, C.c_uint32, U64, F64, F64]),
    "fw_force": (None, [F64, C.c_uint32, F64]),
    "fw_press_samples": (C.c_uint32, [F64]),
    "fw_segments": (None, [F64, C.c_double, C.c_double, U32]),
    "fw_default_press": (None, [C.c_uint64, F64, C.POINTER(C.c_uint64)]),
    "fw_sensor": (None, [F64, C.c_uint64, C.c_double, C.c_uint32, F32, F32]),
    "fw_tune": (None, [F64, C.c_double, C.c_double, C.c_double, C.c_uint, F32]),
    "fw_open_loop_voltage": (None, [F64, C.c_double, F64, F64]),
    "fw_loop": (None, [F64, F64, F64, F64, C.c_double, C.c_double, C.c_double, C.c_uint,
                       C.c_uint32, F64, U8, F64, F32, F32, F32]),
    "fw_dev_init": (None, [C.c_uint]),
    "fw_dev_set_ms": (None, [C.c_uint32]),
    "fw_dev_rx": (C.c_size_t, [C.c_char_p, C.c_size_t]),
    "fw_dev_tx": (C.c_uint32, [U8, C.c_uint32]),
    "fw_dev_poll": (None, []),
    "fw_dev_tick": (None, []),
    "fw_dev_tick_ready": (C.c_int, []),
    "fw_dev_streaming": (C.c_int, []),
    "fw_dev_sensor_fault_at": (None, [C.c_uint32]),
    "fw_dev_velocity_fault_at": (None, [C.c_uint32]),
    "fw_dev_tick_lost": (None, []),
    "fw_dev_link_reset": (None, []),
}


def plate_array(plate: PlateParameters) -> np.ndarray:
    return np.array([getattr(m, k) for m in plate.modes for k in
                     ("resonance_hz", "bandwidth_rad_s", "gain_m_s_per_v", "modal_mass_kg")],
                    dtype=np.float64)


class FirmwareLib:
    """Thin typed wrappers; arrays in and out are numpy arrays."""

    def __init__(self, path):
        self.so = C.CDLL(str(path))
        for name, (res, args) in _SIGNATURES.items():
            f = getattr(self.so, name)
            f.restype, f.argtypes = res, args

    def __getattr__(self, name):
        return getattr(self.so, name)

    def crc32(self, data: bytes) -> int:
        return self.so.fw_crc32(data, len(data))

    def slip_encode(self, body: bytes) -> bytes:
        out = np.empty(2 * len(body) + 2, np.uint8)
        n = self.so.fw_slip_encode(out, body, len(body))
        return out[:n].tobytes()

    def slip_frames(self, stream: bytes) -> list[tuple[int, bytes]]:
        out = np.empty(max(len(stream), 1), np.uint8)
        lens = np.empty(len(stream) + 1, np.uintp)
        kinds = np.empty(len(stream) + 1, np.intc)
        n = self.so.fw_slip_frames(stream, len(stream), out, lens, kinds, len(stream) + 1)
        frames, pos = [], 0
        for i in range(n):
            frames.append((int(kinds[i]), out[pos:pos + lens[i]].tobytes()))
            pos += int(lens[i])
        return frames

    def click(self, force: np.ndarray, f1: float, f2: float, release: float,
              debounce: int = 2) -> tuple[int, int, int, int]:
        out = np.empty(4, np.int32)
        f = np.ascontiguousarray(force, np.float32)
        self.so.fw_click(f, f.size, f1, f2, release, debounce, out)
        return tuple(int(x) for x in out)

    def draws(self, seed: int, key: tuple[int, ...], count: int):
        raw = np.empty(count, np.uint64)
        dbl = np.empty(count)
        nor = np.empty(count)
        k = np.array(key or [0], np.uint64)
        self.so.fw_draws(seed, k, len(key), count, raw, dbl, nor)
        return raw, dbl, nor

    def force(self, press: np.ndarray, n: int) -> np.ndarray:
        out = np.empty(n)
        self.so.fw_force(np.asarray(press, np.float64), n, out)
        return out

    def segments(self, press, release_n: float, noise_n: float) -> tuple[int, int, int]:
        out = np.empty(3, np.uint32)
        self.so.fw_segments(np.asarray(press, np.float64), release_n, noise_n, out)
        return tuple(int(x) for x in out)

    def press_samples(self, press) -> int:
        return self.so.fw_press_samples(np.asarray(press, np.float64))

    def default_press(self, counter: int) -> tuple[np.ndarray, int]:
        p = np.empty(4)
        seed = C.c_uint64()
        self.so.fw_default_press(counter, p, C.byref(seed))
        return p, seed.value

    def sensor(self, press, seed: int, release_n: float, n: int):
        reading = np.empty(n, np.float32)
        true = np.empty(n, np.float32)
        self.so.fw_sensor(np.asarray(press, np.float64), seed, release_n, n, reading, true)
        return reading, true

    def tune(self, plate: PlateParameters, drive_hz: float, response_time_s: float,
             vmax_v: float, flags: int = 0) -> np.ndarray:
        out = np.empty(8, np.float32)
        self.so.fw_tune(plate_array(plate), drive_hz, response_time_s, vmax_v, flags, out)
        return out.reshape(2, 4)

    def open_loop_voltage(self, mode, drive_hz: float, u) -> np.ndarray:
        v = np.empty(2)
        m = np.array([mode.resonance_hz, mode.bandwidth_rad_s, mode.gain_m_s_per_v,
                      mode.modal_mass_kg])
        self.so.fw_open_loop_voltage(m, drive_hz, np.asarray(u, np.float64), v)
        return v

    def loop(self, plate_true, plate_nominal, finger, finger_ctrl, drive_hz, response_time_s,
             vmax_v, flags, cmd, enable, force_true, force_ctrl):
        n = cmd.shape[0]
        u = np.empty((n, 4), np.float32)
        v = np.empty((n, 4), np.float32)
        self.so.fw_loop(plate_array(plate_true), plate_array(plate_nominal),
                        np.asarray(finger, np.float64), np.asarray(finger_ctrl, np.float64),
                        drive_hz, response_time_s, vmax_v, flags, n,
                        np.ascontiguousarray(cmd, np.float64),
                        np.ascontiguousarray(enable, np.uint8),
                        np.ascontiguousarray(force_true, np.float64),
                        np.ascontiguousarray(force_ctrl, np.float32), u, v)
        return u, v


def flags_of(settings, closed_loop: bool = True) -> int:
    """CONFIGURE's controller_flags for a ControllerSettings (wire.FLAG_*)."""
    from psychoclick.device import wire

    return ((wire.FLAG_DECOUPLING if settings.decoupling else 0)
            | (wire.FLAG_LOAD_COMPENSATION if settings.load_compensation else 0)
            | (wire.FLAG_COMPUTATION_DELAY if settings.computation_delay else 0)
            | (wire.FLAG_ANTI_WINDUP if settings.anti_windup else 0)
            | (0 if closed_loop else wire.FLAG_OPEN_LOOP))


def c_simulate(lib: FirmwareLib):
    """psychoclick.physics.loop.simulate with the firmware's PI loops (float32) on its
    simulated plate, trial by trial: a drop-in for the control experiments (averaged only)."""
    from psychoclick.physics import loop
    from psychoclick.physics.controller import ControllerSettings
    from psychoclick.physics.finger import NO_FINGER

    def simulate(plate, command, *, enable=None, force_n=None, drive_frequency_hz=34_200.0,
                 settings=ControllerSettings(), controller_plate=None, finger=NO_FINGER,
                 controller_finger=None, fidelity="averaged", closed_loop=True, parallel=True,
                 trace_dtype=np.float64, voltages=True):
        assert fidelity == "averaged", "the firmware's plant is the averaged model"
        args, _ = loop.kernel_arguments(
            plate, command, enable=enable, force_n=force_n,
            drive_frequency_hz=drive_frequency_hz, settings=settings,
            controller_plate=controller_plate, finger=finger,
            controller_finger=controller_finger, fidelity=fidelity, closed_loop=closed_loop)
        cmd, en, force, w_drive, _, finger_arr, _, finger_ctrl = args
        hz = np.broadcast_to(np.asarray(drive_frequency_hz, float), (cmd.shape[0],))
        u = np.empty(cmd.shape)
        v = np.empty(cmd.shape)
        for i in range(cmd.shape[0]):
            u[i], v[i] = lib.loop(plate, controller_plate or plate, finger_arr, finger_ctrl,
                                  float(hz[i]), settings.response_time_s,
                                  settings.voltage_limit_v, flags_of(settings, closed_loop),
                                  cmd[i], en[i], force[i], force[i].astype(np.float32))
        return loop.LoopResult(sample_period_s=settings.sample_period_s, command=cmd,
                               enable=en, force_n=force, u_m_s=u.astype(trace_dtype),
                               v_v=v.astype(trace_dtype) if voltages else None,
                               closed_loop=closed_loop)

    return simulate
