"""Named training recipes: ``ogmp-train --preset NAME`` stands for a measured set of ``ogmp-train`` flags.

The preset's flags go first on the command line, so that any flag given beside it overrides the preset's
(``ogmp-train --preset dive-flight --seed 1 --time-budget 600``); a list flag given beside it
(``--timing``, ``--reward``) replaces the preset's whole list.
The run's ``command.txt`` (and a shipped policy's model card) records the expanded command, so a run stays
reproducible if a preset changes later. Each preset names the measurement that chose it
(``docs/training-log.md``).

======================  ======  ==================================================================
preset                  task    what it is
======================  ======  ==================================================================
``dive-flight``         dive    the 20-min dive recipe from scratch (MLP 128×128, the shipped dive
                                policy's open-loop take-off prior, RSI over the late stance and the
                                flight, mirror augmentation)
======================  ======  ==================================================================
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["PRESETS", "Preset", "expand_preset"]


@dataclass(frozen=True)
class Preset:
    """A named recipe: its ``task``, a one-line ``description`` and the ``ogmp-train`` ``flags`` it stands
    for (``{policies}`` in a flag is the shipped policies' folder, :func:`ogmp.policies.policies_root`)."""

    task: str
    description: str
    flags: tuple[str, ...]

    def expanded(self) -> list[str]:
        """The preset's flags, ``{policies}`` resolved."""
        from ogmp.policies import policies_root

        root = str(policies_root())
        return [flag.replace("{policies}", root) for flag in self.flags]


# fmt: off
PRESETS: dict[str, Preset] = {
    # docs/training-log.md, the sixth session of 2026-12-24 (runs D4 and D4_s1): 20 min from scratch on
    # 2 vCPUs land 40.5 and 47.5 % of the test flips (the mean over the last 5 checkpoints at test seeds
    # 1 and 11); with γ 0.99 (the seventh session's G1, G1_s1) 46.5 and 34.2 %, no clear gain
    "dive-flight": Preset(
        task="dive",
        description="the dive from scratch in 20 min: the shipped take-off prior, flight RSI, mirror",
        flags=(
            "--task", "dive", "--oracle", "prev",
            "--action-offset", "reference", "--landing-pose", "straight",
            "--timing", "flip_landing=1.5", "flip_landing_stroke=0.05",
            "--transition-grace", "6", "60",
            "--reward", "angular_momentum_weight=0.5", "angular_momentum_scale=0.5",
            "--action-prior", "{policies}/dive/action_prior.npz", "--prior-exclusive",
            "--rsi", "0.8", "--rsi-window", "0.2", "0.42", "--rsi-momentum-scale", "1", "1", "--rsi-reuse", "3",
            "--zero-init-actor", "--init-std", "0.05", "--min-std", "0.02",
            "--symmetry", "augment", "--weight-average", "0.995",
            "--iterations", "100000", "--save-interval", "100", "--eval-episodes", "0", "--time-budget", "1200",
        ),
    ),
}
# fmt: on


def expand_preset(argv: list[str]) -> tuple[list[str], Preset | None]:
    """``argv`` with its ``--preset NAME`` (or ``--preset=NAME``) taken out and that preset's flags put
    before the rest, and the preset (None without one). Raises ValueError, naming the flag, for an unknown
    or missing name or a second ``--preset``."""
    rest: list[str] = []
    preset: Preset | None = None
    i = 0
    while i < len(argv):
        arg = argv[i]
        if arg == "--preset" or arg.startswith("--preset="):
            if arg == "--preset":
                if i + 1 >= len(argv) or argv[i + 1].startswith("--"):
                    raise ValueError(f"--preset: expected a preset name, one of {sorted(PRESETS)}")
                name, i = argv[i + 1], i + 2
            else:
                name, i = arg.split("=", 1)[1], i + 1
            if preset is not None:
                raise ValueError("--preset: given twice; name one preset and override its flags beside it")
            if name not in PRESETS:
                raise ValueError(f"--preset: unknown preset {name!r}; expected one of {sorted(PRESETS)}")
            preset = PRESETS[name]
            continue
        rest.append(arg)
        i += 1
    return ([*preset.expanded(), *rest] if preset is not None else rest), preset
