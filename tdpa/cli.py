"""The ``tdpa`` command: thin click commands; the logic lives in the packages below."""

from __future__ import annotations

from pathlib import Path

import click

from common.config import VARIANTS, load_scenario, preset_names
from common.errors import TdpaError


class _Group(click.Group):
    """Turns our own errors into one line on stderr and exit code 2, with no traceback."""

    def invoke(self, ctx: click.Context):
        try:
            return super().invoke(ctx)
        except TdpaError as exc:
            click.echo(f"error: {exc}", err=True)
            ctx.exit(2)


@click.group(cls=_Group, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="tdpa-cloud")
def main() -> None:
    """tdpa-cloud: a 1 kHz torque controller in the cloud, kept passive over a lossy, delayed network."""


def _variants(ctx: click.Context, param: click.Parameter, value: tuple[str, ...]) -> list[str]:
    chosen = [v.strip() for item in value for v in item.split(",") if v.strip()] or ["modified"]
    for v in chosen:
        if v not in VARIANTS:
            raise click.BadParameter(f"'{v}' is not one of {', '.join(VARIANTS)}")
    return chosen


@main.command(epilog="""\b
Examples:
  tdpa sim planar-fig5 --variant baseline
  tdpa sim planar-fig5 --variant baseline,modified      # side by side
  tdpa sim planar-fig5 --set netem.up.delay_ms=100 --set tdpa.eta=0.5 --out runs/eta05
  tdpa sim my-scenario.toml --seed 3""")
@click.argument("scenario")
@click.option("--variant", "variants", multiple=True, callback=_variants, metavar="|".join(VARIANTS),
              help="no-tdpa: no PO/PC; baseline: TDPA without the paper's modifications; modified: with "
                   "drift compensation and shortage augmentation (default). Repeat or comma-separate to compare.")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
              help="Override any config key (TOML value), e.g. netem.up.loss_pct=3. Repeatable.")
@click.option("--seed", type=int, default=None, help="Seed of the channel models (default: the scenario's).")
@click.option("--out", type=click.Path(file_okay=False, path_type=Path), default=None,
              help="Output folder (default runs/SCENARIO/VARIANT-seedN); with several variants, one subfolder each.")
def sim(scenario: str, variants: list[str], overrides: tuple[str, ...], seed: int | None, out: Path | None) -> None:
    """Run SCENARIO (a TOML file or a bundled preset) in deterministic lockstep simulation.

    Writes OUT/summary.json and OUT/log.npz (open with numpy.load) and prints one line per run.
    A diverging run stops early and reports "stable": false; the exit code is still 0.
    """
    from tdpa.lockstep import simulate
    from tdpa.report import one_line, side_by_side

    scenarios = [load_scenario(scenario, variant=v, overrides=list(overrides), seed=seed) for v in variants]
    summaries = []
    for sc in scenarios:
        if out is None:
            folder = Path("runs") / sc.scenario.name / f"{sc.variant}-seed{sc.scenario.seed}"
        else:
            folder = out / sc.variant if len(scenarios) > 1 else out
        result = simulate(sc, out_dir=folder)
        summaries.append(result.summary)
        click.echo(f"{one_line(result.summary)} -> {folder / 'summary.json'}")
    if len(summaries) > 1:
        click.echo("")
        click.echo(side_by_side(summaries))


@main.command()
def presets() -> None:
    """List the bundled scenario presets."""
    for name in preset_names():
        click.echo(f"{name:16s} {load_scenario(name).scenario.description}")
