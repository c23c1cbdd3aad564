"""How a stage script runs: from the command line (argparse) or from Snakemake's ``script:``.

A stage script defines a parameter dataclass, ``main(<named inputs/outputs>, params)`` and ends with::

    if __name__ == "__main__":
        stage.run_cli(main, Params, inputs=("images",), outputs=("cameras",))
    elif "snakemake" in globals():
        stage.run_snakemake(main, Params, snakemake)

Inputs and outputs are passed to ``main`` by name (the Snakemake rule names them the same way);
``params`` is built from the rule's ``params.stage`` dict (the stage's config section). The job's thread
count (the rule's ``threads:``, or ``--threads N`` on the command line, default 1) is handed once, before
``main`` runs, to :func:`hybridscene.core.threads.set_threads`, which torch, Dr.Jit, pycolmap and pymeshlab
read. A :class:`PipelineError`, or an ``OSError`` of a file the code opened itself (disk full, read-only
folder), becomes one ``error:`` line on stderr (and the log) naming the file, and exit status 1.
"""

from __future__ import annotations

import argparse
import dataclasses
import logging
import re
import resource
import sys
import time
import typing
from pathlib import Path
from typing import Callable

from .errors import PipelineError
from .files import read_yaml
from .params import default_of, from_mapping, is_union
from .threads import set_threads

log = logging.getLogger("hybridscene")


def setup_logging(log_file: str | Path | None = None, level: int = logging.INFO) -> None:
    """Log to stderr and, when given, to ``log_file`` (created with its folder)."""
    handlers: list[logging.Handler] = [logging.StreamHandler(sys.stderr)]
    if log_file:
        Path(log_file).parent.mkdir(parents=True, exist_ok=True)
        handlers.append(logging.FileHandler(log_file, mode="w"))
    logging.basicConfig(level=level, format="%(asctime)s %(name)s %(levelname)s: %(message)s",
                        handlers=handlers, force=True)


def params_from_dict(params_cls, values: dict | None):
    """Build the dataclass ``params_cls`` from a dict (a stage's config section): unknown keys, wrong types
    and values outside the declared bounds are a :class:`PipelineError` naming the key
    (:func:`hybridscene.core.params.from_mapping`)."""
    return from_mapping(params_cls, values, params_cls.__name__)


def _guard(fn: Callable[[], None], name: str) -> None:
    start = time.perf_counter()
    try:
        fn()
    except (PipelineError, OSError) as e:  # OSError: a file the code opened itself (disk full, read-only, gone)
        message = e if isinstance(e, PipelineError) or not e.filename else f"{e.filename}: {e.strerror}"
        log.error("%s failed: %s", name, message)
        print(f"error: {message}", file=sys.stderr)
        sys.exit(1)
    log.info("%s finished in %.1f s, peak RSS %.0f MB", name, time.perf_counter() - start, peak_rss_mb())


# The last line of a stage's log (:func:`_guard`), as :func:`logged_peak_rss_mb` reads it back.
_FINISHED = re.compile(r"finished in [0-9.]+ s, peak RSS ([0-9.]+) MB")


def peak_rss_mb() -> float:
    """The largest resident set size of this process so far (MB): exact, unlike Snakemake's benchmark, which
    samples the job every 0.5 s and after 30 s every 30 s.

    Linux: ``VmHWM`` of ``/proc/self/status``, the high-water mark of this program's own memory.
    ``getrusage``'s ``ru_maxrss`` is not that: it survives ``fork`` + ``exec``, so a job started by Snakemake
    reported at least Snakemake's own size (measured: a one-image job logged 168, 216 and 377 MB under DAGs
    of 24, 96 and 200 views; a 14 MB process started by a 513 MB one reports 513). Elsewhere ``ru_maxrss``
    (KiB), an upper bound."""
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("VmHWM:"):
                    return int(line.split()[1]) / 1024.0  # kB
    except OSError:
        pass
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0


def logged_peak_rss_mb(log_text: str) -> float | None:
    """The peak RSS (MB) a stage logged on its last line (:func:`_guard`), or None when the text has none (a
    failed job, or a log written before stages logged it)."""
    found = _FINISHED.findall(log_text)
    return float(found[-1]) if found else None


