"""The re-rendering comparison of every edit in one table (report/rerender.{json,md}; issue 12, part 2)."""

import logging

from hybridscene.core import stage
from hybridscene.core.files import read_json, write_json
from hybridscene.render.simulate import RerenderParams as Params

log = logging.getLogger(__name__)


def main(tables: list, json: str, md: str, params: Params, renders: list = (), videos: list = (),
         scenes: list = ()) -> None:
    """``tables`` (report/rerender/{edit}.json) -> ``json`` and ``md``; the renders, videos and scenes are listed."""
    from hybridscene.core.files import atomic_path
    from hybridscene.eval.rerender_metrics import markdown, summarize

    summary = summarize([read_json(t) for t in tables])
    summary["renders"] = [str(r) for r in renders]
    summary["videos"] = [str(v) for v in videos]
    summary["scenes"] = [str(s) for s in scenes]
    write_json(json, summary)
    with atomic_path(md) as tmp:
        tmp.write_text(markdown(summary))
    log.info("goal %s (worst %.1fx, %.2f dB)", "met" if summary["goal"]["met_all"] else "not met",
             summary["worst"]["speedup"], summary["worst"]["psnr_loss_db"])


# Snakemake runs scripts as __main__ too, so test for its object first.
if "snakemake" in globals():
    stage.run_snakemake(main, Params, snakemake)  # noqa: F821
elif __name__ == "__main__":
    stage.run_cli(main, Params, inputs=("tables",), outputs=("json", "md"))
