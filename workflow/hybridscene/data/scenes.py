"""Which scenes exist, what kind they are and which views they have (read by the Snakefile and stages)."""

from __future__ import annotations

import copy
from dataclasses import dataclass
from pathlib import Path

import yaml

from ..core.errors import PipelineError
from ..core.files import read_json, read_yaml
from ..core.params import param

PHOTO_SUFFIXES = (".jpg", ".jpeg", ".png")


@dataclass
class DescriptionParams:
    """Parameters of the ``write_scene_description`` stage (the scene's config ``overrides``)."""

    overrides: dict = param({}, "values merged (deeply) over the scene description")


def deep_merge(base: dict, overrides: dict) -> dict:
    """Return ``base`` with ``overrides`` merged in recursively (dicts merge, other values replace)."""
    out = copy.deepcopy(base)
    for key, value in (overrides or {}).items():
        if isinstance(value, dict) and isinstance(out.get(key), dict):
            out[key] = deep_merge(out[key], value)
        else:
            out[key] = copy.deepcopy(value)
    return out


def _load_description(path: Path, chain: tuple[Path, ...]) -> dict:
    """One description file with its ``extends`` chain resolved (bases first, this file merged over)."""
    if not path.is_file():
        raise PipelineError("scene description not found" + (f" (extended by {chain[-1]})" if chain else ""),
                            path)
    key = path.resolve()
    if key in chain:
        cycle = " -> ".join(str(p) for p in chain[chain.index(key):] + (key,))
        raise PipelineError(f"scene descriptions extend each other in a cycle: {cycle}", path)
    data = read_yaml(path) or {}
    if not isinstance(data, dict):
        raise PipelineError("a scene description must be a mapping", path)
    base_ref = data.pop("extends", None)
    if base_ref is None:
        return data
    if not isinstance(base_ref, str) or not base_ref:
        raise PipelineError(f"'extends' must name one description file, got {base_ref!r}", path)
    base_path = path.parent / base_ref
    base = _load_description(base_path, chain + (key,))
    if isinstance(base.get("mitsuba_xml"), str):  # relative to the file that names it
        base["mitsuba_xml"] = str((base_path.parent / base["mitsuba_xml"]).resolve())
    return deep_merge(base, data)


def description_files(description_path: str | Path) -> list[Path]:
    """The description file and the files it extends, in order (this file first): a rule's inputs."""
    files: list[Path] = []
    path = Path(description_path)
    while path.is_file() and path.resolve() not in {f.resolve() for f in files}:
        files.append(path)
        try:
            ref = (yaml.safe_load(path.read_text()) or {}).get("extends")
        except (yaml.YAMLError, AttributeError):
            break  # resolve_description reports it
        if not isinstance(ref, str) or not ref:
            break
        path = path.parent / ref
    return files


def resolve_description(description_path: str | Path, overrides: dict | None) -> dict:
    """Load a scene description (YAML) and merge the scene's config overrides into it.

    A description may start from another one: ``extends: ../toy/scene.yaml`` (relative to the file) loads
    that description (itself possibly extending another), then merges this file over it deeply (mappings
    merge, lists and other values replace). A cycle of ``extends`` is an error that names the files.
    """
    return deep_merge(_load_description(Path(description_path), ()), overrides or {})


def photo_files(folder: str | Path) -> list[Path]:
    """Photos (JPEG/PNG) directly inside ``folder``, sorted by name; clear errors for empty/missing folders
    and for two files with the same stem (the stem is the view name)."""
    folder = Path(folder)
    if not folder.is_dir():
        raise PipelineError("photo folder not found", folder)
    files = sorted(p for p in folder.iterdir() if p.is_file() and p.suffix.lower() in PHOTO_SUFFIXES)
    if not files:
        raise PipelineError(f"no photos ({'/'.join(PHOTO_SUFFIXES)}) in folder", folder)
    stems = [p.stem for p in files]
    clashes = sorted({s for s in stems if stems.count(s) > 1})
    if clashes:
        raise PipelineError(f"several photos share the name(s) {clashes}; rename them", folder)
    return files


def split_heldout(names: list[str], heldout: list[str], folder: str | Path) -> tuple[list[str], list[str]]:
    """(train, held-out) photo stems in the order of ``names``; held-out stems not among them are an error."""
    missing = sorted(set(heldout) - set(names))
    if missing:
        raise PipelineError(f"held-out photos {missing} are not in the folder", folder)
    return [n for n in names if n not in heldout], [n for n in names if n in heldout]


def scene_views(scene_cfg: dict) -> tuple[list[str], list[str]]:
    """(train views, held-out views) of a scene from its config entry (paths absolute or relative to the
    working directory); names are image stems."""
    kind = scene_cfg["kind"]
    if kind in ("toy", "mitsuba"):  # both use the camera rig of their description
        from .camera_rig import view_names

        description = resolve_description(scene_cfg["description"], scene_cfg.get("overrides"))
        return view_names(description)
    if kind == "photos":
        names = [p.stem for p in photo_files(scene_cfg["path"])]
        return split_heldout(names, scene_cfg.get("heldout", []), scene_cfg["path"])
    raise PipelineError(f"unknown scene kind {kind!r}")


def views_per_job(scene_cfg: dict) -> int:
    """How many views one render job of a toy scene renders: the description's ``render.views_per_job``
    (:class:`hybridscene.data.capture.RenderSettings`) after the scene's config overrides."""
    from .capture import render_settings

    description = resolve_description(scene_cfg["description"], scene_cfg.get("overrides"))
    try:
        return render_settings(description).views_per_job
    except PipelineError as e:
        raise PipelineError(e.problem, scene_cfg["description"]) from None


def read_views(path: str | Path) -> dict[str, list[str]]:
    """``views.json`` -> {"train": [stems], "heldout": [stems]}, with a clear error when malformed."""
    data = read_json(path)
    if not isinstance(data, dict) or not isinstance(data.get("train"), list):
        raise PipelineError('expected {"train": [names], "heldout": [names]}', path)
    views = {k: [str(v) for v in data.get(k, [])] for k in ("train", "heldout")}
    overlap = sorted(set(views["train"]) & set(views["heldout"]))
    if overlap:
        raise PipelineError(f"views both in train and heldout: {overlap}", path)
    return views
