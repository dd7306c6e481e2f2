"""Fig. 4 of the paper (`build_figure4`): the framework diagram, drawn from the implementation itself
(`FrameworkSpec`): stages from `benchmark.learning.training.phase_schedule`, modules from the encoder's
sub-modules, loss terms and weights from its `Objective` list, the policy's input from ``policy_input``;
nothing is typed in by hand but one-line glosses of known names (`LOSS_GLOSSES`, `PHASE_GLOSSES`).

The description is plain data, read off the code by `benchmark.learning.framework.describe_method` (which
builds the encoder, with torch); this module only draws it, and imports no torch.
"""

from __future__ import annotations

import os
import textwrap
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import FancyArrowPatch, FancyBboxPatch

from benchmark.analysis.figures.style import DPI, TEXT_WIDTH, figure_style, save_figure
from benchmark.analysis.tables import method_label

LOSS_GLOSSES = {
    "indep": "independence (HSIC)",
    "cons": "consistency (Î-gated)",
    "recon": "reconstruction of (s′, r)",
    "indicator_prior": "indicator prior",
    "kl": "KL to N(0, I)",
    "infonce": "InfoNCE",
    "metric": "distance metric",
    "club": "CLUB bound",
    "club_model": "CLUB network fit",
    "cvae_next_obs": "CVAE s′ NLL",
    "cvae_reward": "CVAE r NLL",
    "cvae_kl": "CVAE KL",
}
"""One-line glosses of loss-term names; a name without one is shown alone (it is always shown)."""
PHASE_GLOSSES = {
    "encoder": "context encoder training",
    "behaviour": "π_β by max. likelihood",
    "meta": "BRAC on meta-batches of tasks",
}


@dataclass(frozen=True)
class ObjectiveSpec:
    name: str
    phase: str
    terms: tuple[tuple[str, float], ...]
    """(loss-term name, weight), in the objective's order."""


@dataclass(frozen=True)
class FrameworkSpec:
    """What Fig. 4 draws, read off the implementation
    (`benchmark.learning.framework.describe_method`).

    Attributes:
        method: registry id.
        phases: the trainer's phases in order (`benchmark.learning.training.phase_schedule`).
        modules: (attribute, class name) of the encoder's sub-modules.
        objectives: every `Objective` of the encoder.
        latent_dim: size of z.
        policy_dims: the dimensions of z the policy sees (``policy_input``).
        latent_split: (name, size) of z's parts where the method has a split (CATAL: z_s, z_l, z_g).
        switches: the config's boolean switches (CATAL: independence, consistency, remapping).
        evaluation: the name of the meta-testing step (`benchmark.pipeline.runs.evaluate_run`).
    """

    method: str
    phases: tuple[str, ...]
    modules: tuple[tuple[str, str], ...]
    objectives: tuple[ObjectiveSpec, ...]
    latent_dim: int
    policy_dims: tuple[int, ...]
    latent_split: tuple[tuple[str, int], ...]
    switches: tuple[tuple[str, bool], ...]
    evaluation: str

    @classmethod
    def from_dict(cls, data: Mapping[str, Any]) -> FrameworkSpec:
        """From `benchmark.learning.framework.describe_method`'s plain description of a method."""
        return cls(method=data["method"], phases=tuple(data["phases"]),
                   modules=tuple(tuple(m) for m in data["modules"]),
                   objectives=tuple(ObjectiveSpec(o["name"], o["phase"], tuple(tuple(w) for w in o["terms"]))
                                    for o in data["objectives"]),
                   latent_dim=int(data["latent_dim"]), policy_dims=tuple(data["policy_dims"]),
                   latent_split=tuple(tuple(s) for s in data["latent_split"]),
                   switches=tuple(tuple(s) for s in data["switches"]), evaluation=data["evaluation"])

    @property
    def loss_terms(self) -> tuple[str, ...]:
        return tuple(term for o in self.objectives for term, _ in o.terms)