def run_snakemake(main: Callable, params_cls, smk) -> None:
    """Call ``main`` with the named inputs/outputs of a Snakemake job and its ``params.stage``."""
    setup_logging(smk.log[0] if len(smk.log) else None)
    set_threads(smk.threads)
    kwargs = {k: v for k, v in smk.input.items()}
    kwargs.update({k: v for k, v in smk.output.items()})
    for k, v in smk.params.items():
        if k != "stage":
            kwargs[k] = v
    stage_values = smk.params.get("stage", {}) if hasattr(smk.params, "get") else getattr(smk.params, "stage", {})
    params = params_from_dict(params_cls, stage_values)
    if "threads" in typing.get_type_hints(main):
        kwargs["threads"] = smk.threads
    _guard(lambda: main(**kwargs, params=params), main.__module__)


def _add_dataclass_args(parser: argparse.ArgumentParser, params_cls, taken: tuple[str, ...]) -> None:
    # default=SUPPRESS: only the flags given on the command line appear in the parsed namespace, so an
    # explicit value overrides the --params file even when it equals the dataclass default. A field named like
    # one of the ``taken`` (an input or output, whose flag it would be) is left to the --params file.
    hints = typing.get_type_hints(params_cls)
    for f in dataclasses.fields(params_cls):
        tp = hints[f.name]
        if f.name in taken:
            continue
        flag = "--" + f.name.replace("_", "-")
        default = default_of(f)
        # argparse %-formats help strings: a literal % is written %%
        help_text = (f.metadata.get("help", "") + f" (default: {default})").strip().replace("%", "%%")
        origin = typing.get_origin(tp)
        if tp is bool:
            parser.add_argument(flag, dest=f.name, action=argparse.BooleanOptionalAction,
                                default=argparse.SUPPRESS, help=help_text)
        elif origin in (list, tuple):
            (inner, *_) = typing.get_args(tp) or (str,)
            parser.add_argument(flag, dest=f.name, nargs="+", type=inner, default=argparse.SUPPRESS,
                                help=help_text)
        elif is_union(tp):  # Optional[X], X | None
            inner = next(a for a in typing.get_args(tp) if a is not type(None))
            parser.add_argument(flag, dest=f.name, type=inner, default=argparse.SUPPRESS, help=help_text)
        else:
            parser.add_argument(flag, dest=f.name, type=tp, default=argparse.SUPPRESS, help=help_text)


def run_cli(main: Callable, params_cls, inputs: tuple[str, ...], outputs: tuple[str, ...],
            extra: tuple[str, ...] = (), description: str | None = None, argv: list[str] | None = None) -> None:
    """Command-line entry: ``--<input> PATH`` and ``--<output> PATH`` per name, plus one flag per
    parameter field (booleans as ``--flag/--no-flag``), ``--params FILE.yaml`` for a config section,
    ``--threads N`` (default 1) and ``--log FILE``. Precedence: a flag given on the command line, else the
    ``--params`` file, else the dataclass default. A parameter named like an input or output (e.g.
    render_novel_view's ``cameras``, which only the rules read) has no flag: set it in the ``--params`` file."""
    parser = argparse.ArgumentParser(description=description or (main.__doc__ or "").strip().split("\n")[0])
    files = inputs + outputs + extra
    for name in files:
        parser.add_argument("--" + name.replace("_", "-"), dest=name, required=True)
    parser.add_argument("--params", dest="_params_file", help="YAML file with parameter values")
    parser.add_argument("--log", dest="_log", help="also log to this file")
    parser.add_argument("--threads", dest="_threads", type=int, default=1,
                        help="threads of this job (torch, Dr.Jit, pycolmap, pymeshlab, OpenMP) (default: 1)")
    _add_dataclass_args(parser, params_cls, files)
    args = vars(parser.parse_args(argv))
    setup_logging(args.pop("_log"))
    params_file = args.pop("_params_file")
    n_threads = args.pop("_threads")

    def go():
        values = {}
        if params_file:
            values = read_yaml(params_file) or {}
            if not isinstance(values, dict):
                raise PipelineError("a parameter file must map parameter names to values", params_file)
        # Flags given on the command line (the only fields in ``args``) override the file.
        values.update({f.name: args[f.name] for f in dataclasses.fields(params_cls)
                       if f.name in args and f.name not in files})
        params = params_from_dict(params_cls, values)
        kwargs = {k: args[k] for k in files}
        if "threads" in typing.get_type_hints(main):
            kwargs["threads"] = n_threads
        set_threads(n_threads)
        main(**kwargs, params=params)

    _guard(go, main.__module__)
