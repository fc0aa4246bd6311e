"""psychoclick as a library: what ``import psychoclick`` offers (loaded lazily, so that the
command line's ``--help`` stays instant).

::

    import psychoclick as pc

    protocol = pc.load_protocol("paper")             # a shipped protocol, or a path
    rows = pc.simulate_study(protocol, seed=1)       # every trial's row, no files written
    summary = pc.run_session(protocol, out="sessions", rerun=False)
    session = pc.read_session(summary.path)          # typed trials, traces, protocol
    trace = session.traces("P01", 3)
    one = pc.press(condition="C1", seed=4)           # one simulated press
    one.to_pandas(); one.plot()
    pc.report([summary.path])

Each function is the command line's, as a call: the same checks, the same one-line errors
(:class:`~psychoclick.errors.PsychoclickError` and its subclasses), the same files.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from importlib import resources
from pathlib import Path
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import pandas as pd
    from matplotlib.figure import Figure

    from analysis.report import ReportResult
    from psychoclick.device.backend import TrialResult
    from psychoclick.device.tactile import TactileModel
    from psychoclick.experiment.protocol import ResolvedProtocol
    from psychoclick.session.runner import Responder, SessionSummary
    from psychoclick.session.verify import Verification

__all__ = ["PressResult", "Session", "load_protocol", "press", "protocol_names", "read_session",
           "report", "run_session", "simulate_study"]


def protocol_names() -> list[str]:
    """The names of the protocols psychoclick ships (``protocols/``, installed with the
    package): what :func:`load_protocol` takes besides a path.

    Returns
    -------
    list of str
        e.g. ``["paper", "paper_psychoclick_controller", "ub_staircase", "ub_threshold"]``.
    """
    return sorted(p.name.removesuffix(".yaml") for p in _shipped().iterdir()
                  if p.name.endswith(".yaml"))


def _shipped():
    return resources.files("psychoclick") / "protocols"


def load_protocol(protocol: str | Path, *, overrides: dict[str, object] | None = None
                  ) -> ResolvedProtocol:
    """A protocol, validated and resolved (every default applied).

    Parameters
    ----------
    protocol : str or Path
        A shipped protocol's name (:func:`protocol_names`: ``"paper"``, ...) or the path of
        a protocol YAML file.
    overrides : dict, optional
        Fields to set before validation, by dotted path (``{"stimulus.f2_n": 0.5}``), as
        ``psychoclick replicate --set`` does.

    Returns
    -------
    ResolvedProtocol
        ``.name``, ``.conditions`` (name -> TrialSpec), ``.design``, ``.population``,
        ``.study(seed=...)``, ``.to_yaml(seed=...)``.

    Raises
    ------
    ProtocolError
        The file is invalid: every problem, one ``FILE:LINE: field: rule (got VALUE)`` line
        each (``.issues`` lists them).
    """
    from psychoclick.experiment.protocol import load_protocol as load

    return load(_protocol_path(protocol), overrides=overrides)


def _protocol_path(protocol: str | Path) -> Path:
    from psychoclick.errors import ProtocolError

    path = Path(protocol)
    if path.suffix in (".yaml", ".yml") or path.exists() or "/" in str(protocol):
        return path
    shipped = _shipped() / f"{protocol}.yaml"
    if not shipped.is_file():
        raise ProtocolError(f"{protocol!r}: neither a protocol file nor a shipped protocol "
                            f"(shipped: {', '.join(protocol_names())})")
    return Path(str(shipped))


def _resolved(protocol) -> ResolvedProtocol:
    from psychoclick.experiment.protocol import ResolvedProtocol

    return protocol if isinstance(protocol, ResolvedProtocol) else load_protocol(protocol)


def run_session(protocol: str | Path | ResolvedProtocol | None = None, *,
                out: str | Path = "sessions", seed: int | None = None,
                participants: Sequence[str] | None = None, responder: Responder | None = None,
                resume: str | Path | None = None, rerun: bool = True,
                progress: bool | None = None, device: str | None = None,
                on_trial: Callable[[int, int], None] | None = None) -> SessionSummary:
    """Run a session of a protocol (or resume one) into a new session directory, as
    ``psychoclick run`` does.

    Parameters
    ----------
    protocol : str, Path or ResolvedProtocol, optional
        A shipped protocol's name, a protocol file, or a protocol already loaded
        (:func:`load_protocol`); omitted with ``resume``.
    out : str or Path
        The directory the session directory is created in.
    seed : int, optional
        The session's seed, in [0, 2**63) (default: the protocol's).
    participants : sequence of str, optional
        The participant ids to run (default: all the protocol's).
    responder : callable, optional
        Answers each press for a person: ``responder(participant, draw, result, i, n)``
        returns a :class:`~psychoclick.session.responders.Response`, True/False, or
        ``"undo"``, and raises KeyboardInterrupt to stop. None (default): the participant
        model answers, from the simulated stimulus.
    resume : str or Path, optional
        A session directory to finish (its record says the protocol, seed, participants
        and who answers, and is checked before anything runs).
    rerun : bool
        Write the rerun recording (``recording.rrd``).
    progress : bool, optional
        Show a progress bar (default: on a terminal).
    device : str, optional
        A device URL (``socket://127.0.0.1:PORT``, ``serial:///dev/ttyACM0``, a lab
        backend's ``NAME://...``) instead of the protocol's.
    on_trial : callable, optional
        Called as ``on_trial(i, n)`` after each recorded trial.

    Returns
    -------
    SessionSummary
        ``.path`` (the session directory), ``.status`` (``complete`` or ``aborted``),
        ``.n_trials``, ``.n_practice``, ``.table`` (success per condition).

    Raises
    ------
    ProtocolError
        The protocol is invalid.
    SessionError
        The session cannot be created, resumed or written (one line: a changed record, a
        full disk, ...); a session that was started is then aborted with every recorded
        trial kept.
    DeviceError
        The device failed or broke its contract (the session is aborted, resumable).
    """
    from psychoclick.session.runner import run_session as run
    from psychoclick.viewer.recording import RerunRecording

    source = None if protocol is None else (
        protocol if not isinstance(protocol, str | Path) else
        _protocol_path(protocol) if resume is not None else load_protocol(protocol))
    return run(source, out=out, seed=seed,
               participant_ids=list(participants) if participants else None,
               responder=responder, resume=resume,
               recording=RerunRecording() if rerun else None, progress=progress,
               on_trial=on_trial, device_url=device)


def simulate_study(protocol: str | Path | ResolvedProtocol, *, seed: int | None = None,
                   participants: Sequence[str] | None = None) -> pd.DataFrame:
    """Every trial of a study, simulated and answered by the participant model, without
    writing a file or keeping a trace: the rows a session with the same seed writes (but
    for its wall clock, name and hash chain), for every design (fixed, constant stimuli,
    adaptive procedures, which choose each level from the answers before it).

    Parameters
    ----------
    protocol : str, Path or ResolvedProtocol
        A shipped protocol's name, a protocol file, or a loaded protocol.
    seed : int, optional
        The seed, in [0, 2**63) (default: the protocol's).
    participants : sequence of str, optional
        The participant ids to simulate (default: all).

    Returns
    -------
    pandas.DataFrame
        One row per trial with the columns of trials.csv (docs/data-format.md), typed; its
        ``session`` and ``row_sha256`` columns are empty.

    Raises
    ------
    ProtocolError
        The protocol is invalid.
    SessionError
        A participant id is not the protocol's, or the seed is out of range.
    """
    from psychoclick.simulate.study_table import study_rows

    resolved = _resolved(protocol)
    return study_rows(resolved, seed=seed, participant_ids=participants)


@dataclass(frozen=True, eq=False)
class Session:
    """A session directory, read (:func:`read_session`).

    Attributes
    ----------
    path : Path
        The session directory.
    meta : dict
        session.json.
    format_version : int
        The data format the session was written in (docs/data-format.md).
    trials : pandas.DataFrame
        trials.csv, every column with its type from the data format (bool, Int64, float64,
        str); a session of an older format has the current columns (those it lacked empty).
    """

    path: Path
    meta: dict[str, Any]
    format_version: int
    trials: pd.DataFrame = field(repr=False)
    _record: Any = field(repr=False)

    def traces(self, participant: str, trial_index: int) -> pd.DataFrame:
        """One trial's 10 kHz traces (docs/data-format.md's columns), in time order.

        Parameters
        ----------
        participant : str
            The participant id.
        trial_index : int
            The trial's ``trial_index``.

        Returns
        -------
        pandas.DataFrame
            ``t_s``, ``state``, ``force_n``, set-points, velocities, voltages, friction,
            lateral force (float32, as stored).

        Raises
        ------
        SessionError
            No such trial, or traces.parquet is missing or damaged.
        """
        return self._record.traces(participant, trial_index)

    @cached_property
    def protocol(self) -> ResolvedProtocol:
        """The resolved protocol the session ran (its protocol.yaml)."""
        from psychoclick.record.format import PROTOCOL_FILE

        return load_protocol(self.path / PROTOCOL_FILE)

    def verify(self) -> Verification:
        """What ``psychoclick verify`` finds (``.ok``, ``.problems``, ``.advice``)."""
        from psychoclick.session.verify import verify

        return verify(self.path)

    def close(self) -> None:
        self._record.close()

    def __enter__(self) -> Session:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def read_session(path: str | Path) -> Session:
    """A session directory as data, in any format version.

    Parameters
    ----------
    path : str or Path
        A session directory.

    Returns
    -------
    Session
        ``.trials`` (typed), ``.traces(participant, trial_index)``, ``.protocol``,
        ``.meta``, ``.format_version``, ``.verify()``.

    Raises
    ------
    SessionError
        A file is missing, a link, a special file, too large, or not the data format (one
        line). Reading does not verify the session: :meth:`Session.verify` does.
    """
    from psychoclick.record.session import read_record

    record = read_record(path)
    return Session(path=record.path, meta=record.meta, format_version=record.format_version,
                   trials=record.trials, _record=record)


@dataclass(frozen=True, eq=False)
class PressResult:
    """One simulated press (:func:`press`): ``result`` holds the traces, events and tactile
    features (a :class:`~psychoclick.device.backend.TrialResult`)."""

    result: TrialResult
    tactile: TactileModel

    @property
    def events(self):
        """Event times from the press's start, s (None when not reached), and flags."""
        return self.result.events

    @property
    def features(self):
        """The tactile features the participant model answers from."""
        return self.result.features

    def to_pandas(self) -> pd.DataFrame:
        """The traces at 10 kHz, with the columns of docs/data-format.md.

        Returns
        -------
        pandas.DataFrame
        """
        return self.result.to_pandas()

    def plot(self) -> Figure:
        """The press (force, velocities, lateral force) with zooms on f1 and f2.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from psychoclick.device.figures import press_figure

        return press_figure(self.result, self.tactile)


def press(*, condition: str = "C1", f1_n: float = 0.4, f2_n: float | None = None,
          u_m_s: float = 0.3, controller: str = "paper", peak_force_n: float | None = None,
          seed: int = 0) -> PressResult:
    """One simulated press of a typical participant on the paper's plate, as
    ``psychoclick press`` does.

    Parameters
    ----------
    condition : {"C0", "C1", "C2"}
        The paper's condition.
    f1_n : float
        Switch-on threshold f1, N.
    f2_n : float, optional
        Inversion threshold f2, N (default: f1 + 0.3 N).
    u_m_s : float
        U_B = U_L set-point amplitude, m/s.
    controller : {"paper", "psychoclick"}
        The paper's PI as published, or with psychoclick's decoupling and load compensation.
    peak_force_n : float, optional
        The press's peak normal force, N (default: drawn for a typical participant).
    seed : int
        Seed of the press and the sensor noise, in [0, 2**63).

    Returns
    -------
    PressResult
        ``.to_pandas()``, ``.plot()``, ``.events``, ``.features``, ``.result``.

    Raises
    ------
    ParameterError
        A value breaks its rule (f2 <= f1, an unknown condition or controller, ...).
    """
    from dataclasses import replace

    import numpy as np

    from psychoclick.device.press_model import PressModel
    from psychoclick.device.simulated import SimulatedDevice
    from psychoclick.device.trial_spec import CONTROLLERS, PAPER_CONDITIONS, TrialSpec
    from psychoclick.errors import ParameterError
    from psychoclick.seeds import SEED_LIMIT, SEED_RULE

    if condition not in PAPER_CONDITIONS:
        raise ParameterError(f"'condition' must be one of {tuple(PAPER_CONDITIONS)} "
                             f"(got {condition!r})")
    if controller not in CONTROLLERS:
        raise ParameterError(f"'controller' must be one of {tuple(CONTROLLERS)} "
                             f"(got {controller!r})")
    if isinstance(seed, bool) or not isinstance(seed, int) or not 0 <= seed < SEED_LIMIT:
        raise ParameterError(f"'seed' must be {SEED_RULE} (got {seed!r})")
    spec = TrialSpec(condition=PAPER_CONDITIONS[condition], f1_n=f1_n, f2_n=f2_n,
                     u_b_m_s=u_m_s, u_l_m_s=u_m_s, controller=CONTROLLERS[controller])
    rng = np.random.default_rng(np.random.SeedSequence(seed))
    model = PressModel()
    one = model.press(model.participant_typical(rng), rng)
    if peak_force_n is not None:
        one = replace(one, peak_force_n=peak_force_n)
    with SimulatedDevice() as device:
        device.reset(seed=seed)
        result = device.run_trial(spec, one, seed=seed)
    return PressResult(result=result, tactile=device.tactile)


def report(sessions: Sequence[str | Path], *, out: str | Path | None = None,
           formats: Sequence[str] = ("html", "md"), bootstrap: int | None = None,
           seed: int = 0, sigmoid: str = "normal") -> ReportResult:
    """The statistics report of one or more sessions, pooled, as ``psychoclick report``
    writes it.

    Parameters
    ----------
    sessions : sequence of str or Path
        Session directories (or trials.csv files).
    out : str or Path, optional
        The report's directory (default: the first session's ``report/``).
    formats : sequence of {"html", "md"}
        The documents to write (the CSV tables, stats.json and figures always are).
    bootstrap : int, optional
        Bootstrap resamples for the intervals (default: the command's).
    seed : int
        Seed of the resamples and the figures' jitter.
    sigmoid : {"normal", "logistic", "weibull"}
        The psychometric function of constant-stimuli designs.

    Returns
    -------
    ReportResult
        ``.out_dir``, ``.files``, ``.stats`` (what stats.json holds), ``.table1``.

    Raises
    ------
    ReportError
        An input is missing, malformed or counted twice, or ``out`` cannot be written.
    """
    from analysis.report import DEFAULT_BOOTSTRAP
    from analysis.report import report as write

    return write(list(sessions), out=out, formats=formats,
                 bootstrap=DEFAULT_BOOTSTRAP if bootstrap is None else bootstrap, seed=seed,
                 sigmoid=sigmoid)
