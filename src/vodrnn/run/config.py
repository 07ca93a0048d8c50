"""The experiment configuration: typed tables checked when the file is read, before any work.

A configuration is a TOML file (or the name of a shipped one, ``paper`` or ``demo``)::

    name = "mine"
    split = "paper"              # or a split file, relative to this file
    correctors = ["drnn", "affine"]
    [training]                   # options of every network corrector
    epochs = 1500
    seed = 0
    [vo]                         # any VOConfig field
    detector = "klt"
    [demo]                       # only for ``vodrnn demo``
    seed = 1
    nuisance = "default"         # or a nuisance TOML file, relative to this file
    [[demo.stretch]]
    trajectory = "00"
    frames = [3300, 3750]

Unknown keys (with a close-match suggestion), wrong types (``epochs = "many"``,
``correctors = "affine"``) and impossible values (``epochs = -3``, a corrector
that does not exist, a stretch beyond its trajectory) are one
:class:`~vodrnn.errors.InputError` line naming the file.
"""

from __future__ import annotations

import os
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from vodrnn.errors import InputError
from vodrnn.frames import FrameRange
from vodrnn.splits import Split, get_split, split_table
from vodrnn.tables import check_keys, from_table, to_table, unknown_key_message
from vodrnn.vo.config import VOConfig

PathLike = str | os.PathLike[str]
#: Configurations shipped with the package, by name.
CONFIG_DIR = Path(__file__).resolve().parents[1] / "configs"
_TOP_KEYS = ("name", "split", "correctors", "training", "vo", "demo")


#: Most hidden units of a network trained by LM-BR: its normal equations have about
#: (15 hidden)^2 entries for 11 inputs (1000 units: 1.8 GB); the paper uses 30.
MAX_HIDDEN = 1000


@dataclass(frozen=True)
class TrainingOptions:
    """Options of every network corrector (the affine ones have none).

    Attributes
    ----------
    epochs : maximum LM-BR epochs (1500 in the paper), >= 1.
    seed : seed of the weight initialisation, >= 0.
    hidden : hidden units (30 in the paper), 1 to :data:`MAX_HIDDEN`.
    activation : ``"logsig"`` (paper) or ``"tanh"``.
    """

    epochs: int = 1500
    seed: int = 0
    hidden: int = 30
    activation: str = "logsig"

    def __post_init__(self) -> None:
        if self.epochs < 1 or self.hidden < 1 or self.seed < 0:
            raise ValueError(f"epochs ({self.epochs}) and hidden ({self.hidden}) must be >= 1 "
                             f"and seed ({self.seed}) >= 0")
        if self.hidden > MAX_HIDDEN:  # LM's normal equations grow with the square of the weights
            raise ValueError(f"hidden ({self.hidden}) must be at most {MAX_HIDDEN}")
        if self.activation not in ("logsig", "tanh"):
            raise ValueError(f"activation {self.activation!r} is not 'logsig' or 'tanh'")

    def to_dict(self) -> dict[str, Any]:
        """The ``[training]`` table as a JSON/TOML-compatible dict."""
        return to_table(self)


@dataclass(frozen=True)
class Stretch:
    """Frames ``frames`` of the shipped KITTI trajectory ``trajectory``, rendered as that sequence."""

    trajectory: str
    frames: range

    def to_dict(self) -> dict[str, Any]:
        """``{"trajectory": name, "frames": [start, stop]}`` (stop exclusive)."""
        return {"trajectory": self.trajectory, "frames": [self.frames.start, self.frames.stop]}


@dataclass(frozen=True)
class DemoOptions:
    """The ``[demo]`` table: what ``vodrnn demo`` renders.

    Attributes
    ----------
    seed : world and noise seed.
    nuisance : ``"default"``, ``"none"`` or a nuisance TOML file (as written).
    nuisances : the parameters it names, read when the configuration is.
    stretches : the rendered stretches, one sequence each.
    """

    seed: int
    nuisance: str
    nuisances: Any  # vodrnn.datasets.synthetic.Nuisances (imported lazily: numpy only here)
    stretches: tuple[Stretch, ...]

    def to_dict(self) -> dict[str, Any]:
        """The ``[demo]`` table as a JSON/TOML-compatible dict (stretches under ``stretch``)."""
        return {"seed": self.seed, "nuisance": self.nuisance, "nuisances": self.nuisances.to_dict(),
                "stretch": [s.to_dict() for s in self.stretches]}


@dataclass(frozen=True)
class ExperimentConfig:
    """What an experiment runs.

    Attributes
    ----------
    name : a label for the report.
    split : the train/test parts (:mod:`vodrnn.splits`).
    vo : the VO configuration.
    correctors : registry names (:data:`vodrnn.drnn.correctors.CORRECTORS`), reported in this order.
    training : options of every network corrector.
    demo : the ``[demo]`` table, or None.
    """

    name: str
    split: Split
    vo: VOConfig = field(default_factory=VOConfig)
    correctors: tuple[str, ...] = ("drnn",)
    training: TrainingOptions = field(default_factory=TrainingOptions)
    demo: DemoOptions | None = None

    def to_dict(self) -> dict[str, Any]:
        """JSON-compatible description (for results.json)."""
        out = {"name": self.name, "correctors": list(self.correctors), "training": self.training.to_dict(),
               "vo": self.vo.to_dict(),
               "split": split_table(self.split)}
        if self.demo is not None:
            out["demo"] = self.demo.to_dict()
        return out