def _box(ax: Axes, x: float, y: float, w: float, h: float, title: str, body: str = "", colour: str = "#eaf2fb",
         mono: bool = True, edge: str = "0.35", title_size: float = 6.5) -> None:
    ax.add_patch(FancyBboxPatch((x, y), w, h, boxstyle="round,pad=0,rounding_size=0.012", facecolor=colour,
                                edgecolor=edge, linewidth=0.7, mutation_aspect=0.5))
    if body:
        ax.text(x + w / 2, y + h * 0.64, title, ha="center", va="center", fontsize=title_size,
                family="monospace" if mono else "sans-serif", weight="bold")
        ax.text(x + w / 2, y + h * 0.28, body, ha="center", va="center", fontsize=5.6, linespacing=1.1)
    else:
        ax.text(x + w / 2, y + h / 2, title, ha="center", va="center", fontsize=title_size,
                family="monospace" if mono else "sans-serif", weight="bold")


def _arrow(ax: Axes, start: tuple[float, float], end: tuple[float, float], label: str = "") -> None:
    ax.add_patch(FancyArrowPatch(start, end, arrowstyle="-|>", mutation_scale=6, linewidth=0.8, color="0.25",
                                 shrinkA=1, shrinkB=1))
    if label:
        ax.text((start[0] + end[0]) / 2, (start[1] + end[1]) / 2 + 0.03, label, ha="center", va="bottom",
                fontsize=5.6, color="0.25")


def _stage(ax: Axes, x: float, w: float, title: str, phases: Sequence[str]) -> None:
    ax.add_patch(FancyBboxPatch((x, 0.03), w, 0.94, boxstyle="round,pad=0,rounding_size=0.015", facecolor="#f7f7f7",
                                edgecolor="0.55", linewidth=0.8, mutation_aspect=0.5))
    ax.text(x + 0.01, 0.93, title, ha="left", va="top", fontsize=7.2, weight="bold")
    if phases:
        ax.text(x + 0.01, 0.865, "phases: " + ", ".join(phases), ha="left", va="top", fontsize=5.8,
                family="monospace", color="0.3")


def _wrap(text: str, width: float, size: float) -> str:
    """``text`` broken into lines that fit ``width`` (a fraction of `TEXT_WIDTH`) at ``size`` points, reckoning
    0.6 em a character (DejaVu Sans averages less), so that no text runs out of its box."""
    chars = max(6, int(width * TEXT_WIDTH * 72 / (0.6 * size)))
    return "\n".join(textwrap.wrap(text, chars, break_on_hyphens=False)) if text else text


def _weight(value: float) -> str:
    return f"{value:g}"


def _z_text(spec: FrameworkSpec) -> str:
    if spec.latent_split:
        return "z = (" + " | ".join(f"z_{n[0]}: {size}" for n, size in spec.latent_split) + ")"
    return f"z ∈ R^{spec.latent_dim}"


def _dims_text(dims: Sequence[int], latent_dim: int) -> str:
    if list(dims) == list(range(latent_dim)):
        return "all of z"
    if dims and list(dims) == list(range(dims[0], dims[-1] + 1)):
        return f"z[{dims[0]}:{dims[-1] + 1}]"
    return "z[" + ", ".join(map(str, dims)) + "]"


