"""One record per published barrier: the card, the safetensors metadata and the registry entry
are all generated from it (the code version included: the one recorded at publishing), so
they cannot disagree. A published folder holds `WEIGHTS` and `CARD`."""

from __future__ import annotations

import json
import re
from dataclasses import MISSING, asdict, dataclass, field, fields
from typing import Any

import yaml

from dcbf_zoo._version import describe as describe_versions
from dcbf_zoo.barriers import BarrierSpec, barrier_config
from dcbf_zoo.runtime.envelope import Envelope, describe
from dcbf_zoo.runtime.settings import Deployment, FilterConfig
from dcbf_zoo.zoo.names import NAME_RULE, alias_problem, is_name
from dcbf_zoo.zoo.renamed import current

RECORD_FORMAT = 1
METADATA_KEY = "dcbf.record"
WEIGHTS = "model.safetensors"
CARD = "README.md"
PENDING_CARD = ".README.md.pending"
"""The card of weights being renamed into place: between the two renames of a rewrite it is the
card of the weights on disk (`load.vouching_card`, `publish.write_published`)."""

METRIC_NAMES = {
    "acc_safe": ("accuracy", "validation accuracy on safe samples (B >= 0)"),
    "acc_unsafe": ("accuracy", "validation accuracy on unsafe samples (B < 0)"),
    "balanced_acc": ("accuracy", "validation balanced accuracy"),
    "cbf_violation_rate": ("cbf_violation_rate", "validation pairs violating B(x') >= (1 - gamma) B(x)"),
    "loss": ("loss", "validation loss L"),
}