def _correctors(where: str, value: Any, training: TrainingOptions) -> tuple[str, ...]:
    from vodrnn.drnn.correctors import CORRECTORS, make_corrector

    if not (isinstance(value, list) and value and all(isinstance(v, str) for v in value)):
        raise InputError(f"{where}: correctors must be a non-empty list of names, e.g. [\"drnn\"], "
                         f"got {value!r}")
    for name in value:
        if name not in CORRECTORS:
            raise InputError(f"{where}: correctors: {unknown_key_message(name, CORRECTORS)}"
                             .replace("unknown key", "unknown corrector"))
        try:
            make_corrector(name, **training.to_dict())
        except (TypeError, ValueError) as exc:
            raise InputError(f"{where}: [training] options do not suit corrector {name!r} ({exc})") from None
    if len(set(value)) != len(value):
        raise InputError(f"{where}: correctors lists a name twice: {value!r}")
    return tuple(value)


def _demo(where: str, folder: Path, data: Any) -> DemoOptions:
    from vodrnn.datasets.synthetic.nuisances import load_nuisances
    from vodrnn.datasets.synthetic.trajectories import KITTI_TRAJECTORIES, load_kitti_trajectory

    check_keys(data, ("seed", "nuisance", "stretch"), f"{where}: [demo]")
    seed, nuisance = data.get("seed", 0), data.get("nuisance", "default")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(f"{where}: [demo] seed must be a whole number >= 0, got {seed!r}")
    if not isinstance(nuisance, str):
        raise InputError(f"{where}: [demo] nuisance must be a string, got {nuisance!r}")
    spec = nuisance if nuisance in ("default", "none") else str(folder / nuisance)
    items = data.get("stretch")
    if not isinstance(items, list) or not items:
        raise InputError(f"{where}: [demo] needs at least one [[demo.stretch]] table")
    stretches = []
    for i, item in enumerate(items):
        label = f"{where}: [[demo.stretch]] {i + 1}"
        if not isinstance(item, dict):
            raise InputError(f"{label} must be a table of trajectory and frames, got {item!r}")
        check_keys(item, ("trajectory", "frames"), label)  # a misspelt key gets a did-you-mean
        missing = [k for k in ("trajectory", "frames") if k not in item]
        if missing:
            raise InputError(f"{label} needs {' and '.join(missing)}")
        name = item["trajectory"]
        if name not in KITTI_TRAJECTORIES:
            raise InputError(f"{label}: trajectory {name!r} is not a shipped KITTI trajectory (00-10)")
        frames = FrameRange.from_value(item["frames"], label).resolve(
            len(load_kitti_trajectory(name)), f"{label} (trajectory {name})")
        stretches.append(Stretch(name, frames))
    if len({s.trajectory for s in stretches}) != len(stretches):
        raise InputError(f"{where}: [[demo.stretch]] uses a trajectory twice (each is one sequence)")
    try:
        nuisances = load_nuisances(spec)
    except InputError as exc:  # say which configuration named it (a relative path is relative to it)
        raise InputError(f"{where}: [demo] nuisance = {nuisance!r}: {exc}") from None
    return DemoOptions(seed, nuisance, nuisances, tuple(stretches))


def config_path(spec: PathLike) -> Path:
    """The file a configuration spec names: a path, or a shipped name ("paper", "demo"; the
    shipped split files are not configurations)."""
    path = Path(spec)
    if not path.suffix and "split" not in str(spec) and (CONFIG_DIR / f"{spec}.toml").is_file():
        return CONFIG_DIR / f"{spec}.toml"
    return path


def load_config(spec: PathLike) -> ExperimentConfig:
    """Read and check an experiment configuration (format in the module docstring)."""
    path = config_path(spec)
    where = str(path)
    try:
        data = tomllib.loads(path.read_text(encoding="utf-8"))
    except FileNotFoundError:
        shipped = ", ".join(sorted(p.stem for p in CONFIG_DIR.glob("*.toml") if "split" not in p.stem))
        raise InputError(f"{path}: configuration not found (shipped ones: {shipped})") from None
    except IsADirectoryError:
        raise InputError(f"{path}: is a folder, expected a TOML configuration") from None
    except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError) as exc:
        raise InputError(f"{path}: not a readable TOML configuration ({exc})") from None
    check_keys(data, _TOP_KEYS, f"{where}:")
    name, split_spec = data.get("name", path.stem), data.get("split", "paper")
    for key, value in (("name", name), ("split", split_spec)):
        if not isinstance(value, str):
            raise InputError(f"{where}: {key} must be a string, got {value!r}")
    if not split_spec.strip():
        raise InputError(f"{where}: split must name a split file or 'paper', got {split_spec!r}")
    try:
        split = get_split(split_spec if split_spec == "paper" else str(path.parent / split_spec))
    except InputError as exc:  # say which configuration named it (a relative path is relative to it)
        raise InputError(f"{where}: split = {split_spec!r}: {exc}") from None
    training = from_table(TrainingOptions, data.get("training", {}), where, "training")
    vo = VOConfig.from_dict(data.get("vo", {}), where, "vo")
    correctors = _correctors(where, data.get("correctors", ["drnn"]), training)
    demo = _demo(where, path.parent, data["demo"]) if "demo" in data else None
    return ExperimentConfig(name=name, split=split, vo=vo, correctors=correctors, training=training, demo=demo)
