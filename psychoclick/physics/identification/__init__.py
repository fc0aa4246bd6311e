"""System identification of the plate from frequency sweeps (paper section 2.3, Fig. 5).

Drive one mode alone, open loop, step the frequency through its resonance, and fit the
circle the steady (U_d, U_q) points lie on (eq. 11) to estimate the plate-file parameters
resonance_hz, bandwidth_rad_s and gain_m_s_per_v, each with a standard deviation and a
verdict. One module per step:

* :mod:`.sweeps`: the stepped-sine sweep, its design, and the :class:`Instrument` protocol;
* :mod:`.circle_fit`: the eq. 11 and free circle fits (gain);
* :mod:`.phase_fit`: the phase about the circle's centre (resonance, bandwidth);
* :mod:`.procedure`: both modes, the widening of the sweep, the bootstrap and the judgement;
* :mod:`.outputs`: identified.yaml (or identified.UNRELIABLE.yaml), identification.json;
* :mod:`.figures`: the Fig. 5 PNGs (matplotlib: imported by :func:`write_outputs` only).

The command line is :mod:`psychoclick.cli.identify`.
"""

from psychoclick.physics.identification.circle_fit import CircleFit, fit_circle
from psychoclick.physics.identification.outputs import (
    JSON_FILE,
    PLATE_FILE,
    UNRELIABLE_PLATE_FILE,
    figure_file,
    write_outputs,
)
from psychoclick.physics.identification.phase_fit import PhaseFit, fit_phase
from psychoclick.physics.identification.procedure import (
    IdentificationSettings,
    ModeIdentification,
    PlateIdentification,
    identify,
    identify_mode,
)
from psychoclick.physics.identification.sweeps import (
    DEFAULT_FROM_HZ,
    DEFAULT_NOISE_M_S,
    DEFAULT_TO_HZ,
    DEFAULT_VOLTAGE_V,
    MODE_NAMES,
    Instrument,
    SimulatedInstrument,
    SweepData,
    SweepSettings,
    sweep,
)

__all__ = [
    "DEFAULT_FROM_HZ",
    "DEFAULT_NOISE_M_S",
    "DEFAULT_TO_HZ",
    "DEFAULT_VOLTAGE_V",
    "JSON_FILE",
    "MODE_NAMES",
    "PLATE_FILE",
    "UNRELIABLE_PLATE_FILE",
    "CircleFit",
    "IdentificationSettings",
    "Instrument",
    "ModeIdentification",
    "PhaseFit",
    "PlateIdentification",
    "SimulatedInstrument",
    "SweepData",
    "SweepSettings",
    "figure_file",
    "fit_circle",
    "fit_phase",
    "identify",
    "identify_mode",
    "sweep",
    "write_outputs",
]