@dataclass(frozen=True)
class BarrierRecord:
    name: str
    config: dict[str, Any]
    """The barrier's config as a dict; its `type` names the kind (`barriers.build_barrier`), the
    paper's LSTM barrier when it names none (every record written before kinds had names)."""
    dataset: dict[str, Any]
    """name, path, version and checksum of the training data (the first, when there were several)."""
    training: dict[str, Any]
    """The recipe command, the module's hyperparameters and how samples were cut."""
    metrics: dict[str, float]
    """Measured on the validation split."""
    parameters: int
    code_version: str
    license: str = "apache-2.0"
    summary: str = ""
    limitations: list[str] = field(default_factory=list)
    filter_defaults: dict[str, Any] = field(default_factory=lambda: FilterConfig().to_card())
    """The FilterConfig a SafetyFilter starts from (cards written before every field was stored
    hold radius, motion_tolerance, candidates and margin; the rest take FilterConfig's defaults)."""
    results: list[dict[str, Any]] = field(default_factory=list)
    """Rows of measured results (per refinement round, or benchmark rows)."""
    figures: list[dict[str, str]] = field(default_factory=list)
    """Pictures beside the card: {"file": ..., "caption": ...}."""
    benchmark: list[dict[str, Any]] = field(default_factory=list)
    """Closed-loop benchmark cells of this barrier: objects, episodes, safe_and_reach, safe, ..."""
    benchmark_notes: list[str] = field(default_factory=list)
    """What the benchmark says about the targets, from the measurements."""
    calibration: dict[str, Any] = field(default_factory=dict)
    """The filter-margin sweep on validation tasks (`dcbf calibrate`): settings, rows, chosen margin."""
    datasets: list[dict[str, Any]] = field(default_factory=list)
    """Every dataset trained on (name, path, version, checksum) when there were several; empty for one."""
    envelope: dict[str, Any] = field(default_factory=dict)
    """The conditions the training data covered (`runtime.envelope.Envelope`): control period,
    largest step, object sizes, push heights. Empty in records written before it was kept."""
    versions: dict[str, str] = field(default_factory=dict)
    """MuJoCo, torch and NumPy of the run that trained the weights and measured `metrics`
    (`dcbf_zoo._version.stack_versions`); empty in records written before they were kept."""
    aliases: list[str] = field(default_factory=list)
    """Short names the zoo also resolves to this barrier, as timm's model names resolve to their best
    weights: `recommended` for the zoo's recommended general barrier (`zoo.load.alias_entries`).
    The loaded barrier's record keeps its own name."""
    benchmark_versions: dict[str, str] = field(default_factory=dict)
    """MuJoCo, torch and NumPy that measured `benchmark` and `calibration` (they can be newer than
    the weights: `dcbf benchmark --update-cards` rewrites them)."""
    exports: list[dict[str, Any]] = field(default_factory=list)
    """Folders of graphs exported from these weights for other runtimes (`dcbf export-onnx --barrier NAME
    --out DIR --record`, `zoo.export_onnx.export_entry`), one per folder: format, folder, opset,
    the weights' checksum the graphs carry, files {name: {sha256, bytes}}, the check against torch,
    versions, UTC date. Empty for a card never exported, which then reads and renders as cards
    written before exports were kept."""

    def __post_init__(self) -> None:
        # a name is a zoo folder and an alias points at one: exact identifiers, whoever writes or reads the record
        if not is_name(self.name):
            raise ValueError(f"barrier name {self.name!r}: not a zoo name; expected {NAME_RULE}")
        problem = alias_problem(self.name, self.aliases)
        if problem:
            raise ValueError(problem)

    @property
    def training_data(self) -> list[dict[str, Any]]:
        """Every dataset the barrier saw, in order."""
        return self.datasets or [self.dataset]

    @property
    def barrier_config(self) -> BarrierSpec:
        """The config of the kind the record names."""
        return barrier_config(self.config)

    @property
    def filter_config(self) -> FilterConfig:
        return FilterConfig.from_card(self.filter_defaults)

    @property
    def deployment(self) -> Deployment:
        """The deployment a filter of this card takes unless told otherwise (the card's `threads`)."""
        return Deployment.from_card(self.filter_defaults)

    def to_json(self) -> str:
        values = asdict(self)
        if not values["datasets"]:  # one dataset: the record reads as records written before mixes did
            del values["datasets"]
        if not values["aliases"]:  # likewise a record without aliases
            del values["aliases"]
        if not values["exports"]:  # and one never exported
            del values["exports"]
        return json.dumps({"record_format": RECORD_FORMAT, **values}, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> BarrierRecord:
        """The record a `to_json` wrote; ValueError, saying what is wrong, for anything else."""
        values = json.loads(text)  # json.JSONDecodeError is a ValueError
        if not isinstance(values, dict):
            raise ValueError(f"barrier record is a JSON {type(values).__name__}; expected an object")
        found = values.pop("record_format", None)
        if found != RECORD_FORMAT:
            raise ValueError(f"barrier record format {found!r}; this dcbf_zoo reads {RECORD_FORMAT}")
        known = {f.name for f in fields(cls)}
        required = {f.name for f in fields(cls) if f.default is MISSING and f.default_factory is MISSING}
        unknown, missing = sorted(set(values) - known), sorted(required - set(values))
        if unknown or missing:
            raise ValueError(f"barrier record with unknown fields {unknown} and missing fields {missing}; expected the fields {sorted(known)}")
        return cls(**values)

    def metadata(self) -> dict[str, str]:
        """safetensors metadata (string to string)."""
        return {
            METADATA_KEY: self.to_json(),
            "dcbf.config": json.dumps(self.config, sort_keys=True),
            "dcbf.dataset": json.dumps(self.dataset, sort_keys=True),
            "dcbf.code_version": self.code_version,
        }

    def front_matter(self, weights_sha256: str) -> dict[str, Any]:
        """YAML front matter that `huggingface_hub.ModelCard` reads, plus our own `dcbf` block."""
        metrics = [
            {"type": METRIC_NAMES[k][0], "name": METRIC_NAMES[k][1], "value": round(float(v), 4)}
            for k, v in self.metrics.items()
            if k in METRIC_NAMES
        ]
        return {
            "license": self.license,
            "library_name": "dcbf_zoo",
            "tags": ["robotics", "safety", "control-barrier-function", "mujoco", "dense-clutter"],
            "datasets": [d["name"] for d in self.training_data],
            "model-index": [
                {
                    "name": self.name,
                    "results": [
                        {
                            "task": {"type": "safety-filtering", "name": "Barrier sign on held-out transitions"},
                            "dataset": {
                                "type": self.dataset["name"],
                                "name": f"{self.dataset['name']} (version {self.dataset['version']}, validation episodes)",
                                "revision": self.dataset["checksum"],
                            },
                            "metrics": metrics,
                        },
                        *[
                            {
                                "task": {"type": "safe-navigation", "name": "Do Nothing through the filter, dcbf benchmark"},
                                "dataset": {"type": "dcbf-clutter", "name": f"{c['objects']} bottles, {c['episodes']} seeded tasks"},
                                "metrics": [
                                    {"type": "safe_and_reach", "name": "safe-and-reach rate", "value": round(float(c["safe_and_reach"]), 4)},
                                    {"type": "safe", "name": "safe rate", "value": round(float(c["safe"]), 4)},
                                    {"type": "final_distance", "name": "mean final distance to goal (m)", "value": round(float(c["final_distance"]), 4)},
                                ],
                            }
                            for c in self.benchmark
                        ],
                    ],
                }
            ],
            "dcbf": {
                "config": self.config,
                "weights_sha256": weights_sha256,
                "dataset": self.dataset,
                **({"datasets": self.datasets} if self.datasets else {}),
                "parameters": self.parameters,
                "code_version": self.code_version,
                "filter_defaults": self.filter_defaults,
                **({"aliases": self.aliases} if self.aliases else {}),
                **({"envelope": self.envelope} if self.envelope else {}),
                **({"versions": self.versions} if self.versions else {}),
                **({"benchmark_versions": self.benchmark_versions} if self.benchmark_versions else {}),
                **({"exports": self.exports} if self.exports else {}),
            },
        }

    def card(self, weights_sha256: str) -> str:
        """The model card: front matter, then intended use, training, results, pictures, exported
        graphs, limitations; the paths and commands it cites by today's names (`renamed`)."""
        fm = yaml.safe_dump(self.front_matter(weights_sha256), sort_keys=False).rstrip()
        lines = ["---", fm, "---", "", f"# {self.name}", ""]
        lines += [self.summary or "A Dense Contact Barrier Function for pushing through bottles on a table.", ""]
        lines += self._intended_use() + self._envelope() + self._training() + self._results()
        if self.benchmark:
            lines += self._closed_loop()
        if self.calibration:
            lines += self._calibration()
        for figure in self.figures:
            lines += ["", f"![{figure['caption']}]({figure['file']})", "", f"*{figure['caption']}*"]
        if self.exports:
            lines += self._exports()
        lines += ["", "## Limitations", ""]
        lines += [f"- {item}" for item in self.limitations] or ["- Not yet evaluated in closed loop."]
        return current("\n".join(lines) + "\n")  # what the record cites, under today's names

    def _intended_use(self) -> list[str]:
        margin = self.filter_defaults.get("margin")
        accepts = f"; the filter accepts a move when B_global >= {margin} (this card's margin)" if margin else ""
        return [
            "## Intended use",
            "",
            "Load it into a safety filter between a planar end-effector controller and the robot: "
            f"`dcbf_zoo.load_barrier(\"{self.name}\")`. B >= 0 means safe{accepts}. The barrier is object-centric "
            "and composes over any number of bottles by a min; it was trained on the scenes and physics of "
            "`dcbf_zoo.sim` (upright cylinders, a spherical end effector at a fixed height).",
            "",
            *(
                [f"This is the zoo's {' and '.join(f'`{a}`' for a in self.aliases)} barrier: `dcbf_zoo.load_barrier(\"{self.aliases[0]}\")` loads it, and its record names it `{self.name}`.", ""]
                if self.aliases
                else []
            ),
        ]

    def _envelope(self) -> list[str]:
        if not self.envelope:
            return []
        return ["## Operating envelope", "", *describe(Envelope.from_dict(self.envelope)), ""]

    def _training(self) -> list[str]:
        t = self.training
        hp = t.get("hyperparameters", {})
        lines = [
            "## Training",
            "",
            "Data: " + "; ".join(f"`{d['name']}` version `{d['version']}` ({d['checksum']})" for d in self.training_data) + ".",
            "",
            "```bash",
            t.get("command", "python recipes/train.py fit --config <config>"),
            "```",
            "",
            "| setting | value |",
            "|---|---|",
        ]
        lines += [f"| {key} | {hp[key]} |" for key in ("sigma", "gamma", "eta_s", "eta_u", "eta_d", "lr") if key in hp]
        transitions = t.get("transitions", {})
        lines += [f"| {key} | {transitions[key]} |" for key in ("history", "free_space_keep") if key in transitions]
        lines += [f"| {key} | {t[key]} |" for key in ("epochs", "train_samples", "val_samples", "wall_time_s", "samples_per_s") if key in t]
        lines += [f"| parameters | {self.parameters} |"]
        return lines + ([f"| made with | {describe_versions(self.versions)} |"] if self.versions else [])

    def _results(self) -> list[str]:
        lines = ["", "## Results", "", "| metric | value |", "|---|---|"]
        lines += [f"| {METRIC_NAMES.get(key, (key, key))[1]} | {float(value):.4f} |" for key, value in self.metrics.items()]
        if self.results:
            lines += [""] + _table(self.results)
        return lines

    def _closed_loop(self) -> list[str]:
        lines = [
            "",
            "### Closed loop (`dcbf benchmark`)",
            "",
            "| bottles | episodes | safe & reach | safe | mean final distance (m) | mean max tilt, unsafe (°) | stall | step latency (ms) |",
            "|---|---|---|---|---|---|---|---|",
        ]
        for c in self.benchmark:
            tilt = "–" if c.get("max_tilt_unsafe") is None or c["max_tilt_unsafe"] != c["max_tilt_unsafe"] else f"{c['max_tilt_unsafe']:.1f}"
            lines.append(
                f"| {c['objects']} | {c['episodes']} | {100 * c['safe_and_reach']:.0f}% | {100 * c['safe']:.0f}% | "
                f"{c['final_distance']:.3f} | {tilt} | {100 * c['stall']:.0f}% | {c['latency_ms']:.2f} |"
            )
        made = [f"- Measured with {describe_versions(self.benchmark_versions)}."] if self.benchmark_versions else []
        return lines + [""] + made + [f"- {note}" for note in self.benchmark_notes]

    def _calibration(self) -> list[str]:
        cal = self.calibration
        s = cal["settings"]
        return [
            "",
            "### Filter margin (`dcbf calibrate`)",
            "",
            f"The filter accepts a move when B_global >= margin. Chosen: **{cal['margin']}**, the margin with the most "
            f"safe-and-reach episodes over {s['episodes']} validation tasks per bottle count (seeds {s['seed']}+, apart "
            "from the benchmark's), the smallest among equals.",
            "",
            *_table(cal["rows"]),
        ]

    def _exports(self) -> list[str]:
        lines = ["", "## Exported graphs"]
        for e in self.exports:
            v, check = e["versions"], e["check"]
            lines += [
                "",
                f"`{e['folder']}`: {e['format'].upper()} opset {e['opset']}, exported {e['exported']} with "
                + ", ".join(f"{k} {v[k]}" for k in sorted(v))
                + f"; against torch, the largest |ΔB| over {check['values_compared']} values is {check['max_abs_delta_b']:.2e}.",
                "",
                "| file | sha256 | bytes |",
                "|---|---|---|",
                *[f"| {file} | `{f['sha256']}` | {f['bytes']} |" for file, f in sorted(e["files"].items())],
            ]
        return lines

    def registry_entry(self) -> dict[str, Any]:
        """What `dcbf zoo` shows."""
        return {
            "name": self.name,
            "dataset": " + ".join(f"{d['name']}@{d['version']}" for d in self.training_data),
            "parameters": self.parameters,
            "sigma": self.training.get("hyperparameters", {}).get("sigma"),
            "margin": self.filter_config.margin,
            "control_period": Envelope.from_dict(self.envelope).control_period if self.envelope else None,
            **{k: self.metrics[k] for k in ("acc_safe", "acc_unsafe") if k in self.metrics},
        }


def _natural(key: str) -> list[tuple[int, int, str]]:
    """A column's place: by its words, and by the value of the numbers in it ("@4" before "@10")."""
    return [(0, int(piece), "") if piece.isdigit() else (1, 0, piece) for piece in re.split(r"(\d+)", str(key)) if piece]


def _table(rows: list[dict[str, Any]]) -> list[str]:
    """A markdown table of rows that share the first row's keys, its columns in natural order: a
    record's rows come back from JSON with their keys sorted as text, which puts "@10" before "@4"."""
    keys = sorted(rows[0].keys(), key=_natural)
    return ["| " + " | ".join(keys) + " |", "|" + "---|" * len(keys)] + ["| " + " | ".join(str(r[k]) for k in keys) + " |" for r in rows]