def build_figure4(spec: FrameworkSpec) -> Figure:
    """Fig. 4: the framework as the code implements it (``spec``, read off the implementation by
    `benchmark.learning.framework.describe_method`)."""
    pre = [p for p in spec.phases if p.startswith("generator:") or p == "encoder"]  # `PhaseSpan.pretraining`
    post = [p for p in spec.phases if p not in pre]
    pre_objectives = [o for o in spec.objectives if o.phase in ("generator", "encoder")]
    meta_objectives = [o for o in spec.objectives if o.phase not in ("generator", "encoder")]
    with figure_style():
        fig = Figure(figsize=(TEXT_WIDTH, 2.9), dpi=DPI)
        ax = fig.add_axes((0, 0, 1, 1))
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 1)
        ax.axis("off")
        x1, w1, x2, w2, x3, w3 = 0.008, 0.555, 0.6, 0.2, 0.835, 0.157
        _stage(ax, x1, w1, f"(1) Context encoder training — {method_label(spec.method)}", pre)
        _stage(ax, x2, w2, "(2) Meta-training", post)
        _stage(ax, x3, w3, "(3) Meta-testing", [spec.evaluation])

        # Stage 1, top row: context -> first module -> z
        row_y, row_h = 0.64, 0.16
        _box(ax, x1 + 0.012, row_y, 0.1, row_h, "context", "{(s, a, r, s′)}\nof one task", colour="#ffffff",
             mono=False)
        modules = list(spec.modules)
        first = modules[0] if modules else ("encoder", "")
        _box(ax, x1 + 0.145, row_y, 0.16, row_h, first[0], first[1])
        seen = _dims_text(spec.policy_dims, spec.latent_dim)
        _box(ax, x1 + 0.34, row_y, 0.2, row_h, "task code", _z_text(spec) + f"\npolicy sees {seen}",
             colour="#fff4e0", mono=False)
        _arrow(ax, (x1 + 0.112, row_y + row_h / 2), (x1 + 0.145, row_y + row_h / 2))
        _arrow(ax, (x1 + 0.305, row_y + row_h / 2), (x1 + 0.34, row_y + row_h / 2))

        # Stage 1, middle row: the other modules
        others = modules[1:]
        mid_y, mid_h = 0.45, 0.13
        if others:
            width = (w1 - 0.024 - 0.01 * (len(others) - 1)) / len(others)
            for i, (name, cls) in enumerate(others):
                _box(ax, x1 + 0.012 + i * (width + 0.01), mid_y, width, mid_h, name, cls, colour="#eef6ee")
        if spec.switches:
            ax.text(x1 + 0.012, mid_y - 0.025, _wrap("switches: " + ", ".join(f"{n} {'on' if v else 'off'}"
                                                                               for n, v in spec.switches),
                                                     w1 - 0.024, 5.6),
                    ha="left", va="top", fontsize=5.6, color="0.3")

        # Stage 1, bottom row: every loss term of the pretraining objectives
        terms = [(o.name, term, weight) for o in pre_objectives for term, weight in o.terms]
        low_y, low_h = 0.07, 0.22
        if terms:
            width = (w1 - 0.024 - 0.008 * (len(terms) - 1)) / len(terms)
            for i, (objective, term, weight) in enumerate(terms):
                gloss = _wrap(LOSS_GLOSSES.get(term, ""), width, 5.6)
                body = (gloss + "\n" if gloss else "") + f"λ = {_weight(weight)}"
                _box(ax, x1 + 0.012 + i * (width + 0.008), low_y, width, low_h, term, body, colour="#fdecea",
                     title_size=6.2 if len(term) < 12 else 5.4)
            names = sorted({o for o, _, _ in terms})
            ax.text(x1 + 0.012, low_y + low_h + 0.012,
                    "L = Σ λ_k L_k   (objective" + ("s " if len(names) > 1 else " ") + ", ".join(names) + ")",
                    ha="left", va="bottom", fontsize=5.8, color="0.25")
        else:
            ax.text(x1 + w1 / 2, low_y + low_h / 2, "no pretraining losses", ha="center", va="center", fontsize=6,
                    color="0.45")

        # Stage 2: the phases after pretraining, and the objectives trained with the critic
        y = 0.62
        for phase in post:
            _box(ax, x2 + 0.01, y, w2 - 0.02, 0.18, phase, PHASE_GLOSSES.get(phase, ""), colour="#eaf2fb")
            y -= 0.22
        ax.text(x2 + w2 / 2, y + 0.15, f"π(a | s, z′), Q(s, a, z′)\nz′ = {seen}",
                ha="center", va="top", fontsize=5.8)
        for objective in meta_objectives:
            ax.text(x2 + w2 / 2, y - 0.02, f"+ {objective.name}: " + ", ".join(
                f"{t} (λ = {_weight(w)})" for t, w in objective.terms), ha="center", va="top", fontsize=5.0,
                family="monospace")
            y -= 0.06

        # Stage 3
        _box(ax, x3 + 0.01, 0.55, w3 - 0.02, 0.25, "unseen tasks", "recombination, ID, OOD\nz from one context\n"
             "trajectory per episode", colour="#ffffff", mono=False)
        _box(ax, x3 + 0.01, 0.22, w3 - 0.02, 0.2, "meta-policy", "π(a | s, z′) → return", colour="#eaf2fb",
             mono=False)
        _arrow(ax, (x3 + w3 / 2, 0.55), (x3 + w3 / 2, 0.42))

        _arrow(ax, (x1 + w1, 0.5), (x2, 0.5), "z")
        _arrow(ax, (x2 + w2, 0.5), (x3, 0.5), "π")
    return fig


def figure4(spec: FrameworkSpec, out_dir: str | os.PathLike[str]) -> list[Path]:
    """Write ``fig4.png`` / ``fig4.pdf`` of the method ``spec`` describes."""
    return save_figure(build_figure4(spec), out_dir, "fig4")
