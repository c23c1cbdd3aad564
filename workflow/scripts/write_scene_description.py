"""Merge a toy scene description with the scene's config overrides into one resolved YAML file."""

import logging
from pathlib import Path

import yaml
from hybridscene.core import stage
from hybridscene.core.files import atomic_path
from hybridscene.data.scenes import DescriptionParams as Params
from hybridscene.data.scenes import resolve_description

log = logging.getLogger(__name__)


def main(description: str, resolved: str, params: Params) -> None:
    """Write ``resolved`` = ``description`` (YAML) with ``params.overrides`` merged in."""
    merged = resolve_description(description, params.overrides)
    if merged.get("mitsuba_xml"):  # a path relative to the description file, made absolute
        merged["mitsuba_xml"] = str((Path(description).parent / merged["mitsuba_xml"]).resolve())
    log.info("scene description %s with overrides %s", description, params.overrides or "none")
    with atomic_path(resolved) as tmp:
        Path(tmp).write_text(yaml.safe_dump(merged, sort_keys=False))


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("description",), outputs=("resolved",))
